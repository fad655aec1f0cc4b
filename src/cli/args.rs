//! The clap definitions of the commands' arguments, and their conversion into the use cases'
//! option structs ([`crate::app::options`]), whose parsers check every value.
//!
//! # Conventions
//! Degrees and metres; see [`crate::camera`] for the signs. Defaults are the option structs'
//! (one place), shown in `--help`.

use std::path::PathBuf;

use clap::Args;

use crate::app::options::{
    parse_method, parse_pair, parse_place, parse_precision, parse_prior, parse_prop_height,
    parse_sun_from_shadow, CameraOptions, InputOptions, InsertOptions, SunFromShadow,
    DEFAULT_THREADS,
};
use crate::estimate::learned::TrainOptions;
use crate::estimate::{HeightPrior, Method};
use crate::io::DEFAULT_MAX_PIXELS;
use crate::objects::ObjectClass;
use crate::prop::PropScale;
use crate::scene::{self, PlaceMode};

use super::CliError;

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
    /// Write an image with the boxes (green usable; not usable: red people, orange cars), the
    /// amodal person boxes (cyan) and the keypoints and skeletons (yellow).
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
    #[arg(long, default_value_t = DEFAULT_THREADS, value_name = "N")]
    pub threads: usize,
    /// The built-in detector's arithmetic: `auto` runs its convolutions in bf16 where the CPU
    /// has native bf16 (AVX512-BF16), about twice as fast; `f32` gives the same boxes on every
    /// machine.
    #[arg(long, default_value = "auto", value_parser = parse_precision)]
    pub precision: crate::detect::Precision,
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
    /// Estimation method: auto (the one that measured best on real photos: map, README), map,
    /// fixed-height, hoiem, learned (ScaleNet SN-L3), learned-l1 (SN-L1).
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
    /// Write a diagnostic image: boxes (green usable, red not or outliers), reprojected tops
    /// (blue), horizon (yellow; the level horizon dotted cyan where apart), 1 m ground grid, a legend.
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
    /// Sun elevation above the ground, degrees (default: measured from the photo's cast
    /// shadows; where none are found, sky light only).
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub sun_elevation: Option<f64>,
    /// Sun azimuth, degrees: 0 behind the camera, 90 on its left, 180 in front, −90 on its right
    /// (default: measured from the photo's cast shadows).
    #[arg(
        long,
        value_name = "DEG",
        allow_negative_numbers = true,
        conflicts_with = "sun_from_shadow"
    )]
    pub sun_azimuth: Option<f64>,
    /// The sun from the foot of any vertical object and the tip of its shadow (pixels); its
    /// height in metres as a fifth value, else that of the person standing there (or give
    /// --sun-elevation).
    #[arg(long, value_name = "FOOT_X,FOOT_Y,TIP_X,TIP_Y[,HEIGHT_M]", value_parser = parse_sun_from_shadow, allow_negative_numbers = true)]
    pub sun_from_shadow: Option<SunFromShadow>,
    /// Shadow edge softness, 0 (hard) … 1 (soft) (default: from the photo's shadows, else 0.5).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub shadow_softness: Option<f32>,
    /// Output image (.png or .jpg); default `PHOTO.svm.png` beside the photo. A .jpg of a JPEG
    /// photo keeps the photo's own blocks wherever no prop or shadow is drawn.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Also write the prop layer (RGBA), the shadow matte and the camera JSON into DIR.
    #[arg(long, value_name = "DIR")]
    pub layers: Option<PathBuf>,
    /// Also write the scene as glTF 2.0 (FILE.gltf): the matched camera with the photo as its
    /// background, the ground as a shadow catcher, the sun and the props; open it in Blender
    /// with `tools/blender_import.py`.
    #[arg(long, value_name = "FILE")]
    pub export_scene: Option<PathBuf>,
    /// Write a diagnostic image: boxes (green usable, red not or outliers), reprojected tops
    /// (blue), horizon (yellow; the level horizon dotted cyan where apart), 1 m ground grid, a
    /// legend; written even when the command refuses.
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

impl InputArgs {
    /// These arguments as options.
    pub fn to_options(&self) -> InputOptions {
        InputOptions {
            detector: self.detector.clone(),
            threads: self.threads,
            precision: self.precision,
            max_pixels: self.max_pixels,
        }
    }
}

impl CameraArgs {
    /// These arguments as options.
    pub fn to_options(&self) -> CameraOptions {
        CameraOptions {
            objects: self.objects.clone(),
            horizon_y: self.horizon_y,
            pitch: self.pitch,
            roll: self.roll,
            vfov: self.vfov,
            focal_px: self.focal_px,
            focal_35mm: self.focal_35mm,
            principal_point: self.principal_point,
            camera_height: self.camera_height,
            method: self.method,
            priors: self.priors.clone(),
            input: self.input.to_options(),
        }
    }
}

impl InsertArgs {
    /// These arguments as options (clap has made sure the photo and the prop are given).
    pub fn to_options(&self) -> Result<InsertOptions, CliError> {
        let photo = self
            .photo
            .clone()
            .ok_or_else(|| CliError::Input("no photo given".into()))?;
        let prop = self
            .prop
            .clone()
            .ok_or_else(|| CliError::Input("no prop given (--prop FILE)".into()))?;
        Ok(InsertOptions {
            photo,
            prop,
            height: self.height,
            yaw: self.yaw,
            place: self.place,
            at: self.at.clone(),
            sun_elevation: self.sun_elevation,
            sun_azimuth: self.sun_azimuth,
            sun_from_shadow: self.sun_from_shadow,
            shadow_softness: self.shadow_softness,
            output: self.output.clone(),
            layers: self.layers.clone(),
            export_scene: self.export_scene.clone(),
            overlay: self.overlay.clone(),
            json: self.json.clone(),
            force: self.force,
            camera: self.camera.to_options(),
        })
    }
}
