//! The MAP solver of [`Method::Map`](super::Method::Map) (and of the Hoiem baseline, the same
//! problem under Hoiem's approximate model without the outlier mixture): the negative log
//! posterior of the box tops ([`Problem`]), its coarse grid search and Nelder–Mead refinement
//! over the free angles ([`solve_map`]), the camera height profiled out by golden-section search,
//! and the Laplace approximation of the uncertainties ([`laplace_sigmas`]). The broad priors of
//! what is unknown are here too.
//!
//! # Conventions
//! As in [`super`]: rows `v_t`, `v_b` are roll-rectified pixel rows (y down), angles in radians,
//! focal in pixels, heights in metres. The search runs in `(pitch, ln f)`, the height in `ln h`;
//! "NLL" is a negative log density, in nats.

use crate::camera;

use super::knowledge::{knowledge_value, EstimateOptions, HeightPrior, Knowledge, Source};

/// Camera height prior when unknown: log-normal with this median (metres): photos are most often
/// taken at a standing person's eye level.
pub const CAMERA_HEIGHT_PRIOR_MEDIAN_M: f64 = 1.6;
/// …and this standard deviation of `ln h` (broad: 0.4–6.5 m within ±2σ).
pub const CAMERA_HEIGHT_PRIOR_LOG_SIGMA: f64 = 0.7;
/// Pitch prior when the horizon is unknown: mean 0, this std (radians): photos in the wild are
/// mostly taken near level; 20° keeps steep views possible.
pub const PITCH_PRIOR_SIGMA_RAD: f64 = 20.0 * std::f64::consts::PI / 180.0;
/// Vertical FOV prior when the focal is unknown: mean (radians) — a typical phone/compact camera
/// main lens (26–28 mm equivalent is ≈ 46–49° vfov in 4:3 landscape).
pub const VFOV_PRIOR_MEAN_RAD: f64 = 50.0 * std::f64::consts::PI / 180.0;
/// …and its std (radians).
pub const VFOV_PRIOR_SIGMA_RAD: f64 = 15.0 * std::f64::consts::PI / 180.0;
/// Search range of the pitch when unknown (radians, ±).
const PITCH_SEARCH_RAD: f64 = 50.0 * std::f64::consts::PI / 180.0;
/// Search range of the vertical FOV when unknown (radians).
const VFOV_SEARCH_RAD: (f64, f64) = (
    10.0 * std::f64::consts::PI / 180.0,
    120.0 * std::f64::consts::PI / 180.0,
);
/// Search range of the camera height (metres).
pub(super) const HEIGHT_SEARCH_M: (f64, f64) = (0.05, 200.0);
/// Negative log density charged, without an outlier model, to a box that cannot stand on the
/// ground for the hypothesised angles (a large penalty, ≈ a 10σ miss).
const INVALID_NLL: f64 = 50.0;
/// Half-width (in ln h) of the bracket searched around the best candidate camera height.
const HEIGHT_BRACKET_LN: f64 = 0.35;
/// Tolerance of the camera-height search in ln h (0.02 %).
const HEIGHT_TOL_LN: f64 = 2e-4;
/// Coarse search grid: pitch steps over ±PITCH_SEARCH_RAD and vfov steps over VFOV_SEARCH_RAD.
const PITCH_GRID: usize = 20;
const VFOV_GRID: usize = 6;
/// Candidates of the coarse grid refined with the full profile.
const GRID_KEEP: usize = 3;

/// One object prepared for estimation: rectified rows and its prior.
#[derive(Debug, Clone, Copy)]
pub(super) struct Ref {
    pub(super) index: usize,
    pub(super) v_t: f64,
    pub(super) v_b: f64,
    pub(super) prior: HeightPrior,
    /// Upper end of the outliers' implied heights (metres) and its log.
    pub(super) span_m: f64,
    pub(super) ln_span_m: f64,
    /// ln of the box height and of OUTLIER_SPAN box heights (pixels).
    pub(super) ln_box_px: f64,
    pub(super) ln_span_px: f64,
    /// Box-edge noise (σ of the top and of the bottom edge, pixels), each added in quadrature to
    /// the relative term (`EstimateOptions::noise_frac` of the box height): the object's
    /// `box_noise_px`, else 0.
    pub(super) noise_top_px: f64,
    pub(super) noise_bottom_px: f64,
}

/// Per-object terms that depend only on the camera angles (θ, f), not on its height.
#[derive(Debug, Clone, Copy)]
pub(super) struct AngleTerms {
    /// `h_obj / h_cam` implied by the box (0 when the box is invalid for these angles).
    pub(super) g: f64,
    /// Std of `g` from the detector noise.
    pub(super) sigma_g: f64,
    /// `ln |∂g/∂v_t|`: Jacobian from the implied height to the observed box top.
    pub(super) log_jac: f64,
    pub(super) valid: bool,
}

/// ln(2π).
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// `ln(exp(a) + exp(b))`.
fn log_add(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + ((a - m).exp() + (b - m).exp()).ln()
}

/// One estimation problem: the prepared objects, what is known of the camera, and the model
/// (full perspective or Hoiem's approximation, with or without the outlier mixture).
pub(super) struct Problem<'a> {
    pub(super) refs: &'a [Ref],
    pub(super) cy: f64,
    pub(super) image_height: f64,
    pub(super) opts: EstimateOptions,
    /// Use Hoiem's approximate model instead of the full perspective one.
    pub(super) approximate: bool,
    /// Use the outlier mixture.
    pub(super) robust: bool,
    pub(super) pitch: Knowledge,
    pub(super) focal: Knowledge,
    pub(super) height: Knowledge,
    pub(super) ln_eps: f64,
    pub(super) ln_one_minus_eps: f64,
    pub(super) horizon_row: Option<f64>,
}

impl Problem<'_> {
    /// The pitch to use for a hypothesis: the hypothesis itself, or the one a known horizon row
    /// implies at this focal.
    fn effective_pitch(&self, pitch: f64, focal: f64) -> f64 {
        match self.horizon_row {
            Some(v0) => camera::pitch_from_horizon_row(v0, focal, self.cy),
            None => pitch,
        }
    }

    pub(super) fn angle_terms(&self, pitch: f64, focal: f64, out: &mut Vec<AngleTerms>) {
        out.clear();
        let noise = self.opts.noise_frac;
        for r in self.refs {
            let rel = noise * (r.v_b - r.v_t);
            let (s_t, s_b) = (rel.hypot(r.noise_top_px), rel.hypot(r.noise_bottom_px));
            let t = if self.approximate {
                let v0 = camera::horizon_row_from_pitch(pitch, focal, self.cy);
                let d = r.v_b - v0;
                if d <= 1e-6 {
                    AngleTerms::invalid()
                } else {
                    let g = (r.v_b - r.v_t) / d;
                    let dg_dt = -1.0 / d;
                    let dg_db = (r.v_t - v0) / (d * d);
                    AngleTerms {
                        g,
                        sigma_g: (s_t * dg_dt).hypot(s_b * dg_db),
                        log_jac: dg_dt.abs().ln(),
                        valid: true,
                    }
                }
            } else {
                let at = pitch + ((r.v_t - self.cy) / focal).atan();
                let ab = pitch + ((r.v_b - self.cy) / focal).atan();
                if ab <= 1e-6
                    || ab >= std::f64::consts::FRAC_PI_2
                    || at <= -std::f64::consts::FRAC_PI_2
                {
                    AngleTerms::invalid()
                } else {
                    let (tt, tb) = (at.tan(), ab.tan());
                    let g = 1.0 - tt / tb;
                    let dat_dv = focal / (focal * focal + (r.v_t - self.cy).powi(2));
                    let dab_dv = focal / (focal * focal + (r.v_b - self.cy).powi(2));
                    let dg_dt = -(1.0 + tt * tt) / tb * dat_dv;
                    let dg_db = tt * (1.0 + tb * tb) / (tb * tb) * dab_dv;
                    AngleTerms {
                        g,
                        sigma_g: (s_t * dg_dt).hypot(s_b * dg_db),
                        log_jac: dg_dt.abs().ln(),
                        valid: g > 0.0,
                    }
                }
            };
            out.push(t);
        }
    }

    /// Negative log density of the box top of one object (pixels), and its inlier posterior.
    pub(super) fn object_nll(&self, r: &Ref, t: &AngleTerms, h: f64, ln_h: f64) -> (f64, f64) {
        if !t.valid {
            // The box cannot stand on the ground for these angles: only the outlier model explains
            // it, with a density in pixels uniform over OUTLIER_SPAN box heights (the pixel
            // counterpart of the uniform implied height below); a large penalty without one.
            let nll = if self.robust {
                -self.ln_eps + r.ln_span_px
            } else {
                INVALID_NLL + r.ln_box_px
            };
            return (nll, 0.0);
        }
        let implied = h * t.g;
        let x = implied - r.prior.mean;
        let var = r.prior.sigma * r.prior.sigma + (h * t.sigma_g).powi(2);
        let log_in = self.ln_one_minus_eps - 0.5 * (x * x / var + var.ln() + LN_2PI);
        let (nll_h, w) = if self.robust && implied <= r.span_m {
            let log_out = self.ln_eps - r.ln_span_m;
            let l = log_add(log_in, log_out);
            (-l, (log_in - l).exp())
        } else {
            (-log_in, 1.0)
        };
        // Density of the observed top row: the height density times |∂(h·g)/∂v_t| = h·|∂g/∂v_t|.
        (nll_h - ln_h - t.log_jac, w)
    }

    fn height_prior_nll(&self, h: f64) -> f64 {
        match self.height {
            Knowledge::Prior { mean, sigma, .. } => 0.5 * ((h - mean) / sigma).powi(2),
            _ => {
                // The prior is Gaussian in ln h, the variable the height is searched in, so its
                // peak is the stated median. (Taken as a density in h it would carry a further
                // `+ ln h`, which moves its mode to 1.6·e^(−0.7²) ≈ 0.98 m: with one or two
                // objects, whose boxes fix only h·g(θ), that pulled street cameras ~0.3 m low.)
                let z =
                    (h.ln() - CAMERA_HEIGHT_PRIOR_MEDIAN_M.ln()) / CAMERA_HEIGHT_PRIOR_LOG_SIGMA;
                0.5 * z * z
            }
        }
    }

    fn angle_prior_nll(&self, pitch: f64, focal: f64) -> f64 {
        let mut nll = 0.0;
        match self.pitch {
            Knowledge::Prior { mean, sigma, .. } => nll += 0.5 * ((pitch - mean) / sigma).powi(2),
            Knowledge::Unknown => nll += 0.5 * (pitch / PITCH_PRIOR_SIGMA_RAD).powi(2),
            Knowledge::Fixed { .. } => {}
        }
        match self.focal {
            Knowledge::Prior { mean, sigma, .. } => nll += 0.5 * ((focal - mean) / sigma).powi(2),
            Knowledge::Unknown => {
                let vfov = 2.0 * (0.5 * self.image_height / focal).atan();
                nll += 0.5 * ((vfov - VFOV_PRIOR_MEAN_RAD) / VFOV_PRIOR_SIGMA_RAD).powi(2);
            }
            Knowledge::Fixed { .. } => {}
        }
        nll
    }

    fn nll(&self, terms: &[AngleTerms], h: f64) -> f64 {
        if !(h.is_finite() && h > 0.0) {
            return f64::INFINITY;
        }
        let ln_h = h.ln();
        let data: f64 = self
            .refs
            .iter()
            .zip(terms)
            .map(|(r, t)| self.object_nll(r, t, h, ln_h).0)
            .sum();
        let prior = match self.height {
            Knowledge::Fixed { .. } => 0.0,
            _ => self.height_prior_nll(h),
        };
        data + prior
    }

    /// The camera heights the objects imply one by one, sorted.
    fn implied_heights(&self, terms: &[AngleTerms]) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .refs
            .iter()
            .zip(terms)
            .filter(|(_, t)| t.valid && t.g > 0.0)
            .map(|(r, t)| (r.prior.mean / t.g).clamp(HEIGHT_SEARCH_M.0, HEIGHT_SEARCH_M.1))
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// Best camera height for fixed angles: (h, nll).
    fn best_height(&self, terms: &[AngleTerms]) -> (f64, f64) {
        if let Knowledge::Fixed { value, .. } = self.height {
            return (value, self.nll(terms, value));
        }
        // Candidates: the quartiles of the objects' implied camera heights (robust to a minority
        // of outliers), and the prior's centre.
        let implied = self.implied_heights(terms);
        let mut candidates = vec![match self.height {
            Knowledge::Prior { mean, .. } if mean > 0.0 => mean,
            _ => CAMERA_HEIGHT_PRIOR_MEDIAN_M,
        }];
        if !implied.is_empty() {
            let n = implied.len();
            candidates.extend([implied[n / 4], implied[n / 2], implied[(3 * n) / 4]]);
        }
        let mut best = (f64::NAN, f64::INFINITY);
        for h in candidates {
            let v = self.nll(terms, h);
            if v < best.1 {
                best = (h, v);
            }
        }
        let (lo, hi) = (
            best.0.ln() - HEIGHT_BRACKET_LN,
            best.0.ln() + HEIGHT_BRACKET_LN,
        );
        let (x, v) = golden(|x| self.nll(terms, x.exp()), lo, hi, HEIGHT_TOL_LN);
        if v < best.1 {
            (x.exp(), v)
        } else {
            best
        }
    }

    /// A cheap approximation of [`Problem::profile`] for the coarse search: the NLL at the median
    /// implied camera height.
    fn quick_profile(&self, pitch: f64, focal: f64, buf: &mut Vec<AngleTerms>) -> f64 {
        let pitch = self.effective_pitch(pitch, focal);
        self.angle_terms(pitch, focal, buf);
        let h = match self.height {
            Knowledge::Fixed { value, .. } => value,
            _ => {
                let implied = self.implied_heights(buf);
                if implied.is_empty() {
                    CAMERA_HEIGHT_PRIOR_MEDIAN_M
                } else {
                    implied[implied.len() / 2]
                }
            }
        };
        self.nll(buf, h) + self.angle_prior_nll(pitch, focal)
    }

    /// Total negative log posterior, profiled over the camera height.
    fn profile(&self, pitch: f64, focal: f64, buf: &mut Vec<AngleTerms>) -> (f64, f64) {
        let pitch = self.effective_pitch(pitch, focal);
        self.angle_terms(pitch, focal, buf);
        let (h, v) = self.best_height(buf);
        (h, v + self.angle_prior_nll(pitch, focal))
    }

    pub(super) fn full(&self, pitch: f64, focal: f64, h: f64, buf: &mut Vec<AngleTerms>) -> f64 {
        let pitch = self.effective_pitch(pitch, focal);
        self.angle_terms(pitch, focal, buf);
        self.nll(buf, h) + self.angle_prior_nll(pitch, focal)
    }
}

impl AngleTerms {
    fn invalid() -> Self {
        AngleTerms {
            g: 0.0,
            sigma_g: 0.0,
            log_jac: 0.0,
            valid: false,
        }
    }
}

/// Golden-section minimisation of `f` on `[lo, hi]`: (argmin, min).
pub(super) fn golden(
    mut f: impl FnMut(f64) -> f64,
    mut lo: f64,
    mut hi: f64,
    tol: f64,
) -> (f64, f64) {
    const R: f64 = 0.618_033_988_749_894_8; // (√5 − 1)/2
    let mut c = hi - R * (hi - lo);
    let mut d = lo + R * (hi - lo);
    let (mut fc, mut fd) = (f(c), f(d));
    while (hi - lo).abs() > tol {
        if fc < fd {
            hi = d;
            d = c;
            fd = fc;
            c = hi - R * (hi - lo);
            fc = f(c);
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + R * (hi - lo);
            fd = f(d);
        }
    }
    if fc < fd {
        (c, fc)
    } else {
        (d, fd)
    }
}

/// Whether the MAP search moves the focal: when it is unknown or only the broad prior's, not when
/// it was measured (vanishing points, EXIF) or given. The boxes of objects standing on the ground
/// inform the focal only through second-order terms of the pitch (to first order the implied
/// height ratio `(v_b − v_t)/(v_b − v_h)` does not depend on it), so letting them move a measured
/// focal moved it along the direction the data barely constrain, wherever the other terms pulled
/// the camera height: on the demo's camera, 7.07 m up (PETS 2009's calibration of that view), the
/// eye-level prior shortened the lines' focal by 7–16 % over three frames and set the camera
/// 0.7–2.4 m low (docs/real-photos.md, **Real photos**). Its uncertainty still counts in the reported sigmas
/// ([`solve_map`]'s Laplace approximation keeps it free).
fn focal_searched(focal: Knowledge) -> bool {
    match focal {
        Knowledge::Fixed { .. } => false,
        Knowledge::Prior { source, .. } => !matches!(
            source,
            Source::VanishingPoints | Source::Exif | Source::User
        ),
        Knowledge::Unknown => true,
    }
}

/// A solved camera: angles, focal, height and their sigmas (pitch rad, focal px, height m).
pub(super) struct Solution {
    pub(super) pitch: f64,
    pub(super) focal: f64,
    pub(super) height: f64,
    pub(super) sigmas: (f64, f64, f64),
}

/// MAP (or the Hoiem baseline, via `problem.approximate`/`robust`): returns
/// (pitch, focal, h_cam, (σ_pitch, σ_focal, σ_h)).
pub(super) fn solve_map(problem: &Problem, image_height: f64) -> Solution {
    let mut buf = Vec::new();
    let focal_of_vfov = |v: f64| 0.5 * image_height / (0.5 * v).tan();
    let pitch_free =
        problem.horizon_row.is_none() && !matches!(problem.pitch, Knowledge::Fixed { .. });
    let focal_free = focal_searched(problem.focal);
    let pitch0 = knowledge_value(problem.pitch).unwrap_or(0.0);
    let focal0 =
        knowledge_value(problem.focal).unwrap_or_else(|| focal_of_vfov(VFOV_PRIOR_MEAN_RAD));

    // Search in (pitch, ln focal).
    let mut best = (pitch0, focal0.ln());
    let mut best_v = problem.profile(best.0, focal0, &mut buf).1;
    if pitch_free || focal_free {
        let pitches: Vec<f64> = if pitch_free {
            (0..=PITCH_GRID)
                .map(|i| -PITCH_SEARCH_RAD + 2.0 * PITCH_SEARCH_RAD * i as f64 / PITCH_GRID as f64)
                .chain(std::iter::once(pitch0))
                .collect()
        } else {
            vec![pitch0]
        };
        let focals: Vec<f64> = if focal_free {
            (0..=VFOV_GRID)
                .map(|i| {
                    let v = VFOV_SEARCH_RAD.0
                        + (VFOV_SEARCH_RAD.1 - VFOV_SEARCH_RAD.0) * i as f64 / VFOV_GRID as f64;
                    focal_of_vfov(v).ln()
                })
                .chain(std::iter::once(focal0.ln()))
                .collect()
        } else {
            vec![focal0.ln()]
        };
        let mut grid = Vec::with_capacity(pitches.len() * focals.len());
        for &p in &pitches {
            for &lf in &focals {
                grid.push((problem.quick_profile(p, lf.exp(), &mut buf), p, lf));
            }
        }
        grid.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, p, lf) in grid.iter().take(GRID_KEEP) {
            let v = problem.profile(p, lf.exp(), &mut buf).1;
            if v < best_v {
                best_v = v;
                best = (p, lf);
            }
        }
        // Local refinement: Nelder–Mead over the free coordinates.
        let steps = (0.04, 0.1);
        let (p, lf) = nelder_mead_2d(
            |p, lf| {
                if !(lf.is_finite()) || p.abs() > PITCH_SEARCH_RAD * 1.3 {
                    return f64::INFINITY;
                }
                problem.profile(p, lf.exp(), &mut Vec::new()).1
            },
            best,
            (
                if pitch_free { steps.0 } else { 0.0 },
                if focal_free { steps.1 } else { 0.0 },
            ),
        );
        best = (p, lf);
    }
    let focal = best.1.exp();
    let pitch = problem.effective_pitch(best.0, focal);
    let (h, _) = problem.profile(pitch, focal, &mut buf);

    // Laplace approximation over the free coordinates (pitch, ln f, ln h); a measured focal,
    // held in the search, is still uncertain by its prior.
    let free = [
        pitch_free,
        !matches!(problem.focal, Knowledge::Fixed { .. }),
        !matches!(problem.height, Knowledge::Fixed { .. }),
    ];
    let x0 = [pitch, focal.ln(), h.ln()];
    let f = |x: [f64; 3]| problem.full(x[0], x[1].exp(), x[2].exp(), &mut Vec::new());
    let steps = [2e-3, 4e-3, 4e-3];
    let sig = laplace_sigmas(f, x0, steps, free);
    Solution {
        pitch,
        focal,
        height: h,
        sigmas: (sig[0], sig[1] * focal, sig[2] * h),
    }
}

/// Sigmas (sqrt of the diagonal of the inverse Hessian) over the free coordinates; 0 for fixed ones.
fn laplace_sigmas(
    f: impl Fn([f64; 3]) -> f64,
    x0: [f64; 3],
    steps: [f64; 3],
    free: [bool; 3],
) -> [f64; 3] {
    let idx: Vec<usize> = (0..3).filter(|&i| free[i]).collect();
    let n = idx.len();
    let mut out = [0.0; 3];
    if n == 0 {
        return out;
    }
    let f0 = f(x0);
    let mut hess = [[0.0; 3]; 3];
    for a in 0..n {
        for b in a..n {
            let (i, j) = (idx[a], idx[b]);
            let v = if i == j {
                let mut xp = x0;
                xp[i] += steps[i];
                let mut xm = x0;
                xm[i] -= steps[i];
                (f(xp) - 2.0 * f0 + f(xm)) / (steps[i] * steps[i])
            } else {
                let g = |si: f64, sj: f64| {
                    let mut x = x0;
                    x[i] += si * steps[i];
                    x[j] += sj * steps[j];
                    f(x)
                };
                (g(1.0, 1.0) - g(1.0, -1.0) - g(-1.0, 1.0) + g(-1.0, -1.0))
                    / (4.0 * steps[i] * steps[j])
            };
            hess[a][b] = v;
            hess[b][a] = v;
        }
    }
    let inv = invert_small(&hess, n);
    for a in 0..n {
        let v = inv.map(|m| m[a][a]).unwrap_or(f64::NAN);
        out[idx[a]] = if v.is_finite() && v > 0.0 {
            v.sqrt()
        } else {
            f64::INFINITY
        };
    }
    out
}

/// Inverse of the leading `n×n` block (n ≤ 3) by Gauss–Jordan; `None` when singular.
fn invert_small(m: &[[f64; 3]; 3], n: usize) -> Option<[[f64; 3]; 3]> {
    let mut a = *m;
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate().take(n) {
        row[i] = 1.0;
    }
    for c in 0..n {
        let p = (c..n).max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        inv.swap(c, p);
        let d = a[c][c];
        for k in 0..n {
            a[c][k] /= d;
            inv[c][k] /= d;
        }
        for r in 0..n {
            if r != c {
                let m = a[r][c];
                for k in 0..n {
                    a[r][k] -= m * a[c][k];
                    inv[r][k] -= m * inv[c][k];
                }
            }
        }
    }
    Some(inv)
}

/// Nelder–Mead in 2-D; a zero step freezes that coordinate.
fn nelder_mead_2d(
    mut f: impl FnMut(f64, f64) -> f64,
    x0: (f64, f64),
    step: (f64, f64),
) -> (f64, f64) {
    // A change of 1e-3 in the negative log posterior is far below its curvature scale (≈ 0.5 per
    // σ²), so stopping there loses no accuracy.
    const ITERS: usize = 40;
    const TOL: f64 = 1e-3;
    if step.0 == 0.0 && step.1 == 0.0 {
        return x0;
    }
    if step.0 == 0.0 || step.1 == 0.0 {
        // One free coordinate: golden section around the start.
        let (i, s) = if step.0 != 0.0 {
            (0, step.0)
        } else {
            (1, step.1)
        };
        let c = if i == 0 { x0.0 } else { x0.1 };
        let (x, _) = golden(
            |x| if i == 0 { f(x, x0.1) } else { f(x0.0, x) },
            c - 2.0 * s,
            c + 2.0 * s,
            1e-4,
        );
        return if i == 0 { (x, x0.1) } else { (x0.0, x) };
    }
    let mut pts = [(x0.0, x0.1), (x0.0 + step.0, x0.1), (x0.0, x0.1 + step.1)];
    let mut vals = pts.map(|p| f(p.0, p.1));
    for _ in 0..ITERS {
        let mut order = [0, 1, 2];
        order.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        pts = order.map(|i| pts[i]);
        vals = order.map(|i| vals[i]);
        if (vals[2] - vals[0]).abs() < TOL {
            break;
        }
        let c = ((pts[0].0 + pts[1].0) / 2.0, (pts[0].1 + pts[1].1) / 2.0);
        let at = |t: f64| (c.0 + t * (pts[2].0 - c.0), c.1 + t * (pts[2].1 - c.1));
        let r = at(-1.0);
        let fr = f(r.0, r.1);
        if fr < vals[0] {
            let e = at(-2.0);
            let fe = f(e.0, e.1);
            if fe < fr {
                pts[2] = e;
                vals[2] = fe;
            } else {
                pts[2] = r;
                vals[2] = fr;
            }
        } else if fr < vals[1] {
            pts[2] = r;
            vals[2] = fr;
        } else {
            let k = if fr < vals[2] { at(-0.5) } else { at(0.5) };
            let fk = f(k.0, k.1);
            if fk < vals[2].min(fr) {
                pts[2] = k;
                vals[2] = fk;
            } else {
                for i in 1..3 {
                    pts[i] = ((pts[0].0 + pts[i].0) / 2.0, (pts[0].1 + pts[i].1) / 2.0);
                    vals[i] = f(pts[i].0, pts[i].1);
                }
            }
        }
    }
    let i = (0..3)
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    pts[i]
}
