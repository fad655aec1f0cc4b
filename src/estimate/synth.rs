//! Seeded synthetic scenes from the image-formation model, shared by the estimator benchmark
//! (`examples/bench_estimate.rs`) and the training of the learned cascade ([`super::learned`]).
//!
//! # Conventions
//! As in [`crate::camera`]: pixels x right, y down, origin top-left; metres; radians; pitch positive
//! looking down; no roll. Every scene is drawn from one caller-supplied RNG, so a seed fixes a
//! sequence of scenes. Seeds are split in two disjoint ranges: [`HELD_OUT_SEEDS`] for evaluation
//! (the benchmark, the tests), and seeds from [`TRAINING_SEED_OFFSET`] up for training
//! ([`training_rng`]); the two never meet.
//!
//! # The model
//! Camera height U(0.5, 5) m, pitch U(−30°, 30°), vfov U(25°, 90°), 1–12 objects (80 % people from
//! N(1.70, 0.09) m, 20 % cars from N(1.59, 0.21) m), box edges perturbed by N(0, 2 % of the box
//! height), and 10–20 % outliers per scene (sitting people at 0.5–0.75 of their height, children
//! 0.9–1.35 m, objects standing 0.2–0.6 m off the ground). [`Artefacts`] add what real detectors do
//! (tops cut at the head, feet cut by the frame, two people merged into one box); the benchmark
//! runs without them. [`Realism`] (training only) widens the draw towards real photos: other image
//! sizes and aspect ratios, principal points off centre, street and elevated camera heights up to
//! 10 m, scenes of one to three objects and of mostly cars, cars as 3-D boxes (the box top is the
//! roof's far edge when seen from above), box noise with a pixel floor, and boxes truncated by the
//! frame; the benchmark runs without it, so its scenes stay the same.

use std::ops::Range;

use glam::{DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::{EstimateError, Result, CAR_HEIGHT_PRIOR, PERSON_HEIGHT_PRIOR};
use crate::camera::{self, Camera};
use crate::objects::{Object, ObjectClass};

/// Seeds reserved for evaluation (the benchmark's default seed 2020, the tests' seeds).
pub const HELD_OUT_SEEDS: Range<u64> = 0..TRAINING_SEED_OFFSET;
/// Training seed `s` drives the RNG seeded with `TRAINING_SEED_OFFSET + s`: never a held-out seed.
pub const TRAINING_SEED_OFFSET: u64 = 1 << 40;
/// Camera heights drawn (metres): the paper's bin range for the camera height.
pub const CAMERA_HEIGHT_RANGE_M: Range<f64> = 0.5..5.0;
/// Pitch drawn (degrees): street photos to steep views.
const PITCH_RANGE_DEG: Range<f64> = -30.0..30.0;
/// Vertical FOV drawn (degrees): telephoto-ish to wide phone lenses.
const VFOV_RANGE_DEG: Range<f64> = 25.0..90.0;
/// Scenes whose horizon is lower than this many pixels above the bottom edge show almost no ground.
const MIN_GROUND_PX: f64 = 40.0;
/// Objects per scene.
const OBJECTS_PER_SCENE: std::ops::RangeInclusive<usize> = 1..=12;
/// Fraction of outliers per scene.
const OUTLIER_RATE: Range<f64> = 0.10..0.20;
/// Share of cars among the objects.
const CAR_SHARE: f64 = 0.2;
/// Placement attempts per scene before it is accepted with fewer objects.
const PLACEMENT_TRIES: usize = 200;
/// Box width over box height: a standing person, a car seen from the side/three-quarters.
const PERSON_ASPECT: f64 = 0.4;
const CAR_ASPECT: f64 = 2.4;
/// Sitting people keep this fraction of their height.
const SITTING_SCALE: Range<f64> = 0.5..0.75;
/// Children's heights (metres).
const CHILD_HEIGHT_M: Range<f64> = 0.9..1.35;
/// Objects standing on something (steps, a kerb, a platform), metres above the ground.
const OFF_GROUND_M: Range<f64> = 0.2..0.6;
/// Box-edge noise of the simulated detector (fraction of box height), as the estimator assumes.
pub const NOISE_FRAC: f64 = super::DETECTOR_NOISE_FRAC;
/// Smallest box height kept (pixels): detectors miss smaller people.
pub const MIN_BOX_PX: f64 = 20.0;
/// A head cut moves the box top down by this fraction of the box height (a detector box ending at
/// the forehead or hair line: 3–12 % of a person's height is the head above the eyes).
const HEAD_CUT_FRAC: Range<f64> = 0.03..0.12;
/// A person cut by the frame has this fraction of its height below the bottom edge.
const FRAME_CUT_FRAC: Range<f64> = 0.05..0.35;
/// A merged neighbour stands this far to the side (metres) and at this relative depth.
const MERGE_OFFSET_M: Range<f64> = 0.3..0.9;
const MERGE_DEPTH: Range<f64> = 0.85..1.15;

/// What real detectors do, as probabilities per person (0 = never).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Artefacts {
    /// The box top stops at the head (forehead/hair line) instead of the crown.
    pub head_cut: f64,
    /// The feet are below the frame: the box is cut by the bottom edge.
    pub frame_cut: f64,
    /// Two people side by side are merged into one box.
    pub merged: f64,
}

impl Artefacts {
    /// The mix used for training: each artefact on a few per cent of the people (our estimate of a
    /// detector without keypoint checks on street photos).
    pub const TRAINING: Artefacts = Artefacts {
        head_cut: 0.08,
        frame_cut: 0.05,
        merged: 0.04,
    };
}

/// A wider, more realistic draw for training (see the module doc). Ranges are `(lo, hi)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realism {
    /// Image height (pixels) and width over height, both drawn log-uniformly.
    pub image_height_px: (f64, f64),
    pub aspect: (f64, f64),
    /// Principal point offset from the centre, uniform in ± this fraction of the image height (each
    /// axis).
    pub principal_offset: f64,
    /// Share of street-level cameras, drawn uniformly in `street_height_m`; the others are drawn
    /// log-uniformly in `camera_height_m`.
    pub street_share: f64,
    pub street_height_m: (f64, f64),
    pub camera_height_m: (f64, f64),
    /// Share of scenes with [`FEW_OBJECTS`] objects (a few detections, the rest missed).
    pub few_objects_share: f64,
    /// Share of cars, drawn uniformly per scene.
    pub car_share: (f64, f64),
    /// Per-scene factor on the box-edge noise (log-uniform), and the noise floor (pixels) added to
    /// it: small boxes are relatively noisier.
    pub noise_scale: (f64, f64),
    pub noise_floor_px: f64,
    /// Probability that an object crossing the left/right/bottom frame edge is kept, cut by it
    /// (otherwise it is not detected).
    pub truncated: f64,
}

/// Objects per scene of the "few objects" draw of [`Realism`].
pub const FEW_OBJECTS: std::ops::RangeInclusive<usize> = 1..=3;
/// Car footprint (metres): length and width of a 3-D car box (compact to large saloons).
const CAR_LENGTH_M: Range<f64> = 3.8..4.9;
const CAR_WIDTH_M: Range<f64> = 1.6..1.95;

impl Realism {
    /// The training draw (ours): phone, dash-cam and surveillance-like frames (portrait 3:4 to wide
    /// 3.4:1 crops, 300–1500 px high), principal points within ±5 % of H, 40 % street cameras at
    /// 1.2–2 m and the rest 0.5–10 m, a third of the scenes with 1–3 objects, 0–80 % cars, box noise
    /// ×0.5–2 plus a 1 px floor, half the frame-crossing objects kept truncated.
    pub const TRAINING: Realism = Realism {
        image_height_px: (300.0, 1500.0),
        aspect: (0.75, 3.4),
        principal_offset: 0.05,
        street_share: 0.4,
        street_height_m: (1.2, 2.0),
        camera_height_m: (0.5, 10.0),
        few_objects_share: 0.35,
        car_share: (0.0, 0.8),
        noise_scale: (0.5, 2.0),
        noise_floor_px: 1.0,
        truncated: 0.5,
    };
}

/// What is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// Image size (pixels; with [`Realism`], drawn per scene instead).
    pub width: f64,
    pub height: f64,
    /// Box-edge noise, fraction of the box height.
    pub noise_frac: f64,
    pub artefacts: Artefacts,
    /// The wider training draw (`None`: the benchmark's scenes).
    pub realism: Option<Realism>,
}

impl Default for SceneConfig {
    /// The benchmark's scenes: 1920×1080, 2 % box noise, no detector artefacts.
    fn default() -> Self {
        Self {
            width: 1920.0,
            height: 1080.0,
            noise_frac: NOISE_FRAC,
            artefacts: Artefacts::default(),
            realism: None,
        }
    }
}

/// One synthetic scene: the true camera, the detected boxes and each object's true height.
#[derive(Debug, Clone)]
pub struct Scene {
    pub camera: Camera,
    pub objects: Vec<Object>,
    /// True height of each object (metres; for a merged box, that of the first person).
    pub true_heights: Vec<f64>,
}

/// The RNG of training seed `seed`, disjoint from [`HELD_OUT_SEEDS`].
pub fn training_rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(TRAINING_SEED_OFFSET.saturating_add(seed))
}

/// The RNG of a held-out (evaluation) seed; refuses training seeds.
pub fn held_out_rng(seed: u64) -> Result<rand::rngs::StdRng> {
    if !HELD_OUT_SEEDS.contains(&seed) {
        return Err(EstimateError::Invalid(format!(
            "seed {seed} is not a held-out seed (they are below {TRAINING_SEED_OFFSET})"
        )));
    }
    Ok(rand::rngs::StdRng::seed_from_u64(seed))
}

fn normal(mean: f64, sigma: f64) -> Result<Normal<f64>> {
    Normal::new(mean, sigma)
        .map_err(|e| EstimateError::Invalid(format!("normal({mean}, {sigma}): {e}")))
}

/// Draw one scene (with at least one object).
pub fn sample_scene(rng: &mut impl Rng, cfg: &SceneConfig) -> Result<Scene> {
    let (w, h) = (cfg.width, cfg.height);
    let person = normal(PERSON_HEIGHT_PRIOR.mean, PERSON_HEIGHT_PRIOR.sigma)?;
    let car = normal(CAR_HEIGHT_PRIOR.mean, CAR_HEIGHT_PRIOR.sigma)?;
    let noise = normal(0.0, cfg.noise_frac)?;
    let art = cfg.artefacts;
    if let Some(r) = &cfg.realism {
        return sample_realistic(rng, cfg, r);
    }
    loop {
        let h_cam = rng.random_range(CAMERA_HEIGHT_RANGE_M);
        let pitch = rng.random_range(PITCH_RANGE_DEG).to_radians();
        let vfov = rng.random_range(VFOV_RANGE_DEG).to_radians();
        let f = camera::focal_from_vfov(vfov, h)?;
        let cam = Camera::new(w, h, f, pitch, 0.0, h_cam)?;
        if cam.horizon_row() > h - MIN_GROUND_PX {
            continue; // almost no ground in view
        }
        let n = rng.random_range(OBJECTS_PER_SCENE);
        let outlier_rate = rng.random_range(OUTLIER_RATE);
        let mut objects = Vec::new();
        let mut true_heights = Vec::new();
        let mut tries = 0;
        while objects.len() < n && tries < PLACEMENT_TRIES {
            tries += 1;
            let (is_car, height, base) = draw_object(rng, CAR_SHARE, outlier_rate, &person, &car);
            // A foot point somewhere in the lower part of the view.
            let v0 = cam.horizon_row().max(0.0);
            let v_foot = rng.random_range(v0 + 5.0..h);
            let Ok(z) = cam.distance_of_bottom_row(v_foot) else {
                continue;
            };
            let u = rng.random_range(0.0..w);
            let x = (u - 0.5 * w) * z / f; // approximate lateral position
            let Ok(foot) = cam.project(DVec3::new(x, base, -z)) else {
                continue;
            };
            let Ok(head) = cam.project(DVec3::new(x, base + height, -z)) else {
                continue;
            };
            let bh = foot.y - head.y;
            if bh < MIN_BOX_PX {
                continue;
            }
            let width = if is_car {
                CAR_ASPECT * bh
            } else {
                PERSON_ASPECT * bh
            };
            let mut y1 = head.y + noise.sample(rng) * bh;
            let mut y2 = foot.y + noise.sample(rng) * bh;
            let mut x1 = foot.x - 0.5 * width;
            let mut x2 = foot.x + 0.5 * width;
            if !is_car && art != Artefacts::default() {
                // Detector artefacts (drawn only when enabled, so that the benchmark's scenes do
                // not depend on them).
                let mut b = [x1, y1, x2, y2];
                person_artefacts(rng, &cam, art, &person, (x, z, bh), &mut b)?;
                [x1, y1, x2, y2] = b;
            }
            if y1 < 0.0 || y2 > h || x1 < 0.0 || x2 > w || y2 <= y1 {
                continue;
            }
            let class = if is_car {
                ObjectClass::Car
            } else {
                ObjectClass::Person
            };
            objects.push(Object::new(class, [x1, y1, x2, y2]));
            true_heights.push(height);
        }
        if !objects.is_empty() {
            return Ok(Scene {
                camera: cam,
                objects,
                true_heights,
            });
        }
    }
}

/// One object's class, true height and height above the ground: a car with probability
/// `car_share`, else a person, each from its class prior; with probability `outlier_rate` an
/// outlier (sitting, a child, or standing on something).
fn draw_object(
    rng: &mut impl Rng,
    car_share: f64,
    outlier_rate: f64,
    person: &Normal<f64>,
    car: &Normal<f64>,
) -> (bool, f64, f64) {
    let is_car = rng.random_bool(car_share);
    let mut height = if is_car {
        car.sample(rng)
    } else {
        person.sample(rng)
    };
    let mut base = 0.0;
    if rng.random_bool(outlier_rate) {
        match rng.random_range(0..3) {
            0 => height *= rng.random_range(SITTING_SCALE),
            1 if !is_car => height = rng.random_range(CHILD_HEIGHT_M),
            _ => base = rng.random_range(OFF_GROUND_M),
        }
    }
    (is_car, height, base)
}

/// The person artefacts of [`Artefacts`] applied to box `b` (`[x1, y1, x2, y2]`) of a person at
/// lateral `x`, depth `z`, box height `bh` (head cut, frame cut, merged neighbour).
fn person_artefacts(
    rng: &mut impl Rng,
    cam: &Camera,
    art: Artefacts,
    person: &Normal<f64>,
    (x, z, bh): (f64, f64, f64),
    b: &mut [f64; 4],
) -> Result<()> {
    let h = cam.height;
    let [mut x1, mut y1, mut x2, mut y2] = *b;
    if rng.random_bool(art.head_cut) {
        y1 += rng.random_range(HEAD_CUT_FRAC) * bh;
    }
    if rng.random_bool(art.frame_cut) {
        // Move the person down so that part of it is below the frame, cut at the edge.
        let shift = h + rng.random_range(FRAME_CUT_FRAC) * bh - y2;
        if shift > 0.0 {
            y1 += shift;
            y2 = h;
        }
    }
    if rng.random_bool(art.merged) {
        let dz = rng.random_range(MERGE_DEPTH);
        let dx = rng.random_range(MERGE_OFFSET_M) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let h2 = person.sample(rng);
        if let (Ok(f2), Ok(t2)) = (
            cam.project(DVec3::new(x + dx, 0.0, -z * dz)),
            cam.project(DVec3::new(x + dx, h2, -z * dz)),
        ) {
            let w2 = PERSON_ASPECT * (f2.y - t2.y);
            y1 = y1.min(t2.y);
            y2 = y2.max(f2.y).min(h);
            x1 = x1.min(f2.x - 0.5 * w2);
            x2 = x2.max(f2.x + 0.5 * w2);
        }
    }
    *b = [x1, y1, x2, y2];
    Ok(())
}

/// A log-uniform draw in `[lo, hi)`.
fn log_uniform(rng: &mut impl Rng, (lo, hi): (f64, f64)) -> f64 {
    rng.random_range(lo.ln()..hi.ln()).exp()
}

/// The image box `[x1, y1, x2, y2]` of a car as a 3-D box (footprint centre at lateral `x`, depth
/// `z`, bottom `base` m above the ground, height `height`, random footprint and yaw): the bounds
/// of its eight projected corners. `None` when a corner is behind the camera.
fn car_box(
    rng: &mut impl Rng,
    cam: &Camera,
    (x, z): (f64, f64),
    base: f64,
    height: f64,
) -> Option<[f64; 4]> {
    let (len, wid) = (
        rng.random_range(CAR_LENGTH_M),
        rng.random_range(CAR_WIDTH_M),
    );
    let yaw = rng.random_range(0.0..std::f64::consts::TAU);
    let (s, c) = yaw.sin_cos();
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for (dl, dw) in [(0.5, 0.5), (0.5, -0.5), (-0.5, 0.5), (-0.5, -0.5)] {
        let (ox, oz) = (dl * len * c - dw * wid * s, dl * len * s + dw * wid * c);
        for y in [base, base + height] {
            let p = cam.project(DVec3::new(x + ox, y, -(z + oz))).ok()?;
            b = [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)];
        }
    }
    Some(b)
}

/// [`sample_scene`] under [`Realism`] (see the module doc).
fn sample_realistic(rng: &mut impl Rng, cfg: &SceneConfig, r: &Realism) -> Result<Scene> {
    let person = normal(PERSON_HEIGHT_PRIOR.mean, PERSON_HEIGHT_PRIOR.sigma)?;
    let car = normal(CAR_HEIGHT_PRIOR.mean, CAR_HEIGHT_PRIOR.sigma)?;
    let unit = normal(0.0, 1.0)?;
    let art = cfg.artefacts;
    loop {
        let h = log_uniform(rng, r.image_height_px).round();
        let w = (h * log_uniform(rng, r.aspect)).round();
        let h_cam = if rng.random_bool(r.street_share) {
            rng.random_range(r.street_height_m.0..r.street_height_m.1)
        } else {
            log_uniform(rng, r.camera_height_m)
        };
        let pitch = rng.random_range(PITCH_RANGE_DEG).to_radians();
        let vfov = rng.random_range(VFOV_RANGE_DEG).to_radians();
        let f = camera::focal_from_vfov(vfov, h)?;
        let off = r.principal_offset * h;
        let pp = DVec2::new(
            0.5 * w + rng.random_range(-off..=off),
            0.5 * h + rng.random_range(-off..=off),
        );
        let cam = Camera::with_principal_point(w, h, f, pp, pitch, 0.0, h_cam)?;
        if cam.horizon_row() > h - MIN_GROUND_PX {
            continue; // almost no ground in view
        }
        let n = if rng.random_bool(r.few_objects_share) {
            rng.random_range(FEW_OBJECTS)
        } else {
            rng.random_range(OBJECTS_PER_SCENE)
        };
        let car_share = rng.random_range(r.car_share.0..r.car_share.1);
        let noise_frac = cfg.noise_frac * log_uniform(rng, r.noise_scale);
        let outlier_rate = rng.random_range(OUTLIER_RATE);
        let mut objects = Vec::new();
        let mut true_heights = Vec::new();
        let mut tries = 0;
        while objects.len() < n && tries < PLACEMENT_TRIES {
            tries += 1;
            let (is_car, height, base) = draw_object(rng, car_share, outlier_rate, &person, &car);
            let v0 = cam.horizon_row().max(0.0);
            let v_foot = rng.random_range(v0 + 5.0..h);
            let Ok(z) = cam.distance_of_bottom_row(v_foot) else {
                continue;
            };
            let x = (rng.random_range(0.0..w) - pp.x) * z / f; // approximate lateral position
            let mut b = if is_car {
                let Some(b) = car_box(rng, &cam, (x, z), base, height) else {
                    continue;
                };
                b
            } else {
                let (Ok(foot), Ok(head)) = (
                    cam.project(DVec3::new(x, base, -z)),
                    cam.project(DVec3::new(x, base + height, -z)),
                ) else {
                    continue;
                };
                let half = 0.5 * PERSON_ASPECT * (foot.y - head.y);
                [foot.x - half, head.y, foot.x + half, foot.y]
            };
            let bh = b[3] - b[1];
            if bh < MIN_BOX_PX {
                continue;
            }
            let sigma = noise_frac * bh + r.noise_floor_px;
            for e in &mut b {
                *e += sigma * unit.sample(rng);
            }
            if !is_car && art != Artefacts::default() {
                person_artefacts(rng, &cam, art, &person, (x, z, bh), &mut b)?;
            }
            if (b[0] < 0.0 || b[2] > w) && rng.random_bool(r.truncated) {
                // Cut by the left/right edge of the frame (still detected).
                b[0] = b[0].max(0.0);
                b[2] = b[2].min(w);
            }
            if b[1] < 0.0 || b[3] > h || b[0] < 0.0 || b[2] > w || b[3] <= b[1] || b[2] <= b[0] {
                continue;
            }
            let class = if is_car {
                ObjectClass::Car
            } else {
                ObjectClass::Person
            };
            objects.push(Object::new(class, b));
            true_heights.push(height);
        }
        if !objects.is_empty() {
            return Ok(Scene {
                camera: cam,
                objects,
                true_heights,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_reproducible_and_inside_the_frame() {
        let cfg = SceneConfig {
            artefacts: Artefacts::TRAINING,
            ..Default::default()
        };
        let a: Vec<Scene> = {
            let mut rng = training_rng(3);
            (0..50)
                .map(|_| sample_scene(&mut rng, &cfg).unwrap())
                .collect()
        };
        let mut rng = training_rng(3);
        for s in &a {
            let t = sample_scene(&mut rng, &cfg).unwrap();
            assert_eq!(s.camera, t.camera);
            assert_eq!(s.objects, t.objects);
            assert!(!s.objects.is_empty() && s.objects.len() <= 12);
            for o in &s.objects {
                o.validate(cfg.width, cfg.height).unwrap();
            }
            let hc = s.camera.height_m;
            assert!(CAMERA_HEIGHT_RANGE_M.contains(&hc));
        }
        // Training and held-out streams differ.
        let mut held = held_out_rng(3).unwrap();
        let b = sample_scene(&mut held, &cfg).unwrap();
        assert_ne!(a[0].camera, b.camera);
        assert!(held_out_rng(TRAINING_SEED_OFFSET).is_err());
    }
}
