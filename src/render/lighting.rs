//! The sun, the ambient light and the shadow strengths of a frame ([`Lighting`]), their defaults,
//! and their validation.
//!
//! # Conventions
//! As in [`super`]: the sun's elevation is above the ground plane and its azimuth is measured from
//! the camera's backward direction toward its left (radians); light levels are linear RGB; the
//! softness and the shadow strengths are fractions in [0, 1]. The softness is the sun's angular
//! size ([`sun_angle`]): the renderer's penumbra is that of a disc of that size (PCSS), so the
//! same angle given to a path tracer casts the same shadow.

use super::RenderError;
use crate::lighting::environment::{self, Sh9};

/// The sun, the ambient light and the shadow strengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Sun elevation above the ground plane, radians, in (0, π/2].
    pub sun_elevation: f64,
    /// Sun azimuth, radians (see the module doc's "Conventions").
    pub sun_azimuth: f64,
    /// Shadow edge softness in [0, 1]: 0 = hard (one bilinear PCF tap), 1 = widest penumbra.
    pub softness: f32,
    /// Linear RGB ambient light (e.g. from the photo, by the compositor's `ambient_from_photo`).
    pub ambient: [f32; 3],
    /// Sun irradiance on a surface facing it (linear, white).
    pub sun_intensity: f32,
    /// Fraction of the ground's light that the sun provides, in [0, 1]: the opacity of a full
    /// sun shadow on the ground.
    pub shadow_opacity: f32,
    /// Strength of the contact shadow, in [0, 1]: the fraction of the sky that the props'
    /// geometry hides from the ground is taken away from the sky's share of the ground's light
    /// (1 = physically, as a path tracer has it).
    pub contact_strength: f32,
    /// Linear albedo of the ground around the props: the light it bounces onto their undersides.
    pub ground_albedo: [f32; 3],
    /// The ambient light's radiance as spherical harmonics of order ≤ 2
    /// ([`crate::lighting::environment`]): the photo's sky and ground as a light probe, at the
    /// levels of `ambient` and the sunlit ground. `None`: two uniform hemispheres, `ambient` from
    /// above and the sunlit ground from below (the same light without a photo).
    pub ambient_sh: Option<Sh9>,
    /// Gains on the props' radiance (linear RGB): the photo's exposure times its white balance
    /// ([`crate::lighting::exposure`]); `[1, 1, 1]` leaves the renderer's light as it is.
    pub exposure: [f32; 3],
}

impl Lighting {
    /// The sunlit ground's radiance (linear RGB), the light it bounces onto the props' undersides:
    /// its albedo times the sun (`irradiance · sin e`) and the sky it receives.
    pub fn ground_radiance(&self) -> [f32; 3] {
        let direct = self.sun_intensity * self.sun_elevation.sin().max(0.0) as f32;
        std::array::from_fn(|c| self.ground_albedo[c] * (direct + self.ambient[c]))
    }

    /// The ambient light's radiance coefficients: [`Self::ambient_sh`], else the two uniform
    /// hemispheres of `ambient` and [`Self::ground_radiance`].
    pub fn ambient_coefficients(&self) -> Sh9 {
        self.ambient_sh
            .unwrap_or_else(|| environment::hemispheres(self.ambient, self.ground_radiance()))
    }
}

/// Default sun elevation: 45°.
pub const DEFAULT_SUN_ELEVATION: f64 = std::f64::consts::FRAC_PI_4;
/// Default sun azimuth: 45° (behind the camera, to its left: light from the upper left).
pub const DEFAULT_SUN_AZIMUTH: f64 = std::f64::consts::FRAC_PI_4;
/// Default ambient level: a neutral grey sky that leaves sun-facing sides ~2.5× brighter than
/// shaded ones, as in daylight.
pub const DEFAULT_AMBIENT: f32 = 0.35;
/// Default sun irradiance.
pub const DEFAULT_SUN_INTENSITY: f32 = 0.9;
/// Default opacity of a full sun shadow on the ground (sunlit ground is ~2.5× brighter than
/// shade on a clear day).
pub const DEFAULT_SHADOW_OPACITY: f32 = 0.6;
/// Default contact-shadow strength: the full sky occlusion of the props' geometry.
pub const DEFAULT_CONTACT_STRENGTH: f32 = 1.0;
/// Default ground albedo: pavement or grass (asphalt ~0.1, concrete ~0.3).
pub const DEFAULT_GROUND_ALBEDO: f32 = 0.2;
/// Angular diameter of the real sun's disc (degrees): the penumbra at softness 0.
pub const SUN_DISC_DEG: f64 = 0.53;
/// Angular diameter of the light at softness 1 (degrees): a hazy sun, ~5 cm of penumbra half-width
/// half a metre from the occluder.
pub const MAX_SUN_ANGLE_DEG: f64 = 12.0;

/// The sun's angular diameter (radians) that gives the penumbra of `softness` (0..1): it grows
/// with the distance from the occluder, as a path tracer's sun of that size casts it.
pub fn sun_angle(softness: f32) -> f64 {
    let s = f64::from(softness.clamp(0.0, 1.0));
    (SUN_DISC_DEG + s * (MAX_SUN_ANGLE_DEG - SUN_DISC_DEG)).to_radians()
}

impl Default for Lighting {
    fn default() -> Self {
        Self {
            sun_elevation: DEFAULT_SUN_ELEVATION,
            sun_azimuth: DEFAULT_SUN_AZIMUTH,
            softness: 0.5,
            ambient: [DEFAULT_AMBIENT; 3],
            sun_intensity: DEFAULT_SUN_INTENSITY,
            shadow_opacity: DEFAULT_SHADOW_OPACITY,
            contact_strength: DEFAULT_CONTACT_STRENGTH,
            ground_albedo: [DEFAULT_GROUND_ALBEDO; 3],
            ambient_sh: None,
            exposure: [1.0; 3],
        }
    }
}

/// Checks that the lighting is in range (see the fields of [`Lighting`]).
pub(super) fn check_lighting(l: &Lighting) -> Result<(), RenderError> {
    let e = l.sun_elevation;
    if !(e.is_finite() && e > 0.0 && e <= std::f64::consts::FRAC_PI_2) {
        return Err(RenderError::InvalidLighting(format!(
            "sun elevation {:.2}° must be in (0°, 90°]",
            e.to_degrees()
        )));
    }
    if !l.sun_azimuth.is_finite() {
        return Err(RenderError::InvalidLighting(
            "sun azimuth must be finite".into(),
        ));
    }
    for (name, v) in [
        ("softness", l.softness),
        ("shadow_opacity", l.shadow_opacity),
        ("contact_strength", l.contact_strength),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(RenderError::InvalidLighting(format!(
                "{name} {v} must be in [0, 1]"
            )));
        }
    }
    if l.exposure.iter().any(|g| !(g.is_finite() && *g > 0.0))
        || l.ambient_sh
            .is_some_and(|sh| sh.iter().flatten().any(|v| !v.is_finite()))
    {
        return Err(RenderError::InvalidLighting(
            "the exposure gains must be finite and > 0, the ambient coefficients finite".into(),
        ));
    }
    if !(l.sun_intensity.is_finite() && l.sun_intensity >= 0.0)
        || l.ambient.iter().any(|a| !a.is_finite() || *a < 0.0)
        || l.ground_albedo.iter().any(|a| !(0.0..=1.0).contains(a))
    {
        return Err(RenderError::InvalidLighting(
            "sun intensity and ambient must be finite and ≥ 0, the ground albedo in [0, 1]".into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lighting_validation() {
        assert!(check_lighting(&Lighting::default()).is_ok());
        let bad = Lighting {
            sun_elevation: 0.0,
            ..Default::default()
        };
        assert!(check_lighting(&bad).is_err());
        let bad = Lighting {
            softness: 1.5,
            ..Default::default()
        };
        assert!(check_lighting(&bad).is_err());
    }
}
