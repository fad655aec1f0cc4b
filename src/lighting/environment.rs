//! The ambient light from the photo as low-order spherical harmonics: the photo seen as a light
//! probe through the estimated camera ([`PhotoEnvironment::measure`]), projected onto the nine
//! real spherical harmonics of order ≤ 2, and the diffuse irradiance they give a surface
//! ([`irradiance`], Ramamoorthi & Hanrahan 2001).
//!
//! # The model
//! Each world direction `ω` looks at the photo's pixel whose camera ray points along `ω`: rows
//! above the horizon are the sky (and the facades and trees that hide it), rows below are the
//! ground, whose radiance is the light it bounces upward. The photo sees only a part of the
//! sphere; the rest is filled plausibly:
//! - directions behind the camera (world `+z`) take the photo's value of their mirror image in
//!   front (`z → −z`, which keeps their height above the ground);
//! - directions outside the frame take the frame's border pixel toward them (radially from the
//!   principal point), unless that pixel lies on the other side of the horizon: then the mean of
//!   their own hemisphere (or, with none of it in view, the renderer's uniform sky or ground).
//!
//! The photo gives the light's *shape*; its *level* stays the renderer's light model
//! ([`crate::render`]: the sky that, with the sun, gives the ground shadows their measured density,
//! and the sunlit ground's radiance from its measured albedo). Each hemisphere's mean is brought to
//! the model's — the sky to the model sky's luminance with the photo's mean chromaticity of the
//! upper hemisphere, the camera's cast taken out (the white balance that makes the ground around
//! the props grey, [`super::exposure::grey_world`]; clamped to [`TINT_RANGE`] like the order-0
//! ambient), the ground to the
//! model's sunlit ground around the props (the ground a prop stands on and sees below it, which
//! is not the far ground the camera sees most of) — and the photo's variation around each mean
//! is kept in proportion, per channel. So a uniform photo gives exactly the renderer's
//! two-hemisphere ambient (sky from above, ground from below:
//! `sky·(1 + n_y)/2 + ground·(1 − n_y)/2`, which order 2 represents exactly), and a sky equal to
//! the ground the constant ambient.
//!
//! # Conventions
//! World frame as in [`crate::camera`] (y up). Colours linear RGB. The coefficients are those of
//! the environment's *radiance* `L(ω) = Σ L_k Y_k(ω)` in the real basis of [`basis`] (index
//! order: `1; y, z, x; xy, yz, 3y² − 1, xz, x² − z²` with the usual normalisations, the polar
//! axis being world `y`). [`irradiance`] gives `E(n)/π`, the renderer's ambient: the radiance of a
//! white diffuse surface of normal `n`.

use glam::{DVec2, DVec3};
use image::RgbImage;

use super::check_size;
use super::sky::luminance;
use super::LightingError;
use crate::camera::Camera;

/// Number of spherical-harmonic coefficients of order ≤ 2.
pub const SH_COEFFS: usize = 9;

/// Radiance coefficients of order ≤ 2 (see the module doc), linear RGB per coefficient.
pub type Sh9 = [[f32; 3]; SH_COEFFS];

/// Normalisation of the real spherical harmonics (√(1/4π), √(3/4π), √(15/4π), √(5/16π),
/// √(15/16π)).
const Y00: f64 = 0.282_094_791_773_878_1;
const Y1: f64 = 0.488_602_511_902_919_9;
const Y2: f64 = 1.092_548_430_592_079_2;
const Y20: f64 = 0.315_391_565_252_52;
const Y22: f64 = 0.546_274_215_296_039_6;
/// Lambert convolution of each band over π (Ramamoorthi & Hanrahan: Â₀ = π, Â₁ = 2π/3, Â₂ = π/4):
/// the coefficients of `E/π` are these times the radiance's.
pub const BAND_IRRADIANCE: [f32; SH_COEFFS] = [
    1.0,
    2.0 / 3.0,
    2.0 / 3.0,
    2.0 / 3.0,
    0.25,
    0.25,
    0.25,
    0.25,
    0.25,
];
/// Range of each channel's tint relative to grey (as the order-0 ambient's,
/// `composite::ambient_from_photo`): keeps strongly coloured photos plausible.
pub const TINT_RANGE: (f32, f32) = (0.7, 1.3);
/// Equal-area direction grid of the projection: `MU_STEPS` bands of equal `y` (each hemisphere
/// gets half of them exactly) by `PHI_STEPS` azimuths; 2048 directions, ~6° apart.
const MU_STEPS: usize = 32;
const PHI_STEPS: usize = 64;
/// The photo is read as a grid of cells this many pixels wide along its longer side (box means
/// of linear light): order-2 harmonics need no finer detail, and the means remove the grain.
const CELLS_LONG_SIDE: usize = 64;
/// Every N-th pixel in x and y is read into the cells (as `composite::ambient_from_photo` does).
const PIXEL_STRIDE: usize = 2;

/// The real spherical harmonics of order ≤ 2 at the unit direction `d` (see the module doc).
pub fn basis(d: DVec3) -> [f64; SH_COEFFS] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        Y00,
        Y1 * y,
        Y1 * z,
        Y1 * x,
        Y2 * x * y,
        Y2 * y * z,
        Y20 * (3.0 * y * y - 1.0),
        Y2 * x * z,
        Y22 * (x * x - z * z),
    ]
}

/// `E(n)/π`, the ambient radiance of a white diffuse surface of unit normal `n` (linear RGB).
pub fn irradiance(sh: &Sh9, n: DVec3) -> [f32; 3] {
    let y = basis(n.normalize_or_zero());
    let mut e = [0.0f32; 3];
    for k in 0..SH_COEFFS {
        for c in 0..3 {
            e[c] += BAND_IRRADIANCE[k] * sh[k][c] * y[k] as f32;
        }
    }
    e
}

/// The coefficients of two uniform hemispheres: `sky` above the horizon, `ground` below (the
/// renderer's ambient without a photo). Exact: `L₀ = √(4π)·(sky + ground)/2`,
/// `L_y = 2π·Y₁·(sky − ground)/2`, the rest 0.
pub fn hemispheres(sky: [f32; 3], ground: [f32; 3]) -> Sh9 {
    let mut sh = [[0.0f32; 3]; SH_COEFFS];
    let dc = (4.0 * std::f64::consts::PI).sqrt();
    let dy = 2.0 * std::f64::consts::PI * Y1;
    for c in 0..3 {
        let (s, g) = (f64::from(sky[c]), f64::from(ground[c]));
        sh[0][c] = (dc * 0.5 * (s + g)) as f32;
        sh[1][c] = (dy * 0.5 * (s - g)) as f32;
    }
    sh
}

/// One hemisphere of the photo's environment: its mean colour (linear, as the photo holds it) and
/// the coefficients of its variation around that mean (zero on the other hemisphere).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hemisphere {
    /// Mean linear colour over the hemisphere's directions; `None` when none of it is in view.
    pub mean: Option<[f32; 3]>,
    /// Coefficients of `L(ω) − mean` over the hemisphere.
    pub variation: Sh9,
}

/// The photo as a light probe (see the module doc): its upper (sky) and lower (ground)
/// hemispheres, before they are brought to the light model's level by [`Self::radiance`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhotoEnvironment {
    pub sky: Hemisphere,
    pub ground: Hemisphere,
}

/// The photo read into a coarse grid of linear box means: all that [`PhotoEnvironment`] reads of
/// the pixels, made from the photo alone ([`PhotoCells::new`]) so that a caller can read it
/// before the camera is known ([`PhotoEnvironment::measure_cells`]).
#[derive(Debug, Clone)]
pub struct PhotoCells {
    /// The photo's size, pixels.
    size: (u32, u32),
    cols: usize,
    rows: usize,
    cell_w: f64,
    cell_h: f64,
    mean: Vec<[f32; 3]>,
}

impl PhotoCells {
    /// Reads `photo` (about 2 ms at 1080p, 12 ms at 12 MP).
    pub fn new(photo: &RgbImage) -> Self {
        let (w, h) = (photo.width() as usize, photo.height() as usize);
        let long = w.max(h).max(1);
        let cols = (w * CELLS_LONG_SIDE).div_ceil(long).clamp(1, w.max(1));
        let rows = (h * CELLS_LONG_SIDE).div_ceil(long).clamp(1, h.max(1));
        let lut = crate::color::decode_lut();
        let mut sum = vec![[0.0f64; 3]; cols * rows];
        let mut n = vec![0u32; cols * rows];
        let raw: &[u8] = photo.as_raw();
        for y in (0..h).step_by(PIXEL_STRIDE) {
            let r = y * rows / h;
            for x in (0..w).step_by(PIXEL_STRIDE) {
                let k = r * cols + x * cols / w;
                let p = &raw[(y * w + x) * 3..][..3];
                for c in 0..3 {
                    sum[k][c] += f64::from(lut[p[c] as usize]);
                }
                n[k] += 1;
            }
        }
        let mean = sum
            .iter()
            .zip(&n)
            .map(|(s, &n)| s.map(|v| (v / f64::from(n.max(1))) as f32))
            .collect();
        Self {
            size: photo.dimensions(),
            cols,
            rows,
            cell_w: w as f64 / cols as f64,
            cell_h: h as f64 / rows as f64,
            mean,
        }
    }

    /// The cell holding pixel `p` (clamped into the image) and that cell's centre.
    fn at(&self, p: DVec2) -> ([f32; 3], DVec2) {
        let i = ((p.x / self.cell_w).floor().max(0.0) as usize).min(self.cols - 1);
        let j = ((p.y / self.cell_h).floor().max(0.0) as usize).min(self.rows - 1);
        let centre = DVec2::new(
            (i as f64 + 0.5) * self.cell_w,
            (j as f64 + 0.5) * self.cell_h,
        );
        (self.mean[j * self.cols + i], centre)
    }
}

/// Where direction `d` (world, unit) is seen in the image: its pixel, or, outside the frame, the
/// border pixel toward it; `None` for a direction along the image plane with no image direction.
fn pixel_toward(cam: &Camera, d: DVec3) -> Option<DVec2> {
    let c = cam.rotation().transpose() * d;
    let pp = cam.principal_point;
    let fwd = -c.z;
    // The image-plane direction of the ray (pixels, y down) and how far along it the ray lands.
    let dir = DVec2::new(c.x, -c.y);
    if dir.length_squared() < 1e-18 {
        return (fwd > 0.0).then_some(pp);
    }
    let inside = |p: DVec2| p.x >= 0.0 && p.y >= 0.0 && p.x < cam.width && p.y < cam.height;
    if fwd > 1e-9 {
        let p = pp + dir * (cam.focal_px / fwd);
        if inside(p) {
            return Some(p);
        }
    }
    // Radially from the principal point to the frame's border (just inside it).
    let u = dir.normalize();
    let tx = if u.x > 0.0 {
        (cam.width - 0.5 - pp.x) / u.x
    } else if u.x < 0.0 {
        (0.5 - pp.x) / u.x
    } else {
        f64::INFINITY
    };
    let ty = if u.y > 0.0 {
        (cam.height - 0.5 - pp.y) / u.y
    } else if u.y < 0.0 {
        (0.5 - pp.y) / u.y
    } else {
        f64::INFINITY
    };
    let t = tx.min(ty).max(0.0);
    t.is_finite().then(|| pp + u * t)
}

/// Whether the camera ray through pixel `p` points above the horizon.
fn above_horizon(cam: &Camera, p: DVec2) -> bool {
    let ray = DVec3::new(
        (p.x - cam.principal_point.x) / cam.focal_px,
        -(p.y - cam.principal_point.y) / cam.focal_px,
        -1.0,
    );
    (cam.rotation() * ray).y > 0.0
}

/// The equal-area direction grid (unit world directions).
fn directions() -> impl Iterator<Item = DVec3> {
    (0..MU_STEPS).flat_map(|i| {
        let mu = -1.0 + (2.0 * i as f64 + 1.0) / MU_STEPS as f64;
        let r = (1.0 - mu * mu).max(0.0).sqrt();
        (0..PHI_STEPS).map(move |j| {
            let phi = std::f64::consts::TAU * (j as f64 + 0.5) / PHI_STEPS as f64;
            DVec3::new(r * phi.cos(), mu, r * phi.sin())
        })
    })
}

impl PhotoEnvironment {
    /// The photo as a light probe through `cam` (see the module doc). About 2 ms at 1080p.
    pub fn measure(photo: &RgbImage, cam: &Camera) -> Result<Self, LightingError> {
        Self::measure_cells(&PhotoCells::new(photo), cam)
    }

    /// [`PhotoEnvironment::measure`] of the photo that `cells` were read from.
    pub fn measure_cells(cells: &PhotoCells, cam: &Camera) -> Result<Self, LightingError> {
        check_size(cells.size, cam)?;
        // Each direction's colour, or None where its hemisphere's mean stands in.
        let samples: Vec<(DVec3, Option<[f32; 3]>)> = directions()
            .map(|d| {
                let seen = DVec3::new(d.x, d.y, -d.z.abs());
                let upper = d.y > 0.0;
                let v = pixel_toward(cam, seen).and_then(|p| {
                    let (v, centre) = cells.at(p);
                    (above_horizon(cam, centre) == upper).then_some(v)
                });
                (d, v)
            })
            .collect();
        let hemisphere = |upper: bool| {
            let mut sum = [0.0f64; 3];
            let mut n = 0usize;
            for (d, v) in &samples {
                if let (true, Some(v)) = ((d.y > 0.0) == upper, v) {
                    for c in 0..3 {
                        sum[c] += f64::from(v[c]);
                    }
                    n += 1;
                }
            }
            if n == 0 {
                return Hemisphere {
                    mean: None,
                    variation: [[0.0; 3]; SH_COEFFS],
                };
            }
            let mean = sum.map(|s| (s / n as f64) as f32);
            let weight = 4.0 * std::f64::consts::PI / samples.len() as f64;
            let mut acc = [[0.0f64; 3]; SH_COEFFS];
            for (d, v) in &samples {
                if (d.y > 0.0) != upper {
                    continue;
                }
                let Some(v) = v else { continue };
                let y = basis(*d);
                for k in 0..SH_COEFFS {
                    for c in 0..3 {
                        acc[k][c] += weight * y[k] * f64::from(v[c] - mean[c]);
                    }
                }
            }
            Hemisphere {
                mean: Some(mean),
                variation: acc.map(|a| a.map(|v| v as f32)),
            }
        };
        Ok(Self {
            sky: hemisphere(true),
            ground: hemisphere(false),
        })
    }

    /// The sky's mean radiance: the luminance of the model's `sky` with the chromaticity of the
    /// photo's upper hemisphere seen through the white balance `white_balance` (the camera's
    /// cast taken out: the photo's values divided by it per channel; `sky` itself with none of
    /// the sky in view). An upward-facing surface receives this from the sky (up to the photo's
    /// variation).
    pub fn sky_colour(&self, sky: [f32; 3], white_balance: [f32; 3]) -> [f32; 3] {
        self.sky.mean.map_or(sky, |m| {
            let balanced: [f32; 3] = std::array::from_fn(|c| m[c] / white_balance[c].max(1e-6));
            photo_chroma(balanced, sky)
        })
    }

    /// The environment's radiance coefficients at the light model's level (see the module doc):
    /// the upper hemisphere with the mean `sky` (the renderer's sky, coloured by
    /// [`Self::sky_colour`]), the lower with the mean `ground` (the sunlit ground's radiance),
    /// each with the photo's variation around its mean.
    pub fn radiance(&self, sky: [f32; 3], ground: [f32; 3]) -> Sh9 {
        let (s_col, s_var) = level(&self.sky, sky);
        let (g_col, g_var) = level(&self.ground, ground);
        let mut sh = hemispheres(s_col, g_col);
        for k in 0..SH_COEFFS {
            for c in 0..3 {
                sh[k][c] += s_var[k][c] + g_var[k][c];
            }
        }
        sh
    }
}

/// The luminance of `model` with the chromaticity of the photo's `mean` (clamped).
fn photo_chroma(mean: [f32; 3], model: [f32; 3]) -> [f32; 3] {
    let lum = luminance(mean);
    if lum.is_nan() || lum <= 1e-6 {
        return model;
    }
    let target = luminance(model);
    mean.map(|m| target * (m / lum).clamp(TINT_RANGE.0, TINT_RANGE.1))
}

/// A hemisphere brought to the mean `colour`: the colour and the photo's variation around its
/// mean, scaled per channel alike (no variation where the photo's mean is black).
fn level(h: &Hemisphere, colour: [f32; 3]) -> ([f32; 3], Sh9) {
    let zero = [[0.0f32; 3]; SH_COEFFS];
    let Some(mean) = h.mean else {
        return (colour, zero);
    };
    if mean.iter().any(|m| m.is_nan() || *m <= 1e-6) {
        return (colour, zero);
    }
    let scale: [f32; 3] = std::array::from_fn(|c| colour[c] / mean[c]);
    (
        colour,
        h.variation
            .map(|v| std::array::from_fn(|c| v[c] * scale[c])),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    fn cam() -> Camera {
        let f = crate::camera::focal_from_vfov(55f64.to_radians(), 240.0).unwrap();
        Camera::new(320.0, 240.0, f, 8f64.to_radians(), 0.0, 1.6).unwrap()
    }

    #[test]
    fn hemispheres_give_the_renderers_ambient() {
        let (s, g) = ([0.3, 0.4, 0.6], [0.1, 0.08, 0.05]);
        let sh = hemispheres(s, g);
        for n in [DVec3::Y, -DVec3::Y, DVec3::X, DVec3::new(0.3, 0.5, -0.8)] {
            let n = n.normalize();
            let up = 0.5 + 0.5 * n.y as f32;
            let e = irradiance(&sh, n);
            for c in 0..3 {
                let want = s[c] * up + g[c] * (1.0 - up);
                assert!((e[c] - want).abs() < 1e-5, "{n} {c}: {} vs {want}", e[c]);
            }
        }
    }

    #[test]
    fn projection_is_orthonormal() {
        // Σ Y_i Y_j dω over the grid ≈ δ_ij.
        let dirs: Vec<DVec3> = directions().collect();
        let w = 4.0 * std::f64::consts::PI / dirs.len() as f64;
        for i in 0..SH_COEFFS {
            for j in 0..SH_COEFFS {
                let s: f64 = dirs.iter().map(|d| w * basis(*d)[i] * basis(*d)[j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((s - want).abs() < 0.01, "{i} {j}: {s}");
            }
        }
    }

    #[test]
    fn a_uniform_photo_gives_the_constant_ambient() {
        let c = cam();
        let photo = RgbImage::from_pixel(320, 240, Rgb([118, 118, 118]));
        let env = PhotoEnvironment::measure(&photo, &c).unwrap();
        let a = [0.35f32; 3];
        let sh = env.radiance(a, a);
        for (k, coeff) in sh.iter().enumerate().skip(1) {
            assert!(coeff.iter().all(|v| v.abs() < 1e-6), "{k}: {coeff:?}");
        }
        for n in [DVec3::Y, -DVec3::Y, DVec3::X] {
            let e = irradiance(&sh, n);
            assert!(e.iter().all(|v| (v - 0.35).abs() < 1e-5), "{e:?}");
        }
        // With a sky unlike the ground: exactly the two hemispheres.
        let (s, g) = ([0.4f32; 3], [0.1f32; 3]);
        let sh = env.radiance(s, g);
        let want = hemispheres(s, g);
        for k in 0..SH_COEFFS {
            for ch in 0..3 {
                assert!((sh[k][ch] - want[k][ch]).abs() < 1e-5, "{k}");
            }
        }
    }

    #[test]
    fn a_blue_sky_over_red_ground_lights_up_bluer_and_down_redder() {
        let c = cam();
        let horizon = c.horizon_row();
        let photo = RgbImage::from_fn(320, 240, |_, y| {
            if f64::from(y) + 0.5 < horizon {
                Rgb([110, 150, 220])
            } else {
                Rgb([150, 90, 60])
            }
        });
        let env = PhotoEnvironment::measure(&photo, &c).unwrap();
        // The model's ground as the main command sets it: the photo's ground around the props
        // (the lower half's colour, in linear light, at an albedo-like level).
        let lut = crate::color::decode_lut();
        let ground = [150usize, 90, 60].map(|v| 0.5 * lut[v]);
        let sh = env.radiance(env.sky_colour([0.35; 3], [1.0; 3]), ground);
        let up = irradiance(&sh, DVec3::Y);
        let down = irradiance(&sh, -DVec3::Y);
        assert!(up[2] / up[0] > 1.3, "up {up:?}");
        assert!(down[0] / down[2] > 1.3, "down {down:?}");
        assert!(up[2] / up[0] > down[2] / down[0]);
        // The levels are the model's: the sky's luminance from above, the ground's from below.
        assert!((luminance(up) - 0.35).abs() < 0.02, "{up:?}");
        assert!(
            (luminance(down) - luminance(ground)).abs() < 0.02,
            "{down:?}"
        );
    }

    #[test]
    fn a_bright_left_side_lights_left_facing_normals_more() {
        let c = cam();
        let photo = RgbImage::from_fn(320, 240, |x, _| {
            let v = if x < 160 { 220 } else { 60 };
            Rgb([v, v, v])
        });
        let env = PhotoEnvironment::measure(&photo, &c).unwrap();
        let sh = env.radiance(env.sky_colour([0.35; 3], [1.0; 3]), [0.2; 3]);
        let left = luminance(irradiance(&sh, -DVec3::X));
        let right = luminance(irradiance(&sh, DVec3::X));
        assert!(left > 1.2 * right, "{left} {right}");
    }
}
