//! The PGM-fixedH baseline of [`Method::FixedHeight`](super::Method::FixedHeight): every object
//! at its class's canonical height, Hoiem's approximate model, least squares on the box heights
//! ([`solve_fixed_height`]). (The other baseline, [`Method::Hoiem`](super::Method::Hoiem), is the
//! MAP problem of [`super::map`] under Hoiem's model without the outlier mixture.)
//!
//! # Conventions
//! As in [`super`]: roll-rectified pixel rows (y down), the horizon row `v0`, heights in metres,
//! `k = 1/h_cam` in the model `b_i = k·μ_i·(v_b,i − v0)`.

use crate::camera;

use super::knowledge::{knowledge_value, Knowledge, PERSON_HEIGHT_PRIOR};
use super::map::{
    Problem, Solution, CAMERA_HEIGHT_PRIOR_MEDIAN_M, HEIGHT_SEARCH_M, VFOV_PRIOR_MEAN_RAD,
};
use super::Result;

/// The PGM-fixedH baseline: canonical heights, Hoiem's model `b_i = k·μ_i·(v_b,i − v0)` with
/// `k = 1/h_cam`, least squares on the box heights `b_i = v_b − v_t`; with an unknown horizon the
/// model is linear in `(k, k·v0)`.
pub(super) fn solve_fixed_height(
    problem: &Problem,
    _width: f64,
    image_height: f64,
) -> Result<Solution> {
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
