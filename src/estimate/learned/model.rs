//! The network ([`ScaleNet`]): the shared per-object MLP, the symmetric pooling, layer 0's
//! camera-height bins and the refinement layers' update bins, and its weights on disk
//! (safetensors with the header that [`ScaleNet::from_bytes`] checks).
//!
//! # Conventions
//! As in [`super`]: inputs are the [`Batch`]'s normalised pixel quantities, heights are in metres,
//! tensors are f32 on the CPU. Each head's output is a distribution over bins; its value is the
//! softmax-weighted sum of the bin centres.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use super::features::{reproject_top, Batch};
use super::{torch, LearnedError, Result, REFINE_LAYERS};

/// The `format` field of the weights' header.
pub const FORMAT: &str = "svm-insert/scalenet";
/// Version of the network layout; bumped whenever the layout or the inputs change.
pub const FORMAT_VERSION: u32 = 2;
/// Camera-height bins of layer 0 (the paper's code uses 256), equally spaced in ln h.
pub const CAM_BINS: i64 = 256;
/// Range of the camera-height bins (metres; ours: the paper's 0.5–5 m cannot hold a camera on a
/// first floor or a pole, which real photos have; 256 bins over it are 1.2 % of h apart).
pub const CAM_RANGE_M: (f64, f64) = (0.5, 12.0);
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
/// Residuals fed to a refinement layer are clamped to ± this many box heights.
const RESIDUAL_CLAMP: f64 = 5.0;
/// Smallest object height a refinement may produce (metres).
const MIN_OBJECT_M: f64 = 0.1;

/// The default weights (trained by `svm-insert train-scale`, see `assets/models/PROVENANCE.md`).
static DEFAULT_WEIGHTS: &[u8] = include_bytes!("../../../assets/models/scalenet.safetensors");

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
    pub(super) vs: nn::VarStore,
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
        let (ln_h, ln_std) = bin_expectation(
            &self.head0.forward(&g0),
            CAM_RANGE_M.0.ln(),
            CAM_RANGE_M.1.ln(),
            CAM_BINS,
        );
        let h_cam = ln_h.exp();
        let h_std = &h_cam * ln_std;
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
        (
            "cam_range_m",
            format!("{}-{}", CAM_RANGE_M.0, CAM_RANGE_M.1),
        ),
        ("delta_bins", DELTA_BINS.to_string()),
        ("refine_layers", REFINE_LAYERS.to_string()),
        ("inputs", format!("{IN0}+{}", IN_REFINE - IN0)),
        ("hidden", format!("{HIDDEN}x{FEAT}")),
    ]
}
