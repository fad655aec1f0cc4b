//! ScaleNet's learned camera-height cascade (Zhu et al., ECCV 2020, Sec. 3.3, Eq. 5–7), in `tch`,
//! trained here on scenes of [`super::synth`].
//!
//! A PointNet-style network: a shared per-object MLP, a symmetric pooling (max and mean over the
//! objects, so any number of people and cars in any order), and heads. Layer 0 predicts the camera
//! height as a distribution over [`CAM_BINS`] bins over 0.5–5 m (softmax-weighted sum of the bin
//! centres). Each of the [`REFINE_LAYERS`] refinement layers sees every object's reprojection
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
//! true camera height. The losses of all layers are summed (paper Eq. 5).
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

use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::Instant;

use glam::DVec2;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, TchError, Tensor};
use thiserror::Error;

use super::synth::{self, Artefacts, Scene, SceneConfig};
use super::{
    CameraEstimate, CameraKnowledge, Estimate, EstimateOptions, HeightPrior, Knowledge, Method,
    ObjectEstimate, Source, DETECTOR_NOISE_FRAC, OUTLIER_SPAN, UPRIGHT_STANDING_RATIO,
};
use crate::camera::Camera;
use crate::objects::{Object, ObjectClass};

/// The `format` field of the weights' header.
pub const FORMAT: &str = "svm-insert/scalenet";
/// Version of the network layout; bumped whenever the layout or the inputs change.
pub const FORMAT_VERSION: u32 = 1;
/// Camera-height bins of layer 0 (the paper's code uses 256).
pub const CAM_BINS: i64 = 256;
/// Range of the camera-height bins (metres): the paper's 0.5–5 m.
pub const CAM_RANGE_M: (f64, f64) = (0.5, 5.0);
/// Refinement layers of SN-L3 (the paper's M = 2).
pub const REFINE_LAYERS: usize = 2;
/// Bins of each refinement head (ours: 64 bins over the narrowed ranges below give steps of
/// 0.4–1.3 % of the camera height, under the layer's expected error).
pub const DELTA_BINS: i64 = 64;
/// Half-range of `Δ ln h_cam` per refinement layer (ours: ±40 % then ±12 %; layer 0's errors are
/// mostly within ±20 % on held-out scenes, layer 1's within ±5 %).
const DELTA_LN_CAM: [f64; REFINE_LAYERS] = [0.4, 0.12];
/// Half-range of `Δh_obj` per refinement layer (metres; ours: a sitting person is ~0.8 m shorter).
const DELTA_OBJ_M: [f64; REFINE_LAYERS] = [1.0, 0.3];
/// Width of the per-object MLP's hidden layer and of its output feature (ours; ~100 k parameters).
const HIDDEN: i64 = 64;
const FEAT: i64 = 64;
/// Per-object inputs of layer 0 and of a refinement layer (see the module doc).
const IN0: i64 = 13;
const IN_REFINE: i64 = IN0 + 3;
/// Range of the implied ln camera height fed to the network (ln metres: 5 cm to 150 m).
const IMPLIED_LN_RANGE: (f64, f64) = (-3.0, 5.0);
/// Objects per training scene are padded to this (the sampler draws at most 12).
const MAX_OBJECTS: usize = 16;
/// Residuals fed to a refinement layer are clamped to ± this many box heights.
const RESIDUAL_CLAMP: f64 = 5.0;
/// Smallest object height a refinement may produce (metres).
const MIN_OBJECT_M: f64 = 0.1;
/// Smallest `v_b − v0` (fraction of H) of an object the network takes: its foot must be below the
/// horizon, as for the estimator.
const MIN_BELOW_HORIZON: f64 = 1e-3;
/// Guard on the denominator of the reprojection, `1 + tan α_t · tan θ` (a top ray ~90° above the
/// optical axis).
const REPROJECT_EPS: f64 = 1e-3;
/// Weight of the height-prior term (ours: prior NLL and L_vt/noise are both in σ units).
const W_PRIOR: f64 = 1.0;
/// Weight of the supervised `|ln h_cam − ln h_true|` term, divided by the detector noise so that a
/// 2 % camera-height error costs as much as a 1σ box-top residual (ours).
const W_CAMERA: f64 = 1.0;
/// Training: share of scenes whose horizon and focal are perturbed, and by how much (std of the
/// horizon in fractions of H; of ln f), so that the network tolerates the error of an estimated
/// horizon/focal (ours: the estimator's median horizon error is ~1 % of H when it is unknown).
const ANGLE_JITTER_SHARE: f64 = 0.5;
const HORIZON_JITTER: f64 = 0.01;
const LN_FOCAL_JITTER: f64 = 0.05;
/// An object counts as an inlier when its posterior inlier probability (class prior against the
/// estimator's outlier model) exceeds this, as in the MAP estimator.
const INLIER_THRESHOLD: f64 = 0.5;
/// ln(2π)/2.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// The default weights (trained by `svm-insert train-scale`, see `assets/models/PROVENANCE.md`).
static DEFAULT_WEIGHTS: &[u8] = include_bytes!("../../assets/models/scalenet.safetensors");

/// Errors of the learned estimator.
#[derive(Debug, Error)]
pub enum LearnedError {
    /// A libtorch operation failed.
    #[error("learned estimator: libtorch error in {what}: {source}")]
    Torch {
        what: &'static str,
        source: TchError,
    },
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

fn torch(what: &'static str) -> impl FnOnce(TchError) -> LearnedError {
    move |source| LearnedError::Torch { what, source }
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

/// One object as the network sees it: roll-rectified rows and columns measured from the principal
/// point, divided by the image height; its class prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectInput {
    pub u_l: f64,
    pub u_r: f64,
    pub v_t: f64,
    pub v_b: f64,
    pub prior: HeightPrior,
    pub is_car: bool,
}

/// One scene as the network sees it: focal over image height, tan of the pitch, its objects.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInput {
    pub focal: f64,
    pub tan_pitch: f64,
    pub objects: Vec<ObjectInput>,
}

impl SceneInput {
    /// Horizon row (normalised): `v0 = −f·tan θ`.
    pub fn horizon(&self) -> f64 {
        -self.focal * self.tan_pitch
    }

    /// Whether an object can stand on the ground under this scene's angles (foot below the horizon,
    /// foot ray less than 90° below the horizontal).
    pub fn takes(&self, v_b: f64, v_t: f64) -> bool {
        let b = v_b / self.focal;
        v_b - self.horizon() > MIN_BELOW_HORIZON && 1.0 - self.tan_pitch * b > 0.0 && v_t < v_b
    }
}

/// A padded batch of scenes (`[B, N]` per-object tensors, `[B, 1]` per-scene ones).
pub struct Batch {
    u_l: Tensor,
    u_r: Tensor,
    v_t: Tensor,
    v_b: Tensor,
    mu: Tensor,
    sigma: Tensor,
    is_car: Tensor,
    mask: Tensor,
    focal: Tensor,
    tan_pitch: Tensor,
    /// True camera heights `[B]` (training only).
    h_true: Option<Tensor>,
}

impl Batch {
    /// Pad scenes to the largest object count; `h_true` are their true camera heights (training).
    pub fn new(scenes: &[SceneInput], h_true: Option<&[f64]>) -> Result<Batch> {
        let b = scenes.len();
        let n = scenes
            .iter()
            .map(|s| s.objects.len())
            .max()
            .unwrap_or(0)
            .max(1);
        let mut cols: [Vec<f32>; 8] = Default::default();
        for s in scenes {
            for i in 0..n {
                let o = s.objects.get(i);
                let pad = ObjectInput {
                    u_l: 0.0,
                    u_r: 0.0,
                    v_t: 0.0,
                    v_b: 1.0,
                    prior: super::PERSON_HEIGHT_PRIOR,
                    is_car: false,
                };
                let p = o.copied().unwrap_or(pad);
                let vals = [
                    p.u_l,
                    p.u_r,
                    p.v_t,
                    p.v_b,
                    p.prior.mean,
                    p.prior.sigma,
                    f64::from(u8::from(p.is_car)),
                    f64::from(u8::from(o.is_some())),
                ];
                for (c, v) in cols.iter_mut().zip(vals) {
                    c.push(v as f32);
                }
            }
        }
        let shape = [b as i64, n as i64];
        let t = |v: &[f32]| -> Result<Tensor> {
            Tensor::f_from_slice(v)
                .and_then(|t| t.f_reshape(shape))
                .map_err(torch("batch"))
        };
        let per_scene = |f: &dyn Fn(&SceneInput) -> f64| -> Result<Tensor> {
            let v: Vec<f32> = scenes.iter().map(|s| f(s) as f32).collect();
            Tensor::f_from_slice(&v)
                .and_then(|t| t.f_reshape([b as i64, 1]))
                .map_err(torch("batch"))
        };
        let h_true = match h_true {
            Some(h) => {
                let v: Vec<f32> = h.iter().map(|&x| x as f32).collect();
                Some(Tensor::f_from_slice(&v).map_err(torch("batch"))?)
            }
            None => None,
        };
        Ok(Batch {
            u_l: t(&cols[0])?,
            u_r: t(&cols[1])?,
            v_t: t(&cols[2])?,
            v_b: t(&cols[3])?,
            mu: t(&cols[4])?,
            sigma: t(&cols[5])?,
            is_car: t(&cols[6])?,
            mask: t(&cols[7])?,
            focal: per_scene(&|s| s.focal)?,
            tan_pitch: per_scene(&|s| s.tan_pitch)?,
            h_true,
        })
    }

    fn box_height(&self) -> Tensor {
        (&self.v_b - &self.v_t).clamp_min(1e-4)
    }

    fn horizon(&self) -> Tensor {
        -(&self.focal * &self.tan_pitch)
    }

    /// ln of the camera height each object implies at its prior mean height (full perspective),
    /// clamped to [`IMPLIED_LN_RANGE`].
    fn implied_ln_camera_height(&self) -> Tensor {
        let tan_alpha = |v: &Tensor| -> Tensor {
            let x = v / &self.focal;
            let den: Tensor = 1.0 - &self.tan_pitch * &x;
            (&self.tan_pitch + &x) / den.clamp_min(REPROJECT_EPS)
        };
        let tb = tan_alpha(&self.v_b).clamp_min(MIN_BELOW_HORIZON);
        let ratio: Tensor = 1.0 - tan_alpha(&self.v_t) / tb;
        (self.mu.log() - ratio.clamp_min(1e-3).log()).clamp(IMPLIED_LN_RANGE.0, IMPLIED_LN_RANGE.1)
    }

    fn features0(&self) -> Tensor {
        let v0 = self.horizon().expand_as(&self.v_b);
        let h_obj = &self.mu;
        let f = self.focal.expand_as(&self.v_b);
        let below = (&self.v_b - &v0).clamp_min(MIN_BELOW_HORIZON);
        Tensor::stack(
            &[
                v0.shallow_clone(),
                self.u_l.shallow_clone(),
                self.u_r.shallow_clone(),
                self.v_t.shallow_clone(),
                self.v_b.shallow_clone(),
                &self.v_t - &v0,
                &self.v_b - &v0,
                h_obj.shallow_clone(),
                f,
                self.is_car.shallow_clone(),
                self.box_height().log(),
                below.log(),
                self.implied_ln_camera_height(),
            ],
            -1,
        )
    }
}

/// The box-top row (normalised, from the principal point) of an object of height `h_obj` whose
/// foot is on row `v_b`, for a camera of height `h_cam`, focal `f` and pitch `tan θ`: the camera
/// model's `v = cy + f·tan(α − θ)` in tensor ops. `tan α_b = tan(θ + atan(v_b/f))`,
/// `tan α_t = (1 − h_obj/h_cam)·tan α_b`, `v_t = f·tan(α_t − θ)`.
pub fn reproject_top(
    v_b: &Tensor,
    h_obj: &Tensor,
    h_cam: &Tensor,
    focal: &Tensor,
    tan_pitch: &Tensor,
) -> Tensor {
    let b = v_b / focal;
    let tan_ab = (tan_pitch + &b) / (1.0 - tan_pitch * &b);
    let ratio: Tensor = 1.0 - h_obj / h_cam;
    let tan_at: Tensor = ratio * tan_ab;
    let den = (&tan_at * tan_pitch + 1.0).clamp_min(REPROJECT_EPS);
    focal * (tan_at - tan_pitch) / den
}

/// Softmax-weighted bin centres over `[lo, hi]`: (expectation, std), over the last dimension.
fn bin_expectation(logits: &Tensor, lo: f64, hi: f64, bins: i64) -> (Tensor, Tensor) {
    let step = (hi - lo) / bins as f64;
    let centres = Tensor::arange(bins, (Kind::Float, Device::Cpu)) * step + (lo + 0.5 * step);
    let p = logits.softmax(-1, Kind::Float);
    let mean = (&p * &centres).sum_dim_intlist(-1, false, Kind::Float);
    let var =
        (&p * (&centres - mean.unsqueeze(-1)).square()).sum_dim_intlist(-1, false, Kind::Float);
    (mean, var.clamp_min(0.0).sqrt())
}

/// Max and mean over the objects of `[B, N, F]` features, padding masked out: `[B, 2F]`.
fn pool(feat: &Tensor, mask: &Tensor) -> Tensor {
    let m = mask.unsqueeze(-1);
    // Features are ReLU outputs (≥ 0): padding at −1e4 never wins the max.
    let mx = (feat * &m + (&m - 1.0) * 1e4).amax(1, false);
    let count = m.sum_dim_intlist(1, false, Kind::Float).clamp_min(1.0);
    let mean = (feat * &m).sum_dim_intlist(1, false, Kind::Float) / count;
    Tensor::cat(&[mx, mean], 1)
}

fn mlp(p: &nn::Path, dims: &[i64], final_relu: bool) -> nn::Sequential {
    let mut s = nn::seq();
    for (i, w) in dims.windows(2).enumerate() {
        s = s.add(nn::linear(
            p / format!("fc{i}"),
            w[0],
            w[1],
            Default::default(),
        ));
        if i + 2 < dims.len() || final_relu {
            s = s.add_fn(|x| x.relu());
        }
    }
    s
}

struct Refine {
    phi: nn::Sequential,
    cam: nn::Sequential,
    obj: nn::Sequential,
    ln_cam_range: f64,
    obj_range: f64,
}

/// Output of one layer of the cascade.
pub struct LayerOutput {
    /// Camera height `[B]` (metres) and the std of its bin distribution (layer 0: over the camera
    /// height; refinement layers: `h_cam` × the std of `Δ ln h_cam`).
    pub h_cam: Tensor,
    pub h_cam_std: Tensor,
    /// Object heights `[B, N]` (metres).
    pub h_obj: Tensor,
    /// Reprojected box tops `[B, N]` (normalised rows).
    pub v_t: Tensor,
}

/// The network and its weights.
pub struct ScaleNet {
    vs: nn::VarStore,
    phi0: nn::Sequential,
    head0: nn::Sequential,
    refine: Vec<Refine>,
    /// Header fields of the file it was loaded from (training provenance), if any.
    pub provenance: BTreeMap<String, String>,
}

impl ScaleNet {
    /// A network with freshly initialised weights (seed them with `tch::manual_seed`).
    pub fn new() -> ScaleNet {
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root();
        let phi0 = mlp(&(&root / "l0" / "phi"), &[IN0, HIDDEN, FEAT], true);
        let head0 = mlp(
            &(&root / "l0" / "cam"),
            &[2 * FEAT, HIDDEN, CAM_BINS],
            false,
        );
        let refine = (0..REFINE_LAYERS)
            .map(|j| {
                let p = &root / format!("l{}", j + 1);
                Refine {
                    phi: mlp(&(&p / "phi"), &[IN_REFINE, HIDDEN, FEAT], true),
                    cam: mlp(&(&p / "cam"), &[2 * FEAT, HIDDEN, DELTA_BINS], false),
                    obj: mlp(&(&p / "obj"), &[3 * FEAT, HIDDEN, DELTA_BINS], false),
                    ln_cam_range: DELTA_LN_CAM[j],
                    obj_range: DELTA_OBJ_M[j],
                }
            })
            .collect();
        ScaleNet {
            vs,
            phi0,
            head0,
            refine,
            provenance: BTreeMap::new(),
        }
    }

    /// Number of trainable parameters.
    pub fn parameter_count(&self) -> i64 {
        self.vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum()
    }

    /// Run the first `layers` layers (1 ..= 1 + [`REFINE_LAYERS`]) of the cascade.
    pub fn forward(&self, b: &Batch, layers: usize) -> Vec<LayerOutput> {
        let x0 = b.features0();
        let bh = b.box_height();
        let f0 = self.phi0.forward(&x0);
        let g0 = pool(&f0, &b.mask);
        let (h_cam, h_std) = bin_expectation(
            &self.head0.forward(&g0),
            CAM_RANGE_M.0,
            CAM_RANGE_M.1,
            CAM_BINS,
        );
        let h_obj = b.mu.shallow_clone();
        let v_t = reproject_top(&b.v_b, &h_obj, &h_cam.unsqueeze(1), &b.focal, &b.tan_pitch);
        let mut out = vec![LayerOutput {
            h_cam,
            h_cam_std: h_std,
            h_obj,
            v_t,
        }];
        for r in self.refine.iter().take(layers.saturating_sub(1)) {
            let Some(prev) = out.last() else { break };
            let resid = ((&prev.v_t - &b.v_t) / &bh).clamp(-RESIDUAL_CLAMP, RESIDUAL_CLAMP);
            let hc = prev.h_cam.unsqueeze(1).expand_as(&b.v_b);
            let x = Tensor::cat(
                &[
                    x0.shallow_clone(),
                    Tensor::stack(&[resid, prev.h_obj.shallow_clone(), hc], -1),
                ],
                -1,
            );
            let f = r.phi.forward(&x);
            let g = pool(&f, &b.mask);
            let (dln, dln_std) = bin_expectation(
                &r.cam.forward(&g),
                -r.ln_cam_range,
                r.ln_cam_range,
                DELTA_BINS,
            );
            let h_cam = &prev.h_cam * dln.exp();
            let n = b.v_b.size()[1];
            let gx = g.unsqueeze(1).expand([-1, n, -1], false);
            let (dobj, _) = bin_expectation(
                &r.obj.forward(&Tensor::cat(&[f, gx], -1)),
                -r.obj_range,
                r.obj_range,
                DELTA_BINS,
            );
            let h_obj = (&prev.h_obj + dobj).clamp_min(MIN_OBJECT_M);
            let v_t = reproject_top(&b.v_b, &h_obj, &h_cam.unsqueeze(1), &b.focal, &b.tan_pitch);
            let h_cam_std = &h_cam * dln_std;
            out.push(LayerOutput {
                h_cam,
                h_cam_std,
                h_obj,
                v_t,
            });
        }
        out
    }

    /// Serialise the weights with the header and `provenance` (extra header fields).
    pub fn to_bytes(&self, provenance: &BTreeMap<String, String>) -> Result<Vec<u8>> {
        let mut meta: HashMap<String, String> = provenance.clone().into_iter().collect();
        for (k, v) in expected_header() {
            meta.insert(k.to_string(), v);
        }
        let mut named: Vec<(String, Vec<i64>, Vec<u8>)> = Vec::new();
        let mut vars: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, t) in vars {
            let shape = t.size();
            let flat = t
                .f_contiguous()
                .and_then(|c| c.f_view([-1]))
                .map_err(torch("save"))?;
            let v = Vec::<f32>::try_from(&flat).map_err(torch("save"))?;
            let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            named.push((name, shape, bytes));
        }
        let mut views = Vec::new();
        for (name, shape, bytes) in &named {
            let shape: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape, bytes)
                .map_err(|e| LearnedError::Format {
                    origin: "save".into(),
                    why: e.to_string(),
                })?;
            views.push((name.clone(), view));
        }
        safetensors::serialize(views, &Some(meta)).map_err(|e| LearnedError::Format {
            origin: "save".into(),
            why: e.to_string(),
        })
    }

    /// Write the weights to `path` (safetensors).
    pub fn save(&self, path: &Path, provenance: &BTreeMap<String, String>) -> Result<()> {
        let bytes = self.to_bytes(provenance)?;
        std::fs::write(path, bytes).map_err(|source| LearnedError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Read weights from safetensors bytes; `origin` names them in errors.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<ScaleNet> {
        let format_err = |why: String| LearnedError::Format {
            origin: origin.to_string(),
            why,
        };
        let st =
            safetensors::SafeTensors::deserialize(bytes).map_err(|e| format_err(e.to_string()))?;
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| format_err(e.to_string()))?;
        let header = meta.metadata().clone().unwrap_or_default();
        for (key, expected) in expected_header() {
            let found = header
                .get(key)
                .cloned()
                .unwrap_or_else(|| "(missing)".into());
            if found != expected {
                return Err(LearnedError::Header {
                    origin: origin.to_string(),
                    key: key.to_string(),
                    found,
                    expected,
                });
            }
        }
        let mut net = ScaleNet::new();
        let vars = net.vs.variables();
        let shape_err = |name: &str, why: String| LearnedError::Shape {
            origin: origin.to_string(),
            name: name.to_string(),
            why,
        };
        for name in st.names() {
            if !vars.contains_key(name.as_str()) {
                return Err(shape_err(name, "not a tensor of this network".into()));
            }
        }
        let _guard = tch::no_grad_guard();
        for (name, var) in &vars {
            let view = st
                .tensor(name)
                .map_err(|_| shape_err(name, "missing from the file".into()))?;
            let want: Vec<usize> = var.size().iter().map(|&d| d as usize).collect();
            if view.shape() != want.as_slice() || view.dtype() != safetensors::Dtype::F32 {
                return Err(shape_err(
                    name,
                    format!(
                        "{:?} {:?} in the file, this build expects F32 {want:?}",
                        view.dtype(),
                        view.shape()
                    ),
                ));
            }
            let vals: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            let t = Tensor::f_from_slice(&vals)
                .and_then(|t| t.f_reshape(var.size()))
                .map_err(torch("load"))?;
            let mut v = var.shallow_clone();
            v.f_copy_(&t).map_err(torch("load"))?;
        }
        net.provenance = header
            .into_iter()
            .filter(|(k, _)| !expected_header().iter().any(|(e, _)| e == k))
            .collect();
        Ok(net)
    }

    /// Read weights from a safetensors file.
    pub fn load(path: &Path) -> Result<ScaleNet> {
        let bytes = std::fs::read(path).map_err(|source| LearnedError::Io {
            path: path.display().to_string(),
            source,
        })?;
        ScaleNet::from_bytes(&bytes, &path.display().to_string())
    }

    /// The weights shipped in the binary.
    pub fn embedded() -> Result<ScaleNet> {
        ScaleNet::from_bytes(
            DEFAULT_WEIGHTS,
            "embedded assets/models/scalenet.safetensors",
        )
    }
}

impl Default for ScaleNet {
    fn default() -> Self {
        ScaleNet::new()
    }
}

/// The header fields a file must carry for this build.
fn expected_header() -> Vec<(&'static str, String)> {
    vec![
        ("format", FORMAT.to_string()),
        ("version", FORMAT_VERSION.to_string()),
        ("cam_bins", CAM_BINS.to_string()),
        ("delta_bins", DELTA_BINS.to_string()),
        ("refine_layers", REFINE_LAYERS.to_string()),
        ("inputs", format!("{IN0}+{}", IN_REFINE - IN0)),
        ("hidden", format!("{HIDDEN}x{FEAT}")),
    ]
}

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
    let eps = super::OUTLIER_PRIOR;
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
            prior: super::Priors::default().of(o.class),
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

thread_local! {
    /// The embedded network, loaded once per thread on first use.
    static EMBEDDED: RefCell<Option<ScaleNet>> = const { RefCell::new(None) };
}

/// Run `f` with the embedded network (loaded on first use in this thread).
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
    let run = || -> Result<(f64, f64, Vec<f64>)> {
        let _guard = tch::no_grad_guard();
        let b = Batch::new(std::slice::from_ref(&input), None)?;
        let outs = net.forward(&b, variant.layers());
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
    };
    let (h_cam, h_sigma, h_obj) = run()?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::synth::{held_out_rng, training_rng};
    use crate::estimate::CameraKnowledge;

    fn held_out_batch(seed: u64, n: usize) -> Batch {
        let mut rng = held_out_rng(seed).unwrap();
        let (inp, h) = draw_batch(&mut rng, &SceneConfig::default(), n, false).unwrap();
        Batch::new(&inp, Some(&h)).unwrap()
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
        };
        let (trained, report) = train(&opts, |_| {}).unwrap();
        tch::manual_seed(9);
        let init = ScaleNet::new(); // the initialisation `train` started from
        let cfg = SceneConfig {
            artefacts: Artefacts::TRAINING,
            ..Default::default()
        };
        let (inp, h) = draw_batch(&mut training_rng(777), &cfg, 256, false).unwrap();
        let b = Batch::new(&inp, Some(&h)).unwrap();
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
