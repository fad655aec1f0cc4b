//! The use cases: estimate a photo's camera ([`photo`]), insert props into a photo ([`insert`]),
//! many photos ([`batch`]), and A/B study pairs ([`study`]). They take plain option structs
//! ([`options`]) and return [`Error`](enum@Error); the command line (`crate::cli`) parses into those
//! structs, prints, and maps errors to exit codes.
//!
//! # Conventions
//! As in [`crate::camera`]: pixels x right, y down, origin top-left; metres; degrees in options.
//! Every error message is one line naming the file or option and the problem. Timings are
//! wall-clock milliseconds.

pub mod batch;
pub mod compose;
pub mod insert;
pub mod light;
pub mod memory;
pub mod options;
pub mod photo;
pub mod study;

use std::path::PathBuf;

use thiserror::Error;

use crate::calibrate::CalibrateError;
use crate::composite::CompositeError;
use crate::detect::DetectError;
use crate::estimate::learned::LearnedError;
use crate::estimate::EstimateError;
use crate::io::IoError;
use crate::render::RenderError;
use crate::scene::SceneError;
use crate::scene_export::SceneExportError;
use crate::study::StudyError;

pub use batch::BatchError;
pub use options::OptionsError;

/// The one hint for a photo without a usable person or car, in the warning (the camera height is
/// the prior's) and in the refusal (nothing to stand a prop beside) alike: the two options that
/// make such a photo work.
pub const NO_REFERENCE_HINT: &str =
    "pass --camera-height M to set the camera height, and --at X,Y \
     to stand a prop at an image point on the ground";

/// The refusal's hint where the camera height is known (measured from cars, or given): only the
/// ground point is missing.
pub const AT_HINT: &str = "pass --at X,Y to stand a prop at an image point on the ground";

/// Errors of the use cases: each stage's error with the file it concerns.
#[derive(Debug, Error)]
pub enum Error {
    /// A bad option value or options file.
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// Reading or writing a file.
    #[error(transparent)]
    Io(#[from] IoError),
    /// The photo's lines could not be measured.
    #[error("{}: calibration failed: {source}", path.display())]
    Calibrate {
        path: PathBuf,
        source: CalibrateError,
    },
    /// A user's detector model does not exist.
    #[error("{}: no such detector model", .0.display())]
    NoDetectorModel(PathBuf),
    /// A user's detector model could not be loaded.
    #[error("{}: {source}", path.display())]
    DetectorModel { path: PathBuf, source: DetectError },
    /// The built-in detector could not be loaded (libtorch or its weights).
    #[error(transparent)]
    Detector(DetectError),
    /// Detection failed on a photo.
    #[error("{}: detection failed: {source}", path.display())]
    Detect { path: PathBuf, source: DetectError },
    /// The metric estimate failed on a photo.
    #[error("{}: {source}", path.display())]
    Estimate {
        path: PathBuf,
        source: EstimateError,
    },
    /// The prop could not be loaded or placed (the loader's message, naming the file).
    #[error("{0}")]
    Prop(String),
    /// Placement beside the people failed.
    #[error(transparent)]
    Scene(SceneError),
    /// Placement at a `--at` point failed.
    #[error("{}: {source}", path.display())]
    PlaceAt { path: PathBuf, source: SceneError },
    /// Nothing to stand a prop beside.
    #[error("{}: no usable person to stand the prop beside{why}; {hint}", path.display())]
    NothingToStandBeside {
        path: PathBuf,
        /// What the camera height came from, where it is known (" (the camera height is
        /// measured from 2 cars)"), else empty.
        why: String,
        /// [`NO_REFERENCE_HINT`] where the height is the prior's, else [`AT_HINT`].
        hint: &'static str,
    },
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// Compositing failed.
    #[error(transparent)]
    Composite(#[from] CompositeError),
    /// The `--layers` folder could not be created.
    #[error("{}: cannot create the layers folder: {source}", path.display())]
    LayersFolder {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The `--export-scene` file could not be made or written.
    #[error(transparent)]
    SceneExport(#[from] SceneExportError),
    /// Batch bookkeeping.
    #[error(transparent)]
    Batch(#[from] BatchError),
    /// A/B study files.
    #[error(transparent)]
    Study(#[from] StudyError),
    /// Training or loading the learned estimator.
    #[error(transparent)]
    Learned(#[from] LearnedError),
    /// A failure of this program (a worker thread panicked, a result could not be serialised).
    #[error("{0}")]
    Internal(String),
}

/// Result alias of the use cases.
pub type Result<T> = std::result::Result<T, Error>;

/// Milliseconds since `t0`.
pub(crate) fn ms(t0: std::time::Instant) -> f64 {
    t0.elapsed().as_secs_f64() * 1e3
}
