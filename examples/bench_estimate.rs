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
//!
//! The scenes come from `svm_insert::estimate::synth` with a held-out seed (default 2020; the
//! training of the learned cascade draws only seeds from `synth::TRAINING_SEED_OFFSET` up). Rows
//! SN-L1 and SN-L3 are the learned cascade (`--method learned-l1` / `learned`) with the weights
//! embedded in the binary (or `--model FILE`); where the horizon/focal are unknown it gets the MAP
//! estimator's horizon and focal, as `--method learned` does.

use std::time::Instant;

use svm_insert::estimate::learned::{self, ScaleNet, Variant};
use svm_insert::estimate::synth::{self, Scene, SceneConfig};
use svm_insert::estimate::{self, CameraKnowledge, EstimateOptions, Knowledge, Method, Source};
use svm_insert::objects::ObjectClass;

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
    let mut model = None;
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
            "--model" => {
                model = Some(std::path::PathBuf::from(&args[i + 1]));
                i += 1;
            }
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
        i += 1;
    }
    let mut rng = synth::held_out_rng(seed).expect("a held-out seed");
    let cfg = SceneConfig::default();
    let scenes: Vec<Scene> = (0..scenes_n)
        .map(|_| synth::sample_scene(&mut rng, &cfg).expect("scene"))
        .collect();
    let net = match &model {
        Some(p) => ScaleNet::load(p),
        None => ScaleNet::embedded(),
    }
    .expect("ScaleNet weights");
    let (w, h) = (cfg.width, cfg.height);
    let n_obj: usize = scenes.iter().map(|s| s.objects.len()).sum();
    println!(
        "bench_estimate: {} scenes (seed {seed}), {} objects, image {w}×{h}, box noise {:.0} % of box height",
        scenes.len(),
        n_obj,
        cfg.noise_frac * 100.0
    );
    let methods = [
        Method::FixedHeight,
        Method::Hoiem,
        Method::Map,
        Method::LearnedL1,
        Method::Learned,
    ];
    for case in [Case::Given, Case::HorizonUnknown, Case::BothUnknown] {
        println!("\n## {}\n", case.name());
        println!(
            "| method | E_hobj m (mean / std / med) | L_vt (mean / std / med) | E_hcam m (mean / std / med) | E_hcam/h med | ≥3 people: E_hcam/h med | horizon err px med | vfov err ° med | µs/scene |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
        let mut per_method = Vec::new();
        for method in methods {
            let st = run(&scenes, case, method, &net);
            let (a, b, c) = summary(&st.e_hobj);
            let (d, e, f) = summary(&st.l_vt);
            let (g, h, k) = summary(&st.e_hcam);
            println!(
                "| {}{} | {a:.3} / {b:.3} / {c:.3} | {d:.3} / {e:.3} / {f:.3} | {g:.3} / {h:.3} / {k:.3} | {:.1} % | {:.1} % (n={}) | {:.1} | {:.1} | {:.1} |",
                row_name(method),
                note(&st),
                100.0 * median(&st.e_rel),
                100.0 * median(&st.e_rel_3p),
                st.e_rel_3p.len(),
                median(&st.e_horizon_px),
                median(&st.e_vfov_deg),
                median(&st.micros),
            );
            per_method.push((method, st.e_rel));
        }
        paired(&per_method);
    }
}

/// Paired comparison of each learned variant with `map` on the same scenes: the share of scenes
/// where its relative camera-height error is smaller (with the sign test's z: |z| > 1.96 is
/// significant at 5 %), and the mean of the paired difference.
fn paired(per_method: &[(Method, Vec<f64>)]) {
    let Some((_, map)) = per_method.iter().find(|(m, _)| *m == Method::Map) else {
        return;
    };
    for (m, e) in per_method {
        if !matches!(m, Method::Learned | Method::LearnedL1) || e.len() != map.len() {
            continue;
        }
        let (mut wins, mut losses, mut diff) = (0usize, 0usize, 0.0);
        for (a, b) in e.iter().zip(map) {
            if a < b {
                wins += 1;
            } else if a > b {
                losses += 1;
            }
            diff += a - b;
        }
        let n = (wins + losses).max(1) as f64;
        let z = (wins as f64 - 0.5 * n) / (0.25 * n).sqrt();
        println!(
            "\n{} vs map, paired over {} scenes: smaller E_hcam/h in {:.1} % of them (sign test z = {z:.2}), mean difference {:+.2} points",
            row_name(*m),
            e.len(),
            100.0 * wins as f64 / n,
            100.0 * diff / e.len().max(1) as f64
        );
    }
}

fn row_name(m: Method) -> &'static str {
    match m {
        Method::LearnedL1 => "SN-L1 (learned-l1)",
        Method::Learned => "SN-L3 (learned)",
        _ => m.name(),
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

fn run(scenes: &[Scene], case: Case, method: Method, net: &ScaleNet) -> Stats {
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
        let (w, h) = (s.camera.width, s.camera.height);
        let r = match method {
            Method::Learned | Method::LearnedL1 => {
                let v = if method == Method::Learned {
                    Variant::L3
                } else {
                    Variant::L1
                };
                learned::estimate_learned(net, v, w, h, &s.objects, &known, &opts)
            }
            _ => estimate::estimate(w, h, &s.objects, &known, &opts),
        };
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
