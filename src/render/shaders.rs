//! WGSL sources of the renderer, embedded at build time and combined at load time.
//!
//! # Conventions
//! `shaders/common.wgsl` holds the declarations shared by every pass (globals, shadow map,
//! helpers); each pass file in `shaders/` is compiled as `common.wgsl` followed by the pass file
//! (the forward pass by `material.wgsl` and `forward.wgsl`, its material helpers kept apart).

/// Shared declarations (no entry points).
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");
/// Shadow (depth-only) pass.
pub const SHADOW: &str = include_str!("../../shaders/shadow.wgsl");
/// Material bindings, sampling and shading of the forward pass (a helper, no entry points).
pub const MATERIAL: &str = include_str!("../../shaders/material.wgsl");
/// Forward (prop) pass: `material.wgsl` followed by `forward.wgsl`.
pub const FORWARD: &str = concat!(
    include_str!("../../shaders/material.wgsl"),
    "\n",
    include_str!("../../shaders/forward.wgsl")
);
/// Ground shadow-catcher pass.
pub const GROUND: &str = include_str!("../../shaders/ground.wgsl");

/// Every pass shader with its file name, for loading and for the validation test.
pub const PASSES: [(&str, &str); 3] = [
    ("shadow.wgsl", SHADOW),
    ("forward.wgsl", FORWARD),
    ("ground.wgsl", GROUND),
];

/// The full source of a pass: `common.wgsl` followed by the pass.
pub fn combined(pass: &str) -> String {
    let mut s = String::with_capacity(COMMON.len() + pass.len() + 1);
    s.push_str(COMMON);
    s.push('\n');
    s.push_str(pass);
    s
}

/// Create a shader module for a pass.
pub fn module(device: &wgpu::Device, label: &str, pass: &str) -> wgpu::ShaderModule {
    let source = combined(pass);
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn validate(name: &str, src: &str) {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }

    #[test]
    fn every_shader_parses_and_validates() {
        validate("common.wgsl", COMMON);
        // The material helpers on their own (with the declarations they use).
        validate("material.wgsl", &combined(MATERIAL));
        for (name, src) in PASSES {
            validate(name, &combined(src));
        }
    }

    #[test]
    fn every_file_in_shaders_dir_is_a_known_pass() {
        // The libtorch plugin crate (torch/) compiles these sources too: its shaders are the
        // parent crate's.
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = [root.join("shaders"), root.join("../shaders")]
            .into_iter()
            .find(|d| d.is_dir())
            .unwrap();
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".wgsl"))
            .collect();
        names.sort();
        let mut known: Vec<String> = PASSES.iter().map(|(n, _)| n.to_string()).collect();
        // Helpers: common.wgsl before every pass, material.wgsl before the forward pass.
        known.push("common.wgsl".into());
        known.push("material.wgsl".into());
        known.sort();
        assert_eq!(
            names, known,
            "add new shader files to render::shaders::PASSES"
        );
    }

    #[test]
    fn validator_rejects_a_broken_shader() {
        let bad =
            combined("@fragment fn f() -> @location(0) vec4<f32> { return undefined_thing; }");
        assert!(naga::front::wgsl::parse_str(&bad).is_err());
    }
}
