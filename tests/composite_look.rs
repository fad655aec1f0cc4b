//! The camera's look (issue 17) on a synthetic photo with known blur and noise: a flat-coloured box
//! prop composited over it gets the photo's edge width (10–90 %) within 25 % and its noise σ on its
//! flat faces within 25 % of the flat ground's.

mod render_support;

use glam::{Mat4, Vec3};
use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use render_support::{box_prop, render_one};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::look::{
    add_grain, blur_frame, measure, prop_noise_sigma, silhouette_edge_width, EDGE_WIDTH_PER_SIGMA,
};
use svm_insert::composite::occlusion::box_corners;
use svm_insert::composite::{composite, composite_occluded, PropExtent};

/// The synthetic photo's blur σ (pixels) and noise σ (8-bit values).
const BLUR: f64 = 1.6;
const NOISE: f64 = 4.0;

fn camera() -> Camera {
    let f = focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
    Camera::new(640.0, 480.0, f, 10f64.to_radians(), 0.0, 1.6).unwrap()
}

/// A street-like photo: dark ground with light vertical posts and horizontal kerbs (sharp edges),
/// blurred by a Gaussian of `BLUR`, then white noise of `NOISE`.
fn photo() -> RgbImage {
    let (w, h) = (640usize, 480usize);
    let sharp: Vec<f64> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let post = (x % 48) < 10 && y > 150;
            let kerb = (y % 40) < 6 && y > 150;
            if post || kerb {
                190.0
            } else if y <= 150 {
                170.0
            } else {
                70.0
            }
        })
        .collect();
    let r = (3.0 * BLUR).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / BLUR).powi(2)).exp())
        .collect();
    let ks: f64 = k.iter().sum();
    let blur = |src: &[f64], dx: i64, dy: i64| -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                let mut acc = 0.0;
                for (t, kv) in k.iter().enumerate() {
                    let o = t as i64 - r;
                    let sx = (x + o * dx).clamp(0, w as i64 - 1);
                    let sy = (y + o * dy).clamp(0, h as i64 - 1);
                    acc += kv * src[sy as usize * w + sx as usize];
                }
                acc / ks
            })
            .collect()
    };
    let blurred = blur(&blur(&sharp, 1, 0), 0, 1);
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let v = blurred[y as usize * w + x as usize] + NOISE * rng.sample::<f64, _>(StandardNormal);
        let g = v.round().clamp(0.0, 255.0) as u8;
        Rgb([g, g, g])
    })
}

#[test]
fn a_prop_gets_the_photos_blur_and_grain() {
    let cam = camera();
    let img = photo();
    let frame = render_one(
        &cam,
        &box_prop(
            Vec3::new(-0.3, 0.0, -0.3),
            Vec3::new(0.3, 0.8, 0.3),
            [0.9, 0.9, 0.9, 1.0],
        ),
        Mat4::from_translation(Vec3::new(0.2, 0.0, -5.0)),
    );
    let corners = box_corners(
        glam::DVec3::new(-0.1, 0.0, -5.3),
        glam::DVec3::new(0.5, 0.8, -4.7),
    );
    let extent = PropExtent::from_corners(&cam, &corners).unwrap();

    let look = measure(&img, &frame, &[extent.bbox_px]);
    let truth_width = EDGE_WIDTH_PER_SIGMA * BLUR;
    let photo_width = look.photo_edge_width_px.unwrap();
    println!("{look:?}; true edge width {truth_width:.2} px, noise {NOISE}");
    assert!(
        (photo_width / truth_width - 1.0).abs() < 0.15,
        "{photo_width}"
    );
    assert!(
        (look.noise_sigma / NOISE - 1.0).abs() < 0.15,
        "{}",
        look.noise_sigma
    );

    // As rendered, the prop is crisper and cleaner than the photo.
    let plain = composite(&img, &frame).unwrap();
    let crisp = silhouette_edge_width(&plain, &frame).unwrap();
    let clean = prop_noise_sigma(&plain, &frame, None);
    println!("as rendered: edge width {crisp:.2} px, noise {clean:.2}");
    assert!(crisp < 0.75 * truth_width && clean < 0.5 * NOISE);

    // With the look: edge width and noise within 25 % of the photo's.
    let blurred = blur_frame(&frame, look.blur_sigma_px);
    let mut out = composite_occluded(&img, &blurred, None).unwrap();
    add_grain(&mut out, &blurred, None, look.noise_sigma, 17);
    let width = silhouette_edge_width(&out, &blurred).unwrap();
    let noise = prop_noise_sigma(&out, &blurred, None);
    println!("with the look: edge width {width:.2} px (photo {photo_width:.2}), noise {noise:.2} (photo {:.2})", look.noise_sigma);
    assert!(
        (width / photo_width - 1.0).abs() <= 0.25,
        "{width} vs {photo_width}"
    );
    assert!(
        (noise / look.noise_sigma - 1.0).abs() <= 0.25,
        "{noise} vs {}",
        look.noise_sigma
    );
}
