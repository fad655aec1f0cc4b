//! The camera model of *Single View Metrology in the Wild* (Zhu et al., ECCV 2020) and its
//! conversions.
//!
//! # Conventions
//!
//! These are the conventions of the whole crate; every other module uses them.
//!
//! * **Pixels**: `x` to the right, `y` down, origin at the top-left corner of the image. A pixel
//!   centre sits at half-integer coordinates (the top-left pixel covers `[0, 1) × [0, 1)`).
//! * **Principal point** `(cx, cy)`: the image centre `(W/2, H/2)` unless given.
//! * **Units**: metres for lengths in the world, pixels for image quantities, radians inside the
//!   library (degrees only at the CLI/JSON boundary, in fields whose names end in `_deg`).
//! * **Pitch** θ: positive when the camera looks **down**; the horizon is then *above* the principal
//!   point. In the roll-rectified frame the horizon row is `v0 = cy − f·tan θ`.
//! * **Roll** φ: positive when the horizon's **right** end is **higher** in the image (smaller `y`).
//! * **World**: right-handed, `x` right, `y` up, the camera looks along `−z` at zero pitch; the
//!   ground is the plane `y = 0`; the camera centre is at `(0, h_cam, 0)`.
//! * **Camera frame** (used by [`Camera::world_to_camera`]): OpenGL style, `x` right, `y` up, the
//!   camera looks along `−z`. Camera-to-world rotation is `R = Rx(−θ) · Rz(−φ)`.
//!
//! # The image-formation model
//!
//! Roll is a rotation about the optical axis, so it is removed exactly by rotating the image about
//! the principal point ([`Camera::rectify`]). In the roll-rectified frame a world point at ground
//! distance `Z` in front of the camera and height `Y` is seen at a depression angle
//! `α = atan((h_cam − Y)/Z)` below the horizontal, and lands on row
//!
//! ```text
//! v = cy + f · tan(α − θ)
//! ```
//!
//! which is the paper's Eq. 2–3 (bottom: `Y = 0`, top: `Y = h_obj`) in its full perspective form,
//! with no small-angle approximation. Inverting it for a box with bottom row `v_b` and top row
//! `v_t` gives the ground distance `Z = h_cam / tan α_b` and the object height
//! `h_obj = h_cam · (1 − tan α_t / tan α_b)`, where `α = θ + atan((v − cy)/f)`.
//!
//! Hoiem et al.'s approximation (paper Eq. 4), `h_obj = h_cam (v_b − v_t)/(v_b − v0)`, is kept in
//! [`hoiem_object_height`] for the baselines; it is exact at zero pitch.

use std::f64::consts::FRAC_PI_2;

use glam::{DMat3, DVec2, DVec3};
use thiserror::Error;

/// Diagonal of a 36 × 24 mm full-frame ("35 mm") sensor, in mm: `sqrt(36² + 24²)`. The
/// 35 mm-equivalent focal length is defined over the diagonal (CIPA DC-008, Exif
/// `FocalLengthIn35mmFilm`).
pub const FULL_FRAME_DIAGONAL_MM: f64 = 43.266_615_305_567_875;

/// Smallest depression angle (radians) accepted for a ground point: closer to the horizon than this
/// the ground distance is beyond ~100 km for a 1.7 m camera and the geometry is meaningless.
const MIN_DEPRESSION_RAD: f64 = 1e-5;

/// Errors of the camera model.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CameraError {
    /// A parameter is outside its physical range.
    #[error("invalid camera parameter {name} = {value}: {why}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    /// The bottom of a ground-standing object is on or above the horizon, so it cannot touch the
    /// ground in front of the camera.
    #[error(
        "the object's bottom (row {v_bottom:.1}) is not below the horizon (row {v_horizon:.1})"
    )]
    BottomAboveHorizon { v_bottom: f64, v_horizon: f64 },
    /// The point (or the ray to it) is behind the camera.
    #[error("the point is behind the camera")]
    BehindCamera,
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, CameraError>;

/// Vertical field of view (radians) → focal length in pixels: `f = ½·H / tan(½·vfov)`.
pub fn focal_from_vfov(vfov: f64, image_height: f64) -> Result<f64> {
    check_range(
        "vfov",
        vfov,
        1e-4,
        std::f64::consts::PI - 1e-4,
        "must be in (0°, 180°)",
    )?;
    check_positive("image_height", image_height)?;
    Ok(0.5 * image_height / (0.5 * vfov).tan())
}

/// Focal length in pixels → vertical field of view (radians).
pub fn vfov_from_focal(focal_px: f64, image_height: f64) -> Result<f64> {
    check_positive("focal_px", focal_px)?;
    check_positive("image_height", image_height)?;
    Ok(2.0 * (0.5 * image_height / focal_px).atan())
}

/// 35 mm-equivalent focal length (mm, diagonal definition) → focal length in pixels.
pub fn focal_px_from_35mm(focal_35mm: f64, width: f64, height: f64) -> Result<f64> {
    check_positive("focal_35mm", focal_35mm)?;
    check_positive("width", width)?;
    check_positive("height", height)?;
    Ok(focal_35mm * width.hypot(height) / FULL_FRAME_DIAGONAL_MM)
}

/// Focal length in pixels → 35 mm-equivalent focal length (mm, diagonal definition).
pub fn focal_35mm_from_px(focal_px: f64, width: f64, height: f64) -> Result<f64> {
    check_positive("focal_px", focal_px)?;
    check_positive("width", width)?;
    check_positive("height", height)?;
    Ok(focal_px * FULL_FRAME_DIAGONAL_MM / width.hypot(height))
}

/// Pitch (radians, + looking down) → horizon row in the roll-rectified frame: `v0 = cy − f·tan θ`.
pub fn horizon_row_from_pitch(pitch: f64, focal_px: f64, cy: f64) -> f64 {
    cy - focal_px * pitch.tan()
}

/// Horizon row in the roll-rectified frame → pitch (radians): `θ = atan((cy − v0)/f)`.
pub fn pitch_from_horizon_row(v0: f64, focal_px: f64, cy: f64) -> f64 {
    ((cy - v0) / focal_px).atan()
}

/// Hoiem et al.'s approximate object height (paper Eq. 4):
/// `h_obj = h_cam · (v_b − v_t)/(v_b − v0)`, rows in y-down pixels of the roll-rectified frame.
///
/// Exact at zero pitch; used only by the baselines.
pub fn hoiem_object_height(h_cam: f64, v_top: f64, v_bottom: f64, v_horizon: f64) -> Result<f64> {
    if v_bottom <= v_horizon {
        return Err(CameraError::BottomAboveHorizon {
            v_bottom,
            v_horizon,
        });
    }
    Ok(h_cam * (v_bottom - v_top) / (v_bottom - v_horizon))
}

/// Hoiem et al.'s approximate camera height from one object of known height (inverse of Eq. 4).
pub fn hoiem_camera_height(h_obj: f64, v_top: f64, v_bottom: f64, v_horizon: f64) -> Result<f64> {
    if v_bottom <= v_horizon {
        return Err(CameraError::BottomAboveHorizon {
            v_bottom,
            v_horizon,
        });
    }
    if v_bottom <= v_top {
        return Err(CameraError::InvalidParameter {
            name: "v_top",
            value: v_top,
            why: "the box top must be above its bottom",
        });
    }
    Ok(h_obj * (v_bottom - v_horizon) / (v_bottom - v_top))
}

/// The horizon line in image coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HorizonLine {
    /// y of the horizon at x = 0.
    pub y_at_left: f64,
    /// y of the horizon at x = image width.
    pub y_at_right: f64,
}

/// Pinhole camera of the paper's model: square pixels, no skew, known image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: f64,
    /// Image height in pixels.
    pub height: f64,
    /// Focal length in pixels.
    pub focal_px: f64,
    /// Principal point in pixels.
    pub principal_point: DVec2,
    /// Pitch θ in radians, positive looking down.
    pub pitch: f64,
    /// Roll φ in radians, positive when the horizon's right end is higher.
    pub roll: f64,
    /// Height of the camera centre above the ground plane, metres.
    pub height_m: f64,
}

/// An object's placement recovered from its box: ground distance and height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundObject {
    /// Distance along the ground from the camera's foot point to the object's foot, measured
    /// along the camera's forward direction (metres).
    pub distance_m: f64,
    /// Object height (metres).
    pub height_m: f64,
}

impl Camera {
    /// A camera with the principal point at the image centre. Validates every value.
    pub fn new(
        width: f64,
        height: f64,
        focal_px: f64,
        pitch: f64,
        roll: f64,
        height_m: f64,
    ) -> Result<Self> {
        Self::with_principal_point(
            width,
            height,
            focal_px,
            DVec2::new(0.5 * width, 0.5 * height),
            pitch,
            roll,
            height_m,
        )
    }

    /// A camera with an explicit principal point. Validates every value.
    pub fn with_principal_point(
        width: f64,
        height: f64,
        focal_px: f64,
        principal_point: DVec2,
        pitch: f64,
        roll: f64,
        height_m: f64,
    ) -> Result<Self> {
        check_positive("width", width)?;
        check_positive("height", height)?;
        check_positive("focal_px", focal_px)?;
        check_range(
            "pitch",
            pitch,
            -FRAC_PI_2 + 1e-6,
            FRAC_PI_2 - 1e-6,
            "must be in (−90°, 90°)",
        )?;
        check_range(
            "roll",
            roll,
            -FRAC_PI_2,
            FRAC_PI_2,
            "must be in [−90°, 90°]",
        )?;
        check_positive("camera height", height_m)?;
        if !principal_point.is_finite() {
            return Err(CameraError::InvalidParameter {
                name: "principal_point",
                value: f64::NAN,
                why: "must be finite",
            });
        }
        Ok(Self {
            width,
            height,
            focal_px,
            principal_point,
            pitch,
            roll,
            height_m,
        })
    }

    /// Vertical field of view, radians.
    pub fn vfov(&self) -> f64 {
        2.0 * (0.5 * self.height / self.focal_px).atan()
    }

    /// Focal length in 35 mm-equivalent millimetres (diagonal definition).
    pub fn focal_35mm(&self) -> f64 {
        self.focal_px * FULL_FRAME_DIAGONAL_MM / self.width.hypot(self.height)
    }

    /// Horizon row in the roll-rectified frame, `v0 = cy − f·tan θ`.
    pub fn horizon_row(&self) -> f64 {
        horizon_row_from_pitch(self.pitch, self.focal_px, self.principal_point.y)
    }

    /// The horizon line in image coordinates (accounts for roll).
    pub fn horizon_line(&self) -> HorizonLine {
        // Points of the horizon in the rectified frame: y' = v0 − cy relative to the principal
        // point; map x = 0 and x = W back. Solve for the image y at a given image x.
        let (s, c) = self.roll.sin_cos();
        let d = self.horizon_row() - self.principal_point.y; // rectified offset (y down)
                                                             // Image point q (relative to pp) is on the horizon when q.x·sin φ + q.y·cos φ = d.
        let y_at = |x: f64| {
            let qx = x - self.principal_point.x;
            self.principal_point.y + (d - qx * s) / c
        };
        HorizonLine {
            y_at_left: y_at(0.0),
            y_at_right: y_at(self.width),
        }
    }

    /// Image point → roll-rectified frame (rotation about the principal point that makes the
    /// horizon horizontal). The principal point is fixed.
    pub fn rectify(&self, p: DVec2) -> DVec2 {
        let (s, c) = self.roll.sin_cos();
        let q = p - self.principal_point;
        self.principal_point + DVec2::new(q.x * c - q.y * s, q.x * s + q.y * c)
    }

    /// Roll-rectified frame → image point (inverse of [`Camera::rectify`]).
    pub fn unrectify(&self, p: DVec2) -> DVec2 {
        let (s, c) = self.roll.sin_cos();
        let q = p - self.principal_point;
        self.principal_point + DVec2::new(q.x * c + q.y * s, -q.x * s + q.y * c)
    }

    /// Camera-to-world rotation `R = Rx(−θ)·Rz(−φ)` (camera frame: x right, y up, looking −z).
    pub fn rotation(&self) -> DMat3 {
        DMat3::from_rotation_x(-self.pitch) * DMat3::from_rotation_z(-self.roll)
    }

    /// Camera centre in world coordinates.
    pub fn centre(&self) -> DVec3 {
        DVec3::new(0.0, self.height_m, 0.0)
    }

    /// World point → camera frame.
    pub fn world_to_camera(&self, p: DVec3) -> DVec3 {
        self.rotation().transpose() * (p - self.centre())
    }

    /// Project a world point to pixels. Errors if it is not in front of the camera.
    pub fn project(&self, p: DVec3) -> Result<DVec2> {
        let c = self.world_to_camera(p);
        if c.z >= 0.0 {
            return Err(CameraError::BehindCamera);
        }
        let depth = -c.z;
        Ok(DVec2::new(
            self.principal_point.x + self.focal_px * c.x / depth,
            self.principal_point.y - self.focal_px * c.y / depth,
        ))
    }

    /// Back-project a pixel onto the ground plane `y = 0`.
    pub fn ground_point(&self, p: DVec2) -> Result<DVec3> {
        let ray_c = DVec3::new(
            (p.x - self.principal_point.x) / self.focal_px,
            -(p.y - self.principal_point.y) / self.focal_px,
            -1.0,
        );
        let ray = self.rotation() * ray_c;
        if ray.y >= -1e-12 {
            let r = self.rectify(p);
            return Err(CameraError::BottomAboveHorizon {
                v_bottom: r.y,
                v_horizon: self.horizon_row(),
            });
        }
        let t = self.height_m / -ray.y;
        Ok(self.centre() + ray * t)
    }

    /// Depression angle (radians below the horizontal) of the ray through rectified row `v`.
    pub fn depression_of_row(&self, v: f64) -> f64 {
        self.pitch + ((v - self.principal_point.y) / self.focal_px).atan()
    }

    /// Rectified row of a point at ground distance `distance_m` (forward) and height `y_m`
    /// (paper Eq. 2–3, full perspective form).
    pub fn row_of_point(&self, distance_m: f64, y_m: f64) -> Result<f64> {
        if distance_m <= 0.0 || !distance_m.is_finite() {
            return Err(CameraError::BehindCamera);
        }
        let alpha = ((self.height_m - y_m) / distance_m).atan();
        let off = alpha - self.pitch;
        if off.abs() >= FRAC_PI_2 - 1e-9 {
            return Err(CameraError::BehindCamera);
        }
        Ok(self.principal_point.y + self.focal_px * off.tan())
    }

    /// Rows `(v_t, v_b)` (rectified, y down) of a vertical object of height `h_obj` standing on the
    /// ground at distance `distance_m` (paper Eq. 2–3).
    pub fn project_object(&self, distance_m: f64, h_obj: f64) -> Result<(f64, f64)> {
        check_positive("object height", h_obj)?;
        let v_b = self.row_of_point(distance_m, 0.0)?;
        let v_t = self.row_of_point(distance_m, h_obj)?;
        Ok((v_t, v_b))
    }

    /// Ground distance of a point whose foot is on rectified row `v_b`.
    pub fn distance_of_bottom_row(&self, v_b: f64) -> Result<f64> {
        check_finite("v_bottom", v_b)?;
        let alpha_b = self.depression_of_row(v_b);
        if alpha_b <= MIN_DEPRESSION_RAD {
            return Err(CameraError::BottomAboveHorizon {
                v_bottom: v_b,
                v_horizon: self.horizon_row(),
            });
        }
        if alpha_b >= FRAC_PI_2 {
            return Err(CameraError::BehindCamera);
        }
        Ok(self.height_m / alpha_b.tan())
    }

    /// Inverse of [`Camera::project_object`]: object height and ground distance from its rows.
    pub fn invert_object(&self, v_t: f64, v_b: f64) -> Result<GroundObject> {
        check_finite("v_top", v_t)?;
        check_finite("v_bottom", v_b)?;
        if v_t >= v_b {
            return Err(CameraError::InvalidParameter {
                name: "v_top",
                value: v_t,
                why: "the box top must be above its bottom",
            });
        }
        let z = self.distance_of_bottom_row(v_b)?;
        let ratio = object_height_ratio(self.depression_of_row(v_t), self.depression_of_row(v_b))?;
        Ok(GroundObject {
            distance_m: z,
            height_m: self.height_m * ratio,
        })
    }
}

/// `h_obj / h_cam = 1 − tan α_t / tan α_b` for depression angles of the box top and bottom.
pub fn object_height_ratio(alpha_t: f64, alpha_b: f64) -> Result<f64> {
    check_finite("alpha_top", alpha_t)?;
    check_finite("alpha_bottom", alpha_b)?;
    if alpha_b <= MIN_DEPRESSION_RAD {
        return Err(CameraError::BottomAboveHorizon {
            v_bottom: alpha_b,
            v_horizon: 0.0,
        });
    }
    if alpha_b >= FRAC_PI_2 || alpha_t <= -FRAC_PI_2 {
        return Err(CameraError::BehindCamera);
    }
    Ok(1.0 - alpha_t.tan() / alpha_b.tan())
}

fn check_positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(CameraError::InvalidParameter {
            name,
            value,
            why: "must be a positive finite number",
        })
    }
}

fn check_finite(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(CameraError::InvalidParameter {
            name,
            value,
            why: "must be finite",
        })
    }
}

fn check_range(name: &'static str, value: f64, lo: f64, hi: f64, why: &'static str) -> Result<()> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(CameraError::InvalidParameter { name, value, why })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    fn cam(pitch_deg: f64, roll_deg: f64, vfov_deg: f64, h: f64) -> Camera {
        let f = focal_from_vfov(deg(vfov_deg), 1080.0).unwrap();
        Camera::new(1920.0, 1080.0, f, deg(pitch_deg), deg(roll_deg), h).unwrap()
    }

    #[test]
    fn fov_focal_round_trip() {
        for vfov in [10.0, 39.15, 60.0, 120.0] {
            let f = focal_from_vfov(deg(vfov), 480.0).unwrap();
            assert!((vfov_from_focal(f, 480.0).unwrap() - deg(vfov)).abs() < 1e-12);
        }
        // YUD calibration: f = 674.9 px at 640×480 is a 39.15° vfov.
        let v = vfov_from_focal(674.9, 480.0).unwrap().to_degrees();
        assert!((v - 39.15).abs() < 0.01, "{v}");
        let f35 = focal_35mm_from_px(1000.0, 4000.0, 3000.0).unwrap();
        assert!((focal_px_from_35mm(f35, 4000.0, 3000.0).unwrap() - 1000.0).abs() < 1e-9);
        // A 3:2 full-frame image: the 35 mm focal equals the focal in "pixels of 1 mm".
        assert!((focal_35mm_from_px(50.0, 36.0, 24.0).unwrap() - 50.0).abs() < 1e-9);
        assert!(focal_from_vfov(0.0, 480.0).is_err());
        assert!(focal_from_vfov(f64::NAN, 480.0).is_err());
    }

    #[test]
    fn pitch_horizon_signs() {
        // Looking down: horizon above the principal point (smaller y).
        let v0 = horizon_row_from_pitch(deg(10.0), 1000.0, 540.0);
        assert!(v0 < 540.0);
        assert!((pitch_from_horizon_row(v0, 1000.0, 540.0) - deg(10.0)).abs() < 1e-12);
    }

    #[test]
    fn horizon_matches_projection_of_far_ground_points() {
        for (p, r) in [(0.0, 0.0), (12.0, 0.0), (-8.0, 5.0), (20.0, -15.0)] {
            let c = cam(p, r, 60.0, 1.6);
            let line = c.horizon_line();
            // Far ground points straight ahead and to the sides approach the horizon.
            for x in [-1e6, 0.0, 1e6] {
                let q = c.project(DVec3::new(x, 0.0, -1e9)).unwrap();
                let y_line = line.y_at_left + (line.y_at_right - line.y_at_left) * q.x / c.width;
                assert!(
                    (q.y - y_line).abs() < 1e-3,
                    "pitch {p} roll {r}: {q} vs {y_line}"
                );
            }
            // Positive roll raises the right end.
            if r > 0.0 {
                assert!(line.y_at_right < line.y_at_left);
            }
            if r < 0.0 {
                assert!(line.y_at_right > line.y_at_left);
            }
        }
        // Positive pitch puts the horizon above the centre.
        let c = cam(10.0, 0.0, 60.0, 1.6);
        assert!(c.horizon_line().y_at_left < 540.0);
    }

    #[test]
    fn rows_match_full_projection() {
        for (p, r) in [(0.0, 0.0), (25.0, 0.0), (-25.0, 10.0)] {
            let c = cam(p, r, 50.0, 2.3);
            let z = 7.0;
            let x = 0.0;
            let (vt, vb) = c.project_object(z, 1.7).unwrap();
            // Full projection of the object's foot and head, then rectified.
            let foot = c.rectify(c.project(DVec3::new(x, 0.0, -z)).unwrap());
            let head = c.rectify(c.project(DVec3::new(x, 1.7, -z)).unwrap());
            assert!((foot.y - vb).abs() < 1e-9, "{} {}", foot.y, vb);
            assert!((head.y - vt).abs() < 1e-9);
            // Ground back-projection.
            let g = c
                .ground_point(c.project(DVec3::new(1.5, 0.0, -z)).unwrap())
                .unwrap();
            assert!((g - DVec3::new(1.5, 0.0, -z)).length() < 1e-9);
        }
    }

    #[test]
    fn project_invert_round_trip() {
        for pitch in [-30.0, -10.0, 0.0, 5.0, 30.0] {
            for vfov in [25.0, 60.0, 90.0] {
                for h in [0.5, 1.6, 5.0] {
                    let c = cam(pitch, 0.0, vfov, h);
                    for z in [2.0, 5.0, 30.0] {
                        for h_obj in [0.3, 1.7, 4.0] {
                            let Ok((vt, vb)) = c.project_object(z, h_obj) else {
                                continue;
                            };
                            let g = c.invert_object(vt, vb).unwrap();
                            assert!((g.height_m - h_obj).abs() < 1e-9, "{g:?}");
                            assert!((g.distance_m - z).abs() < 1e-9 * z.max(1.0));
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn hoiem_agrees_in_the_limit() {
        // Exact at zero pitch, for any focal.
        let c = cam(0.0, 0.0, 60.0, 1.6);
        let (vt, vb) = c.project_object(6.0, 1.7).unwrap();
        let h = hoiem_object_height(1.6, vt, vb, c.horizon_row()).unwrap();
        assert!((h - 1.7).abs() < 1e-9);
        // As pitch → 0 the error vanishes.
        let mut last = f64::INFINITY;
        for pitch in [20.0, 10.0, 5.0, 1.0, 0.1] {
            let c = cam(pitch, 0.0, 60.0, 1.6);
            let (vt, vb) = c.project_object(6.0, 1.7).unwrap();
            let err = (hoiem_object_height(1.6, vt, vb, c.horizon_row()).unwrap() - 1.7).abs();
            assert!(err < last);
            last = err;
        }
        assert!(last < 1e-3);
        // As focal → ∞ (for a fixed object size in pixels) the error vanishes too.
        let mut last = f64::INFINITY;
        for vfov in [60.0, 20.0, 5.0, 1.0] {
            let c = cam(15.0, 0.0, vfov, 1.6);
            let z = 6.0 * 60.0 / vfov;
            let (vt, vb) = c.project_object(z, 1.7).unwrap();
            let err = (hoiem_object_height(1.6, vt, vb, c.horizon_row()).unwrap() - 1.7).abs();
            assert!(err < last, "{vfov}: {err}");
            last = err;
        }
        assert!(last < 2e-3, "{last}");
    }

    #[test]
    fn degenerate_cases_are_typed_errors() {
        let c = cam(0.0, 0.0, 60.0, 1.6);
        let v0 = c.horizon_row();
        assert!(matches!(
            c.invert_object(v0 - 100.0, v0 - 10.0),
            Err(CameraError::BottomAboveHorizon { .. })
        ));
        assert!(matches!(
            c.invert_object(v0 - 100.0, v0),
            Err(CameraError::BottomAboveHorizon { .. })
        ));
        assert!(matches!(
            c.project_object(-1.0, 1.7),
            Err(CameraError::BehindCamera)
        ));
        assert!(matches!(
            c.project(DVec3::new(0.0, 1.0, 5.0)),
            Err(CameraError::BehindCamera)
        ));
        // Camera looking steeply down: a very tall object's top is behind the image plane.
        let steep = cam(80.0, 0.0, 60.0, 1.0);
        assert!(matches!(
            steep.project_object(0.5, 50.0),
            Err(CameraError::BehindCamera)
        ));
        assert!(hoiem_object_height(1.6, 10.0, v0 - 1.0, v0).is_err());
        assert!(Camera::new(640.0, 480.0, 500.0, 0.0, 0.0, -1.0).is_err());
        assert!(Camera::new(640.0, 480.0, f64::NAN, 0.0, 0.0, 1.0).is_err());
        assert!(Camera::new(640.0, 480.0, 500.0, 2.0, 0.0, 1.0).is_err());
        // No NaN escapes the inverse.
        for v in [f64::NAN, f64::INFINITY] {
            assert!(c.invert_object(v, v0 + 50.0).is_err());
            assert!(c.invert_object(v0 + 10.0, v).is_err());
        }
    }

    #[test]
    fn rectify_round_trip() {
        let c = cam(5.0, 12.0, 60.0, 1.6);
        let p = DVec2::new(100.0, 900.0);
        assert!((c.unrectify(c.rectify(p)) - p).length() < 1e-9);
    }
}
