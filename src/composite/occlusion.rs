//! What in the photo stands in front of the props: occlusion mattes from soft masks of nearer
//! things (people, from [`crate::detect::segment`]) and their depth on the ground plane.
//!
//! Each occluder is a soft mask standing upright at one ground distance (where its feet touch the
//! ground). Over the frame's rectangle two mattes are made:
//! - **prop**: an occluder hides a prop's pixel when it stands nearer than that prop (the nearest
//!   prop whose projected box holds the pixel; [`PropExtent`]);
//! - **shadow**: the ground shadow is cast on the ground, so an occluder hides it where it stands
//!   nearer than the ground seen at that pixel (the shadow behind a person never darkens them).
//!
//! A mask value is a probability: from [`OPAQUE_FROM`] up the pixel is the occluder's and shows the
//! photo unchanged; below [`TRANSPARENT_BELOW`] it is not; in between the matte ramps linearly
//! (a soft edge about a pixel wide, outside the 50 % contour). Where several occluders overlap,
//! the matte is the largest of their values.
//!
//! # Conventions
//! Image pixels as in [`crate::camera`], evaluated at pixel centres. Distances are metres on the
//! ground plane from the point under the camera. A matte value is the photo's opacity in front of
//! the rendered layer: 0 = the render shows, 1 = the photo stands in front.

use glam::{DVec2, DVec3};

use crate::camera::Camera;
use crate::render::{Frame, PixelRect};

/// Mask values from this up are fully the occluder's (a network's probability inside a person is
/// 0.9–1.0, not exactly 1; the 50 % contour is the mask's outline).
pub const OPAQUE_FROM: f32 = 0.5;
/// Mask values below this are not the occluder's (the low tail of a network's output).
pub const TRANSPARENT_BELOW: f32 = 0.2;

/// Matte value of a mask probability (see the module doc).
pub fn matte_of(p: f32) -> f32 {
    ((p - TRANSPARENT_BELOW) / (OPAQUE_FROM - TRANSPARENT_BELOW)).clamp(0.0, 1.0)
}

/// A soft mask of something standing on the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct Occluder {
    /// Top-left pixel of the mask's rectangle and its size (pixels).
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    /// Opacity in [0, 1] per pixel of the rectangle, row-major.
    pub alpha: Vec<f32>,
    /// Ground distance of where it stands (metres).
    pub distance_m: f64,
}

/// Where a rendered prop lies in the image and how far away it stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropExtent {
    /// Projected bounding box `[x1, y1, x2, y2]` (pixels).
    pub bbox_px: [f64; 4],
    /// Ground distance of the prop's centre (metres).
    pub distance_m: f64,
}

impl PropExtent {
    /// The extent of a prop from the world positions of its bounding box's corners: their
    /// projections' bounding box, and the ground distance of their centre. `None` when a corner
    /// is behind the camera.
    pub fn from_corners(camera: &Camera, corners: &[DVec3]) -> Option<Self> {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut centre = DVec3::ZERO;
        for &c in corners {
            let q = camera.project(c).ok()?;
            b = [b[0].min(q.x), b[1].min(q.y), b[2].max(q.x), b[3].max(q.y)];
            centre += c;
        }
        if corners.is_empty() {
            return None;
        }
        Some(Self {
            bbox_px: b,
            distance_m: ground_distance(centre / corners.len() as f64),
        })
    }
}

/// The eight corners of the box `[lo, hi]` (any frame).
pub fn box_corners(lo: DVec3, hi: DVec3) -> [DVec3; 8] {
    std::array::from_fn(|i| {
        DVec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// Ground distance (metres) of the point under the camera to a world point on the ground.
pub fn ground_distance(p: DVec3) -> f64 {
    p.x.hypot(p.z)
}

/// Ground distance of the ground seen at an image point (`f64::INFINITY` at and above the horizon).
pub fn ground_distance_at(camera: &Camera, p: DVec2) -> f64 {
    camera
        .ground_point(p)
        .map(ground_distance)
        .unwrap_or(f64::INFINITY)
}

/// The mattes over a frame's rectangle (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Occlusion {
    /// The frame rectangle the mattes cover (row-major, its width × height).
    pub rect: PixelRect,
    /// Occlusion of the props.
    pub prop: Vec<f32>,
    /// Occlusion of the ground shadow.
    pub shadow: Vec<f32>,
}

impl Occlusion {
    /// Nothing in front.
    pub fn none(frame: &Frame) -> Self {
        Self {
            rect: frame.rect,
            prop: vec![0.0; frame.rect.area()],
            shadow: vec![0.0; frame.rect.area()],
        }
    }

    /// Whether any pixel is occluded.
    pub fn is_empty(&self) -> bool {
        self.prop.iter().chain(&self.shadow).all(|&v| v <= 0.0)
    }

    /// The mattes of `occluders` in front of `props` over `frame`'s rectangle.
    pub fn build(
        camera: &Camera,
        frame: &Frame,
        occluders: &[Occluder],
        props: &[PropExtent],
    ) -> Self {
        let mut occ = Self::none(frame);
        let r = frame.rect;
        for o in occluders {
            let xs = o.x0.max(r.x)..(o.x0 + o.width).min(r.x + r.width);
            let ys = o.y0.max(r.y)..(o.y0 + o.height).min(r.y + r.height);
            for y in ys {
                for x in xs.clone() {
                    let a = matte_of(o.alpha[((y - o.y0) * o.width + (x - o.x0)) as usize]);
                    if a <= 0.0 {
                        continue;
                    }
                    let c = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
                    let i = ((y - r.y) * r.width + (x - r.x)) as usize;
                    if o.distance_m < ground_distance_at(camera, c) {
                        occ.shadow[i] = occ.shadow[i].max(a);
                    }
                    let prop_distance = props
                        .iter()
                        .filter(|p| {
                            let b = p.bbox_px;
                            c.x >= b[0] && c.x <= b[2] && c.y >= b[1] && c.y <= b[3]
                        })
                        .map(|p| p.distance_m)
                        .fold(f64::INFINITY, f64::min);
                    if o.distance_m < prop_distance {
                        occ.prop[i] = occ.prop[i].max(a);
                    }
                }
            }
        }
        occ
    }

    /// Whether it covers `frame` (same rectangle, buffer sizes).
    pub(super) fn fits(&self, frame: &Frame) -> bool {
        self.rect == frame.rect
            && self.prop.len() == frame.rect.area()
            && self.shadow.len() == frame.rect.area()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matte_is_opaque_from_the_half_contour() {
        assert_eq!(matte_of(0.5), 1.0);
        assert_eq!(matte_of(0.97), 1.0);
        assert_eq!(matte_of(0.2), 0.0);
        assert!((matte_of(0.35) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn ground_distance_grows_towards_the_horizon() {
        let cam = Camera::new(640.0, 480.0, 500.0, 0.1, 0.0, 1.6).unwrap();
        let near = ground_distance_at(&cam, DVec2::new(320.0, 470.0));
        let far = ground_distance_at(&cam, DVec2::new(320.0, 300.0));
        assert!(near < far && far.is_finite(), "{near} {far}");
        assert!(ground_distance_at(&cam, DVec2::new(320.0, 10.0)).is_infinite());
    }
}
