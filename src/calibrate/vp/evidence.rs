//! Comparing two fits of the vanishing-point model (the generic focal prior's components,
//! `super::super::TELEPHOTO_FOCAL_35MM`) on one scale: their segments' residuals in image
//! pixels, whatever the focal.
//!
//! # Conventions
//!
//! Those of the parent module: pixels `x` right, `y` down; vanishing points as homogeneous pixel
//! coordinates `[x, y, w]`.

use glam::DVec3;

use super::{
    lines_of, residual, Frame, Refined, Segment, ASSIGN_SIN, CAUCHY_SCALE, NOISE_INFLATION,
};

/// Each segment's image-space residual under a fit: the distance (pixels) of its endpoints from
/// the line joining its midpoint to the fit's best vanishing point, `½ length · sin α` for the
/// angle α between the two lines, with α at most the assignment gate (`ASSIGN_SIN`) — a segment
/// no vanishing point explains counts as if it were at the gate. Unlike the refinement's
/// residual on the sphere, which shrinks as the focal grows for the same pixels, this one is in
/// the units of the segments' own noise, so two fits with different focals compare on it.
pub struct ImageResiduals {
    /// Per segment: the residual (pixels) and whether it is inside the gate.
    each: Vec<(f64, bool)>,
}

/// The [`ImageResiduals`] of `segs` under `fit`.
pub fn image_residuals(segs: &[Segment], fr: &Frame, fit: &Refined) -> ImageResiduals {
    let mut vps: Vec<DVec3> = Vec::new();
    if fit.use_zenith {
        vps.push(fr.normalise_pixel(fit.zenith_vp));
    }
    vps.extend(fit.horizontal_vps.iter().map(|&p| fr.normalise_pixel(p)));
    let each = lines_of(segs, fr)
        .iter()
        .map(|l| {
            let sin = vps.iter().map(|&v| residual(l, v)).fold(1.0, f64::min);
            let half = 0.5 * l.len * fr.scale;
            (half * sin.min(ASSIGN_SIN), sin < ASSIGN_SIN)
        })
        .collect();
    ImageResiduals { each }
}

impl ImageResiduals {
    /// Robust spread (pixels; 1.4826 × the median) of the residuals of the segments the fit
    /// explains; `None` with fewer than three.
    pub fn spread(&self) -> Option<f64> {
        let mut e: Vec<f64> = self
            .each
            .iter()
            .filter_map(|&(e, inside)| inside.then_some(e))
            .collect();
        if e.len() < 3 {
            return None;
        }
        e.sort_by(f64::total_cmp);
        Some((1.4826 * e[e.len() / 2]).max(1e-3))
    }

    /// The robust cost of the segments, in the units of the Gaussian priors' `½ z²`, on the
    /// refinement's scale: `Σ (c² / 2k²) ln(1 + (e / (c s))²)` over every segment, with `e` its
    /// residual, `s` the residual spread `spread` (pixels; give two fits the same one to compare
    /// them), `c` = `CAUCHY_SCALE` and `k` = `NOISE_INFLATION` (the refinement's robust function
    /// and its tempering of correlated segment errors).
    pub fn cost(&self, spread: f64) -> f64 {
        let (c, k) = (CAUCHY_SCALE, NOISE_INFLATION);
        self.each
            .iter()
            .map(|&(e, _)| (c * c / (2.0 * k * k)) * (e / (c * spread)).powi(2).ln_1p())
            .sum()
    }
}
