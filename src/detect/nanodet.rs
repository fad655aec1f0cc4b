//! NanoDet-m (COCO-80) person/car detection: preprocessing, GFL box decoding and NMS.
//!
//! The TorchScript module (`assets/models/nanodet-416.pt`) takes `[1, 3, 416, 416]` f32 BGR normalised
//! with NanoDet's ImageNet mean and std ([`normalize`]) and
//! returns `(scores [1, N, 80], boxes [1, N, 44])` with N = 52² + 26² + 13² = 3549 anchors: strides
//! 8, 16, 32, each level row-major over its grid. Scores are already sigmoid'ed (GFL quality scores).
//! Each box has 4 sides (left, top, right, bottom distance from the anchor centre), each a
//! distribution over 11 bins (0..=10, in units of the stride): the distance is the softmax
//! expectation times the stride (Generalized Focal Loss, Li et al. 2020; here `reg_max = 10`).
//!
//! # Conventions
//! The image is stretched to 416×416 (no letterbox, as the source package's own consumer does), so
//! boxes are scaled back by `width / 416` and `height / 416`. Anchor centres are at
//! `((col + 0.5)·stride, (row + 0.5)·stride)` in network pixels. Output boxes are image pixels,
//! `[x1, y1, x2, y2]`, clamped to the image.

use tch::{CModule, Kind, Tensor};

use super::{iou, to_vec_f32, torch_err, DetectError, ObjectClass, RawBox, Result};

/// Network input side (the TFJS model's fixed input, `nanodet.json` signature).
pub const INPUT_SIZE: i64 = 416;
/// Feature strides of the three heads (NanoDet-m `strides: [8, 16, 32]`).
pub const STRIDES: [usize; 3] = [8, 16, 32];
/// Number of COCO classes of the score output.
pub const NUM_CLASSES: usize = 80;
/// Bins per box side: `reg_max + 1` with this model's `reg_max = 10` (its 44 outputs = 4 sides × 11).
pub const BINS: usize = 11;
/// COCO-80 index of "person".
pub const COCO_PERSON: usize = 0;
/// COCO-80 index of "car".
pub const COCO_CAR: usize = 2;
/// NanoDet's input normalisation, BGR order, 0..255 scale (nanodet-m.yml `normalize:
/// [[103.53, 116.28, 123.675], [57.375, 57.12, 58.395]]`). On the test photos it gives the true
/// people clearly higher scores than RGB / 255 does (e.g. 0.54 vs 0.39) while false boxes stay put.
pub const MEAN_BGR: [f64; 3] = [103.53, 116.28, 123.675];
/// See [`MEAN_BGR`].
pub const STD_BGR: [f64; 3] = [57.375, 57.12, 58.395];

/// NanoDet-m wrapper.
#[derive(Debug)]
pub struct NanoDet {
    module: CModule,
}

impl NanoDet {
    /// Wraps a loaded module.
    pub fn new(module: CModule) -> Self {
        Self { module }
    }

    /// Raw forward pass on a `[1, 3, 416, 416]` f32 tensor ([`normalize`]d): `(scores, boxes)` flattened,
    /// `[3549 × 80]` and `[3549 × 44]`.
    pub fn forward_raw(&self, input: &Tensor) -> Result<(Vec<f32>, Vec<f32>)> {
        let out = self
            .module
            .forward_is(&[tch::IValue::Tensor(input.shallow_clone())])
            .map_err(torch_err("NanoDet forward"))?;
        let (s, b) = match out {
            tch::IValue::Tuple(v) if v.len() == 2 => {
                let mut it = v.into_iter();
                match (it.next(), it.next()) {
                    (Some(tch::IValue::Tensor(s)), Some(tch::IValue::Tensor(b))) => (s, b),
                    _ => return Err(bad("tuple of two tensors expected")),
                }
            }
            other => return Err(bad(format!("tuple expected, got {other:?}"))),
        };
        let n = num_anchors() as i64;
        if s.size() != [1, n, NUM_CLASSES as i64] || b.size() != [1, n, 4 * BINS as i64] {
            return Err(bad(format!("shapes {:?} {:?}", s.size(), b.size())));
        }
        Ok((
            to_vec_f32(&s, "NanoDet scores")?,
            to_vec_f32(&b, "NanoDet boxes")?,
        ))
    }

    /// Person and car boxes in image pixels.
    pub fn detect(
        &self,
        img: &image::RgbImage,
        score_threshold: f64,
        nms_iou: f64,
    ) -> Result<Vec<RawBox>> {
        let full = image_tensor(img)?;
        self.detect_tensor(&full, img.width(), img.height(), score_threshold, nms_iou)
    }

    /// As [`NanoDet::detect`] on an [`image_tensor`].
    pub fn detect_tensor(
        &self,
        full: &Tensor,
        w: u32,
        h: u32,
        score_threshold: f64,
        nms_iou: f64,
    ) -> Result<Vec<RawBox>> {
        let input = normalize(&resize(full, INPUT_SIZE, INPUT_SIZE)?)?;
        let (scores, boxes) = self.forward_raw(&input)?;
        let dets = decode(
            &scores,
            NUM_CLASSES,
            &boxes,
            f64::from(w),
            f64::from(h),
            score_threshold,
        )?;
        Ok(nms(dets, nms_iou))
    }
}

fn bad(detail: impl Into<String>) -> DetectError {
    DetectError::BadOutput {
        what: "NanoDet",
        detail: detail.into(),
    }
}

/// Total anchors over the three levels at 416: 3549.
pub fn num_anchors() -> usize {
    STRIDES
        .iter()
        .map(|s| (INPUT_SIZE as usize / s).pow(2))
        .sum()
}

/// `[1, 3, H, W]` uint8 tensor of an RGB image: a view of the pixels in channels-last layout (no
/// copy of the image data beyond one into libtorch), which libtorch's antialiased uint8 resize reads
/// directly.
pub fn image_tensor(img: &image::RgbImage) -> Result<Tensor> {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    Tensor::f_from_slice(img.as_raw())
        .and_then(|t| t.f_view([1, h, w, 3]))
        .and_then(|t| t.f_permute([0, 3, 1, 2]))
        .map_err(torch_err("image to tensor"))
}

/// NanoDet input from a `[1, 3, H, W]` f32 RGB 0..255 tensor: BGR order, minus [`MEAN_BGR`], over
/// [`STD_BGR`].
pub fn normalize(rgb: &Tensor) -> Result<Tensor> {
    let mean = Tensor::f_from_slice(&MEAN_BGR).and_then(|t| t.f_view([1, 3, 1, 1]));
    let std = Tensor::f_from_slice(&STD_BGR).and_then(|t| t.f_view([1, 3, 1, 1]));
    let bgr = Tensor::f_from_slice(&[2i64, 1, 0]);
    (|| {
        let x = rgb.f_index_select(1, &bgr?)?;
        x.f_sub(&mean?.f_to_kind(Kind::Float)?)?
            .f_div(&std?.f_to_kind(Kind::Float)?)
    })()
    .map_err(torch_err("NanoDet normalisation"))
}

/// Antialiased bilinear resize (torch's `antialias=True`) of a `[1, C, H, W]` tensor (uint8 or f32),
/// returned as f32 (values 0..255 for uint8 input).
pub fn resize(t: &Tensor, out_h: i64, out_w: i64) -> Result<Tensor> {
    t.f_internal_upsample_bilinear2d_aa([out_h, out_w], false, None, None)
        .and_then(|r| r.f_to_kind(Kind::Float))
        .map_err(torch_err("resize"))
}

/// Decodes person and car boxes above `score_threshold` from raw outputs (`scores`: `[N × classes]`,
/// `boxes`: `[N × 44]`, anchors in the order of [`STRIDES`]) into image pixels.
pub fn decode(
    scores: &[f32],
    classes: usize,
    boxes: &[f32],
    img_w: f64,
    img_h: f64,
    score_threshold: f64,
) -> Result<Vec<RawBox>> {
    let n = num_anchors();
    if scores.len() != n * classes || boxes.len() != n * 4 * BINS || classes <= COCO_CAR {
        return Err(bad(format!(
            "decode: {} scores, {} box values for {n} anchors",
            scores.len(),
            boxes.len()
        )));
    }
    let sx = img_w / INPUT_SIZE as f64;
    let sy = img_h / INPUT_SIZE as f64;
    let mut out = Vec::new();
    let mut anchor = 0usize;
    for &stride in &STRIDES {
        let grid = INPUT_SIZE as usize / stride;
        for cell in 0..grid * grid {
            let i = anchor + cell;
            for (cls, class) in [
                (COCO_PERSON, ObjectClass::Person),
                (COCO_CAR, ObjectClass::Car),
            ] {
                let score = f64::from(scores[i * classes + cls]);
                if score < score_threshold {
                    continue;
                }
                let cx = ((cell % grid) as f64 + 0.5) * stride as f64;
                let cy = ((cell / grid) as f64 + 0.5) * stride as f64;
                let d = &boxes[i * 4 * BINS..(i + 1) * 4 * BINS];
                let side = |k: usize| dfl_expectation(&d[k * BINS..(k + 1) * BINS]) * stride as f64;
                let (l, t, r, b) = (side(0), side(1), side(2), side(3));
                let bbox = [
                    ((cx - l) * sx).clamp(0.0, img_w),
                    ((cy - t) * sy).clamp(0.0, img_h),
                    ((cx + r) * sx).clamp(0.0, img_w),
                    ((cy + b) * sy).clamp(0.0, img_h),
                ];
                if bbox[2] > bbox[0] && bbox[3] > bbox[1] {
                    out.push(RawBox {
                        class,
                        bbox,
                        score,
                        keypoints: None,
                    });
                }
            }
        }
        anchor += grid * grid;
    }
    Ok(out)
}

/// Softmax expectation of one side's bin logits, in bins.
pub fn dfl_expectation(logits: &[f32]) -> f64 {
    let m = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0f64;
    let mut acc = 0.0f64;
    for (k, &v) in logits.iter().enumerate() {
        let e = f64::from(v - m).exp();
        sum += e;
        acc += e * k as f64;
    }
    if sum > 0.0 {
        acc / sum
    } else {
        0.0
    }
}

/// Greedy per-class non-maximum suppression; result sorted by descending score.
pub fn nms(mut dets: Vec<RawBox>, iou_threshold: f64) -> Vec<RawBox> {
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<RawBox> = Vec::new();
    for d in dets {
        if kept
            .iter()
            .all(|k| k.class != d.class || iou(&k.bbox, &d.bbox) <= iou_threshold)
        {
            kept.push(d);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expectation_of_peaked_and_flat_bins() {
        let mut l = [-20.0f32; BINS];
        l[3] = 20.0;
        assert!((dfl_expectation(&l) - 3.0).abs() < 1e-9);
        assert!((dfl_expectation(&[0.0; BINS]) - 5.0).abs() < 1e-9);
    }

    #[test]
    fn decode_places_one_box() {
        let n = num_anchors();
        let mut scores = vec![0.0f32; n * NUM_CLASSES];
        let mut boxes = vec![-20.0f32; n * 4 * BINS];
        // stride-16 level, row 5, col 7
        let i = 52 * 52 + 5 * 26 + 7;
        scores[i * NUM_CLASSES + COCO_CAR] = 0.9;
        for (side, bin) in [2usize, 1, 4, 3].iter().enumerate() {
            boxes[i * 44 + side * BINS + bin] = 20.0;
        }
        let d = decode(&scores, NUM_CLASSES, &boxes, 832.0, 416.0, 0.5).unwrap();
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].class, ObjectClass::Car);
        let (cx, cy) = (7.5 * 16.0, 5.5 * 16.0);
        let want = [(cx - 32.0) * 2.0, cy - 16.0, (cx + 64.0) * 2.0, cy + 48.0];
        for k in 0..4 {
            assert!(
                (d[0].bbox[k] - want[k]).abs() < 1e-6,
                "{:?} vs {want:?}",
                d[0].bbox
            );
        }
    }

    #[test]
    fn nms_keeps_best_per_class() {
        let b = |class, x: f64, score| RawBox {
            class,
            bbox: [x, 0.0, x + 10.0, 10.0],
            score,
            keypoints: None,
        };
        let kept = nms(
            vec![
                b(ObjectClass::Person, 0.0, 0.5),
                b(ObjectClass::Person, 1.0, 0.9),
                b(ObjectClass::Car, 1.0, 0.4),
                b(ObjectClass::Person, 30.0, 0.3),
            ],
            0.6,
        );
        assert_eq!(kept.len(), 3);
        assert_eq!(kept[0].score, 0.9);
        assert!(kept.iter().any(|k| k.class == ObjectClass::Car));
    }
}
