//! Training the cascade ([`train`]): the per-layer losses ([`evaluate`]), the network's view of
//! the synthetic training scenes ([`scene_input`], [`draw_batch`]), and the provenance a
//! training run writes into the weights' header ([`provenance`]).
//!
//! # Conventions
//! As in [`super`]. Losses are means over the batch: `L_vt` in box heights, the prior term and
//! `|ln h_cam − ln h_true|` as in the module doc of [`super`]; learning rates are Adam's.

use std::collections::BTreeMap;
use std::time::Instant;

use glam::DVec2;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use super::features::{Batch, ObjectInput, SceneInput};
use super::model::{LayerOutput, ScaleNet, REFINE_LAYERS};
use super::{torch, LearnedError, Result};
use crate::estimate::synth::{self, Artefacts, Scene, SceneConfig};
use crate::estimate::{Priors, DETECTOR_NOISE_FRAC, OUTLIER_PRIOR, OUTLIER_SPAN};
use crate::objects::ObjectClass;

/// Objects per training scene are padded to this (the sampler draws at most 12).
const MAX_OBJECTS: usize = 16;
/// Weight of the height-prior term (ours: prior NLL and L_vt/noise are both in σ units).
pub(super) const W_PRIOR: f64 = 1.0;
/// Weight of the supervised `|ln h_cam − ln h_true|` term, divided by the detector noise so that a
/// 2 % camera-height error costs as much as a 1σ box-top residual (ours).
pub(super) const W_CAMERA: f64 = 1.0;
/// Training: share of scenes whose horizon and focal are perturbed, and by how much (std of the
/// horizon in fractions of H; of ln f), so that the network tolerates the error of an estimated
/// horizon/focal (ours: the estimator's median horizon error is ~1 % of H when it is unknown).
const ANGLE_JITTER_SHARE: f64 = 0.5;
const HORIZON_JITTER: f64 = 0.01;
const LN_FOCAL_JITTER: f64 = 0.05;
/// ln(2π)/2.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// Per-layer losses of a batch (means over the batch).
#[derive(Debug, Clone, PartialEq)]
pub struct LayerLoss {
    /// The paper's L_vt: mean |v_t − v_t,det| / box height.
    pub l_vt: f64,
    /// Mean robust height-prior NLL of the object heights.
    pub prior: f64,
    /// Mean |ln h_cam − ln h_true| (NaN without the truth).
    pub ln_cam_err: f64,
}

/// Loss tensors of each layer: `(total, L_vt, prior, |Δ ln h|)`.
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
            let total = &l_vt / DETECTOR_NOISE_FRAC
                + &prior * W_PRIOR
                + &cam * (W_CAMERA / DETECTOR_NOISE_FRAC);
            (total, l_vt, prior, cam)
        })
        .collect()
}

/// Per-layer losses of a batch, without gradients.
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
    let cam = &scene.camera;
    let hgt = cam.height;
    let pp = cam.principal_point;
    let focal = cam.focal_px * focal_scale / hgt;
    // Keep the (shifted) horizon row when the focal is perturbed: v0 = −f·tan θ.
    let v0 = (cam.horizon_row() - pp.y) / hgt + horizon_shift;
    let mut s = SceneInput {
        focal,
        tan_pitch: -v0 / focal,
        objects: Vec::new(),
    };
    for o in &scene.objects {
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
    }
    s
}

/// Draw `n` scenes with at least one object the network takes, with the angle jitter of training
/// when `jitter` is set: (inputs, true camera heights).
pub fn draw_batch(
    rng: &mut impl Rng,
    cfg: &SceneConfig,
    n: usize,
    jitter: bool,
) -> Result<(Vec<SceneInput>, Vec<f64>)> {
    let hz = Normal::new(0.0, HORIZON_JITTER).map_err(|e| LearnedError::Scenes(e.to_string()))?;
    let lf = Normal::new(0.0, LN_FOCAL_JITTER).map_err(|e| LearnedError::Scenes(e.to_string()))?;
    let mut inputs = Vec::with_capacity(n);
    let mut heights = Vec::with_capacity(n);
    while inputs.len() < n {
        let s = synth::sample_scene(rng, cfg).map_err(|e| LearnedError::Scenes(e.to_string()))?;
        let (dh, sf) = if jitter && rng.random_bool(ANGLE_JITTER_SHARE) {
            (hz.sample(rng), lf.sample(rng).exp())
        } else {
            (0.0, 1.0)
        };
        let mut inp = scene_input(&s, dh, sf);
        inp.objects.truncate(MAX_OBJECTS);
        if inp.objects.is_empty() {
            continue;
        }
        inputs.push(inp);
        heights.push(s.camera.height_m);
    }
    Ok((inputs, heights))
}

/// Training options.
#[derive(Debug, Clone, PartialEq)]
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
}

/// Final learning rate as a fraction of the peak (ours).
pub const LR_FLOOR: f64 = 0.05;
/// Gradient-norm clip (ours: keeps the first steps stable).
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
        }
    }
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq)]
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
pub fn train(opts: &TrainOptions, mut log: impl FnMut(&str)) -> Result<(ScaleNet, TrainReport)> {
    if opts.steps == 0 || opts.batch == 0 || !(opts.lr.is_finite() && opts.lr > 0.0) {
        return Err(LearnedError::Options(format!(
            "steps {}, batch {}, lr {} must be positive",
            opts.steps, opts.batch, opts.lr
        )));
    }
    let t0 = Instant::now();
    tch::manual_seed(opts.seed as i64);
    let mut net = ScaleNet::new();
    let mut adam = nn::Adam::default()
        .build(&net.vs, opts.lr)
        .map_err(torch("optimizer"))?;
    let cfg = SceneConfig {
        artefacts: Artefacts::TRAINING,
        ..Default::default()
    };
    let mut rng = synth::training_rng(opts.seed);
    // Validation scenes: the training seed space too (seed + 2^20), never a held-out seed.
    let mut vrng = synth::training_rng(opts.seed.wrapping_add(1 << 20));
    let (vin, vh) = draw_batch(&mut vrng, &cfg, 512, true)?;
    let vbatch = Batch::new(&vin, Some(&vh))?;
    let window = opts.log_every.clamp(1, opts.steps);
    let (mut first, mut acc, mut acc_n, mut last) = (f64::NAN, 0.0, 0usize, f64::NAN);
    for step in 0..opts.steps {
        let frac = step as f64 / opts.steps as f64;
        let lr = opts.lr
            * (LR_FLOOR + (1.0 - LR_FLOOR) * 0.5 * (1.0 + (std::f64::consts::PI * frac).cos()));
        adam.set_lr(lr);
        let (inp, h) = draw_batch(&mut rng, &cfg, opts.batch, true)?;
        let b = Batch::new(&inp, Some(&h))?;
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
