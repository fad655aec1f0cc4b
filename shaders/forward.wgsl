// Forward pass: the props, lit by the sun (with shadow map) and the photo's ambient, written
// premultiplied by alpha into a multisampled colour target. Needs common.wgsl and material.wgsl
// (the material bindings, sampling and shading).

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    // Position and normal in the prop's own frame (the sky volume's).
    @location(3) local: vec3<f32>,
    @location(4) local_normal: vec3<f32>,
};

@vertex
fn vs_main(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    inst: InstanceIn,
) -> VertexOut {
    let world = instance_model(inst) * vec4<f32>(position, 1.0);
    var out: VertexOut;
    out.clip = globals.view_proj * world;
    out.world = world.xyz;
    out.normal = instance_normal(inst) * normal;
    out.uv = uv;
    out.local = position;
    out.local_normal = normal;
    return out;
}

// Pipeline constant (src/render/forward.rs, a pipeline each way): whether the frame has sunlight
// on the props. As in ground.wgsl: llvmpipe runs code behind a false uniform condition under a
// lane mask, so the sun-less frames' pipeline leaves the shadow lookup out of the shader.
override SUN_ON_PROPS: bool = true;

// Offset of the shadow lookup along the normal (metres), against self-shadow acne.
const NORMAL_OFFSET_M: f32 = 0.01;

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var n = normalize(in.normal);
    var ln = normalize(in.local_normal);
    if (!front) {
        n = -n;
        ln = -ln;
    }
    let s = material_surface(in.uv, in.world, n);
    let alpha = material_alpha(s.base.a);
    if (alpha < 0.0 || (!front && material.mode.z < 0.5)) {
        discard;
    }
    let l = globals.sun_dir.xyz;
    var vis = 1.0;
    // Without sunlight (sun_dir.w = 0) the visibility multiplies 0: not looked up.
    if (SUN_ON_PROPS && globals.sun_dir.w > 0.0 && dot(s.n, l) > 0.0) {
        // The pixel in the frame's rectangle, as the ground pass numbers it (the forward
        // target is the props' own rectangle inside it): the same sampling-disc turn per pixel.
        let pixel = in.clip.xy + globals.prop_rect.xy;
        vis = sun_visibility(in.world + n * NORMAL_OFFSET_M, globals.shadow.y, pixel);
    }
    // Sky light from above and light bounced off the sunlit ground from below: the photo's
    // environment as spherical harmonics (without a photo, two uniform hemispheres, each over
    // the half of the surface's view it fills).
    // Less what the prop itself hides of them (under the seat, between the legs).
    let ambient = ambient_irradiance(s.n) * material_sky_visibility(in.local, ln);
    let v = normalize(globals.cam_to_world[3].xyz - in.world);
    // The photo's exposure and white balance.
    let rgb = material_shade(s, l, v, globals.sun_dir.w, vis, ambient) * globals.exposure.rgb;
    return vec4<f32>(rgb * alpha, alpha);
}
