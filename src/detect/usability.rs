//! Usability of detected objects as metric ground references, amodal person boxes and upright ratio.
//!
//! The paper (Zhu et al. 2020) counts a person only when head and ankles are visible, and uses
//! keypoints to keep sitting or bending people from spoiling the scale (SN-L3-kps-can). Here each
//! object gets `usable` and a `reason` listing every failed check:
//! - `truncated by the frame (top|bottom|left|right)`: the box touches the image border;
//! - `too small`: box height below [`UsabilityOptions::min_height_px`] (cars:
//!   [`UsabilityOptions::min_car_height_px`]);
//! - `no keypoints` (people without a matched skeleton, when keypoints are required); a small
//!   upright person whose box passes every other check is a box-only reference candidate
//!   ([`Detection::box_only`], usable with [`UsabilityOptions::box_only_people`]);
//! - `head not visible` / `feet not visible`: no confident nose/eye/ear, or no confident ankle;
//! - `overlapping`: a large part of the box is covered by an object in front of it (whose box
//!   reaches lower in the image, i.e. nearer the camera on a common ground plane).
//!
//! A car box lying mostly inside the box of a nearer car is not reported at all ([`hidden_car`],
//! [`UsabilityOptions::drop_hidden_cars`]), after the other boxes' verdicts.
//!
//! # Conventions
//! Boxes and keypoints in image pixels, as in [`super`]. A keypoint counts as visible when its score
//! is at least [`UsabilityOptions::min_keypoint_score`].

use super::keypoints::NUM_KEYPOINTS;
use super::{area, intersection, Detection, ObjectClass, RawBox};
use crate::objects::EdgeNoise;

/// COCO keypoint indices ([`super::keypoints`]).
pub use super::keypoints as kp;

/// Anthropometric heights as fractions of stature (Drillis & Contini 1966, as tabulated in Winter,
/// "Biomechanics and Motor Control of Human Movement"): eye 0.936, shoulder 0.818, knee 0.285,
/// ankle 0.039. Head top above the eyes, in units of the eye-to-shoulder distance:
/// (1 − 0.936) / (0.936 − 0.818).
pub const HEAD_TOP_OVER_EYE_SHOULDER: f64 = (1.0 - 0.936) / (0.936 - 0.818);
/// Soles below the ankles, in units of the knee-to-ankle distance: 0.039 / (0.285 − 0.039).
pub const SOLE_OVER_KNEE_ANKLE: f64 = 0.039 / (0.285 - 0.039);

/// Thresholds of the usability checks.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UsabilityOptions {
    /// Boxes within this many pixels of a border are truncated.
    pub border_margin_px: f64,
    /// Minimum box height in pixels.
    pub min_height_px: f64,
    /// Minimum box height of a car in pixels (at least [`UsabilityOptions::min_height_px`]).
    pub min_car_height_px: f64,
    /// Minimum keypoint score of a visible keypoint.
    pub min_keypoint_score: f64,
    /// Fraction of a box's area covered by an object in front above which it is "overlapping".
    pub max_covered_fraction: f64,
    /// People without keypoints are not usable (the paper requires visible head and ankles).
    pub require_keypoints: bool,
    /// Small, distant people without keypoints whose box alone passes every check
    /// ([`Detection::box_only`]) are usable, their boxes carrying the detector's edge noise
    /// ([`Detection::box_noise_px`]) like every detection. Still off by default: not yet measured
    /// end to end on real photos.
    pub box_only_people: bool,
    /// Cars from [`SMALL_CAR_MIN_HEIGHT_PX`] up to [`UsabilityOptions::min_car_height_px`] tall
    /// that pass every other check are usable, as a fallback (see [`SMALL_CAR_FALLBACK_REASON`]);
    /// their edge noise ([`Detection::box_noise_px`]) is a large part of their height.
    #[serde(default = "yes")]
    pub small_cars: bool,
    /// Car boxes lying more than [`HIDDEN_CAR_FRACTION`] inside the box of a nearer car are not
    /// reported ([`hidden_car`]).
    #[serde(default = "yes")]
    pub drop_hidden_cars: bool,
}

fn yes() -> bool {
    true
}

/// Smallest small-car reference ([`UsabilityOptions::small_cars`]): 12 px. A distant car on a
/// dash-cam frame is 12–25 px tall: on the KITTI dev frames the only usable cars of three frames
/// are 17–19 px tall by their labels, and NanoDet-m's boxes of them are 13–17 px (their tops lower
/// than the labels'). Below 12 px a 3 px edge error (the detector's [`DETECTOR_EDGE_NOISE_NET_PX`]
/// in the tiles of such a frame) is over a quarter of the height, twice the car
/// height prior's own spread (0.21 / 1.59 m = 13 %).
pub const SMALL_CAR_MIN_HEIGHT_PX: f64 = 12.0;
/// Box-edge noise (σ of the top and of the bottom edge) of a box detector that gives no σ of its
/// own ([`super::RawBox::edge_sigma_px`]: a user's TorchScript model), in pixels of its input, as
/// measured for NanoDet-m's 416² views: 3.4. On the KITTI dev frames the correct car boxes 25–50 px
/// tall are off the labels by a median 2.0 px at the top and 2.2 px at the bottom (under 25 px:
/// 1.6 and 0.3 px; 50 px and over: 2.9 and 1.9 px, with longer tails), in tiles showing the frame
/// at 416 / 375 = 1.11 network px per photo px: a median of ~2.3 network px, and σ = 1.48 × 2.3
/// (the median absolute error of a Gaussian is 0.67 σ) (examples/bench_detect.rs `--labels`,
/// box-edge table). The regression works on stride-8 cells whatever the photo, so the error scales
/// with the view's own resolution: ~3 px on a dash-cam frame, ~8.8 px at 1080p, where the photo
/// is shrunk 2.6× into the network ([`fallback_edge_noise_px`]). NanoDet-m's own boxes carry the σ of
/// their edge distributions instead (`super::nanodet::dfl_sigma`, the same 3–5 px on these cars).
/// The estimator (`crate::estimate`) adds it in quadrature to its relative term (2 % of the
/// height).
pub const DETECTOR_EDGE_NOISE_NET_PX: f64 = 3.4;

/// The box-edge noise (σ, photo pixels) of a detected box whose model gives no σ of its own
/// ([`super::RawBox::edge_sigma_px`]): [`DETECTOR_EDGE_NOISE_NET_PX`] at the resolution of a
/// 416-row view of the whole photo (the view NanoDet-m sees every photo in): a user's model's
/// input scale is unknown, so its boxes are taken to be as precise as that.
pub fn fallback_edge_noise_px(height: u32) -> f64 {
    DETECTOR_EDGE_NOISE_NET_PX * f64::from(height.max(1)) / super::tiling::NET_SIDE
}

/// Smallest box-only person reference ([`Detection::box_only`]): 40 px, issue 15's smallest band of
/// usable people.
pub const BOX_ONLY_MIN_HEIGHT_PX: f64 = 40.0;
/// Largest box-only person reference: 80 px. Above it MoveNet's crops find keypoints reliably (14 of
/// 15 people of the test photos, examples/bench_detect.rs), so a taller person without them is
/// more likely hidden in part or not standing.
pub const BOX_ONLY_MAX_HEIGHT_PX: f64 = 80.0;
/// Height over width of an upright person's box: 2–5. A standing adult's box is about 2.5–4 times
/// as tall as wide (shoulder width ≈ 0.26 of stature, Drillis & Contini 1966, plus arms and a
/// stride); a squatting or sitting person's is under 2, a pole's or a cut-out strip's over 5.
pub const UPRIGHT_ASPECT: (f64, f64) = (2.0, 5.0);

/// A box edge within 2 px of the border: JPEG/resize blur makes an edge-touching box end 1–2 px
/// short of the border.
pub const DEFAULT_BORDER_MARGIN_PX: f64 = 2.0;
/// 20 px: below that a 1 px error at head or feet is over 5 % of the height, and MoveNet (whose
/// input shrinks 1080p by 7.5×) no longer finds keypoints reliably.
pub const DEFAULT_MIN_HEIGHT_PX: f64 = 20.0;
/// 25 px for a car (issue 15's band of usable cars): a car's box has no keypoints to correct its
/// top or bottom, and its bottom is the shadowed tyres' contact, blurred by a few pixels; on the KITTI
/// dev frames the 20–25 px car boxes that passed the 20 px minimum were off by 4–8 px at the bottom
/// or on unlabelled cars, and moved the camera height by over 1 m with the horizon 25 px off
/// (`bench_real --no-labels --per-frame`).
pub const DEFAULT_MIN_CAR_HEIGHT_PX: f64 = 25.0;
/// 0.3: the keypoint threshold of the MoveNet demos (TF Hub `movenet` tutorial `keypoint_threshold`).
pub const DEFAULT_MIN_KEYPOINT_SCORE: f64 = 0.3;
/// 0.3: a third of the box hidden moves its top or bottom edge off the true extent in most layouts.
pub const DEFAULT_MAX_COVERED_FRACTION: f64 = 0.3;

impl Default for UsabilityOptions {
    fn default() -> Self {
        Self {
            border_margin_px: DEFAULT_BORDER_MARGIN_PX,
            min_height_px: DEFAULT_MIN_HEIGHT_PX,
            min_car_height_px: DEFAULT_MIN_CAR_HEIGHT_PX,
            min_keypoint_score: DEFAULT_MIN_KEYPOINT_SCORE,
            max_covered_fraction: DEFAULT_MAX_COVERED_FRACTION,
            require_keypoints: true,
            box_only_people: false,
            small_cars: true,
            drop_hidden_cars: true,
        }
    }
}

/// Turns raw boxes into [`Detection`]s with usability, amodal box, upright ratio and box-edge
/// noise.
pub fn judge(boxes: &[RawBox], width: u32, height: u32, o: &UsabilityOptions) -> Vec<Detection> {
    let (w, h) = (f64::from(width), f64::from(height));
    let mut dets: Vec<Detection> = boxes
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let mut reasons = box_reasons(i, boxes, w, h, o);
            let mut feet_visible = b.bbox[3] < h - o.border_margin_px;
            let box_only = b.class == ObjectClass::Person
                && b.keypoints.is_none()
                && reasons.is_empty()
                && box_only_candidate(&b.bbox);
            if b.class == ObjectClass::Person {
                match &b.keypoints {
                    None if box_only && o.box_only_people => {}
                    None if box_only && o.require_keypoints => {
                        reasons.push("no keypoints (box-only candidate)".into())
                    }
                    None if o.require_keypoints => reasons.push("no keypoints".into()),
                    None => {}
                    Some(k) => {
                        if !(kp::NOSE..=kp::RIGHT_EAR).any(|j| visible(k, j, o)) {
                            reasons.push("head not visible".into());
                        }
                        if !visible(k, kp::L_ANKLE, o) && !visible(k, kp::R_ANKLE, o) {
                            reasons.push("feet not visible".into());
                            feet_visible = false;
                        }
                    }
                }
            }
            // the box model's own σ, else the built-in detector's typical one
            let box_noise_px = Some(
                b.edge_sigma_px
                    .filter(EdgeNoise::is_informative)
                    .unwrap_or_else(|| EdgeNoise::both(fallback_edge_noise_px(height))),
            );
            let (amodal, upright) = match (&b.keypoints, b.class) {
                (Some(k), ObjectClass::Person) => (amodal_box(&b.bbox, k, o), upright_ratio(k, o)),
                _ => (None, None),
            };
            Detection {
                class: b.class,
                bbox_px: b.bbox,
                score: b.score,
                keypoints: b.keypoints.clone(),
                usable: reasons.is_empty(),
                reason: if reasons.is_empty() {
                    "ok".into()
                } else {
                    reasons.join("; ")
                },
                feet_visible,
                amodal_bbox_px: amodal,
                upright_ratio: upright,
                box_only,
                box_noise_px,
            }
        })
        .collect();
    // small cars are a fallback: with a larger reference in view they are left out
    let full_reference = dets
        .iter()
        .any(|d| d.usable && !d.box_only && !is_small_car(d, o));
    if full_reference {
        for d in dets.iter_mut().filter(|d| d.usable && is_small_car(d, o)) {
            d.usable = false;
            d.reason = SMALL_CAR_FALLBACK_REASON.into();
        }
    }
    // cars mostly hidden behind a nearer car are dropped last, so that the others' verdicts
    // (overlapping) still saw them
    if o.drop_hidden_cars {
        let mut hidden = (0..boxes.len()).map(|i| hidden_car(i, boxes));
        dets.retain(|_| !hidden.next().unwrap_or(false));
    }
    dets
}

/// A car box lying more than this fraction of its area inside the box of a nearer car is dropped
/// ([`hidden_car`]): "mostly inside", the same half as KITTI's test of a detection in a `DontCare`
/// region. Such a box shows at most half of the car it claims, the rest being behind the nearer
/// car; or it is a part of that nearer car (a wheel, a window) or a second box on it. NanoDet-m
/// learnt COCO's visible extents, so its extent is neither the car's whole extent (what a scale
/// reference needs) nor reliably the visible part; it is never a reference (more than
/// [`DEFAULT_MAX_COVERED_FRACTION`] hidden: "overlapping") and marks no free ground. On the KITTI
/// dev frames (examples/bench_detect.rs `--labels`) the three boxes lying 0.62–0.66 inside a
/// nearer car box matched no labelled car, one at 0.54 lay in a `DontCare` region, and the one at
/// 0.56 matched a car KITTI marks as largely occluded (no usable reference) at IoU 0.50; the
/// found usable references lie at most 0.40 inside one, so the usability limit of 0.3 would drop
/// one of them (docs/detection.md).
pub const HIDDEN_CAR_FRACTION: f64 = 0.5;

/// Whether car box `i` lies more than [`HIDDEN_CAR_FRACTION`] inside the box of a nearer car:
/// one reaching lower in the image (in front on a common ground plane, as for
/// [`covered_fraction`]), or as low with a higher score (of two boxes on one car, the less
/// confident goes). People are not judged so: in a group a person mostly behind another is a
/// second person (tests/detect_photos.rs, `vtest-0060.jpg`), whose skeleton decides.
pub fn hidden_car(i: usize, boxes: &[RawBox]) -> bool {
    let Some(b) = boxes.get(i) else {
        return false;
    };
    let own = area(&b.bbox);
    b.class == ObjectClass::Car
        && own > 0.0
        && boxes.iter().enumerate().any(|(j, c)| {
            j != i
                && c.class == ObjectClass::Car
                && (c.bbox[3] > b.bbox[3] || (c.bbox[3] == b.bbox[3] && c.score > b.score))
                && intersection(&b.bbox, &c.bbox) > HIDDEN_CAR_FRACTION * own
        })
}

/// Why a usable small car is left out ([`judge`]): a reference of full size is in view. A row of
/// distant parked cars hiding one another reads as whole small cars (on the KITTI dev frames eight
/// such 15–24 px boxes in one frame, most of them in `DontCare` regions, pulled the horizon 20 px
/// and the camera height 1.2 m off where the frame's 25 px car alone measured it to 0.1 m).
pub const SMALL_CAR_FALLBACK_REASON: &str = "small car (a larger reference is in view)";

fn is_small_car(d: &Detection, o: &UsabilityOptions) -> bool {
    d.class == ObjectClass::Car
        && d.bbox_px[3] - d.bbox_px[1] < o.min_height_px.max(o.min_car_height_px)
}

/// Whether a person box is sized and shaped as a small upright person ([`BOX_ONLY_MIN_HEIGHT_PX`]
/// to [`BOX_ONLY_MAX_HEIGHT_PX`] tall, height over width within [`UPRIGHT_ASPECT`]).
pub fn box_only_candidate(b: &[f64; 4]) -> bool {
    let (bw, bh) = (b[2] - b[0], b[3] - b[1]);
    (BOX_ONLY_MIN_HEIGHT_PX..=BOX_ONLY_MAX_HEIGHT_PX).contains(&bh)
        && bw > 0.0
        && (UPRIGHT_ASPECT.0..=UPRIGHT_ASPECT.1).contains(&(bh / bw))
}

/// The reasons box `i` fails as a reference that its box alone decides (truncated, too small,
/// overlapping), whatever its keypoints; empty when only keypoint checks remain.
pub fn box_reasons(
    i: usize,
    boxes: &[RawBox],
    w: f64,
    h: f64,
    o: &UsabilityOptions,
) -> Vec<String> {
    let mut reasons: Vec<String> = Vec::new();
    let Some(b) = boxes.get(i) else {
        return reasons;
    };
    let [x1, y1, x2, y2] = b.bbox;
    let m = o.border_margin_px;
    let sides: Vec<&str> = [
        (y1 <= m, "top"),
        (y2 >= h - m, "bottom"),
        (x1 <= m, "left"),
        (x2 >= w - m, "right"),
    ]
    .iter()
    .filter(|(hit, _)| *hit)
    .map(|(_, s)| *s)
    .collect();
    if !sides.is_empty() {
        reasons.push(format!("truncated by the frame ({})", sides.join(", ")));
    }
    let min_height = match b.class {
        ObjectClass::Car if o.small_cars => SMALL_CAR_MIN_HEIGHT_PX,
        ObjectClass::Car => o.min_height_px.max(o.min_car_height_px),
        ObjectClass::Person => o.min_height_px,
    };
    if y2 - y1 < min_height {
        reasons.push("too small".into());
    }
    if covered_fraction(i, boxes) > o.max_covered_fraction {
        reasons.push("overlapping".into());
    }
    reasons
}

/// Largest fraction of box `i` covered by a single other box that reaches at least as low
/// (is in front on the ground plane).
pub fn covered_fraction(i: usize, boxes: &[RawBox]) -> f64 {
    let a = &boxes[i].bbox;
    let own = area(a);
    if own <= 0.0 {
        return 0.0;
    }
    boxes
        .iter()
        .enumerate()
        .filter(|(j, b)| *j != i && b.bbox[3] >= a[3])
        .map(|(_, b)| intersection(a, &b.bbox) / own)
        .fold(0.0, f64::max)
}

fn visible(k: &[[f64; 3]], j: usize, o: &UsabilityOptions) -> bool {
    k.get(j).is_some_and(|p| p[2] >= o.min_keypoint_score)
}

/// Mean position of the visible keypoints among `idx`.
fn mean_visible(k: &[[f64; 3]], idx: &[usize], o: &UsabilityOptions) -> Option<[f64; 2]> {
    let v: Vec<&[f64; 3]> = idx
        .iter()
        .filter(|&&j| visible(k, j, o))
        .map(|&j| &k[j])
        .collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    Some([
        v.iter().map(|p| p[0]).sum::<f64>() / n,
        v.iter().map(|p| p[1]).sum::<f64>() / n,
    ])
}

const HEAD: [usize; 5] = [0, 1, 2, 3, 4];
const SHOULDERS: [usize; 2] = [kp::L_SHOULDER, kp::R_SHOULDER];
const HIPS: [usize; 2] = [kp::L_HIP, kp::R_HIP];
const KNEES: [usize; 2] = [kp::L_KNEE, kp::R_KNEE];
const ANKLES: [usize; 2] = [kp::L_ANKLE, kp::R_ANKLE];

/// Whether a skeleton shows a whole person standing or walking: a head, a shoulder, a hip and an
/// ankle keypoint visible, in that order from the top (the mean of each group's visible
/// keypoints), and the head-to-ankle span at least [`SKELETON_MIN_SPAN`] of `bbox`'s height. What a
/// pole, a sign or a tree read as a person by the box detector does not give MoveNet: it finds no
/// such chain there, or one a fraction of the box tall.
pub fn whole_upright_skeleton(k: &[[f64; 3]], bbox: &[f64; 4], o: &UsabilityOptions) -> bool {
    let chain: Option<Vec<[f64; 2]>> = [&HEAD[..], &SHOULDERS, &HIPS, &ANKLES]
        .iter()
        .map(|g| mean_visible(k, g, o))
        .collect();
    let Some(chain) = chain else {
        return false;
    };
    let ordered = chain.windows(2).all(|p| p[0][1] < p[1][1]);
    let span = chain[3][1] - chain[0][1];
    ordered && span >= SKELETON_MIN_SPAN * (bbox[3] - bbox[1])
}

/// Least head-to-ankle span of a confirming skeleton ([`whole_upright_skeleton`]), as a fraction of
/// its box's height: 0.6. The nose-to-ankle span of a standing adult is about 0.87 of the stature
/// (Drillis & Contini 1966: nose at 0.91, ankle at 0.04 of the height); a walking person's box is
/// about the stature, so 0.6 leaves room for a bent head and a box a fifth too tall.
pub const SKELETON_MIN_SPAN: f64 = 0.6;

/// Head top point: the highest visible head keypoint raised by [`HEAD_TOP_OVER_EYE_SHOULDER`] times
/// the head-to-shoulder vector (the highest head keypoint itself without shoulders).
pub fn head_top(k: &[[f64; 3]], o: &UsabilityOptions) -> Option<[f64; 2]> {
    let top = HEAD
        .iter()
        .filter(|&&j| visible(k, j, o))
        .map(|&j| k[j])
        .min_by(|a, b| a[1].total_cmp(&b[1]))?;
    let head = mean_visible(k, &HEAD, o)?;
    Some(match mean_visible(k, &SHOULDERS, o) {
        Some(s) => [
            head[0] - HEAD_TOP_OVER_EYE_SHOULDER * (s[0] - head[0]),
            top[1] - HEAD_TOP_OVER_EYE_SHOULDER * (s[1] - head[1]),
        ],
        None => [top[0], top[1]],
    })
}

/// Sole point: the lowest visible ankle lowered by [`SOLE_OVER_KNEE_ANKLE`] times the knee-to-ankle
/// vector (the ankle itself without knees).
pub fn sole(k: &[[f64; 3]], o: &UsabilityOptions) -> Option<[f64; 2]> {
    let low = ANKLES
        .iter()
        .filter(|&&j| visible(k, j, o))
        .map(|&j| k[j])
        .max_by(|a, b| a[1].total_cmp(&b[1]))?;
    let ank = mean_visible(k, &ANKLES, o)?;
    Some(match mean_visible(k, &KNEES, o) {
        Some(kn) => [
            ank[0] + SOLE_OVER_KNEE_ANKLE * (ank[0] - kn[0]),
            low[1] + SOLE_OVER_KNEE_ANKLE * (ank[1] - kn[1]),
        ],
        None => [low[0], low[1]],
    })
}

/// Where the detection box's top/bottom edge is within this fraction of the keypoint height
/// (head top to soles) of the keypoint estimate, the box edge is kept: the detector sees the true
/// extent to a few pixels, while the anthropometric head-top/sole estimates from MoveNet keypoints
/// of a 100 px person are off by ~5 % (measured on the test photos: 3–11 px). Farther apart, the
/// box edge is not the head or the feet (a raised arm or a held object above, a cut by the frame or
/// an occluder below) and the estimate is used.
pub const AMODAL_EDGE_TOLERANCE: f64 = 0.1;

/// Person box from the head top to the soles (x range of the detection box): each of the top and
/// bottom edges is the detection box's where it agrees with the keypoint estimate
/// ([`head_top`], [`sole`]) within [`AMODAL_EDGE_TOLERANCE`], else the estimate; where the head or
/// the ankles are not visible the detection box's edge is kept on that side.
pub fn amodal_box(bbox: &[f64; 4], k: &[[f64; 3]], o: &UsabilityOptions) -> Option<[f64; 4]> {
    if k.len() != NUM_KEYPOINTS {
        return None;
    }
    let top = head_top(k, o).map(|p| p[1]);
    let bottom = sole(k, o).map(|p| p[1]);
    let height = match (top, bottom) {
        (Some(t), Some(b)) => b - t,
        (Some(t), None) => bbox[3] - t,
        (None, Some(b)) => b - bbox[1],
        (None, None) => bbox[3] - bbox[1],
    };
    let tol = AMODAL_EDGE_TOLERANCE * height.abs();
    let pick = |est: Option<f64>, edge: f64| match est {
        Some(e) if (e - edge).abs() > tol => e,
        _ => edge,
    };
    let (y1, y2) = (pick(top, bbox[1]), pick(bottom, bbox[3]));
    (y2 > y1).then_some([bbox[0], y1, bbox[2], y2])
}

/// Upright ratio: vertical extent (soles − head top) over the length of the chain head top →
/// shoulders → hips → knees → ankles → soles (mid-points of visible left/right pairs). 1 for a
/// person standing upright in the image; a sitting person's horizontal thighs or a bending person's
/// tilted trunk add length but no height, lowering it. `None` unless every link is visible.
pub fn upright_ratio(k: &[[f64; 3]], o: &UsabilityOptions) -> Option<f64> {
    if k.len() != NUM_KEYPOINTS {
        return None;
    }
    let chain = [
        head_top(k, o)?,
        mean_visible(k, &SHOULDERS, o)?,
        mean_visible(k, &HIPS, o)?,
        mean_visible(k, &KNEES, o)?,
        mean_visible(k, &ANKLES, o)?,
        sole(k, o)?,
    ];
    let len: f64 = chain
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum();
    let vertical = chain[5][1] - chain[0][1];
    (len > 0.0).then(|| (vertical / len).clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic standing skeleton 170 px tall with its soles at y = 200, x = 100; `sit` bends the
    /// thighs horizontal (knees forward) and lowers the upper body by the thigh length.
    fn skeleton(sit: bool) -> Vec<[f64; 3]> {
        let h = 170.0;
        let y = |f: f64| 200.0 - f * h;
        let thigh = (0.53 - 0.285) * h;
        let drop = if sit { thigh } else { 0.0 };
        let mut k = vec![[0.0, 0.0, 0.9]; 17];
        for p in k.iter_mut().take(5) {
            *p = [100.0, y(0.936) + drop, 0.9];
        }
        k[5] = [90.0, y(0.818) + drop, 0.9];
        k[6] = [110.0, y(0.818) + drop, 0.9];
        for p in &mut k[7..11] {
            *p = [100.0, y(0.6) + drop, 0.9];
        }
        k[11] = [95.0, y(0.53) + drop, 0.9];
        k[12] = [105.0, y(0.53) + drop, 0.9];
        let kx = if sit { 100.0 + thigh } else { 100.0 };
        k[13] = [kx - 5.0, y(0.285), 0.9];
        k[14] = [kx + 5.0, y(0.285), 0.9];
        k[15] = [kx - 5.0, y(0.039), 0.9];
        k[16] = [kx + 5.0, y(0.039), 0.9];
        k
    }

    #[test]
    fn only_a_whole_upright_chain_confirms_a_person() {
        let o = UsabilityOptions::default();
        let b = [80.0, 25.0, 120.0, 200.0];
        assert!(whole_upright_skeleton(&skeleton(false), &b, &o));
        // upside down: the head below the ankles
        let flipped: Vec<[f64; 3]> = skeleton(false)
            .iter()
            .map(|p| [p[0], 400.0 - p[1], p[2]])
            .collect();
        assert!(!whole_upright_skeleton(&flipped, &b, &o));
        // no ankle visible
        let mut legless = skeleton(false);
        legless[15][2] = 0.1;
        legless[16][2] = 0.1;
        assert!(!whole_upright_skeleton(&legless, &b, &o));
        // a whole chain a third of the box tall (a pole's box around a small pattern)
        let tall_box = [80.0, -300.0, 120.0, 200.0];
        assert!(!whole_upright_skeleton(&skeleton(false), &tall_box, &o));
        // one ankle is enough
        let mut one = skeleton(false);
        one[16][2] = 0.1;
        assert!(whole_upright_skeleton(&one, &b, &o));
    }

    #[test]
    fn standing_person_amodal_box_and_ratio() {
        let o = UsabilityOptions::default();
        let k = skeleton(false);
        let top = head_top(&k, &o).unwrap();
        let soles = sole(&k, &o).unwrap();
        assert!((top[1] - 30.0).abs() < 0.5, "head top {top:?}");
        assert!((soles[1] - 200.0).abs() < 0.5, "soles {soles:?}");
        let r = upright_ratio(&k, &o).unwrap();
        assert!(r > 0.97, "standing ratio {r}");
    }

    #[test]
    fn amodal_box_corrects_raised_arm_and_cut_feet() {
        let o = UsabilityOptions::default();
        let k = skeleton(false);
        // box top raised by an arm 40 px above the head, bottom cut by the frame 30 px above the soles
        let b = amodal_box(&[80.0, -10.0, 120.0, 170.0], &k, &o).unwrap();
        assert!(
            (b[1] - 30.0).abs() < 0.5 && (b[3] - 200.0).abs() < 0.5,
            "{b:?}"
        );
        // box edges close to the estimates are kept
        let b = amodal_box(&[80.0, 27.0, 120.0, 205.0], &k, &o).unwrap();
        assert_eq!((b[1], b[3]), (27.0, 205.0));
    }

    #[test]
    fn sitting_person_has_low_upright_ratio() {
        let o = UsabilityOptions::default();
        let r = upright_ratio(&skeleton(true), &o).unwrap();
        assert!(r < 0.8, "sitting ratio {r}");
    }

    #[test]
    fn reasons() {
        let o = UsabilityOptions::default();
        let mut feetless = skeleton(false);
        feetless[15][2] = 0.1;
        feetless[16][2] = 0.1;
        let p = |bbox, keypoints| RawBox {
            class: ObjectClass::Person,
            bbox,
            score: 0.8,
            keypoints,
            edge_sigma_px: None,
        };
        let boxes = vec![
            p([80.0, 30.0, 120.0, 200.0], Some(skeleton(false))),
            p([300.0, 30.0, 340.0, 200.0], Some(feetless)),
            p([500.0, 390.0, 540.0, 400.0], Some(skeleton(false))),
            p([600.0, 30.0, 640.0, 200.0], None),
            // a car in front of the first person, covering its lower half
            RawBox {
                class: ObjectClass::Car,
                bbox: [70.0, 110.0, 200.0, 230.0],
                score: 0.7,
                keypoints: None,
                edge_sigma_px: None,
            },
        ];
        let d = judge(&boxes, 640, 400, &o);
        assert_eq!(d[0].reason, "overlapping");
        assert_eq!(d[1].reason, "feet not visible");
        assert!(
            d[2].reason.contains("truncated by the frame (bottom)")
                && d[2].reason.contains("too small")
        );
        assert!(d[3].reason.contains("no keypoints") && d[3].reason.contains("right"));
        assert!(d[4].usable, "{}", d[4].reason);
        assert!(d[0].amodal_bbox_px.is_some() && d[4].amodal_bbox_px.is_none());
    }

    #[test]
    fn cars_mostly_inside_a_nearer_car_box_are_dropped() {
        let car = |bbox, score| RawBox {
            class: ObjectClass::Car,
            bbox,
            score,
            keypoints: None,
            edge_sigma_px: None,
        };
        let boxes = vec![
            // a near car
            car([100.0, 100.0, 300.0, 220.0], 0.7),
            // two thirds of it inside the near car, its bottom higher: behind it (or a part of it)
            car([260.0, 110.0, 320.0, 190.0], 0.6),
            // 0.4 inside: a car beside it, partly hidden, stays (not usable: overlapping)
            car([280.0, 120.0, 330.0, 200.0], 0.6),
            // in front of the near car (lower bottom): not hidden by it
            car([250.0, 150.0, 290.0, 240.0], 0.5),
            // two boxes on one car, bottoms level: the less confident goes
            car([400.0, 100.0, 460.0, 150.0], 0.6),
            car([405.0, 100.0, 462.0, 150.0], 0.5),
            // a person inside the near car's box is no car
            RawBox {
                class: ObjectClass::Person,
                bbox: [150.0, 120.0, 170.0, 190.0],
                score: 0.6,
                keypoints: None,
                edge_sigma_px: None,
            },
        ];
        let o = UsabilityOptions::default();
        let d = judge(&boxes, 640, 400, &o);
        let kept: Vec<[f64; 4]> = d.iter().map(|d| d.bbox_px).collect();
        let want: Vec<[f64; 4]> = [0, 2, 3, 4, 6].iter().map(|&i| boxes[i].bbox).collect();
        assert_eq!(kept, want);
        // the hidden box still counted for the others' verdicts: the partly hidden car is
        // overlapping
        assert_eq!(d[1].reason, "overlapping");
        let off = UsabilityOptions {
            drop_hidden_cars: false,
            ..UsabilityOptions::default()
        };
        assert_eq!(judge(&boxes, 640, 400, &off).len(), boxes.len());
    }

    #[test]
    fn small_upright_people_without_keypoints_are_box_only_references() {
        let p = |bbox| RawBox {
            class: ObjectClass::Person,
            bbox,
            score: 0.6,
            keypoints: None,
            edge_sigma_px: None,
        };
        let boxes = vec![
            p([100.0, 100.0, 120.0, 160.0]), // 60 px, 3:1: a candidate
            p([300.0, 100.0, 340.0, 160.0]), // 60 px, 1.5:1: not upright
            p([500.0, 100.0, 530.0, 200.0]), // 100 px: MoveNet's job
            p([0.0, 100.0, 20.0, 160.0]),    // truncated by the frame
        ];
        let o = UsabilityOptions::default();
        let d = judge(&boxes, 640, 400, &o);
        assert!(d[0].box_only && !d[0].usable, "{}", d[0].reason);
        assert_eq!(d[0].reason, "no keypoints (box-only candidate)");
        assert!(d[1..].iter().all(|d| !d.box_only && !d.usable));
        let on = UsabilityOptions {
            box_only_people: true,
            ..UsabilityOptions::default()
        };
        let d = judge(&boxes, 640, 400, &on);
        assert!(d[0].box_only && d[0].usable, "{}", d[0].reason);
        assert!(d[1..].iter().all(|d| !d.usable));
    }
}
