//! View, projection and light matrices built from [`Camera`], plus the pixel rectangle that a
//! frame must cover.
//!
//! # Conventions
//! Projection to wgpu clip space with **reverse-Z, infinite far plane**: depth = `near / d`
//! where `d` is the distance along the optical axis (1 at the near plane, → 0 at infinity),
//! cleared to 0 and compared with `Greater`. The projection is off-centre: it reproduces
//! [`Camera::project`] exactly for a sub-rectangle of the image (pixel `(u, v)` of the full image
//! lands at `(u − x0, v − y0)` of the target), with pixel centres at half-integers as wgpu
//! rasterises them.

use glam::{DMat3, DMat4, DVec2, DVec3, DVec4, Mat4, Vec3};

use crate::camera::Camera;

/// Near plane distance of the prop projection (metres): props closer than this are clipped.
pub const NEAR_M: f64 = 0.05;

/// An axis-aligned pixel rectangle of the full image (`x`, `y` of its top-left corner).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PixelRect {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl PixelRect {
    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width as usize * self.height as usize
    }
    /// Whether it covers no pixel.
    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }
    /// Whether full-image pixel `(x, y)` lies inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && y >= self.y && x - self.x < self.width && y - self.y < self.height
    }
}

/// Camera-to-world matrix `[R | centre]`.
pub fn camera_to_world(cam: &Camera) -> DMat4 {
    let r = cam.rotation();
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        cam.centre().extend(1.0),
    )
}

/// World-to-camera (view) matrix, the inverse of [`camera_to_world`].
pub fn view_matrix(cam: &Camera) -> DMat4 {
    let rt: DMat3 = cam.rotation().transpose();
    let t = -(rt * cam.centre());
    DMat4::from_cols(
        rt.x_axis.extend(0.0),
        rt.y_axis.extend(0.0),
        rt.z_axis.extend(0.0),
        t.extend(1.0),
    )
}

/// Off-centre reverse-Z projection for the sub-rectangle `rect` of the image.
pub fn projection(cam: &Camera, rect: &PixelRect) -> DMat4 {
    let w = f64::from(rect.width);
    let h = f64::from(rect.height);
    let f = cam.focal_px;
    let cx = cam.principal_point.x - f64::from(rect.x);
    let cy = cam.principal_point.y - f64::from(rect.y);
    DMat4::from_cols(
        DVec4::new(2.0 * f / w, 0.0, 0.0, 0.0),
        DVec4::new(0.0, 2.0 * f / h, 0.0, 0.0),
        DVec4::new(1.0 - 2.0 * cx / w, 2.0 * cy / h - 1.0, 0.0, -1.0),
        DVec4::new(0.0, 0.0, NEAR_M, 0.0),
    )
}

/// `projection · view` as f32 for the shader.
pub fn view_projection(cam: &Camera, rect: &PixelRect) -> Mat4 {
    (projection(cam, rect) * view_matrix(cam)).as_mat4()
}

/// Unit vector from the scene toward the sun for elevation `e` and azimuth `a` (radians); see
/// [`super::Lighting`] for the azimuth convention.
pub fn sun_direction(elevation: f64, azimuth: f64) -> DVec3 {
    let (se, ce) = elevation.sin_cos();
    let (sa, ca) = azimuth.sin_cos();
    DVec3::new(-ce * sa, se, ce * ca)
}

/// An orthographic light transform fitted to world bounds.
#[derive(Debug, Clone, Copy)]
pub struct LightFit {
    /// World → light clip space (depth 0 nearest the sun).
    pub view_proj: Mat4,
    /// World size of one shadow-map texel (metres), the larger of the two axes.
    pub texel_m: f64,
    /// Depth range covered (metres), to convert metric biases to depth units.
    pub depth_range_m: f64,
}

/// Relative margin added around the casters in the light's image plane.
const LIGHT_MARGIN_FRACTION: f64 = 0.1;
/// Absolute margin (metres) added around the casters, in the light's image plane and depth.
const LIGHT_MARGIN_M: f64 = 0.05;

/// Fit an orthographic projection looking along `−to_sun` around the box `[lo, hi]`.
pub fn fit_light(lo: DVec3, hi: DVec3, to_sun: DVec3, map_size: u32) -> LightFit {
    fit_light_reaching(lo, hi, to_sun, map_size, &[])
}

/// [`fit_light`] whose depth range also reaches the `receivers` (e.g. where the casters'
/// shadows land on the ground, beyond the box along the light), so that their depth behind a
/// blocker is measured rather than clamped; the image plane is the box's alone.
pub fn fit_light_reaching(
    lo: DVec3,
    hi: DVec3,
    to_sun: DVec3,
    map_size: u32,
    receivers: &[DVec3],
) -> LightFit {
    let centre = 0.5 * (lo + hi);
    let fwd = -to_sun.normalize();
    let up = if fwd.y.abs() > 0.99 {
        DVec3::Z
    } else {
        DVec3::Y
    };
    let right = fwd.cross(up).normalize();
    let up2 = right.cross(fwd);
    let mut min = DVec3::splat(f64::INFINITY);
    let mut max = DVec3::splat(f64::NEG_INFINITY);
    for corner in box_corners(lo, hi) {
        let d = corner - centre;
        let q = DVec3::new(d.dot(right), d.dot(up2), d.dot(fwd));
        min = min.min(q);
        max = max.max(q);
    }
    let ext = (max - min).truncate();
    for p in receivers {
        let depth = (*p - centre).dot(fwd);
        min.z = min.z.min(depth);
        max.z = max.z.max(depth);
    }
    let pad = DVec2::splat(LIGHT_MARGIN_M) + ext * LIGHT_MARGIN_FRACTION;
    let (l, r) = (min.x - pad.x, max.x + pad.x);
    let (b, t) = (min.y - pad.y, max.y + pad.y);
    // Square texels: the filters' offsets are the same distance on both axes.
    let half = 0.5 * (r - l).max(t - b);
    let (cx, cy) = (0.5 * (l + r), 0.5 * (b + t));
    let (l, r, b, t) = (cx - half, cx + half, cy - half, cy + half);
    let (n, f) = (min.z - LIGHT_MARGIN_M, max.z + LIGHT_MARGIN_M);
    // Rows of the world → light-clip transform.
    let sx = 2.0 / (r - l);
    let sy = 2.0 / (t - b);
    let sz = 1.0 / (f - n);
    let row_x = (right * sx, -sx * (right.dot(centre)) - (r + l) / (r - l));
    let row_y = (up2 * sy, -sy * (up2.dot(centre)) - (t + b) / (t - b));
    let row_z = (fwd * sz, -sz * (fwd.dot(centre)) - n * sz);
    let m = DMat4::from_cols(
        DVec4::new(row_x.0.x, row_y.0.x, row_z.0.x, 0.0),
        DVec4::new(row_x.0.y, row_y.0.y, row_z.0.y, 0.0),
        DVec4::new(row_x.0.z, row_y.0.z, row_z.0.z, 0.0),
        DVec4::new(row_x.1, row_y.1, row_z.1, 1.0),
    );
    let size = f64::from(map_size.max(1));
    LightFit {
        view_proj: m.as_mat4(),
        texel_m: ((r - l) / size).max((t - b) / size),
        depth_range_m: f - n,
    }
}

/// The eight corners of an axis-aligned box.
pub fn box_corners(lo: DVec3, hi: DVec3) -> [DVec3; 8] {
    let mut out = [DVec3::ZERO; 8];
    for (i, c) in out.iter_mut().enumerate() {
        *c = DVec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
    }
    out
}

/// World-space corners of a prop's local bounds under `model`.
pub fn transformed_corners(model: &Mat4, lo: Vec3, hi: Vec3) -> [DVec3; 8] {
    let m = model.as_dmat4();
    box_corners(lo.as_dvec3(), hi.as_dvec3()).map(|c| m.transform_point3(c))
}

/// Pixels added around the projected region (anti-aliasing and rounding).
const RECT_MARGIN_PX: f64 = 2.0;

/// The smallest pixel rectangle of the image that contains the projection of the convex hull of
/// `points` clipped at the near plane, grown by a small margin and clipped to the image.
///
/// The hull clipped by the plane `d = NEAR_M` is the hull of the points in front of it plus the
/// intersections of every segment from a point in front to a point behind, so parts of a prop
/// behind the camera neither break the bound nor force a full-frame render.
pub fn covering_rect(cam: &Camera, points: &[DVec3], width: u32, height: u32) -> PixelRect {
    let cam_pts: Vec<DVec3> = points.iter().map(|p| cam.world_to_camera(*p)).collect();
    let depth = |c: &DVec3| -c.z;
    let (front, back): (Vec<DVec3>, Vec<DVec3>) = cam_pts.iter().partition(|c| depth(c) >= NEAR_M);
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    let mut add = |c: DVec3| {
        let d = depth(&c).max(NEAR_M);
        let q = DVec2::new(
            cam.principal_point.x + cam.focal_px * c.x / d,
            cam.principal_point.y - cam.focal_px * c.y / d,
        );
        lo = lo.min(q);
        hi = hi.max(q);
    };
    for a in &front {
        add(*a);
        for b in &back {
            let t = (NEAR_M - depth(a)) / (depth(b) - depth(a));
            add(*a + (*b - *a) * t);
        }
    }
    if front.is_empty() || !lo.is_finite() || !hi.is_finite() {
        return PixelRect::default();
    }
    let x0 = (lo.x - RECT_MARGIN_PX).floor().clamp(0.0, f64::from(width));
    let y0 = (lo.y - RECT_MARGIN_PX)
        .floor()
        .clamp(0.0, f64::from(height));
    let x1 = (hi.x + RECT_MARGIN_PX).ceil().clamp(0.0, f64::from(width));
    let y1 = (hi.y + RECT_MARGIN_PX).ceil().clamp(0.0, f64::from(height));
    PixelRect {
        x: x0 as u32,
        y: y0 as u32,
        width: (x1 - x0).max(0.0) as u32,
        height: (y1 - y0).max(0.0) as u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::new(640.0, 480.0, 500.0, 0.2, 0.1, 1.6).unwrap()
    }

    #[test]
    fn projection_matches_camera_project() {
        let c = cam();
        for rect in [
            PixelRect {
                x: 0,
                y: 0,
                width: 640,
                height: 480,
            },
            PixelRect {
                x: 100,
                y: 50,
                width: 200,
                height: 300,
            },
        ] {
            let m = projection(&c, &rect) * view_matrix(&c);
            for p in [DVec3::new(0.3, 0.0, -4.0), DVec3::new(-1.0, 1.2, -7.0)] {
                let clip = m * p.extend(1.0);
                let ndc = clip.truncate() / clip.w;
                let u = (ndc.x + 1.0) * 0.5 * f64::from(rect.width) + f64::from(rect.x);
                let v = (1.0 - ndc.y) * 0.5 * f64::from(rect.height) + f64::from(rect.y);
                let q = c.project(p).unwrap();
                assert!(
                    (u - q.x).abs() < 1e-9 && (v - q.y).abs() < 1e-9,
                    "{u},{v} vs {q}"
                );
                assert!(ndc.z > 0.0 && ndc.z < 1.0);
            }
        }
    }

    #[test]
    fn view_inverts_camera_to_world() {
        let c = cam();
        let id = view_matrix(&c) * camera_to_world(&c);
        assert!(id.abs_diff_eq(DMat4::IDENTITY, 1e-12));
    }

    #[test]
    fn sun_azimuth_convention() {
        let behind = sun_direction(0.0, 0.0);
        assert!((behind - DVec3::Z).length() < 1e-12);
        let left = sun_direction(0.0, std::f64::consts::FRAC_PI_2);
        assert!((left + DVec3::X).length() < 1e-12);
        assert!((sun_direction(std::f64::consts::FRAC_PI_2, 0.3).y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn light_fit_maps_box_into_unit_depth() {
        let lo = DVec3::new(-0.5, 0.0, -5.0);
        let hi = DVec3::new(0.5, 1.0, -4.0);
        let fit = fit_light(lo, hi, sun_direction(0.7, 0.8), 1024);
        for c in box_corners(lo, hi) {
            let p = fit.view_proj.as_dmat4() * c.extend(1.0);
            assert!(
                p.x.abs() < 1.0 && p.y.abs() < 1.0 && p.z > 0.0 && p.z < 1.0,
                "{p}"
            );
        }
        // Nearer the sun means smaller depth.
        let to_sun = sun_direction(0.7, 0.8);
        let a = fit.view_proj.as_dmat4() * DVec3::new(0.0, 0.5, -4.5).extend(1.0);
        let b = fit.view_proj.as_dmat4() * (DVec3::new(0.0, 0.5, -4.5) + 0.2 * to_sun).extend(1.0);
        assert!(b.z < a.z);
    }

    #[test]
    fn covering_rect_contains_projections_and_clips() {
        let c = cam();
        let pts = [DVec3::new(0.0, 0.0, -5.0), DVec3::new(0.5, 1.0, -5.0)];
        let r = covering_rect(&c, &pts, 640, 480);
        for p in pts {
            let q = c.project(p).unwrap();
            assert!(r.contains(q.x as u32, q.y as u32));
        }
        assert!(r.width < 640);
        // Entirely behind the camera: nothing to draw.
        let behind = [DVec3::new(0.0, 0.0, 5.0), DVec3::new(1.0, 1.0, 6.0)];
        assert!(covering_rect(&c, &behind, 640, 480).is_empty());
        // A segment from in front to behind: clipped at the near plane, the rectangle reaches
        // the image border on its side only.
        let through = [DVec3::new(1.0, 0.0, -5.0), DVec3::new(1.0, 0.0, 5.0)];
        let r = covering_rect(&c, &through, 640, 480);
        let q = c.project(through[0]).unwrap();
        assert!(r.contains(q.x as u32, q.y as u32));
        assert!(r.x > 0 && r.x + r.width == 640, "{r:?}");
    }
}
