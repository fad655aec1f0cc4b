//! Compositing a rendered [`Frame`] over the photo, in linear light, and exporting its layers.
//!
//! # Conventions
//! Photos are 8-bit sRGB. Compositing decodes to linear light with the exact sRGB transfer
//! function (IEC 61966-2-1), computes `out = prop + (1 − α) · photo · (1 − shadow)` (the prop is
//! premultiplied), and re-encodes with rounding to nearest. Pixels where the prop alpha and the
//! shadow are both exactly 0 are copied unchanged, so the photo outside the prop and its shadow
//! is bit-identical to the input.
//!
//! With an [`Occlusion`] (what in the photo stands in front of the props, [`occlusion`]), the prop
//! is weighted by `1 − o_prop` and the shadow by `1 − o_shadow`: where the photo stands fully in
//! front, the pixel is the photo's, bit for bit.

pub mod look;
pub mod occlusion;

use std::path::{Path, PathBuf};

use image::{GrayImage, RgbImage, RgbaImage};
use thiserror::Error;

use crate::color::{decode_lut, encode_fast, encode_lut, encode_u8};
pub use crate::color::{linear_to_srgb, srgb_to_linear};
pub use occlusion::{Occluder, Occlusion, PropExtent};

use crate::render::{Frame, DEFAULT_AMBIENT};

/// Errors of compositing and layer export.
#[derive(Debug, Error)]
pub enum CompositeError {
    #[error("photo is {photo_w}×{photo_h} but the frame is {frame_w}×{frame_h}")]
    SizeMismatch {
        photo_w: u32,
        photo_h: u32,
        frame_w: u32,
        frame_h: u32,
    },
    #[error("frame buffers do not match its rectangle")]
    BadFrame,
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode {path}: {source}")]
    Image {
        path: PathBuf,
        source: image::ImageError,
    },
}

fn check(photo_w: u32, photo_h: u32, frame: &Frame) -> Result<(), CompositeError> {
    if photo_w != frame.width || photo_h != frame.height {
        return Err(CompositeError::SizeMismatch {
            photo_w,
            photo_h,
            frame_w: frame.width,
            frame_h: frame.height,
        });
    }
    let r = frame.rect;
    if frame.prop.len() != r.area()
        || frame.shadow.len() != r.area()
        || r.x + r.width > frame.width
        || r.y + r.height > frame.height
    {
        return Err(CompositeError::BadFrame);
    }
    Ok(())
}

/// Composite the frame over the photo (see the module doc).
pub fn composite(photo: &RgbImage, frame: &Frame) -> Result<RgbImage, CompositeError> {
    composite_with(photo, frame, [1.0; 3], None)
}

/// [`composite`] with the shadow matte weighted per channel (`photo_c · (1 − shadow · w_c)`): a
/// tinted shadow (sky-lit shadows keep more blue than red). `[1, 1, 1]` is [`composite`].
pub fn composite_tinted(
    photo: &RgbImage,
    frame: &Frame,
    shadow_weights: [f32; 3],
) -> Result<RgbImage, CompositeError> {
    composite_with(photo, frame, shadow_weights, None)
}

/// Composite the frame over the photo with what stands in front of it (see the module doc).
pub fn composite_occluded(
    photo: &RgbImage,
    frame: &Frame,
    occlusion: Option<&Occlusion>,
) -> Result<RgbImage, CompositeError> {
    composite_with(photo, frame, [1.0; 3], occlusion)
}

/// The composite with a tinted shadow ([`composite_tinted`]) and what stands in front of the props
/// ([`composite_occluded`]).
pub fn composite_with(
    photo: &RgbImage,
    frame: &Frame,
    shadow_weights: [f32; 3],
    occlusion: Option<&Occlusion>,
) -> Result<RgbImage, CompositeError> {
    // Checked before the copy, so that a bad frame costs no copy of the photo.
    check_inputs(photo, frame, occlusion)?;
    let mut out = photo.clone();
    composite_in_place(&mut out, frame, shadow_weights, occlusion)?;
    Ok(out)
}

fn check_inputs(
    photo: &RgbImage,
    frame: &Frame,
    occlusion: Option<&Occlusion>,
) -> Result<(), CompositeError> {
    check(photo.width(), photo.height(), frame)?;
    if occlusion.is_some_and(|o| !o.fits(frame)) {
        return Err(CompositeError::BadFrame);
    }
    Ok(())
}

/// [`composite_with`] written into the photo itself: only the pixels of the frame's rectangle
/// that a prop or a shadow touches change (the caller that no longer needs the photo saves a copy
/// of it: 36 MB at 12 MP). On an error the photo is unchanged.
pub fn composite_in_place(
    photo: &mut RgbImage,
    frame: &Frame,
    shadow_weights: [f32; 3],
    occlusion: Option<&Occlusion>,
) -> Result<(), CompositeError> {
    check_inputs(photo, frame, occlusion)?;
    let lut = decode_lut();
    let enc = encode_lut();
    let r = frame.rect;
    let (rw, stride) = (r.width as usize, photo.width() as usize * 3);
    let buf: &mut [u8] = photo;
    for y in 0..r.height as usize {
        let row = &mut buf[(r.y as usize + y) * stride + r.x as usize * 3..][..rw * 3];
        let props = &frame.prop[y * rw..][..rw];
        let shadows = &frame.shadow[y * rw..][..rw];
        for (i, (px, p)) in row.chunks_exact_mut(3).zip(props).enumerate() {
            // Weights of the prop and the shadow: 1 where nothing stands in front.
            let (wp, ws) = occlusion.map_or((1.0, 1.0), |o| {
                (1.0 - o.prop[y * rw + i], 1.0 - o.shadow[y * rw + i])
            });
            let m = shadows[i].clamp(0.0, 1.0) * ws;
            let a = p[3].clamp(0.0, 1.0) * wp;
            if leaves_pixel(a, m) {
                continue;
            }
            for k in 0..3 {
                let keep = (1.0 - a) * (1.0 - m * shadow_weights[k]).max(0.0);
                px[k] = encode_fast(enc, p[k] * wp + keep * lut[px[k] as usize]);
            }
        }
    }
    Ok(())
}

/// Whether a pixel with prop coverage `alpha` and shadow opacity `shadow` keeps the photo's
/// value ([`composite_in_place`]'s test; a NaN changes it).
fn leaves_pixel(alpha: f32, shadow: f32) -> bool {
    alpha <= 0.0 && shadow <= 0.0
}

/// Whether compositing `frame` (and the grain where its props show) may change a pixel of the
/// rectangle `x0..x1 × y0..y1`: some pixel there has prop coverage or shadow. Occlusion only
/// takes changes away, so this holds for the occluded composite too.
pub fn frame_touches(frame: &Frame, x0: u32, y0: u32, x1: u32, y1: u32) -> bool {
    let r = frame.rect;
    let (ax, ay) = (x0.max(r.x), y0.max(r.y));
    let (bx, by) = (x1.min(r.x + r.width), y1.min(r.y + r.height));
    if ax >= bx || ay >= by {
        return false;
    }
    let rw = r.width as usize;
    (ay..by).any(|y| {
        let row = (y - r.y) as usize * rw;
        (ax..bx).any(|x| {
            let i = row + (x - r.x) as usize;
            // A frame whose planes are short (never one the renderer made) counts as touching.
            match (frame.prop.get(i), frame.shadow.get(i)) {
                (Some(p), Some(&m)) => !leaves_pixel(p[3].clamp(0.0, 1.0), m.clamp(0.0, 1.0)),
                _ => true,
            }
        })
    })
}

/// Linear luminance weights of Rec. 709 / sRGB primaries.
const LUMA: [f32; 3] = [0.2126, 0.7152, 0.0722];
/// Linear mid grey (18 % reflectance): the photo brightness that gives the default ambient.
const MID_GREY: f32 = 0.18;
/// Range of the ambient's brightness scale relative to the default.
const AMBIENT_SCALE_RANGE: (f32, f32) = (0.5, 1.5);
/// Range of each channel's tint relative to grey (keeps strongly coloured photos plausible).
const TINT_RANGE: (f32, f32) = (0.7, 1.3);
/// Sample every N-th pixel in x and y when averaging the photo.
const AMBIENT_STRIDE: u32 = 4;

/// Ambient light tinted from the photo: its mean linear colour, normalised to grey and scaled by
/// its brightness relative to mid grey, around [`DEFAULT_AMBIENT`].
pub fn ambient_from_photo(photo: &RgbImage) -> [f32; 3] {
    let lut = decode_lut();
    let mut sum = [0.0f64; 3];
    let mut n = 0u64;
    for y in (0..photo.height()).step_by(AMBIENT_STRIDE as usize) {
        for x in (0..photo.width()).step_by(AMBIENT_STRIDE as usize) {
            let p = photo.get_pixel(x, y);
            for k in 0..3 {
                sum[k] += f64::from(lut[p.0[k] as usize]);
            }
            n += 1;
        }
    }
    if n == 0 {
        return [DEFAULT_AMBIENT; 3];
    }
    let mean = sum.map(|s| (s / n as f64) as f32);
    let lum: f32 = (0..3).map(|k| LUMA[k] * mean[k]).sum();
    if lum <= 1e-6 {
        return [DEFAULT_AMBIENT * AMBIENT_SCALE_RANGE.0; 3];
    }
    let scale = (lum / MID_GREY).clamp(AMBIENT_SCALE_RANGE.0, AMBIENT_SCALE_RANGE.1);
    mean.map(|c| DEFAULT_AMBIENT * scale * (c / lum).clamp(TINT_RANGE.0, TINT_RANGE.1))
}

/// Files written by [`write_layers`].
#[derive(Debug, Clone, PartialEq)]
pub struct LayerPaths {
    /// Prop colour, 8-bit sRGB RGBA with straight (unpremultiplied) alpha, full image size.
    pub prop: PathBuf,
    /// Shadow matte, 8-bit grey: 0 = no shadow, 255 = black, full image size; where something in
    /// the photo stands in front of the shadowed ground, already taken out.
    pub shadow: PathBuf,
    /// Occlusion matte of the props, 8-bit grey: 255 = the photo stands in front of the prop
    /// (composite `prop · (1 − occlusion)`), 0 = the prop shows, full image size.
    pub occlusion: PathBuf,
}

/// The prop as a straight-alpha sRGB RGBA image of the full frame size.
pub fn prop_layer(frame: &Frame) -> Result<RgbaImage, CompositeError> {
    check(frame.width, frame.height, frame)?;
    let mut img = RgbaImage::new(frame.width, frame.height);
    let r = frame.rect;
    for y in 0..r.height {
        for x in 0..r.width {
            let p = frame.prop[(y * r.width + x) as usize];
            let a = p[3].clamp(0.0, 1.0);
            if a <= 0.0 {
                continue;
            }
            let c = |k: usize| encode_u8(p[k] / a);
            img.put_pixel(
                r.x + x,
                r.y + y,
                image::Rgba([c(0), c(1), c(2), (a * 255.0).round() as u8]),
            );
        }
    }
    Ok(img)
}

/// The shadow matte as an 8-bit grey image of the full frame size.
pub fn shadow_layer(frame: &Frame) -> Result<GrayImage, CompositeError> {
    shadow_layer_occluded(frame, None)
}

/// The shadow matte with the occlusion of the shadow taken out.
pub fn shadow_layer_occluded(
    frame: &Frame,
    occlusion: Option<&Occlusion>,
) -> Result<GrayImage, CompositeError> {
    check(frame.width, frame.height, frame)?;
    if occlusion.is_some_and(|o| !o.fits(frame)) {
        return Err(CompositeError::BadFrame);
    }
    let mut img = GrayImage::new(frame.width, frame.height);
    let r = frame.rect;
    for y in 0..r.height {
        for x in 0..r.width {
            let i = (y * r.width + x) as usize;
            let w = occlusion.map_or(1.0, |o| 1.0 - o.shadow[i]);
            let m = frame.shadow[i].clamp(0.0, 1.0) * w;
            img.put_pixel(r.x + x, r.y + y, image::Luma([(m * 255.0).round() as u8]));
        }
    }
    Ok(img)
}

/// The prop occlusion matte as an 8-bit grey image of the full frame size (0 without occlusion).
pub fn occlusion_layer(
    frame: &Frame,
    occlusion: Option<&Occlusion>,
) -> Result<GrayImage, CompositeError> {
    check(frame.width, frame.height, frame)?;
    let mut img = GrayImage::new(frame.width, frame.height);
    let Some(o) = occlusion else {
        return Ok(img);
    };
    if !o.fits(frame) {
        return Err(CompositeError::BadFrame);
    }
    let r = frame.rect;
    for y in 0..r.height {
        for x in 0..r.width {
            let v = o.prop[(y * r.width + x) as usize].clamp(0.0, 1.0);
            img.put_pixel(r.x + x, r.y + y, image::Luma([(v * 255.0).round() as u8]));
        }
    }
    Ok(img)
}

/// Encode a PNG and write it atomically (temporary file + rename).
fn write_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<(), CompositeError>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|source| CompositeError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    crate::io::write_atomic(path, &bytes).map_err(|e| CompositeError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })
}

/// Write `prop.png`, `shadow.png` and `occlusion.png` into `dir` (created if missing), each
/// atomically, with nothing in front of the props.
pub fn write_layers(dir: &Path, frame: &Frame) -> Result<LayerPaths, CompositeError> {
    write_layers_occluded(dir, frame, None)
}

/// Write `prop.png`, `shadow.png` (occluded shadow taken out) and `occlusion.png` into `dir`
/// (created if missing), each atomically.
pub fn write_layers_occluded(
    dir: &Path,
    frame: &Frame,
    occlusion: Option<&Occlusion>,
) -> Result<LayerPaths, CompositeError> {
    std::fs::create_dir_all(dir).map_err(|source| CompositeError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let paths = LayerPaths {
        prop: dir.join("prop.png"),
        shadow: dir.join("shadow.png"),
        occlusion: dir.join("occlusion.png"),
    };
    write_png(&paths.prop, &prop_layer(frame)?)?;
    write_png(&paths.shadow, &shadow_layer_occluded(frame, occlusion)?)?;
    write_png(&paths.occlusion, &occlusion_layer(frame, occlusion)?)?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::PixelRect;
    use image::Rgb;

    fn frame(w: u32, h: u32, rect: PixelRect, a: f32, m: f32) -> Frame {
        Frame {
            width: w,
            height: h,
            rect,
            prop: vec![[0.5 * a, 0.25 * a, 0.0, a]; rect.area()],
            shadow: vec![m; rect.area()],
        }
    }

    #[test]
    fn untouched_outside_and_linear_inside() {
        let photo = RgbImage::from_fn(8, 6, |x, y| Rgb([(x * 30) as u8, (y * 40) as u8, 77]));
        let rect = PixelRect {
            x: 2,
            y: 1,
            width: 3,
            height: 2,
        };
        // Shadow only: 50 % in linear light, not in sRGB.
        let out = composite(&photo, &frame(8, 6, rect, 0.0, 0.5)).unwrap();
        for (x, y, p) in out.enumerate_pixels() {
            let q = photo.get_pixel(x, y);
            if rect.contains(x, y) {
                let l = srgb_to_linear(f32::from(q.0[2]) / 255.0) * 0.5;
                assert!(p.0[2].abs_diff(encode_u8(l)) <= 1);
                assert_ne!(p.0[2], q.0[2] / 2);
            } else {
                assert_eq!(p, q);
            }
        }
        // Opaque prop replaces the photo.
        let out = composite(&photo, &frame(8, 6, rect, 1.0, 0.3)).unwrap();
        let p = out.get_pixel(3, 2);
        assert_eq!(p.0, [encode_u8(0.5), encode_u8(0.25), 0]);
    }

    #[test]
    fn size_mismatch_is_an_error() {
        let photo = RgbImage::new(4, 4);
        assert!(composite(&photo, &Frame::empty(5, 4)).is_err());
        assert_eq!(composite(&photo, &Frame::empty(4, 4)).unwrap(), photo);
    }

    #[test]
    fn in_place_is_the_copy_and_a_bad_frame_leaves_the_photo() {
        let photo = RgbImage::from_fn(9, 7, |x, y| Rgb([(x * 25) as u8, (y * 35) as u8, 90]));
        let rect = PixelRect {
            x: 3,
            y: 2,
            width: 4,
            height: 3,
        };
        let f = frame(9, 7, rect, 0.6, 0.4);
        let copied = composite_with(&photo, &f, [0.9, 1.0, 1.1], None).unwrap();
        let mut in_place = photo.clone();
        composite_in_place(&mut in_place, &f, [0.9, 1.0, 1.1], None).unwrap();
        assert_eq!(in_place, copied);
        assert_ne!(in_place, photo);
        let mut kept = photo.clone();
        let bad = frame(10, 7, rect, 0.6, 0.4);
        assert!(composite_in_place(&mut kept, &bad, [1.0; 3], None).is_err());
        assert_eq!(kept, photo);
    }

    #[test]
    fn ambient_follows_photo_tint() {
        let bluish = RgbImage::from_pixel(16, 16, Rgb([90, 110, 160]));
        let a = ambient_from_photo(&bluish);
        assert!(a[2] > a[1] && a[1] > a[0], "{a:?}");
        let grey = RgbImage::from_pixel(16, 16, Rgb([118, 118, 118]));
        let g = ambient_from_photo(&grey);
        assert!((g[0] - g[2]).abs() < 1e-5);
        assert!((g[0] - DEFAULT_AMBIENT).abs() < 0.05, "{g:?}");
    }

    #[test]
    fn layers_unpremultiply() {
        let rect = PixelRect {
            x: 1,
            y: 1,
            width: 1,
            height: 1,
        };
        let f = frame(3, 3, rect, 0.5, 0.2);
        let p = prop_layer(&f).unwrap();
        assert_eq!(
            p.get_pixel(1, 1).0,
            [encode_u8(0.5), encode_u8(0.25), 0, 128]
        );
        assert_eq!(p.get_pixel(0, 0).0, [0, 0, 0, 0]);
        let s = shadow_layer(&f).unwrap();
        assert_eq!(s.get_pixel(1, 1).0, [51]);
    }
}
