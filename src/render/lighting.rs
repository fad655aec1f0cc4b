//! The sun, the ambient light and the shadow strengths of a frame ([`Lighting`]), their defaults,
//! and their validation.
//!
//! # Conventions
//! As in [`super`]: the sun's elevation is above the ground plane and its azimuth is measured from
//! the camera's backward direction toward its left (radians); light levels are linear RGB; the
//! softness and the shadow strengths are fractions in [0, 1].

use super::RenderError;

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
    /// Darkening of the ground right under a prop (contact shadow), in [0, 1].
    pub contact_strength: f32,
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
/// Default contact-shadow strength.
pub const DEFAULT_CONTACT_STRENGTH: f32 = 0.45;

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
    if !(l.sun_intensity.is_finite() && l.sun_intensity >= 0.0)
        || l.ambient.iter().any(|a| !a.is_finite() || *a < 0.0)
    {
        return Err(RenderError::InvalidLighting(
            "sun intensity and ambient must be finite and ≥ 0".into(),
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
