//! Training the cascade ([`train`]): the per-layer losses ([`evaluate`]), the network's view of
//! the synthetic training scenes ([`scene_input`], [`draw_batch`]), and the provenance a
//! training run writes into the weights' header ([`provenance`]).
//!
//! # Conventions
//! As in [`super`]. Losses are means over the batch: `L_vt` in box heights, the prior term and
//! `|ln h_cam − ln h_true|` as in the module doc of [`super`]; learning rates are Adam's.

use std::collections::BTreeMap;
#[cfg(svm_torch)]
use std::time::Instant;

use glam::DVec2;
use rand::Rng;
use rand_distr::{Distribution, Normal};
#[cfg(svm_torch)]
use tch::nn::{self, OptimizerConfig};
#[cfg(svm_torch)]
use tch::{Device, Kind, Tensor};

#[cfg(svm_torch)]
use super::features::Batch;
use super::features::{ObjectInput, SceneInput};
#[cfg(svm_torch)]
use super::model::{LayerOutput, ScaleNet};
#[cfg(svm_torch)]
use super::{torch, REFINE_LAYERS};
use super::{LearnedError, Result};
use crate::estimate::synth::{self, Artefacts, Realism, Scene, SceneConfig};
use crate::estimate::Priors;
#[cfg(svm_torch)]
use crate::estimate::{DETECTOR_NOISE_FRAC, OUTLIER_PRIOR, OUTLIER_SPAN};
use crate::objects::ObjectClass;

/// Objects per training scene are padded to this (the sampler draws at most 12).
const MAX_OBJECTS: usize = 16;
/// Weight of the height-prior term (ours: prior NLL and L_vt/noise are both in σ units).
#[cfg(svm_torch)]
pub(super) const W_PRIOR: f64 = 1.0;
/// Weight of the supervised `|ln h_cam − ln h_true|` term, divided by the detector noise so that a
/// 2 % camera-height error costs as much as a 1σ box-top residual (ours).
#[cfg(svm_torch)]
pub(super) const W_CAMERA: f64 = 1.0;
/// Weight of the supervised object-height term `|h_obj − h_true| / (noise · μ)` (ours: the
/// synthetic scenes have the true heights; in the same σ units as L_vt, so that the refinement
/// learns how far a real box's top can be trusted instead of fitting every box top).
#[cfg(svm_torch)]
pub(super) const W_OBJECT: f64 = 1.0;
/// Training: share of scenes whose horizon and focal are perturbed, and by how much (std of the
/// horizon in fractions of H; of ln f), so that the network tolerates the error of an estimated
/// horizon/focal (ours: a real photo's calibration misses the horizon by ~10–30 px, 1–5 % of H,
/// and the focal by ~15 %).
const ANGLE_JITTER_SHARE: f64 = 0.7;
const HORIZON_JITTER: f64 = 0.025;
const LN_FOCAL_JITTER: f64 = 0.15;
/// Training: share of scenes in which the network is told the principal point is the image centre
/// (as a photo without calibration data is), whatever the drawn one.
const CENTRED_PP_SHARE: f64 = 0.7;
/// ln(2π)/2.
#[cfg(svm_torch)]
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// Per-layer losses of a batch (means over the batch).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LayerLoss {
    /// The paper's L_vt: mean |v_t − v_t,det| / box height.
    pub l_vt: f64,
    /// Mean robust height-prior NLL of the object heights.
    pub prior: f64,
    /// Mean |ln h_cam − ln h_true| (NaN without the truth).
    pub ln_cam_err: f64,
}

/// Loss tensors of each layer: `(total, L_vt, prior, |Δ ln h|)`.
#[cfg(svm_torch)]
fn layer_losses(b: &Batch, outs: &[LayerOutput]) -> Vec<(Tensor, Tensor, Tensor, Tensor)> {
    let count = b.mask.sum(Kind::Float).clamp_min(1.0);
    let bh = b.box_height();
    let eps = OUTLIER_PRIOR;
    outs.iter()
        .map(|o| {
            let l_vt = ((&o.v_t - &b.v_t).abs() / &bh * &b.mask).sum(Kind::Float) / &count;
            // −ln[(1−ε)·N(h | μ, σ²) + ε·U(0, span·μ)] (constant shifts do not matter).
            let z = (&o.h_obj - &b.mu) / &b.sigma;
            let log_in = -(z.square() * 0.5) - b.sigma.log() - HALF_LN_2PI + (1.0 - eps).ln();
            let log_out = -(&b.mu * OUTLIER_SPAN).log() + eps.ln();
            let nll = -Tensor::stack(&[log_in, log_out.expand_as(&z)], -1).logsumexp([-1], false);
            let prior = (nll * &b.mask).sum(Kind::Float) / &count;
            let cam = match &b.h_true {
                Some(h) => (o.h_cam.log() - h.log()).abs().mean(Kind::Float),
                None => Tensor::zeros([], (Kind::Float, Device::Cpu)),
            };
            let obj = match &b.h_obj_true {
                Some(h) => ((&o.h_obj - h).abs() / &b.mu * &b.mask).sum(Kind::Float) / &count,
                None => Tensor::zeros([], (Kind::Float, Device::Cpu)),
            };
            let total = &l_vt / DETECTOR_NOISE_FRAC
                + &prior * W_PRIOR
                + &cam * (W_CAMERA / DETECTOR_NOISE_FRAC)
                + &obj * (W_OBJECT / DETECTOR_NOISE_FRAC);
            (total, l_vt, prior, cam)
        })
        .collect()
}

/// Per-layer losses of a batch, without gradients.
#[cfg(svm_torch)]
pub fn evaluate(net: &ScaleNet, b: &Batch) -> Result<Vec<LayerLoss>> {
    let _guard = tch::no_grad_guard();
    let outs = net.forward(b, 1 + REFINE_LAYERS);
    layer_losses(b, &outs)
        .into_iter()
        .map(|(_, l, p, c)| {
            Ok(LayerLoss {
                l_vt: l.f_double_value(&[]).map_err(torch("evaluate"))?,
                prior: p.f_double_value(&[]).map_err(torch("evaluate"))?,
                ln_cam_err: if b.h_true.is_some() {
                    c.f_double_value(&[]).map_err(torch("evaluate"))?
                } else {
                    f64::NAN
                },
            })
        })
        .collect()
}

/// The network's view of a synthetic scene under its true camera (or a perturbed one).
pub fn scene_input(scene: &Scene, horizon_shift: f64, focal_scale: f64) -> SceneInput {
    scene_input_with_truth(scene, horizon_shift, focal_scale, false).0
}

/// [`scene_input`] and the true heights of the objects it takes; with `centred`, rows and columns
/// are measured from the image centre instead of the true principal point (an uncalibrated photo).
fn scene_input_with_truth(
    scene: &Scene,
    horizon_shift: f64,
    focal_scale: f64,
    centred: bool,
) -> (SceneInput, Vec<f64>) {
    let cam = &scene.camera;
    let hgt = cam.height;
    let pp = if centred {
        DVec2::new(0.5 * cam.width, 0.5 * hgt)
    } else {
        cam.principal_point
    };
    let focal = cam.focal_px * focal_scale / hgt;
    // Keep the (shifted) horizon row when the focal is perturbed: v0 = −f·tan θ.
    let v0 = (cam.horizon_row() - pp.y) / hgt + horizon_shift;
    let mut s = SceneInput {
        focal,
        tan_pitch: -v0 / focal,
        objects: Vec::new(),
    };
    let mut truth = Vec::new();
    for (o, &h_true) in scene.objects.iter().zip(&scene.true_heights) {
        if !o.usable {
            continue;
        }
        let top = cam.rectify(DVec2::new(o.centre_x(), o.top()));
        let bot = cam.rectify(DVec2::new(o.centre_x(), o.bottom()));
        let (v_t, v_b) = ((top.y - pp.y) / hgt, (bot.y - pp.y) / hgt);
        if !s.takes(v_b, v_t) {
            continue;
        }
        s.objects.push(ObjectInput {
            u_l: (o.bbox[0] - pp.x) / hgt,
            u_r: (o.bbox[2] - pp.x) / hgt,
            v_t,
            v_b,
            prior: Priors::default().of(o.class),
            is_car: o.class == ObjectClass::Car,
        });
        truth.push(h_true);
    }
    (s, truth)
}

/// Scenes drawn for training or evaluation: the network's inputs and the truths.
pub struct Drawn {
    pub inputs: Vec<SceneInput>,
    /// True camera heights (metres).
    pub camera_heights: Vec<f64>,
    /// True heights of each scene's objects, in the order of its inputs (metres).
    pub object_heights: Vec<Vec<f64>>,
}

#[cfg(svm_torch)]
impl Drawn {
    /// The padded batch with both truths.
    pub fn batch(&self) -> Result<Batch> {
        Batch::with_truth(
            &self.inputs,
            Some(&self.camera_heights),
            Some(&self.object_heights),
        )
    }
}

/// Draw `n` scenes with at least one object the network takes, with the angle jitter of training
/// (and the centred principal point) when `jitter` is set.
pub fn draw_batch(rng: &mut impl Rng, cfg: &SceneConfig, n: usize, jitter: bool) -> Result<Drawn> {
    let hz = Normal::new(0.0, HORIZON_JITTER).map_err(|e| LearnedError::Scenes(e.to_string()))?;
    let lf = Normal::new(0.0, LN_FOCAL_JITTER).map_err(|e| LearnedError::Scenes(e.to_string()))?;
    let mut d = Drawn {
        inputs: Vec::with_capacity(n),
        camera_heights: Vec::with_capacity(n),
        object_heights: Vec::with_capacity(n),
    };
    while d.inputs.len() < n {
        let s = synth::sample_scene(rng, cfg).map_err(|e| LearnedError::Scenes(e.to_string()))?;
        let (dh, sf) = if jitter && rng.random_bool(ANGLE_JITTER_SHARE) {
            (hz.sample(rng), lf.sample(rng).exp())
        } else {
            (0.0, 1.0)
        };
        let centred = jitter && cfg.realism.is_some() && rng.random_bool(CENTRED_PP_SHARE);
        let (mut inp, mut truth) = scene_input_with_truth(&s, dh, sf, centred);
        inp.objects.truncate(MAX_OBJECTS);
        truth.truncate(MAX_OBJECTS);
        if inp.objects.is_empty() {
            continue;
        }
        d.inputs.push(inp);
        d.camera_heights.push(s.camera.height_m);
        d.object_heights.push(truth);
    }
    Ok(d)
}

/// The training draw: [`Realism::TRAINING`] and [`Artefacts::TRAINING`] on the default config.
pub fn training_config() -> SceneConfig {
    SceneConfig {
        artefacts: Artefacts::TRAINING,
        realism: Some(Realism::TRAINING),
        ..Default::default()
    }
}

/// Training options.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainOptions {
    /// Training seed (network initialisation and scene stream [`synth::training_rng`]).
    pub seed: u64,
    pub steps: usize,
    /// Scenes per step.
    pub batch: usize,
    /// Peak Adam learning rate (cosine decay to [`LR_FLOOR`] of it).
    pub lr: f64,
    /// Log a line every this many steps (0: never).
    pub log_every: usize,
    /// libtorch intra-op threads (`tch::set_num_threads`, process-wide); 0 leaves libtorch's
    /// default.
    pub threads: usize,
}

/// Final learning rate as a fraction of the peak (ours).
pub const LR_FLOOR: f64 = 0.05;
/// Gradient-norm clip (ours: keeps the first steps stable).
#[cfg(svm_torch)]
const GRAD_CLIP: f64 = 5.0;

impl Default for TrainOptions {
    /// The shipped model's settings (a few minutes on one CPU thread).
    fn default() -> Self {
        Self {
            seed: 1,
            steps: 6000,
            batch: 64,
            lr: 2e-3,
            log_every: 250,
            threads: 0,
        }
    }
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainReport {
    pub steps: usize,
    pub seconds: f64,
    /// Total loss of the first and of the last logged window (mean over the window).
    pub first_loss: f64,
    pub last_loss: f64,
    /// Per-layer losses on a validation batch drawn from the training stream's own seed space.
    pub validation: Vec<LayerLoss>,
    pub parameters: i64,
}

/// Train a cascade from scratch. `log` receives progress lines.
#[cfg(svm_torch)]
pub fn train(opts: &TrainOptions, mut log: impl FnMut(&str)) -> Result<(ScaleNet, TrainReport)> {
    check_options(opts)?;
    if opts.threads > 0 {
        tch::set_num_threads(i32::try_from(opts.threads).unwrap_or(i32::MAX));
    }
    let t0 = Instant::now();
    tch::manual_seed(opts.seed as i64);
    let mut net = ScaleNet::new();
    let mut adam = nn::Adam::default()
        .build(&net.vs, opts.lr)
        .map_err(torch("optimizer"))?;
    let cfg = training_config();
    let mut rng = synth::training_rng(opts.seed);
    // Validation scenes: the training seed space too (seed + 2^20), never a held-out seed.
    let mut vrng = synth::training_rng(opts.seed.wrapping_add(1 << 20));
    let vbatch = draw_batch(&mut vrng, &cfg, 512, true)?.batch()?;
    let window = opts.log_every.clamp(1, opts.steps);
    let (mut first, mut acc, mut acc_n, mut last) = (f64::NAN, 0.0, 0usize, f64::NAN);
    for step in 0..opts.steps {
        let frac = step as f64 / opts.steps as f64;
        let lr = opts.lr
            * (LR_FLOOR + (1.0 - LR_FLOOR) * 0.5 * (1.0 + (std::f64::consts::PI * frac).cos()));
        adam.set_lr(lr);
        let b = draw_batch(&mut rng, &cfg, opts.batch, true)?.batch()?;
        let outs = net.forward(&b, 1 + REFINE_LAYERS);
        let losses = layer_losses(&b, &outs);
        let total = losses
            .iter()
            .fold(Tensor::zeros([], (Kind::Float, Device::Cpu)), |acc, l| {
                acc + &l.0
            });
        adam.backward_step_clip_norm(&total, GRAD_CLIP);
        acc += total.f_double_value(&[]).map_err(torch("train"))?;
        acc_n += 1;
        if acc_n == window || step + 1 == opts.steps {
            let mean = acc / acc_n as f64;
            if first.is_nan() {
                first = mean;
            }
            last = mean;
            if opts.log_every > 0 {
                log(&format!(
                    "step {:>6}/{}  loss {mean:.3}  lr {lr:.2e}  {:.0} s",
                    step + 1,
                    opts.steps,
                    t0.elapsed().as_secs_f64()
                ));
            }
            acc = 0.0;
            acc_n = 0;
        }
    }
    let validation = evaluate(&net, &vbatch)?;
    let report = TrainReport {
        steps: opts.steps,
        seconds: t0.elapsed().as_secs_f64(),
        first_loss: first,
        last_loss: last,
        validation,
        parameters: net.parameter_count(),
    };
    net.provenance = provenance(opts, &report, "");
    Ok((net, report))
}

/// The training options' checks (before any work, on either side of the plugin).
pub fn check_options(opts: &TrainOptions) -> Result<()> {
    if opts.steps == 0 || opts.batch == 0 || !(opts.lr.is_finite() && opts.lr > 0.0) {
        return Err(LearnedError::Options(format!(
            "steps {}, batch {}, lr {} must be positive",
            opts.steps, opts.batch, opts.lr
        )));
    }
    Ok(())
}

/// Header fields recording a training run.
pub fn provenance(opts: &TrainOptions, r: &TrainReport, command: &str) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("command".into(), command.to_string());
    m.insert("seed".into(), opts.seed.to_string());
    m.insert("steps".into(), opts.steps.to_string());
    m.insert("batch".into(), opts.batch.to_string());
    m.insert("lr".into(), opts.lr.to_string());
    m.insert("train_seconds".into(), format!("{:.0}", r.seconds));
    m.insert("final_loss".into(), format!("{:.4}", r.last_loss));
    let per: Vec<String> = r
        .validation
        .iter()
        .map(|l| {
            format!(
                "L_vt {:.4} prior {:.3} |dln h| {:.4}",
                l.l_vt, l.prior, l.ln_cam_err
            )
        })
        .collect();
    m.insert("validation".into(), per.join("; "));
    m
}
