//! MoveNet MultiPose Lightning: up to 6 skeletons (17 COCO keypoints) per pass, matched to person boxes.
//!
//! The TorchScript module (`assets/models/movenet-multipose-256.pt`) takes `[1, 256, 256, 3]` int32
//! RGB 0..255 and returns `[1, 6, 56]`: per person 17 × (y, x, score) normalised to the input, then
//! ymin, xmin, ymax, xmax, score.
//!
//! # Conventions
//! A region (the whole image or a crop) is letterboxed into the 256×256 input: scaled by
//! `256 / max(w, h)` (antialiased bilinear), placed at the top-left, zero padding right/bottom.
//! Keypoints and boxes are returned in image pixels ([`super`] conventions).

#[cfg(svm_torch)]
use tch::{CModule, Kind, Tensor};

pub use super::keypoints::NUM_KEYPOINTS;
#[cfg(svm_torch)]
use super::nanodet::{image_tensor, resize};
use super::{iou, ObjectClass, RawBox};
#[cfg(svm_torch)]
use super::{to_vec_f32, torch_err, DetectError, PoseMode, Result};

/// Network input side of the converted module (one `.pt` per size; see tools/README.md).
pub const INPUT_SIZE: i64 = 256;
/// People per pass (the model's fixed output).
pub const MAX_POSES: usize = 6;
/// Values per person in the output: 17 × 3 keypoint values + 4 box + 1 score.
pub const VALUES_PER_POSE: usize = 56;
/// Poses below this score are dropped (TF Hub's MoveNet MultiPose example uses 0.2 for display).
pub const MIN_POSE_SCORE: f64 = 0.2;
/// A skeleton is matched to a person box when their IoU exceeds this (boxes of the same person
/// from two networks agree well above it; neighbours in a crowd mostly stay below).
pub const MATCH_IOU: f64 = 0.3;
/// Crop margin around a person box for the crop pass, as a fraction of the box's larger side
/// (context MoveNet needs at the extremities, e.g. a raised arm or a foot cut by a tight box).
pub const CROP_MARGIN: f64 = 0.1;
/// Largest grid side of the crop mosaic: a pass packs its crops into a `rows × cols` grid of cells
/// (each `256 / cols` wide and `256 / rows` tall, one letterboxed crop per cell), with rows and cols
/// in `1..=MOSAIC_MAX_SIDE` — at most 9 cells, beyond MoveNet's 6 people per pass.
pub const MOSAIC_MAX_SIDE: usize = 3;
/// Default crops per MoveNet pass: three (a 1 × 3 grid of 85 × 256 columns, which a standing
/// person's box — about 0.4 as wide as tall — fills at ~210 px tall). Six per pass (2 × 3 cells of
/// 85 × 128, one pass for six people) is faster but found skeletons for 11 of the test photos' 15
/// people where three per pass found 14 (examples/bench_detect.rs).
pub const DEFAULT_CROPS_PER_PASS: usize = 3;

/// Grid `(rows, cols)` for a pass over crops of the given `(width, height)` in pixels: among the
/// grids with at least one cell per crop, the one whose smallest crop scale (cell fit, letterboxed)
/// is largest; ties go to the grid with fewer cells. `None` for no crops or more than the largest
/// grid holds.
pub fn mosaic_grid(sizes: &[(f64, f64)]) -> Option<(usize, usize)> {
    if sizes.is_empty() || sizes.len() > MOSAIC_MAX_SIDE * MOSAIC_MAX_SIDE {
        return None;
    }
    let n = INPUT_SIZE as f64;
    let mut best: Option<(f64, usize, (usize, usize))> = None;
    for rows in 1..=MOSAIC_MAX_SIDE {
        for cols in 1..=MOSAIC_MAX_SIDE {
            if rows * cols < sizes.len() {
                continue;
            }
            let (cw, ch) = (n / cols as f64, n / rows as f64);
            let worst = sizes
                .iter()
                .map(|&(w, h)| (cw / w.max(1.0)).min(ch / h.max(1.0)))
                .fold(f64::INFINITY, f64::min);
            let better = match best {
                None => true,
                Some((s, cells, _)) => {
                    worst > s * (1.0 + 1e-9) || (worst >= s * (1.0 - 1e-9) && rows * cols < cells)
                }
            };
            if better {
                best = Some((worst, rows * cols, (rows, cols)));
            }
        }
    }
    best.map(|(_, _, g)| g)
}

/// One skeleton in image pixels.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// 17 × `[x, y, score]`, COCO order.
    pub keypoints: Vec<[f64; 3]>,
    /// `[x1, y1, x2, y2]` box predicted by MoveNet.
    pub bbox: [f64; 4],
    /// Person score.
    pub score: f64,
}

/// A MoveNet loaded on its first use ([`Lazy::get`]): a photo whose boxes hold no person to crop
/// and no doubtful person to confirm never loads it (40–90 ms of the detector's start-up on 2
/// cores, `bench_command`'s `load-movenet`), and one with people loads it where it would have
/// waited for it anyway, before the first crop pass.
#[cfg(svm_torch)]
#[derive(Debug)]
pub struct Lazy {
    load: fn() -> Result<CModule>,
    model: std::sync::OnceLock<MoveNet>,
}

#[cfg(svm_torch)]
impl Lazy {
    /// A MoveNet that `load` makes on the first [`Lazy::get`].
    pub fn new(load: fn() -> Result<CModule>) -> Self {
        Self {
            load,
            model: std::sync::OnceLock::new(),
        }
    }

    /// The model, loaded now if it is not yet (a failed load is tried again on the next call).
    pub fn get(&self) -> Result<&MoveNet> {
        if let Some(m) = self.model.get() {
            return Ok(m);
        }
        let m = MoveNet::new(crate::timing::time("load-movenet", self.load)?);
        // Two threads may load it at once: the first stored is kept, the other dropped.
        Ok(self.model.get_or_init(|| m))
    }
}

/// MoveNet wrapper.
#[cfg(svm_torch)]
#[derive(Debug)]
pub struct MoveNet {
    module: CModule,
}

#[cfg(svm_torch)]
impl MoveNet {
    /// Wraps a loaded module.
    pub fn new(module: CModule) -> Self {
        Self { module }
    }

    /// Raw forward pass on a `[1, 256, 256, 3]` int32 tensor: the flattened `[6 × 56]` output.
    pub fn forward_raw(&self, input: &Tensor) -> Result<Vec<f32>> {
        let out = self
            .module
            .forward_ts(&[input])
            .map_err(torch_err("MoveNet forward"))?;
        if out.size() != [1, MAX_POSES as i64, VALUES_PER_POSE as i64] {
            return Err(DetectError::BadOutput {
                what: "MoveNet",
                detail: format!("shape {:?}", out.size()),
            });
        }
        to_vec_f32(&out, "MoveNet output")
    }

    /// Skeletons on the whole image (`crop = None`) or inside `crop` (`[x1, y1, x2, y2]` pixels).
    pub fn run(&self, img: &image::RgbImage, crop: Option<[f64; 4]>) -> Result<Vec<Pose>> {
        let full = image_tensor(img)?;
        self.run_tensor(&full, img.width(), img.height(), crop)
    }

    /// As [`MoveNet::run`] on an [`image_tensor`].
    pub fn run_tensor(
        &self,
        full: &Tensor,
        w: u32,
        h: u32,
        crop: Option<[f64; 4]>,
    ) -> Result<Vec<Pose>> {
        let (x0, y0, x1, y1) = match crop {
            None => (0i64, 0i64, i64::from(w), i64::from(h)),
            Some(c) => (
                c[0].floor().max(0.0) as i64,
                c[1].floor().max(0.0) as i64,
                (c[2].ceil() as i64).min(i64::from(w)),
                (c[3].ceil() as i64).min(i64::from(h)),
            ),
        };
        let (rw, rh) = (x1 - x0, y1 - y0);
        if rw < 2 || rh < 2 {
            return Ok(Vec::new());
        }
        let region = full
            .f_narrow(2, y0, rh)
            .and_then(|t| t.f_narrow(3, x0, rw))
            .map_err(torch_err("MoveNet crop"))?;
        let scale = INPUT_SIZE as f64 / rw.max(rh) as f64;
        let nw = ((rw as f64 * scale).round() as i64).clamp(1, INPUT_SIZE);
        let nh = ((rh as f64 * scale).round() as i64).clamp(1, INPUT_SIZE);
        let resized = resize(&region, nh, nw)?;
        let padded = resized
            .f_constant_pad_nd([0, INPUT_SIZE - nw, 0, INPUT_SIZE - nh])
            .map_err(torch_err("MoveNet preprocessing"))?;
        let input = to_network_input(&padded)?;
        let raw = self.forward_raw(&input)?;
        // normalised input coordinate → image pixel: v · 256 input pixels, ÷ (nw / rw) per axis
        let (kx, ky) = (
            INPUT_SIZE as f64 * rw as f64 / nw as f64,
            INPUT_SIZE as f64 * rh as f64 / nh as f64,
        );
        let to_x = |v: f32| x0 as f64 + f64::from(v) * kx;
        let to_y = |v: f32| y0 as f64 + f64::from(v) * ky;
        Ok(decode(&raw, to_x, to_y))
    }
}

#[cfg(svm_torch)]
impl MoveNet {
    /// Skeletons inside each of `crops` (`[x1, y1, x2, y2]` image pixels), `per_pass` crops per
    /// MoveNet pass (clamped to `1..=`[`MAX_POSES`]), each pass laid out by [`mosaic_grid`];
    /// returns the poses found in each crop, in image pixels.
    pub fn run_mosaic(
        &self,
        full: &Tensor,
        w: u32,
        h: u32,
        crops: &[[f64; 4]],
        per_pass: usize,
    ) -> Result<Vec<Vec<Pose>>> {
        let mut out = Vec::with_capacity(crops.len());
        for group in crops.chunks(per_pass.clamp(1, MAX_POSES)) {
            out.extend(self.mosaic_pass(full, w, h, group)?);
        }
        Ok(out)
    }

    fn mosaic_pass(
        &self,
        full: &Tensor,
        w: u32,
        h: u32,
        crops: &[[f64; 4]],
    ) -> Result<Vec<Vec<Pose>>> {
        let e = torch_err("MoveNet mosaic");
        // integer pixel regions, clipped to the image
        let regions: Vec<(i64, i64, i64, i64)> = crops
            .iter()
            .map(|crop| {
                let x0 = crop[0].floor().max(0.0) as i64;
                let y0 = crop[1].floor().max(0.0) as i64;
                let x1 = (crop[2].ceil() as i64).min(i64::from(w));
                let y1 = (crop[3].ceil() as i64).min(i64::from(h));
                (x0, y0, x1 - x0, y1 - y0)
            })
            .collect();
        let sizes: Vec<(f64, f64)> = regions
            .iter()
            .map(|r| (r.2.max(1) as f64, r.3.max(1) as f64))
            .collect();
        let Some((rows, cols)) = mosaic_grid(&sizes) else {
            return Ok(vec![Vec::new(); crops.len()]);
        };
        let cell_w = INPUT_SIZE / cols as i64;
        let cell_h = INPUT_SIZE / rows as i64;
        let canvas = Tensor::f_zeros(
            [1, 3, INPUT_SIZE, INPUT_SIZE],
            (Kind::Float, tch::Device::Cpu),
        )
        .map_err(e)?;
        // per cell (row-major): (x0, y0, scale, cell offset), or None for a degenerate crop
        let mut cells = Vec::with_capacity(crops.len());
        for (c, &(x0, y0, rw, rh)) in regions.iter().enumerate() {
            if rw < 2 || rh < 2 {
                cells.push(None);
                continue;
            }
            let scale = (cell_w as f64 / rw as f64).min(cell_h as f64 / rh as f64);
            let nw = ((rw as f64 * scale).round() as i64).clamp(1, cell_w);
            let nh = ((rh as f64 * scale).round() as i64).clamp(1, cell_h);
            let region = full
                .f_narrow(2, y0, rh)
                .and_then(|t| t.f_narrow(3, x0, rw))
                .map_err(torch_err("MoveNet crop"))?;
            let resized = resize(&region, nh, nw)?;
            let off = ((c % cols) as i64 * cell_w, (c / cols) as i64 * cell_h);
            let mut dst = canvas
                .f_narrow(3, off.0, nw)
                .and_then(|t| t.f_narrow(2, off.1, nh))
                .map_err(torch_err("MoveNet mosaic"))?;
            dst.f_copy_(&resized).map_err(torch_err("MoveNet mosaic"))?;
            cells.push(Some((
                x0 as f64,
                y0 as f64,
                (nw as f64 / rw as f64, nh as f64 / rh as f64),
                (off.0 as f64, off.1 as f64),
            )));
        }
        let input = to_network_input(&canvas)?;
        let raw = self.forward_raw(&input)?;
        let n = INPUT_SIZE as f64;
        let poses = decode(&raw, |v| f64::from(v) * n, |v| f64::from(v) * n);
        let mut per_cell: Vec<Vec<Pose>> = vec![Vec::new(); crops.len()];
        for p in poses {
            // each pose belongs to the cell holding its box centre
            let cx = 0.5 * (p.bbox[0] + p.bbox[2]);
            let cy = 0.5 * (p.bbox[1] + p.bbox[3]);
            let col = ((cx / cell_w as f64).floor().max(0.0) as usize).min(cols - 1);
            let row = ((cy / cell_h as f64).floor().max(0.0) as usize).min(rows - 1);
            let c = row * cols + col;
            let Some(Some((x0, y0, (sx, sy), off))) = cells.get(c).copied() else {
                continue;
            };
            let map = |q: [f64; 2]| [x0 + (q[0] - off.0) / sx, y0 + (q[1] - off.1) / sy];
            let keypoints = p
                .keypoints
                .iter()
                .map(|k| {
                    let m = map([k[0], k[1]]);
                    [m[0], m[1], k[2]]
                })
                .collect();
            let a = map([p.bbox[0], p.bbox[1]]);
            let b = map([p.bbox[2], p.bbox[3]]);
            per_cell[c].push(Pose {
                keypoints,
                bbox: [a[0], a[1], b[0], b[1]],
                score: p.score,
            });
        }
        Ok(per_cell)
    }
}

/// `[1, 3, 256, 256]` f32 0..255 → MoveNet's `[1, 256, 256, 3]` int32.
#[cfg(svm_torch)]
fn to_network_input(t: &Tensor) -> Result<Tensor> {
    t.f_round()
        .and_then(|t| t.f_clamp(0.0, 255.0))
        .and_then(|t| t.f_permute([0, 2, 3, 1]))
        .and_then(|t| t.f_contiguous())
        .and_then(|t| t.f_to_kind(Kind::Int))
        .map_err(torch_err("MoveNet preprocessing"))
}

/// Parses the raw `[6 × 56]` output into poses above [`MIN_POSE_SCORE`], mapping normalised
/// coordinates with `to_x`, `to_y`.
pub fn decode(raw: &[f32], to_x: impl Fn(f32) -> f64, to_y: impl Fn(f32) -> f64) -> Vec<Pose> {
    raw.chunks_exact(VALUES_PER_POSE)
        .filter_map(|p| {
            let score = f64::from(p[55]);
            if score < MIN_POSE_SCORE {
                return None;
            }
            let keypoints = (0..NUM_KEYPOINTS)
                .map(|k| [to_x(p[3 * k + 1]), to_y(p[3 * k]), f64::from(p[3 * k + 2])])
                .collect();
            let bbox = [to_x(p[52]), to_y(p[51]), to_x(p[54]), to_y(p[53])];
            Some(Pose {
                keypoints,
                bbox,
                score,
            })
        })
        .collect()
}

/// Greedy matching of poses to person boxes by IoU (> [`MATCH_IOU`]), best pairs first.
/// Returns, per box index, the matched pose index.
pub fn match_poses(boxes: &[RawBox], poses: &[Pose]) -> Vec<Option<usize>> {
    let mut pairs = Vec::new();
    for (bi, b) in boxes.iter().enumerate() {
        if b.class != ObjectClass::Person {
            continue;
        }
        for (pi, p) in poses.iter().enumerate() {
            let v = iou(&b.bbox, &p.bbox);
            if v > MATCH_IOU {
                pairs.push((v, bi, pi));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out = vec![None; boxes.len()];
    let mut used = vec![false; poses.len()];
    for (_, bi, pi) in pairs {
        if out[bi].is_none() && !used[pi] {
            out[bi] = Some(pi);
            used[pi] = true;
        }
    }
    out
}

/// Crop around a box, expanded on every side by [`CROP_MARGIN`] of its larger side.
pub fn crop_around(b: &[f64; 4]) -> [f64; 4] {
    let m = CROP_MARGIN * (b[2] - b[0]).max(b[3] - b[1]);
    [b[0] - m, b[1] - m, b[2] + m, b[3] + m]
}

/// How the crop passes of [`attach_keypoints`] are planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropPlan {
    /// Most person crops per image.
    pub max_crops: usize,
    /// Crops tiled into one MoveNet pass (clamped to `1..=`[`MAX_POSES`]).
    pub per_pass: usize,
    /// Crop every person. When false, people whose box alone already rules them out as a scale
    /// reference (truncated, too small, overlapping: [`super::usability::box_reasons`]) only fill
    /// cells left free in the passes the candidate references need, and never cost a pass.
    pub all_people: bool,
}

/// Attaches keypoints to the person boxes that have none, following `mode`; crops are chosen by
/// `plan`, references (by `usability`) and larger boxes first.
#[cfg(svm_torch)]
#[allow(clippy::too_many_arguments)]
pub fn attach_keypoints(
    m: &Lazy,
    full: &Tensor,
    w: u32,
    h: u32,
    boxes: &mut [RawBox],
    mode: PoseMode,
    plan: CropPlan,
    usability: &super::usability::UsabilityOptions,
) -> Result<()> {
    if matches!(mode, PoseMode::WholeImage | PoseMode::WholeThenCrops) {
        let poses = m.get()?.run_tensor(full, w, h, None)?;
        for (bi, pi) in match_poses(boxes, &poses).into_iter().enumerate() {
            if let (Some(pi), None) = (pi, &boxes[bi].keypoints) {
                boxes[bi].keypoints = Some(poses[pi].keypoints.clone());
            }
        }
    }
    if matches!(mode, PoseMode::WholeThenCrops | PoseMode::Crops) {
        let todo = plan_crops(boxes, w, h, plan, usability);
        if todo.is_empty() {
            return Ok(());
        }
        let crops: Vec<[f64; 4]> = todo
            .iter()
            .map(|&bi| crop_around(&boxes[bi].bbox))
            .collect();
        let found = m.get()?.run_mosaic(full, w, h, &crops, plan.per_pass)?;
        for (&bi, poses) in todo.iter().zip(&found) {
            let one = std::slice::from_ref(&boxes[bi]);
            if let Some(Some(pi)) = match_poses(one, poses).first() {
                boxes[bi].keypoints = Some(poses[*pi].keypoints.clone());
            }
        }
    }
    Ok(())
}

/// The doubtful people a skeleton confirms ([`super::nanodet::TiledBoxes::pose_candidates`]): the
/// largest `plan.per_pass` of them are cropped into one MoveNet pass, and a candidate whose crop
/// holds a matching skeleton of a whole upright person
/// ([`super::usability::whole_upright_skeleton`]) is returned with its keypoints.
#[cfg(svm_torch)]
pub fn confirm_people(
    m: &Lazy,
    full: &Tensor,
    w: u32,
    h: u32,
    mut candidates: Vec<RawBox>,
    plan: CropPlan,
    usability: &super::usability::UsabilityOptions,
) -> Result<Vec<RawBox>> {
    if candidates.is_empty() {
        return Ok(candidates);
    }
    candidates.sort_by(|a, b| super::area(&b.bbox).total_cmp(&super::area(&a.bbox)));
    candidates.truncate(plan.per_pass.clamp(1, MAX_POSES));
    let crops: Vec<[f64; 4]> = candidates.iter().map(|b| crop_around(&b.bbox)).collect();
    let found = m.get()?.run_mosaic(full, w, h, &crops, plan.per_pass)?;
    Ok(candidates
        .into_iter()
        .zip(found)
        .filter_map(|(mut b, poses)| {
            let pi = (*match_poses(std::slice::from_ref(&b), &poses).first()?)?;
            let k = &poses[pi].keypoints;
            super::usability::whole_upright_skeleton(k, &b.bbox, usability).then(|| {
                b.keypoints = Some(k.clone());
                b
            })
        })
        .collect())
}

/// The person boxes (indices) to crop, in pass order: candidate references largest first, then —
/// unless `plan.all_people` — the others largest first, only as far as the references' passes have
/// free cells.
pub fn plan_crops(
    boxes: &[RawBox],
    w: u32,
    h: u32,
    plan: CropPlan,
    usability: &super::usability::UsabilityOptions,
) -> Vec<usize> {
    let by_area = |v: &mut Vec<usize>| {
        v.sort_by(|&a, &b| super::area(&boxes[b].bbox).total_cmp(&super::area(&boxes[a].bbox)));
    };
    let (fw, fh) = (f64::from(w), f64::from(h));
    let (mut refs, mut others): (Vec<usize>, Vec<usize>) = (0..boxes.len())
        .filter(|&i| boxes[i].class == ObjectClass::Person && boxes[i].keypoints.is_none())
        .partition(|&i| {
            plan.all_people || super::usability::box_reasons(i, boxes, fw, fh, usability).is_empty()
        });
    by_area(&mut refs);
    by_area(&mut others);
    refs.truncate(plan.max_crops);
    let per_pass = plan.per_pass.clamp(1, MAX_POSES);
    let free = refs.len().div_ceil(per_pass) * per_pass - refs.len();
    let room = free.min(plan.max_crops - refs.len());
    refs.extend(others.into_iter().take(room));
    refs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_maps_and_filters() {
        let mut raw = vec![0.0f32; MAX_POSES * VALUES_PER_POSE];
        let p = &mut raw[..VALUES_PER_POSE];
        p[0] = 0.25; // nose y
        p[1] = 0.5; // nose x
        p[2] = 0.9;
        p[51..56].copy_from_slice(&[0.1, 0.2, 0.9, 0.8, 0.7]);
        let poses = decode(&raw, |x| f64::from(x) * 100.0, |y| f64::from(y) * 200.0);
        assert_eq!(poses.len(), 1);
        assert_eq!(poses[0].keypoints[0], [50.0, 50.0, 0.8999999761581421]);
        assert!((poses[0].bbox[0] - 20.0).abs() < 1e-5 && (poses[0].bbox[3] - 180.0).abs() < 1e-5);
    }

    #[test]
    fn matching_is_one_to_one() {
        let b = |x: f64| RawBox {
            class: ObjectClass::Person,
            bbox: [x, 0.0, x + 10.0, 30.0],
            score: 0.9,
            keypoints: None,
            edge_sigma_px: None,
        };
        let p = |x: f64| Pose {
            keypoints: vec![[0.0; 3]; 17],
            bbox: [x, 0.0, x + 10.0, 30.0],
            score: 0.5,
        };
        let m = match_poses(&[b(0.0), b(100.0), b(200.0)], &[p(101.0), p(1.0)]);
        assert_eq!(m, vec![Some(1), Some(0), None]);
    }

    #[test]
    fn mosaic_grid_fits_the_crops() {
        // one standing person: the whole input, not a third of it
        assert_eq!(mosaic_grid(&[(40.0, 100.0)]), Some((1, 1)));
        // three standing people side by side in columns
        assert_eq!(mosaic_grid(&[(40.0, 100.0); 3]), Some((1, 3)));
        // two wide crops (cars) stack in rows
        assert_eq!(mosaic_grid(&[(200.0, 80.0); 2]), Some((2, 1)));
        // six people: 2 × 3 cells of 85 × 128 px beat 3 × 2 cells of 128 × 85 px
        assert_eq!(mosaic_grid(&[(40.0, 100.0); 6]), Some((2, 3)));
        assert_eq!(mosaic_grid(&[]), None);
        assert_eq!(mosaic_grid(&[(1.0, 1.0); 10]), None);
    }

    #[test]
    fn crop_plan_puts_references_first_and_costs_no_pass_for_the_rest() {
        let person = |x: f64, y2: f64, tall: f64| RawBox {
            class: ObjectClass::Person,
            bbox: [x, y2 - tall, x + 0.4 * tall, y2],
            score: 0.9,
            keypoints: None,
            edge_sigma_px: None,
        };
        let o = super::super::usability::UsabilityOptions::default();
        // 0: truncated at the bottom (largest), 1–4: candidate references, 5: too small
        let boxes = vec![
            person(10.0, 480.0, 300.0),
            person(200.0, 400.0, 120.0),
            person(300.0, 400.0, 110.0),
            person(400.0, 400.0, 100.0),
            person(500.0, 400.0, 90.0),
            person(600.0, 300.0, 10.0),
        ];
        let plan = |all, per_pass, max_crops| CropPlan {
            max_crops,
            per_pass,
            all_people: all,
        };
        // four references need two passes of three: the two free cells go to the others,
        // largest first
        assert_eq!(
            plan_crops(&boxes, 640, 480, plan(false, 3, 16), &o),
            vec![1, 2, 3, 4, 0, 5]
        );
        // one pass of six holds the four references and both others
        assert_eq!(
            plan_crops(&boxes, 640, 480, plan(false, 6, 16), &o),
            vec![1, 2, 3, 4, 0, 5]
        );
        // three per pass with three references: no free cell, no extra pass
        assert_eq!(
            plan_crops(&boxes[..4], 640, 480, plan(false, 3, 16), &o),
            vec![1, 2, 3]
        );
        // every person, largest first
        assert_eq!(
            plan_crops(&boxes[..4], 640, 480, plan(true, 3, 16), &o),
            vec![0, 1, 2, 3]
        );
        // the budget caps the references too
        assert_eq!(
            plan_crops(&boxes, 640, 480, plan(false, 3, 2), &o),
            vec![1, 2]
        );
        // no reference: no pass at all
        assert!(plan_crops(&[boxes[0].clone()], 640, 480, plan(false, 3, 16), &o).is_empty());
    }
}
