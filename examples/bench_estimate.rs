//! Accuracy and speed of the metric estimator on seeded synthetic scenes (issue: the estimator).
//!
//! `cargo run --release --example bench_estimate [-- --scenes N --seed S]`
//!
//! Scenes follow the image-formation model of `svm_insert::camera`: camera height U(0.5, 5) m,
//! pitch U(−30°, 30°), vfov U(25°, 90°), 1–12 objects (80 % people from N(1.70, 0.09), 20 % cars
//! from N(1.59, 0.21)), box edges perturbed by N(0, 2 % of the box height), and 10–20 % outliers
//! per scene (sitting people at 0.5–0.75 of their height, children 0.9–1.35 m, objects standing
//! 0.2–0.6 m off the ground). Prints the paper's Table-3 metrics (E_hobj, L_vt, E_hcam: mean / std /
//! median) per method and case, plus the relative camera-height error and the time per scene.

use std::time::Instant;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use svm_insert::camera::{self, Camera};
use svm_insert::estimate::{
    self, CameraKnowledge, EstimateOptions, Knowledge, Method, Source, CAR_HEIGHT_PRIOR,
    PERSON_HEIGHT_PRIOR,
};
use svm_insert::objects::{Object, ObjectClass};

const W: f64 = 1920.0;
const H: f64 = 1080.0;
/// Box-edge noise of the simulated detector (fraction of box height).
const NOISE_FRAC: f64 = 0.02;
/// Smallest box height kept (pixels): detectors miss smaller people.
const MIN_BOX_PX: f64 = 20.0;

struct Scene {
    camera: Camera,
    objects: Vec<Object>,
    true_heights: Vec<f64>,
}

fn sample_scene(rng: &mut impl Rng) -> Scene {
    loop {
        let h_cam = rng.random_range(0.5..5.0);
        let pitch = rng.random_range(-30.0f64..30.0).to_radians();
        let vfov = rng.random_range(25.0f64..90.0).to_radians();
        let f = camera::focal_from_vfov(vfov, H).expect("valid vfov");
        let cam = Camera::new(W, H, f, pitch, 0.0, h_cam).expect("valid camera");
        if cam.horizon_row() > H - 40.0 {
            continue; // almost no ground in view
        }
        let n = rng.random_range(1..=12);
        let outlier_rate = rng.random_range(0.10..0.20);
        let mut objects = Vec::new();
        let mut true_heights = Vec::new();
        let person = Normal::new(PERSON_HEIGHT_PRIOR.mean, PERSON_HEIGHT_PRIOR.sigma).unwrap();
        let car = Normal::new(CAR_HEIGHT_PRIOR.mean, CAR_HEIGHT_PRIOR.sigma).unwrap();
        let noise = Normal::new(0.0, NOISE_FRAC).unwrap();
        let mut tries = 0;
        while objects.len() < n && tries < 200 {
            tries += 1;
            let is_car = rng.random_bool(0.2);
            let mut height = if is_car {
                car.sample(rng)
            } else {
                person.sample(rng)
            };
            let mut base = 0.0;
            if rng.random_bool(outlier_rate) {
                match rng.random_range(0..3) {
                    0 => height *= rng.random_range(0.5..0.75), // sitting
                    1 if !is_car => height = rng.random_range(0.9..1.35), // child
                    _ => base = rng.random_range(0.2..0.6),     // off the ground
                }
            }
            // A foot point somewhere in the lower part of the view.
            let v0 = cam.horizon_row().max(0.0);
            let v_foot = rng.random_range(v0 + 5.0..H);
            let Ok(z) = cam.distance_of_bottom_row(v_foot) else {
                continue;
            };
            let u = rng.random_range(0.0..W);
            let x = (u - 0.5 * W) * z / f; // approximate lateral position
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
            let width = if is_car { 2.4 * bh } else { 0.4 * bh };
            let y1 = head.y + noise.sample(rng) * bh;
            let y2 = foot.y + noise.sample(rng) * bh;
            let x1 = foot.x - 0.5 * width;
            let x2 = foot.x + 0.5 * width;
            if y1 < 0.0 || y2 > H || x1 < 0.0 || x2 > W || y2 <= y1 {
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
            return Scene {
                camera: cam,
                objects,
                true_heights,
            };
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Case {
    Given,
    HorizonUnknown,
    BothUnknown,
}

impl Case {
    fn name(self) -> &'static str {
        match self {
            Case::Given => "horizon and focal given",
            Case::HorizonUnknown => "focal given, horizon unknown",
            Case::BothUnknown => "horizon and focal unknown",
        }
    }
}

#[derive(Default)]
struct Stats {
    e_hobj: Vec<f64>,
    l_vt: Vec<f64>,
    e_hcam: Vec<f64>,
    e_rel: Vec<f64>,
    e_rel_3p: Vec<f64>,
    e_horizon_px: Vec<f64>,
    e_vfov_deg: Vec<f64>,
    micros: Vec<f64>,
    failures: usize,
    unplaced: usize,
}

fn summary(v: &[f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    (mean, std, median(v))
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

fn main() {
    let mut scenes_n = 2000usize;
    let mut seed = 2020u64;
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--scenes" => {
                scenes_n = args[i + 1].parse().expect("--scenes N");
                i += 1;
            }
            "--seed" => {
                seed = args[i + 1].parse().expect("--seed S");
                i += 1;
            }
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
        i += 1;
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let scenes: Vec<Scene> = (0..scenes_n).map(|_| sample_scene(&mut rng)).collect();
    let n_obj: usize = scenes.iter().map(|s| s.objects.len()).sum();
    println!(
        "bench_estimate: {} scenes (seed {seed}), {} objects, image {W}×{H}, box noise {:.0} % of box height",
        scenes.len(),
        n_obj,
        NOISE_FRAC * 100.0
    );
    let methods = [Method::FixedHeight, Method::Hoiem, Method::Map];
    for case in [Case::Given, Case::HorizonUnknown, Case::BothUnknown] {
        println!("\n## {}\n", case.name());
        println!(
            "| method | E_hobj m (mean / std / med) | L_vt (mean / std / med) | E_hcam m (mean / std / med) | E_hcam/h med | ≥3 people: E_hcam/h med | horizon err px med | vfov err ° med | µs/scene |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
        for method in methods {
            let st = run(&scenes, case, method);
            let (a, b, c) = summary(&st.e_hobj);
            let (d, e, f) = summary(&st.l_vt);
            let (g, h, k) = summary(&st.e_hcam);
            println!(
                "| {}{} | {a:.3} / {b:.3} / {c:.3} | {d:.3} / {e:.3} / {f:.3} | {g:.3} / {h:.3} / {k:.3} | {:.1} % | {:.1} % (n={}) | {:.1} | {:.1} | {:.1} |",
                method.name(),
                note(&st),
                100.0 * median(&st.e_rel),
                100.0 * median(&st.e_rel_3p),
                st.e_rel_3p.len(),
                median(&st.e_horizon_px),
                median(&st.e_vfov_deg),
                median(&st.micros),
            );
        }
    }
}

fn note(st: &Stats) -> String {
    let mut parts = Vec::new();
    if st.failures > 0 {
        parts.push(format!("{} scenes failed", st.failures));
    }
    if st.unplaced > 0 {
        parts.push(format!("{} objects unplaced", st.unplaced));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!(" ({})", parts.join(", "))
    }
}

fn run(scenes: &[Scene], case: Case, method: Method) -> Stats {
    let mut st = Stats::default();
    let opts = EstimateOptions {
        method,
        ..Default::default()
    };
    for s in scenes {
        let fixed = |v: f64| Knowledge::Fixed {
            value: v,
            source: Source::User,
        };
        let known = CameraKnowledge {
            pitch: if case == Case::Given {
                fixed(s.camera.pitch)
            } else {
                Knowledge::Unknown
            },
            roll: fixed(0.0),
            focal_px: if case == Case::BothUnknown {
                Knowledge::Unknown
            } else {
                fixed(s.camera.focal_px)
            },
            height_m: Knowledge::Unknown,
            principal_point: None,
            horizon_row: None,
        };
        let t0 = Instant::now();
        let r = estimate::estimate(W, H, &s.objects, &known, &opts);
        st.micros.push(t0.elapsed().as_secs_f64() * 1e6);
        let Ok(e) = r else {
            st.failures += 1;
            continue;
        };
        let c = e.camera.camera;
        // Objects the camera cannot place (box bottom above its horizon) have no height; they are
        // counted apart and left out of E_hobj and L_vt.
        let ok: Vec<usize> = (0..s.objects.len())
            .filter(|&i| {
                e.objects[i].height_m.is_finite() && e.objects[i].reprojected_top_px.is_finite()
            })
            .collect();
        st.unplaced += s.objects.len() - ok.len();
        let pick = |f: &dyn Fn(usize) -> f64| ok.iter().map(|&i| f(i)).collect::<Vec<f64>>();
        let est_h = pick(&|i| e.objects[i].height_m);
        let true_h = pick(&|i| s.true_heights[i]);
        let tops = pick(&|i| s.objects[i].top());
        let rep = pick(&|i| e.objects[i].reprojected_top_px);
        let bh = pick(&|i| s.objects[i].box_height());
        if !ok.is_empty() {
            st.e_hobj.push(estimate::e_hobj(&est_h, &true_h));
            st.l_vt.push(estimate::l_vt(&tops, &rep, &bh));
        }
        let err = estimate::e_hcam(c.height_m, s.camera.height_m);
        st.e_hcam.push(err);
        st.e_rel.push(err / s.camera.height_m);
        let people = s
            .objects
            .iter()
            .filter(|o| o.class == ObjectClass::Person)
            .count();
        if people >= 3 {
            st.e_rel_3p.push(err / s.camera.height_m);
        }
        st.e_horizon_px
            .push((c.horizon_row() - s.camera.horizon_row()).abs());
        st.e_vfov_deg
            .push((c.vfov() - s.camera.vfov()).abs().to_degrees());
    }
    st
}
