//! The command line: argument definitions (clap) and the commands, as a thin layer over the library.
//!
//! # Conventions
//! Degrees and metres on the command line; see [`crate::camera`] for the signs. Exit codes: 0 on
//! success, 2 for bad input (the message names the file and the problem), 1 for internal errors.

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};
use glam::DVec2;
use thiserror::Error;

use crate::calibrate;
use crate::camera;
use crate::detect::{Detection, Detector, DetectorOptions};
use crate::estimate::learned::{self, TrainOptions};
use crate::estimate::{
    self, CameraKnowledge, EstimateError, EstimateOptions, HeightPrior, Knowledge, Method, Source,
};
use crate::io::{self, IoError, DEFAULT_MAX_PIXELS};
use crate::objects::{self, Object, ObjectClass};
use crate::prop::PropScale;
use crate::report::{EstimateJson, ImageInfo};
use crate::scene::{self, PlaceMode};

/// Largest camera height accepted from the command line (metres): a tall building's roof.
const MAX_CAMERA_HEIGHT_M: f64 = 1000.0;
/// Tallest prop accepted (metres): a house.
const MAX_PROP_HEIGHT_M: f32 = 100.0;
/// Most libtorch threads accepted.
const MAX_THREADS: usize = 256;
/// Largest |roll| accepted (degrees).
const MAX_ROLL_DEG: f64 = 90.0;
/// Largest |pitch| accepted (degrees).
const MAX_PITCH_DEG: f64 = 89.0;
/// Range of vertical FOV accepted (degrees).
const VFOV_RANGE_DEG: (f64, f64) = (1.0, 179.0);

/// Errors of a command, split by who must act.
#[derive(Debug, Error)]
pub enum CliError {
    /// Bad input: exit code 2.
    #[error("{0}")]
    Input(String),
    /// Internal failure: exit code 1.
    #[error("{0}")]
    Internal(String),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Internal(_) => 1,
        }
    }
}

impl From<IoError> for CliError {
    fn from(e: IoError) -> Self {
        match e {
            IoError::Write { .. } => CliError::Internal(e.to_string()),
            _ => CliError::Input(e.to_string()),
        }
    }
}

/// svm-insert: measure the world in a single photo and put things into it at their true size.
#[derive(Debug, Parser)]
#[command(
    name = "svm-insert",
    version,
    about,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub insert: InsertArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Estimate the camera (horizon, FOV, metric height) from the people and cars in a photo.
    Estimate(EstimateArgs),
    /// Insert props into many photos (manifest or glob) with one warm renderer; resumable,
    /// shardable (`--shard I/N`), with a `report.jsonl`.
    Batch(crate::batch::BatchArgs),
    /// Join the reports of the shards of a batch.
    MergeReports(crate::batch::MergeReportsArgs),
    /// Render each photo under two settings for a blind A/B user study (pairs, key, study page).
    AbPairs(crate::study::AbPairsArgs),
    /// Score the answers of an A/B study: preferences, Wilson 95 % intervals, binomial p-values.
    AbReport(crate::study::AbReportArgs),
    /// Detect the people (with keypoints) and cars in a photo.
    Detect(DetectArgs),
    /// Train ScaleNet's learned camera-height cascade (`--method learned`) on seeded synthetic
    /// scenes; writes safetensors weights with their provenance in the header.
    TrainScale(TrainScaleArgs),
}

#[derive(Debug, Clone, Args)]
pub struct TrainScaleArgs {
    /// Output weights (safetensors).
    #[arg(
        short = 'o',
        long = "output",
        value_name = "FILE",
        default_value = "assets/models/scalenet.safetensors"
    )]
    pub output: PathBuf,
    /// Training seed (initialisation and scene stream; never one of the benchmark's held-out seeds).
    #[arg(long, default_value_t = TrainOptions::default().seed)]
    pub seed: u64,
    /// Optimisation steps.
    #[arg(long, default_value_t = TrainOptions::default().steps)]
    pub steps: usize,
    /// Scenes per step.
    #[arg(long, default_value_t = TrainOptions::default().batch)]
    pub batch: usize,
    /// Peak learning rate (Adam, cosine decay).
    #[arg(long, default_value_t = TrainOptions::default().lr)]
    pub lr: f64,
    /// libtorch threads.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub threads: usize,
    /// Overwrite an existing output.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Clone, Args)]
pub struct DetectArgs {
    /// The photo (JPEG or PNG).
    pub photo: PathBuf,
    /// Write the `svm-insert/detect@1` JSON to FILE (`-` for standard output).
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write an image with the boxes (green usable, red not) and skeletons.
    #[arg(long, value_name = "FILE")]
    pub overlay: Option<PathBuf>,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub input: InputArgs,
}

/// How photos are read and people detected (shared by every command that reads photos).
#[derive(Debug, Clone, Args)]
pub struct InputArgs {
    /// A TorchScript detector following torchvision's output convention (boxes, labels, scores,
    /// optional keypoints; COCO labels) instead of the built-in NanoDet + MoveNet.
    #[arg(long, value_name = "MODEL.pt")]
    pub detector: Option<PathBuf>,
    /// libtorch threads for detection.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub threads: usize,
    /// Refuse images with more pixels than this (decompression-bomb guard).
    #[arg(long, default_value_t = DEFAULT_MAX_PIXELS, value_name = "N")]
    pub max_pixels: u64,
}

/// What is known of the camera, and how to estimate the rest.
#[derive(Debug, Clone, Args)]
pub struct CameraArgs {
    /// Objects file (JSON list `[{"class","bbox":[x1,y1,x2,y2]}]` or COCO annotations).
    #[arg(long, value_name = "FILE")]
    pub objects: Option<PathBuf>,
    /// Horizon row (pixels, y down) at the image's centre column.
    #[arg(
        long,
        value_name = "PX",
        conflicts_with = "pitch",
        allow_negative_numbers = true
    )]
    pub horizon_y: Option<f64>,
    /// Camera pitch in degrees, positive looking down.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub pitch: Option<f64>,
    /// Camera roll in degrees, positive when the horizon's right end is higher.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub roll: Option<f64>,
    /// Vertical field of view in degrees.
    #[arg(long, value_name = "DEG", conflicts_with_all = ["focal_px", "focal_35mm"], allow_negative_numbers = true)]
    pub vfov: Option<f64>,
    /// Focal length in pixels.
    #[arg(
        long,
        value_name = "F",
        conflicts_with = "focal_35mm",
        allow_negative_numbers = true
    )]
    pub focal_px: Option<f64>,
    /// Focal length in 35 mm-equivalent millimetres (diagonal definition).
    #[arg(long = "focal-35mm", value_name = "MM", allow_negative_numbers = true)]
    pub focal_35mm: Option<f64>,
    /// Principal point in pixels (default: the image centre).
    #[arg(long, value_name = "X,Y", value_parser = parse_pair)]
    pub principal_point: Option<(f64, f64)>,
    /// Camera height above the ground in metres (skips the metric estimate).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub camera_height: Option<f64>,
    /// Estimation method: auto (map when the horizon is given, learned otherwise: where each
    /// measured best, README), map, fixed-height, hoiem, learned (ScaleNet SN-L3), learned-l1 (SN-L1).
    #[arg(long, default_value = "auto", value_parser = parse_method)]
    pub method: Method,
    /// Height prior of a class, `CLASS=MEAN,SIGMA` in metres (repeatable), e.g. person=1.70,0.09.
    #[arg(long = "prior", value_name = "CLASS=MEAN,SIGMA", value_parser = parse_prior)]
    pub priors: Vec<(ObjectClass, HeightPrior)>,
    #[command(flatten)]
    pub input: InputArgs,
}

#[derive(Debug, Clone, Args)]
pub struct EstimateArgs {
    /// The photo (JPEG or PNG).
    pub photo: PathBuf,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Write the `svm-insert/estimate@1` JSON to FILE (`-` for standard output).
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write a diagnostic image: boxes (green), reprojected tops (blue), horizon, 1 m ground grid.
    #[arg(long, value_name = "FILE")]
    pub overlay: Option<PathBuf>,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
}

/// The main job: insert props next to the people in a photo.
#[derive(Debug, Clone, Args)]
pub struct InsertArgs {
    /// The photo (JPEG or PNG).
    #[arg(required = true)]
    pub photo: Option<PathBuf>,
    /// The prop to insert: glTF 2.0 (.glb, .gltf) or OBJ (+ MTL).
    #[arg(long, required = true, value_name = "FILE")]
    pub prop: Option<PathBuf>,
    /// Height of the prop in metres (scaled uniformly), or `native` to keep the asset's size.
    #[arg(long, default_value = "native", value_parser = parse_prop_height, allow_negative_numbers = true)]
    pub height: PropScale,
    /// Turn of the prop away from facing the camera, degrees counter-clockwise seen from above
    /// (default: a three-quarter view).
    #[arg(long, value_name = "DEG", default_value_t = scene::DEFAULT_THREE_QUARTER_DEG, allow_negative_numbers = true)]
    pub yaw: f64,
    /// Which people get a prop beside them: all, largest, or the N largest.
    #[arg(long, default_value = "all", value_parser = parse_place)]
    pub place: PlaceMode,
    /// Stand a prop at this image point on the ground instead (repeatable).
    #[arg(long = "at", value_name = "X,Y", value_parser = parse_pair)]
    pub at: Vec<(f64, f64)>,
    /// Sun elevation above the ground, degrees.
    #[arg(
        long,
        default_value_t = 45.0,
        value_name = "DEG",
        allow_negative_numbers = true
    )]
    pub sun_elevation: f64,
    /// Sun azimuth, degrees: 0 behind the camera, 90 on its left, 180 in front, −90 on its right.
    #[arg(
        long,
        default_value_t = 45.0,
        value_name = "DEG",
        allow_negative_numbers = true
    )]
    pub sun_azimuth: f64,
    /// Shadow edge softness, 0 (hard) … 1 (soft).
    #[arg(
        long,
        default_value_t = 0.5,
        value_name = "S",
        allow_negative_numbers = true
    )]
    pub shadow_softness: f32,
    /// Output image (.png or .jpg); default `PHOTO.svm.png` beside the photo.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Also write the prop layer (RGBA), the shadow matte and the camera JSON into DIR.
    #[arg(long, value_name = "DIR")]
    pub layers: Option<PathBuf>,
    /// Write a diagnostic image: boxes (green), reprojected tops (blue), horizon, 1 m ground grid.
    #[arg(long, value_name = "FILE")]
    pub overlay: Option<PathBuf>,
    /// Write the `svm-insert/estimate@1` JSON of the camera to FILE (`-` for standard output).
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub camera: CameraArgs,
}

fn parse_prop_height(s: &str) -> Result<PropScale, String> {
    if s.eq_ignore_ascii_case("native") {
        return Ok(PropScale::Native);
    }
    let h: f32 = s
        .parse()
        .map_err(|_| format!("expected a height in metres or `native`, got {s:?}"))?;
    if !(h.is_finite() && h > 0.0 && h <= MAX_PROP_HEIGHT_M) {
        return Err(format!(
            "--height {s}: must be in (0, {MAX_PROP_HEIGHT_M}] metres"
        ));
    }
    Ok(PropScale::Height(h))
}

fn parse_place(s: &str) -> Result<PlaceMode, String> {
    s.parse()
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y, got {s:?}"))?;
    let a: f64 = a.trim().parse().map_err(|_| format!("bad number {a:?}"))?;
    let b: f64 = b.trim().parse().map_err(|_| format!("bad number {b:?}"))?;
    if !(a.is_finite() && b.is_finite()) {
        return Err("values must be finite".into());
    }
    Ok((a, b))
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
}

fn parse_prior(s: &str) -> Result<(ObjectClass, HeightPrior), String> {
    let (class, rest) = s
        .split_once('=')
        .ok_or_else(|| format!("expected CLASS=MEAN,SIGMA, got {s:?}"))?;
    let class: ObjectClass = class.parse()?;
    let (mean, sigma) = parse_pair(rest)?;
    if !(mean > 0.0 && mean < 100.0 && sigma > 0.0 && sigma < mean) {
        return Err(format!(
            "prior {mean},{sigma}: need 0 < sigma < mean < 100 m"
        ));
    }
    Ok((class, HeightPrior { mean, sigma }))
}

fn check_range(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64, CliError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(CliError::Input(format!(
            "{name} {v} is outside the physical range [{lo}, {hi}]"
        )))
    }
}

impl CameraArgs {
    /// What the user fixed, as estimator knowledge, for a `width × height` image.
    pub fn knowledge(&self, width: f64, height: f64) -> Result<CameraKnowledge, CliError> {
        let user = |value: f64| Knowledge::Fixed {
            value,
            source: Source::User,
        };
        let pp = match self.principal_point {
            Some((x, y)) => {
                check_range("principal point x", x, 0.0, width)?;
                check_range("principal point y", y, 0.0, height)?;
                DVec2::new(x, y)
            }
            None => DVec2::new(0.5 * width, 0.5 * height),
        };
        let roll = match self.roll {
            Some(r) => check_range("--roll", r, -MAX_ROLL_DEG, MAX_ROLL_DEG)?.to_radians(),
            None => 0.0,
        };
        let focal = if let Some(v) = self.vfov {
            let v = check_range("--vfov", v, VFOV_RANGE_DEG.0, VFOV_RANGE_DEG.1)?;
            Some(
                camera::focal_from_vfov(v.to_radians(), height)
                    .map_err(|e| CliError::Input(e.to_string()))?,
            )
        } else if let Some(f) = self.focal_px {
            Some(check_range("--focal-px", f, 1.0, 1e6)?)
        } else if let Some(mm) = self.focal_35mm {
            let mm = check_range("--focal-35mm", mm, 1.0, 5000.0)?;
            Some(
                camera::focal_px_from_35mm(mm, width, height)
                    .map_err(|e| CliError::Input(e.to_string()))?,
            )
        } else {
            None
        };
        let pitch = match self.pitch {
            Some(p) => user(check_range("--pitch", p, -MAX_PITCH_DEG, MAX_PITCH_DEG)?.to_radians()),
            None => Knowledge::Unknown,
        };
        let horizon_row = match self.horizon_y {
            Some(y) => {
                if !y.is_finite() || y.abs() > 100.0 * height.max(width) {
                    return Err(CliError::Input(format!(
                        "--horizon-y {y} is not a plausible row"
                    )));
                }
                // The horizon point on the centre column, in the roll-rectified frame.
                let rect =
                    camera::Camera::with_principal_point(width, height, 1.0, pp, 0.0, roll, 1.0)
                        .map_err(|e| CliError::Input(e.to_string()))?;
                Some((rect.rectify(DVec2::new(pp.x, y)).y, Source::User))
            }
            None => None,
        };
        let height_m = match self.camera_height {
            Some(h) => user(check_range(
                "--camera-height",
                h,
                0.01,
                MAX_CAMERA_HEIGHT_M,
            )?),
            None => Knowledge::Unknown,
        };
        Ok(CameraKnowledge {
            pitch,
            roll: user(roll),
            focal_px: focal.map(user).unwrap_or(Knowledge::Unknown),
            height_m,
            principal_point: Some(pp),
            horizon_row,
        })
    }

    /// Estimator options from the method and priors.
    pub fn options(&self) -> EstimateOptions {
        let mut opts = EstimateOptions {
            method: self.method,
            ..Default::default()
        };
        for &(class, prior) in &self.priors {
            match class {
                ObjectClass::Person => opts.priors.person = prior,
                ObjectClass::Car => opts.priors.car = prior,
            }
        }
        opts
    }

    /// Read the objects file, if one was given, for a `width × height` photo.
    pub fn read_objects(&self, width: f64, height: f64) -> Result<Option<Vec<Object>>, CliError> {
        match &self.objects {
            Some(path) => {
                let text = io::read_text(path)?;
                objects::parse_objects(&text, width, height)
                    .map(Some)
                    .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
            }
            None => Ok(None),
        }
    }

    /// The detector these options ask for.
    pub fn detector(&self) -> Result<Detector, CliError> {
        make_detector(self.input.detector.as_deref(), self.input.threads)
    }
}

/// Load the built-in detector, or a user's TorchScript model.
pub fn make_detector(model: Option<&Path>, threads: usize) -> Result<Detector, CliError> {
    if let Some(p) = model {
        if !p.is_file() {
            return Err(CliError::Input(format!(
                "{}: no such detector model",
                p.display()
            )));
        }
    }
    if threads == 0 || threads > MAX_THREADS {
        return Err(CliError::Input(format!(
            "--threads {threads}: must be in 1..={MAX_THREADS}"
        )));
    }
    Detector::new(&DetectorOptions {
        threads,
        custom_model: model.map(Path::to_path_buf),
        ..DetectorOptions::default()
    })
    .map_err(|e| match model {
        Some(p) => CliError::Input(format!("{}: {e}", p.display())),
        None => CliError::Internal(e.to_string()),
    })
}

/// The result of estimating one photo.
pub struct PhotoEstimate {
    pub width: u32,
    pub height: u32,
    pub objects: Vec<Object>,
    pub estimate: estimate::Estimate,
    pub json: EstimateJson,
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

/// Estimate the camera of a photo from the command-line knowledge: calibration from its lines and
/// EXIF, people and cars from `--objects` or the detector, then the metric estimate.
pub fn estimate_photo(path: &Path, args: &CameraArgs) -> Result<PhotoEstimate, CliError> {
    let (photo, exif) = io::load_photo(path, args.input.max_pixels)?;
    estimate_photo_with(path, &photo, exif.as_ref(), args, None)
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

/// [`estimate_photo`] on a decoded (upright) photo, with an already loaded detector if any.
pub fn estimate_photo_with(
    path: &Path,
    photo: &image::RgbImage,
    exif: Option<&calibrate::ExifInfo>,
    args: &CameraArgs,
    detector: Option<&Detector>,
) -> Result<PhotoEstimate, CliError> {
    let (w, h) = photo.dimensions();
    let (wf, hf) = (f64::from(w), f64::from(h));
    let mut known = args.knowledge(wf, hf)?;
    let fixed = |k: Knowledge| match k {
        Knowledge::Fixed { value, .. } => Some(value),
        _ => None,
    };
    // Calibrate from the pixels and EXIF; what the user gave wins.
    let user = calibrate::UserCamera {
        pitch: fixed(known.pitch),
        roll: args.roll.map(f64::to_radians),
        focal_px: fixed(known.focal_px),
        principal_point: args.principal_point.map(|(x, y)| DVec2::new(x, y)),
    };
    let cal = calibrate::calibrate(&image::DynamicImage::ImageRgb8(photo.clone()), exif, &user)
        .map_err(|e| CliError::Input(format!("{}: calibration failed: {e}", path.display())))?;
    if known.horizon_row.is_none() {
        known.pitch = measured(&cal.pitch);
    }
    known.roll = measured(&cal.roll);
    known.focal_px = measured(&cal.focal_px);
    let objects = match args.read_objects(wf, hf)? {
        Some(o) => o,
        None => {
            let owned;
            let det = match detector {
                Some(d) => d,
                None => {
                    owned = args.detector()?;
                    &owned
                }
            };
            let dets = det.detect(photo).map_err(|e| {
                CliError::Internal(format!("{}: detection failed: {e}", path.display()))
            })?;
            objects_from_detections(&dets, wf, hf)
        }
    };
    let opts = args.options();
    let est = estimate::estimate(wf, hf, &objects, &known, &opts).map_err(|e| match e {
        // The learned model's weights or libtorch failing is not the photo's fault.
        EstimateError::Learned(_) => CliError::Internal(format!("{}: {e}", path.display())),
        _ => CliError::Input(format!("{}: {e}", path.display())),
    })?;
    let json = EstimateJson::new(
        ImageInfo {
            path: path.display().to_string(),
            width: w,
            height: h,
        },
        &objects,
        &est,
    );
    Ok(PhotoEstimate {
        width: w,
        height: h,
        objects,
        estimate: est,
        json,
    })
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Some(Command::Estimate(a)) => run_estimate(&a),
        Some(Command::Detect(a)) => run_detect(&a),
        Some(Command::TrainScale(a)) => run_train_scale(&a),
        Some(Command::Batch(a)) => crate::batch::run(&a),
        Some(Command::MergeReports(a)) => crate::batch::run_merge(&a),
        Some(Command::AbPairs(a)) => crate::study::run_pairs(&a),
        Some(Command::AbReport(a)) => crate::study::run_report(&a),
        None => crate::insert::run(&cli.insert),
    }
}

/// Minimum keypoint score drawn in the detect overlay.
const OVERLAY_KEYPOINT_SCORE: f64 = 0.3;

fn run_detect(a: &DetectArgs) -> Result<(), CliError> {
    for out in [&a.json, &a.overlay].into_iter().flatten() {
        if out != Path::new("-") {
            io::check_output(out, &a.photo, a.force)?;
        }
    }
    let (img, _) = io::load_photo(&a.photo, a.input.max_pixels)?;
    let det = make_detector(a.input.detector.as_deref(), a.input.threads)?;
    let dets = det
        .detect(&img)
        .map_err(|e| CliError::Internal(format!("{}: detection failed: {e}", a.photo.display())))?;
    let doc = crate::detect::detect_document(
        &a.photo.display().to_string(),
        img.width(),
        img.height(),
        &dets,
    );
    let text = serde_json::to_string_pretty(&doc).map_err(|e| CliError::Internal(e.to_string()))?;
    if let Some(path) = &a.overlay {
        save_image(
            path,
            &crate::detect::overlay::draw(&img, &dets, OVERLAY_KEYPOINT_SCORE),
        )?;
    }
    match a.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{text}"),
        Some(p) => io::write_atomic(p, format!("{text}\n").as_bytes())?,
        None => {}
    }
    if a.json.as_deref() != Some(Path::new("-")) {
        println!(
            "{} ({}×{}): {} objects",
            a.photo.display(),
            img.width(),
            img.height(),
            dets.len()
        );
        for (i, d) in dets.iter().enumerate() {
            println!(
                "  #{i:<2} {:<6} [{:.0}, {:.0}, {:.0}, {:.0}] score {:.2}  {}",
                format!("{:?}", d.class).to_lowercase(),
                d.bbox_px[0],
                d.bbox_px[1],
                d.bbox_px[2],
                d.bbox_px[3],
                d.score,
                if d.usable {
                    "usable".to_string()
                } else {
                    format!("not usable: {}", d.reason)
                }
            );
        }
    }
    Ok(())
}

fn run_train_scale(a: &TrainScaleArgs) -> Result<(), CliError> {
    if a.output.exists() && !a.force {
        return Err(CliError::Input(format!(
            "{}: exists (pass --force to overwrite)",
            a.output.display()
        )));
    }
    if a.threads == 0 || a.threads > MAX_THREADS {
        return Err(CliError::Input(format!(
            "--threads {}: must be in 1..={MAX_THREADS}",
            a.threads
        )));
    }
    tch::set_num_threads(i32::try_from(a.threads).unwrap_or(1));
    let opts = TrainOptions {
        seed: a.seed,
        steps: a.steps,
        batch: a.batch,
        lr: a.lr,
        ..TrainOptions::default()
    };
    let (net, report) =
        learned::train(&opts, |line| eprintln!("train-scale: {line}")).map_err(|e| match e {
            learned::LearnedError::Options(_) => CliError::Input(e.to_string()),
            _ => CliError::Internal(e.to_string()),
        })?;
    let command = format!(
        "svm-insert train-scale --seed {} --steps {} --batch {} --lr {} --threads {}",
        a.seed, a.steps, a.batch, a.lr, a.threads
    );
    let bytes = net
        .to_bytes(&learned::provenance(&opts, &report, &command))
        .map_err(|e| CliError::Internal(e.to_string()))?;
    io::write_atomic(&a.output, &bytes)?;
    println!(
        "{}: {} parameters, {} steps in {:.0} s, loss {:.3} → {:.3}",
        a.output.display(),
        report.parameters,
        report.steps,
        report.seconds,
        report.first_loss,
        report.last_loss
    );
    for (j, l) in report.validation.iter().enumerate() {
        println!(
            "  layer {j}: L_vt {:.4}, prior NLL {:.3}, |ln h_cam − ln h| {:.4} (validation, training seed space)",
            l.l_vt, l.prior, l.ln_cam_err
        );
    }
    println!("  command: {command}");
    Ok(())
}

fn run_estimate(a: &EstimateArgs) -> Result<(), CliError> {
    for out in [&a.json, &a.overlay].into_iter().flatten() {
        if out != Path::new("-") {
            io::check_output(out, &a.photo, a.force)?;
        }
    }
    let r = estimate_photo(&a.photo, &a.camera)?;
    if let Some(path) = &a.overlay {
        let (photo, _) = io::load_photo(&a.photo, a.camera.input.max_pixels)?;
        let img = crate::overlay::draw(&photo, &r.estimate, &r.objects);
        save_image(path, &img)?;
    }
    let text = r.json.to_json();
    match a.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{text}"),
        Some(p) => {
            io::write_atomic(p, format!("{text}\n").as_bytes())?;
            print!("{}", r.json.summary());
        }
        None => print!("{}", r.json.summary()),
    }
    Ok(())
}

/// Encode an image by the output's extension (PNG or JPEG) and write it atomically.
pub fn save_image(path: &Path, img: &image::RgbImage) -> Result<(), CliError> {
    let format = match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => image::ImageFormat::Png,
        Some("jpg") | Some("jpeg") => image::ImageFormat::Jpeg,
        _ => {
            return Err(CliError::Input(format!(
                "{}: unknown output format (use .png, .jpg or .jpeg)",
                path.display()
            )))
        }
    };
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), format)
        .map_err(|e| CliError::Internal(format!("{}: cannot encode: {e}", path.display())))?;
    io::write_atomic(path, &bytes)?;
    Ok(())
}
