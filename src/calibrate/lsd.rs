//! Line Segment Detector (von Gioi, Jakubowicz, Morel, Randall, "LSD: a Line Segment Detector",
//! IPOL 2012), written from the paper.
//!
//! The algorithm: image gradient on 2×2 blocks; pixels pseudo-ordered by gradient magnitude;
//! regions grown from seeds over 8-neighbours whose level-line angle agrees with the region's
//! within a tolerance τ; each region approximated by a rectangle (centre of mass and principal
//! axis of the gradient-magnitude-weighted pixels); the rectangle validated a-contrario by its
//! number of false alarms (NFA) under the hypothesis of independent, uniformly distributed
//! level-line orientations; a refinement step for regions with low density of aligned points.
//!
//! # Conventions
//!
//! The crate's pixel conventions (see [`crate::camera`]): `x` right, `y` down, pixel centres at
//! half-integer coordinates. The gradient of the 2×2 block whose top-left pixel is `(i, j)` lives
//! at the block centre `(i + 1, j + 1)`; segment end points are given in those continuous
//! coordinates. Grey levels are in `[0, 255]`.

use std::f64::consts::PI;

/// Angle tolerance τ of the region growing: 22.5° (LSD paper, §4, "ang_th").
const ANGLE_TOLERANCE: f64 = PI / 8.0;
/// Quantisation error bound of the grey levels, q = 2 (LSD paper, §4, "quant").
const QUANT_ERROR: f64 = 2.0;
/// log10 of the NFA threshold ε = 1 (LSD paper, §4, "log_eps" = 0).
const LOG_EPSILON: f64 = 0.0;
/// Minimal density of aligned points in the rectangle before refinement (LSD paper, §4.6,
/// "density_th" = 0.7).
const DENSITY_THRESHOLD: f64 = 0.7;
/// Number of gradient-magnitude bins for the pseudo-ordering (LSD paper, §4.1: 1024).
const N_BINS: usize = 1024;
/// Sentinel for "no angle" (gradient below threshold).
const NOTDEF: f64 = -1024.0;

/// One detected line segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// First end point (x, y), pixels.
    pub p1: [f64; 2],
    /// Second end point (x, y), pixels.
    pub p2: [f64; 2],
    /// Width of the validated rectangle, pixels.
    pub width: f64,
    /// −log10(NFA) of the segment (larger is more meaningful).
    pub log_nfa: f64,
}

impl Segment {
    /// Length in pixels.
    pub fn length(&self) -> f64 {
        (self.p2[0] - self.p1[0]).hypot(self.p2[1] - self.p1[1])
    }
    /// Multiply all coordinates by `s` (for a copy of the image scaled by `1/s`).
    pub fn scaled(&self, s: f64) -> Segment {
        Segment {
            p1: [self.p1[0] * s, self.p1[1] * s],
            p2: [self.p2[0] * s, self.p2[1] * s],
            width: self.width * s,
            log_nfa: self.log_nfa,
        }
    }
}

/// A grey image, row-major, `f32` in `[0, 255]`.
#[derive(Debug, Clone)]
pub struct GrayImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` grey levels, row-major.
    pub data: Vec<f32>,
}

#[derive(Clone, Copy)]
struct Rect {
    x1: f64,
    y1: f64,
    x2: f64,
    y2: f64,
    width: f64,
    theta: f64,
    dx: f64,
    dy: f64,
    prec: f64,
    p: f64,
}

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, n = 9; Numerical Recipes 3rd ed. §6.1
/// coefficients), accurate to ~1e-15 relative.
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// −log10 NFA of a rectangle with `n` points of which `k` are aligned at precision `p`, in an
/// image with `log_nt` = log10 of the number of tests (LSD paper, Eq. 5–6; the binomial tail is
/// summed term by term until its relative contribution is negligible, as in the reference code).
fn nfa(n: usize, k: usize, p: f64, log_nt: f64) -> f64 {
    if n == 0 || k == 0 {
        return -log_nt;
    }
    if n == k {
        return -log_nt - (n as f64) * p.log10();
    }
    let nf = n as f64;
    let p_term = p / (1.0 - p);
    // First term of the tail: C(n,k) p^k (1-p)^(n-k), in natural log.
    let log1term = ln_gamma(nf + 1.0) - ln_gamma(k as f64 + 1.0) - ln_gamma((n - k) as f64 + 1.0)
        + (k as f64) * p.ln()
        + ((n - k) as f64) * (1.0 - p).ln();
    let term0 = log1term.exp();
    if term0 == 0.0 {
        // Underflow: the tail is dominated by its first term.
        if k as f64 > nf * p {
            return -log1term / std::f64::consts::LN_10 - log_nt;
        }
        return -log_nt;
    }
    let mut bin_tail = term0;
    let mut term = term0;
    for i in (k + 1)..=n {
        let fi = i as f64;
        term *= (nf - fi + 1.0) / fi * p_term;
        bin_tail += term;
        if term < bin_tail * 1e-10 {
            break;
        }
    }
    -bin_tail.log10() - log_nt
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let mut d = a - b;
    while d <= -PI {
        d += 2.0 * PI;
    }
    while d > PI {
        d -= 2.0 * PI;
    }
    d.abs()
}

struct Detector {
    w: usize,
    h: usize,
    angles: Vec<f64>,
    mag: Vec<f64>,
    used: Vec<u8>,
    log_nt: f64,
}

impl Detector {
    fn is_aligned(&self, idx: usize, theta: f64, prec: f64) -> bool {
        let a = self.angles[idx];
        a != NOTDEF && angle_diff(a, theta) <= prec
    }

    fn region_grow(&mut self, seed: usize, prec: f64, region: &mut Vec<usize>) -> f64 {
        region.clear();
        region.push(seed);
        let mut theta = self.angles[seed];
        let (mut sx, mut sy) = (theta.cos(), theta.sin());
        self.used[seed] = 1;
        let mut i = 0;
        while i < region.len() {
            let idx = region[i];
            let (x, y) = ((idx % self.w) as isize, (idx / self.w) as isize);
            for yy in (y - 1)..=(y + 1) {
                for xx in (x - 1)..=(x + 1) {
                    if xx < 0 || yy < 0 || xx >= self.w as isize || yy >= self.h as isize {
                        continue;
                    }
                    let n = yy as usize * self.w + xx as usize;
                    if self.used[n] == 0 && self.is_aligned(n, theta, prec) {
                        self.used[n] = 1;
                        region.push(n);
                        sx += self.angles[n].cos();
                        sy += self.angles[n].sin();
                        theta = sy.atan2(sx);
                    }
                }
            }
            i += 1;
        }
        theta
    }

    fn region_to_rect(&self, region: &[usize], theta_reg: f64, prec: f64, p: f64) -> Rect {
        let (mut x, mut y, mut sum) = (0.0, 0.0, 0.0);
        for &idx in region {
            let m = self.mag[idx];
            x += (idx % self.w) as f64 * m;
            y += (idx / self.w) as f64 * m;
            sum += m;
        }
        let (cx, cy) = (x / sum, y / sum);
        let (mut ixx, mut iyy, mut ixy) = (0.0, 0.0, 0.0);
        for &idx in region {
            let m = self.mag[idx];
            let dx = (idx % self.w) as f64 - cx;
            let dy = (idx / self.w) as f64 - cy;
            ixx += dy * dy * m;
            iyy += dx * dx * m;
            ixy -= dx * dy * m;
        }
        // Smallest eigenvalue's eigenvector of [[ixx, ixy],[ixy, iyy]] gives the main axis.
        let lambda = 0.5 * (ixx + iyy - ((ixx - iyy).powi(2) + 4.0 * ixy * ixy).sqrt());
        let mut theta = if ixx.abs() > iyy.abs() {
            (lambda - ixx).atan2(ixy)
        } else {
            ixy.atan2(lambda - iyy)
        };
        if angle_diff(theta, theta_reg) > prec {
            theta += PI;
        }
        let (dx, dy) = (theta.cos(), theta.sin());
        let (mut l_min, mut l_max, mut w_min, mut w_max) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for &idx in region {
            let ex = (idx % self.w) as f64 - cx;
            let ey = (idx / self.w) as f64 - cy;
            let l = ex * dx + ey * dy;
            let w = -ex * dy + ey * dx;
            l_min = l_min.min(l);
            l_max = l_max.max(l);
            w_min = w_min.min(w);
            w_max = w_max.max(w);
        }
        Rect {
            x1: cx + l_min * dx,
            y1: cy + l_min * dy,
            x2: cx + l_max * dx,
            y2: cy + l_max * dy,
            width: (w_max - w_min).max(1.0),
            theta,
            dx,
            dy,
            prec,
            p,
        }
    }

    /// Count pixels inside the rectangle and those aligned with its orientation; returns the NFA.
    fn rect_nfa(&self, r: &Rect) -> f64 {
        let half_w = 0.5 * r.width;
        let len = (r.x2 - r.x1).hypot(r.y2 - r.y1);
        let corners = [
            (r.x1 - r.dy * half_w, r.y1 + r.dx * half_w),
            (r.x1 + r.dy * half_w, r.y1 - r.dx * half_w),
            (r.x2 - r.dy * half_w, r.y2 + r.dx * half_w),
            (r.x2 + r.dy * half_w, r.y2 - r.dx * half_w),
        ];
        let xmin = corners
            .iter()
            .map(|c| c.0)
            .fold(f64::MAX, f64::min)
            .floor()
            .max(0.0) as usize;
        let xmax = corners.iter().map(|c| c.0).fold(f64::MIN, f64::max).ceil();
        let ymin = corners
            .iter()
            .map(|c| c.1)
            .fold(f64::MAX, f64::min)
            .floor()
            .max(0.0) as usize;
        let ymax = corners.iter().map(|c| c.1).fold(f64::MIN, f64::max).ceil();
        let xmax = (xmax.max(0.0) as usize).min(self.w - 1);
        let ymax = (ymax.max(0.0) as usize).min(self.h - 1);
        let (mut n, mut k) = (0usize, 0usize);
        for y in ymin..=ymax {
            for x in xmin..=xmax {
                let ex = x as f64 - r.x1;
                let ey = y as f64 - r.y1;
                let l = ex * r.dx + ey * r.dy;
                let wv = -ex * r.dy + ey * r.dx;
                if l < -0.5 || l > len + 0.5 || wv.abs() > half_w {
                    continue;
                }
                n += 1;
                if self.is_aligned(y * self.w + x, r.theta, r.prec) {
                    k += 1;
                }
            }
        }
        nfa(n, k, r.p, self.log_nt)
    }

    /// Try variants of the rectangle (finer precision, thinner) to improve the NFA (LSD §4.5).
    fn improve_rect(&self, rect: &mut Rect) -> f64 {
        let mut best = self.rect_nfa(rect);
        if best > LOG_EPSILON {
            return best;
        }
        let mut r = *rect;
        for _ in 0..5 {
            r.p *= 0.5;
            r.prec = r.p * PI;
            let v = self.rect_nfa(&r);
            if v > best {
                best = v;
                *rect = r;
            }
        }
        if best > LOG_EPSILON {
            return best;
        }
        // Thinner rectangles, then each side moved in by half a pixel, then finer precisions
        // again (the order of the reference implementation's `rect_improve`).
        for stage in 0..4 {
            let mut r = *rect;
            for _ in 0..5 {
                match stage {
                    0 => {
                        if r.width - 0.5 < 1.0 {
                            break;
                        }
                        r.width -= 0.5;
                    }
                    1 | 2 => {
                        if r.width - 0.5 < 1.0 {
                            break;
                        }
                        // Move one long side in: the centre line shifts by ¼ px.
                        let sgn = if stage == 1 { 1.0 } else { -1.0 };
                        r.x1 += -r.dy * 0.25 * sgn;
                        r.y1 += r.dx * 0.25 * sgn;
                        r.x2 += -r.dy * 0.25 * sgn;
                        r.y2 += r.dx * 0.25 * sgn;
                        r.width -= 0.5;
                    }
                    _ => {
                        r.p *= 0.5;
                        r.prec = r.p * PI;
                    }
                }
                let v = self.rect_nfa(&r);
                if v > best {
                    best = v;
                    *rect = r;
                }
            }
            if best > LOG_EPSILON {
                return best;
            }
        }
        best
    }

    fn density(&self, region: &[usize], r: &Rect) -> f64 {
        let len = (r.x2 - r.x1).hypot(r.y2 - r.y1);
        region.len() as f64 / (len * r.width).max(1.0)
    }

    /// Refinement (LSD §4.6): re-grow with a tighter tolerance, then shrink the region radius.
    fn refine(&mut self, region: &mut Vec<usize>, rect: &mut Rect, seed: usize) -> bool {
        if self.density(region, rect) >= DENSITY_THRESHOLD {
            return true;
        }
        // Tolerance from the angles of the pixels near the seed.
        let (sx, sy) = ((seed % self.w) as f64, (seed / self.w) as f64);
        let theta0 = self.angles[seed];
        let (mut sum, mut s_sum, mut n) = (0.0, 0.0, 0.0);
        for &idx in region.iter() {
            self.used[idx] = 0;
            let dx = (idx % self.w) as f64 - sx;
            let dy = (idx / self.w) as f64 - sy;
            if dx.hypot(dy) < rect.width {
                let d = angle_diff(self.angles[idx], theta0);
                sum += d;
                s_sum += d * d;
                n += 1.0;
            }
        }
        let mean = sum / n;
        let tau = 2.0 * (s_sum / n - mean * mean).max(0.0).sqrt();
        let theta = self.region_grow(seed, tau, region);
        if region.len() < 2 {
            return false;
        }
        *rect = self.region_to_rect(region, theta, rect.prec, rect.p);
        let mut dens = self.density(region, rect);
        // Reduce the region radius around the seed (reference `reduce_region_radius`): start from
        // the farther rectangle end, shrink by 0.75 each time, release the dropped pixels.
        let mut rad = (rect.x1 - sx)
            .hypot(rect.y1 - sy)
            .max((rect.x2 - sx).hypot(rect.y2 - sy));
        while dens < DENSITY_THRESHOLD {
            rad *= 0.75;
            let w = self.w;
            let used = &mut self.used;
            region.retain(|&idx| {
                let dx = (idx % w) as f64 - sx;
                let dy = (idx / w) as f64 - sy;
                let keep = dx.hypot(dy) <= rad;
                if !keep {
                    used[idx] = 0;
                }
                keep
            });
            if region.len() < 2 {
                return false;
            }
            *rect = self.region_to_rect(region, theta, rect.prec, rect.p);
            dens = self.density(region, rect);
        }
        true
    }
}

/// Run LSD on a grey image. Segments shorter than `min_length` pixels are dropped.
pub fn detect(img: &GrayImage, min_length: f64) -> Vec<Segment> {
    let (w, h) = (img.width, img.height);
    if w < 3 || h < 3 {
        return Vec::new();
    }
    let rho = QUANT_ERROR / ANGLE_TOLERANCE.sin();
    let prec = ANGLE_TOLERANCE;
    let p = ANGLE_TOLERANCE / PI;
    let mut angles = vec![NOTDEF; w * h];
    let mut mag = vec![0.0f64; w * h];
    let mut max_mag = 0.0f64;
    let d = &img.data;
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let i = y * w + x;
            let (a, b, c, dd) = (
                d[i] as f64,
                d[i + 1] as f64,
                d[i + w] as f64,
                d[i + w + 1] as f64,
            );
            let com1 = dd - a;
            let com2 = b - c;
            let gx = 0.5 * (com1 + com2);
            let gy = 0.5 * (com1 - com2);
            let m = gx.hypot(gy);
            mag[i] = m;
            if m > rho {
                // Level-line angle: orthogonal to the gradient.
                angles[i] = gx.atan2(-gy);
                max_mag = max_mag.max(m);
            }
        }
    }
    // Pseudo-ordering by gradient magnitude (bucket sort).
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); N_BINS];
    if max_mag > 0.0 {
        for (i, &m) in mag.iter().enumerate() {
            if angles[i] != NOTDEF {
                let b = ((m / max_mag) * (N_BINS as f64 - 1.0)) as usize;
                buckets[b.min(N_BINS - 1)].push(i as u32);
            }
        }
    }
    // Number of tests: (N·M)^(5/2) (LSD §4.3, with 11 precision values merged into ε).
    let log_nt = 5.0 * ((w as f64).log10() + (h as f64).log10()) / 2.0 + 11f64.log10();
    // Minimal region size for a meaningful segment (LSD §4.2).
    let min_reg_size = (-log_nt / p.log10()) as usize;
    let mut det = Detector {
        w,
        h,
        angles,
        mag,
        used: vec![0; w * h],
        log_nt,
    };
    let mut out = Vec::new();
    let mut region = Vec::new();
    for b in buckets.iter().rev() {
        for &seed in b {
            let seed = seed as usize;
            if det.used[seed] != 0 || det.angles[seed] == NOTDEF {
                continue;
            }
            let theta = det.region_grow(seed, prec, &mut region);
            if region.len() < min_reg_size {
                continue;
            }
            let mut rect = det.region_to_rect(&region, theta, prec, p);
            if !det.refine(&mut region, &mut rect, seed) {
                continue;
            }
            let log_nfa = det.improve_rect(&mut rect);
            if log_nfa <= LOG_EPSILON {
                continue;
            }
            // Block centre of pixel (i, j)'s 2×2 gradient is at (i + 1, j + 1).
            let s = Segment {
                p1: [rect.x1 + 1.0, rect.y1 + 1.0],
                p2: [rect.x2 + 1.0, rect.y2 + 1.0],
                width: rect.width,
                log_nfa,
            };
            if s.length() >= min_length {
                out.push(s);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blank(w: usize, h: usize, v: f32) -> GrayImage {
        GrayImage {
            width: w,
            height: h,
            data: vec![v; w * h],
        }
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        for (n, f) in [(1.0, 1.0f64), (5.0, 24.0), (11.0, 3_628_800.0)] {
            assert!((ln_gamma(n) - f.ln()).abs() < 1e-9, "{n}");
        }
    }

    #[test]
    fn noise_free_flat_image_has_no_segments() {
        assert!(detect(&blank(64, 64, 128.0), 0.0).is_empty());
    }

    #[test]
    fn finds_a_step_edge_with_subpixel_position() {
        // Vertical step edge between columns 39 and 40 → edge at x = 40.
        let mut img = blank(100, 80, 50.0);
        for y in 0..80 {
            for x in 40..100 {
                img.data[y * 100 + x] = 200.0;
            }
        }
        let segs = detect(&img, 10.0);
        assert_eq!(segs.len(), 1, "{segs:?}");
        let s = segs[0];
        assert!(
            (s.p1[0] - 40.0).abs() < 0.6 && (s.p2[0] - 40.0).abs() < 0.6,
            "{s:?}"
        );
        assert!(s.length() > 70.0, "{s:?}");
    }

    #[test]
    fn pure_noise_gives_few_false_detections() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut img = blank(200, 200, 0.0);
        for v in img.data.iter_mut() {
            *v = rng.random_range(0.0..255.0);
        }
        // ε = 1 false alarm expected per image on average under the a-contrario model.
        assert!(detect(&img, 0.0).len() <= 3);
    }
}
