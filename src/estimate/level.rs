//! The level horizon: where the horizontal plane through the camera meets the image, as distinct
//! from the ground plane's vanishing line that the estimate's camera carries.
//!
//! The estimate's pitch and roll describe the plane the people and cars stand on: the boxes
//! measure it, and the props are stood on it. The photo's lines measure something else: the
//! horizontal directions of buildings and the vertical, that is the level. The two differ by the
//! ground's slope, a street's or a walkway's grade. So the estimate's horizon is the right one for
//! standing things on the ground, and the level horizon the right one for the camera's own
//! attitude (what a spirit level on the camera reads, and what the York Urban ground truth is:
//! the line through the photo's horizontal vanishing points).
//!
//! # The model
//! The lines measure the level pitch as `N(θ_lines, σ_line²)` (`σ_line`: the calibration's
//! sigma of the horizon line itself, [`crate::calibrate::Calibration::horizon_line_sigma`]). The
//! ground's pitch is the level's plus a slope `s ~ N(0, σ_s²)`, [`GROUND_SLOPE_SIGMA_RAD`]. The
//! estimate's posterior of the ground pitch, `N(θ_g, σ_g²)`, combined the boxes (and the height
//! priors) with the pitch prior the calibration gave it, `N(θ_c, σ_c²)`; dividing that prior out
//! leaves what the boxes say of the ground, `N(θ_o, σ_o²)` with `1/σ_o² = 1/σ_g² − 1/σ_c²`. That
//! becomes evidence of the level through the slope, `N(θ_o, σ_o² + σ_s²)`, and the level horizon
//! is its product with the lines' Gaussian. A photo without boxes gets the lines' horizon; a
//! photo without lines the boxes' ground, widened by the slope. The level roll is the lines'
//! where they measured it, else the estimate's.
//!
//! # Conventions
//! As in [`crate::camera`]: radians, pitch positive looking down, roll positive when the
//! horizon's right end is higher; the horizon line in image pixels (x right, y down).

use crate::camera::{Camera, HorizonLine};

use super::{CameraEstimate, CameraKnowledge, Knowledge, Result, PITCH_PRIOR_SIGMA_RAD};

/// Sigma of the slope between the ground the people and cars stand on and the level (radians):
/// 2°, a grade of 3.5 %. Street grades are mostly under 5–8 % and walkways' at most 5 % (1:20,
/// the ADA's limit for a walk that needs no ramp), cross slopes 1.5–2 % (AASHTO's crown for
/// drainage); the ground in front of a camera is most often within a few per cent of level.
pub const GROUND_SLOPE_SIGMA_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// The level horizon is shown (the summary's `level:` line, the overlay's dotted line) when it is
/// this many pixels or more from the ground's at either end of the image: below a pixel the two
/// lines print and draw the same.
pub const LEVEL_SHOWN_PX: f64 = 1.0;

/// How far apart two horizon lines are: the larger of their distances at the image's two ends
/// (pixels).
pub fn lines_apart_px(a: &HorizonLine, b: &HorizonLine) -> f64 {
    (a.y_at_left - b.y_at_left)
        .abs()
        .max((a.y_at_right - b.y_at_right).abs())
}

/// What the lines measured, as the level horizon uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinesLevel {
    /// The sigma of the lines' horizon line as a pitch (radians;
    /// [`crate::calibrate::Calibration::horizon_line_sigma`]).
    pub horizon_line_sigma: f64,
    /// The roll the lines measured (radians), if they did.
    pub roll: Option<f64>,
}

/// The level horizon of a photo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelHorizon {
    /// Pitch of the level (radians, positive looking down), principal point as the estimate's.
    pub pitch: f64,
    /// Its sigma (radians).
    pub pitch_sigma: f64,
    /// Roll of the level (radians).
    pub roll: f64,
    /// The horizon line of the level, in image pixels.
    pub line: HorizonLine,
}

/// The level horizon from the estimate's pitch prior (`known.pitch`, the lines' measurement),
/// what the lines measured (`lines`), and the estimate's ground (`est`), with a ground slope of
/// sigma `slope_sigma` (radians; [`GROUND_SLOPE_SIGMA_RAD`]).
///
/// A horizon the user gave (`known.horizon_row`, a fixed pitch) is the level too.
pub fn level_horizon(
    known: &CameraKnowledge,
    lines: &LinesLevel,
    est: &CameraEstimate,
    slope_sigma: f64,
) -> Result<LevelHorizon> {
    let cam = &est.camera;
    let roll = lines.roll.unwrap_or(cam.roll);
    let (pitch, pitch_sigma) = match (known.horizon_row, known.pitch) {
        (Some(_), _) | (None, Knowledge::Fixed { .. }) => (cam.pitch, est.pitch_sigma),
        (None, Knowledge::Prior { mean, sigma, .. }) => fuse(
            (mean, sigma),
            lines.horizon_line_sigma,
            (cam.pitch, est.pitch_sigma),
            slope_sigma,
        ),
        (None, Knowledge::Unknown) => fuse(
            (0.0, PITCH_PRIOR_SIGMA_RAD),
            PITCH_PRIOR_SIGMA_RAD,
            (cam.pitch, est.pitch_sigma),
            slope_sigma,
        ),
    };
    let level = Camera::with_principal_point(
        cam.width,
        cam.height,
        cam.focal_px,
        cam.principal_point,
        pitch,
        roll,
        cam.height_m,
    )?;
    Ok(LevelHorizon {
        pitch,
        pitch_sigma,
        roll,
        line: level.horizon_line(),
    })
}

/// The level pitch and its sigma from the lines' `(mean, prior sigma)` as the estimate's prior,
/// the lines' own sigma of the line, the estimate's ground posterior and the slope's sigma.
fn fuse(prior: (f64, f64), line_sigma: f64, ground: (f64, f64), slope_sigma: f64) -> (f64, f64) {
    let (theta_c, sigma_c) = prior;
    let (theta_g, sigma_g) = ground;
    if line_sigma.is_nan() || line_sigma <= 0.0 {
        // The lines fix it (a user value has sigma 0).
        return (theta_c, 0.0);
    }
    let prec_c = if sigma_c > 0.0 { sigma_c.powi(-2) } else { 0.0 };
    // What the boxes said of the ground: the posterior's precision less the prior's. A posterior
    // no tighter than its prior (no boxes, or numerically so) says nothing.
    let prec_o = if sigma_g > 0.0 && sigma_g.is_finite() {
        sigma_g.powi(-2) - prec_c
    } else {
        0.0
    };
    let prec_l = line_sigma.powi(-2);
    if prec_o.is_nan() || prec_o <= 1e-9 * prec_c.max(prec_l) || !theta_g.is_finite() {
        return (theta_c, line_sigma);
    }
    let theta_o = (theta_g * sigma_g.powi(-2) - theta_c * prec_c) / prec_o;
    let prec_ol = 1.0 / (1.0 / prec_o + slope_sigma * slope_sigma);
    let prec = prec_l + prec_ol;
    (
        (prec_l * theta_c + prec_ol * theta_o) / prec,
        prec.sqrt().recip(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    #[test]
    fn without_boxes_the_level_is_the_lines() {
        // The posterior equals the prior: the boxes said nothing.
        let (p, s) = fuse(
            (-3.0 * DEG, 1.3 * DEG),
            0.6 * DEG,
            (-3.0 * DEG, 1.3 * DEG),
            2.0 * DEG,
        );
        assert!(
            (p + 3.0 * DEG).abs() < 1e-12 && (s - 0.6 * DEG).abs() < 1e-12,
            "{p} {s}"
        );
    }

    #[test]
    fn the_boxes_pull_the_level_less_than_the_ground() {
        // Lines −3.0° (line sigma 0.6°, prior sigma 1.3°); the boxes moved the ground to −4.0°.
        let prior = (-3.0 * DEG, 1.3 * DEG);
        let ground = (-4.0 * DEG, 0.8 * DEG);
        let (p, s) = fuse(prior, 0.6 * DEG, ground, 2.0 * DEG);
        assert!(p < -3.0 * DEG && p > -3.3 * DEG, "{}", p / DEG);
        assert!(s < 0.6 * DEG, "{}", s / DEG);
        // A level ground (no slope) lets the boxes say more of the level; a steep one less.
        let (p0, _) = fuse(prior, 0.6 * DEG, ground, 0.0);
        let (p9, _) = fuse(prior, 0.6 * DEG, ground, 30.0 * DEG);
        assert!(
            p0 < p && p < p9 && (p9 + 3.0 * DEG).abs() < 0.01 * DEG,
            "{p0} {p} {p9}"
        );
        // Without the principal point's term in the lines' sigma the lines weigh more.
        let (pw, _) = fuse(prior, 1.3 * DEG, ground, 2.0 * DEG);
        assert!(pw < p, "{pw} {p}");
    }

    #[test]
    fn on_a_sloping_street_the_ground_follows_the_people_and_the_level_the_lines() {
        use crate::estimate::{estimate, EstimateOptions, Source};
        use crate::objects::{Object, ObjectClass};
        // People stand on ground the camera looks down on by 6°; the lines' level is 1.5° less
        // (the street climbs away from the camera).
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 1080.0).unwrap();
        let ground = Camera::new(1920.0, 1080.0, f, 6.0 * DEG, 0.0, 1.6).unwrap();
        let people: Vec<Object> = [(5.0, -1.0), (8.0, 1.5), (12.0, -2.0), (20.0, 0.5)]
            .iter()
            .map(|&(z, x)| {
                let foot = ground.project(glam::DVec3::new(x, 0.0, -z)).unwrap();
                let head = ground.project(glam::DVec3::new(x, 1.7, -z)).unwrap();
                let w = 0.25 * (foot.y - head.y);
                Object::new(
                    ObjectClass::Person,
                    [foot.x - w, head.y, foot.x + w, foot.y],
                )
            })
            .collect();
        let lines = 4.5 * DEG;
        let line_sigma = 0.5 * DEG;
        let known = CameraKnowledge {
            pitch: Knowledge::Prior {
                mean: lines,
                // The principal point's term widens the prior the estimate gets.
                sigma: line_sigma.hypot(1.1 * DEG),
                source: Source::VanishingPoints,
            },
            roll: Knowledge::Fixed {
                value: 0.0,
                source: Source::VanishingPoints,
            },
            focal_px: Knowledge::Fixed {
                value: f,
                source: Source::VanishingPoints,
            },
            ..Default::default()
        };
        let e = estimate(1920.0, 1080.0, &people, &known, &EstimateOptions::default()).unwrap();
        let g = e.camera.camera.pitch;
        assert!((g - 6.0 * DEG).abs() < 0.5 * DEG, "ground {}", g / DEG);
        let level = level_horizon(
            &known,
            &LinesLevel {
                horizon_line_sigma: line_sigma,
                roll: Some(0.0),
            },
            &e.camera,
            GROUND_SLOPE_SIGMA_RAD,
        )
        .unwrap();
        assert!(
            (level.pitch - lines).abs() < 0.25 * (g - lines).abs(),
            "level {} ground {}",
            level.pitch / DEG,
            g / DEG
        );
        assert!(level.pitch_sigma <= line_sigma && level.roll == 0.0);
        // Its line is the horizon of a camera with that pitch: below the ground's (y grows down
        // the image), as the level pitch looks down less.
        let ground_line = e.camera.camera.horizon_line();
        assert!(level.line.y_at_left > ground_line.y_at_left + 10.0);
        assert!((level.line.y_at_left - level.line.y_at_right).abs() < 1e-9);
        // A horizon the user gave is the level too.
        let given = CameraKnowledge {
            pitch: Knowledge::Fixed {
                value: g,
                source: Source::User,
            },
            ..known
        };
        let l = level_horizon(
            &given,
            &LinesLevel {
                horizon_line_sigma: 0.0,
                roll: None,
            },
            &e.camera,
            GROUND_SLOPE_SIGMA_RAD,
        )
        .unwrap();
        assert_eq!(l.pitch, g);
    }

    #[test]
    fn without_lines_the_level_follows_the_boxes() {
        // The broad prior: the level is the boxes' ground, a little widened.
        let prior = (0.0, PITCH_PRIOR_SIGMA_RAD);
        let ground = (5.0 * DEG, 0.5 * DEG);
        let (p, s) = fuse(prior, PITCH_PRIOR_SIGMA_RAD, ground, 2.0 * DEG);
        assert!((p - 5.0 * DEG).abs() < 0.1 * DEG, "{}", p / DEG);
        assert!(s > 2.0 * DEG && s < 2.2 * DEG, "{}", s / DEG);
    }
}
