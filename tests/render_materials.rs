//! glTF 2.0 materials on the renderer (issue 17): alpha modes, single- and double-sided faces,
//! normal and occlusion maps, metalness. Props are built here; lavapipe in CI.

mod render_support;

use glam::Mat4;
use render_support::renderer;
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::prop::{AlphaMode, Material, Primitive, Prop, Texture};
use svm_insert::render::{Frame, Instance, Lighting};

fn camera() -> Camera {
    let f = focal_from_vfov(50f64.to_radians(), 240.0).unwrap();
    Camera::new(320.0, 240.0, f, 0.0, 0.0, 1.0).unwrap()
}

/// A 1 m square at z = −3 centred at the camera's height, facing the camera (`toward` = true) or
/// away from it; u right, v down as seen from its front.
fn quad(toward: bool, texture: Option<Texture>, material: Material) -> Prop {
    let z = -3.0;
    let (xl, xr) = if toward { (-0.5, 0.5) } else { (0.5, -0.5) };
    let n = if toward {
        [0.0, 0.0, 1.0]
    } else {
        [0.0, 0.0, -1.0]
    };
    Prop {
        primitives: vec![Primitive {
            positions: vec![[xl, 0.5, z], [xr, 0.5, z], [xr, 1.5, z], [xl, 1.5, z]],
            normals: vec![n; 4],
            uvs: vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
            indices: vec![0, 1, 2, 0, 2, 3],
            base_color: [0.8, 0.8, 0.8, 1.0],
            texture,
            material,
        }],
    }
}

fn solid(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Texture {
    Texture {
        width: w,
        height: h,
        rgba8: (0..w * h).flat_map(|i| f(i % w, i / w)).collect(),
    }
}

fn render(prop: &Prop) -> Frame {
    let r = renderer();
    let gpu = r.upload(prop).unwrap();
    r.render(
        &camera(),
        &[Instance {
            prop: &gpu,
            model: Mat4::IDENTITY,
        }],
        &Lighting::default(),
    )
    .unwrap()
}

/// Image point of a point on the quad (u, v in 0..1 as seen from the camera, v down).
fn at(u: f64, v: f64) -> (u32, u32) {
    let p = camera()
        .project(glam::DVec3::new(-0.5 + u, 1.5 - v, -3.0))
        .unwrap();
    (p.x as u32, p.y as u32)
}

fn luma(p: [f32; 4]) -> f32 {
    0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
}

#[test]
fn alpha_modes() {
    // Left half of the texture at alpha 0.3, right half opaque.
    let tex = || {
        Some(solid(8, 1, |x, _| {
            [200, 200, 200, if x < 4 { 77 } else { 255 }]
        }))
    };
    let alpha = |mode: AlphaMode| {
        let f = render(&quad(
            true,
            tex(),
            Material {
                alpha_mode: mode,
                ..Material::default()
            },
        ));
        let (l, r) = (at(0.2, 0.5), at(0.8, 0.5));
        (f.prop_at(l.0, l.1)[3], f.prop_at(r.0, r.1)[3])
    };
    let (l, r) = alpha(AlphaMode::Opaque);
    assert!(l > 0.999 && r > 0.999, "opaque {l} {r}");
    let (l, r) = alpha(AlphaMode::Mask(0.5));
    assert!(l == 0.0 && r > 0.999, "mask {l} {r}");
    let (l, r) = alpha(AlphaMode::Blend);
    assert!((l - 0.3).abs() < 0.02 && r > 0.999, "blend {l} {r}");
}

#[test]
fn single_sided_faces_are_not_seen_from_behind() {
    let c = at(0.5, 0.5);
    let seen = |double_sided: bool| {
        let f = render(&quad(
            false,
            None,
            Material {
                double_sided,
                ..Material::default()
            },
        ));
        f.prop_at(c.0, c.1)[3]
    };
    assert!(seen(true) > 0.999);
    assert_eq!(seen(false), 0.0);
}

#[test]
fn normal_and_occlusion_maps_shade() {
    let c = at(0.5, 0.5);
    let centre = |m: Material| {
        let f = render(&quad(true, None, m));
        luma(f.prop_at(c.0, c.1))
    };
    // The sun is above (default elevation 45°): a normal map tilting the surface up (+Y of the map,
    // up in the image) brightens it, tilting it down darkens it.
    let map = |red: u8, green: u8| Some(solid(4, 4, move |_, _| [red, green, 238, 255]));
    let flat = centre(Material::default());
    let up = centre(Material {
        normal: map(128, 191),
        ..Material::default()
    });
    let down = centre(Material {
        normal: map(128, 64),
        ..Material::default()
    });
    println!("flat {flat:.4}, tilted up {up:.4}, down {down:.4}");
    assert!(up > 1.05 * flat && down < 0.95 * flat, "{up} {flat} {down}");
    // The sun is on the camera's left (default azimuth 45°): tilting the surface right (+X of the
    // map, increasing u) darkens it, tilting it left brightens it.
    let right = centre(Material {
        normal: map(191, 128),
        ..Material::default()
    });
    let left = centre(Material {
        normal: map(64, 128),
        ..Material::default()
    });
    println!("tilted right {right:.4}, left {left:.4}");
    assert!(
        right < 0.95 * flat && left > 1.05 * flat,
        "{right} {flat} {left}"
    );
    // A black occlusion map takes the ambient light away (strength 1), not at strength 0.
    let black = || Some(solid(4, 4, |_, _| [0, 0, 0, 255]));
    let occluded = centre(Material {
        occlusion: black(),
        ..Material::default()
    });
    let weak = centre(Material {
        occlusion: black(),
        occlusion_strength: 0.0,
        ..Material::default()
    });
    assert!(occluded < 0.9 * flat, "{occluded} {flat}");
    assert!((weak - flat).abs() < 1e-3, "{weak} {flat}");
}

#[test]
fn metals_have_no_diffuse_light() {
    // Specular shading: a rough dielectric keeps its diffuse light; a metal (F0 = its colour)
    // reflects only, much darker here where no highlight points at the camera.
    let c = at(0.5, 0.5);
    let centre = |metallic: f32| {
        let f = render(&quad(
            true,
            None,
            Material {
                metallic,
                roughness: 0.9,
                specular: true,
                ..Material::default()
            },
        ));
        luma(f.prop_at(c.0, c.1))
    };
    let (dielectric, metal) = (centre(0.0), centre(1.0));
    let lambert = luma(render(&quad(true, None, Material::default())).prop_at(c.0, c.1));
    println!("lambert {lambert:.4}, dielectric {dielectric:.4}, metal {metal:.4}");
    assert!(
        (dielectric / lambert - 1.0).abs() < 0.2,
        "{dielectric} {lambert}"
    );
    assert!(metal < 0.8 * dielectric, "{metal} {dielectric}");
}
