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
//! Its detected rows carry Gaussian noise of [`DETECTOR_NOISE_FRAC`] of the box height, in
//! quadrature with the box's own edge noise in pixels where it has one, the top's and the
//! bottom's each through its own derivative of `g`
//! ([`crate::objects::Object::box_noise_px`]: a detector's localisation error, the σ of
//! NanoDet-m's own edge distributions); the object's
//! true height follows its class prior (person 1.70 ± 0.09 m, car 1.59 ± 0.21 m). An object is an
//! inlier with probability `1 − ε` ([`OUTLIER_PRIOR`]) or an outlier (sitting, a child, standing on a
//! step, a false detection) whose implied height is uniform over `[0, OUTLIER_SPAN · μ]`. The
//! estimator maximises the posterior of the data (the box tops, with the Jacobian of the change of
//! variables, so that hypotheses of different focal/pitch are comparable) over the free camera
//! parameters, with broad priors on what is unknown. A roll known only as a prior (the
//! calibration's) is refined too when at least `ROLL_MIN_REFS` (3) objects are usable: the posterior
//! is scanned over roll, each value rectifying the boxes anew. A focal measured by vanishing points
//! or EXIF is held at its value (the boxes barely constrain it; `map::focal_searched`). Uncertainties
//! come from the Laplace approximation (the Hessian of the negative log posterior at the optimum,
//! over every parameter not fixed, a held focal included).
//!
//! The learned alternative, ScaleNet's camera-height cascade ([`Method::Learned`] = SN-L3,
//! [`Method::LearnedL1`] = SN-L1), is in [`learned`], trained on the scenes of [`synth`].
//!
//! Baselines for comparison: [`Method::FixedHeight`] (every object at its canonical height, Hoiem's
//! approximate model, least squares on the box tops — the paper's PGM-fixedH) and
//! [`Method::Hoiem`] (Hoiem's approximate model, maximum likelihood camera height under the Gaussian
//! height prior, no outlier model).
//!
//! Code layout: this file prepares the objects and reports the [`Estimate`]; what is known before
//! estimating (priors, camera knowledge, method, options) is in `knowledge.rs`, the MAP solver in
//! `map.rs`, the fixed-height baseline in `baselines.rs`, the paper's metrics in `metrics.rs`, the
//! level horizon (the lines' level beside the ground plane the boxes stand on) in `level.rs`.

pub mod learned;
pub mod synth;

mod baselines;
mod knowledge;
mod level;
mod map;
mod metrics;

use glam::DVec2;
use serde::Serialize;
use thiserror::Error;

use crate::camera::{Camera, CameraError};
use crate::objects::Object;

use baselines::solve_fixed_height;
use knowledge::{knowledge_value, validate_knowledge};
pub use knowledge::{
    CameraKnowledge, EstimateOptions, HeightPrior, Knowledge, Method, Priors, Source, AUTO_METHOD,
    CAR_HEIGHT_PRIOR, DETECTOR_NOISE_FRAC, OUTLIER_PRIOR, PERSON_HEIGHT_PRIOR,
};
pub use level::{
    level_horizon, lines_apart_px, LevelHorizon, LinesLevel, GROUND_SLOPE_SIGMA_RAD, LEVEL_SHOWN_PX,
};
use map::{solve_map, AngleTerms, Problem, Ref, Solution};
pub use map::{
    CAMERA_HEIGHT_PRIOR_LOG_SIGMA, CAMERA_HEIGHT_PRIOR_MEDIAN_M, PITCH_PRIOR_SIGMA_RAD,
    VFOV_PRIOR_MEAN_RAD, VFOV_PRIOR_SIGMA_RAD,
};
pub use metrics::{e_hcam, e_hobj, horizon_auc, horizon_error, l_vt, HORIZON_AUC_MAX_ERROR};

/// Outliers' implied height is uniform over `[0, OUTLIER_SPAN · prior mean]`.
pub const OUTLIER_SPAN: f64 = 3.0;
/// Upright ratios (visible height over standing height, from keypoints) at or above this count as
/// standing: the keypoint estimate scatters by ~5–10 % on upright people.
pub const UPRIGHT_STANDING_RATIO: f64 = 0.85;
/// An object counts as an inlier when its posterior inlier probability exceeds this.
const INLIER_THRESHOLD: f64 = 0.5;
/// A quantity is said to be decided by the objects when they shrink its prior std by this factor.
const OBJECTS_DECIDE_FACTOR: f64 = 0.7;
/// A measured roll is refined with the objects when at least this many are usable: more boxes
/// than the camera quantities they must then fix together (height, horizon row, roll). At
/// different columns, a wrong roll puts the horizon each box implies at different heights; with
/// two boxes the three quantities trade off and the roll follows the boxes' height scatter.
const ROLL_MIN_REFS: usize = 3;
/// The roll is searched over this many prior sigmas either side of the measured value…
const ROLL_SEARCH_SIGMAS: f64 = 3.0;
/// …but at most this far (radians, 5°: the calibration's plausible-roll scale, see
/// `calibrate::vp`); its prior term keeps it near the measured value unless the boxes disagree.
const ROLL_SEARCH_MAX_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// Cells of the coarse roll scan (the posterior in roll can have more than one mode when an
/// object switches between inlier and outlier).
const ROLL_GRID: usize = 12;
/// Tolerance of the roll's golden-section search (radians, ≈ 0.006°).
const ROLL_TOL_RAD: f64 = 1e-4;

/// Errors of the estimator.
#[derive(Debug, Error)]
pub enum EstimateError {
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
    /// Whether the boxes refined a measured roll (its source is then the objects as well as the
    /// measurement).
    pub roll_refined: bool,
}

/// The estimator's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub camera: CameraEstimate,
    pub objects: Vec<ObjectEstimate>,
    pub method: Method,
}

/// Estimate the camera from objects. `width`/`height` are the image size in pixels.
pub fn estimate(
    width: f64,
    height: f64,
    objects: &[Object],
    known: &CameraKnowledge,
    opts: &EstimateOptions,
) -> Result<Estimate> {
    // Without a usable reference every method reduces to the camera the priors and the
    // calibration give (the height from the eye-level prior): that is the MAP with no boxes.
    let height_fixed = matches!(known.height_m, Knowledge::Fixed { .. });
    if opts.method != Method::Map && !height_fixed && !objects.iter().any(|o| o.usable) {
        let resolved = EstimateOptions {
            method: Method::Map,
            ..*opts
        };
        return estimate(width, height, objects, known, &resolved);
    }
    if opts.method == Method::Auto {
        let resolved = EstimateOptions {
            method: AUTO_METHOD,
            ..*opts
        };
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
    for (index, o) in objects.iter().enumerate() {
        o.validate(width, height)
            .map_err(|why| EstimateError::Invalid(format!("object {index}: {why}")))?;
    }
    let (roll, roll_refined) = match known.roll {
        // A measured roll (the calibration's, with its sigma) is refined with the objects when
        // there are enough of them: the horizon each object implies must be one straight line.
        // A horizon the user gave (a row or a pitch) is a line given as level (or at the given
        // roll): its roll is kept.
        Knowledge::Prior { mean, sigma, .. }
            if opts.method == Method::Map
                && known.horizon_row.is_none()
                && !matches!(known.pitch, Knowledge::Fixed { .. })
                && sigma > 0.0
                && objects.iter().filter(|o| o.usable).count() >= ROLL_MIN_REFS =>
        {
            let r = refine_roll(mean, sigma, |roll| {
                let refs = prepare_refs(width, height, objects, opts, pp, roll)?;
                let problem = problem_for(&refs, pp.y, height, opts, known);
                let sol = solve_map(&problem, height);
                Ok(problem.full(sol.pitch, sol.focal, sol.height, &mut Vec::new()))
            })?;
            (r, true)
        }
        k => (knowledge_value(k).unwrap_or(0.0), false),
    };
    let refs = prepare_refs(width, height, objects, opts, pp, roll)?;
    let problem = problem_for(&refs, pp.y, height, opts, known);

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
            roll_refined,
        },
        objects: out,
        method: opts.method,
    })
}

/// The solver's problem for prepared objects `refs` (principal-point row `cy`).
fn problem_for<'a>(
    refs: &'a [Ref],
    cy: f64,
    image_height: f64,
    opts: &EstimateOptions,
    known: &CameraKnowledge,
) -> Problem<'a> {
    Problem {
        refs,
        cy,
        image_height,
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
    }
}

/// The usable objects prepared for the solver: rows rectified for `roll` about `pp`, priors
/// scaled for a visibly bent or sitting pose.
fn prepare_refs(
    width: f64,
    height: f64,
    objects: &[Object],
    opts: &EstimateOptions,
    pp: DVec2,
    roll: f64,
) -> Result<Vec<Ref>> {
    // A camera for rectification only (pitch, focal and height do not matter for it).
    let rect = Camera::with_principal_point(width, height, 1.0, pp, 0.0, roll, 1.0)?;
    let mut refs = Vec::new();
    for (index, o) in objects.iter().enumerate() {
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
            noise_top_px: o.box_noise_px.map_or(0.0, |n| n.top),
            noise_bottom_px: o.box_noise_px.map_or(0.0, |n| n.bottom),
        });
    }
    Ok(refs)
}

/// The roll that minimises `nll(roll)` (the MAP's negative log posterior with the boxes
/// rectified for that roll) plus the Gaussian prior `mean ± sigma`: a coarse scan over
/// ±[`ROLL_SEARCH_SIGMAS`]·σ (at most ±[`ROLL_SEARCH_MAX_RAD`]), then golden section around
/// the best cell.
fn refine_roll(mean: f64, sigma: f64, nll: impl Fn(f64) -> Result<f64>) -> Result<f64> {
    let half = (ROLL_SEARCH_SIGMAS * sigma).min(ROLL_SEARCH_MAX_RAD);
    let cost = |r: f64| -> Result<f64> { Ok(nll(r)? + 0.5 * ((r - mean) / sigma).powi(2)) };
    let step = 2.0 * half / ROLL_GRID as f64;
    let mut best = (mean, cost(mean)?);
    for i in 0..=ROLL_GRID {
        let r = mean - half + step * i as f64;
        let c = cost(r)?;
        if c < best.1 {
            best = (r, c);
        }
    }
    let (r, c) = map::golden(
        |r| cost(r).unwrap_or(f64::INFINITY),
        best.0 - step,
        best.0 + step,
        ROLL_TOL_RAD,
    );
    Ok(if c < best.1 { r } else { best.0 })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera;
    use crate::objects::ObjectClass;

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
    fn a_measured_focal_is_held_by_the_boxes() {
        // An elevated camera (7 m, pitched 16°) with people at several depths whose heights
        // scatter as real people's do; the lines measured its focal 10 % short. The boxes carry
        // almost no information on the focal: they must not move a measured one (the eye-level
        // prior would pull it, and the camera height with it, toward a lower camera), while a
        // focal known only from the broad prior still moves.
        let f = camera::focal_from_vfov(27f64.to_radians(), 576.0).unwrap();
        let cam = Camera::new(768.0, 576.0, f, 16f64.to_radians(), 0.0, 7.0).unwrap();
        let objs = scene(
            &cam,
            &[
                (15.0, -1.0, 1.78),
                (18.0, 2.0, 1.66),
                (21.0, -3.0, 1.80),
                (24.0, 1.0, 1.62),
                (17.0, 4.0, 1.75),
            ],
        );
        assert_eq!(objs.len(), 5);
        let measured = 0.9 * f;
        let pitch = Knowledge::Prior {
            mean: 17f64.to_radians(),
            sigma: 2f64.to_radians(),
            source: Source::VanishingPoints,
        };
        let with_focal = |focal_px: Knowledge| {
            let known = CameraKnowledge {
                pitch,
                roll: fixed(0.0),
                focal_px,
                ..Default::default()
            };
            estimate(768.0, 576.0, &objs, &known, &EstimateOptions::default()).unwrap()
        };
        let prior = |source: Source| Knowledge::Prior {
            mean: measured,
            sigma: 0.15 * measured,
            source,
        };
        let held = with_focal(prior(Source::VanishingPoints));
        // (held exactly: the search runs in ln f)
        assert!((held.camera.camera.focal_px / measured - 1.0).abs() < 1e-12);
        assert!(held.camera.focal_sigma_px > 0.0);
        let exif = with_focal(prior(Source::Exif));
        assert!((exif.camera.camera.focal_px / measured - 1.0).abs() < 1e-12);
        // The same numbers as only the broad prior's: the search moves the focal.
        let free = with_focal(prior(Source::Prior));
        assert!(
            (free.camera.camera.focal_px - measured).abs() > 0.01 * measured,
            "{}",
            free.camera.camera.focal_px
        );
        // Held, the focal's uncertainty still widens the camera height's.
        let exact = with_focal(fixed(measured));
        assert!((exact.camera.camera.height_m - held.camera.camera.height_m).abs() < 1e-9);
        assert!(held.camera.height_sigma_m > exact.camera.height_sigma_m);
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
    fn measured_roll_is_refined_by_the_boxes() {
        // A camera rolled 3° whose calibration said 0° ± 2°: people across the frame at several
        // depths put the horizon they imply on one straight line only at the true roll.
        let f = camera::focal_from_vfov(50f64.to_radians(), 1080.0).unwrap();
        let cam = Camera::new(1920.0, 1080.0, f, 0.08, 3f64.to_radians(), 1.6).unwrap();
        let objs = scene(
            &cam,
            &[
                (6.0, -4.0, 1.7),
                (9.0, 4.0, 1.7),
                (12.0, -6.0, 1.7),
                (8.0, 3.0, 1.7),
                (15.0, 7.0, 1.7),
                (5.0, 1.5, 1.7),
            ],
        );
        assert_eq!(objs.len(), 6);
        let known = CameraKnowledge {
            pitch: Knowledge::Prior {
                mean: 0.08,
                sigma: 0.03,
                source: Source::VanishingPoints,
            },
            roll: Knowledge::Prior {
                mean: 0.0,
                sigma: 2f64.to_radians(),
                source: Source::VanishingPoints,
            },
            focal_px: fixed(f),
            ..Default::default()
        };
        let e = estimate(1920.0, 1080.0, &objs, &known, &EstimateOptions::default()).unwrap();
        let c = e.camera.camera;
        assert!(
            (c.roll.to_degrees() - 3.0).abs() < 0.5,
            "roll {}",
            c.roll.to_degrees()
        );
        assert!((c.height_m - 1.6).abs() < 0.05, "{}", c.height_m);
        assert!(e.camera.roll_refined);
        // One box cannot tell the roll: the measured value stands.
        let e1 = estimate(
            1920.0,
            1080.0,
            &objs[..1],
            &known,
            &EstimateOptions::default(),
        )
        .unwrap();
        assert_eq!(e1.camera.camera.roll, 0.0);
        assert!(!e1.camera.roll_refined);
    }

    #[test]
    fn auto_runs_the_method_the_readme_names() {
        // README, "Which method `auto` runs": the MAP, with the horizon given or not.
        assert_eq!(AUTO_METHOD, Method::Map);
        let person = |x: f64, top: f64, bottom: f64| {
            Object::new(ObjectClass::Person, [x, top, x + 40.0, bottom])
        };
        let objs = [person(100.0, 200.0, 400.0), person(400.0, 220.0, 350.0)];
        let opts = EstimateOptions {
            method: Method::Auto,
            ..EstimateOptions::default()
        };
        for known in [
            CameraKnowledge::default(),
            CameraKnowledge {
                pitch: fixed(0.05),
                ..CameraKnowledge::default()
            },
        ] {
            let e = estimate(640.0, 480.0, &objs, &known, &opts).unwrap();
            assert_eq!(e.method, Method::Map);
        }
    }

    #[test]
    fn errors_are_typed() {
        let known = CameraKnowledge::default();
        let opts = EstimateOptions::default();
        // No reference: the camera of the priors, the height from the eye-level prior.
        for method in [
            Method::Map,
            Method::Auto,
            Method::FixedHeight,
            Method::Learned,
        ] {
            let e = estimate(
                640.0,
                480.0,
                &[],
                &known,
                &EstimateOptions { method, ..opts },
            )
            .unwrap();
            assert_eq!(e.camera.height_source, Source::Prior, "{method:?}");
            assert!(
                (e.camera.camera.height_m - CAMERA_HEIGHT_PRIOR_MEDIAN_M).abs() < 0.01,
                "{method:?}: {}",
                e.camera.camera.height_m
            );
            assert!(e.camera.height_sigma_m > 0.5, "{}", e.camera.height_sigma_m);
        }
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
