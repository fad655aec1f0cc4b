//! Writes a close-up composite of the procedural chair and its layers, to look at the renderer's
//! output: `cargo run --release --example render_demo -- OUT_DIR`.

use glam::{Mat4, Quat, Vec3};
use image::{Rgb, RgbImage};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::{ambient_from_photo, composite, write_layers};
use svm_insert::prop::{Primitive, Prop, Texture};
use svm_insert::render::{Instance, Lighting, Renderer, RendererOptions};

/// An axis-aligned box with flat normals and per-face uvs.
fn box_primitive(lo: Vec3, hi: Vec3, color: [f32; 4]) -> Primitive {
    let mut p = Primitive {
        positions: Vec::new(),
        normals: Vec::new(),
        uvs: Vec::new(),
        indices: Vec::new(),
        base_color: color,
        texture: None,
    };
    add_box(&mut p, lo, hi);
    p
}

/// Append a box to a primitive.
fn add_box(p: &mut Primitive, lo: Vec3, hi: Vec3) {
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

/// A 1 m chair built from boxes (seat 0.45 m high, backrest to 1.0 m), centred on the origin,
/// facing +z, standing on y = 0. The seat carries a small checker texture.
fn chair() -> Prop {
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
fn checker(n: u32, a: [u8; 3], b: [u8; 3]) -> Texture {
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

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "render_demo".into()),
    );
    let (w, h) = (1280u32, 960u32);
    let f = focal_from_vfov(45f64.to_radians(), f64::from(h))?;
    let cam = Camera::new(f64::from(w), f64::from(h), f, 15f64.to_radians(), 0.0, 1.5)?;
    let v0 = cam.horizon_row();
    let photo = RgbImage::from_fn(w, h, |x, y| {
        if f64::from(y) < v0 {
            Rgb([150, 185, 225])
        } else {
            let t = ((x / 64 + y / 64) % 2) as u8;
            Rgb([120 + 12 * t, 116 + 12 * t, 105 + 12 * t])
        }
    });
    let r = Renderer::new(&RendererOptions::default())?;
    println!("adapter: {}", r.adapter_description());
    let chair = r.upload(&chair())?;
    let model =
        Mat4::from_rotation_translation(Quat::from_rotation_y(0.6), Vec3::new(0.0, 0.0, -3.0));
    let lighting = Lighting {
        ambient: ambient_from_photo(&photo),
        ..Default::default()
    };
    let frame = r.render(
        &cam,
        &[Instance {
            prop: &chair,
            model,
        }],
        &lighting,
    )?;
    std::fs::create_dir_all(&dir)?;
    composite(&photo, &frame)?.save(dir.join("composite.png"))?;
    let layers = write_layers(&dir, &frame)?;
    println!(
        "wrote {} and {:?}",
        dir.join("composite.png").display(),
        layers
    );
    Ok(())
}
