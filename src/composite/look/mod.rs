//! The camera's look: the prop gets the photo's blur and grain where it stands, so it is neither
//! crisper nor cleaner than its surroundings.
//!
//! - **Blur**: the photo's edge width (10–90 % rise of strong, straight edges, [`edge_width`]) is
//!   measured in a band of rows around the prop (the same depth), the rendered prop's own edge width
//!   on its alpha; the frame (prop and shadow) is blurred by a Gaussian of
//!   `σ = √(w_photo² − w_prop²) / 2.563` (a Gaussian-blurred step rises from 10 % to 90 % over
//!   2.563 σ), over its rectangle grown by 3 σ ([`blur_frame`]).
//! - **Grain**: the photo's noise is the standard deviation of the high-pass residual (pixel − mean
//!   of its 3 × 3 neighbourhood, luma, corrected by √(9/8) for white noise) in the flattest 8 × 8
//!   blocks of the ground around and below the prop ([`noise_sigma`], at most [`MAX_NOISE_SIGMA`]);
//!   the same amount of white
//!   luma noise is added to the composite where the prop shows ([`add_grain`], seeded: the same
//!   inputs give the same output).
//!
//! # Conventions
//! Image pixels as in [`crate::camera`]. Edge widths and blur σ in pixels; noise in 8-bit sRGB code
//! values (0..255) of luma (Rec. 709 weights on the sRGB values).

use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use super::Occlusion;
use crate::render::Frame;

mod blur;
pub use blur::blur_frame;

/// 10–90 % rise of a Gaussian-blurred step, in units of σ: 2 · 1.2816 (the 90 % quantile of the
/// standard normal).
pub const EDGE_WIDTH_PER_SIGMA: f64 = 2.563;
/// Least contrast (8-bit code values) of an edge that is measured: below it noise breaks the rise.
pub const MIN_EDGE_CONTRAST: f32 = 30.0;
/// Farthest an edge's rise is followed from its steepest pixel (pixels): wider edges are shading,
/// not focus.
pub const MAX_EDGE_HALF_WIDTH_PX: usize = 10;
/// A rise ends where a step is below this share of its steepest step: a Gaussian edge's steps fall
/// to 5 % at 2.45 σ from its centre, where 99 % of the rise is done.
pub const PLATEAU_STEP_SHARE: f32 = 0.05;
/// Fewest measured edges for a width: with fewer, the photo's sharpness is not known and the prop
/// is left as rendered.
pub const MIN_EDGES: usize = 8;
/// Block side (pixels) of the noise estimate.
pub const NOISE_BLOCK_PX: u32 = 8;
/// Share of the blocks (the flattest) the noise is taken from: the rest hold texture or edges
/// (on the development photos' pavement and grass the flattest tenth is texture-free).
pub const FLAT_BLOCK_SHARE: f64 = 0.1;
/// Coefficients of the rational approximation of the standard normal's lower quantile,
/// Abramowitz & Stegun 26.2.23 (absolute error < 4.5·10⁻⁴): for 0 < q ≤ ½ and t = √(−2 ln q),
/// z = t − (c₀ + c₁t + c₂t²) / (1 + d₁t + d₂t² + d₃t³) is the z with Φ(−z) = q.
const AS_26_2_23_C: [f64; 3] = [2.515517, 0.802853, 0.010328];
const AS_26_2_23_D: [f64; 3] = [1.432788, 0.189269, 0.001308];

/// How many standard deviations below the mean the `q`-quantile of a normal lies (0 < q ≤ ½;
/// A&S 26.2.23).
fn lower_quantile_z(q: f64) -> f64 {
    let q = q.clamp(1e-12, 0.5);
    let t = (-2.0 * q.ln()).sqrt();
    let [c0, c1, c2] = AS_26_2_23_C;
    let [d1, d2, d3] = AS_26_2_23_D;
    (t - (c0 + c1 * t + c2 * t * t) / (1.0 + d1 * t + d2 * t * t + d3 * t * t * t)).max(0.0)
}
/// Largest grain added (8-bit luma σ): a camera's noise at ISO 100–3200 after JPEG is 1–6 code
/// values; a larger reading is the ground's texture, not noise.
pub const MAX_NOISE_SIGMA: f64 = 6.0;
/// Largest blur σ applied (pixels): beyond it the measurement is of something else (motion,
/// mist), and the blur would smear the prop.
pub const MAX_BLUR_SIGMA_PX: f64 = 4.0;
/// Rec. 709 luma weights on the 8-bit values.
const LUMA: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// What [`measure`] found.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Look {
    /// The photo's edge width (10–90 %, pixels) around the prop, if enough edges were measured.
    pub photo_edge_width_px: Option<f64>,
    /// The rendered prop's own edge width (pixels), if measured.
    pub prop_edge_width_px: Option<f64>,
    /// Gaussian blur σ (pixels) to give the prop (0 = none).
    pub blur_sigma_px: f64,
    /// The photo's noise σ (8-bit luma) on the flat ground around the prop (0 if none measured).
    pub noise_sigma: f64,
}

/// Luma of an 8-bit RGB image as f32 code values.
pub fn luma(img: &RgbImage) -> Vec<f32> {
    luma_rows(img, 0, img.height())
}

/// Luma of the rows `y0..y1` of an 8-bit RGB image (row-major, `width × (y1 − y0)`).
fn luma_rows(img: &RgbImage, y0: u32, y1: u32) -> Vec<f32> {
    let stride = img.width() as usize * 3;
    let raw: &[u8] = img.as_raw();
    raw[y0 as usize * stride..y1 as usize * stride]
        .chunks_exact(3)
        .map(|p| LUMA[0] * f32::from(p[0]) + LUMA[1] * f32::from(p[1]) + LUMA[2] * f32::from(p[2]))
        .collect()
}

/// At most this many threads measure one photo's edges (rows split evenly).
const MAX_THREADS: usize = 4;

/// [`edge_widths`] with the rows of `region` split over the cores (each row is measured on its
/// own, so the widths are the same, in the same order).
fn edge_widths_par(
    grey: &[f32],
    w: usize,
    h: usize,
    region: [u32; 4],
    keep: &(dyn Fn(u32, u32) -> bool + Sync),
) -> Vec<f64> {
    edges_rows_par(grey, w, h, region, keep)
        .into_iter()
        .flatten()
        .map(|(_, wd)| wd)
        .collect()
}

/// [`edges_rows`] with the rows of `region` split over the cores.
fn edges_rows_par(
    grey: &[f32],
    w: usize,
    h: usize,
    region: [u32; 4],
    keep: &(dyn Fn(u32, u32) -> bool + Sync),
) -> Vec<Vec<(u32, f64)>> {
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get().min(MAX_THREADS));
    let rows = region[3].saturating_sub(region[1]);
    if threads < 2 || rows < 2 * threads as u32 {
        return edges_rows(grey, w, h, region, keep);
    }
    let per = rows.div_ceil(threads as u32);
    std::thread::scope(|scope| {
        let parts: Vec<_> = (0..threads as u32)
            .map(|t| {
                let (y0, y1) = (
                    region[1] + t * per,
                    (region[1] + (t + 1) * per).min(region[3]),
                );
                scope.spawn(move || edges_rows(grey, w, h, [region[0], y0, region[2], y1], keep))
            })
            .collect();
        parts
            .into_iter()
            .flat_map(|p| p.join().unwrap_or_default())
            .collect()
    })
}

/// Edge widths (10–90 %, pixels) of the strong horizontal and vertical edges of a grey image
/// (row-major `w × h`) whose steepest pixel lies in `region` `[x0, y0, x1, y1)` and for which
/// `keep(x, y)` holds.
pub fn edge_widths(
    grey: &[f32],
    w: usize,
    h: usize,
    region: [u32; 4],
    keep: &dyn Fn(u32, u32) -> bool,
) -> Vec<f64> {
    edges_rows(grey, w, h, region, keep)
        .into_iter()
        .flatten()
        .map(|(_, wd)| wd)
        .collect()
}

/// [`edge_widths`] row by row, each edge with the column of its steepest pixel: `(x, width)`,
/// one list per row `region[1] .. region[3]` (empty for the rows too near the image's top or
/// bottom to measure).
/// `keep` is asked of that pixel alone, after the edge's other tests and before its width, so
/// the edges of `keep = always` filtered by `keep` afterwards are the same, in the same order
/// ([`PhotoEdges`] measures the photo so, before the frame that `keep` reads exists).
fn edges_rows(
    grey: &[f32],
    w: usize,
    h: usize,
    region: [u32; 4],
    keep: &dyn Fn(u32, u32) -> bool,
) -> Vec<Vec<(u32, f64)>> {
    let at = |x: usize, y: usize| grey[y * w + x];
    let r = MAX_EDGE_HALF_WIDTH_PX;
    let (x0, y0) = (region[0] as usize, region[1] as usize);
    let (x1, y1) = ((region[2] as usize).min(w), (region[3] as usize).min(h));
    let mut rows = vec![Vec::new(); y1.saturating_sub(y0)];
    let weakest = 0.25 * MIN_EDGE_CONTRAST;
    let (xa, xb) = (x0.max(r + 1), x1.min(w.saturating_sub(r + 1)));
    for y in y0.max(r + 1)..y1.min(h.saturating_sub(r + 1)) {
        if xa >= xb {
            break;
        }
        let out = &mut rows[y - y0];
        // The three rows the gradients read, as slices (no index arithmetic per pixel).
        let up = &grey[(y - 1) * w..y * w];
        let row = &grey[y * w..(y + 1) * w];
        let down = &grey[(y + 1) * w..(y + 2) * w];
        for x in xa..xb {
            let gx = row[x + 1] - row[x - 1];
            let gy = down[x] - up[x];
            // Both gradients weak: whichever axis were chosen below, its gradient is too weak
            // (the same test, first; most pixels of a photo end here).
            if gx.abs() < weakest && gy.abs() < weakest {
                continue;
            }
            // A straight edge across one axis: the other gradient small.
            let (along_x, g) = if gx.abs() > 3.0 * gy.abs() {
                (true, gx)
            } else if gy.abs() > 3.0 * gx.abs() {
                (false, gy)
            } else {
                continue;
            };
            if g.abs() < weakest {
                continue;
            }
            let sample = |k: usize| {
                if along_x {
                    at(x + k - r, y)
                } else {
                    at(x, y + k - r)
                }
            };
            // `rise_width`'s first test (the centre is the steepest step) from the five central
            // samples, before the rest: most candidates in a noisy photo fail it.
            let centre: [f32; 5] = std::array::from_fn(|k| sample(r - 2 + k));
            if !steepest_at_centre(&centre, 2) || !keep(x as u32, y as u32) {
                continue;
            }
            // On the stack: this runs for every candidate pixel of the photo.
            let mut profile = [0.0f32; 2 * MAX_EDGE_HALF_WIDTH_PX + 1];
            for (k, v) in profile.iter_mut().enumerate() {
                *v = sample(k);
            }
            if let Some(wd) = rise_width(&profile, r) {
                out.push((x as u32, wd));
            }
        }
    }
    rows
}

/// Whether the central difference of `p` at `c` is the steepest of it and its two neighbours'
/// (in the direction of the rise at `c`); reads `p[c − 2 ..= c + 2]`.
fn steepest_at_centre(p: &[f32], c: usize) -> bool {
    let s = (p[c + 1] - p[c - 1]).signum();
    let g = |i: usize| (p[i + 1] - p[i - 1]) * s;
    !(g(c) < g(c - 1) || g(c) < g(c + 1))
}

/// 10–90 % width of the monotonic rise through the centre of `p` (centre index `c`), if the centre
/// is its steepest step and the rise has [`MIN_EDGE_CONTRAST`].
fn rise_width(p: &[f32], c: usize) -> Option<f64> {
    let s = (p[c + 1] - p[c - 1]).signum();
    let step = |i: usize| (p[i + 1] - p[i]) * s;
    let g = |i: usize| (p[i + 1] - p[i - 1]) * s;
    if !steepest_at_centre(p, c) {
        return None;
    }
    // The rise ends where its steps fall below a small share of the steepest (a plateau).
    let least = PLATEAU_STEP_SHARE * 0.5 * g(c);
    let mut lo = c;
    while lo > 0 && step(lo - 1) > least {
        lo -= 1;
    }
    let mut hi = c;
    while hi + 1 < p.len() && step(hi) > least {
        hi += 1;
    }
    // The rise must end inside the window on both sides (a plateau), not run out of it.
    if lo == 0 || hi == p.len() - 1 {
        return None;
    }
    let (a, b) = (p[lo], p[hi]);
    if (b - a).abs() < MIN_EDGE_CONTRAST {
        return None;
    }
    let cross = |t: f32| -> f64 {
        let v = a + t * (b - a);
        for i in lo..hi {
            let (u, w) = (p[i], p[i + 1]);
            if (u - v) * s <= 0.0 && (w - v) * s >= 0.0 {
                let f = if (w - u).abs() > 1e-6 {
                    (v - u) / (w - u)
                } else {
                    0.5
                };
                return i as f64 + f64::from(f);
            }
        }
        hi as f64
    };
    Some(cross(0.9) - cross(0.1))
}

/// Median of a list (None when empty).
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Noise σ (8-bit luma) of a grey image in `region`, from the flattest blocks where `keep` holds
/// for the whole block (see the module doc); 0 when no block fits.
pub fn noise_sigma(
    grey: &[f32],
    w: usize,
    h: usize,
    region: [u32; 4],
    keep: &dyn Fn(u32, u32) -> bool,
) -> f64 {
    noise_of_blocks(
        noise_blocks(grey, w, h, region, keep)
            .into_iter()
            .map(|(_, _, sd)| sd)
            .collect(),
    )
}

/// Whether `keep` holds for every pixel of the noise block at `(bx, by)`.
fn block_kept(bx: u32, by: u32, keep: &dyn Fn(u32, u32) -> bool) -> bool {
    let b = NOISE_BLOCK_PX;
    (by..by + b).all(|y| (bx..bx + b).all(|x| keep(x, y)))
}

/// The noise blocks of `region` for which `keep` holds on every pixel: `(bx, by, σ)`, σ the
/// standard deviation of the block's high-pass residual, in rows then columns. Those of
/// `keep = always` filtered by [`block_kept`] afterwards are the same ([`PhotoEdges`]).
fn noise_blocks(
    grey: &[f32],
    w: usize,
    h: usize,
    region: [u32; 4],
    keep: &dyn Fn(u32, u32) -> bool,
) -> Vec<(u32, u32, f64)> {
    let b = NOISE_BLOCK_PX;
    let mut out = Vec::new();
    let (x1, y1) = (region[2].min(w as u32 - 1), region[3].min(h as u32 - 1));
    let mut by = region[1].max(1);
    while by + b <= y1 {
        let mut bx = region[0].max(1);
        while bx + b <= x1 {
            if block_kept(bx, by, keep) {
                let (mut s, mut s2, mut n) = (0.0f64, 0.0f64, 0.0f64);
                for y in by..by + b {
                    for x in bx..bx + b {
                        let (xu, yu) = (x as usize, y as usize);
                        let mut m = 0.0f32;
                        for dy in 0..3 {
                            for dx in 0..3 {
                                m += grey[(yu + dy - 1) * w + xu + dx - 1];
                            }
                        }
                        let r = f64::from(grey[yu * w + xu] - m / 9.0);
                        s += r;
                        s2 += r * r;
                        n += 1.0;
                    }
                }
                if n > 1.0 {
                    out.push((bx, by, ((s2 - s * s / n) / (n - 1.0)).max(0.0).sqrt()));
                }
            }
            bx += b;
        }
        by += b;
    }
    out
}

/// The noise σ from the blocks' residual standard deviations (in [`noise_blocks`]' order); 0
/// when there are none.
fn noise_of_blocks(mut stds: Vec<f64>) -> f64 {
    let b = NOISE_BLOCK_PX;
    if stds.is_empty() {
        return 0.0;
    }
    stds.sort_by(f64::total_cmp);
    let k = ((stds.len() as f64 * FLAT_BLOCK_SHARE).ceil() as usize).clamp(1, stds.len());
    let flat = &stds[..k];
    // White noise: var(x − mean of 9) = (8/9) σ²; the flattest blocks' bias undone. The block
    // taken is order statistic `i` of `N` white-noise block stds, which sits near their
    // ((i + ½) / N)-quantile: z standard deviations of a block's std (σ / √(2(n − 1)) for n
    // pixels) below σ. For many blocks that is the 5 % quantile (z = 1.645); for the one or two
    // blocks a small flat area has, about the median (z ≈ 0), where the many-block correction
    // would overstate the noise by up to 17 %.
    let i = flat.len() / 2;
    let z = lower_quantile_z((i as f64 + 0.5) / stds.len() as f64);
    let n = f64::from(b * b);
    let low_bias = 1.0 - z / (2.0 * (n - 1.0)).sqrt();
    flat[i] * (9.0f64 / 8.0).sqrt() / low_bias
}

/// The band of rows around an image box where the photo is at the prop's depth, and the ground
/// around and below it: `(band, ground)` regions `[x0, y0, x1, y1)`.
pub fn regions(b: [f64; 4], img_w: u32, img_h: u32) -> ([u32; 4], [u32; 4]) {
    let (bw, bh) = (b[2] - b[0], b[3] - b[1]);
    let clip = |v: f64, n: u32| v.clamp(0.0, f64::from(n)) as u32;
    let band = [
        0,
        clip(b[1] - 0.25 * bh, img_h),
        img_w,
        clip(b[3] + 0.25 * bh, img_h),
    ];
    let ground = [
        clip(b[0] - 3.0 * bw, img_w),
        clip(b[3] - 0.3 * bh, img_h),
        clip(b[2] + 3.0 * bw, img_w),
        clip(b[3] + 0.6 * bh, img_h),
    ];
    (band, ground)
}

/// Measures the photo's look around the props (their image boxes) and the rendered frame's own
/// edge width: [`PhotoEdges::measure`], then [`PhotoEdges::look`].
pub fn measure(photo: &RgbImage, frame: &Frame, boxes: &[[f64; 4]]) -> Look {
    if frame.rect.is_empty() {
        return Look::default();
    }
    PhotoEdges::measure(photo, boxes).look(frame)
}

/// The photo's half of [`measure`], which needs no frame: its edges in the props' bands and the
/// noise blocks of their ground, before the prop and shadow pixels are left out. The main command
/// makes it while the GPU renders the frame; [`PhotoEdges::look`] then takes out what the frame
/// covers, with the same result as measuring with the frame at hand.
#[derive(Debug, Clone, Default)]
pub struct PhotoEdges {
    /// `None` without props.
    parts: Option<PhotoParts>,
}

#[derive(Debug, Clone)]
struct PhotoParts {
    /// The photo row of the measured rows' first (the rows below are counted from it).
    ya: u32,
    /// Per prop, its band's rows `[r0, r1)`.
    bands: Vec<(u32, u32)>,
    /// The first row of `rows`.
    ra: u32,
    /// The edges `(x, width)` of every row the bands reach.
    rows: Vec<Vec<(u32, f64)>>,
    /// Per prop, its ground's noise blocks `(bx, by, σ)`.
    blocks: Vec<Vec<(u32, u32, f64)>>,
}

impl PhotoEdges {
    /// The photo's side of the look around the props at `boxes` (their image boxes).
    pub fn measure(photo: &RgbImage, boxes: &[[f64; 4]]) -> Self {
        let (w, h) = (photo.width() as usize, photo.height() as usize);
        if boxes.is_empty() {
            return Self::default();
        }
        let areas: Vec<([u32; 4], [u32; 4])> = boxes
            .iter()
            .map(|&b| regions(b, photo.width(), photo.height()))
            .collect();
        // Only the rows the regions reach (and the neighbours the measures read) are turned to
        // grey: the measures then see exactly what they would in the whole photo's grey.
        let pad = MAX_EDGE_HALF_WIDTH_PX as u32 + 1;
        let top = areas.iter().map(|(b, g)| b[1].min(g[1])).min().unwrap_or(0);
        let bottom = areas.iter().map(|(b, g)| b[3].max(g[3])).max().unwrap_or(0);
        let (ya, yb) = (top.saturating_sub(pad), (bottom + pad).min(h as u32));
        let grey = luma_rows(photo, ya, yb);
        let hs = (yb - ya) as usize;
        let up = |r: [u32; 4]| [r[0], r[1] - ya, r[2], r[3] - ya];
        // The bands span the photo's width, and the props' bands overlap: each row is measured
        // once, and every band takes the widths of its rows (the same widths, as many times, as
        // measuring each band on its own: the median is of the same values).
        let bands: Vec<(u32, u32)> = areas
            .iter()
            .map(|(b, _)| {
                let b = up(*b);
                (b[1], b[3])
            })
            .collect();
        let ra = bands.iter().map(|b| b.0).min().unwrap_or(0);
        let rb = bands.iter().map(|b| b.1).max().unwrap_or(0);
        let all = |_: u32, _: u32| true;
        let rows = edges_rows_par(&grey, w, hs, [0, ra, w as u32, rb], &all);
        let blocks = areas
            .iter()
            .map(|&(_, ground)| noise_blocks(&grey, w, hs, up(ground), &all))
            .collect();
        Self {
            parts: Some(PhotoParts {
                ya,
                bands,
                ra,
                rows,
                blocks,
            }),
        }
    }

    /// The look: the photo's edges and noise blocks off the frame's prop and shadow, and the
    /// rendered frame's own edge width.
    pub fn look(&self, frame: &Frame) -> Look {
        let Some(parts) = &self.parts else {
            return Look::default();
        };
        if frame.rect.is_empty() {
            return Look::default();
        }
        let ya = parts.ya;
        let off_prop = |x: u32, y: u32| {
            let y = y + ya;
            frame.prop_at(x, y)[3] <= 0.0 && frame.shadow_at(x, y) <= 0.0
        };
        let (mut widths, mut noises) = (Vec::new(), Vec::new());
        for (&(r0, r1), blocks) in parts.bands.iter().zip(&parts.blocks) {
            for (i, row) in parts.rows[(r0 - parts.ra) as usize..(r1 - parts.ra) as usize]
                .iter()
                .enumerate()
            {
                let y = r0 + i as u32;
                widths.extend(row.iter().filter(|e| off_prop(e.0, y)).map(|e| e.1));
            }
            let stds = blocks
                .iter()
                .filter(|b| block_kept(b.0, b.1, &off_prop))
                .map(|b| b.2)
                .collect();
            let n = noise_of_blocks(stds);
            if n > 0.0 {
                noises.push(n);
            }
        }
        let photo_edge = (widths.len() >= MIN_EDGES)
            .then(|| median(widths))
            .flatten();
        // The render's own edges: its alpha as a grey image over the frame's rectangle.
        let r = frame.rect;
        let alpha: Vec<f32> = frame
            .prop
            .iter()
            .map(|p| 255.0 * p[3].clamp(0.0, 1.0))
            .collect();
        let prop_widths = edge_widths_par(
            &alpha,
            r.width as usize,
            r.height as usize,
            [0, 0, r.width, r.height],
            &|_, _| true,
        );
        let prop_edge = (prop_widths.len() >= MIN_EDGES)
            .then(|| median(prop_widths))
            .flatten();
        let blur_sigma_px = match (photo_edge, prop_edge) {
            (Some(p), Some(q)) if p > q => {
                ((p * p - q * q).sqrt() / EDGE_WIDTH_PER_SIGMA).min(MAX_BLUR_SIGMA_PX)
            }
            _ => 0.0,
        };
        Look {
            photo_edge_width_px: photo_edge,
            prop_edge_width_px: prop_edge,
            blur_sigma_px,
            noise_sigma: median(noises).unwrap_or(0.0).min(MAX_NOISE_SIGMA),
        }
    }
}

/// The edge width (10–90 %, median) of a composite at the props' silhouettes: edges whose
/// steepest pixel is where the composited frame's alpha is between 10 % and 90 %.
pub fn silhouette_edge_width(image: &RgbImage, frame: &Frame) -> Option<f64> {
    let r = frame.rect;
    let grey = luma(image);
    let keep = |x: u32, y: u32| (0.1..=0.9).contains(&frame.prop_at(x, y)[3]);
    let widths = edge_widths(
        &grey,
        image.width() as usize,
        image.height() as usize,
        [r.x, r.y, r.x + r.width, r.y + r.height],
        &keep,
    );
    median(widths)
}

/// The noise σ (8-bit luma) of a composite on the props' flat, fully opaque, unoccluded inside
/// (0 when no 10 × 10 patch of it is flat and opaque: thin props seen edge-on).
pub fn prop_noise_sigma(image: &RgbImage, frame: &Frame, occlusion: Option<&Occlusion>) -> f64 {
    let r = frame.rect;
    let grey = luma(image);
    let keep = |x: u32, y: u32| {
        // The 3 × 3 neighbourhood of the residual must be inside too.
        (0..3).all(|dy| {
            (0..3).all(|dx| {
                let (u, v) = ((x + dx).saturating_sub(1), (y + dy).saturating_sub(1));
                let occluded = occlusion.is_some_and(|o| {
                    r.contains(u, v) && o.prop[((v - r.y) * r.width + (u - r.x)) as usize] > 0.0
                });
                frame.prop_at(u, v)[3] >= 0.999 && !occluded
            })
        })
    };
    noise_sigma(
        &grey,
        image.width() as usize,
        image.height() as usize,
        [r.x, r.y, r.x + r.width, r.y + r.height],
        &keep,
    )
}

/// Adds white luma noise of `sigma` (8-bit code values) to the composite where the prop shows
/// (weighted by its alpha after occlusion). Seeded by `seed`.
pub fn add_grain(
    out: &mut RgbImage,
    frame: &Frame,
    occlusion: Option<&Occlusion>,
    sigma: f64,
    seed: u64,
) {
    if sigma.is_nan() || sigma <= 0.0 || frame.rect.is_empty() {
        return;
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let r = frame.rect;
    for y in 0..r.height {
        for x in 0..r.width {
            let i = (y * r.width + x) as usize;
            let occ = occlusion.filter(|o| o.rect == r).map_or(0.0, |o| o.prop[i]);
            let a = f64::from(frame.prop[i][3].clamp(0.0, 1.0) * (1.0 - occ));
            if a <= 0.0 {
                continue;
            }
            let n: f64 = rng.sample(StandardNormal);
            let d = (a * sigma * n) as f32;
            let px = out.get_pixel_mut(r.x + x, r.y + y);
            for c in px.0.iter_mut() {
                *c = (f32::from(*c) + d).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blurred_step_measures_its_width() {
        // A vertical step blurred by σ = 2 px: 10–90 % width 2.563 · 2.
        let (w, h) = (64usize, 32usize);
        let sigma = 2.0f64;
        let grey: Vec<f32> = (0..w * h)
            .map(|i| {
                let x = (i % w) as f64 + 0.5 - 32.0;
                // Step convolved with a Gaussian: the normal CDF, by erf's series-free bound.
                let t = 0.5 * (1.0 + erf(x / (sigma * 2f64.sqrt())));
                (50.0 + 150.0 * t) as f32
            })
            .collect();
        let widths = edge_widths(&grey, w, h, [0, 0, w as u32, h as u32], &|_, _| true);
        let m = median(widths).unwrap();
        assert!((m - EDGE_WIDTH_PER_SIGMA * sigma).abs() < 0.3, "{m}");
    }

    /// erf (Abramowitz–Stegun 7.1.26, |error| < 1.5e-7).
    fn erf(x: f64) -> f64 {
        let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
        let y = 1.0
            - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736)
                * t
                + 0.254_829_592)
                * t
                * (-x * x).exp();
        y.copysign(x)
    }

    #[test]
    fn white_noise_is_measured() {
        let (w, h) = (96usize, 96usize);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let grey: Vec<f32> = (0..w * h)
            .map(|_| 120.0 + 5.0 * rng.sample::<f64, _>(StandardNormal) as f32)
            .collect();
        let s = noise_sigma(&grey, w, h, [0, 0, w as u32, h as u32], &|_, _| true);
        assert!((s - 5.0).abs() < 0.5, "{s}");
    }

    #[test]
    fn the_normal_quantile_approximation_matches_the_tables() {
        // Φ⁻¹ at 5 %, 2.5 %, 25 % and 50 %: 1.6449, 1.9600, 0.6745, 0.
        for (q, z) in [(0.05, 1.6449), (0.025, 1.9600), (0.25, 0.6745), (0.5, 0.0)] {
            assert!(
                (lower_quantile_z(q) - z).abs() < 5e-4,
                "{q}: {}",
                lower_quantile_z(q)
            );
        }
    }

    #[test]
    fn one_block_of_white_noise_is_not_read_as_more() {
        // A single 8 × 8 block (a small prop's flat face): its own std is about the median of
        // such blocks, not their 5 % quantile, so no low-quantile correction applies. Averaged
        // over many seeds the estimate is within a few per cent of σ (the many-block correction
        // read 17 % high).
        let sigma = 3.0;
        let mut sum = 0.0;
        let trials = 400;
        for seed in 0..trials {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let (w, h) = (10usize, 10usize);
            let grey: Vec<f32> = (0..w * h)
                .map(|_| 128.0 + (sigma * rng.sample::<f64, _>(StandardNormal)) as f32)
                .collect();
            sum += noise_sigma(&grey, w, h, [1, 1, 9, 9], &|_, _| true);
        }
        let mean = sum / trials as f64;
        assert!((mean / sigma - 1.0).abs() < 0.05, "{mean}");
    }

    #[test]
    fn noise_blocks_masked_afterwards_are_the_blocks_measured_masked() {
        // Seeded noise on a gradient; the mask takes a corner and a stripe.
        let (w, h) = (120usize, 80usize);
        let mut seed = 11u32;
        let grey: Vec<f32> = (0..w * h)
            .map(|i| {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                60.0 + (i % w) as f32 * 0.5 + (seed >> 24) as f32 / 32.0
            })
            .collect();
        let mask = |x: u32, y: u32| !((50..54).contains(&x) || (x < 30 && y < 30));
        let region = [0, 0, w as u32, h as u32];
        let masked = noise_blocks(&grey, w, h, region, &mask);
        let all = noise_blocks(&grey, w, h, region, &|_, _| true);
        let filtered: Vec<(u32, u32, f64)> = all
            .iter()
            .copied()
            .filter(|b| block_kept(b.0, b.1, &mask))
            .collect();
        assert_eq!(filtered, masked);
        assert!(
            all.len() > masked.len() + 10,
            "{} {}",
            all.len(),
            masked.len()
        );
        let sigma = noise_sigma(&grey, w, h, region, &mask);
        assert!(sigma > 0.0);
        assert_eq!(sigma, noise_of_blocks(masked.iter().map(|b| b.2).collect()));
    }

    #[test]
    fn overlapping_bands_measured_row_by_row_give_each_bands_own_widths() {
        // Ramps of several widths across the image, rows shifted, plus a little noise.
        let (w, h) = (160usize, 90usize);
        let mut seed = 7u32;
        let grey: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let noise = (seed >> 24) as f32 / 64.0;
                let ramp = |c: f32, width: f32| ((x - c - 0.1 * y) / width).clamp(0.0, 1.0);
                40.0 + 80.0 * ramp(40.0, 2.0) + 70.0 * ramp(100.0, 4.0) + noise
            })
            .collect();
        let keep = |x: u32, y: u32| !(x > 60 && x < 70 && y > 30 && y < 40);
        let bands = [
            [0, 5, w as u32, 50],
            [0, 30, w as u32, 80],
            [0, 40, w as u32, 60],
        ];
        let mut each: Vec<f64> = bands
            .iter()
            .flat_map(|&b| edge_widths(&grey, w, h, b, &keep))
            .collect();
        let rows = edges_rows_par(&grey, w, h, [0, 5, w as u32, 80], &keep);
        let mut shared: Vec<f64> = bands
            .iter()
            .flat_map(|b| {
                rows[(b[1] - 5) as usize..(b[3] - 5) as usize]
                    .iter()
                    .flatten()
            })
            .map(|e| e.1)
            .collect();
        // Measured without a mask, then filtered by it: the same edges in the same order as
        // measured with it (what `PhotoEdges` does before the frame exists). The mask covers
        // part of the second ramp.
        let mask = |x: u32, y: u32| !(x > 95 && x < 110 && y > 20 && y < 50);
        let masked = edges_rows_par(&grey, w, h, [0, 5, w as u32, 80], &mask);
        let all = edges_rows_par(&grey, w, h, [0, 5, w as u32, 80], &|_, _| true);
        let filtered: Vec<Vec<(u32, f64)>> = all
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let y = 5 + i as u32;
                row.iter().copied().filter(|e| mask(e.0, y)).collect()
            })
            .collect();
        assert_eq!(filtered, masked);
        let count = |r: &[Vec<(u32, f64)>]| r.iter().map(Vec::len).sum::<usize>();
        assert!(
            count(&all) > count(&masked) + 20,
            "{} {}",
            count(&all),
            count(&masked)
        );
        assert!(each.len() > 100, "{}", each.len());
        each.sort_by(f64::total_cmp);
        shared.sort_by(f64::total_cmp);
        assert_eq!(each, shared);
    }
}
