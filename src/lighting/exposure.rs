//! The photo's exposure and white balance, from the ground around the props: the gains that take
//! the renderer's light (scene units) to the photo's linear values, so that a prop is neither
//! brighter nor darker nor differently tinted than the photo's surfaces in the same light.
//!
//! # The model
//! The photo's ground around the props (its mean linear colour `G`) is the ground's albedo `a`
//! under the light it receives `E` (per channel: the sun's `irradiance · sin e` plus the sky,
//! [`super::sky`]), seen through the camera's exposure `k` and white balance `w`
//! (`luminance(w) = 1`): `G_c = k · w_c · a_c · E_c`. The apparent albedo is `q = G / E`.
//!
//! - **White balance** (grey world on the ground): pavement, asphalt and concrete are close to
//!   neutral, so the ground's chromaticity under the known light is the camera's cast:
//!   `w = q / luminance(q)`, each channel clamped to [`WHITE_BALANCE_RANGE`] and renormalised.
//! - **Exposure**: `q`'s luminance confounds the ground's albedo with the exposure. Both are taken
//!   as log-normal around their priors with the same spread — the ground's albedo around
//!   [`REFERENCE_ALBEDO`] (asphalt 0.1 … concrete 0.4: a factor 2 either way), the exposure
//!   around 1 (auto-exposure misses by about ±1 EV) — so the most likely split gives each half of
//!   the log-ratio: `k = (luminance(q) / REFERENCE_ALBEDO)^EXPOSURE_SHARE`, clamped to
//!   [`EXPOSURE_RANGE`].
//! - **Albedo**: what is left, `a = q / (k · w)`, clamped to [`ALBEDO_RANGE`].
//!
//! The renderer multiplies the props' radiance by `k · w` (`render::Lighting::exposure`); the
//! ground's shadows are ratios of the photo and need no gain.
//!
//! # Conventions
//! Colours linear RGB; luminance with Rec. 709 weights ([`super::sky::luminance`]).

use super::sky::luminance;

/// The prior ground albedo (the renderer's default ground: pavement or grass).
pub const REFERENCE_ALBEDO: f32 = 0.2;
/// The share of the ground's brightness beyond [`REFERENCE_ALBEDO`] put down to exposure: ½ for
/// equal log-spreads of the albedo and exposure priors (see the module doc).
pub const EXPOSURE_SHARE: f32 = 0.5;
/// Exposure gains are kept within ±1 EV: beyond it the ground is not a typical pavement.
pub const EXPOSURE_RANGE: (f32, f32) = (0.5, 2.0);
/// White-balance gains per channel relative to grey: wide enough for a camera's cast on top of a
/// sky seen bluer than the light it gives (±60 %), not so wide that a grass or brick ground
/// reads as a cast.
pub const WHITE_BALANCE_RANGE: (f32, f32) = (0.6, 1.6);
/// Measured ground albedos are kept in this range (fresh snow and coal are not pavements).
pub const ALBEDO_RANGE: (f32, f32) = (0.03, 0.8);

/// The photo's exposure, white balance and ground albedo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraResponse {
    /// Exposure gain `k` (1 = the renderer's light as the photo shows it).
    pub exposure: f32,
    /// White-balance gains `w` (linear RGB, luminance 1).
    pub white_balance: [f32; 3],
    /// The ground's albedo (linear RGB).
    pub albedo: [f32; 3],
}

impl CameraResponse {
    /// The gains on the props' radiance, `k · w`.
    pub fn gains(&self) -> [f32; 3] {
        self.white_balance.map(|w| w * self.exposure)
    }

    /// The neutral response: no gain, the given albedo.
    pub fn neutral(albedo: [f32; 3]) -> Self {
        Self {
            exposure: 1.0,
            white_balance: [1.0; 3],
            albedo,
        }
    }

    /// The response from the ground's mean linear colour `ground` under the light it receives
    /// `light` (per channel; see the module doc).
    pub fn from_ground(ground: [f32; 3], light: [f32; 3]) -> Self {
        let q: [f32; 3] = std::array::from_fn(|c| ground[c].max(0.0) / light[c].max(1e-3));
        let lq = luminance(q);
        if lq.is_nan() || lq <= 1e-6 {
            return Self::neutral([ALBEDO_RANGE.0; 3]);
        }
        let white_balance = grey_world(q);
        let exposure = (lq / REFERENCE_ALBEDO)
            .powf(EXPOSURE_SHARE)
            .clamp(EXPOSURE_RANGE.0, EXPOSURE_RANGE.1);
        let albedo: [f32; 3] = std::array::from_fn(|c| {
            (q[c] / (exposure * white_balance[c])).clamp(ALBEDO_RANGE.0, ALBEDO_RANGE.1)
        });
        Self {
            exposure,
            white_balance,
            albedo,
        }
    }
}

/// The white balance that makes `c` grey: its chromaticity `c / luminance(c)`, each channel
/// clamped to [`WHITE_BALANCE_RANGE`] and renormalised to luminance 1 (`[1, 1, 1]` for black).
pub fn grey_world(c: [f32; 3]) -> [f32; 3] {
    let l = luminance(c);
    if l.is_nan() || l <= 1e-6 {
        return [1.0; 3];
    }
    let clamped = c.map(|v| (v.max(0.0) / l).clamp(WHITE_BALANCE_RANGE.0, WHITE_BALANCE_RANGE.1));
    let lw = luminance(clamped);
    clamped.map(|v| v / lw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reference_ground_needs_no_gain() {
        let r = CameraResponse::from_ground([0.2 * 0.9; 3], [0.9; 3]);
        assert!((r.exposure - 1.0).abs() < 1e-5, "{r:?}");
        assert!(r.white_balance.iter().all(|w| (w - 1.0).abs() < 1e-5));
        assert!(r.albedo.iter().all(|a| (a - 0.2).abs() < 1e-5));
    }

    #[test]
    fn a_cast_and_an_overexposure_are_found() {
        // A 0.2 ground, exposed 2× (1 EV) with a +20 % red cast.
        let cast = [1.2, 1.0, 1.0];
        let light = [0.8, 0.85, 0.95];
        let g: [f32; 3] = std::array::from_fn(|c| 2.0 * cast[c] * 0.2 * light[c]);
        let r = CameraResponse::from_ground(g, light);
        assert!(
            (r.white_balance[0] / r.white_balance[1] - 1.2).abs() < 1e-4,
            "{r:?}"
        );
        assert!((luminance(r.white_balance) - 1.0).abs() < 1e-5);
        // Half the log-ratio goes to the exposure.
        let lum_cast = luminance(cast);
        assert!((r.exposure - (2.0 * lum_cast).sqrt()).abs() < 1e-3, "{r:?}");
        // The decomposition reproduces the photo's ground.
        for c in 0..3 {
            let back = r.gains()[c] * r.albedo[c] * light[c];
            assert!((back - g[c]).abs() < 1e-4, "{c}: {back} vs {}", g[c]);
        }
    }

    #[test]
    fn gains_stay_in_range() {
        let r = CameraResponse::from_ground([5.0, 0.01, 0.01], [1.0; 3]);
        assert!(r.exposure <= EXPOSURE_RANGE.1);
        let ratio = r.white_balance[0] / r.white_balance[1];
        let max = WHITE_BALANCE_RANGE.1 / WHITE_BALANCE_RANGE.0;
        assert!(ratio <= max + 1e-4, "{r:?}");
        let dark = CameraResponse::from_ground([0.0; 3], [1.0; 3]);
        assert_eq!(dark.exposure, 1.0);
    }
}
