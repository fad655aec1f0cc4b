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
//! The network is fully convolutional: a `[1, 3, 416, W]` strip of several 416×416 views side by
//! side ([`strip_width`], [`STRIP_GAP`] zero columns between them) gives each level's grid over the
//! whole strip, row-major ([`strip_anchors`]). [`NanoDet::detect_tiled`] runs the whole photo and
//! its tiles ([`super::tiling`]) that way, in one forward pass.
//!
//! # Conventions
//! The image (and each tile) is stretched to 416×416 (no letterbox, as the source package's own
//! consumer does), so boxes are scaled back by `width / 416` and `height / 416` of the view and
//! offset by its origin. Anchor centres are at
//! `((col + 0.5)·stride, (row + 0.5)·stride)` in network pixels. Output boxes are image pixels,
//! `[x1, y1, x2, y2]`, clamped to the image.

#[cfg(svm_torch)]
use tch::{CModule, Kind, Tensor};

#[cfg(svm_torch)]
use super::{area, intersection, tiling, to_vec_f32, torch_err};
use super::{iou, DetectError, ObjectClass, RawBox, Result};
use crate::objects::EdgeNoise;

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
/// COCO-80 index of "bus".
pub const COCO_BUS: usize = 5;
/// COCO-80 index of "train" (KITTI's trams).
pub const COCO_TRAIN: usize = 6;
/// COCO-80 index of "truck".
pub const COCO_TRUCK: usize = 7;
/// The classes kept as references: person (0) and car (2) — people and passenger cars have the
/// narrow height distributions the estimator's priors describe (`crate::estimate`). COCO's
/// "motorcycle" and "bicycle" are ridden or parked at any height, "bus", "truck" and "train" span
/// 2–4.5 m: none is a reference. Bus, train and truck are still decoded ([`CONFUSERS`]) so that a
/// box the network also reads, more confidently, as one of them is not reported as a
/// person ([`suppress_confusions`]): on the KITTI dev frames a truck's side was read as a person.
pub const CONFUSERS: [usize; 3] = [COCO_BUS, COCO_TRAIN, COCO_TRUCK];
/// A person or car box is the same box as a confuser's (bus, train, truck) when their IoU is at
/// least this (NanoDet's NMS threshold, [`super::DEFAULT_NMS_IOU`], would merge them were they
/// one class).
pub const CONFUSION_IOU: f64 = 0.6;
/// A person box wider than this times its height is not a standing, walking or sitting person
/// (a lying one at best, no reference and no place to stand a prop): it is dropped. On the KITTI
/// dev frames both such boxes were cars read as people.
pub const PERSON_MAX_ASPECT: f64 = 1.0;

/// Drops the class confusions among `boxes`: a person box that a more confident bus, train or truck
/// box (`confusers`, `(box, score)`) matches at IoU ≥ [`CONFUSION_IOU`], and a person box wider than
/// [`PERSON_MAX_ASPECT`] × its height. Car boxes are kept where a truck box
/// is more confident: COCO's "truck" takes in pickups and SUV-like vans that are cars to KITTI
/// (on the KITTI dev frames suppressing them lost a usable 55 px car and removed no wrong box).
pub fn suppress_confusions(boxes: Vec<RawBox>, confusers: &[([f64; 4], f64)]) -> Vec<RawBox> {
    boxes
        .into_iter()
        .filter(|b| !confused(b, confusers))
        .collect()
}

/// Whether [`suppress_confusions`] drops `b`.
pub fn confused(b: &RawBox, confusers: &[([f64; 4], f64)]) -> bool {
    let by_confuser = b.class == ObjectClass::Person
        && confusers
            .iter()
            .any(|(c, s)| *s > b.score && iou(c, &b.bbox) >= CONFUSION_IOU);
    let [x1, y1, x2, y2] = b.bbox;
    let wide_person = b.class == ObjectClass::Person && x2 - x1 > PERSON_MAX_ASPECT * (y2 - y1);
    by_confuser || wide_person
}

/// NanoDet's input normalisation, BGR order, 0..255 scale (nanodet-m.yml `normalize:
/// [[103.53, 116.28, 123.675], [57.375, 57.12, 58.395]]`). On the test photos it gives the true
/// people clearly higher scores than RGB / 255 does (e.g. 0.54 vs 0.39) while false boxes stay put.
pub const MEAN_BGR: [f64; 3] = [103.53, 116.28, 123.675];
/// See [`MEAN_BGR`].
pub const STD_BGR: [f64; 3] = [57.375, 57.12, 58.395];

/// NanoDet-m wrapper.
#[cfg(svm_torch)]
#[derive(Debug)]
pub struct NanoDet {
    module: CModule,
}

#[cfg(svm_torch)]
impl NanoDet {
    /// Wraps a loaded module.
    pub fn new(module: CModule) -> Self {
        Self { module }
    }

    /// Raw forward pass on a `[1, 3, 416, 416]` f32 tensor ([`normalize`]d): `(scores, boxes)` flattened,
    /// `[3549 × 80]` and `[3549 × 44]`.
    pub fn forward_raw(&self, input: &Tensor) -> Result<(Vec<f32>, Vec<f32>)> {
        self.forward_strip(input, 1)
    }

    /// Raw forward pass on a `[1, 3, 416, W]` strip of `views` inputs side by side
    /// ([`strip_width`]): `(scores, boxes)` flattened over the strip's anchors
    /// ([`strip_anchors`]). The network is fully convolutional; the traced graph's batch dimension
    /// is fixed at 1 (its channel shuffles reshape with batch 1: a `[B, 3, 416, 416]` batch gives
    /// wrong scores), so views go side by side in one tensor instead.
    pub fn forward_strip(&self, input: &Tensor, views: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        // Channels-last (NHWC strides behind the NCHW shape; tch has no memory-format API, a
        // permuted contiguous copy is that layout): oneDNN's convolutions then run without
        // reordering every activation to and from their blocked layout, and the max pool takes
        // ATen's vectorised channels-last kernel. The same boxes (differences ~1e-5 px); the
        // detect step 1920×1080 426 → 244 ms on one thread (examples/bench_detect.rs, docs/detection.md).
        // An input in that layout already (the tiled strip) is not copied: its permuted view is
        // contiguous.
        let cl = input
            .f_permute([0, 2, 3, 1])
            .and_then(|t| t.f_contiguous())
            .and_then(|t| t.f_permute([0, 3, 1, 2]))
            .map_err(torch_err("NanoDet channels-last"))?;
        let out = self
            .module
            .forward_is(&[tch::IValue::Tensor(cl)])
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
        let n = strip_anchors(views) as i64;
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

    /// As [`NanoDet::detect`] on an [`image_tensor`], the whole image only.
    pub fn detect_tensor(
        &self,
        full: &Tensor,
        w: u32,
        h: u32,
        score_threshold: f64,
        nms_iou: f64,
    ) -> Result<Vec<RawBox>> {
        self.detect_tiled(
            full,
            w,
            h,
            &[],
            &[],
            Thresholds {
                score: score_threshold,
                tile_score: score_threshold,
                min_height_px: 0.0,
                min_car_height_px: 0.0,
                pose_check: None,
            },
            nms_iou,
        )
        .map(|t| t.boxes)
    }

    /// The whole image plus `tiles` (`[x0, y0, x1, y1]` pixel rectangles, [`tiling::plan_tiles`]),
    /// each stretched to 416×416, side by side in one strip tensor ([`strip_width`]) and one forward
    /// pass; boxes merged by [`tiling::merge`]. `zoom` are the zoomed horizon-band tiles
    /// ([`tiling::plan_zoom_tiles`]), in the same strip: their boxes are kept only when at most
    /// [`tiling::ZOOM_MAX_BOX_FRAC`] of the tile tall, and only cars. With
    /// [`Thresholds::pose_check`], the person boxes that score below their view's threshold but
    /// above the check's are returned apart, for a skeleton to confirm ([`TiledBoxes`]).
    #[allow(clippy::too_many_arguments)]
    pub fn detect_tiled(
        &self,
        full: &Tensor,
        w: u32,
        h: u32,
        tiles: &[[i64; 4]],
        zoom: &[[i64; 4]],
        thresholds: Thresholds,
        nms_iou: f64,
    ) -> Result<TiledBoxes> {
        let whole = [0, 0, i64::from(w), i64::from(h)];
        let views: Vec<[i64; 4]> = std::iter::once(whole)
            .chain(tiles.iter().copied())
            .chain(zoom.iter().copied())
            .collect();
        let first_zoom = 1 + tiles.len();
        let e = torch_err("NanoDet tiles");
        let input = if views.len() == 1 {
            normalize(&resize(full, INPUT_SIZE, INPUT_SIZE)?)?
        } else {
            // Laid out channels-last from the start (NHWC memory, NCHW view), so that
            // `forward_strip` needs no copy to that layout.
            let strip = Tensor::f_zeros(
                [1, INPUT_SIZE, strip_width(views.len()) as i64, 3],
                (Kind::Float, tch::Device::Cpu),
            )
            .and_then(|t| t.f_permute([0, 3, 1, 2]))
            .map_err(e)?;
            for (k, v) in views.iter().enumerate() {
                let region = full
                    .f_narrow(2, v[1], v[3] - v[1])
                    .and_then(|t| t.f_narrow(3, v[0], v[2] - v[0]))
                    .map_err(torch_err("NanoDet tile"))?;
                let x = normalize(&resize(&region, INPUT_SIZE, INPUT_SIZE)?)?;
                let off = (k * (INPUT_SIZE as usize + STRIP_GAP)) as i64;
                strip
                    .f_narrow(3, off, INPUT_SIZE)
                    .and_then(|mut d| d.f_copy_(&x))
                    .map_err(torch_err("NanoDet tiles"))?;
            }
            strip
        };
        let (scores, raw) = self.forward_strip(&input, views.len())?;
        let regions: Vec<[f64; 4]> = views.iter().map(|v| v.map(|c| c as f64)).collect();
        let wanted = [
            (COCO_PERSON, Some(ObjectClass::Person)),
            (COCO_CAR, Some(ObjectClass::Car)),
            (COCO_BUS, None),
            (COCO_TRAIN, None),
            (COCO_TRUCK, None),
        ];
        let mut low = thresholds.score.min(thresholds.tile_score);
        if let Some(c) = &thresholds.pose_check {
            low = low.min(c.score);
        }
        let decoded = decode_classes(&scores, NUM_CLASSES, &raw, &regions, low, &wanted)?;
        let (mut boxes, mut zoomed, mut confusers) = (Vec::new(), Vec::new(), Vec::new());
        let mut unsure = Vec::new();
        for (k, class, bbox, score, edge_sigma) in decoded {
            let threshold = if k == 0 {
                thresholds.score
            } else {
                thresholds.tile_score
            };
            let bh = bbox[3] - bbox[1];
            if score < threshold {
                // a person the boxes alone leave in doubt, tall enough for a skeleton to settle it
                if let Some(c) = &thresholds.pose_check {
                    if class == Some(ObjectClass::Person)
                        && k < first_zoom
                        && score >= c.score
                        && bh >= c.min_height_px
                    {
                        let raw = RawBox {
                            class: ObjectClass::Person,
                            bbox,
                            score,
                            keypoints: None,
                            edge_sigma_px: Some(edge_sigma),
                        };
                        unsure.push(match k {
                            0 => tiling::ViewBox::whole(raw, w, h),
                            _ => tiling::ViewBox::in_tile(raw, &views[k], w, h),
                        });
                    }
                }
                continue;
            }
            let zoom_view = k >= first_zoom;
            let least = match class {
                Some(ObjectClass::Car) => thresholds.min_car_height_px,
                _ => thresholds.min_height_px,
            };
            let side = (views[k][3] - views[k][1]) as f64;
            let size_ok = bh >= least && (!zoom_view || bh <= tiling::ZOOM_MAX_BOX_FRAC * side);
            match class {
                None => confusers.push((bbox, score)),
                // the zoomed band is for distant cars: a person under 47 px is no reference
                // without keypoints below 40 px, and NanoDet-m reads poles as such people there
                Some(ObjectClass::Person) if zoom_view => {}
                Some(class) if size_ok => {
                    let raw = RawBox {
                        class,
                        bbox,
                        score,
                        keypoints: None,
                        edge_sigma_px: Some(edge_sigma),
                    };
                    match k {
                        0 => boxes.push(tiling::ViewBox::whole(raw, w, h)),
                        _ if zoom_view => {
                            zoomed.push(tiling::ViewBox::in_zoom_tile(raw, &views[k], w, h))
                        }
                        _ => boxes.push(tiling::ViewBox::in_tile(raw, &views[k], w, h)),
                    }
                }
                Some(_) => {}
            }
        }
        let zoomed = tiling::drop_zoomed_parts(zoomed, &boxes);
        boxes.extend(zoomed);
        let boxes = if views.len() == 1 {
            suppress_confusions(
                nms(boxes.into_iter().map(|b| b.raw).collect(), nms_iou),
                &confusers,
            )
        } else {
            tiling::merge_keeping(boxes, nms_iou, |b| !confused(b, &confusers))
        };
        // the doubtful people: merged among themselves, no confusion, and none a kept person box
        // covers in part (a second box on that person, or one hidden behind them: no reference)
        let pose_candidates = tiling::merge_keeping(unsure, nms_iou, |b| !confused(b, &confusers))
            .into_iter()
            .filter(|c| {
                !boxes.iter().any(|b| {
                    b.class == ObjectClass::Person
                        && intersection(&b.bbox, &c.bbox) > DOUBTFUL_MAX_COVERED * area(&c.bbox)
                })
            })
            .collect();
        Ok(TiledBoxes {
            boxes,
            pose_candidates,
        })
    }
}

/// Largest fraction of a doubtful person box ([`TiledBoxes::pose_candidates`]) a kept person box may
/// cover: the usability limit of "overlapping", [`super::usability::DEFAULT_MAX_COVERED_FRACTION`].
/// On the demo photo a 0.32 box on a person already boxed at 0.79 (IoU 0.51, under the NMS's 0.6)
/// was confirmed by that person's skeleton and stood in the way of a prop.
pub const DOUBTFUL_MAX_COVERED: f64 = super::usability::DEFAULT_MAX_COVERED_FRACTION;

/// The boxes of [`NanoDet::detect_tiled`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TiledBoxes {
    /// The boxes above their view's threshold, merged across views.
    pub boxes: Vec<RawBox>,
    /// Person boxes scoring between [`PoseCheck::score`] and their view's threshold, at least
    /// [`PoseCheck::min_height_px`] tall, merged, none covered by a person box of `boxes` beyond
    /// [`DOUBTFUL_MAX_COVERED`]
    /// (empty without [`Thresholds::pose_check`]): people only a skeleton can confirm.
    pub pose_candidates: Vec<RawBox>,
}

/// Where the boxes leave a person in doubt, a skeleton can confirm them ([`Thresholds::pose_check`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseCheck {
    /// Least score of a person box a skeleton may confirm.
    pub score: f64,
    /// Least height (image pixels) of such a box.
    pub min_height_px: f64,
}

/// Score and size thresholds of [`NanoDet::detect_tiled`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Least score of a box of the whole-photo view.
    pub score: f64,
    /// Least score of a box of a tile ([`tiling::Tiling::score_threshold`]).
    pub tile_score: f64,
    /// Boxes less tall than this (image pixels) are not reported
    /// ([`super::DetectorOptions::min_box_height_px`]).
    pub min_height_px: f64,
    /// The same for car boxes (every view; the zoomed horizon-band tiles report cars only): the
    /// smallest small-car reference, [`super::usability::SMALL_CAR_MIN_HEIGHT_PX`], when small
    /// cars are references.
    pub min_car_height_px: f64,
    /// Doubtful people for a skeleton to confirm ([`TiledBoxes::pose_candidates`]); `None`: none.
    pub pose_check: Option<PoseCheck>,
}

fn bad(detail: impl Into<String>) -> DetectError {
    DetectError::BadOutput {
        what: "NanoDet",
        detail: detail.into(),
    }
}

/// Zero columns between the views of a strip: one stride-32 cell, so every view starts on the
/// coarsest grid (416 = 13 × 32) and sees a border like the network's own zero padding (0 after
/// [`normalize`] is the mean colour) rather than its neighbour's pixels.
pub const STRIP_GAP: usize = 32;

/// Total anchors over the three levels at 416: 3549.
pub fn num_anchors() -> usize {
    strip_anchors(1)
}

/// Width in pixels of a strip of `views` 416×416 inputs separated by [`STRIP_GAP`].
pub fn strip_width(views: usize) -> usize {
    let side = INPUT_SIZE as usize;
    views.max(1) * side + (views.max(1) - 1) * STRIP_GAP
}

/// Anchors over the three levels of a strip of `views` inputs.
pub fn strip_anchors(views: usize) -> usize {
    let (sw, sh) = (strip_width(views), INPUT_SIZE as usize);
    STRIDES.iter().map(|s| (sw / s) * (sh / s)).sum()
}

/// `[1, 3, H, W]` uint8 tensor over an RGB image's pixels in channels-last layout, without a copy
/// (a 12 MP photo is 36 MB that would be allocated, faulted in and copied on the detection's
/// critical path), which libtorch's antialiased uint8 resize reads directly. It borrows the image:
/// see [`ImageTensor`].
#[cfg(svm_torch)]
pub fn image_tensor(img: &image::RgbImage) -> Result<ImageTensor<'_>> {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    let pixels: &[u8] = img.as_raw();
    if pixels.len() as u64 != (w * h * 3) as u64 {
        return Err(DetectError::Torch {
            what: "image to tensor",
            detail: format!("{} bytes for {w}×{h} RGB", pixels.len()),
        });
    }
    // SAFETY: the blob is `pixels`, `h·w·3` bytes (checked above), read as uint8 with the strides
    // of packed rows of RGB. libtorch does not own or free it, and the tensor cannot outlive the
    // borrow (`ImageTensor<'_>`); the crate's uses only read it and the tensors derived from it
    // (views, resizes and crops whose results are new tensors), all dropped within the borrow.
    let t = unsafe {
        Tensor::f_from_blob(
            pixels.as_ptr(),
            &[1, h, w, 3],
            &[h * w * 3, w * 3, 3, 1],
            Kind::Uint8,
            tch::Device::Cpu,
        )
    };
    let tensor = t
        .and_then(|t| t.f_permute([0, 3, 1, 2]))
        .map_err(torch_err("image to tensor"))?;
    Ok(ImageTensor {
        tensor,
        _pixels: std::marker::PhantomData,
    })
}

/// A tensor over an image's pixels ([`image_tensor`]): valid while the image is borrowed. It is
/// only read: nothing may write to it or to a view of it (in-place operations would write to the
/// image), and no tensor viewing it may be kept past the borrow.
#[cfg(svm_torch)]
#[derive(Debug)]
pub struct ImageTensor<'a> {
    tensor: Tensor,
    _pixels: std::marker::PhantomData<&'a [u8]>,
}

#[cfg(svm_torch)]
impl std::ops::Deref for ImageTensor<'_> {
    type Target = Tensor;

    fn deref(&self) -> &Tensor {
        &self.tensor
    }
}

/// NanoDet input from a `[1, 3, H, W]` f32 RGB 0..255 tensor: BGR order, minus [`MEAN_BGR`], over
/// [`STD_BGR`].
#[cfg(svm_torch)]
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
#[cfg(svm_torch)]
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
    Ok(decode_views(
        scores,
        classes,
        boxes,
        &[[0.0, 0.0, img_w, img_h]],
        score_threshold,
    )?
    .into_iter()
    .map(|(_, d)| d)
    .collect())
}

/// As [`decode`] for a strip of `regions.len()` inputs ([`strip_width`]), input `k` showing the
/// image region `regions[k]` = `[x0, y0, x1, y1]` stretched to 416×416: `(k, box)` pairs, boxes in
/// image pixels clamped to their region. Anchors in the gaps are skipped.
pub fn decode_views(
    scores: &[f32],
    classes: usize,
    boxes: &[f32],
    regions: &[[f64; 4]],
    score_threshold: f64,
) -> Result<Vec<(usize, RawBox)>> {
    let kept = [
        (COCO_PERSON, Some(ObjectClass::Person)),
        (COCO_CAR, Some(ObjectClass::Car)),
    ];
    Ok(
        decode_classes(scores, classes, boxes, regions, score_threshold, &kept)?
            .into_iter()
            .filter_map(|(k, class, bbox, score, edge_sigma)| {
                class.map(|class| {
                    (
                        k,
                        RawBox {
                            class,
                            bbox,
                            score,
                            keypoints: None,
                            edge_sigma_px: Some(edge_sigma),
                        },
                    )
                })
            })
            .collect(),
    )
}

/// One decoded box of [`decode_classes`]: view index, the class (`None` for a confuser class),
/// box in image pixels, score, the σ of its top and of its bottom edge in image pixels
/// ([`dfl_sigma`]).
type Decoded = (usize, Option<ObjectClass>, [f64; 4], f64, EdgeNoise);

/// The decoder of [`decode_views`] for the COCO indices of `wanted`, each with the class it is
/// reported as (`None`: a class kept only to rule out confusions, [`CONFUSERS`]).
fn decode_classes(
    scores: &[f32],
    classes: usize,
    boxes: &[f32],
    regions: &[[f64; 4]],
    score_threshold: f64,
    wanted: &[(usize, Option<ObjectClass>)],
) -> Result<Vec<Decoded>> {
    let n = strip_anchors(regions.len());
    if scores.len() != n * classes || boxes.len() != n * 4 * BINS || classes <= COCO_TRUCK {
        return Err(bad(format!(
            "decode: {} scores, {} box values for {n} anchors",
            scores.len(),
            boxes.len()
        )));
    }
    let side = INPUT_SIZE as f64;
    let pitch = side + STRIP_GAP as f64;
    let (sw, sh) = (strip_width(regions.len()), INPUT_SIZE as usize);
    let mut out = Vec::new();
    let mut anchor = 0usize;
    for &stride in &STRIDES {
        let (gw, gh) = (sw / stride, sh / stride);
        for cell in 0..gw * gh {
            let i = anchor + cell;
            let cx_strip = ((cell % gw) as f64 + 0.5) * stride as f64;
            let k = (cx_strip / pitch).floor() as usize;
            let cx = cx_strip - k as f64 * pitch;
            let Some(&[rx, ry, rx1, ry1]) = regions.get(k) else {
                continue;
            };
            if cx >= side {
                continue;
            }
            let cy = ((cell / gw) as f64 + 0.5) * stride as f64;
            let (rw, rh) = (rx1 - rx, ry1 - ry);
            let (sx, sy) = (rw / side, rh / side);
            for &(cls, class) in wanted {
                let Some(&score) = scores.get(i * classes + cls) else {
                    continue;
                };
                let score = f64::from(score);
                if score < score_threshold {
                    continue;
                }
                let d = &boxes[i * 4 * BINS..(i + 1) * 4 * BINS];
                let side_bins = |k: usize| &d[k * BINS..(k + 1) * BINS];
                let dist = |k: usize| dfl_expectation(side_bins(k)) * stride as f64;
                let (l, t, r, b) = (dist(0), dist(1), dist(2), dist(3));
                // sides 1 and 3 are the top and bottom, in bins of `stride` input rows of `sy`
                // image rows each
                let to_px = stride as f64 * sy;
                let edge_sigma = EdgeNoise {
                    top: dfl_sigma(side_bins(1)) * to_px,
                    bottom: dfl_sigma(side_bins(3)) * to_px,
                };
                let bbox = [
                    rx + ((cx - l) * sx).clamp(0.0, rw),
                    ry + ((cy - t) * sy).clamp(0.0, rh),
                    rx + ((cx + r) * sx).clamp(0.0, rw),
                    ry + ((cy + b) * sy).clamp(0.0, rh),
                ];
                if bbox[2] > bbox[0] && bbox[3] > bbox[1] {
                    out.push((k, class, bbox, score, edge_sigma));
                }
            }
        }
        anchor += gw * gh;
    }
    Ok(out)
}

/// Standard deviation of one side's bin distribution (the softmax of its logits), in bins: the
/// network's own uncertainty of that edge (Li et al. 2020, "Generalized Focal Loss", §3.3: the
/// Distribution Focal Loss learns a flat distribution where the edge is ambiguous, a sharp one
/// where it is clear). On the KITTI dev frames it grows with the box (medians 3.3 image px on cars
/// under 25 px, 4.0 px at 25–50 px, 7.3 px at 50 px and over) and follows each edge's error
/// against the labels (31 correct boxes: correlation with the error 0.78 at the top, 0.32 at the
/// bottom; RMS of error / σ 0.78 and 0.64, on boxes that match a label, which leaves out the
/// misplaced ones): `examples/bench_detect.rs --labels`, box-edge table. Each edge keeps its own
/// σ ([`EdgeNoise`]): the mean of the two followed the errors less (0.77 and 0.25).
pub fn dfl_sigma(logits: &[f32]) -> f64 {
    let m = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let (mut sum, mut first, mut second) = (0.0f64, 0.0f64, 0.0f64);
    for (k, &v) in logits.iter().enumerate() {
        let e = f64::from(v - m).exp();
        let k = k as f64;
        sum += e;
        first += e * k;
        second += e * k * k;
    }
    if sum > 0.0 {
        let mean = first / sum;
        (second / sum - mean * mean).max(0.0).sqrt()
    } else {
        0.0
    }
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
    use super::BINS;

    #[test]
    fn an_edge_distributions_sigma_is_its_spread_in_bins() {
        // one bin: certain
        let mut sharp = [-50.0f32; BINS];
        sharp[3] = 10.0;
        assert!(super::dfl_sigma(&sharp) < 1e-6);
        // all bins alike: the uniform distribution over 0..BINS-1
        let flat = [0.0f32; BINS];
        let n = BINS as f64;
        let uniform = ((n * n - 1.0) / 12.0).sqrt();
        assert!((super::dfl_sigma(&flat) - uniform).abs() < 1e-9);
        // two neighbouring bins alike: ±0.5
        let mut two = [-50.0f32; BINS];
        two[2] = 0.0;
        two[3] = 0.0;
        assert!((super::dfl_sigma(&two) - 0.5).abs() < 1e-6);
    }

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
            edge_sigma_px: None,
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
