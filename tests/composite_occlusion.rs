//! Occlusion by a nearer person (issue 17): a synthetic person mask standing nearer than the prop
//! hides it — ≥ 99 % of the pixels inside the mask are the photo's, unchanged, and ≥ 95 % of the
//! prop's pixels outside the mask are kept — and one standing farther is drawn over. The layers
//! include the occlusion matte.

mod render_support;

use glam::{DVec2, DVec3, Mat4, Vec3};
use render_support::{chair, photo, render_one};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::occlusion::box_corners;
use svm_insert::composite::{
    composite, composite_occluded, write_layers_occluded, Occluder, Occlusion, PropExtent,
};
use svm_insert::render::Frame;

const PROP_Z: f32 = -5.0;

fn camera() -> Camera {
    let f = focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
    Camera::new(640.0, 480.0, f, 10f64.to_radians(), 0.0, 1.6).unwrap()
}

fn scene() -> (Camera, Frame, PropExtent) {
    let cam = camera();
    let frame = render_one(
        &cam,
        &chair(),
        Mat4::from_translation(Vec3::new(0.0, 0.0, PROP_Z)),
    );
    let corners = box_corners(
        DVec3::new(-0.25, 0.0, f64::from(PROP_Z) - 0.25),
        DVec3::new(0.25, 1.0, f64::from(PROP_Z) + 0.25),
    );
    let extent = PropExtent::from_corners(&cam, &corners).unwrap();
    (cam, frame, extent)
}

/// A person-shaped soft-edged mask (an upright capsule) whose feet stand at ground distance
/// `distance_m`, covering the prop's middle columns.
fn person(cam: &Camera, extent: &PropExtent, distance_m: f64) -> Occluder {
    let b = extent.bbox_px;
    let cx = 0.5 * (b[0] + b[2]);
    let half_w = 0.18 * (b[2] - b[0]);
    let (top, bottom) = (b[1] - 30.0, b[3] + 20.0);
    let (x0, y0) = ((cx - half_w - 2.0) as u32, top as u32);
    let (width, height) = ((2.0 * half_w + 4.0) as u32, (bottom - top) as u32);
    let alpha = (0..height)
        .flat_map(|_| {
            (0..width).map(move |i| {
                let x = f64::from(x0 + i) + 0.5;
                let d = (x - cx).abs() - half_w;
                // One pixel of soft edge, as a network's mask has.
                (0.5 - d).clamp(0.0, 1.0) as f32
            })
        })
        .collect();
    let _ = cam;
    Occluder {
        x0,
        y0,
        width,
        height,
        alpha,
        distance_m,
    }
}

#[test]
fn a_nearer_person_hides_the_prop_and_a_farther_one_does_not() {
    let (cam, frame, extent) = scene();
    assert!((extent.distance_m - 5.0).abs() < 1e-6);
    let img = photo(&cam);
    let plain = composite(&img, &frame).unwrap();

    // Nearer (3 m): inside the mask the photo is unchanged, the prop outside it is kept.
    let near = person(&cam, &extent, 3.0);
    let occ = Occlusion::build(&cam, &frame, std::slice::from_ref(&near), &[extent]);
    let out = composite_occluded(&img, &frame, Some(&occ)).unwrap();
    let (mut in_mask, mut in_mask_same) = (0usize, 0usize);
    let (mut prop_out, mut prop_out_kept) = (0usize, 0usize);
    let (mut prop_in_mask, mut changed_in_mask) = (0usize, 0usize);
    for (x, y, p) in out.enumerate_pixels() {
        let a = near_alpha(&near, x, y);
        let prop = frame.prop_at(x, y)[3] > 0.5;
        if a >= 0.5 {
            in_mask += 1;
            in_mask_same += usize::from(p == img.get_pixel(x, y));
            if prop {
                prop_in_mask += 1;
                changed_in_mask += usize::from(plain.get_pixel(x, y) != img.get_pixel(x, y));
            }
        } else if prop {
            prop_out += 1;
            prop_out_kept += usize::from(p == plain.get_pixel(x, y));
        }
    }
    // The test is not empty: the mask covers a good part of the prop, which did change the photo.
    assert!(
        prop_in_mask > 500 && changed_in_mask > 500,
        "{prop_in_mask} {changed_in_mask}"
    );
    let unchanged = in_mask_same as f64 / in_mask as f64;
    let kept = prop_out_kept as f64 / prop_out as f64;
    println!("nearer person: {unchanged:.4} of {in_mask} in-mask pixels unchanged, {kept:.4} of {prop_out} prop pixels outside kept");
    assert!(unchanged >= 0.99, "{unchanged}");
    assert!(kept >= 0.95, "{kept}");

    // Farther (8 m): the prop is drawn over the person, as without occlusion.
    let far = person(&cam, &extent, 8.0);
    let occ = Occlusion::build(&cam, &frame, std::slice::from_ref(&far), &[extent]);
    let out = composite_occluded(&img, &frame, Some(&occ)).unwrap();
    let (mut prop_px, mut same) = (0usize, 0usize);
    for (x, y, p) in out.enumerate_pixels() {
        if frame.prop_at(x, y)[3] > 0.0 {
            prop_px += 1;
            same += usize::from(p == plain.get_pixel(x, y));
        }
    }
    assert_eq!(same, prop_px, "the farther person must not cover the prop");
}

fn near_alpha(o: &Occluder, x: u32, y: u32) -> f32 {
    if x < o.x0 || y < o.y0 || x >= o.x0 + o.width || y >= o.y0 + o.height {
        return 0.0;
    }
    o.alpha[((y - o.y0) * o.width + (x - o.x0)) as usize]
}

#[test]
fn a_shadow_behind_a_person_does_not_darken_them() {
    // A person standing beyond the prop (8 m) but in its shadow's image region: the ground behind
    // them is farther still, so the shadow does not darken their body; only the ground at their
    // feet (nearer than the ground behind) may.
    let (cam, frame, extent) = scene();
    let far = person(&cam, &extent, 8.0);
    let occ = Occlusion::build(&cam, &frame, std::slice::from_ref(&far), &[extent]);
    let feet_row = cam
        .project(DVec3::new(0.0, 0.0, -8.0))
        .map(|q| q.y)
        .unwrap();
    for y in far.y0..far.y0 + far.height {
        for x in far.x0..far.x0 + far.width {
            if !frame.rect.contains(x, y) || near_alpha(&far, x, y) < 1.0 {
                continue;
            }
            let i = ((y - frame.rect.y) * frame.rect.width + (x - frame.rect.x)) as usize;
            let ground = svm_insert::composite::occlusion::ground_distance_at(
                &cam,
                DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5),
            );
            if f64::from(y) < feet_row - 1.0 {
                assert!(ground > 8.0);
                assert_eq!(occ.shadow[i], 1.0, "({x}, {y})");
            }
        }
    }
}

#[test]
fn layers_include_the_occlusion_matte() {
    let (cam, frame, extent) = scene();
    let near = person(&cam, &extent, 3.0);
    let occ = Occlusion::build(&cam, &frame, std::slice::from_ref(&near), &[extent]);
    let dir =
        std::env::temp_dir().join(format!("svm-insert-test-occlusion-{}", std::process::id()));
    let paths = write_layers_occluded(&dir, &frame, Some(&occ)).unwrap();
    assert_eq!(paths.occlusion, dir.join("occlusion.png"));
    let matte = image::open(&paths.occlusion).unwrap().to_luma8();
    assert_eq!((matte.width(), matte.height()), (640, 480));
    let b = extent.bbox_px;
    let (cx, cy) = (0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]));
    assert_eq!(matte.get_pixel(cx as u32, cy as u32).0[0], 255);
    assert_eq!(matte.get_pixel(b[0] as u32 + 1, cy as u32).0[0], 0);
    let shadow = image::open(&paths.shadow).unwrap().to_luma8();
    assert_eq!(shadow.get_pixel(cx as u32, cy as u32).0[0], 0);
    std::fs::remove_dir_all(&dir).unwrap();
}
