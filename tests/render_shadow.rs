//! Shadow tests of issue 3: the ground is darker on the side away from the sun and unchanged far
//! away; after compositing, the photo outside the prop and its shadow is bit-identical.

mod render_support;

use glam::{DVec3, Mat4, Vec3};
use render_support::{box_prop, chair, photo, renderer};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::composite;
use svm_insert::render::{Frame, Instance, Lighting};

const W: u32 = 640;
const H: u32 = 480;
/// Cube side (metres) and distance (metres).
const SIDE: f32 = 0.5;
const DIST: f32 = 5.0;

fn camera() -> Camera {
    let f = focal_from_vfov(55f64.to_radians(), f64::from(H)).unwrap();
    Camera::new(f64::from(W), f64::from(H), f, 12f64.to_radians(), 0.0, 1.6).unwrap()
}

fn render_cube(azimuth_deg: f64) -> Frame {
    let r = renderer();
    let cube = r
        .upload(&box_prop(
            Vec3::new(-0.5 * SIDE, 0.0, -0.5 * SIDE),
            Vec3::new(0.5 * SIDE, SIDE, 0.5 * SIDE),
            [0.6, 0.6, 0.6, 1.0],
        ))
        .unwrap();
    let lighting = Lighting {
        sun_elevation: 35f64.to_radians(),
        sun_azimuth: azimuth_deg.to_radians(),
        ..Default::default()
    };
    let model = Mat4::from_translation(Vec3::new(0.0, 0.0, -DIST));
    r.render(&camera(), &[Instance { prop: &cube, model }], &lighting)
        .unwrap()
}

/// Shadow opacity at a world ground point.
fn shadow_at_ground(frame: &Frame, x: f64, z: f64) -> f32 {
    let q = camera().project(DVec3::new(x, 0.0, z)).unwrap();
    frame.shadow_at(q.x as u32, q.y as u32)
}

#[test]
fn shadow_falls_away_from_the_sun() {
    let half = f64::from(SIDE) * 0.5;
    let z = -f64::from(DIST);
    // Beside the cube, 0.3 m out, at the cube's mid depth.
    let right = half + 0.3;
    let left = -half - 0.3;
    // Sun on the left (azimuth +90°): shadow on the right.
    let f = render_cube(90.0);
    let (sr, sl) = (
        shadow_at_ground(&f, right, z),
        shadow_at_ground(&f, left, z),
    );
    assert!(sr > 0.4, "right of the cube should be in shadow: {sr}");
    assert!(sl < 0.05, "left of the cube should be lit: {sl}");
    // Sun on the right: mirrored.
    let f = render_cube(-90.0);
    let (sr, sl) = (
        shadow_at_ground(&f, right, z),
        shadow_at_ground(&f, left, z),
    );
    assert!(sl > 0.4, "left of the cube should be in shadow: {sl}");
    assert!(sr < 0.05, "right of the cube should be lit: {sr}");
    // Far away on the ground: no shadow at all.
    for (x, zz) in [(2.5, -5.0), (-2.5, -5.0), (0.0, -15.0), (0.0, -3.0)] {
        assert_eq!(shadow_at_ground(&f, x, zz), 0.0, "ground ({x}, {zz})");
    }
    // Contact shadow: the ground right next to the lit side is slightly darkened but not
    // nearly as much as the sun shadow.
    let contact = shadow_at_ground(&f, half + 0.03, z);
    assert!(contact > 0.02 && contact < 0.5, "contact shadow {contact}");
}

#[test]
fn composite_darkens_shadow_side_and_keeps_the_rest_bit_identical() {
    let f = render_cube(90.0);
    let cam = camera();
    let img = photo(&cam);
    let out = composite(&img, &f).unwrap();
    let z = -f64::from(DIST);
    let half = f64::from(SIDE) * 0.5;
    let luma = |im: &image::RgbImage, x: f64| {
        let q = cam.project(DVec3::new(x, 0.0, z)).unwrap();
        let p = im.get_pixel(q.x as u32, q.y as u32).0;
        u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2])
    };
    assert!(luma(&out, half + 0.3) < luma(&img, half + 0.3) * 3 / 4);
    assert_eq!(luma(&out, -half - 0.3), luma(&img, -half - 0.3));
    let mut changed = 0;
    let mut untouched = 0;
    for (x, y, p) in out.enumerate_pixels() {
        let a = f.prop_at(x, y)[3];
        let s = f.shadow_at(x, y);
        if a == 0.0 && s == 0.0 {
            assert_eq!(p, img.get_pixel(x, y), "pixel ({x}, {y}) changed");
            untouched += 1;
        } else if p != img.get_pixel(x, y) {
            changed += 1;
        }
    }
    assert!(changed > 500, "only {changed} pixels changed");
    assert!(untouched > (W * H / 2) as usize, "{untouched}");
}

#[test]
fn chair_self_consistent_and_grounded() {
    // A chair's legs touch the ground: the contact shadow reaches right under it and the prop's
    // lowest opaque pixel is at its foot row.
    let r = renderer();
    let gpu = r.upload(&chair()).unwrap();
    let cam = camera();
    let model = Mat4::from_translation(Vec3::new(0.0, 0.0, -4.0));
    let frame = r
        .render(
            &cam,
            &[Instance { prop: &gpu, model }],
            &Lighting::default(),
        )
        .unwrap();
    let front_leg = cam.project(DVec3::new(0.2, 0.0, -4.0 + 0.22)).unwrap();
    let mut lowest = 0;
    for y in 0..H {
        if frame.prop_at(front_leg.x as u32, y)[3] > 0.5 {
            lowest = y;
        }
    }
    assert!(
        (f64::from(lowest) + 0.5 - front_leg.y).abs() <= 1.5,
        "leg foot row {lowest} vs {}",
        front_leg.y
    );
    let under = cam.project(DVec3::new(0.0, 0.0, -4.0)).unwrap();
    assert!(frame.shadow_at(under.x as u32, under.y as u32) > 0.2);
}

#[test]
fn a_chairs_contact_shadow_leaves_the_space_between_its_legs_lighter() {
    // Sky light only (no sun): the ground's matte is the sky the chair's real geometry hides.
    // Right under each leg nothing of the sky is seen; between the legs only the seat hides
    // the zenith; a metre away the sky is open.
    let r = renderer();
    let gpu = r.upload(&chair()).unwrap();
    let cam = camera();
    let z0 = -4.0;
    let model = Mat4::from_translation(Vec3::new(0.0, 0.0, z0 as f32));
    let sky_only = Lighting {
        sun_intensity: 0.0,
        shadow_opacity: 0.0,
        ..Default::default()
    };
    let frame = r
        .render(&cam, &[Instance { prop: &gpu, model }], &sky_only)
        .unwrap();
    let at = |x: f64, z: f64| {
        let q = cam.project(DVec3::new(x, 0.0, z)).unwrap();
        frame.shadow_at(q.x as u32, q.y as u32)
    };
    // The shipped chair's legs: 4 cm square, centred at x = ±0.2 m, z = ±0.19 m.
    let legs = [(0.2, 0.19), (-0.2, 0.19), (0.2, -0.19), (-0.2, -0.19)].map(|(x, z)| at(x, z0 + z));
    let between = at(0.0, z0);
    let open = at(1.2, z0);
    for (k, leg) in legs.iter().enumerate() {
        assert!(
            *leg > between + 0.15,
            "leg {k}: {leg} is not darker than between the legs ({between})"
        );
    }
    assert!(
        between > 0.15 && between < 0.6,
        "between the legs: {between}"
    );
    assert!(open < 0.02, "a metre away: {open}");
}

#[test]
fn the_penumbra_widens_with_the_distance_from_the_occluder() {
    // A 4 cm × 4 cm × 1.5 m pole, the sun behind the camera at 30°: its shadow runs away from the
    // camera (−z), and the matte across it (along x) is seen at full image resolution. Near
    // its foot the shadow is as dark as the sun's share and narrow; 1.4 m out (1.6 m from the
    // occluding part along the sun's ray) a sun disc of 6.3° (softness 0.5) spreads it over
    // ~18 cm, so it is much fainter and wider.
    let r = renderer();
    let pole = r
        .upload(&box_prop(
            Vec3::new(-0.02, 0.0, -0.02),
            Vec3::new(0.02, 1.5, 0.02),
            [0.5, 0.5, 0.5, 1.0],
        ))
        .unwrap();
    let lighting = Lighting {
        sun_elevation: 30f64.to_radians(),
        sun_azimuth: 0.0,
        softness: 0.5,
        contact_strength: 0.0,
        ..Default::default()
    };
    let z0 = -4.0;
    let model = Mat4::from_translation(Vec3::new(0.0, 0.0, z0 as f32));
    let cam = camera();
    let f = r
        .render(&cam, &[Instance { prop: &pole, model }], &lighting)
        .unwrap();
    // The matte across the shadow (along x) at distance d behind the pole.
    let profile = |d: f64| -> Vec<f32> {
        (-30..=30)
            .map(|k| shadow_at_ground(&f, 0.01 * f64::from(k), z0 - d))
            .collect()
    };
    let width = |p: &[f32], level: f32| p.iter().filter(|&&v| v >= level).count();
    let near = profile(0.2);
    let far = profile(1.4);
    let peak = |p: &[f32]| p.iter().copied().fold(0.0f32, f32::max);
    let (pn, pf) = (peak(&near), peak(&far));
    assert!(pn > 0.8 * lighting.shadow_opacity, "near peak {pn}");
    assert!(
        pf < 0.6 * pn,
        "far peak {pf} vs near {pn}\nnear {near:?}\nfar {far:?}"
    );
    // Wider: the far shadow is above a tenth of the near peak over more of the line.
    assert!(
        width(&far, 0.1 * pn) > width(&near, 0.1 * pn) + 4,
        "near {near:?}\nfar {far:?}"
    );
}
