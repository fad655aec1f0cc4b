//! What the caller knows before estimating: the class height priors ([`HeightPrior`], [`Priors`]),
//! what is known of each camera quantity ([`Knowledge`], [`CameraKnowledge`]) and where a value came
//! from ([`Source`]), the method ([`Method`]) and the estimator's options ([`EstimateOptions`]),
//! with the validation of the camera knowledge.
//!
//! # Conventions
//! As in [`super`]: angles in radians (pitch positive looking down, roll positive when the
//! horizon's right end is higher), focal lengths in pixels, heights in metres; a horizon row is a
//! pixel row of the roll-rectified frame.

use glam::DVec2;
use serde::Serialize;

use super::{EstimateError, Result};
use crate::objects::ObjectClass;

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

/// A Gaussian height prior of a class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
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
    /// ScaleNet's learned cascade with two refinement layers (SN-L3), [`learned`](super::learned).
    Learned,
    /// ScaleNet's learned camera-height bins without refinement (SN-L1), [`learned`](super::learned).
    LearnedL1,
    /// The method that measured best on real photos with ground truth ([`AUTO_METHOD`]:
    /// `examples/bench_real.rs` and the demo, README). The estimate reports the method that ran.
    Auto,
}

/// What [`Method::Auto`] runs. On real photos the MAP measured better than the learned cascade:
/// the demo's adults 1.69–1.71 m (learned 1.48–1.62 m) and KITTI's object heights 0.10 m off
/// (learned 0.13 m), while the learned cascade's edge on synthetic scenes with the horizon unknown
/// (a 52–53 % paired win rate) did not carry over (README, "Which method `auto` runs").
pub const AUTO_METHOD: Method = Method::Map;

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

/// The value a quantity's knowledge centres on: the fixed value or the prior mean.
pub(super) fn knowledge_value(k: Knowledge) -> Option<f64> {
    match k {
        Knowledge::Fixed { value, .. } => Some(value),
        Knowledge::Prior { mean, .. } => Some(mean),
        Knowledge::Unknown => None,
    }
}

/// Checks that a fixed value or a prior mean lies in `[lo, hi]` (and that a prior's std is
/// positive); `name` labels the error.
pub(super) fn validate_knowledge(name: &str, k: Knowledge, lo: f64, hi: f64) -> Result<()> {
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
