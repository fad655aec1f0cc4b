//! The photo's own light: the sun's direction, the shadows' hardness, density and tint estimated
//! from the cast shadows of the people standing in the photo ([`estimate_sun`]), the sun given as
//! one object's foot and shadow tip ([`sun_from_shadow`]), and the shadow density that a sun of a
//! given height and the sky give when the photo shows no shadow to measure ([`sky`]), the ambient
//! light of the photo as spherical harmonics ([`environment`]) and the photo's exposure and white
//! balance ([`exposure`]).
//!
//! # How the sun is found
//! Every caster (a person whose feet are in view) stands on the ground plane, whose image the
//! camera gives. Its shadow starts at its feet and runs along the ground, away from the sun, for
//! `height / tan(elevation)` metres. For each candidate azimuth the search walks that ground ray
//! from the feet and compares the ground on the ray with the ground beside it on both sides (the
//! lit reference): a cast shadow is a run of darker ground that starts at the feet. The casters'
//! scores are summed per azimuth (a sun casts parallel shadows, so every caster votes for the same
//! world direction), the best azimuth is refined, and each caster's shadow length along it gives
//! an elevation; their median is the estimate. The ratio of the shadow's colour to the lit ground
//! beside it gives the shadow density and tint, the sharpness of the shadow's tip its hardness.
//! No run of darker ground, or casters that disagree, give [`SunFinding::NoSun`]: never a made-up
//! direction.
//!
//! # Conventions
//! Camera and world as in [`crate::camera`]. The sun's azimuth and elevation are the renderer's
//! ([`crate::render`]): elevation above the ground plane; azimuth in the ground plane from the
//! camera's backward direction (world `+z`) toward its left (world `−x`), so a sun of azimuth `a`
//! casts shadows along the world direction `(sin a, 0, −cos a)`. Radians inside the library.
//! Colours are linear RGB; the shadow tint is the shadowed-to-lit ratio per channel divided by
//! that ratio's luminance (≈ 1 for grey shadows, blue > red for sky-lit ones).

pub mod environment;
pub mod exposure;
mod search;
pub mod sky;
pub mod synth;

use glam::{DVec2, DVec3};
use thiserror::Error;

use crate::camera::{Camera, CameraError};

pub use search::{estimate_sun, estimate_sun_in, SunPhoto};

/// Errors of the lighting estimation.
#[derive(Debug, Error)]
pub enum LightingError {
    #[error("--sun-from-shadow: {0}")]
    SunFromShadow(String),
    #[error("the photo is {photo_w}×{photo_h} but the camera is {cam_w}×{cam_h}")]
    SizeMismatch {
        photo_w: u32,
        photo_h: u32,
        cam_w: f64,
        cam_h: f64,
    },
    #[error("invalid camera: {0}")]
    Camera(#[from] CameraError),
}

/// A vertical object whose cast shadow may show the sun: a standing person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Caster {
    /// The image point of its feet on the ground (pixels).
    pub foot_px: DVec2,
    /// Its height (metres).
    pub height_m: f64,
    /// Its image box `[x1, y1, x2, y2]` (pixels): the ground behind it is hidden there.
    pub bbox: [f64; 4],
}

/// The sun as measured from the photo's cast shadows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SunEstimate {
    /// Azimuth (radians, the renderer's convention; see the module doc).
    pub azimuth: f64,
    /// Elevation above the ground plane (radians).
    pub elevation: f64,
    /// Shadow edge hardness in [0, 1]: 1 = as crisp as the sun's disc makes it, 0 = a wide blur.
    pub hardness: f32,
    /// Opacity of a full sun shadow on the ground: 1 − (shadowed / lit ground luminance).
    pub density: f32,
    /// The shadow's colour relative to its darkness (see the module doc), linear RGB.
    pub tint: [f32; 3],
    /// How many casters showed a shadow along the estimated direction.
    pub casters: usize,
}

/// What the photo says about the sun.
#[derive(Debug, Clone, PartialEq)]
pub enum SunFinding {
    Found(SunEstimate),
    /// No cast shadow was found (overcast, indoors, night, or nobody to cast one): why.
    NoSun(String),
}

/// Maps ground points `(x, 0, z)` to camera coordinates with one multiply-add per axis
/// (`c = o + x·a + z·b`), then to pixels: the ground-plane homography of a [`Camera`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct GroundProjector {
    o: DVec3,
    a: DVec3,
    b: DVec3,
    f: f64,
    pp: DVec2,
}

impl GroundProjector {
    pub(crate) fn new(cam: &Camera) -> Self {
        let rt = cam.rotation().transpose();
        Self {
            o: rt * DVec3::new(0.0, -cam.height_m, 0.0),
            a: rt * DVec3::X,
            b: rt * DVec3::Z,
            f: cam.focal_px,
            pp: cam.principal_point,
        }
    }

    /// Pixel of the ground point `(x, 0, z)`, or `None` behind the camera.
    #[inline]
    pub(crate) fn project(&self, x: f64, z: f64) -> Option<DVec2> {
        let c = self.o + self.a * x + self.b * z;
        if c.z >= -1e-9 {
            return None;
        }
        let d = -c.z;
        Some(DVec2::new(
            self.pp.x + self.f * c.x / d,
            self.pp.y - self.f * c.y / d,
        ))
    }
}

/// The shadow direction on the ground (unit, world x/z) of a sun at `azimuth`.
pub fn shadow_direction(azimuth: f64) -> DVec2 {
    DVec2::new(azimuth.sin(), -azimuth.cos())
}

/// The sun from one vertical object's foot and the tip of its shadow (image points): the azimuth
/// from the ground direction foot → tip, the elevation from the object's height over the
/// shadow's length on the ground, `atan(height / length)`. Returns `(azimuth, elevation)` in
/// radians.
pub fn sun_from_shadow(
    camera: &Camera,
    foot_px: DVec2,
    tip_px: DVec2,
    object_height_m: f64,
) -> Result<(f64, f64), LightingError> {
    let bad = |what: &str| LightingError::SunFromShadow(what.to_owned());
    if !(object_height_m.is_finite() && object_height_m > 0.0) {
        return Err(bad(
            "the object's height must be a positive number of metres",
        ));
    }
    let foot = camera
        .ground_point(foot_px)
        .map_err(|_| bad("the foot point is not on the ground (at or above the horizon)"))?;
    let tip = camera
        .ground_point(tip_px)
        .map_err(|_| bad("the shadow tip is not on the ground (at or above the horizon)"))?;
    let d = DVec2::new(tip.x - foot.x, tip.z - foot.z);
    let length = d.length();
    if length < 1e-3 {
        return Err(bad(
            "the foot and the shadow tip are the same ground point; give a tip away from the foot",
        ));
    }
    // Shadows fall along (sin a, −cos a).
    let azimuth = d.x.atan2(-d.y);
    let elevation = (object_height_m / length).atan();
    Ok((azimuth, elevation))
}

/// Checks that the photo and the camera have the same size.
pub(crate) fn check_size((w, h): (u32, u32), camera: &Camera) -> Result<(), LightingError> {
    if f64::from(w) != camera.width || f64::from(h) != camera.height {
        return Err(LightingError::SizeMismatch {
            photo_w: w,
            photo_h: h,
            cam_w: camera.width,
            cam_h: camera.height,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
        Camera::new(640.0, 480.0, f, 0.15, 0.03, 1.6).unwrap()
    }

    #[test]
    fn ground_projector_matches_the_camera() {
        let c = cam();
        let g = GroundProjector::new(&c);
        for (x, z) in [(0.5, -4.0), (-3.0, -12.0), (2.0, -7.5)] {
            let a = g.project(x, z).unwrap();
            let b = c.project(DVec3::new(x, 0.0, z)).unwrap();
            assert!((a - b).length() < 1e-9, "{a} {b}");
        }
        assert!(g.project(0.0, 5.0).is_none());
    }

    #[test]
    fn sun_from_shadow_inverts_a_known_shadow() {
        let c = cam();
        for (az, el) in [(60f64, 30f64), (-120.0, 45.0), (170.0, 20.0), (0.0, 60.0)] {
            let (a, e) = (az.to_radians(), el.to_radians());
            let foot = DVec3::new(0.4, 0.0, -6.0);
            let d = shadow_direction(a) * (1.7 / e.tan());
            let tip = foot + DVec3::new(d.x, 0.0, d.y);
            let (ra, re) =
                sun_from_shadow(&c, c.project(foot).unwrap(), c.project(tip).unwrap(), 1.7)
                    .unwrap();
            let da = (ra - a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(
                da.abs() < 1e-6 && (re - e).abs() < 1e-6,
                "{az} {el}: {ra} {re}"
            );
        }
        let p = DVec2::new(300.0, 400.0);
        assert!(sun_from_shadow(&c, p, p, 1.7).is_err());
        assert!(sun_from_shadow(&c, p, DVec2::new(300.0, 10.0), 1.7).is_err());
        assert!(sun_from_shadow(&c, p, DVec2::new(350.0, 420.0), -1.0).is_err());
    }
}
