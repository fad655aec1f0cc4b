//! EXIF reading (through the `kamadak-exif` crate): focal length and orientation.
//!
//! # Conventions
//!
//! Focal lengths in millimetres as stored; [`ExifInfo::focal_px`] converts to pixels of the image
//! *as displayed* (after the orientation is applied; a focal length in pixels does not change
//! under the 90° rotations since pixels are square). Orientation is the EXIF code 1–8 (CIPA
//! DC-008 §4.6.4, tag 0x0112).

use std::io::Cursor;

use exif::{In, Tag, Value};
use serde::Serialize;

use crate::camera::FULL_FRAME_DIAGONAL_MM;

/// Millimetres per inch, for `FocalPlaneResolutionUnit` = 2 (inch, CIPA DC-008 tag 0xA210).
const MM_PER_INCH: f64 = 25.4;
/// Millimetres per centimetre, for `FocalPlaneResolutionUnit` = 3 (cm).
const MM_PER_CM: f64 = 10.0;
/// Plausible sensor width range in mm for the focal-plane route: 1 mm (tiny phone modules are
/// ~4 mm) to 60 mm (medium format is ~54 mm). Outside it the tags are taken to be inconsistent.
const SENSOR_WIDTH_MM: (f64, f64) = (1.0, 60.0);

/// Largest relative difference between the aspect ratio of the frame the EXIF describes
/// (`PixelXDimension` × `PixelYDimension`) and the image's for the EXIF focal to be used: 2 %
/// (encoders round odd sizes to whole 8- or 16-pixel blocks: 4032 × 3024 stored as 4032 × 3016 is
/// 0.3 %).
const ASPECT_TOLERANCE: f64 = 0.02;

/// What the EXIF block says about the camera.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ExifInfo {
    /// Orientation code 1–8 (1 = as stored).
    pub orientation: u16,
    /// `FocalLengthIn35mmFilm`, mm (0 means unknown in EXIF and is dropped).
    pub focal_35mm: Option<f64>,
    /// `FocalLength`, mm.
    pub focal_mm: Option<f64>,
    /// `FocalPlaneXResolution` in pixels per millimetre (unit applied).
    pub focal_plane_px_per_mm: Option<f64>,
    /// `PixelXDimension` × `PixelYDimension` as stored (before orientation), if given.
    pub pixel_dims: Option<(u32, u32)>,
    /// Camera make and model, for diagnostics.
    pub camera: Option<String>,
}

/// How a focal length in pixels was obtained from EXIF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FocalFrom {
    /// `FocalLengthIn35mmFilm` over the image diagonal.
    Equivalent35mm,
    /// `FocalLength` × `FocalPlaneXResolution`.
    FocalPlane,
}

impl ExifInfo {
    /// Focal length in pixels for an image of `width × height` pixels (as decoded), with the
    /// route used. `None` when the tags are missing or inconsistent, or when the EXIF describes
    /// another frame: its `PixelXDimension` × `PixelYDimension` have another aspect ratio than the
    /// image (beyond [`ASPECT_TOLERANCE`], either orientation), as after a crop by a tool that kept
    /// the capture's EXIF. Its focal then belongs to the uncropped frame, too short by the crop
    /// factor (docs/real-photos.md, **Stale EXIF after a crop**).
    pub fn focal_px(&self, width: u32, height: u32) -> Option<(f64, FocalFrom)> {
        if self.other_frame(width, height).is_some() || width == 0 || height == 0 {
            return None;
        }
        let (w, h) = (width as f64, height as f64);
        if let Some(f35) = self.focal_35mm.filter(|f| *f > 0.0) {
            return Some((
                f35 * w.hypot(h) / FULL_FRAME_DIAGONAL_MM,
                FocalFrom::Equivalent35mm,
            ));
        }
        let f_mm = self.focal_mm.filter(|f| *f > 0.0)?;
        let ppmm = self.focal_plane_px_per_mm.filter(|r| *r > 0.0)?;
        // The focal-plane resolution refers to the full sensor readout, whose size is
        // PixelX/YDimension when given, else the decoded image's; and a plausible sensor size.
        let dw = w.max(h);
        let sw = self.pixel_dims.map_or(dw, |(a, b)| a.max(b) as f64);
        let sensor_mm = sw / ppmm;
        if !(SENSOR_WIDTH_MM.0..=SENSOR_WIDTH_MM.1).contains(&sensor_mm) {
            return None;
        }
        Some((f_mm * ppmm * dw / sw, FocalFrom::FocalPlane))
    }

    /// `PixelXDimension` × `PixelYDimension` as stored, where they give another aspect ratio than
    /// a `width × height` image (beyond [`ASPECT_TOLERANCE`], either orientation): the EXIF
    /// describes another frame, such as the capture a crop was cut from.
    pub fn other_frame(&self, width: u32, height: u32) -> Option<(u32, u32)> {
        let (a, b) = self.pixel_dims?;
        let aspect = |x: u32, y: u32| f64::from(x.max(y)) / f64::from(x.min(y).max(1));
        ((aspect(a, b) / aspect(width, height) - 1.0).abs() > ASPECT_TOLERANCE).then_some((a, b))
    }
}

/// Errors of EXIF reading.
#[derive(Debug, thiserror::Error)]
pub enum ExifError {
    /// The EXIF block exists but is malformed.
    #[error("malformed EXIF: {0}")]
    Malformed(String),
}

fn rational(v: &Value) -> Option<f64> {
    match v {
        Value::Rational(r) => r.first().map(|r| r.to_f64()),
        Value::SRational(r) => r.first().map(|r| r.to_f64()),
        Value::Short(s) => s.first().map(|&s| s as f64),
        Value::Long(s) => s.first().map(|&s| s as f64),
        _ => None,
    }
    .filter(|x| x.is_finite())
}

/// Read the EXIF of a JPEG/TIFF/PNG/WebP file's bytes. `Ok(None)` when there is none.
pub fn read_exif(bytes: &[u8]) -> Result<Option<ExifInfo>, ExifError> {
    let ex = match exif::Reader::new().read_from_container(&mut Cursor::new(bytes)) {
        Ok(e) => e,
        Err(exif::Error::NotFound(_)) | Err(exif::Error::InvalidFormat(_)) => return Ok(None),
        Err(e) => return Err(ExifError::Malformed(e.to_string())),
    };
    let field = |t: Tag| ex.get_field(t, In::PRIMARY);
    let uint = |t: Tag| field(t).and_then(|f| f.value.get_uint(0));
    let orientation = uint(Tag::Orientation)
        .filter(|o| (1..=8).contains(o))
        .unwrap_or(1) as u16;
    let focal_35mm = uint(Tag::FocalLengthIn35mmFilm)
        .filter(|&f| f > 0)
        .map(f64::from);
    let focal_mm = field(Tag::FocalLength)
        .and_then(|f| rational(&f.value))
        .filter(|f| *f > 0.0);
    let unit_mm = match uint(Tag::FocalPlaneResolutionUnit).unwrap_or(2) {
        2 => Some(MM_PER_INCH),
        3 => Some(MM_PER_CM),
        _ => None,
    };
    let focal_plane_px_per_mm = field(Tag::FocalPlaneXResolution)
        .and_then(|f| rational(&f.value))
        .zip(unit_mm)
        .map(|(r, u)| r / u)
        .filter(|r| *r > 0.0);
    let pixel_dims = uint(Tag::PixelXDimension).zip(uint(Tag::PixelYDimension));
    let text = |t: Tag| {
        field(t).map(|f| {
            f.display_value()
                .to_string()
                .trim_matches('"')
                .trim()
                .to_string()
        })
    };
    let camera = match (text(Tag::Make), text(Tag::Model)) {
        (Some(a), Some(b)) => Some(format!("{a} {b}")),
        (a, b) => a.or(b),
    };
    Ok(Some(ExifInfo {
        orientation,
        focal_35mm,
        focal_mm,
        focal_plane_px_per_mm,
        pixel_dims,
        camera,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phone(pixel_dims: Option<(u32, u32)>) -> ExifInfo {
        ExifInfo {
            orientation: 1,
            focal_35mm: Some(26.0),
            pixel_dims,
            ..ExifInfo::default()
        }
    }

    #[test]
    fn the_35mm_focal_follows_a_resize_but_not_a_crop() {
        let capture = phone(Some((4032, 3024)));
        // The capture, rotated for display, and a copy resized to half.
        for (w, h) in [(4032, 3024), (3024, 4032), (2016, 1512)] {
            let (f, from) = capture.focal_px(w, h).expect("focal");
            let want = 26.0 * f64::from(w).hypot(f64::from(h)) / FULL_FRAME_DIAGONAL_MM;
            assert!((f - want).abs() < 1e-9, "{w}x{h}");
            assert_eq!(from, FocalFrom::Equivalent35mm);
        }
        // A square crop and a 16:9 crop of the capture with its EXIF kept: not its focal.
        assert_eq!(capture.focal_px(3024, 3024), None);
        assert_eq!(capture.focal_px(4032, 2268), None);
        assert_eq!(capture.other_frame(3024, 3024), Some((4032, 3024)));
        assert_eq!(capture.other_frame(1512, 2016), None);
        // Without PixelX/YDimension nothing tells a crop: the focal is used.
        assert!(phone(None).focal_px(3024, 3024).is_some());
    }
}
