//! Shared helpers of the `render_*` integration tests: procedural props, a shared renderer and
//! synthetic photos. Everything is generated here; nothing is read from outside the crate.
#![allow(dead_code)]

use std::sync::OnceLock;

use glam::Vec3;
use image::{Rgb, RgbImage};
use svm_insert::prop::{Primitive, Prop, Texture};
use svm_insert::render::{Renderer, RendererOptions};

/// One renderer per test binary (device start-up is the slow part on lavapipe).
pub fn renderer() -> &'static Renderer {
    static R: OnceLock<Renderer> = OnceLock::new();
    R.get_or_init(|| match Renderer::new(&RendererOptions::default()) {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    })
}

/// One prop rendered at `model` under the default light.
pub fn render_one(
    cam: &svm_insert::camera::Camera,
    prop: &Prop,
    model: glam::Mat4,
) -> svm_insert::render::Frame {
    let r = renderer();
    let gpu = r.upload(prop).unwrap();
    r.render(
        cam,
        &[svm_insert::render::Instance { prop: &gpu, model }],
        &svm_insert::render::Lighting::default(),
    )
    .unwrap()
}

/// An axis-aligned box with flat normals and per-face uvs.
pub fn box_primitive(lo: Vec3, hi: Vec3, color: [f32; 4]) -> Primitive {
    let mut p = Primitive {
        positions: Vec::new(),
        normals: Vec::new(),
        uvs: Vec::new(),
        indices: Vec::new(),
        base_color: color,
        texture: None,
        material: Default::default(),
    };
    add_box(&mut p, lo, hi);
    p
}

/// Append a box to a primitive.
pub fn add_box(p: &mut Primitive, lo: Vec3, hi: Vec3) {
    // (normal, u axis, v axis) of the six faces; u × v = normal, so triangles wind CCW outside.
    let faces = [
        (Vec3::X, Vec3::NEG_Z, Vec3::Y),
        (Vec3::NEG_X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::X, Vec3::NEG_Z),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::NEG_X, Vec3::Y),
    ];
    let c = 0.5 * (lo + hi);
    let h = 0.5 * (hi - lo);
    for (n, u, v) in faces {
        let base = p.positions.len() as u32;
        for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let pos = c + n * h + u * (su * h) + v * (sv * h);
            p.positions.push(pos.to_array());
            p.normals.push(n.to_array());
            p.uvs.push([0.5 * (su + 1.0), 0.5 * (1.0 - sv)]);
        }
        p.indices
            .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }
}

/// A single-box prop.
pub fn box_prop(lo: Vec3, hi: Vec3, color: [f32; 4]) -> Prop {
    Prop {
        primitives: vec![box_primitive(lo, hi, color)],
    }
}

/// A 1 m chair built from boxes (seat 0.45 m high, backrest to 1.0 m), centred on the origin,
/// facing +z, standing on y = 0. The seat carries a small checker texture.
pub fn chair() -> Prop {
    let wood = [0.45, 0.25, 0.12, 1.0];
    let mut legs = box_primitive(
        Vec3::new(-0.22, 0.0, -0.22),
        Vec3::new(-0.18, 0.43, -0.18),
        wood,
    );
    for (x, z) in [(0.18, -0.22), (-0.22, 0.18), (0.18, 0.18)] {
        add_box(
            &mut legs,
            Vec3::new(x, 0.0, z),
            Vec3::new(x + 0.04, 0.43, z + 0.04),
        );
    }
    // Backrest posts and panel.
    add_box(
        &mut legs,
        Vec3::new(-0.22, 0.47, -0.22),
        Vec3::new(-0.18, 1.0, -0.18),
    );
    add_box(
        &mut legs,
        Vec3::new(0.18, 0.47, -0.22),
        Vec3::new(0.22, 1.0, -0.18),
    );
    add_box(
        &mut legs,
        Vec3::new(-0.18, 0.7, -0.215),
        Vec3::new(0.18, 0.95, -0.185),
    );
    let mut seat = box_primitive(
        Vec3::new(-0.24, 0.43, -0.24),
        Vec3::new(0.24, 0.47, 0.24),
        [1.0, 1.0, 1.0, 1.0],
    );
    seat.texture = Some(checker(8, [200, 60, 40], [240, 220, 180]));
    Prop {
        primitives: vec![legs, seat],
    }
}

/// An n×n checker texture (sRGB).
pub fn checker(n: u32, a: [u8; 3], b: [u8; 3]) -> Texture {
    let mut rgba8 = Vec::with_capacity((n * n * 4) as usize);
    for y in 0..n {
        for x in 0..n {
            let c = if (x + y) % 2 == 0 { a } else { b };
            rgba8.extend_from_slice(&[c[0], c[1], c[2], 255]);
        }
    }
    Texture {
        width: n,
        height: n,
        rgba8,
    }
}

/// A deterministic synthetic "photo" for `cam`: a sky gradient above the camera's horizon line,
/// a noisy paved ground below it.
pub fn photo(cam: &svm_insert::camera::Camera) -> RgbImage {
    let (width, height) = (cam.width as u32, cam.height as u32);
    let line = cam.horizon_line();
    RgbImage::from_fn(width, height, |x, y| {
        let fy = f64::from(y);
        let horizon_y =
            line.y_at_left + (line.y_at_right - line.y_at_left) * (f64::from(x) + 0.5) / cam.width;
        if fy < horizon_y {
            let t = (fy / horizon_y.max(1.0)).clamp(0.0, 1.0);
            Rgb([
                (120.0 + 80.0 * t) as u8,
                (160.0 + 60.0 * t) as u8,
                (220.0 + 20.0 * t) as u8,
            ])
        } else {
            // Integer hash noise, deterministic.
            let mut h = x.wrapping_mul(374_761_393) ^ y.wrapping_mul(668_265_263);
            h = (h ^ (h >> 13)).wrapping_mul(1_274_126_177);
            let n = (h >> 24) as i32 % 24 - 12;
            let tile = if ((x / 40) + (y / 40)) % 2 == 0 {
                10
            } else {
                0
            };
            let g = (130 + n + tile).clamp(0, 255) as u8;
            Rgb([g, g.saturating_sub(6), g.saturating_sub(14)])
        }
    })
}
