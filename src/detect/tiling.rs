//! Tiled, multi-scale box detection (the SAHI idea: Akyon et al. 2022, "Slicing Aided Hyper
//! Inference"): the whole photo at the network's input size, plus overlapping square tiles at
//! (near) native resolution where the whole-photo pass shrinks the photo too much, all in one
//! batch; the boxes of every view are merged into one box per object.
//!
//! NanoDet-m sees a 1242×375 dash-cam frame stretched into 416×416: a car 60 px tall in the frame
//! is 20 px wide there and its features are gone. Four 375-px tiles of the same frame show it at
//! 1.1× instead (examples/bench_detect.rs `--labels`, docs/detection.md).
//!
//! # Choosing the tiles ([`plan_tiles`])
//! No tiles when the photo's long side is at most [`MIN_DOWNSCALE`] × 416 (a 640×480 or 768×576
//! photo: the whole-photo pass already sees it at ≥ half resolution) and it is no more than
//! [`MAX_WHOLE_STRETCH`] times as wide as tall (or tall as wide). Otherwise, among the grids of
//! at most [`Tiling::max_tiles`] tiles of aspect [`Tiling::aspect`] (square by default) covering
//! the photo with neighbours overlapping by at least [`Tiling::min_overlap`] of the side, each tile
//! at least 416 / [`MAX_UPSCALE`] px tall unless the photo is less and inside the photo, the one
//! with the fewest tiles among those whose tiles are within [`TILE_SIDE_TOLERANCE`] of the
//! smallest; and only when the tiles show the photo at least [`MIN_GAIN`] × larger than the
//! whole-photo pass along one axis. A 1242×375 frame gets 1 × 4 tiles of
//! 375 px (1.11× into the network, against the whole pass's 0.33× across), a 1920×1080 photo 1 × 2
//! tiles of 1080 px (0.39×, against 0.22× across), a 4000×3000 photo 2 × 2 tiles of 2222 px (0.19×,
//! against 0.10× across). A photo too elongated for that many square tiles (a 4000×500 panorama)
//! gets one row of them as tall as the photo and wider than tall.
//!
//! # Merging ([`merge`])
//! 1. A tile's box that touches one of the tile's edges inside the photo (not a photo border) is
//!    *cut*: it shows a part of an object. Cut boxes of one class on either side of a seam
//!    (one cut at its right edge, the other at its left, or bottom/top), overlapping and aligned
//!    across the seam, are fused into their union.
//! 2. A box still cut is dropped: the tiles overlap, so an object cut by one tile's edge is whole
//!    in the neighbouring tile (narrower than the overlap), or cut there too and fused in step 1,
//!    or whole in the whole-photo pass (too large for a tile); a part of an object is no reference.
//! 3. Class-aware greedy NMS over the rest, by IoU ([`super::DetectorOptions::nms_iou`]) or by the
//!    intersection over the smaller box ([`CONTAINED`]): the whole-photo pass and a tile find the
//!    same object with slightly different boxes. The kept box has the best score and the extent
//!    of the finest view among the boxes it suppresses ([`FINER_VIEW`]).
//!
//! # The zoomed horizon band ([`plan_zoom_tiles`])
//! A wide frame (at least [`ZOOM_MIN_ASPECT`] times as wide as tall: a dash-cam or street
//! panorama) is a forward view from a roughly level camera: its horizon runs near the middle row
//! and its distant objects crowd around the centre. An object of height `H` at distance `Z` and
//! lateral offset `X` is `p = f·H/Z` px tall and `f·X/Z = p·X/H` px from the centre column,
//! whatever the focal: a car 20 px tall (`H` ≈ 1.5 m) within a street's width of the axis
//! (|X| ≤ 12 m) is within 160 px of the centre, and its foot `p·h_cam/H` ≈ 22 px below the
//! horizon. Such objects are 20–22 px tall even in the row of tiles, too few of NanoDet-m's
//! stride-8 cells. So a wide frame can also get [`Tiling::zoom_tiles`] tiles side by side
//! (off by default, [`DEFAULT_ZOOM_TILES`]; [`Tiling::with_zoomed_band`]), centred on the image
//! centre, each [`Tiling::zoom`] times finer than the row of tiles (at most [`ZOOM_MAX_UPSCALE`] ×
//! native): for a 1242×375 frame three 188 px tiles at 2.2× over rows 94–282 and columns 377–866. Their boxes are kept only when small ([`ZOOM_MAX_BOX_FRAC`] of the
//! tile): larger objects are the row of tiles' job, and a zoomed view of a near car reads its
//! parts as cars.
//!
//! Truncation is judged afterwards on the merged boxes against the photo's own borders only
//! ([`super::usability::box_reasons`]): a tile edge never marks a box truncated.
//!
//! # Conventions
//! Tiles are `[x0, y0, x1, y1]` integer pixel rectangles of the photo ([`super`] conventions).

use super::usability::covered_fraction;
use super::{area, intersection, iou, RawBox};

/// The network's input side (NanoDet-m: 416).
pub const NET_SIDE: f64 = 416.0;
/// No tiles when the photo's long side is at most this many network inputs: the whole-photo pass
/// then shows it at half resolution or more, and NanoDet-m finds the people of the committed
/// 640–773 px test photos there (tests/detect_photos.rs).
pub const MIN_DOWNSCALE: f64 = 2.0;
/// …and its aspect ratio (long side over short side) at most this: the whole-photo pass stretches
/// the photo into the square input, so a 621×188 frame (a dash-cam frame at half size) shows its
/// cars 3.3 times too narrow there, and NanoDet-m found 1 of the 29 labelled cars and pedestrians
/// of the 13 KITTI development frames shrunk so (the whole frames: 24), 20 with tiles
/// (`bench_detect --labels`, docs/detection.md). 2 is the `ZOOM_MIN_ASPECT` of a wide frame;
/// photos of 16:9 and squarer (COCO's range, which the network was trained on) keep the whole
/// pass only.
pub const MAX_WHOLE_STRETCH: f64 = 2.0;
/// Tiles are upscaled at most this much into the network input: 1, no tile smaller than the input
/// (416 px) unless the photo is (a 375 px tall frame: one row of 375 px tall tiles). Upscaling adds
/// no detail, only tiles.
pub const MAX_UPSCALE: f64 = 1.0;
/// Tiles only when they show the photo at least this much larger than the whole-photo pass along
/// its long side; less is not worth a batch several times as large.
pub const MIN_GAIN: f64 = 1.5;
/// Default most tiles per photo: four (1 × 4 for a dash-cam frame, 1 × 2 at 1080p, 2 × 2 at 12 MP),
/// with the whole photo a strip of at most five NanoDet inputs: the detect step's budget on 2
/// threads (250 ms for 1242×375 and 1080p, 400 ms for 12 MP; examples/bench_detect.rs). Six
/// (2 × 3 tiles at 1080p, 0.56× instead of 0.39×) took 370 ms at 1080p.
pub const DEFAULT_MAX_TILES: usize = 4;
/// Grids whose tiles are at most this much larger than the smallest feasible tiles count as as
/// good; the one with the fewest tiles among them is taken (a 1080p photo: 1 × 2 tiles of 1080 px
/// rather than 2 × 2 of 1067 px).
pub const TILE_SIDE_TOLERANCE: f64 = 0.1;
/// Default overlap of neighbouring tiles, as a fraction of the side: 0.2, SAHI's default
/// `overlap_ratio`; an object up to a fifth of a tile wide is whole in one of two neighbours.
pub const DEFAULT_MIN_OVERLAP: f64 = 0.2;
/// Default tile aspect (width / height).
pub const DEFAULT_TILE_ASPECT: f64 = 1.0;
/// Default least score of a tile's box: 0.45, above the whole-photo view's 0.4
/// ([`super::DEFAULT_SCORE_THRESHOLD`]). A tile shows small objects and texture 2–5× larger than
/// the whole-photo view, and NanoDet-m gives more false boxes there: on the KITTI dev frames
/// (examples/bench_detect.rs `--labels`) the boxes scoring 0.40–0.45 were mostly on nothing
/// labelled (small "people" on poles and tree trunks), the correct ones mostly above 0.45.
pub const DEFAULT_TILE_SCORE_THRESHOLD: f64 = 0.45;
/// A box edge within this many network pixels of a tile edge touches it (as
/// [`super::usability::DEFAULT_BORDER_MARGIN_PX`] for the photo's border, in the tile's own input).
pub const TILE_EDGE_MARGIN_NET_PX: f64 = 2.0;
/// Two cut boxes on either side of a seam are one object when their extents across the seam's
/// direction overlap by at least this IoU (1-D): the two halves of one car share its top and bottom.
pub const SEAM_ALIGN_IOU: f64 = 0.6;
/// A view is finer than another when it shows the photo at least this much larger (tiles of one
/// photo have one scale; the whole-photo view is coarser by [`MIN_GAIN`] or more).
pub const FINER_VIEW: f64 = 1.2;
/// Same-class boxes whose intersection is at least this fraction of the smaller one are one object
/// (a tile's box and the whole-photo pass's box of the same car differ by more than NMS's IoU).
pub const CONTAINED: f64 = 0.8;

/// Zoomed horizon-band tiles of a wide frame when the band is on ([`Tiling::with_zoomed_band`],
/// [`plan_zoom_tiles`]): three, which at 20 % overlap span 2.6 tile sides around the centre column
/// (±245 px for a 1242×375 frame, the ±160 px of the module doc's distant cars with a margin for a
/// camera turned off the road's axis).
pub const BAND_ZOOM_TILES: usize = 3;
/// Default number of zoomed horizon-band tiles: none. On the KITTI dev frames the band (three tiles)
/// found 6 of 6 usable cars under 25 px instead of 4 and one wrong box less, but one frame fewer
/// ended with a correct usable reference (11 against 12 of 13), and it made the 1242×375 detect
/// step about 1.7 times as long (1376 against 816 ms at one thread on the loaded machine), beyond
/// the 250 ms budget (docs/detection.md; examples/bench_detect.rs `--labels --zoom-tiles 3`).
pub const DEFAULT_ZOOM_TILES: usize = 0;
/// Default zoom of the horizon-band tiles over the row of tiles: 2, so that a 20 px car is ~45
/// px in the network input (5–6 stride-8 cells, NanoDet-m's smallest reliable objects) instead of
/// 22.
pub const DEFAULT_ZOOM: f64 = 2.0;
/// Horizon-band tiles only in frames at least this many times as wide as tall (a 1242×375
/// dash-cam frame is 3.3, a 21:9 video frame 2.4; a 16:9 or 4:3 photo is no forward road view and
/// gets none).
pub const ZOOM_MIN_ASPECT: f64 = 2.0;
/// Horizon-band tiles show the photo at most this much larger than its native resolution:
/// upscaling adds no detail, and at 2.5× a 12 px object (the least reported height at that zoom,
/// [`super::DetectorOptions::min_box_height_px`] over the zoom) is 30 px in the network input.
pub const ZOOM_MAX_UPSCALE: f64 = 2.5;
/// A horizon-band tile's box is kept only when at most this fraction of the tile tall: a quarter
/// of a 188 px tile is 47 px, which the row of tiles shows at 52 network pixels, well within
/// NanoDet-m's range; taller boxes in a zoomed tile are mostly parts of near cars.
pub const ZOOM_MAX_BOX_FRAC: f64 = 0.25;

/// A horizon-band tile's box lying inside ([`CONTAINED`]) a box of its class from another view
/// at least this many times as tall is a part of that nearer object (a wheel, a window), not a
/// distant one, and is dropped ([`drop_zoomed_parts`]); on the KITTI dev frames such a part of a
/// 193 px car scored 0.70 and, kept, suppressed the whole car in the merge.
pub const PART_HEIGHT_RATIO: f64 = 1.5;

/// A box only the zoomed band found is dropped when more than this fraction of it is hidden
/// behind a nearer box ([`super::usability::covered_fraction`]): the usability limit of an
/// overlapping reference ([`super::usability::DEFAULT_MAX_COVERED_FRACTION`]). Such a box is the
/// visible part of a distant car, which is no reference, and its label (KITTI's full extent) does
/// not match it: on the KITTI dev frames both such boxes counted against the precision.
pub const ZOOM_MAX_HIDDEN: f64 = super::usability::DEFAULT_MAX_COVERED_FRACTION;

/// How a photo is tiled.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tiling {
    /// Most tiles per photo (0: no tiling, the whole-photo pass only).
    pub max_tiles: usize,
    /// Least overlap of neighbouring tiles, as a fraction of the tile side.
    pub min_overlap: f64,
    /// Tile width over height; each tile is stretched to the square input like the whole photo.
    pub aspect: f64,
    /// Least score of a tile's box (the whole-photo view keeps
    /// [`super::DetectorOptions::score_threshold`]).
    pub score_threshold: f64,
    /// Zoomed horizon-band tiles of a wide frame ([`plan_zoom_tiles`]; 0: none).
    #[serde(default)]
    pub zoom_tiles: usize,
    /// Zoom of the horizon-band tiles over the row of tiles.
    #[serde(default = "default_zoom")]
    pub zoom: f64,
}

fn default_zoom() -> f64 {
    DEFAULT_ZOOM
}

impl Default for Tiling {
    fn default() -> Self {
        Self {
            zoom_tiles: DEFAULT_ZOOM_TILES,
            zoom: DEFAULT_ZOOM,
            max_tiles: DEFAULT_MAX_TILES,
            min_overlap: DEFAULT_MIN_OVERLAP,
            score_threshold: DEFAULT_TILE_SCORE_THRESHOLD,
            aspect: DEFAULT_TILE_ASPECT,
        }
    }
}

impl Tiling {
    /// The default tiling with the zoomed horizon band ([`BAND_ZOOM_TILES`] tiles).
    pub fn with_zoomed_band() -> Self {
        Self {
            zoom_tiles: BAND_ZOOM_TILES,
            ..Self::default()
        }
    }

    /// The whole-photo pass only.
    pub fn off() -> Self {
        Self {
            max_tiles: 0,
            ..Self::default()
        }
    }
}

/// Evenly spread starts of `n` windows of `side` over `len` (first at 0, last at `len - side`).
fn starts(len: i64, side: i64, n: usize) -> Vec<i64> {
    if n <= 1 {
        return vec![0];
    }
    let span = (len - side).max(0) as f64;
    (0..n)
        .map(|i| (span * i as f64 / (n - 1) as f64).round() as i64)
        .collect()
}

/// The tiles of a `w × h` photo (row-major), empty when the whole-photo pass suffices (see the
/// module doc).
pub fn plan_tiles(w: u32, h: u32, t: &Tiling) -> Vec<[i64; 4]> {
    let (wf, hf) = (f64::from(w), f64::from(h));
    // The whole-photo pass stretches the photo into the square input by its aspect ratio.
    let stretch = (wf / hf).max(hf / wf);
    let whole_pass_enough = wf.max(hf) <= MIN_DOWNSCALE * NET_SIDE && stretch <= MAX_WHOLE_STRETCH;
    if t.max_tiles == 0 || whole_pass_enough || t.aspect <= 0.0 {
        return Vec::new();
    }
    let a = t.aspect;
    let o = t.min_overlap.clamp(0.0, 0.9);
    let min_h = (NET_SIDE / MAX_UPSCALE).min(hf).min(wf / a);
    // every feasible grid: (tile height, rows, cols)
    let mut grids: Vec<(f64, usize, usize)> = Vec::new();
    for rows in 1..=t.max_tiles {
        for cols in 1..=t.max_tiles / rows {
            let need = |len: f64, n: usize| len / (n as f64 - (n as f64 - 1.0) * o);
            let th = need(hf, rows).max(need(wf, cols) / a).max(min_h).ceil();
            if th <= hf && (a * th).round() <= wf {
                grids.push((th, rows, cols));
            }
        }
    }
    // the fewest tiles among the grids within TILE_SIDE_TOLERANCE of the smallest tiles
    let Some(smallest) = grids.iter().map(|g| g.0).reduce(f64::min) else {
        return panorama_tiles(w, h, t);
    };
    let Some(&(th, rows, cols)) = grids
        .iter()
        .filter(|g| g.0 <= smallest * (1.0 + TILE_SIDE_TOLERANCE))
        .min_by(|x, y| (x.1 * x.2).cmp(&(y.1 * y.2)).then(x.0.total_cmp(&y.0)))
    else {
        return Vec::new();
    };
    let tw = (a * th).round();
    if (wf / tw).max(hf / th) < MIN_GAIN {
        return Vec::new();
    }
    let (tw, th) = (tw as i64, th as i64);
    let mut tiles = Vec::with_capacity(rows * cols);
    for y0 in starts(i64::from(h), th, rows) {
        for x0 in starts(i64::from(w), tw, cols) {
            tiles.push([x0, y0, x0 + tw, y0 + th]);
        }
    }
    tiles
}

/// The zoomed horizon-band tiles of a wide `w × h` photo (see the module doc), left to right;
/// empty unless the photo is at least [`ZOOM_MIN_ASPECT`] times as wide as tall and gets regular
/// tiles ([`plan_tiles`]).
pub fn plan_zoom_tiles(w: u32, h: u32, t: &Tiling) -> Vec<[i64; 4]> {
    let (wf, hf) = (f64::from(w), f64::from(h));
    let n = t.zoom_tiles;
    // A small photo gets no band: its row of tiles (there for its aspect, MAX_WHOLE_STRETCH)
    // already shows it to the network at its native resolution or more.
    let small = wf.max(hf) <= MIN_DOWNSCALE * NET_SIDE;
    if n == 0
        || t.zoom.is_nan()
        || t.zoom <= 1.0
        || wf < ZOOM_MIN_ASPECT * hf
        || t.aspect <= 0.0
        || small
    {
        return Vec::new();
    }
    let Some(row_tile) = plan_tiles(w, h, t).first().copied() else {
        return Vec::new();
    };
    let row_side = (row_tile[3] - row_tile[1]) as f64;
    let th = (row_side / t.zoom)
        .max(NET_SIDE / ZOOM_MAX_UPSCALE)
        .min(hf)
        .round();
    let tw = (t.aspect * th).round().min(wf);
    if th >= row_side / FINER_VIEW || tw < 1.0 {
        return Vec::new();
    }
    let o = t.min_overlap.clamp(0.0, 0.9);
    let span = (tw * (n as f64 - (n as f64 - 1.0) * o)).ceil().min(wf);
    let (x0, y0) = (((wf - span) / 2.0).round(), ((hf - th) / 2.0).round());
    let (tw, th) = (tw as i64, th as i64);
    starts(span as i64, tw, n)
        .into_iter()
        .map(|s0| {
            let x = x0 as i64 + s0;
            [x, y0 as i64, x + tw, y0 as i64 + th]
        })
        .collect()
}

/// Tiles of a photo too elongated for [`Tiling::max_tiles`] tiles of [`Tiling::aspect`]: one row
/// (column) of `max_tiles` tiles as tall (wide) as the photo and as wide (tall) as the overlap
/// needs, stretched into the input like the whole photo.
fn panorama_tiles(w: u32, h: u32, t: &Tiling) -> Vec<[i64; 4]> {
    let n = t.max_tiles;
    if n < 2 {
        return Vec::new();
    }
    let o = t.min_overlap.clamp(0.0, 0.9);
    let (long, short) = (w.max(h), w.min(h));
    let side = (f64::from(long) / (n as f64 - (n as f64 - 1.0) * o)).ceil() as i64;
    let side = side.min(i64::from(long));
    starts(i64::from(long), side, n)
        .into_iter()
        .map(|s0| {
            if w >= h {
                [s0, 0, s0 + side, i64::from(short)]
            } else {
                [0, s0, i64::from(short), s0 + side]
            }
        })
        .collect()
}

/// A box from one view, with the sides on which it is cut by a tile edge inside the photo.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewBox {
    /// The box in photo pixels.
    pub raw: RawBox,
    /// Cut at its left, top, right, bottom side by an edge of its tile that is not a photo border.
    pub cut: [bool; 4],
    /// Network input pixels per photo pixel of its view along the coarser axis (the view's
    /// resolution).
    pub scale: f64,
    /// Found only by the zoomed horizon-band tiles ([`plan_zoom_tiles`]).
    pub zoomed: bool,
}

impl ViewBox {
    /// A box of the whole-photo pass (never cut).
    pub fn whole(raw: RawBox, w: u32, h: u32) -> Self {
        Self {
            raw,
            cut: [false; 4],
            scale: NET_SIDE / f64::from(w.max(h).max(1)),
            zoomed: false,
        }
    }

    /// A box found in `tile` of a `w × h` photo: cut where it touches a tile edge that is not a
    /// photo border (within [`TILE_EDGE_MARGIN_NET_PX`] at the tile's input scale).
    pub fn in_tile(raw: RawBox, tile: &[i64; 4], w: u32, h: u32) -> Self {
        let [x0, y0, x1, y1] = tile.map(|v| v as f64);
        let m = TILE_EDGE_MARGIN_NET_PX * (x1 - x0).max(y1 - y0) / NET_SIDE;
        let b = raw.bbox;
        let cut = [
            x0 > 0.0 && b[0] <= x0 + m,
            y0 > 0.0 && b[1] <= y0 + m,
            x1 < f64::from(w) && b[2] >= x1 - m,
            y1 < f64::from(h) && b[3] >= y1 - m,
        ];
        Self {
            raw,
            cut,
            scale: NET_SIDE / (x1 - x0).max(y1 - y0).max(1.0),
            zoomed: false,
        }
    }

    /// As [`ViewBox::in_tile`] for a zoomed horizon-band tile ([`plan_zoom_tiles`]).
    pub fn in_zoom_tile(raw: RawBox, tile: &[i64; 4], w: u32, h: u32) -> Self {
        Self {
            zoomed: true,
            ..Self::in_tile(raw, tile, w, h)
        }
    }

    fn is_cut(&self) -> bool {
        self.cut.iter().any(|&c| c)
    }
}

/// The boxes of the horizon-band tiles (`zoomed`) that are not parts of a larger object found by
/// another view (`others`): a zoomed box inside ([`CONTAINED`] of its area) a same-class box at
/// least [`PART_HEIGHT_RATIO`] times as tall is dropped.
pub fn drop_zoomed_parts(zoomed: Vec<ViewBox>, others: &[ViewBox]) -> Vec<ViewBox> {
    zoomed
        .into_iter()
        .filter(|z| {
            let (a, h) = (area(&z.raw.bbox), z.raw.bbox[3] - z.raw.bbox[1]);
            !others.iter().any(|o| {
                o.raw.class == z.raw.class
                    && o.raw.bbox[3] - o.raw.bbox[1] >= PART_HEIGHT_RATIO * h
                    && intersection(&o.raw.bbox, &z.raw.bbox) >= CONTAINED * a
            })
        })
        .collect()
}

/// 1-D IoU of the intervals `[a0, a1]` and `[b0, b1]`.
fn iou_1d(a0: f64, a1: f64, b0: f64, b1: f64) -> f64 {
    let inter = (a1.min(b1) - a0.max(b0)).max(0.0);
    let union = (a1.max(b1) - a0.min(b0)).max(1e-9);
    inter / union
}

/// Whether `a` and `b` are the two parts of one object across a seam: same class, overlapping, one
/// cut at its right (bottom) side and the other at its left (top), aligned across the seam.
fn seam_pair(a: &ViewBox, b: &ViewBox) -> bool {
    if a.raw.class != b.raw.class || intersection(&a.raw.bbox, &b.raw.bbox) <= 0.0 {
        return false;
    }
    let (p, q) = (&a.raw.bbox, &b.raw.bbox);
    let horizontal = ((a.cut[2] && b.cut[0]) || (b.cut[2] && a.cut[0]))
        && iou_1d(p[1], p[3], q[1], q[3]) >= SEAM_ALIGN_IOU;
    let vertical = ((a.cut[3] && b.cut[1]) || (b.cut[3] && a.cut[1]))
        && iou_1d(p[0], p[2], q[0], q[2]) >= SEAM_ALIGN_IOU;
    horizontal || vertical
}

/// Union of two seam parts, side by side: where one part is cut and the other is not, the uncut
/// part's edge (the object's own); otherwise the outer edge, cut if the outer part's is. The
/// higher score.
fn fuse(a: &ViewBox, b: &ViewBox) -> ViewBox {
    let (p, q) = (&a.raw.bbox, &b.raw.bbox);
    let side = |k: usize, lo: bool| -> (f64, bool) {
        match (a.cut[k], b.cut[k]) {
            (true, false) => (q[k], false),
            (false, true) => (p[k], false),
            _ => {
                let a_outer = if lo { p[k] <= q[k] } else { p[k] >= q[k] };
                if a_outer {
                    (p[k], a.cut[k])
                } else {
                    (q[k], b.cut[k])
                }
            }
        }
    };
    let s = [side(0, true), side(1, true), side(2, false), side(3, false)];
    ViewBox {
        raw: RawBox {
            class: a.raw.class,
            bbox: s.map(|(v, _)| v),
            score: a.raw.score.max(b.raw.score),
            keypoints: None,
            // the less certain part's
            edge_sigma_px: match (a.raw.edge_sigma_px, b.raw.edge_sigma_px) {
                (Some(x), Some(y)) => Some(x.max(y)),
                (x, y) => x.or(y),
            },
        },
        cut: s.map(|(_, c)| c),
        scale: a.scale.min(b.scale),
        zoomed: a.zoomed && b.zoomed,
    }
}

/// Merges the boxes of every view into one box per object (see the module doc); sorted by
/// descending score.
pub fn merge(boxes: Vec<ViewBox>, nms_iou: f64) -> Vec<RawBox> {
    merge_keeping(boxes, nms_iou, |_| true)
}

/// As [`merge`], keeping of the merged boxes only those `keep` accepts before the last step
/// (the zoomed boxes hidden behind a nearer one are judged among the kept boxes only).
pub fn merge_keeping(
    mut boxes: Vec<ViewBox>,
    nms_iou: f64,
    keep: impl Fn(&RawBox) -> bool,
) -> Vec<RawBox> {
    // 1. fuse seam parts until none is left
    'again: loop {
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                if seam_pair(&boxes[i], &boxes[j]) {
                    let f = fuse(&boxes[i], &boxes[j]);
                    boxes.swap_remove(j);
                    boxes[i] = f;
                    continue 'again;
                }
            }
        }
        break;
    }
    // 2. drop the parts still cut
    // 3. class-aware NMS by IoU or containment; each kept box takes the extent seen by the finest
    //    view among those it suppresses (the score stays the best one's)
    let mut rest: Vec<ViewBox> = boxes.into_iter().filter(|b| !b.is_cut()).collect();
    rest.sort_by(|a, b| b.raw.score.total_cmp(&a.raw.score));
    let mut kept: Vec<ViewBox> = Vec::with_capacity(rest.len());
    for d in rest {
        match kept
            .iter_mut()
            .find(|k| same_object(&k.raw, &d.raw, nms_iou))
        {
            Some(k) => {
                k.zoomed &= d.zoomed;
                if d.scale > k.scale * FINER_VIEW {
                    k.raw.bbox = d.raw.bbox;
                    k.raw.edge_sigma_px = d.raw.edge_sigma_px;
                    k.scale = d.scale;
                }
            }
            None => kept.push(d),
        }
    }
    // 4. a box only the zoomed band found, mostly hidden behind a nearer one, is the visible
    //    part of a distant car: no reference, and not the car's extent
    kept.retain(|b| keep(&b.raw));
    let raws: Vec<RawBox> = kept.iter().map(|b| b.raw.clone()).collect();
    kept.into_iter()
        .enumerate()
        .filter(|(i, b)| !(b.zoomed && covered_fraction(*i, &raws) > ZOOM_MAX_HIDDEN))
        .map(|(_, b)| b.raw)
        .collect()
}

/// Whether two boxes are one object for the merge's NMS: same class and IoU above `nms_iou` or the
/// smaller box at least [`CONTAINED`] inside the other.
pub fn same_object(a: &RawBox, b: &RawBox, nms_iou: f64) -> bool {
    if a.class != b.class {
        return false;
    }
    let small = area(&a.bbox).min(area(&b.bbox));
    iou(&a.bbox, &b.bbox) > nms_iou
        || (small > 0.0 && intersection(&a.bbox, &b.bbox) >= CONTAINED * small)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::ObjectClass;

    fn rb(class: ObjectClass, bbox: [f64; 4], score: f64) -> RawBox {
        RawBox {
            class,
            bbox,
            score,
            keypoints: None,
            edge_sigma_px: None,
        }
    }

    #[test]
    fn tiles_follow_size_and_aspect() {
        let t = Tiling::default();
        // small photos: the whole-photo pass only
        assert!(plan_tiles(640, 480, &t).is_empty());
        assert!(plan_tiles(768, 576, &t).is_empty());
        assert!(plan_tiles(640, 360, &t).is_empty());
        // a small photo too wide for the whole pass alone (a dash-cam frame at half size): one
        // row of tiles as tall as the photo, upscaled into the network
        let k = plan_tiles(621, 188, &t);
        assert_eq!(k.len(), 4, "{k:?}");
        assert!(k
            .iter()
            .all(|r| r[1] == 0 && r[3] == 188 && r[2] - r[0] == 188));
        assert_eq!((k[0][0], k[3][2]), (0, 621));
        // and a tall one
        assert_eq!(plan_tiles(188, 621, &t).len(), 4);
        // a dash-cam frame: one row of 375 px tiles over the full width
        let k = plan_tiles(1242, 375, &t);
        assert_eq!(k.len(), 4, "{k:?}");
        assert!(k
            .iter()
            .all(|r| r[1] == 0 && r[3] == 375 && r[2] - r[0] == 375));
        assert_eq!((k[0][0], k[3][2]), (0, 1242));
        // overlaps of at least the minimum
        for p in k.windows(2) {
            assert!(p[0][2] - p[1][0] >= (0.2 * 375.0) as i64, "{k:?}");
        }
        // 1080p: 1 × 2 (or 2 × 1) tiles, 12 MP: 2 × 2, covering the photo
        for (w, h, n) in [(1920u32, 1080u32, 2), (4000, 3000, 4), (1080, 1920, 2)] {
            let g = plan_tiles(w, h, &t);
            assert_eq!(g.len(), n, "{w}×{h}: {g:?}");
            assert_eq!(g.iter().map(|r| r[2]).max(), Some(i64::from(w)));
            assert_eq!(g.iter().map(|r| r[3]).max(), Some(i64::from(h)));
            assert!(g.iter().all(|r| r[0] >= 0 && r[1] >= 0));
        }
        assert!(plan_tiles(1242, 375, &Tiling::off()).is_empty());
        // a panorama: one row of four tiles as tall as the photo, wider than tall
        let p = plan_tiles(4000, 500, &t);
        assert_eq!(p.len(), 4, "{p:?}");
        assert!(p
            .iter()
            .all(|r| r[1] == 0 && r[3] == 500 && r[2] - r[0] > 500));
        assert_eq!((p[0][0], p[3][2]), (0, 4000));
    }

    #[test]
    fn seam_parts_fuse_into_one_box() {
        // a car from x = 250 to 420 across the seam of tiles [0, 375) and [289, 664): the left
        // tile sees it up to its right edge, the right tile from its left edge, the whole pass
        // sees nothing
        let (w, h) = (1242, 375);
        let left = [0, 0, 375, 375];
        let right = [289, 0, 664, 375];
        let a = ViewBox::in_tile(
            rb(ObjectClass::Car, [250.0, 180.0, 374.5, 230.0], 0.6),
            &left,
            w,
            h,
        );
        let b = ViewBox::in_tile(
            rb(ObjectClass::Car, [289.5, 182.0, 420.0, 231.0], 0.5),
            &right,
            w,
            h,
        );
        assert!(a.cut[2] && !a.cut[0] && b.cut[0] && !b.cut[2]);
        let m = merge(vec![a, b], 0.6);
        assert_eq!(m.len(), 1, "{m:?}");
        assert_eq!(m[0].bbox, [250.0, 180.0, 420.0, 231.0]);
    }

    #[test]
    fn one_box_per_object_across_views() {
        let (w, h) = (1242, 375);
        let left = [0, 0, 375, 375];
        let right = [289, 0, 664, 375];
        let whole = ViewBox::whole(
            rb(ObjectClass::Car, [318.0, 180.0, 372.0, 222.0], 0.75),
            w,
            h,
        );
        // whole in the left tile, cut in the right one, found by the whole pass as well
        let in_left = ViewBox::in_tile(
            rb(ObjectClass::Car, [320.0, 181.0, 370.0, 220.0], 0.7),
            &left,
            w,
            h,
        );
        let in_right = ViewBox::in_tile(
            rb(ObjectClass::Car, [289.0, 181.0, 370.0, 220.0], 0.5),
            &right,
            w,
            h,
        );
        assert!(in_right.cut[0] && !in_left.is_cut());
        // a person next to it stays
        let person = ViewBox::whole(
            rb(ObjectClass::Person, [330.0, 150.0, 350.0, 220.0], 0.5),
            w,
            h,
        );
        let m = merge(vec![whole, in_left, in_right, person], 0.6);
        assert_eq!(m.len(), 2, "{m:?}");
        assert_eq!(m[0].bbox, [320.0, 181.0, 370.0, 220.0]);
        assert_eq!(m[1].class, ObjectClass::Person);
    }

    #[test]
    fn a_box_cut_by_a_tile_edge_is_not_truncated_by_the_frame() {
        use crate::detect::usability::{judge, UsabilityOptions};
        let (w, h) = (1242, 375);
        // the left part of a car, cut by the right edge of tile [0, 375): alone in the merge it is
        // dropped (a part is no reference), never reported as truncated
        let part = ViewBox::in_tile(
            rb(ObjectClass::Car, [300.0, 180.0, 375.0, 230.0], 0.6),
            &[0, 0, 375, 375],
            w,
            h,
        );
        assert!(part.is_cut());
        assert!(merge(vec![part.clone()], 0.6).is_empty());
        // with its other part from the neighbouring tile: one box, judged on the photo's borders
        let other = ViewBox::in_tile(
            rb(ObjectClass::Car, [289.0, 181.0, 450.0, 231.0], 0.5),
            &[289, 0, 664, 375],
            w,
            h,
        );
        let m = merge(vec![part, other], 0.6);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].bbox, [300.0, 180.0, 450.0, 231.0]);
        let d = judge(&m, w, h, &UsabilityOptions::default());
        assert!(d[0].usable, "{}", d[0].reason);
        assert!(!d[0].reason.contains("truncated"));
        // a box at the photo's own border still is
        let edge = ViewBox::in_tile(
            rb(ObjectClass::Car, [1150.0, 180.0, 1242.0, 230.0], 0.6),
            &[867, 0, 1242, 375],
            w,
            h,
        );
        let d = judge(&merge(vec![edge], 0.6), w, h, &UsabilityOptions::default());
        assert!(
            d[0].reason.contains("truncated by the frame (right)"),
            "{}",
            d[0].reason
        );
    }

    #[test]
    fn photo_borders_are_not_tile_cuts() {
        let tile = [0, 0, 375, 375];
        let b = ViewBox::in_tile(
            rb(ObjectClass::Car, [0.0, 300.0, 100.0, 375.0], 0.6),
            &tile,
            1242,
            375,
        );
        assert_eq!(b.cut, [false; 4]);
        let m = merge(vec![b], 0.6);
        assert_eq!(m.len(), 1);
    }

    #[test]
    fn containment_helpers() {
        let big = rb(ObjectClass::Car, [0.0, 0.0, 100.0, 50.0], 0.5);
        let part = rb(ObjectClass::Car, [60.0, 5.0, 100.0, 45.0], 0.6);
        assert!(same_object(&big, &part, 0.6));
        let person = rb(ObjectClass::Person, [60.0, 5.0, 100.0, 45.0], 0.6);
        assert!(!same_object(&big, &person, 0.6));
    }
}
