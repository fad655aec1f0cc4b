//! ScaleNet's learned camera-height cascade (Zhu et al., ECCV 2020, Sec. 3.3, Eq. 5–7), in `tch`,
//! trained here on scenes of [`super::synth`].
//!
//! A PointNet-style network: a shared per-object MLP, a symmetric pooling (max and mean over the
//! objects, so any number of people and cars in any order), and heads. Layer 0 predicts the camera
//! height as a distribution over [`CAM_BINS`] bins over 0.5–12 m, equally spaced in ln h
//! (softmax-weighted sum of the bin centres in ln h). Each of the [`REFINE_LAYERS`] refinement layers sees every object's reprojection
//! residual under the previous layer's camera and heights and predicts an update `Δ ln h_cam` (one
//! per scene) and `Δh_obj` (one per object), again as bin distributions over ranges that narrow
//! layer by layer. SN-L1 is layer 0 alone ([`Variant::L1`]); SN-L3 is layer 0 and two refinement
//! layers ([`Variant::L3`]), the same trained network.
//!
//! Training ([`train`]): every layer's output is scored by the box-top reprojection loss `L_vt`
//! (paper Eq. 6, here divided by the detector noise so that it is in σ units), the class height
//! prior on its object heights (paper Eq. 7; here the negative log of the estimator's robust
//! inlier/outlier mixture, so that sitting people are not forced to 1.70 m), and — because the
//! synthetic scenes have it, which COCO did not give the paper — the error of `ln h_cam` against the
//! true camera height and of the object heights against their true heights. The losses of all
//! layers are summed (paper Eq. 5). The training scenes are [`super::synth`]'s with its
//! [`super::synth::Realism`] draw (image sizes, principal points off centre, street and elevated
//! cameras, few objects, cars as 3-D boxes, detector noise and truncation) and horizons/focals
//! perturbed like a real calibration's.
//!
//! # Conventions
//! As in [`crate::camera`]: pixels x right, y down; metres; pitch positive looking down. Boxes are
//! roll-rectified before they enter the network (as in [`super::estimate`]). Inputs are pixel
//! quantities measured from the principal point and divided by the image height `H`, so the network
//! does not depend on the resolution. The horizon `v0` and the focal `f` are inputs (in the paper
//! they come from its calibration network; here from the caller's camera knowledge, see
//! [`estimate_learned`]). Tensors are f32 on the CPU; shapes `[B, N]` are scenes × objects, padded
//! with a mask.
//!
//! # Per-object inputs
//! γ0 = [v0, u_l, u_r, v_t, v_b, v_t − v0, v_b − v0, h_obj] as in the paper (h_obj: the class prior
//! mean), plus f/H, a car flag (the multi-category variant), and ln(v_b − v_t), ln(v_b − v0) (which
//! turn Hoiem's ratio into a sum an MLP finds easily). Refinement layer j adds the residual form:
//! (v_t,j−1 − v_t,det)/box height, h_obj,j−1, h_cam,j−1.
//!
//! # Weights
//! Saved as safetensors with a header (`__metadata__`): [`FORMAT`], [`FORMAT_VERSION`], the shape
//! constants, and the command, seed and losses of the training run. Loading checks the header and
//! every tensor's shape ([`LearnedError::Header`], [`LearnedError::Shape`]). The default weights
//! (`assets/models/scalenet.safetensors`) are embedded in the binary.
//!
//! Code layout: the inputs and batches in `features.rs`, the network and its weights in
//! `model.rs`, training in `training.rs`; inference ([`estimate_learned`]) here.

mod features;
#[cfg(svm_torch)]
mod model;
pub mod remote;
mod training;

#[cfg(svm_torch)]
use std::cell::RefCell;

use glam::DVec2;
#[cfg(svm_torch)]
use tch::TchError;
use thiserror::Error;

#[cfg(svm_torch)]
pub use features::{reproject_top, Batch};
pub use features::{ObjectInput, SceneInput};
#[cfg(svm_torch)]
pub use model::{LayerOutput, ScaleNet, CAM_BINS, CAM_RANGE_M, DELTA_BINS, FORMAT, FORMAT_VERSION};
#[cfg(not(svm_torch))]
pub use remote::{train, with_embedded, ScaleNet};
pub use training::{
    check_options, draw_batch, provenance, scene_input, training_config, Drawn, LayerLoss,
    TrainOptions, TrainReport, LR_FLOOR,
};
#[cfg(svm_torch)]
pub use training::{evaluate, train};

/// Refinement layers of SN-L3 (the paper's M = 2).
pub const REFINE_LAYERS: usize = 2;

use super::{
    CameraEstimate, CameraKnowledge, Estimate, EstimateOptions, HeightPrior, Knowledge, Method,
    ObjectEstimate, Source, OUTLIER_SPAN, UPRIGHT_STANDING_RATIO,
};
use crate::camera::Camera;
use crate::objects::{Object, ObjectClass};

/// An object counts as an inlier when its posterior inlier probability (class prior against the
/// estimator's outlier model) exceeds this, as in the MAP estimator.
const INLIER_THRESHOLD: f64 = 0.5;

/// Errors of the learned estimator.
#[derive(Debug, Error)]
pub enum LearnedError {
    /// A libtorch operation failed.
    #[error("learned estimator: libtorch error in {what}: {detail}")]
    Torch { what: &'static str, detail: String },
    /// The libtorch plugin could not be loaded, or an operation in it failed (its message).
    #[error(transparent)]
    Plugin(#[from] crate::torch::TorchError),
    /// The weights file is not a safetensors file.
    #[error("{origin}: not a ScaleNet weights file: {why}")]
    Format { origin: String, why: String },
    /// The header does not match this build's network.
    #[error(
        "{origin}: weights header {key} = {found:?}, this build expects {expected:?}; retrain \
         with `svm-insert train-scale` or use the weights shipped with this version"
    )]
    Header {
        origin: String,
        key: String,
        found: String,
        expected: String,
    },
    /// A tensor is missing or has the wrong shape.
    #[error("{origin}: tensor {name}: {why}")]
    Shape {
        origin: String,
        name: String,
        why: String,
    },
    /// Reading or writing the weights failed.
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// Bad training options.
    #[error("training: {0}")]
    Options(String),
    /// The training scenes could not be drawn.
    #[error("training scenes: {0}")]
    Scenes(String),
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, LearnedError>;

#[cfg(svm_torch)]
fn torch(what: &'static str) -> impl FnOnce(TchError) -> LearnedError {
    move |source| LearnedError::Torch {
        what,
        detail: source.to_string(),
    }
}

/// Which layers of the cascade are used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// SN-L1: layer 0 only (camera-height bins, object heights at their class means).
    L1,
    /// SN-L3: layer 0 and both refinement layers.
    L3,
}

impl Variant {
    /// Layers of the cascade evaluated.
    pub fn layers(self) -> usize {
        match self {
            Variant::L1 => 1,
            Variant::L3 => 1 + REFINE_LAYERS,
        }
    }
}

#[cfg(svm_torch)]
thread_local! {
    /// The embedded network, loaded once per thread on first use.
    static EMBEDDED: RefCell<Option<ScaleNet>> = const { RefCell::new(None) };
}

/// Run `f` with the embedded network (loaded on first use in this thread).
#[cfg(svm_torch)]
pub fn with_embedded<R>(f: impl FnOnce(&ScaleNet) -> R) -> Result<R> {
    EMBEDDED.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            *slot = Some(ScaleNet::embedded()?);
        }
        match slot.as_ref() {
            Some(net) => Ok(f(net)),
            None => Err(LearnedError::Format {
                origin: "embedded".into(),
                why: "not loaded".into(),
            }),
        }
    })
}

/// The learned estimate: the camera angles as the MAP estimator finds them from `known` (exactly
/// the given ones when the horizon and focal are given; otherwise its horizon/focal estimate, the
/// same camera knowledge the other methods have), then the camera height and object heights from
/// the network. With a given camera height it is the MAP estimate; a camera-height prior (not a
/// fixed value) is not used by the network. Objects the network does not take (unusable, or the
/// foot within a pixel of the horizon) keep the MAP estimate's height.
pub fn estimate_learned(
    net: &ScaleNet,
    variant: Variant,
    width: f64,
    height: f64,
    objects: &[Object],
    known: &CameraKnowledge,
    opts: &EstimateOptions,
) -> super::Result<Estimate> {
    let method = match variant {
        Variant::L1 => Method::LearnedL1,
        Variant::L3 => Method::Learned,
    };
    let map_opts = EstimateOptions {
        method: Method::Map,
        ..*opts
    };
    let mut map = super::estimate(width, height, objects, known, &map_opts)?;
    map.method = method;
    if matches!(known.height_m, Knowledge::Fixed { .. }) {
        return Ok(map);
    }
    let cam = map.camera.camera;
    let pp = cam.principal_point;
    let mut input = SceneInput {
        focal: cam.focal_px / height,
        tan_pitch: cam.pitch.tan(),
        objects: Vec::new(),
    };
    let mut index = Vec::new();
    for (i, o) in objects.iter().enumerate() {
        if !o.usable {
            continue;
        }
        let top = cam.rectify(DVec2::new(o.centre_x(), o.top()));
        let bot = cam.rectify(DVec2::new(o.centre_x(), o.bottom()));
        let (v_t, v_b) = ((top.y - pp.y) / height, (bot.y - pp.y) / height);
        if !input.takes(v_b, v_t) {
            continue;
        }
        let ratio = o
            .upright_ratio
            .filter(|&r| r < UPRIGHT_STANDING_RATIO)
            .unwrap_or(1.0);
        let base = opts.priors.of(o.class);
        input.objects.push(ObjectInput {
            u_l: (o.bbox[0] - pp.x) / height,
            u_r: (o.bbox[2] - pp.x) / height,
            v_t,
            v_b,
            prior: HeightPrior {
                mean: base.mean * ratio,
                sigma: base.sigma * ratio,
            },
            is_car: o.class == ObjectClass::Car,
        });
        index.push(i);
    }
    if index.is_empty() {
        // Nothing the network can take under these angles: the MAP estimate (from the prior).
        return Ok(map);
    }
    let (h_cam, h_sigma, h_obj) = net.predict(&input, variant.layers())?;
    let camera =
        Camera::with_principal_point(width, height, cam.focal_px, pp, cam.pitch, cam.roll, h_cam)?;
    let mut out = Vec::with_capacity(objects.len());
    for (i, o) in objects.iter().enumerate() {
        let rect_top = camera.rectify(DVec2::new(o.centre_x(), o.top()));
        let rect_bot = camera.rectify(DVec2::new(o.centre_x(), o.bottom()));
        let slot = index.iter().position(|&k| k == i);
        let (hm, inlier_prob, used) = match slot {
            Some(k) => {
                let p = input.objects[k].prior;
                let hm = h_obj[k];
                (hm, inlier_probability(hm, p, opts.outlier_prior), true)
            }
            // Not taken by the network (not usable, or its foot within a pixel of the horizon):
            // the MAP estimator's height for it, as the other methods report.
            None => (
                map.objects.get(i).map_or(f64::NAN, |m| m.height_m),
                0.0,
                false,
            ),
        };
        let distance = camera
            .distance_of_bottom_row(rect_bot.y)
            .unwrap_or(f64::NAN);
        let reprojected = if hm.is_finite() && distance.is_finite() {
            camera
                .row_of_point(distance, hm)
                .map(|v| camera.unrectify(DVec2::new(rect_top.x, v)).y)
                .unwrap_or(f64::NAN)
        } else {
            f64::NAN
        };
        out.push(ObjectEstimate {
            index: i,
            used,
            height_m: hm,
            height_sigma_m: f64::NAN,
            inlier_prob,
            inlier: used && inlier_prob > INLIER_THRESHOLD,
            distance_m: distance,
            reprojected_top_px: reprojected,
            residual_px: reprojected - o.top(),
        });
    }
    Ok(Estimate {
        camera: CameraEstimate {
            camera,
            height_sigma_m: h_sigma,
            height_source: Source::Objects,
            ..map.camera
        },
        objects: out,
        method,
    })
}

#[cfg(svm_torch)]
impl ScaleNet {
    /// The camera height, its standard deviation and the object heights the first `layers`
    /// layers give for one scene.
    pub fn predict(&self, input: &SceneInput, layers: usize) -> Result<(f64, f64, Vec<f64>)> {
        let _guard = tch::no_grad_guard();
        let b = Batch::new(std::slice::from_ref(input), None)?;
        let outs = self.forward(&b, layers);
        let last = outs
            .last()
            .ok_or(LearnedError::Options("no layer".into()))?;
        let h = last
            .h_cam
            .f_double_value(&[0])
            .map_err(torch("inference"))?;
        let s = last
            .h_cam_std
            .f_double_value(&[0])
            .map_err(torch("inference"))?;
        let flat = last.h_obj.f_view([-1]).map_err(torch("inference"))?;
        let objs = Vec::<f32>::try_from(&flat).map_err(torch("inference"))?;
        Ok((h, s, objs.into_iter().map(f64::from).collect()))
    }
}

/// Posterior inlier probability of an object height under the class prior and the outlier model.
fn inlier_probability(h: f64, p: HeightPrior, eps: f64) -> f64 {
    let z = (h - p.mean) / p.sigma;
    let inl = (1.0 - eps) * (-0.5 * z * z).exp() / (p.sigma * (2.0 * std::f64::consts::PI).sqrt());
    let out = if h <= OUTLIER_SPAN * p.mean {
        eps / (OUTLIER_SPAN * p.mean)
    } else {
        0.0
    };
    if inl + out > 0.0 {
        inl / (inl + out)
    } else {
        0.0
    }
}

#[cfg(all(test, svm_torch))]
mod tests {
    use std::collections::{BTreeMap, HashMap};

    use tch::Tensor;

    use super::training::{W_CAMERA, W_PRIOR};
    use super::*;
    use crate::estimate::synth::SceneConfig;
    use crate::estimate::synth::{held_out_rng, training_rng};
    use crate::estimate::CameraKnowledge;
    use crate::estimate::DETECTOR_NOISE_FRAC;

    fn held_out_batch(seed: u64, n: usize) -> Batch {
        let mut rng = held_out_rng(seed).unwrap();
        let d = draw_batch(&mut rng, &SceneConfig::default(), n, false).unwrap();
        Batch::new(&d.inputs, Some(&d.camera_heights)).unwrap()
    }

    fn total(l: &LayerLoss) -> f64 {
        l.l_vt / DETECTOR_NOISE_FRAC
            + W_PRIOR * l.prior
            + W_CAMERA * l.ln_cam_err / DETECTOR_NOISE_FRAC
    }

    #[test]
    fn reprojection_agrees_with_the_camera_model() {
        let (w, h, f) = (1920.0, 1080.0, 900.0);
        let mut checked = 0;
        for pitch in [-0.45f64, -0.1, 0.0, 0.2, 0.5] {
            for h_cam in [0.7, 1.6, 4.0] {
                let cam = Camera::new(w, h, f, pitch, 0.0, h_cam).unwrap();
                for (z, h_obj) in [
                    (3.0, 1.7),
                    (10.0, 1.5),
                    (40.0, 0.5),
                    (2.5, 3.0),
                    (60.0, 1.59),
                ] {
                    let (Ok(v_b), Ok(v_t)) = (cam.row_of_point(z, 0.0), cam.row_of_point(z, h_obj))
                    else {
                        continue;
                    };
                    let d = |x: f64| Tensor::from_slice(&[x]);
                    let got = reproject_top(
                        &d((v_b - 0.5 * h) / h),
                        &d(h_obj),
                        &d(h_cam),
                        &d(f / h),
                        &d(pitch.tan()),
                    );
                    let got = got.double_value(&[0]) * h + 0.5 * h;
                    assert!(
                        (got - v_t).abs() < 1e-6,
                        "pitch {pitch} h {h_cam} z {z}: {got} vs {v_t}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 50, "{checked}");
    }

    #[test]
    fn cascade_reduces_l_vt_layer_by_layer() {
        let net = ScaleNet::embedded().unwrap();
        let l = evaluate(&net, &held_out_batch(11, 400)).unwrap();
        assert_eq!(l.len(), 1 + REFINE_LAYERS);
        for j in 1..l.len() {
            assert!(l[j].l_vt < l[j - 1].l_vt, "layer {j}: {l:?}");
        }
    }

    #[test]
    fn saved_and_reloaded_model_gives_identical_outputs() {
        tch::manual_seed(5);
        let fresh = ScaleNet::new();
        let b = held_out_batch(12, 30);
        for net in [fresh, ScaleNet::embedded().unwrap()] {
            let path = std::env::temp_dir()
                .join(format!("svm-scalenet-{}.safetensors", std::process::id()));
            net.save(
                &path,
                &BTreeMap::from([("seed".to_string(), "5".to_string())]),
            )
            .unwrap();
            let back = ScaleNet::load(&path).unwrap();
            std::fs::remove_file(&path).unwrap();
            assert_eq!(back.provenance.get("seed").map(String::as_str), Some("5"));
            let (x, y) = (net.forward(&b, 3), back.forward(&b, 3));
            for (p, q) in x.iter().zip(&y) {
                assert!(p.h_cam.equal(&q.h_cam) && p.h_obj.equal(&q.h_obj) && p.v_t.equal(&q.v_t));
            }
        }
    }

    #[test]
    fn header_and_shape_mismatches_are_clear_errors() {
        let bytes = ScaleNet::new().to_bytes(&BTreeMap::new()).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let rewrite = |meta: HashMap<String, String>, bad_shape: bool| {
            let tensors: Vec<(String, safetensors::tensor::TensorView)> = st
                .tensors()
                .into_iter()
                .map(|(n, v)| {
                    if bad_shape && n == "l0.cam.fc1.weight" {
                        let half = &v.data()[..v.data().len() / 2];
                        let s = v.shape();
                        let t = safetensors::tensor::TensorView::new(
                            v.dtype(),
                            vec![s[0] / 2, s[1]],
                            half,
                        )
                        .unwrap();
                        (n, t)
                    } else {
                        (n, v)
                    }
                })
                .collect();
            safetensors::serialize(tensors, &Some(meta)).unwrap()
        };
        let mut m = meta.metadata().clone().unwrap();
        m.insert("version".into(), "0".into());
        let e = ScaleNet::from_bytes(&rewrite(m, false), "old.safetensors")
            .err()
            .unwrap();
        assert!(
            matches!(&e, LearnedError::Header { key, .. } if key == "version"),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains("old.safetensors") && msg.contains("train-scale"),
            "{msg}"
        );
        let e = ScaleNet::from_bytes(&rewrite(meta.metadata().clone().unwrap(), true), "x")
            .err()
            .unwrap();
        assert!(
            matches!(&e, LearnedError::Shape { name, .. } if name == "l0.cam.fc1.weight"),
            "{e}"
        );
        assert!(matches!(
            ScaleNet::from_bytes(b"not a model", "y"),
            Err(LearnedError::Format { .. })
        ));
    }

    #[test]
    fn a_few_training_steps_lower_the_loss() {
        let opts = TrainOptions {
            seed: 9,
            steps: 40,
            batch: 32,
            lr: 2e-3,
            log_every: 0,
            threads: 0,
        };
        let (trained, report) = train(&opts, |_| {}).unwrap();
        tch::manual_seed(9);
        let init = ScaleNet::new(); // the initialisation `train` started from
        let d = draw_batch(&mut training_rng(777), &training_config(), 256, false).unwrap();
        let b = d.batch().unwrap();
        let before: f64 = evaluate(&init, &b).unwrap().iter().map(total).sum();
        let after: f64 = evaluate(&trained, &b).unwrap().iter().map(total).sum();
        assert!(after < 0.8 * before, "{before} → {after}");
        assert!(report.last_loss < report.first_loss, "{report:?}");
    }

    #[test]
    fn learned_method_measures_a_clean_scene() {
        let f = crate::camera::focal_from_vfov(55f64.to_radians(), 1080.0).unwrap();
        let cam = Camera::new(1920.0, 1080.0, f, 0.12, 0.0, 2.2).unwrap();
        let objects: Vec<Object> = [(4.0, -1.5), (7.0, 1.0), (11.0, 0.0), (16.0, 2.5)]
            .iter()
            .map(|&(z, x)| {
                let foot = cam.project(glam::DVec3::new(x, 0.0, -z)).unwrap();
                let head = cam.project(glam::DVec3::new(x, 1.7, -z)).unwrap();
                let w = 0.2 * (foot.y - head.y);
                Object::new(
                    ObjectClass::Person,
                    [foot.x - w, head.y, foot.x + w, foot.y],
                )
            })
            .collect();
        let fixed = |value| Knowledge::Fixed {
            value,
            source: Source::User,
        };
        let known = CameraKnowledge {
            pitch: fixed(cam.pitch),
            roll: fixed(0.0),
            focal_px: fixed(f),
            ..Default::default()
        };
        for method in [Method::Learned, Method::LearnedL1] {
            let opts = EstimateOptions {
                method,
                ..Default::default()
            };
            let e = super::super::estimate(1920.0, 1080.0, &objects, &known, &opts).unwrap();
            assert_eq!(e.method, method);
            let h = e.camera.camera.height_m;
            assert!((h - 2.2).abs() < 0.15, "{method:?}: {h}");
            assert!(e
                .objects
                .iter()
                .all(|o| o.used && (o.height_m - 1.7).abs() < 0.2));
        }
    }
}
