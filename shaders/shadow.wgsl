// Shadow pass: depth only, from the sun (orthographic light_view_proj). Needs common.wgsl.

@vertex
fn vs_shadow(@location(0) position: vec3<f32>, inst: InstanceIn) -> @builtin(position) vec4<f32> {
    let world = instance_model(inst) * vec4<f32>(position, 1.0);
    return globals.light_view_proj * world;
}
