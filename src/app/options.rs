//! Plain option structs of the use cases, and the value parsers shared by the command line and the
//! batch/study settings, so a value is checked the same way wherever it comes from.
//!
//! # Conventions
//! Degrees and metres, as on the command line; the signs are [`crate::camera`]'s. An option the
//! user did not give is `None` (or the documented default), never a guessed value. Every check
//! returns a one-line message naming the option (`--vfov 200 is outside the physical range …`).

use std::path::{Path, PathBuf};

use glam::DVec2;
use thiserror::Error;

use crate::camera;
use crate::estimate::{CameraKnowledge, EstimateOptions, HeightPrior, Knowledge, Method, Source};
use crate::io::{self, DEFAULT_MAX_PIXELS};
use crate::objects::{self, Object, ObjectClass};
use crate::prop::PropScale;
use crate::scene::{self, PlaceMode};

/// Largest camera height accepted (metres): a tall building's roof.
const MAX_CAMERA_HEIGHT_M: f64 = 1000.0;
/// Tallest prop accepted (metres): a house.
pub const MAX_PROP_HEIGHT_M: f32 = 100.0;
/// Most libtorch threads accepted.
pub const MAX_THREADS: usize = 256;
/// Largest |roll| accepted (degrees).
const MAX_ROLL_DEG: f64 = 90.0;
/// Largest |pitch| accepted (degrees).
const MAX_PITCH_DEG: f64 = 89.0;
/// Range of vertical FOV accepted (degrees).
const VFOV_RANGE_DEG: (f64, f64) = (1.0, 179.0);
/// Range of focal lengths in pixels accepted.
const FOCAL_PX_RANGE: (f64, f64) = (1.0, 1e6);
/// Range of 35 mm-equivalent focal lengths accepted (mm).
const FOCAL_35MM_RANGE: (f64, f64) = (1.0, 5000.0);
/// Sun elevation (degrees) where the user gives only the azimuth (`--sun-azimuth`,
/// `--sun-from-shadow` without a height): a mid-morning sun.
pub const DEFAULT_SUN_ELEVATION_DEG: f64 = 45.0;
/// Sun azimuth (degrees) where the user gives only the elevation: behind the camera, from its
/// upper left.
pub const DEFAULT_SUN_AZIMUTH_DEG: f64 = 45.0;
/// Shadow softness (0 hard … 1 soft) where neither the user nor the photo's shadows set it.
pub const DEFAULT_SHADOW_SOFTNESS: f32 = 0.5;
/// Default libtorch threads for detection: 2, the cores of the machines the project is measured on.
/// With OpenMP's passive wait ([`crate::torch::prefer_passive_openmp`]) two threads are no slower
/// than one when the cores are busy, and faster when they are free: whole command with detection,
/// five alternating pairs at load average 1.4–2.0, median 1.95 → 1.90 s at 12 MP (faster in 5 of
/// 5) and 1.52 → 1.43 s at 1080p (3 of 5); docs/speed.md, issue 18.
pub const DEFAULT_THREADS: usize = 2;

/// A bad option value.
#[derive(Debug, Error)]
pub enum OptionsError {
    /// The value is malformed or outside its range; the message names the option.
    #[error("{0}")]
    Invalid(String),
    /// A file named by an option is missing or unreadable.
    #[error(transparent)]
    Io(#[from] io::IoError),
    /// The objects file does not parse or does not fit the photo.
    #[error("{path}: {why}")]
    Objects { path: PathBuf, why: String },
}

fn invalid(msg: String) -> OptionsError {
    OptionsError::Invalid(msg)
}

/// `--height`: metres in (0, [`MAX_PROP_HEIGHT_M`]], or `native`.
pub fn parse_prop_height(s: &str) -> Result<PropScale, String> {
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

/// `--place`: all, largest or a positive count.
pub fn parse_place(s: &str) -> Result<PlaceMode, String> {
    s.parse()
}

/// `X,Y` (two finite numbers).
pub fn parse_pair(s: &str) -> Result<(f64, f64), String> {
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

/// `--method`.
pub fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
}

/// `--precision auto|f32|bf16`.
pub fn parse_precision(s: &str) -> Result<crate::detect::Precision, String> {
    use crate::detect::Precision;
    match s {
        "auto" => Ok(Precision::Auto),
        "f32" => Ok(Precision::F32),
        "bf16" => Ok(Precision::Bf16),
        _ => Err(format!("expected auto, f32 or bf16, got {s:?}")),
    }
}

/// `--prior CLASS=MEAN,SIGMA` (metres, 0 < sigma < mean < 100).
pub fn parse_prior(s: &str) -> Result<(ObjectClass, HeightPrior), String> {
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

/// A plain number of option `name`.
pub fn parse_number<T: std::str::FromStr>(name: &str, s: &str) -> Result<T, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("--{name} {s:?}: expected a number"))
}

fn check_range(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64, OptionsError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(invalid(format!(
            "{name} {v} is outside the physical range [{lo}, {hi}]"
        )))
    }
}

/// Check a libtorch thread count.
pub fn check_threads(threads: usize) -> Result<usize, OptionsError> {
    if threads == 0 || threads > MAX_THREADS {
        return Err(invalid(format!(
            "--threads {threads}: must be in 1..={MAX_THREADS}"
        )));
    }
    Ok(threads)
}

/// How photos are read and people detected.
#[derive(Debug, Clone, PartialEq)]
pub struct InputOptions {
    /// A TorchScript detector with torchvision's output convention instead of the built-in one.
    pub detector: Option<PathBuf>,
    /// libtorch threads for detection.
    pub threads: usize,
    /// The built-in detector's arithmetic.
    pub precision: crate::detect::Precision,
    /// Refuse images with more pixels than this.
    pub max_pixels: u64,
}

impl Default for InputOptions {
    fn default() -> Self {
        Self {
            detector: None,
            threads: DEFAULT_THREADS,
            precision: crate::detect::Precision::Auto,
            max_pixels: DEFAULT_MAX_PIXELS,
        }
    }
}

/// The estimation method when none is asked for (README: where each method measured best).
pub const DEFAULT_METHOD: Method = Method::Auto;

/// What is known of the camera, and how to estimate the rest.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraOptions {
    /// Objects file (people and cars given instead of detected).
    pub objects: Option<PathBuf>,
    /// Horizon row (pixels, y down) at the image's centre column.
    pub horizon_y: Option<f64>,
    /// Pitch, degrees, positive looking down.
    pub pitch: Option<f64>,
    /// Roll, degrees, positive when the horizon's right end is higher.
    pub roll: Option<f64>,
    /// Vertical field of view, degrees.
    pub vfov: Option<f64>,
    /// Focal length, pixels.
    pub focal_px: Option<f64>,
    /// Focal length, 35 mm-equivalent millimetres (diagonal definition).
    pub focal_35mm: Option<f64>,
    /// Principal point, pixels (default: the image centre).
    pub principal_point: Option<(f64, f64)>,
    /// Camera height above the ground, metres.
    pub camera_height: Option<f64>,
    /// Estimation method.
    pub method: Method,
    /// Height priors per class.
    pub priors: Vec<(ObjectClass, HeightPrior)>,
    pub input: InputOptions,
}

impl Default for CameraOptions {
    fn default() -> Self {
        Self {
            objects: None,
            horizon_y: None,
            pitch: None,
            roll: None,
            vfov: None,
            focal_px: None,
            focal_35mm: None,
            principal_point: None,
            camera_height: None,
            method: DEFAULT_METHOD,
            priors: Vec::new(),
            input: InputOptions::default(),
        }
    }
}

impl CameraOptions {
    /// Options that exclude each other (the command line's parser refuses them too).
    pub fn check_conflicts(&self) -> Result<(), OptionsError> {
        let pairs = [
            (
                "horizon-y",
                self.horizon_y.is_some(),
                "pitch",
                self.pitch.is_some(),
            ),
            (
                "vfov",
                self.vfov.is_some(),
                "focal-px",
                self.focal_px.is_some(),
            ),
            (
                "vfov",
                self.vfov.is_some(),
                "focal-35mm",
                self.focal_35mm.is_some(),
            ),
            (
                "focal-px",
                self.focal_px.is_some(),
                "focal-35mm",
                self.focal_35mm.is_some(),
            ),
        ];
        for (a, has_a, b, has_b) in pairs {
            if has_a && has_b {
                return Err(invalid(format!("--{a} cannot be used with --{b}")));
            }
        }
        Ok(())
    }

    /// What the user fixed, as estimator knowledge, for a `width × height` image.
    pub fn knowledge(&self, width: f64, height: f64) -> Result<CameraKnowledge, OptionsError> {
        self.check_conflicts()?;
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
        let camera_error = |e: camera::CameraError| invalid(e.to_string());
        let focal = if let Some(v) = self.vfov {
            let v = check_range("--vfov", v, VFOV_RANGE_DEG.0, VFOV_RANGE_DEG.1)?;
            Some(camera::focal_from_vfov(v.to_radians(), height).map_err(camera_error)?)
        } else if let Some(f) = self.focal_px {
            Some(check_range(
                "--focal-px",
                f,
                FOCAL_PX_RANGE.0,
                FOCAL_PX_RANGE.1,
            )?)
        } else if let Some(mm) = self.focal_35mm {
            let mm = check_range("--focal-35mm", mm, FOCAL_35MM_RANGE.0, FOCAL_35MM_RANGE.1)?;
            Some(camera::focal_px_from_35mm(mm, width, height).map_err(camera_error)?)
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
                    return Err(invalid(format!("--horizon-y {y} is not a plausible row")));
                }
                // The horizon point on the centre column, in the roll-rectified frame.
                let rect =
                    camera::Camera::with_principal_point(width, height, 1.0, pp, 0.0, roll, 1.0)
                        .map_err(camera_error)?;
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
    pub fn estimate_options(&self) -> EstimateOptions {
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
    pub fn read_objects(
        &self,
        width: f64,
        height: f64,
    ) -> Result<Option<Vec<Object>>, OptionsError> {
        match &self.objects {
            Some(path) => {
                let text = io::read_text(path)?;
                objects::parse_objects(&text, width, height)
                    .map(Some)
                    .map_err(|e| OptionsError::Objects {
                        path: path.clone(),
                        why: e.to_string(),
                    })
            }
            None => Ok(None),
        }
    }
}

/// `--sun-from-shadow FOOT_X,FOOT_Y,TIP_X,TIP_Y[,HEIGHT_M]`: the foot of a vertical object and the
/// tip of its shadow (image pixels), and the object's height (metres; without it, the height of
/// the person standing at the foot, or `--sun-elevation`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SunFromShadow {
    pub foot: (f64, f64),
    pub tip: (f64, f64),
    pub height_m: Option<f64>,
}

/// Parse `FOOT_X,FOOT_Y,TIP_X,TIP_Y[,HEIGHT_M]`.
pub fn parse_sun_from_shadow(s: &str) -> Result<SunFromShadow, String> {
    let bad = || {
        format!(
            "--sun-from-shadow {s:?}: expected FOOT_X,FOOT_Y,TIP_X,TIP_Y (pixels) and optionally \
             ,HEIGHT_M (the object's height in metres)"
        )
    };
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    if !(v.len() == 4 || v.len() == 5) || v.iter().any(|x| !x.is_finite()) {
        return Err(bad());
    }
    let height_m = v.get(4).copied();
    if height_m.is_some_and(|h| !(h > 0.0 && h <= 1000.0)) {
        return Err(format!(
            "--sun-from-shadow {s:?}: the height must be in (0, 1000] metres"
        ));
    }
    Ok(SunFromShadow {
        foot: (v[0], v[1]),
        tip: (v[2], v[3]),
        height_m,
    })
}

/// The main job: props into one photo.
#[derive(Debug, Clone, PartialEq)]
pub struct InsertOptions {
    /// The photo (JPEG or PNG).
    pub photo: PathBuf,
    /// The prop (glTF 2.0 or OBJ).
    pub prop: PathBuf,
    /// The prop's size.
    pub height: PropScale,
    /// Turn away from facing the camera, degrees counter-clockwise seen from above.
    pub yaw: f64,
    /// Which people get a prop.
    pub place: PlaceMode,
    /// Image points on the ground to stand props at instead.
    pub at: Vec<(f64, f64)>,
    /// Sun elevation, degrees above the ground (default: from the photo's cast shadows).
    pub sun_elevation: Option<f64>,
    /// Sun azimuth, degrees: 0 behind the camera, 90 on its left (default: from the photo).
    pub sun_azimuth: Option<f64>,
    /// The sun from one vertical object's foot and its shadow's tip (`--sun-from-shadow`).
    pub sun_from_shadow: Option<SunFromShadow>,
    /// Shadow edge softness, 0 … 1 (default: from the photo's shadows).
    pub shadow_softness: Option<f32>,
    /// Output image (default `PHOTO.svm.png` beside the photo).
    pub output: Option<PathBuf>,
    /// Folder for the prop layer, shadow matte and camera JSON.
    pub layers: Option<PathBuf>,
    /// glTF scene (camera, ground, sun, props) for a 3D package.
    pub export_scene: Option<PathBuf>,
    /// Diagnostic image.
    pub overlay: Option<PathBuf>,
    /// Camera JSON (`-` for standard output).
    pub json: Option<PathBuf>,
    /// Overwrite existing outputs.
    pub force: bool,
    pub camera: CameraOptions,
}

impl InsertOptions {
    /// The defaults of the main command for `photo` and `prop`.
    pub fn new(photo: &Path, prop: &Path) -> Self {
        Self {
            photo: photo.to_owned(),
            prop: prop.to_owned(),
            height: PropScale::Native,
            yaw: scene::DEFAULT_THREE_QUARTER_DEG,
            place: PlaceMode::All,
            at: Vec::new(),
            sun_elevation: None,
            sun_azimuth: None,
            sun_from_shadow: None,
            shadow_softness: None,
            output: None,
            layers: None,
            export_scene: None,
            overlay: None,
            json: None,
            force: false,
            camera: CameraOptions::default(),
        }
    }

    /// Set one option by its long name (as in manifests: `sun-elevation`, values as on the
    /// command line). `at` and `prior` add a value; the others replace it.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        let v = value.trim();
        let num = |s: &str| parse_number::<f64>(key, s);
        let c = &mut self.camera;
        match key {
            "prop" => self.prop = PathBuf::from(v),
            "height" => self.height = parse_prop_height(v)?,
            "yaw" => self.yaw = num(v)?,
            "place" => self.place = parse_place(v)?,
            "at" => self.at.push(parse_pair(v)?),
            "sun-elevation" => self.sun_elevation = Some(num(v)?),
            "sun-azimuth" => self.sun_azimuth = Some(num(v)?),
            "sun-from-shadow" => self.sun_from_shadow = Some(parse_sun_from_shadow(v)?),
            "shadow-softness" => self.shadow_softness = Some(parse_number(key, v)?),
            "layers" => self.layers = Some(PathBuf::from(v)),
            "export-scene" => self.export_scene = Some(PathBuf::from(v)),
            "objects" => c.objects = Some(PathBuf::from(v)),
            "horizon-y" => c.horizon_y = Some(num(v)?),
            "pitch" => c.pitch = Some(num(v)?),
            "roll" => c.roll = Some(num(v)?),
            "vfov" => c.vfov = Some(num(v)?),
            "focal-px" => c.focal_px = Some(num(v)?),
            "focal-35mm" => c.focal_35mm = Some(num(v)?),
            "principal-point" => c.principal_point = Some(parse_pair(v)?),
            "camera-height" => c.camera_height = Some(num(v)?),
            "method" => c.method = parse_method(v)?,
            "prior" => c.priors.push(parse_prior(v)?),
            "max-pixels" => c.input.max_pixels = parse_number(key, v)?,
            other => return Err(format!("unknown setting {other:?}")),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_checks_values_like_the_command_line() {
        let mut o = InsertOptions::new(Path::new("p.jpg"), Path::new("x.glb"));
        o.set("height", "1.5").unwrap();
        assert_eq!(o.height, PropScale::Height(1.5));
        assert!(o.set("height", "-1").unwrap_err().contains("--height"));
        o.set("at", "10,20").unwrap();
        o.set("at", "30,40").unwrap();
        assert_eq!(o.at, vec![(10.0, 20.0), (30.0, 40.0)]);
        assert!(o.set("yaw", "left").unwrap_err().contains("--yaw"));
        o.set("pitch", "-5").unwrap();
        o.set("horizon-y", "100").unwrap();
        assert!(o.camera.check_conflicts().is_err());
        assert!(o.set("colour", "red").is_err());
    }

    #[test]
    fn knowledge_refuses_unphysical_values() {
        let c = CameraOptions {
            vfov: Some(200.0),
            ..CameraOptions::default()
        };
        let e = c.knowledge(640.0, 480.0).unwrap_err().to_string();
        assert!(
            e.contains("--vfov 200 is outside the physical range"),
            "{e}"
        );
        let ok = CameraOptions {
            camera_height: Some(1.6),
            ..CameraOptions::default()
        };
        assert!(matches!(
            ok.knowledge(640.0, 480.0).unwrap().height_m,
            Knowledge::Fixed { value, .. } if value == 1.6
        ));
    }
}
