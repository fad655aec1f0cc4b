//! Automatic camera calibration from the pixels: pitch (horizon), roll and focal length, each as
//! a Gaussian with the source that decided it, from line segments and vanishing points (VPs),
//! EXIF and priors.
//!
//! Pipeline of [`calibrate`]:
//! 1. grey image, box-downscaled by an integer factor to at most [`MAX_WORK_SIDE`] pixels, then
//!    LSD's own Gaussian sub-sampling by 0.8 ([`lsd`]), or up-sampling where that would leave
//!    fewer than `LSD_MIN_SIDE` (400) pixels on the long side;
//! 2. LSD segments → zenith and other VPs by RANSAC in homogeneous coordinates ([`vp::detect`]);
//! 3. the horizon/focal hypothesis that explains the most segment length ([`vp::initialise`]);
//! 4. a joint robust Gauss–Newton refinement of pitch, roll, ln f and the horizontal directions'
//!    azimuths on the Gaussian sphere, **with the EXIF focal and the priors as Gaussian terms of
//!    the same objective** ([`vp::refine`]). Its inverse Hessian gives each quantity's sigma, and
//!    a quantity's source is whichever contributed more information to it: the segments
//!    (`vanishing-points`) or its prior term (`exif` / `prior`). User values are fixed
//!    (sigma 0, `user`) and the rest is refined given them;
//! 5. without a user or EXIF focal, steps 3–4 run once under each component of the generic
//!    focal prior, the phone main camera's 26 mm and a 60 mm telephoto
//!    ([`TELEPHOTO_FOCAL_35MM`]), and the fit with the larger Laplace evidence is kept.
//!
//! The pitch's sigma also carries the unknown principal-point offset (the centre is assumed;
//! see [`vp::PP_SIGMA`]), which moves the pitch, not the horizon line.
//!
//! Images without usable lines get the priors, with their (large) sigmas: never an error.
//!
//! # Conventions
//!
//! Those of [`crate::camera`]: pixels `x` right, `y` down, principal point at the image centre;
//! radians; pitch positive looking down; roll positive when the horizon's right end is higher;
//! focal in pixels of the image as given (after EXIF orientation, see [`load_oriented`]). VPs are
//! homogeneous pixel coordinates `[x, y, w]` (`w = 0` at infinity).

pub mod lsd;
pub mod vp;

use std::path::Path;
use std::time::Instant;

use glam::DVec2;
use image::DynamicImage;
use serde::Serialize;

pub use crate::io::exif::{read_exif, ExifError, ExifInfo, FocalFrom};
pub use lsd::Segment;

/// Largest side of the working copy before LSD's 0.8 sub-sampling: 800 px. Larger images are
/// box-averaged by an integer factor (a 4000 × 3000 photo becomes 800 × 600, then 640 × 480, the
/// York Urban resolution the detector is tuned on). VP directions hardly improve with more
/// pixels once the long segments are ~100 px, and this keeps a 12 MP photo under 200 ms.
pub const MAX_WORK_SIDE: u32 = 800;
/// LSD's sub-sampling factor and Gaussian sigma factor (LSD paper §4: scale 0.8, σ = 0.6/scale).
const LSD_SCALE: f64 = 0.8;
/// LSD paper §4: "sigma_scale" = 0.6.
const LSD_SIGMA_SCALE: f64 = 0.6;
/// Smallest long side (pixels) of the image LSD reads. LSD's tolerances are in pixels (its 2-px
/// gradient quantisation noise, its region growing), and the calibration was developed on LSD
/// images of 497–614 px (KITTI, York Urban and PETS at 0.8). Below this, a small photo's
/// structures give too few segments long enough to trust: York Urban's photos shrunk to 320 × 240
/// gave a horizon AUC of 91.6 % (96.3 % at full size), 94.3 % read at this size; shrunk to
/// 160 × 120, 80.2 % and 87.0 % (`bench_calibrate -- DIR --scale S`; docs/real-photos.md, **Small
/// photos**).
const LSD_MIN_SIDE: f64 = 400.0;
/// …reached by up-sampling the photo at most this much (LSD's own Gaussian sampling): more adds
/// interpolated pixels, not segments (160 × 120 photos read at 400 px, 2.5×: 55 %; same section).
const LSD_MAX_UPSAMPLE: f64 = 1.6;
/// Shortest segment used for VPs, as a fraction of the larger image side (tuned on the even half
/// of the development set: 2.5 % is 16 px on a 640 × 480 photo).
const MIN_SEGMENT_FRACTION: f64 = 0.025;
/// Generic focal prior, main component: 26 mm 35 mm-equivalent, the main ("wide") camera of
/// most smartphones (Apple's iPhone 11–15 specifications list 26 mm; Samsung Galaxy S2x main
/// cameras 23–26 mm).
pub const PRIOR_FOCAL_35MM: f64 = 26.0;
/// Sigma of ln f for each component of the generic prior: 0.35 (the main one covers ~13–52 mm
/// equivalent at 2σ: ultra-wide to 2× telephoto phone cameras and compact zooms).
pub const PRIOR_LN_FOCAL_SIGMA: f64 = 0.35;
/// The generic focal prior is a mixture of two log-normal components: the main camera above
/// ([`PRIOR_FOCAL_35MM`], weight 1 − [`TELEPHOTO_WEIGHT`]) and a telephoto at 60 mm equivalent
/// with the same sigma of ln f (covering ~30–120 mm at 2σ: phones' 2×, 3× and 5× cameras at
/// 52, 77 and 120 mm, compact zooms, and crops of a wider photo). A photo without EXIF is fitted
/// under each component and the fit with the larger Laplace evidence is kept
/// ([`vp::ImageResiduals::cost`] plus [`neg_log_prior`]): narrow views, whose lines converge too weakly to overrule a 26 mm
/// prior 3σ away, get their focal from the lines again (docs/real-photos.md, **Zoomed photos**).
pub const TELEPHOTO_FOCAL_35MM: f64 = 60.0;
/// Weight of the telephoto component: 0.2, a judgement (most photos are taken with a phone's
/// main camera; the telephoto is the second most used). The evidence must favour the telephoto
/// fit by ln(0.8 / 0.2) ≈ 1.4 more than the main camera's before it is kept.
pub const TELEPHOTO_WEIGHT: f64 = 0.2;
/// Sigma of ln f for an EXIF focal: 0.05 (35 mm equivalents are rounded to whole mm, ~4 % at
/// 26 mm, and some phones report the uncropped sensor's value).
pub const EXIF_LN_FOCAL_SIGMA: f64 = 0.05;
/// Pitch prior: 0 ± 15° (handheld photos are taken near level; in the Horizon Lines in the Wild
/// set (Workman et al. 2016) most horizons lie within ±0.3 image heights of the centre, i.e.
/// ~±15° for a typical field of view).
pub const PRIOR_PITCH_SIGMA: f64 = 15.0 * std::f64::consts::PI / 180.0;
/// Roll prior: 0 ± 10° (handheld photos are mostly level within a few degrees; wide so that
/// strong roll seen by VPs is not pulled back).
pub const PRIOR_ROLL_SIGMA: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// Fixed RANSAC seed: calibration is deterministic.
const SEED: u64 = 0x5eed_ca1b;

/// Where a value came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// Line segments through vanishing points.
    VanishingPoints,
    /// The EXIF focal length.
    Exif,
    /// A generic prior.
    Prior,
    /// Given by the user.
    User,
}

/// A measured quantity: Gaussian mean and sigma, with the source that decided it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Measured {
    /// Mean.
    pub value: f64,
    /// Standard deviation (0 for user values).
    pub sigma: f64,
    /// What decided the value.
    pub source: Source,
}

/// Vanishing points found, homogeneous pixel coordinates `[x, y, w]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct VanishingPoints {
    /// Zenith (vertical direction), if it was seen.
    pub zenith: Option<[f64; 3]>,
    /// Horizontal directions' VPs (on the horizon), after refinement.
    pub horizontal: Vec<[f64; 3]>,
    /// Other VPs found that are not horizontal (slopes, clutter), as detected.
    pub other: Vec<[f64; 3]>,
}

/// Timings in milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Grey conversion and downscaling.
    pub prepare_ms: f64,
    /// Segment detection.
    pub lsd_ms: f64,
    /// VP detection and refinement.
    pub vp_ms: f64,
}

/// The calibration of one photo.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// Pitch, radians, positive looking down.
    pub pitch: Measured,
    /// Roll, radians, positive when the horizon's right end is higher.
    pub roll: Measured,
    /// Focal length, pixels. Its sigma is in pixels (from the sigma of ln f, first order).
    pub focal_px: Measured,
    /// Sigma of ln f (the refinement's native parameter; the focal's uncertainty is
    /// multiplicative).
    pub ln_focal_sigma: f64,
    /// Sigma of the pitch (radians) as far as the horizon *line* goes: [`Self::pitch`]'s sigma
    /// without the principal point's term where horizontal vanishing points were found (the line
    /// through them does not move with the principal point), else the same sigma. The level
    /// horizon (`crate::estimate::level_horizon`) weighs the lines with it.
    pub horizon_line_sigma: f64,
    /// What was found.
    pub vanishing_points: VanishingPoints,
    /// Number of LSD segments used.
    pub segments: usize,
    /// Every LSD segment of the photo, image pixels, before the length filter: what
    /// [`detect_segments`] returns, kept so that later stages (`crate::verticals`) need no second
    /// LSD pass over the photo. Not serialised (thousands of them).
    #[serde(skip)]
    pub line_segments: Vec<Segment>,
    /// Segments assigned to a vanishing direction by the refinement.
    pub segments_assigned: usize,
    /// Whether a vertical or horizontal VP was found.
    pub vps_found: bool,
    /// Whether the fit kept is the one under the generic focal prior's telephoto component
    /// ([`TELEPHOTO_FOCAL_35MM`]) rather than the main camera's.
    pub telephoto_prior: bool,
    /// `[width, height]` of the frame the photo's EXIF focal describes, where that is another
    /// frame than the photo ([`ExifInfo::other_frame`]: a crop that kept its capture's EXIF). That
    /// focal was not used.
    pub exif_other_frame: Option<[u32; 2]>,
    /// Principal point the pitch refers to (the image centre unless the user gave one).
    pub principal_point: [f64; 2],
    /// Image size the calibration refers to.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Timings.
    pub timings: Timings,
}

impl Calibration {
    /// A [`crate::camera::Camera`] with these values and the given camera height.
    pub fn camera(&self, height_m: f64) -> Result<crate::camera::Camera, CalibrateError> {
        crate::camera::Camera::with_principal_point(
            self.width as f64,
            self.height as f64,
            self.focal_px.value,
            DVec2::new(self.principal_point[0], self.principal_point[1]),
            self.pitch.value,
            self.roll.value,
            height_m,
        )
        .map_err(CalibrateError::Camera)
    }
}

/// User-given values; they win (sigma 0, [`Source::User`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UserCamera {
    /// Pitch, radians.
    pub pitch: Option<f64>,
    /// Roll, radians.
    pub roll: Option<f64>,
    /// Focal length, pixels.
    pub focal_px: Option<f64>,
    /// Principal point, pixels (default: the image centre). When given it is held fixed and the
    /// pitch refers to it; otherwise it is refined as a nuisance parameter and the reported pitch
    /// is that of the image-centre camera with the same horizon line.
    pub principal_point: Option<DVec2>,
}

/// Errors of the calibration module.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The image is empty.
    #[error("the image is empty ({0} × {1})")]
    EmptyImage(u32, u32),
    /// A user value is out of range.
    #[error("invalid user value {name} = {value}")]
    InvalidUser {
        /// Which value.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// Reading the file failed.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Decoding the image failed.
    #[error("cannot decode the image: {0}")]
    Decode(#[from] image::ImageError),
    /// The EXIF block is malformed.
    #[error(transparent)]
    Exif(#[from] ExifError),
    /// The camera model rejected the values.
    #[error(transparent)]
    Camera(crate::camera::CameraError),
}

/// Read an image file, apply its EXIF orientation (all 8 codes) and return it with its EXIF.
pub fn load_oriented(
    path: impl AsRef<Path>,
) -> Result<(DynamicImage, Option<ExifInfo>), CalibrateError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| CalibrateError::Io {
        path: path.display().to_string(),
        source,
    })?;
    decode_oriented(&bytes)
}

/// [`load_oriented`] on bytes in memory.
pub fn decode_oriented(bytes: &[u8]) -> Result<(DynamicImage, Option<ExifInfo>), CalibrateError> {
    // A malformed EXIF block must not make the photo unreadable: treat it as absent.
    let info = read_exif(bytes).unwrap_or(None);
    let mut img = image::load_from_memory(bytes)?;
    if let Some(o) = info
        .as_ref()
        .and_then(|i| image::metadata::Orientation::from_exif(i.orientation as u8))
    {
        img.apply_orientation(o);
    }
    Ok((img, info))
}

/// Grey working copy: box-averaged by an integer factor `k`; returns it and `k`.
fn grey_downscaled(img: Pixels<'_>) -> (lsd::GrayImage, u32) {
    let (w, h) = img.dimensions();
    let k = w.max(h).div_ceil(MAX_WORK_SIDE).max(1);
    let (ow, oh) = ((w / k) as usize, (h / k) as usize);
    let mut acc = vec![0.0f32; ow * oh];
    let ku = k as usize;
    // Sum each source row's k-pixel runs into the output cells (rows past oh·k are dropped).
    fn accumulate(
        acc: &mut [f32],
        raw: &[u8],
        ch: usize,
        w: usize,
        ow: usize,
        oh: usize,
        k: usize,
    ) {
        for y in 0..oh * k {
            let src = &raw[y * w * ch..(y * w + ow * k) * ch];
            let row = &mut acc[(y / k) * ow..(y / k + 1) * ow];
            for (cell, run) in row.iter_mut().zip(src.chunks_exact(k * ch)) {
                // Integer channel sums over the run, weighted once per cell.
                let s = if ch == 1 {
                    run.iter().map(|&v| v as u32).sum::<u32>() as f32
                } else {
                    let (mut r, mut g, mut b) = (0u32, 0u32, 0u32);
                    for px in run.chunks_exact(ch) {
                        r += px[0] as u32;
                        g += px[1] as u32;
                        b += px[2] as u32;
                    }
                    // ITU-R BT.601 luma weights (as the image crate uses).
                    0.299 * r as f32 + 0.587 * g as f32 + 0.114 * b as f32
                };
                *cell += s;
            }
        }
    }
    let wu = w as usize;
    match img {
        Pixels::Rgb(b) | Pixels::Dynamic(DynamicImage::ImageRgb8(b)) => {
            accumulate(&mut acc, b.as_raw(), 3, wu, ow, oh, ku)
        }
        Pixels::Dynamic(DynamicImage::ImageLuma8(b)) => {
            accumulate(&mut acc, b.as_raw(), 1, wu, ow, oh, ku)
        }
        Pixels::Dynamic(DynamicImage::ImageRgba8(b)) => {
            accumulate(&mut acc, b.as_raw(), 4, wu, ow, oh, ku)
        }
        Pixels::Dynamic(other) => {
            accumulate(&mut acc, other.to_luma8().as_raw(), 1, wu, ow, oh, ku)
        }
    }
    let inv = 1.0 / (k * k) as f32;
    for v in acc.iter_mut() {
        *v *= inv;
    }
    (
        lsd::GrayImage {
            width: ow,
            height: oh,
            data: acc,
        },
        k,
    )
}

/// LSD's Gaussian sub-sampling (reference implementation's `gaussian_sampling`): separable
/// Gaussian of sigma `LSD_SIGMA_SCALE / scale`, sampled every `1/scale` pixels.
fn gaussian_sampling(img: &lsd::GrayImage, scale: f64) -> lsd::GrayImage {
    let sigma = LSD_SIGMA_SCALE / scale;
    // Kernel half-size for a 10⁻³ tail (reference: prec = 3, h = ceil(σ·sqrt(2·prec·ln 10))).
    let half = (sigma * (2.0 * 3.0 * 10f64.ln()).sqrt()).ceil() as isize;
    let n = (2 * half + 1) as usize;
    let (w, h) = (img.width, img.height);
    let (nw, nh) = ((w as f64 * scale) as usize, (h as f64 * scale) as usize);
    let kernel = |offset: f64| -> Vec<f64> {
        let mut k: Vec<f64> = (0..n)
            .map(|i| {
                let d = i as f64 - half as f64 - offset;
                (-0.5 * d * d / (sigma * sigma)).exp()
            })
            .collect();
        let s: f64 = k.iter().sum();
        k.iter_mut().for_each(|v| *v /= s);
        k
    };
    let reflect = |j: isize, len: usize| -> usize {
        let l = len as isize;
        let mut j = j;
        while j < 0 || j >= l {
            if j < 0 {
                j = -j - 1;
            }
            if j >= l {
                j = 2 * l - j - 1;
            }
        }
        j as usize
    };
    let mut aux = vec![0.0f32; nw * h];
    for x in 0..nw {
        let xx = x as f64 / scale;
        let xc = (xx + 0.5).floor();
        let k = kernel(xx - xc);
        for y in 0..h {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let j = reflect(xc as isize + i as isize - half, w);
                s += kv * img.data[y * w + j] as f64;
            }
            aux[y * nw + x] = s as f32;
        }
    }
    let mut out = vec![0.0f32; nw * nh];
    for y in 0..nh {
        let yy = y as f64 / scale;
        let yc = (yy + 0.5).floor();
        let k = kernel(yy - yc);
        for x in 0..nw {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let j = reflect(yc as isize + i as isize - half, h);
                s += kv * aux[j * nw + x] as f64;
            }
            out[y * nw + x] = s as f32;
        }
    }
    lsd::GrayImage {
        width: nw,
        height: nh,
        data: out,
    }
}

/// Detect line segments in an image, in the image's pixel coordinates.
pub fn detect_segments(img: &DynamicImage) -> Vec<Segment> {
    let (grey, k) = grey_downscaled(img.into());
    segments_of_grey(&grey, k)
}

/// The scale LSD samples a working copy of long side `long_side` at: its 0.8, except that the
/// image it reads is at least [`LSD_MIN_SIDE`] on its long side, up-sampled by at most
/// [`LSD_MAX_UPSAMPLE`].
fn lsd_scale(long_side: usize) -> f64 {
    LSD_SCALE.max((LSD_MIN_SIDE / long_side.max(1) as f64).min(LSD_MAX_UPSAMPLE))
}

fn segments_of_grey(grey: &lsd::GrayImage, k: u32) -> Vec<Segment> {
    let lsd_scale = lsd_scale(grey.width.max(grey.height));
    let small = gaussian_sampling(grey, lsd_scale);
    let segs = lsd::detect(&small, 0.0);
    let k = k as f64;
    // Sample x of the sub-sampled image was taken at source pixel index x/scale, so the
    // continuous coordinate X maps to (X − ½)/scale + ½ in the box-downscaled copy, then ·k.
    let map = |p: [f64; 2]| {
        [
            k * ((p[0] - 0.5) / lsd_scale + 0.5),
            k * ((p[1] - 0.5) / lsd_scale + 0.5),
        ]
    };
    segs.into_iter()
        .map(|s| Segment {
            p1: map(s.p1),
            p2: map(s.p2),
            width: s.width * k / lsd_scale,
            log_nfa: s.log_nfa,
        })
        .collect()
}

fn check_user(name: &'static str, v: Option<f64>, lo: f64, hi: f64) -> Result<(), CalibrateError> {
    match v {
        Some(x) if !(x.is_finite() && x > lo && x < hi) => {
            Err(CalibrateError::InvalidUser { name, value: x })
        }
        _ => Ok(()),
    }
}

/// The pixels a calibration reads: any decoded image, or an RGB buffer (borrowed, not copied into
/// a [`DynamicImage`]).
#[derive(Debug, Clone, Copy)]
pub enum Pixels<'a> {
    Dynamic(&'a DynamicImage),
    Rgb(&'a image::RgbImage),
}

impl<'a> From<&'a DynamicImage> for Pixels<'a> {
    fn from(image: &'a DynamicImage) -> Self {
        Pixels::Dynamic(image)
    }
}

impl<'a> From<&'a image::RgbImage> for Pixels<'a> {
    fn from(image: &'a image::RgbImage) -> Self {
        Pixels::Rgb(image)
    }
}

impl Pixels<'_> {
    /// `(width, height)` in pixels.
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            Pixels::Dynamic(i) => (i.width(), i.height()),
            Pixels::Rgb(i) => i.dimensions(),
        }
    }
}

/// One fit of the vanishing-point model under one set of priors.
struct Fit {
    priors: [vp::Prior; 3],
    init: vp::Init,
    /// `None`: no vanishing point agreed with any hypothesis.
    refined: Option<vp::Refined>,
}

/// The prior part of a fit's negative log Laplace evidence under one mixture component of weight
/// `weight`: the Gaussian priors' `½ z²` at the fit, minus ln `weight`, plus the focal's Occam
/// factor `½ ln(1 + σ² I)` (σ the component's sigma of ln f, I the data's information about ln f).
/// Pitch and roll have the same prior under every component, so their Occam factors cancel and
/// are left out. The data part is [`vp::ImageResiduals::cost`].
fn neg_log_prior(fit: &vp::Refined, priors: &[vp::Prior; 3], weight: f64) -> f64 {
    let z2 = |i: usize, x: f64| {
        let p = priors[i];
        if p.sigma > 0.0 {
            ((x - p.mean) / p.sigma).powi(2)
        } else {
            0.0
        }
    };
    let prior = 0.5 * (z2(0, fit.pitch) + z2(1, fit.roll) + z2(2, fit.focal.ln()));
    let occam = 0.5 * (priors[2].sigma.powi(2) * fit.data_info[2]).ln_1p();
    prior - weight.ln() + occam
}

/// Calibrate one photo (already EXIF-oriented, see [`load_oriented`]).
pub fn calibrate<'a>(
    image: impl Into<Pixels<'a>>,
    exif: Option<&ExifInfo>,
    user: &UserCamera,
) -> Result<Calibration, CalibrateError> {
    let image: Pixels<'a> = image.into();
    let (w, h) = image.dimensions();
    if w < 8 || h < 8 {
        return Err(CalibrateError::EmptyImage(w, h));
    }
    let half_pi = std::f64::consts::FRAC_PI_2;
    check_user("pitch", user.pitch, -half_pi, half_pi)?;
    check_user("roll", user.roll, -half_pi, half_pi)?;
    check_user("focal_px", user.focal_px, 0.0, f64::INFINITY)?;
    let t0 = Instant::now();
    let (grey, k) = grey_downscaled(image);
    let t1 = Instant::now();
    let all = segments_of_grey(&grey, k);
    let t2 = Instant::now();
    let scale = w.max(h) as f64;
    let min_len = MIN_SEGMENT_FRACTION * scale;
    let segs: Vec<Segment> = all
        .iter()
        .copied()
        .filter(|s| s.length() >= min_len)
        .collect();
    let pp = user
        .principal_point
        .unwrap_or(DVec2::new(0.5 * w as f64, 0.5 * h as f64));

    // Priors (user values are priors with sigma 0).
    let (f_mean, f_sigma, f_source) = if let Some(f) = user.focal_px {
        (f, 0.0, Source::User)
    } else if let Some((f, _)) = exif.and_then(|e| e.focal_px(w, h)) {
        (f, EXIF_LN_FOCAL_SIGMA, Source::Exif)
    } else {
        (
            PRIOR_FOCAL_35MM * (w as f64).hypot(h as f64) / crate::camera::FULL_FRAME_DIAGONAL_MM,
            PRIOR_LN_FOCAL_SIGMA,
            Source::Prior,
        )
    };
    let pitch_prior = match user.pitch {
        Some(p) => (p, 0.0, Source::User),
        None => (0.0, PRIOR_PITCH_SIGMA, Source::Prior),
    };
    let roll_prior = match user.roll {
        Some(r) => (r, 0.0, Source::User),
        None => (0.0, PRIOR_ROLL_SIGMA, Source::Prior),
    };
    let priors = [
        vp::Prior {
            mean: pitch_prior.0,
            sigma: pitch_prior.1,
        },
        vp::Prior {
            mean: roll_prior.0,
            sigma: roll_prior.1,
        },
        vp::Prior {
            mean: f_mean.ln(),
            sigma: f_sigma,
        },
    ];

    let fr = vp::Frame { pp, scale };
    let det = vp::detect(&segs, &fr, SEED);
    let fit_under = |priors: [vp::Prior; 3]| -> Fit {
        let init = vp::initialise(&segs, &det, &fr, &priors);
        let init = vp::Init {
            pitch: user.pitch.unwrap_or(init.pitch),
            roll: user.roll.unwrap_or(init.roll),
            focal: user.focal_px.unwrap_or(init.focal),
            ..init
        };
        let refined = (init.use_zenith || !init.horizontal.is_empty()).then(|| {
            let opts = vp::RefineOptions {
                priors,
                use_zenith: init.use_zenith,
                scale,
                pp_fixed: user.principal_point.is_some(),
            };
            vp::refine(&segs, pp, &det, &init, &opts)
        });
        Fit {
            priors,
            init,
            refined,
        }
    };
    let mut fit = fit_under(priors);
    let mut telephoto_prior = false;
    if f_source == Source::Prior {
        // The generic prior is a mixture (see [`TELEPHOTO_FOCAL_35MM`]): fit under its telephoto
        // component too and keep the fit with the larger evidence.
        let mut tele = priors;
        tele[2] = vp::Prior {
            mean: (f_mean * TELEPHOTO_FOCAL_35MM / PRIOR_FOCAL_35MM).ln(),
            sigma: PRIOR_LN_FOCAL_SIGMA,
        };
        let tele = fit_under(tele);
        if let (Some(a), Some(b)) = (&fit.refined, &tele.refined) {
            let (ra, rb) = (
                vp::image_residuals(&segs, &fr, a),
                vp::image_residuals(&segs, &fr, b),
            );
            // Both fits' segments at the main fit's residual spread.
            if let Some(spread) = ra.spread() {
                let wide = ra.cost(spread) + neg_log_prior(a, &fit.priors, 1.0 - TELEPHOTO_WEIGHT);
                let telephoto = rb.cost(spread) + neg_log_prior(b, &tele.priors, TELEPHOTO_WEIGHT);
                if telephoto < wide {
                    fit = tele;
                    telephoto_prior = true;
                }
            }
        }
    }
    let Fit {
        priors,
        init,
        refined,
    } = fit;
    let vps_found = refined.is_some();
    let (pitch, horizon_line_sigma, roll, focal, ln_f_sigma, vanishing_points, assigned) =
        if let Some(r) = refined {
            let pick = |i: usize, value: f64, prior_src: Source| -> Measured {
                let sp = priors[i].sigma;
                let s = r.sigma[i];
                let source = if sp == 0.0 {
                    Source::User
                } else if s * s < 0.5 * sp * sp {
                    // The data carried more information than the prior.
                    Source::VanishingPoints
                } else {
                    prior_src
                };
                Measured {
                    value,
                    sigma: s,
                    source,
                }
            };
            let mut pm = pick(0, r.pitch, pitch_prior.2);
            let mut line_sigma = pm.sigma;
            if user.principal_point.is_none() && pm.source != Source::User {
                // The principal point is assumed at the centre; its unknown offset along the
                // vertical (sigma vp::PP_SIGMA of the larger side) moves the pitch by offset / f
                // for the same horizon line.
                let s_pp = vp::PP_SIGMA * scale / r.focal;
                pm.sigma = pm.sigma.hypot(s_pp);
                if init.horizontal.is_empty() {
                    // The zenith's polar alone: the line moves with the principal point too.
                    line_sigma = pm.sigma;
                }
            }
            let rm = pick(1, r.roll, roll_prior.2);
            let fm = pick(2, r.focal, f_source);
            let horizontal_set: Vec<usize> = init.horizontal.clone();
            let vps = VanishingPoints {
                zenith: init.use_zenith.then_some(r.zenith_vp),
                horizontal: r.horizontal_vps.clone(),
                other: det
                    .others
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| !horizontal_set.contains(i))
                    .map(|(_, v)| v.point)
                    .collect(),
            };
            (pm, line_sigma, rm, fm, r.sigma[2], vps, r.assigned)
        } else {
            let m = |(v, s, src): (f64, f64, Source)| Measured {
                value: v,
                sigma: s,
                source: src,
            };
            (
                m(pitch_prior),
                pitch_prior.1,
                m(roll_prior),
                Measured {
                    value: f_mean,
                    sigma: 0.0,
                    source: f_source,
                },
                f_sigma,
                VanishingPoints {
                    zenith: None,
                    horizontal: Vec::new(),
                    other: det.others.iter().map(|v| v.point).collect(),
                },
                0,
            )
        };
    let focal_px = Measured {
        // User values exactly as given (the refinement works in ln f).
        value: user.focal_px.unwrap_or(focal.value),
        sigma: focal.value * ln_f_sigma,
        ..focal
    };
    let pitch = Measured {
        value: user.pitch.unwrap_or(pitch.value),
        ..pitch
    };
    let roll = Measured {
        value: user.roll.unwrap_or(roll.value),
        ..roll
    };
    let t3 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(Calibration {
        pitch,
        roll,
        focal_px,
        ln_focal_sigma: ln_f_sigma,
        horizon_line_sigma,
        vanishing_points,
        segments: segs.len(),
        line_segments: all,
        segments_assigned: assigned,
        vps_found,
        telephoto_prior,
        exif_other_frame: exif
            .filter(|e| user.focal_px.is_none() && (e.focal_35mm.is_some() || e.focal_mm.is_some()))
            .and_then(|e| e.other_frame(w, h))
            .map(|(a, b)| [a, b]),
        principal_point: [pp.x, pp.y],
        width: w,
        height: h,
        timings: Timings {
            prepare_ms: ms(t0, t1),
            lsd_ms: ms(t1, t2),
            vp_ms: ms(t2, t3),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_are_in_full_image_pixel_coordinates() {
        // Step edges at x = 400 and y = 300 of a 2100 × 1500 image (box factor 3, then 0.8).
        let (w, h) = (2100u32, 1500u32);
        let img = image::GrayImage::from_fn(w, h, |x, y| {
            image::Luma([if x >= 400 && y >= 300 { 200 } else { 40 }])
        });
        let segs = detect_segments(&DynamicImage::ImageLuma8(img));
        let vert = segs
            .iter()
            .find(|s| (s.p1[0] - s.p2[0]).abs() < 1.0)
            .expect("vertical edge");
        let horiz = segs
            .iter()
            .find(|s| (s.p1[1] - s.p2[1]).abs() < 1.0)
            .expect("horizontal edge");
        assert!((vert.p1[0] - 400.0).abs() < 1.0, "{vert:?}");
        assert!((horiz.p1[1] - 300.0).abs() < 1.0, "{horiz:?}");
    }
}
