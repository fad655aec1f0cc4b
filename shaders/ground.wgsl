// Ground shadow catcher: a full-screen triangle; each pixel's ray is intersected with the ground
// plane y = 0 and the shadow opacity there (sun shadow and contact occlusion) is written to a
// one-channel matte. The ground itself is never drawn. Needs common.wgsl.
//
// The ground's light is the sun's share (globals.shadow.w) and the sky's (the rest): the matte
// is what the props take away of it, the sun through the shadow map and the sky through the
// occlusion map of the props' real geometry (src/render/occlusion.rs).

// Opacities below this are dropped: a faint tail (under 3 levels of an 8-bit photo at its
// brightest) leaves the photo's pixels as they are rather than nudging them by a level.
const MATTE_FLOOR: f32 = 0.01;

// Pipeline constants (src/render/ground.rs, one pipeline per combination): whether the frame
// has a sun share on the ground, and whether some footprint has no occlusion map (a plain
// contact shadow). llvmpipe runs both sides of a branch under a lane mask, a uniform branch
// included, so code behind a false uniform condition still costs its time; a false pipeline
// constant removes it from the compiled shader. The defaults are the shader with everything.
override SUN_ON_GROUND: bool = true;
override PLAIN_FOOTPRINTS: bool = true;

@group(1) @binding(0) var occlusion_map: texture_2d<f32>;
@group(1) @binding(1) var occlusion_sampler: sampler;

// The sky the props hide from ground point (x, z), 0..1: the occlusion maps of the props that
// have one (each in its footprint's frame), and the footprint contact shadow of the others.
fn sky_occlusion(xz: vec2<f32>) -> f32 {
    // Without plain footprints contact_occlusion returns exactly 0.
    var keep = 1.0;
    if (PLAIN_FOOTPRINTS) {
        keep = 1.0 - contact_occlusion(xz);
    }
    let n = u32(globals.counts.x);
    for (var k = 0u; k < min(n, MAX_FOOTPRINTS); k = k + 1u) {
        let fp = globals.footprints[k];
        let half = fp.params.y;
        if (half <= 0.0) {
            continue;
        }
        let d = xz - fp.centre_u.xy;
        let along = vec2<f32>(dot(d, fp.centre_u.zw), dot(d, fp.v_half.xy));
        if (any(abs(along) > fp.v_half.zw + fp.params.z)) {
            continue;
        }
        let local = along / half;
        if (abs(local.x) >= 1.0 || abs(local.y) >= 1.0) {
            continue;
        }
        let occ = textureSampleLevel(occlusion_map, occlusion_sampler, 0.5 * local + 0.5, 0.0).r;
        keep = keep * (1.0 - globals.counts.y * globals.counts.z * occ);
    }
    return 1.0 - keep;
}

// Whether full-image pixel `px` lies in the rectangle of some instance's shadow and contact
// shadow (all of the frame's rectangle when there are none): elsewhere nothing shades it, as
// nothing shades the photo outside the frame's rectangle.
fn may_be_shaded(px: vec2<f32>) -> bool {
    let n = u32(globals.counts.w);
    if (n == 0u) {
        return true;
    }
    for (var k = 0u; k < min(n, MAX_FOOTPRINTS); k = k + 1u) {
        let r = globals.shaded[k];
        if (px.x >= r.x && px.y >= r.y && px.x <= r.z && px.y <= r.w) {
            return true;
        }
    }
    return false;
}

// Without `shaded` rectangles (counts.w = 0): one full-screen triangle (vertices 0..3). With
// them: one quad (vertices 0..6) per rectangle (instance k), grown by a texel on every side so
// that every texel centre `may_be_shaded` accepts is covered whatever the rasteriser's edge
// rule; the texels no quad covers keep the clear value, 0, which is what the fragment shader
// returns for them.
@vertex
fn vs_ground(@builtin(vertex_index) i: u32, @builtin(instance_index) k: u32) -> @builtin(position) vec4<f32> {
    if (u32(globals.counts.w) == 0u) {
        let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
        let y = f32(i & 2u) * 2.0 - 1.0;
        return vec4<f32>(x, y, 0.0, 1.0);
    }
    let r = globals.shaded[min(k, MAX_FOOTPRINTS - 1u)];
    let scale = globals.intrinsics.w;
    // The matte's size in texels (the viewport): the frame's rectangle over the scale, rounded up.
    let size = ceil(globals.rect.zw / scale);
    let lo = (r.xy - globals.rect.xy) / scale - 1.0;
    let hi = (r.zw - globals.rect.xy) / scale + 1.0;
    // Corners of two triangles: (lo, lo), (hi, lo), (lo, hi), (lo, hi), (hi, lo), (hi, hi).
    let corner = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(0.0, 1.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
    );
    let t = mix(lo, hi, corner[min(i, 5u)]);
    return vec4<f32>(2.0 * t.x / size.x - 1.0, 1.0 - 2.0 * t.y / size.y, 0.0, 1.0);
}

@fragment
fn fs_ground(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    // Full-image pixel coordinates (pixel centres at half-integers, y down); the matte may be
    // rendered at 1/scale resolution (scale in intrinsics.w).
    let px = frag.xy * globals.intrinsics.w + globals.rect.xy;
    if (!may_be_shaded(px)) {
        return vec4<f32>(0.0);
    }
    let f = globals.intrinsics.x;
    let ray_cam = vec3<f32>((px.x - globals.intrinsics.y) / f, -(px.y - globals.intrinsics.z) / f, -1.0);
    let rot = mat3x3<f32>(globals.cam_to_world[0].xyz, globals.cam_to_world[1].xyz, globals.cam_to_world[2].xyz);
    let ray = rot * ray_cam;
    let origin = globals.cam_to_world[3].xyz;
    if (ray.y > -1e-6) {
        return vec4<f32>(0.0);
    }
    let t = origin.y / -ray.y;
    let p = origin + ray * t;
    let sun = globals.shadow.w;
    // Without a sun share (no sun) the sun's visibility multiplies 0: not looked up (and, in
    // the pipeline for such frames, not compiled).
    var vis = 1.0;
    if (SUN_ON_GROUND && sun > 0.0) {
        vis = sun_visibility(vec3<f32>(p.x, 0.0, p.z), globals.shadow.y, frag.xy);
    }
    let sky = 1.0 - sky_occlusion(p.xz);
    var opacity = 1.0 - (sun * vis + (1.0 - sun) * sky);
    if (opacity < MATTE_FLOOR) {
        opacity = 0.0;
    }
    return vec4<f32>(opacity, 0.0, 0.0, 1.0);
}
