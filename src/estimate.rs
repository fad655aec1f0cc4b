//! The metric estimator: camera height (and, where unknown, horizon and focal) from the boxes of
//! people and cars, after *Single View Metrology in the Wild* (Zhu et al., ECCV 2020).
//!
//! # Conventions
//! As in [`crate::camera`]: pixels x right, y down; pitch positive looking down; roll positive when
//! the horizon's right end is higher; metres; radians. Boxes are rectified for roll by rotating their
//! top-centre and bottom-centre points about the principal point.
//!
//! # The model ([`Method::Map`])
//! For a camera `(θ, f, h_cam)` each box with rows `(v_t, v_b)` implies an object height
//! `h_cam · g`, `g = 1 − tan α_t / tan α_b` (the full perspective form of the paper's Eq. 2–3).
//! Its detected rows carry Gaussian noise of [`DETECTOR_NOISE_FRAC`] of the box height; the object's
//! true height follows its class prior (person 1.70 ± 0.09 m, car 1.59 ± 0.21 m). An object is an
//! inlier with probability `1 − ε` ([`OUTLIER_PRIOR`]) or an outlier (sitting, a child, standing on a
//! step, a false detection) whose implied height is uniform over `[0, OUTLIER_SPAN · μ]`. The
//! estimator maximises the posterior of the data (the box tops, with the Jacobian of the change of
//! variables, so that hypotheses of different focal/pitch are comparable) over the free camera
//! parameters, with broad priors on what is unknown. Uncertainties come from the Laplace
//! approximation (the Hessian of the negative log posterior at the optimum).
//!
//! The learned alternative, ScaleNet's camera-height cascade ([`Method::Learned`] = SN-L3,
//! [`Method::LearnedL1`] = SN-L1), is in [`learned`], trained on the scenes of [`synth`].
//!
//! Baselines for comparison: [`Method::FixedHeight`] (every object at its canonical height, Hoiem's
//! approximate model, least squares on the box tops — the paper's PGM-fixedH) and
//! [`Method::Hoiem`] (Hoiem's approximate model, maximum likelihood camera height under the Gaussian
//! height prior, no outlier model).

pub mod learned;
pub mod synth;

use glam::DVec2;
use serde::Serialize;
use thiserror::Error;

use crate::camera::{self, Camera, CameraError};
use crate::objects::{Object, ObjectClass};

/// Person height prior, metres (mean, std) — the paper's value, from Hoiem et al. (IJCV 2008).
pub const PERSON_HEIGHT_PRIOR: HeightPrior = HeightPrior {
    mean: 1.70,
    sigma: 0.09,
};
/// Car height prior, metres (mean, std) — the paper's value, from Hoiem et al. (IJCV 2008).
pub const CAR_HEIGHT_PRIOR: HeightPrior = HeightPrior {
    mean: 1.59,
    sigma: 0.21,
};
/// Detector noise on a box edge as a fraction of the box height ("a few per cent" for a good
/// detector such as Mask R-CNN on unoccluded objects; our assumption, matched by the benchmark).
pub const DETECTOR_NOISE_FRAC: f64 = 0.02;
/// Prior probability that an object is not a standing adult/car on the ground (sitting people,
/// children, people on steps, false detections): street photos typically have 10–20 % such objects.
pub const OUTLIER_PRIOR: f64 = 0.15;
/// Outliers' implied height is uniform over `[0, OUTLIER_SPAN · prior mean]`.
pub const OUTLIER_SPAN: f64 = 3.0;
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
/// Upright ratios (visible height over standing height, from keypoints) at or above this count as
/// standing: the keypoint estimate scatters by ~5–10 % on upright people.
pub const UPRIGHT_STANDING_RATIO: f64 = 0.85;
/// Search range of the pitch when unknown (radians, ±).
const PITCH_SEARCH_RAD: f64 = 50.0 * std::f64::consts::PI / 180.0;
/// Search range of the vertical FOV when unknown (radians).
const VFOV_SEARCH_RAD: (f64, f64) = (
    10.0 * std::f64::consts::PI / 180.0,
    120.0 * std::f64::consts::PI / 180.0,
);
/// Search range of the camera height (metres).
const HEIGHT_SEARCH_M: (f64, f64) = (0.05, 200.0);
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
/// An object counts as an inlier when its posterior inlier probability exceeds this.
const INLIER_THRESHOLD: f64 = 0.5;
/// A quantity is said to be decided by the objects when they shrink its prior std by this factor.
const OBJECTS_DECIDE_FACTOR: f64 = 0.7;

/// Errors of the estimator.
#[derive(Debug, Error)]
pub enum EstimateError {
    #[error(
        "no usable scale reference: {0}; pass --camera-height, or objects standing on the ground"
    )]
    NoReference(String),
    #[error("invalid input: {0}")]
    Invalid(String),
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// The learned estimator could not run (its weights or libtorch).
    #[error(transparent)]
    Learned(#[from] learned::LearnedError),
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, EstimateError>;

/// A Gaussian height prior of a class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HeightPrior {
    pub mean: f64,
    pub sigma: f64,
}

/// Height priors per class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Priors {
    pub person: HeightPrior,
    pub car: HeightPrior,
}

impl Default for Priors {
    fn default() -> Self {
        Self {
            person: PERSON_HEIGHT_PRIOR,
            car: CAR_HEIGHT_PRIOR,
        }
    }
}

impl Priors {
    /// The prior of a class.
    pub fn of(&self, class: ObjectClass) -> HeightPrior {
        match class {
            ObjectClass::Person => self.person,
            ObjectClass::Car => self.car,
        }
    }
}

/// Where a value came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    User,
    Objects,
    Prior,
    VanishingPoints,
    Exif,
}

impl Source {
    /// The JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Source::User => "user",
            Source::Objects => "objects",
            Source::Prior => "prior",
            Source::VanishingPoints => "vanishing-points",
            Source::Exif => "exif",
        }
    }
}

/// What is known of one camera quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Knowledge {
    /// Known exactly.
    Fixed { value: f64, source: Source },
    /// A Gaussian prior (e.g. from vanishing points or EXIF).
    Prior {
        mean: f64,
        sigma: f64,
        source: Source,
    },
    /// Nothing known: the estimator's broad default prior applies.
    Unknown,
}

/// What is known of the camera. Angles in radians, focal in pixels, height in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraKnowledge {
    pub pitch: Knowledge,
    /// Roll is not estimated from objects: the mean of a prior is used as a fixed value.
    pub roll: Knowledge,
    pub focal_px: Knowledge,
    pub height_m: Knowledge,
    pub principal_point: Option<DVec2>,
    /// A known horizon row (roll-rectified frame, pixels) and its source. It overrides `pitch`:
    /// the pitch then follows the focal, `θ = atan((cy − v0)/f)`.
    pub horizon_row: Option<(f64, Source)>,
}

impl Default for CameraKnowledge {
    fn default() -> Self {
        Self {
            pitch: Knowledge::Unknown,
            roll: Knowledge::Unknown,
            focal_px: Knowledge::Unknown,
            height_m: Knowledge::Unknown,
            principal_point: None,
            horizon_row: None,
        }
    }
}

/// Estimation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Robust MAP under the full perspective model (default).
    #[default]
    Map,
    /// Baseline: canonical heights, Hoiem's approximate model (paper's PGM-fixedH).
    FixedHeight,
    /// Baseline: Hoiem's approximate model, ML camera height under the Gaussian prior.
    Hoiem,
    /// ScaleNet's learned cascade with two refinement layers (SN-L3), [`learned`].
    Learned,
    /// ScaleNet's learned camera-height bins without refinement (SN-L1), [`learned`].
    LearnedL1,
    /// [`Method::Map`] when the horizon is given (a horizon row or a fixed pitch), otherwise
    /// [`Method::Learned`]: each where `examples/bench_estimate.rs` measured it best (README). The
    /// estimate reports the method that ran.
    Auto,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "map" => Ok(Method::Map),
            "fixed-height" => Ok(Method::FixedHeight),
            "hoiem" => Ok(Method::Hoiem),
            "learned" => Ok(Method::Learned),
            "learned-l1" => Ok(Method::LearnedL1),
            "auto" => Ok(Method::Auto),
            o => Err(format!(
                "unknown method {o:?} (map, fixed-height, hoiem, learned, learned-l1, auto)"
            )),
        }
    }
}

impl Method {
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Map => "map",
            Method::FixedHeight => "fixed-height",
            Method::Hoiem => "hoiem",
            Method::Learned => "learned",
            Method::LearnedL1 => "learned-l1",
            Method::Auto => "auto",
        }
    }
}

/// Estimator options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateOptions {
    pub method: Method,
    pub priors: Priors,
    pub noise_frac: f64,
    pub outlier_prior: f64,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        Self {
            method: Method::Map,
            priors: Priors::default(),
            noise_frac: DETECTOR_NOISE_FRAC,
            outlier_prior: OUTLIER_PRIOR,
        }
    }
}

/// Per-object result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectEstimate {
    /// Index into the input objects.
    pub index: usize,
    /// Whether the object took part in the estimate (usable and on the ground side of the horizon).
    pub used: bool,
    /// Estimated height (metres).
    pub height_m: f64,
    pub height_sigma_m: f64,
    /// Posterior probability that the object is a standing reference of its class.
    pub inlier_prob: f64,
    pub inlier: bool,
    /// Ground distance (metres) along the camera's forward direction.
    pub distance_m: f64,
    /// Image row of the box top reprojected from the estimated camera and object height.
    pub reprojected_top_px: f64,
    /// `reprojected_top_px − detected top` (pixels).
    pub residual_px: f64,
}

/// The estimated camera with uncertainties and sources.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraEstimate {
    pub camera: Camera,
    pub pitch_sigma: f64,
    pub focal_sigma_px: f64,
    pub height_sigma_m: f64,
    pub horizon_source: Source,
    pub focal_source: Source,
    pub height_source: Source,
}

/// The estimator's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub camera: CameraEstimate,
    pub objects: Vec<ObjectEstimate>,
    pub method: Method,
}

/// One object prepared for estimation: rectified rows and its prior.
#[derive(Debug, Clone, Copy)]
struct Ref {
    index: usize,
    v_t: f64,
    v_b: f64,
    prior: HeightPrior,
    /// Upper end of the outliers' implied heights (metres) and its log.
    span_m: f64,
    ln_span_m: f64,
    /// ln of the box height and of OUTLIER_SPAN box heights (pixels).
    ln_box_px: f64,
    ln_span_px: f64,
}

/// Per-object terms that depend only on the camera angles (θ, f), not on its height.
#[derive(Debug, Clone, Copy)]
struct AngleTerms {
    /// `h_obj / h_cam` implied by the box (0 when the box is invalid for these angles).
    g: f64,
    /// Std of `g` from the detector noise.
    sigma_g: f64,
    /// `ln |∂g/∂v_t|`: Jacobian from the implied height to the observed box top.
    log_jac: f64,
    valid: bool,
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

struct Problem<'a> {
    refs: &'a [Ref],
    cy: f64,
    image_height: f64,
    opts: EstimateOptions,
    /// Use Hoiem's approximate model instead of the full perspective one.
    approximate: bool,
    /// Use the outlier mixture.
    robust: bool,
    pitch: Knowledge,
    focal: Knowledge,
    height: Knowledge,
    ln_eps: f64,
    ln_one_minus_eps: f64,
    horizon_row: Option<f64>,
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

    fn angle_terms(&self, pitch: f64, focal: f64, out: &mut Vec<AngleTerms>) {
        out.clear();
        let noise = self.opts.noise_frac;
        for r in self.refs {
            let s = noise * (r.v_b - r.v_t);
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
                        sigma_g: s * dg_dt.hypot(dg_db),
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
                        sigma_g: s * dg_dt.hypot(dg_db),
                        log_jac: dg_dt.abs().ln(),
                        valid: g > 0.0,
                    }
                }
            };
            out.push(t);
        }
    }

    /// Negative log density of the box top of one object (pixels), and its inlier posterior.
    fn object_nll(&self, r: &Ref, t: &AngleTerms, h: f64, ln_h: f64) -> (f64, f64) {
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
                let z =
                    (h.ln() - CAMERA_HEIGHT_PRIOR_MEDIAN_M.ln()) / CAMERA_HEIGHT_PRIOR_LOG_SIGMA;
                0.5 * z * z + h.ln()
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

    fn full(&self, pitch: f64, focal: f64, h: f64, buf: &mut Vec<AngleTerms>) -> f64 {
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
fn golden(mut f: impl FnMut(f64) -> f64, mut lo: f64, mut hi: f64, tol: f64) -> (f64, f64) {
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

fn knowledge_value(k: Knowledge) -> Option<f64> {
    match k {
        Knowledge::Fixed { value, .. } => Some(value),
        Knowledge::Prior { mean, .. } => Some(mean),
        Knowledge::Unknown => None,
    }
}

fn validate_knowledge(name: &str, k: Knowledge, lo: f64, hi: f64) -> Result<()> {
    let bad = |why: String| Err(EstimateError::Invalid(format!("{name}: {why}")));
    match k {
        Knowledge::Fixed { value, .. } if !(value.is_finite() && value >= lo && value <= hi) => {
            bad(format!("{value} is outside [{lo}, {hi}]"))
        }
        Knowledge::Prior { mean, sigma, .. }
            if !(mean.is_finite()
                && mean >= lo
                && mean <= hi
                && sigma.is_finite()
                && sigma > 0.0) =>
        {
            bad(format!("prior {mean} ± {sigma} is not valid"))
        }
        _ => Ok(()),
    }
}

/// Estimate the camera from objects. `width`/`height` are the image size in pixels.
pub fn estimate(
    width: f64,
    height: f64,
    objects: &[Object],
    known: &CameraKnowledge,
    opts: &EstimateOptions,
) -> Result<Estimate> {
    if opts.method == Method::Auto {
        let horizon_given =
            known.horizon_row.is_some() || matches!(known.pitch, Knowledge::Fixed { .. });
        let method = if horizon_given {
            Method::Map
        } else {
            Method::Learned
        };
        let resolved = EstimateOptions { method, ..*opts };
        return estimate(width, height, objects, known, &resolved);
    }
    let variant = match opts.method {
        Method::Learned => Some(learned::Variant::L3),
        Method::LearnedL1 => Some(learned::Variant::L1),
        _ => None,
    };
    if let Some(v) = variant {
        return learned::with_embedded(|net| {
            learned::estimate_learned(net, v, width, height, objects, known, opts)
        })?;
    }
    if !(width.is_finite() && height.is_finite() && width >= 1.0 && height >= 1.0) {
        return Err(EstimateError::Invalid(format!(
            "image size {width}×{height}"
        )));
    }
    for p in [opts.priors.person, opts.priors.car] {
        if !(p.mean.is_finite() && p.mean > 0.0 && p.sigma.is_finite() && p.sigma > 0.0) {
            return Err(EstimateError::Invalid(format!(
                "height prior {} ± {} must be positive",
                p.mean, p.sigma
            )));
        }
    }
    if !(opts.outlier_prior > 0.0 && opts.outlier_prior < 1.0) {
        return Err(EstimateError::Invalid(format!(
            "outlier prior {} must be in (0, 1)",
            opts.outlier_prior
        )));
    }
    if !(opts.noise_frac.is_finite() && opts.noise_frac > 0.0) {
        return Err(EstimateError::Invalid(format!(
            "detector noise {} must be positive",
            opts.noise_frac
        )));
    }
    let half_pi = std::f64::consts::FRAC_PI_2;
    validate_knowledge("pitch", known.pitch, -half_pi + 1e-3, half_pi - 1e-3)?;
    validate_knowledge("roll", known.roll, -half_pi, half_pi)?;
    validate_knowledge("focal", known.focal_px, 1e-3, 1e7)?;
    validate_knowledge("camera height", known.height_m, 1e-3, 1e4)?;
    let pp = known
        .principal_point
        .unwrap_or(DVec2::new(0.5 * width, 0.5 * height));
    let roll = knowledge_value(known.roll).unwrap_or(0.0);
    // A camera for rectification only (pitch, focal and height do not matter for it).
    let rect = Camera::with_principal_point(width, height, 1.0, pp, 0.0, roll, 1.0)?;

    let mut refs = Vec::new();
    for (index, o) in objects.iter().enumerate() {
        o.validate(width, height)
            .map_err(|why| EstimateError::Invalid(format!("object {index}: {why}")))?;
        if !o.usable {
            continue;
        }
        let base = opts.priors.of(o.class);
        // A visibly bent or sitting pose scales the prior; ratios near 1 are keypoint noise on a
        // standing person and must not bias every height.
        let ratio = o
            .upright_ratio
            .filter(|&r| r < UPRIGHT_STANDING_RATIO)
            .unwrap_or(1.0);
        let top = rect.rectify(DVec2::new(o.centre_x(), o.top()));
        let bot = rect.rectify(DVec2::new(o.centre_x(), o.bottom()));
        if bot.y <= top.y {
            continue;
        }
        let span_m = OUTLIER_SPAN * base.mean * ratio;
        let box_px = bot.y - top.y;
        refs.push(Ref {
            index,
            v_t: top.y,
            v_b: bot.y,
            prior: HeightPrior {
                mean: base.mean * ratio,
                sigma: base.sigma * ratio,
            },
            span_m,
            ln_span_m: span_m.ln(),
            ln_box_px: box_px.ln(),
            ln_span_px: (OUTLIER_SPAN * box_px).ln(),
        });
    }
    if refs.is_empty() && !matches!(known.height_m, Knowledge::Fixed { .. }) {
        return Err(EstimateError::NoReference(if objects.is_empty() {
            "no people or cars were given".into()
        } else {
            "none of the people or cars is usable".into()
        }));
    }

    let problem = Problem {
        refs: &refs,
        cy: pp.y,
        image_height: height,
        opts: *opts,
        approximate: opts.method != Method::Map,
        robust: opts.method == Method::Map,
        pitch: known.pitch,
        focal: known.focal_px,
        height: known.height_m,
        horizon_row: known.horizon_row.map(|(v, _)| v),
        ln_eps: opts.outlier_prior.ln(),
        ln_one_minus_eps: if opts.method == Method::Map {
            (1.0 - opts.outlier_prior).ln()
        } else {
            0.0
        },
    };

    let Solution {
        pitch,
        focal,
        height: h_cam,
        sigmas: cov,
    } = match opts.method {
        Method::FixedHeight => solve_fixed_height(&problem, width, height)?,
        _ => solve_map(&problem, height),
    };
    let camera = Camera::with_principal_point(width, height, focal, pp, pitch, roll, h_cam)?;

    // Per-object posteriors given the camera.
    let mut buf = Vec::new();
    problem.angle_terms(pitch, focal, &mut buf);
    let mut out = Vec::with_capacity(objects.len());
    let mut used = vec![None; objects.len()];
    for (r, t) in refs.iter().zip(&buf) {
        used[r.index] = Some((*r, *t));
    }
    for (index, o) in objects.iter().enumerate() {
        out.push(object_result(
            &problem,
            &camera,
            cov.2,
            index,
            o,
            used[index],
        ));
    }

    let decided = |k: Knowledge, posterior_sigma: f64, default_sigma: f64| match k {
        Knowledge::Fixed { source, .. } => source,
        Knowledge::Prior { sigma, source, .. } => {
            if !refs.is_empty() && posterior_sigma < OBJECTS_DECIDE_FACTOR * sigma {
                Source::Objects
            } else {
                source
            }
        }
        Knowledge::Unknown => {
            if !refs.is_empty() && posterior_sigma < OBJECTS_DECIDE_FACTOR * default_sigma {
                Source::Objects
            } else {
                Source::Prior
            }
        }
    };
    let focal_default_sigma = {
        // Std of the focal implied by the vfov prior, linearised at the estimate.
        let dv_df = height / (focal * focal + 0.25 * height * height);
        VFOV_PRIOR_SIGMA_RAD / dv_df
    };
    let horizon_source = match known.horizon_row {
        Some((_, source)) => source,
        None => decided(known.pitch, cov.0, PITCH_PRIOR_SIGMA_RAD),
    };
    let focal_source = decided(known.focal_px, cov.1, focal_default_sigma);
    let height_source = match known.height_m {
        Knowledge::Fixed { source, .. } => source,
        _ if refs.is_empty() => Source::Prior,
        _ => Source::Objects,
    };
    Ok(Estimate {
        camera: CameraEstimate {
            camera,
            pitch_sigma: cov.0,
            focal_sigma_px: cov.1,
            height_sigma_m: cov.2,
            horizon_source,
            focal_source,
            height_source,
        },
        objects: out,
        method: opts.method,
    })
}

fn object_result(
    problem: &Problem,
    camera: &Camera,
    h_sigma: f64,
    index: usize,
    o: &Object,
    used: Option<(Ref, AngleTerms)>,
) -> ObjectEstimate {
    let h = camera.height_m;
    let rect_top = camera.rectify(DVec2::new(o.centre_x(), o.top()));
    let rect_bot = camera.rectify(DVec2::new(o.centre_x(), o.bottom()));
    let (height_m, sigma, inlier_prob, is_used) = match used {
        Some((r, t)) if t.valid => {
            let (_, w) = problem.object_nll(&r, &t, h, h.ln());
            let meas = h * t.g;
            let meas_var = (h * t.sigma_g).powi(2) + (t.g * h_sigma).powi(2);
            let (hm, var) = match problem.opts.method {
                Method::FixedHeight => (r.prior.mean, 0.0),
                _ if w > INLIER_THRESHOLD => {
                    let pv = r.prior.sigma.powi(2);
                    let var = 1.0 / (1.0 / meas_var + 1.0 / pv);
                    (var * (meas / meas_var + r.prior.mean / pv), var)
                }
                _ => (meas, meas_var),
            };
            (hm, var.sqrt(), w, true)
        }
        _ => {
            // Not a reference: report the height the camera implies, when it can.
            match camera.invert_object(rect_top.y, rect_bot.y) {
                Ok(g) => (g.height_m, f64::NAN, 0.0, false),
                Err(_) => (f64::NAN, f64::NAN, 0.0, false),
            }
        }
    };
    let distance = camera
        .distance_of_bottom_row(rect_bot.y)
        .unwrap_or(f64::NAN);
    let reprojected = if height_m.is_finite() && distance.is_finite() {
        let v_t = if problem.approximate {
            // The baselines' own (approximate) model: v_t = v_b − (v_b − v0)·h_obj/h_cam.
            rect_bot.y - (rect_bot.y - camera.horizon_row()) * height_m / h
        } else {
            camera.row_of_point(distance, height_m).unwrap_or(f64::NAN)
        };
        camera.unrectify(DVec2::new(rect_top.x, v_t)).y
    } else {
        f64::NAN
    };
    ObjectEstimate {
        index,
        used: is_used,
        height_m,
        height_sigma_m: sigma,
        inlier_prob,
        inlier: is_used && inlier_prob > INLIER_THRESHOLD,
        distance_m: distance,
        reprojected_top_px: reprojected,
        residual_px: reprojected - o.top(),
    }
}

/// A solved camera: angles, focal, height and their sigmas (pitch rad, focal px, height m).
struct Solution {
    pitch: f64,
    focal: f64,
    height: f64,
    sigmas: (f64, f64, f64),
}

/// MAP (or the Hoiem baseline, via `problem.approximate`/`robust`): returns
/// (pitch, focal, h_cam, (σ_pitch, σ_focal, σ_h)).
fn solve_map(problem: &Problem, image_height: f64) -> Solution {
    let mut buf = Vec::new();
    let focal_of_vfov = |v: f64| 0.5 * image_height / (0.5 * v).tan();
    let pitch_free =
        problem.horizon_row.is_none() && !matches!(problem.pitch, Knowledge::Fixed { .. });
    let focal_free = !matches!(problem.focal, Knowledge::Fixed { .. });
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

    // Laplace approximation over the free coordinates (pitch, ln f, ln h).
    let free = [
        pitch_free,
        focal_free,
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

/// The PGM-fixedH baseline: canonical heights, Hoiem's model `b_i = k·μ_i·(v_b,i − v0)` with
/// `k = 1/h_cam`, least squares on the box heights `b_i = v_b − v_t`; with an unknown horizon the
/// model is linear in `(k, k·v0)`.
fn solve_fixed_height(problem: &Problem, _width: f64, image_height: f64) -> Result<Solution> {
    let focal = knowledge_value(problem.focal)
        .unwrap_or_else(|| 0.5 * image_height / (0.5 * VFOV_PRIOR_MEAN_RAD).tan());
    let cy = problem.cy;
    let refs = problem.refs;
    let pitch_known = knowledge_value(problem.pitch);
    let fit_known_v0 = |v0: f64| -> Option<f64> {
        let (mut num, mut den) = (0.0, 0.0);
        for r in refs {
            let x = r.prior.mean * (r.v_b - v0);
            num += (r.v_b - r.v_t) * x;
            den += x * x;
        }
        (den > 0.0 && num > 0.0).then(|| den / num)
    };
    let (v0, h) = match (problem.height, pitch_known, problem.horizon_row) {
        (Knowledge::Fixed { value, .. }, _, Some(v0)) => (v0, value),
        (_, _, Some(v0)) => (v0, fit_known_v0(v0).unwrap_or(CAMERA_HEIGHT_PRIOR_MEDIAN_M)),
        (Knowledge::Fixed { value, .. }, p, None) => {
            let v0 = camera::horizon_row_from_pitch(p.unwrap_or(0.0), focal, cy);
            (v0, value)
        }
        (_, Some(p), None)
            if matches!(problem.pitch, Knowledge::Fixed { .. }) || refs.len() < 2 =>
        {
            let v0 = camera::horizon_row_from_pitch(p, focal, cy);
            (v0, fit_known_v0(v0).unwrap_or(CAMERA_HEIGHT_PRIOR_MEDIAN_M))
        }
        _ if refs.len() >= 2 => {
            // b_i = A·μ_i·v_b,i − B·μ_i with A = k, B = k·v0: 2×2 normal equations.
            let (mut s11, mut s12, mut s22, mut t1, mut t2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for r in refs {
                let (x1, x2) = (r.prior.mean * r.v_b, -r.prior.mean);
                let b = r.v_b - r.v_t;
                s11 += x1 * x1;
                s12 += x1 * x2;
                s22 += x2 * x2;
                t1 += x1 * b;
                t2 += x2 * b;
            }
            let det = s11 * s22 - s12 * s12;
            let sol = (det.abs() > 1e-9 * s11 * s22).then(|| {
                let a = (t1 * s22 - t2 * s12) / det;
                let b = (s11 * t2 - s12 * t1) / det;
                (a, b)
            });
            match sol {
                Some((a, b)) if a > 0.0 && (b / a).is_finite() => {
                    let v0 = b / a;
                    let min_vb = refs.iter().map(|r| r.v_b).fold(f64::INFINITY, f64::min);
                    if v0 < min_vb {
                        (v0, 1.0 / a)
                    } else {
                        (cy, fit_known_v0(cy).unwrap_or(CAMERA_HEIGHT_PRIOR_MEDIAN_M))
                    }
                }
                _ => (cy, fit_known_v0(cy).unwrap_or(CAMERA_HEIGHT_PRIOR_MEDIAN_M)),
            }
        }
        _ => (cy, fit_known_v0(cy).unwrap_or(CAMERA_HEIGHT_PRIOR_MEDIAN_M)),
    };
    let h = h.clamp(HEIGHT_SEARCH_M.0, HEIGHT_SEARCH_M.1);
    let pitch = camera::pitch_from_horizon_row(v0, focal, cy);
    // The baseline has no noise model; report the spread of the per-object camera heights.
    let per: Vec<f64> = refs
        .iter()
        .filter(|r| r.v_b > v0)
        .map(|r| r.prior.mean * (r.v_b - v0) / (r.v_b - r.v_t))
        .collect();
    let sd = if per.len() >= 2 {
        let m = per.iter().sum::<f64>() / per.len() as f64;
        (per.iter().map(|x| (x - m).powi(2)).sum::<f64>()
            / (per.len() - 1) as f64
            / per.len() as f64)
            .sqrt()
    } else {
        h * PERSON_HEIGHT_PRIOR.sigma / PERSON_HEIGHT_PRIOR.mean
    };
    Ok(Solution {
        pitch,
        focal,
        height: h,
        sigmas: (0.0, 0.0, sd),
    })
}

/// The paper's L_vt: mean over objects of `|v_t,det − v_t| / box height`.
pub fn l_vt(detected_tops: &[f64], reprojected_tops: &[f64], box_heights: &[f64]) -> f64 {
    let n = detected_tops
        .len()
        .min(reprojected_tops.len())
        .min(box_heights.len());
    if n == 0 {
        return f64::NAN;
    }
    (0..n)
        .map(|i| (detected_tops[i] - reprojected_tops[i]).abs() / box_heights[i])
        .sum::<f64>()
        / n as f64
}

/// The paper's E_hcam: absolute camera-height error (metres).
pub fn e_hcam(estimated: f64, truth: f64) -> f64 {
    (estimated - truth).abs()
}

/// The paper's E_hobj: mean absolute object-height error (metres).
pub fn e_hobj(estimated: &[f64], truth: &[f64]) -> f64 {
    let n = estimated.len().min(truth.len());
    if n == 0 {
        return f64::NAN;
    }
    (0..n).map(|i| (estimated[i] - truth[i]).abs()).sum::<f64>() / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(cam: &Camera, items: &[(f64, f64, f64)]) -> Vec<Object> {
        // (distance, lateral x, object height) → person boxes.
        items
            .iter()
            .map(|&(z, x, h)| {
                let foot = cam.project(glam::DVec3::new(x, 0.0, -z)).unwrap();
                let head = cam.project(glam::DVec3::new(x, h, -z)).unwrap();
                let w = 0.25 * (foot.y - head.y);
                Object::new(
                    ObjectClass::Person,
                    [foot.x - w, head.y, foot.x + w, foot.y],
                )
            })
            .filter(|o| o.validate(cam.width, cam.height).is_ok())
            .collect()
    }

    fn fixed(v: f64) -> Knowledge {
        Knowledge::Fixed {
            value: v,
            source: Source::User,
        }
    }

    #[test]
    fn exact_scene_recovers_height() {
        let f = camera::focal_from_vfov(50f64.to_radians(), 1080.0).unwrap();
        for pitch in [-10f64, 0.0, 25.0] {
            let cam = Camera::new(1920.0, 1080.0, f, pitch.to_radians(), 0.0, 2.4).unwrap();
            let objs = scene(
                &cam,
                &[
                    (5.0, -1.0, 1.7),
                    (10.0, 1.5, 1.7),
                    (14.0, 0.5, 1.7),
                    (25.0, 0.0, 1.7),
                ],
            );
            assert!(objs.len() >= 2);
            let known = CameraKnowledge {
                pitch: fixed(cam.pitch),
                roll: fixed(0.0),
                focal_px: fixed(f),
                ..Default::default()
            };
            let e = estimate(1920.0, 1080.0, &objs, &known, &EstimateOptions::default()).unwrap();
            let h = e.camera.camera.height_m;
            assert!((h - 2.4).abs() < 0.02, "pitch {pitch}: {h}");
            for o in &e.objects {
                assert!(o.inlier);
                assert!((o.height_m - 1.7).abs() < 0.02);
                assert!(o.residual_px.abs() < 2.0, "{}", o.residual_px);
            }
            assert_eq!(e.camera.height_source, Source::Objects);
            assert_eq!(e.camera.horizon_source, Source::User);
        }
    }

    #[test]
    fn sitting_person_is_an_outlier() {
        let f = camera::focal_from_vfov(60f64.to_radians(), 1080.0).unwrap();
        let cam = Camera::new(1920.0, 1080.0, f, 0.1, 0.0, 1.6).unwrap();
        let objs = scene(
            &cam,
            &[
                (4.0, -1.0, 1.7),
                (6.0, 1.0, 1.72),
                (8.0, 0.0, 1.68),
                (5.0, 2.0, 1.0),
            ],
        );
        let known = CameraKnowledge {
            pitch: fixed(0.1),
            focal_px: fixed(f),
            ..Default::default()
        };
        let e = estimate(1920.0, 1080.0, &objs, &known, &EstimateOptions::default()).unwrap();
        assert!((e.camera.camera.height_m - 1.6).abs() < 0.03);
        assert!(!e.objects[3].inlier);
        assert!(e.objects[..3].iter().all(|o| o.inlier));
        assert!((e.objects[3].height_m - 1.0).abs() < 0.05);
        // The non-robust baseline is dragged away by the outlier.
        let opts = EstimateOptions {
            method: Method::Hoiem,
            ..Default::default()
        };
        let b = estimate(1920.0, 1080.0, &objs, &known, &opts).unwrap();
        assert!(
            (b.camera.camera.height_m - 1.6).abs() > (e.camera.camera.height_m - 1.6).abs() + 0.05,
            "{} {}",
            b.camera.camera.height_m,
            e.camera.camera.height_m
        );
    }

    #[test]
    fn horizon_from_objects_at_different_depths() {
        let f = camera::focal_from_vfov(55f64.to_radians(), 1080.0).unwrap();
        let cam = Camera::new(1920.0, 1080.0, f, 12f64.to_radians(), 0.0, 3.0).unwrap();
        let objs = scene(
            &cam,
            &[
                (4.0, -1.0, 1.7),
                (7.0, 1.0, 1.7),
                (12.0, 0.0, 1.7),
                (20.0, -2.0, 1.7),
                (30.0, 3.0, 1.7),
            ],
        );
        let known = CameraKnowledge {
            focal_px: fixed(f),
            ..Default::default()
        };
        let e = estimate(1920.0, 1080.0, &objs, &known, &EstimateOptions::default()).unwrap();
        let c = e.camera.camera;
        assert!(
            (c.pitch.to_degrees() - 12.0).abs() < 1.0,
            "{}",
            c.pitch.to_degrees()
        );
        assert!((c.height_m - 3.0).abs() < 0.1, "{}", c.height_m);
        assert_eq!(e.camera.horizon_source, Source::Objects);
        assert!(e.camera.pitch_sigma > 0.0 && e.camera.pitch_sigma < 0.05);
    }

    #[test]
    fn roll_is_rectified() {
        let f = camera::focal_from_vfov(50f64.to_radians(), 1080.0).unwrap();
        let cam = Camera::new(1920.0, 1080.0, f, 0.15, 8f64.to_radians(), 2.0).unwrap();
        let objs = scene(&cam, &[(5.0, -2.0, 1.7), (8.0, 2.0, 1.7)]);
        let known = CameraKnowledge {
            pitch: fixed(0.15),
            roll: fixed(cam.roll),
            focal_px: fixed(f),
            ..Default::default()
        };
        let e = estimate(1920.0, 1080.0, &objs, &known, &EstimateOptions::default()).unwrap();
        // Axis-aligned boxes of a rolled view: small error from the box centre line.
        assert!(
            (e.camera.camera.height_m - 2.0).abs() < 0.06,
            "{}",
            e.camera.camera.height_m
        );
    }

    #[test]
    fn errors_are_typed() {
        let known = CameraKnowledge::default();
        let opts = EstimateOptions::default();
        assert!(matches!(
            estimate(640.0, 480.0, &[], &known, &opts),
            Err(EstimateError::NoReference(_))
        ));
        let bad = [Object::new(ObjectClass::Person, [10.0, 10.0, 5.0, 5.0])];
        assert!(matches!(
            estimate(640.0, 480.0, &bad, &known, &opts),
            Err(EstimateError::Invalid(_))
        ));
        let k = CameraKnowledge {
            height_m: fixed(-1.0),
            ..Default::default()
        };
        let ok = [Object::new(ObjectClass::Person, [10.0, 100.0, 50.0, 400.0])];
        assert!(estimate(640.0, 480.0, &ok, &k, &opts).is_err());
        // Fixed camera height and no objects is fine.
        let k = CameraKnowledge {
            height_m: fixed(1.5),
            ..Default::default()
        };
        let e = estimate(640.0, 480.0, &[], &k, &opts).unwrap();
        assert_eq!(e.camera.camera.height_m, 1.5);
    }

    #[test]
    fn metrics() {
        assert!((l_vt(&[100.0, 50.0], &[110.0, 50.0], &[100.0, 10.0]) - 0.05).abs() < 1e-12);
        assert_eq!(e_hcam(1.5, 1.7), (1.5f64 - 1.7).abs());
        assert!((e_hobj(&[1.0, 2.0], &[1.5, 2.0]) - 0.25).abs() < 1e-12);
    }
}
