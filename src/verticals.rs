//! Thin vertical things standing on the ground (poles, bollards, sign posts, building corners),
//! found from the photo's line segments and the ground plane, so that a prop is never placed
//! where a nearer one's outline crosses it (occluding it correctly would need its mask).
//!
//! A segment is an upright outline when it points, within [`MAX_TILT_DEG`], along the image of the
//! world's vertical at its lower end (the camera's pitch and roll make verticals converge), is at
//! least [`MIN_LENGTH_FRAC`] of the image height long and its lower end is on the ground (below the
//! horizon). Collinear pieces of one outline (a pole cut by a sign) are joined: the outline runs
//! from the lowest lower end to the highest upper end. Where it stands is the ground point under
//! its lower end.
//!
//! Known limits: an outline whose lower end is hidden or low in contrast starts higher in the
//! image, so it seems farther than it is and may not keep a prop away; a line on the ground that
//! runs straight away from the camera looks upright within a few pixels of the image's central
//! column and is taken for one.
//!
//! # Conventions
//! Image pixels as in [`crate::camera`]; ground distances in metres from the point under the camera.

use glam::{DVec2, DVec3};
use image::RgbImage;

use crate::calibrate::{detect_segments, lsd::Segment};
use crate::camera::Camera;

/// Largest angle (degrees) between a segment and the image of the vertical at its lower end: LSD's
/// segments of a straight edge 50 px long are within about 1°; 2° leaves room for a leaning pole
/// and the calibration's roll error (0.1–0.6° median, README "Calibration").
pub const MAX_TILT_DEG: f64 = 2.0;
/// Shortest outline, as a fraction of the image height: shorter upright segments are mostly texture
/// (window frames, paving joints).
pub const MIN_LENGTH_FRAC: f64 = 0.05;
/// Pieces whose lines pass within this many pixels of each other at their rows are one outline.
pub const JOIN_OFFSET_PX: f64 = 2.5;

/// One upright outline standing on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vertical {
    /// Lower end (on the ground), pixels.
    pub bottom: DVec2,
    /// Upper end, pixels.
    pub top: DVec2,
    /// Ground distance of where it stands (metres).
    pub distance_m: f64,
}

impl Vertical {
    /// The outline's x at image row `y` (on the line through its ends).
    pub fn x_at(&self, y: f64) -> f64 {
        let d = self.top - self.bottom;
        if d.y.abs() < 1e-9 {
            return self.bottom.x;
        }
        self.bottom.x + d.x * (y - self.bottom.y) / d.y
    }

    /// Whether the outline crosses the image box `[x1, y1, x2, y2]`.
    pub fn crosses(&self, b: &[f64; 4]) -> bool {
        let (y0, y1) = (b[1].max(self.top.y), b[3].min(self.bottom.y));
        if y0 >= y1 {
            return false;
        }
        let (xa, xb) = (self.x_at(y0), self.x_at(y1));
        xa.max(xb) > b[0] && xa.min(xb) < b[2]
    }
}

/// The nearer outline crossing an image box of something standing `distance_m` away, if any.
pub fn nearer_crossing<'a>(
    verticals: &'a [Vertical],
    image_box: &[f64; 4],
    distance_m: f64,
) -> Option<&'a Vertical> {
    verticals
        .iter()
        .find(|v| v.distance_m < distance_m && v.crosses(image_box))
}

/// The image direction of the world's vertical at a pixel (unit, pointing up in the world): the
/// image of a small upward step from a point on the pixel's ray.
fn vertical_direction(camera: &Camera, p: DVec2) -> Option<DVec2> {
    let ray = DVec3::new(
        (p.x - camera.principal_point.x) / camera.focal_px,
        -(p.y - camera.principal_point.y) / camera.focal_px,
        -1.0,
    );
    let x = camera.centre() + camera.rotation() * ray;
    let q = camera.project(x + DVec3::Y * RAY_STEP_M).ok()?;
    (q - p).try_normalize()
}

/// Step (metres, at 1 m along the ray) of [`vertical_direction`]: small against the distance, so
/// the image direction is the tangent's.
const RAY_STEP_M: f64 = 1e-3;

/// Ground distance of the ground seen at a pixel, `None` at and above the horizon.
fn ground_distance(camera: &Camera, p: DVec2) -> Option<f64> {
    camera.ground_point(p).ok().map(|g| g.x.hypot(g.z))
}

/// Whether a point lies inside a box `[x1, y1, x2, y2]`.
fn inside(p: DVec2, b: &[f64; 4]) -> bool {
    p.x >= b[0] && p.x <= b[2] && p.y >= b[1] && p.y <= b[3]
}

/// Upright outlines among line segments (see the module doc); segments lying inside one of the
/// `excluded` boxes (people: their masks occlude) are left out.
pub fn verticals_of_segments(
    camera: &Camera,
    segments: &[Segment],
    excluded: &[[f64; 4]],
) -> Vec<Vertical> {
    let min_len = MIN_LENGTH_FRAC * camera.height;
    let cos_max = MAX_TILT_DEG.to_radians().cos();
    let mut pieces: Vec<(DVec2, DVec2)> = Vec::new();
    for s in segments {
        if s.length() < min_len {
            continue;
        }
        let (a, b) = (DVec2::from(s.p1), DVec2::from(s.p2));
        if excluded.iter().any(|e| inside(a, e) && inside(b, e)) {
            continue;
        }
        let (bottom, top) = if a.y >= b.y { (a, b) } else { (b, a) };
        let Some(up) = vertical_direction(camera, bottom) else {
            continue;
        };
        let Some(dir) = (top - bottom).try_normalize() else {
            continue;
        };
        if dir.dot(up) >= cos_max {
            pieces.push((bottom, top));
        }
    }
    // Join collinear pieces, longest first.
    pieces.sort_by(|p, q| (q.0 - q.1).length().total_cmp(&(p.0 - p.1).length()));
    let mut joined: Vec<(DVec2, DVec2)> = Vec::new();
    for (bottom, top) in pieces {
        let line = Vertical {
            bottom,
            top,
            distance_m: 0.0,
        };
        let same = joined.iter_mut().find(|(b, t)| {
            let other = Vertical {
                bottom: *b,
                top: *t,
                distance_m: 0.0,
            };
            (other.x_at(bottom.y) - bottom.x).abs() < JOIN_OFFSET_PX
                && (other.x_at(top.y) - top.x).abs() < JOIN_OFFSET_PX
                && (line.x_at(b.y) - b.x).abs() < JOIN_OFFSET_PX
        });
        match same {
            Some((b, t)) => {
                if bottom.y > b.y {
                    *b = bottom;
                }
                if top.y < t.y {
                    *t = top;
                }
            }
            None => joined.push((bottom, top)),
        }
    }
    joined
        .into_iter()
        .filter_map(|(bottom, top)| {
            let distance_m = ground_distance(camera, bottom)?;
            Some(Vertical {
                bottom,
                top,
                distance_m,
            })
        })
        .collect()
}

/// Upright outlines in a photo (its line segments, [`detect_segments`]), leaving out those inside
/// the `excluded` boxes.
pub fn find_verticals(camera: &Camera, photo: &RgbImage, excluded: &[[f64; 4]]) -> Vec<Vertical> {
    let segs = detect_segments(&image::DynamicImage::ImageRgb8(photo.clone()));
    verticals_of_segments(camera, &segs, excluded)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::new(640.0, 480.0, 600.0, 12f64.to_radians(), 0.0, 1.6).unwrap()
    }

    fn seg(a: DVec2, b: DVec2) -> Segment {
        Segment {
            p1: a.to_array(),
            p2: b.to_array(),
            width: 2.0,
            log_nfa: 10.0,
        }
    }

    /// The image segment of a world pole at ground (x, z) from height y0 to y1.
    fn pole(c: &Camera, x: f64, z: f64, y0: f64, y1: f64) -> Segment {
        let a = c.project(DVec3::new(x, y0, z)).unwrap();
        let b = c.project(DVec3::new(x, y1, z)).unwrap();
        seg(a, b)
    }

    #[test]
    fn poles_are_found_and_ground_lines_are_not() {
        let c = cam();
        let segs = vec![
            // A pole 3 m tall, 6 m ahead and 1.5 m right, cut by a sign at 1.2–1.6 m.
            pole(&c, 1.5, -6.0, 0.0, 1.2),
            pole(&c, 1.5, -6.0, 1.6, 3.0),
            // A line on the ground running away from the camera, 2 m to the left.
            seg(
                c.project(DVec3::new(-2.0, 0.0, -4.0)).unwrap(),
                c.project(DVec3::new(-2.0, 0.0, -12.0)).unwrap(),
            ),
            // A leaning line (10° off vertical).
            seg(
                DVec2::new(100.0, 400.0),
                DVec2::new(100.0 + 200.0 * 0.176, 200.0),
            ),
            // Too short.
            pole(&c, -1.0, -8.0, 0.0, 0.05),
        ];
        let v = verticals_of_segments(&c, &segs, &[]);
        assert!(verticals_of_segments(&c, &segs, &[[0.0, 0.0, 640.0, 480.0]]).is_empty());
        assert_eq!(v.len(), 1, "{v:?}");
        let p = v[0];
        assert!((p.distance_m - 1.5f64.hypot(6.0)).abs() < 0.05, "{p:?}");
        let top = c.project(DVec3::new(1.5, 3.0, -6.0)).unwrap();
        assert!((p.top - top).length() < 1e-6, "{p:?} {top:?}");
    }

    #[test]
    fn a_nearer_pole_crossing_a_box_is_reported() {
        let c = cam();
        let v = verticals_of_segments(&c, &[pole(&c, 0.0, -5.0, 0.0, 3.0)], &[]);
        let at = |z: f64| {
            let a = c.project(DVec3::new(-0.3, 0.0, z)).unwrap();
            let b = c.project(DVec3::new(0.3, 1.0, z)).unwrap();
            [a.x.min(b.x), b.y, a.x.max(b.x), a.y]
        };
        // Behind the pole: crossed. In front of it: not (the pole is farther).
        assert!(nearer_crossing(&v, &at(-8.0), 8.0).is_some());
        assert!(nearer_crossing(&v, &at(-3.0), 3.0).is_none());
        // Behind but beside it: not crossed.
        let mut side = at(-8.0);
        side[0] += 200.0;
        side[2] += 200.0;
        assert!(nearer_crossing(&v, &side, 8.0).is_none());
    }
}
