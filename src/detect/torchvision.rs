//! A user's own TorchScript detector (`--detector MODEL.pt`) following torchvision's detection
//! output convention, e.g. a scripted torchvision Keypoint R-CNN (the detector family of the paper).
//!
//! Input: the image as f32 RGB in [0, 1], `[3, H, W]`. Called first as torchvision's scripted
//! models are, with a list of images (`forward(List[Tensor])`), and, if the module refuses that, with
//! the tensor itself (`forward(Tensor)`, e.g. a traced module); the accepted form is remembered.
//!
//! Output, any of:
//! - `(losses, [ {boxes, labels, scores, keypoints?, keypoints_scores?} ])` (scripted torchvision),
//! - `[ {…} ]` or `{…}`: the dict of the first image,
//! - a tuple `(boxes, labels, scores[, keypoints])` of tensors (what a module traced in Python returns).
//!
//! # Conventions
//! `boxes` `[N, 4]` x1, y1, x2, y2 in input pixels; `labels` `[N]` COCO category ids as in torchvision
//! (1 = person, 3 = car; others are ignored); `scores` `[N]` in [0, 1]; `keypoints` `[N, 17, 3]`
//! (x, y, visibility) in COCO order, whose per-keypoint score is taken from `keypoints_scores`
//! `[N, 17]` when present (squashed by a logistic, as Keypoint R-CNN's are logits), else from the
//! third column.

use std::path::Path;
use std::sync::atomic::{AtomicU8, Ordering};

use tch::{CModule, Device, IValue, Kind, Tensor};

use super::{to_vec_f32, torch_err, DetectError, ObjectClass, RawBox, Result};

/// torchvision's COCO category id of "person".
pub const TV_PERSON: i64 = 1;
/// torchvision's COCO category id of "car".
pub const TV_CAR: i64 = 3;

const CALL_UNKNOWN: u8 = 0;
const CALL_LIST: u8 = 1;
const CALL_TENSOR: u8 = 2;

/// A loaded user detector.
#[derive(Debug)]
pub struct TorchvisionDetector {
    module: CModule,
    call: AtomicU8,
}

fn bad(detail: impl Into<String>) -> DetectError {
    DetectError::BadOutput {
        what: "custom detector",
        detail: detail.into(),
    }
}

impl TorchvisionDetector {
    /// Loads a TorchScript file (upcast to f32, CPU).
    pub fn load(path: &Path) -> Result<Self> {
        let mut module =
            CModule::load_on_device(path, Device::Cpu).map_err(|source| DetectError::Load {
                what: format!("custom detector {}", path.display()),
                detail: source.to_string(),
            })?;
        module.to(Device::Cpu, Kind::Float, false);
        module.set_eval();
        Ok(Self {
            module,
            call: AtomicU8::new(CALL_UNKNOWN),
        })
    }

    /// Wraps an already loaded module.
    pub fn from_module(module: CModule) -> Self {
        Self {
            module,
            call: AtomicU8::new(CALL_UNKNOWN),
        }
    }

    /// Person and car boxes above `score_threshold` on an RGB image.
    pub fn detect(&self, img: &image::RgbImage, score_threshold: f64) -> Result<Vec<RawBox>> {
        let full = super::nanodet::image_tensor(img)?;
        self.detect_tensor(&full, img.width(), img.height(), score_threshold)
    }

    /// As [`TorchvisionDetector::detect`] on an [`image_tensor`](super::nanodet::image_tensor).
    pub fn detect_tensor(
        &self,
        full: &Tensor,
        _w: u32,
        _h: u32,
        score_threshold: f64,
    ) -> Result<Vec<RawBox>> {
        let img = full
            .f_to_kind(Kind::Float)
            .and_then(|t| t.f_div_scalar(255.0))
            .and_then(|t| t.f_contiguous())
            .and_then(|t| t.f_squeeze_dim(0))
            .map_err(torch_err("custom detector input"))?;
        let out = self.call(&img)?;
        parse_output(out, score_threshold)
    }

    fn call(&self, img: &Tensor) -> Result<IValue> {
        let list = || IValue::TensorList(vec![img.shallow_clone()]);
        let tensor = || IValue::Tensor(img.shallow_clone());
        match self.call.load(Ordering::Relaxed) {
            CALL_LIST => self
                .module
                .forward_is(&[list()])
                .map_err(torch_err("custom detector forward")),
            CALL_TENSOR => self
                .module
                .forward_is(&[tensor()])
                .map_err(torch_err("custom detector forward")),
            _ => match self.module.forward_is(&[list()]) {
                Ok(v) => {
                    self.call.store(CALL_LIST, Ordering::Relaxed);
                    Ok(v)
                }
                Err(_) => {
                    let v = self
                        .module
                        .forward_is(&[tensor()])
                        .map_err(torch_err("custom detector forward"))?;
                    self.call.store(CALL_TENSOR, Ordering::Relaxed);
                    Ok(v)
                }
            },
        }
    }
}

struct Fields {
    boxes: Tensor,
    labels: Tensor,
    scores: Tensor,
    keypoints: Option<Tensor>,
    keypoints_scores: Option<Tensor>,
}

fn tensor_of(v: IValue, name: &str) -> Result<Tensor> {
    match v {
        IValue::Tensor(t) => Ok(t),
        other => Err(bad(format!("{name}: tensor expected, got {other:?}"))),
    }
}

fn fields_of(v: IValue) -> Result<Fields> {
    match v {
        IValue::GenericDict(entries) => {
            let (mut boxes, mut labels, mut scores, mut keypoints, mut keypoints_scores) =
                (None, None, None, None, None);
            for (k, val) in entries {
                let IValue::String(k) = k else { continue };
                match k.as_str() {
                    "boxes" => boxes = Some(tensor_of(val, "boxes")?),
                    "labels" => labels = Some(tensor_of(val, "labels")?),
                    "scores" => scores = Some(tensor_of(val, "scores")?),
                    "keypoints" => keypoints = Some(tensor_of(val, "keypoints")?),
                    "keypoints_scores" => {
                        keypoints_scores = Some(tensor_of(val, "keypoints_scores")?)
                    }
                    _ => {}
                }
            }
            Ok(Fields {
                boxes: boxes.ok_or_else(|| bad("no \"boxes\""))?,
                labels: labels.ok_or_else(|| bad("no \"labels\""))?,
                scores: scores.ok_or_else(|| bad("no \"scores\""))?,
                keypoints,
                keypoints_scores,
            })
        }
        IValue::GenericList(mut l) if !l.is_empty() => fields_of(l.swap_remove(0)),
        IValue::Tuple(mut t) if t.len() == 2 && !matches!(t[1], IValue::Tensor(_)) => {
            fields_of(t.swap_remove(1))
        }
        IValue::Tuple(t) if (3..=4).contains(&t.len()) => {
            let mut it = t.into_iter();
            let mut next = |n: &str| {
                it.next()
                    .ok_or_else(|| bad(n.to_string()))
                    .and_then(|v| tensor_of(v, n))
            };
            let boxes = next("boxes")?;
            let labels = next("labels")?;
            let scores = next("scores")?;
            let keypoints = next("keypoints").ok();
            Ok(Fields {
                boxes,
                labels,
                scores,
                keypoints,
                keypoints_scores: None,
            })
        }
        other => Err(bad(format!("unsupported output {other:?}"))),
    }
}

/// Parses a torchvision-convention output into person/car boxes above `score_threshold`.
pub fn parse_output(out: IValue, score_threshold: f64) -> Result<Vec<RawBox>> {
    let f = fields_of(out)?;
    let boxes = to_vec_f32(&f.boxes, "custom boxes")?;
    let scores = to_vec_f32(&f.scores, "custom scores")?;
    let labels = to_vec_f32(&f.labels, "custom labels")?;
    let n = scores.len();
    if boxes.len() != 4 * n || labels.len() != n {
        return Err(bad(format!(
            "{} box values, {} labels, {n} scores",
            boxes.len(),
            labels.len()
        )));
    }
    let kps = match &f.keypoints {
        Some(k) => {
            let v = to_vec_f32(k, "custom keypoints")?;
            if v.len() != n * 17 * 3 {
                return Err(bad(format!("keypoints: {} values for {n} boxes", v.len())));
            }
            Some(v)
        }
        None => None,
    };
    let kps_scores = match &f.keypoints_scores {
        Some(k) => Some(to_vec_f32(k, "custom keypoint scores")?).filter(|v| v.len() == n * 17),
        None => None,
    };
    let mut out = Vec::new();
    for i in 0..n {
        let class = match labels[i].round() as i64 {
            TV_PERSON => ObjectClass::Person,
            TV_CAR => ObjectClass::Car,
            _ => continue,
        };
        let score = f64::from(scores[i]);
        if score < score_threshold {
            continue;
        }
        let b = &boxes[4 * i..4 * i + 4];
        let keypoints = match (&kps, class) {
            (Some(k), ObjectClass::Person) => Some(
                (0..17)
                    .map(|j| {
                        let p = &k[(i * 17 + j) * 3..(i * 17 + j) * 3 + 3];
                        let s = match &kps_scores {
                            Some(ks) => 1.0 / (1.0 + (-f64::from(ks[i * 17 + j])).exp()),
                            None => f64::from(p[2]).clamp(0.0, 1.0),
                        };
                        [f64::from(p[0]), f64::from(p[1]), s]
                    })
                    .collect(),
            ),
            _ => None,
        };
        out.push(RawBox {
            class,
            bbox: [
                f64::from(b[0]),
                f64::from(b[1]),
                f64::from(b[2]),
                f64::from(b[3]),
            ],
            score,
            keypoints,
            edge_sigma_px: None,
        });
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    Ok(out)
}
