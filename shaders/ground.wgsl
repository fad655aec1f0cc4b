// Ground shadow catcher: a full-screen triangle; each pixel's ray is intersected with the ground
// plane y = 0 and the shadow opacity there (sun shadow and contact occlusion) is written to a
// one-channel matte. The ground itself is never drawn. Needs common.wgsl.

@vertex
fn vs_ground(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_ground(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    // Full-image pixel coordinates (pixel centres at half-integers, y down); the matte may be
    // rendered at 1/scale resolution (scale in intrinsics.w).
    let px = frag.xy * globals.intrinsics.w + globals.rect.xy;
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
    let sun_shadow = globals.shadow.w * (1.0 - sun_visibility(vec3<f32>(p.x, 0.0, p.z), globals.shadow.y));
    let occ = contact_occlusion(p.xz);
    let opacity = 1.0 - (1.0 - sun_shadow) * (1.0 - occ);
    return vec4<f32>(opacity, 0.0, 0.0, 1.0);
}
