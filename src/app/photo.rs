//! Photo → camera: calibration from the photo's lines and EXIF, people and cars from an objects
//! file or the detector, then the metric estimate.
//!
//! # Conventions
//! As in [`crate::camera`]. What the user gave ([`CameraOptions`]) always wins over what is
//! measured; measured values enter the estimate as priors with their uncertainties.

use std::path::Path;

use glam::DVec2;

use super::options::{check_threads, CameraOptions, InputOptions};
use super::{Error, Result, NO_REFERENCE_HINT};
use crate::calibrate;
use crate::detect::{Detection, Detector, DetectorOptions};
use crate::estimate::{self, Knowledge, Source};
use crate::io;
use crate::objects::Object;
use crate::report::{EstimateJson, ImageInfo, LevelJson};
use crate::timing;

/// The result of estimating one photo.
pub struct PhotoEstimate {
    pub width: u32,
    pub height: u32,
    pub objects: Vec<Object>,
    pub estimate: estimate::Estimate,
    /// The level horizon (the lines' level, beside the ground plane of `estimate`'s camera).
    pub level: estimate::LevelHorizon,
    pub json: EstimateJson,
    /// One-line warnings for the user (e.g. the camera height came from the prior alone).
    pub warnings: Vec<String>,
    /// The photo's line segments (the calibration's LSD pass, image pixels), for the stages that
    /// look for lines again (`crate::verticals`).
    pub line_segments: Vec<calibrate::Segment>,
}

/// Load the built-in detector, or a user's TorchScript model (`input.detector`), with
/// `input.threads` libtorch threads and the built-in networks in `input.precision`.
pub fn make_detector(input: &InputOptions) -> Result<Detector> {
    let model = input.detector.as_deref();
    if let Some(p) = model {
        if !p.is_file() {
            return Err(Error::NoDetectorModel(p.to_owned()));
        }
    }
    check_threads(input.threads)?;
    Detector::new(&DetectorOptions {
        threads: input.threads,
        precision: input.precision,
        custom_model: model.map(Path::to_path_buf),
        ..DetectorOptions::default()
    })
    .map_err(|source| match model {
        Some(p) => Error::DetectorModel {
            path: p.to_owned(),
            source,
        },
        None => Error::Detector(source),
    })
}

/// Estimator objects from detections: boxes that leave the frame are clipped to it (such objects
/// are already marked unusable by the detector).
pub fn objects_from_detections(dets: &[Detection], width: f64, height: f64) -> Vec<Object> {
    dets.iter()
        .map(|d| {
            let mut o = d.to_object();
            if o.validate(width, height).is_err() {
                let b = d.bbox_px;
                o.bbox = [
                    b[0].clamp(0.0, width),
                    b[1].clamp(0.0, height),
                    b[2].clamp(0.0, width),
                    b[3].clamp(0.0, height),
                ];
                o.upright_ratio = None;
            }
            o
        })
        .filter(|o| o.validate(width, height).is_ok())
        .collect()
}

/// Estimate the camera of the photo at `path`: [`estimate_photo_with`] after loading it.
pub fn estimate_photo(path: &Path, opts: &CameraOptions) -> Result<PhotoEstimate> {
    let (photo, exif) = io::load_photo(path, opts.input.max_pixels)?;
    estimate_photo_with(path, &photo, exif.as_ref(), opts, None)
}

fn source_of(s: calibrate::Source) -> Source {
    match s {
        calibrate::Source::VanishingPoints => Source::VanishingPoints,
        calibrate::Source::Exif => Source::Exif,
        calibrate::Source::Prior => Source::Prior,
        calibrate::Source::User => Source::User,
    }
}

fn measured(m: &calibrate::Measured) -> Knowledge {
    if m.source == calibrate::Source::User || m.sigma <= 0.0 {
        Knowledge::Fixed {
            value: m.value,
            source: source_of(m.source),
        }
    } else {
        Knowledge::Prior {
            mean: m.value,
            sigma: m.sigma,
            source: source_of(m.source),
        }
    }
}

/// The objects of a photo: from the objects file, or detected (with `detector`, or one loaded now).
pub fn objects_of(
    path: &Path,
    photo: &image::RgbImage,
    opts: &CameraOptions,
    detector: Option<&Detector>,
    wf: f64,
    hf: f64,
) -> Result<Vec<Object>> {
    if let Some(o) = opts.read_objects(wf, hf)? {
        return Ok(o);
    }
    let owned;
    let det = match detector {
        Some(d) => d,
        None => {
            owned = timing::time("detector-load", || make_detector(&opts.input))?;
            &owned
        }
    };
    let dets = timing::time("detect", || det.detect(photo)).map_err(|source| Error::Detect {
        path: path.to_owned(),
        source,
    })?;
    Ok(objects_from_detections(&dets, wf, hf))
}

/// The calibration of a decoded (upright) photo from its lines and EXIF, what the user gave
/// winning — the one [`estimate_photo_with`] makes; for callers that make it early
/// ([`estimate_photo_calibrated`]).
pub fn calibrate_photo(
    path: &Path,
    photo: &image::RgbImage,
    exif: Option<&calibrate::ExifInfo>,
    opts: &CameraOptions,
) -> Result<calibrate::Calibration> {
    let (w, h) = photo.dimensions();
    let known = opts.knowledge(f64::from(w), f64::from(h))?;
    let fixed = |k: Knowledge| match k {
        Knowledge::Fixed { value, .. } => Some(value),
        _ => None,
    };
    let user = calibrate::UserCamera {
        pitch: fixed(known.pitch),
        roll: opts.roll.map(f64::to_radians),
        focal_px: fixed(known.focal_px),
        principal_point: opts.principal_point.map(|(x, y)| DVec2::new(x, y)),
    };
    timing::time("calibrate", || calibrate::calibrate(photo, exif, &user)).map_err(|source| {
        Error::Calibrate {
            path: path.to_owned(),
            source,
        }
    })
}

/// Estimate the camera of a decoded (upright) photo, with an already loaded detector if any
/// (otherwise one is loaded when the options give no objects file).
pub fn estimate_photo_with(
    path: &Path,
    photo: &image::RgbImage,
    exif: Option<&calibrate::ExifInfo>,
    opts: &CameraOptions,
    detector: Option<&Detector>,
) -> Result<PhotoEstimate> {
    let (w, h) = photo.dimensions();
    let (wf, hf) = (f64::from(w), f64::from(h));
    // Bad options fail before any detection.
    opts.knowledge(wf, hf)?;
    // The calibration (the photo's lines) and the objects (detection, or the objects file) are
    // independent: the calibration runs on a second thread meanwhile.
    let (cal, objects) = std::thread::scope(|s| {
        let cal = s.spawn(|| calibrate_photo(path, photo, exif, opts));
        let objects = objects_of(path, photo, opts, detector, wf, hf);
        (cal.join(), objects)
    });
    // The calibration's error first.
    let cal = cal.map_err(|_| Error::Internal("the calibration thread panicked".into()))??;
    estimate_photo_calibrated(path, photo, opts, cal, objects?)
}

/// [`estimate_photo_with`] from the photo's calibration ([`calibrate_photo`]) and its objects
/// ([`objects_of`]).
pub fn estimate_photo_calibrated(
    path: &Path,
    photo: &image::RgbImage,
    opts: &CameraOptions,
    mut cal: calibrate::Calibration,
    objects: Vec<Object>,
) -> Result<PhotoEstimate> {
    let (w, h) = photo.dimensions();
    let (wf, hf) = (f64::from(w), f64::from(h));
    let mut known = opts.knowledge(wf, hf)?;
    if known.horizon_row.is_none() {
        known.pitch = measured(&cal.pitch);
    }
    known.roll = measured(&cal.roll);
    known.focal_px = measured(&cal.focal_px);
    let est = timing::time("estimate", || {
        estimate::estimate(wf, hf, &objects, &known, &opts.estimate_options())
    })
    .map_err(|source| Error::Estimate {
        path: path.to_owned(),
        source,
    })?;
    let lines = estimate::LinesLevel {
        horizon_line_sigma: cal.horizon_line_sigma,
        roll: matches!(
            cal.roll.source,
            calibrate::Source::VanishingPoints | calibrate::Source::User
        )
        .then_some(cal.roll.value),
    };
    let level = estimate::level_horizon(
        &known,
        &lines,
        &est.camera,
        estimate::GROUND_SLOPE_SIGMA_RAD,
    )
    .map_err(|source| Error::Estimate {
        path: path.to_owned(),
        source,
    })?;
    let mut warnings = Vec::new();
    if let Some([a, b]) = cal.exif_other_frame {
        warnings.push(format!(
            "{}: the EXIF focal length describes a {a}×{b} frame, not this {w}×{h} photo \
             (cropped after capture?), so it was not used; pass --focal-35mm MM if you know \
             the crop's",
            path.display()
        ));
    }
    if est.camera.height_source == Source::Prior {
        let why = if objects.is_empty() {
            "no people or cars"
        } else {
            "none of the people or cars is usable"
        };
        warnings.push(format!(
            "{}: no usable person or car as a scale reference ({why}); the camera height \
             {:.2} m (± {:.2}) is the eye-level prior; {NO_REFERENCE_HINT}",
            path.display(),
            est.camera.camera.height_m,
            est.camera.height_sigma_m
        ));
    }
    let mut json = EstimateJson::new(
        ImageInfo {
            path: path.display().to_string(),
            width: w,
            height: h,
        },
        &objects,
        &est,
    );
    json.camera.level = Some(LevelJson::new(&level));
    // The roll is the calibration's, unless the boxes refined it.
    json.camera.sources.roll = Some(if est.camera.roll_refined {
        Source::Objects.name()
    } else {
        source_of(cal.roll.source).name()
    });
    Ok(PhotoEstimate {
        width: w,
        height: h,
        objects,
        estimate: est,
        level,
        json,
        warnings,
        line_segments: std::mem::take(&mut cal.line_segments),
    })
}
