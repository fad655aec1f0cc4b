//! The main job: estimate the camera, stand props beside the people, render, composite, write.
//!
//! [`Inserter`] holds the one renderer (created once: opening the device and building the
//! pipelines is the expensive part) and caches of loaded and uploaded props, so the single
//! command, `batch` and `ab-pairs` share one pipeline. A job runs in three stages:
//! [`Inserter::prepare`] (CPU: estimate, decode, load the prop, place, light; thread-safe),
//! [`Inserter::render`] (GPU; call it from one thread) and [`Inserter::finish`] (CPU: composite,
//! encode, write atomically; the `--export-scene` glTF too).
//!
//! # Conventions
//! As in [`crate::camera`]; `--yaw` is the turn away from facing the camera, counter-clockwise seen
//! from above; the sun's azimuth is the renderer's ([`crate::render`]): 0 behind the camera, 90° on
//! its left. Timings are wall-clock milliseconds.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use glam::{DVec2, Vec2};

use super::light::{job_light, JobLight};
use super::memory;
use super::options::{InsertOptions, OptionsError};
use super::photo::{make_detector, PhotoEstimate};
use super::{ms, Error, Result};
use crate::camera::Camera;
use crate::composite;
use crate::detect::Detector;
use crate::io;
use crate::prop::{Prop, PropScale};
use crate::render::occlusion::{occlusion_map, OcclusionMap};
use crate::render::{Frame, GpuProp, Instance, RenderError, Renderer, RendererOptions};
use crate::scene::{self, Layout, PropSize};
use crate::scene_export::{self, SceneInputs};
use crate::timing;

/// Default output name: `PHOTO.svm.png` beside the photo.
pub fn default_output(photo: &Path) -> PathBuf {
    let stem = photo
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "photo".into());
    photo.with_file_name(format!("{stem}.svm.png"))
}

/// Bounding-cylinder size of a prop after scaling.
pub fn prop_size(prop: &Prop, scale: PropScale) -> Result<PropSize> {
    let b = prop
        .bounds()
        .ok_or_else(|| Error::Prop("the prop has no geometry".into()))?;
    let size = b.size();
    let s = match scale {
        PropScale::Native => 1.0,
        PropScale::Height(h) => f64::from(h) / f64::from(size.y),
    };
    Ok(PropSize {
        radius: s * 0.5 * f64::from(size.x).hypot(f64::from(size.z)),
        height: s * f64::from(size.y),
    })
}

/// The placements as the JSON records them (position, yaw, the prop file's scale).
fn placements_json(
    prop: &Prop,
    scale: PropScale,
    layout: &Layout,
) -> Result<Vec<crate::report::PlacementJson>> {
    let b = prop
        .bounds()
        .ok_or_else(|| Error::Prop("the prop has no geometry".into()))?;
    let s = match scale {
        PropScale::Native => 1.0,
        PropScale::Height(h) => f64::from(h) / f64::from(b.size().y),
    };
    Ok(layout
        .placements
        .iter()
        .map(|pl| crate::report::PlacementJson {
            position_m: pl.position.to_array(),
            yaw_deg: pl.yaw.to_degrees(),
            scale: s,
        })
        .collect())
}

/// Options of a job beyond the command line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JobOptions {
    /// Multiply the estimated camera height by this (1 = as estimated); a perturbation for
    /// studies (`camera-height=x0.8` in `ab-pairs`).
    pub camera_height_scale: f64,
    /// Check the outputs before working (refuse existing files without `--force`). Batch runs
    /// decide about existing outputs themselves and turn this off.
    pub check_outputs: bool,
    /// Print warnings and notes on standard error (the single command does, unless `--quiet`).
    pub verbose: bool,
}

impl Default for JobOptions {
    fn default() -> Self {
        Self {
            camera_height_scale: 1.0,
            check_outputs: true,
            verbose: true,
        }
    }
}

/// A job whose quick checks passed ([`PropCache::check`]).
pub struct Checked {
    /// Where the composite goes.
    output: PathBuf,
    /// The photo's bytes, read and its header checked, not yet decoded.
    photo_bytes: Vec<u8>,
    /// The prop, loaded (cached by path).
    prop: Arc<Prop>,
    /// The objects file's people and cars, if one was given.
    objects: Option<Vec<crate::objects::Object>>,
}

/// A job after its CPU preparation, ready to render.
pub struct Prepared {
    pub args: InsertOptions,
    pub options: JobOptions,
    pub output: PathBuf,
    pub estimate: PhotoEstimate,
    /// The camera used for placing and rendering (the estimate's, possibly perturbed).
    pub camera: Camera,
    pub photo: image::RgbImage,
    /// The quality a JPEG output is encoded at: the input's, estimated from its tables when the
    /// photo was read (`None`: [`io::JPEG_QUALITY`]).
    pub jpeg_quality: Option<u8>,
    /// The photo's own JPEG when it is one, and its EXIF orientation: a JPEG output is spliced
    /// into it, so that the blocks the props do not touch keep the photo's coefficients
    /// ([`io::save_image_spliced`]).
    pub source_jpeg: Option<(Vec<u8>, u16)>,
    pub prop_path: PathBuf,
    pub prop: Arc<Prop>,
    pub size: PropSize,
    pub layout: Layout,
    /// The light: the user's sun, the photo's, or sky light only ([`super::light`]).
    pub light: JobLight,
    /// Wall-clock time of the estimate alone and of the whole preparation (ms).
    pub estimate_ms: f64,
    pub prepare_ms: f64,
}

impl Prepared {
    /// The model matrix (prop frame → world) of each placement, as the renderer and the scene
    /// export use them.
    pub fn model_matrices(&self) -> Result<Vec<glam::Mat4>> {
        self.layout
            .placements
            .iter()
            .map(|pl| {
                self.prop
                    .model_matrix(
                        self.args.height,
                        pl.yaw as f32,
                        Vec2::new(pl.position.x as f32, pl.position.z as f32),
                    )
                    .map_err(|e| Error::Prop(e.to_string()))
            })
            .collect()
    }
}

/// What a finished job wrote and measured.
#[derive(Debug, Clone)]
pub struct Finished {
    pub output: PathBuf,
    pub placed: usize,
    pub prop_height_m: f64,
    /// The camera JSON (`svm-insert/estimate@1`) of the camera used.
    pub camera: crate::report::EstimateJson,
    /// One-line warnings about the estimate (e.g. the camera height is the prior's).
    pub warnings: Vec<String>,
    pub estimate_ms: f64,
    pub prepare_ms: f64,
    pub render_ms: f64,
    pub finish_ms: f64,
}

type PropResult = std::result::Result<Arc<Prop>, String>;
/// A prop's contact-shadow map (None: nothing to map), computed once per prop.
type OcclusionResult = Arc<Option<OcclusionMap>>;

/// A detector's identity: its custom model (if any) and thread count.
type DetectorKey = (Option<PathBuf>, usize, crate::detect::Precision);

fn detector_key(input: &super::options::InputOptions) -> DetectorKey {
    (input.detector.clone(), input.threads, input.precision)
}

/// The CPU side of the pipeline: props loaded once each (failures too). Thread-safe.
#[derive(Debug, Default)]
pub struct PropCache {
    props: Mutex<HashMap<PathBuf, PropResult>>,
    /// The props' contact-shadow maps (CPU work: made in the CPU stage, where the single command
    /// overlaps it with the GPU start-up, not in the GPU stage).
    occlusion: Mutex<HashMap<PathBuf, OcclusionResult>>,
    /// Detectors loaded once per (custom model, threads, precision).
    detectors: Mutex<HashMap<DetectorKey, Arc<Detector>>>,
    /// The person-segmentation network, loaded on first use ([`super::compose`]).
    pub(super) segmenter: Mutex<Option<Arc<crate::detect::segment::Segmenter>>>,
}

/// The reusable pipeline: one renderer, props loaded and uploaded once each.
pub struct Inserter {
    renderer: Renderer,
    cache: PropCache,
    gpu_props: Mutex<HashMap<PathBuf, Arc<GpuProp>>>,
}

impl std::fmt::Debug for Inserter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Inserter")
            .field("renderer", &self.renderer)
            .finish_non_exhaustive()
    }
}

/// Where the on-disk cache keeps contact-shadow maps (`io::cache`).
const OCCLUSION_CACHE_KIND: &str = "occlusion-maps";

/// The prop's contact-shadow map from the on-disk cache if it holds this prop's (by content:
/// [`OcclusionMap::cache_key`]), else made ([`occlusion_map`]: 40–70 ms of both cores for the
/// demo chair) and stored there for the next run. The cache only ever saves time: the map is the
/// same bytes either way.
fn cached_occlusion_map(prop: &Prop) -> Option<OcclusionMap> {
    let key = OcclusionMap::cache_key(prop);
    if let Some(m) = io::cache::read(OCCLUSION_CACHE_KIND, &key)
        .and_then(|bytes| OcclusionMap::from_bytes(&bytes, &key))
    {
        return Some(m);
    }
    let m = occlusion_map(prop)?;
    io::cache::write(OCCLUSION_CACHE_KIND, &key, &m.to_bytes(&key));
    Some(m)
}

fn poisoned<T>(_: T) -> Error {
    Error::Internal("a worker thread panicked while holding the prop cache".into())
}

impl PropCache {
    /// Load a prop once (later calls, and failures, come from the cache).
    pub fn load_prop(&self, path: &Path) -> Result<Arc<Prop>> {
        if let Some(r) = self.props.lock().map_err(poisoned)?.get(path) {
            return r.clone().map_err(Error::Prop);
        }
        // Load outside the lock so that other workers are not held up; two workers loading the
        // same new prop at once both load it, and one result is kept.
        let r: PropResult = Prop::load(path).map(Arc::new).map_err(|e| e.to_string());
        self.props
            .lock()
            .map_err(poisoned)?
            .entry(path.to_owned())
            .or_insert(r)
            .clone()
            .map_err(Error::Prop)
    }

    /// The contact-shadow map of the prop loaded from `path`, made once.
    pub fn occlusion_map(&self, path: &Path, prop: &Prop) -> Result<OcclusionResult> {
        if let Some(m) = self.occlusion.lock().map_err(poisoned)?.get(path) {
            return Ok(Arc::clone(m));
        }
        // Outside the lock, as for the props themselves.
        let m = Arc::new(timing::time("occlusion-map", || cached_occlusion_map(prop)));
        Ok(Arc::clone(
            self.occlusion
                .lock()
                .map_err(poisoned)?
                .entry(path.to_owned())
                .or_insert(m),
        ))
    }

    /// Whether the detector for these options is loaded already.
    fn has_detector(&self, input: &super::options::InputOptions) -> bool {
        let key = detector_key(input);
        self.detectors
            .lock()
            .is_ok_and(|detectors| detectors.contains_key(&key))
    }

    /// The detector for these options, loaded once.
    pub fn detector(&self, input: &super::options::InputOptions) -> Result<Arc<Detector>> {
        let key = detector_key(input);
        if let Some(d) = self.detectors.lock().map_err(poisoned)?.get(&key) {
            return Ok(Arc::clone(d));
        }
        let d = Arc::new(make_detector(input)?);
        Ok(Arc::clone(
            self.detectors
                .lock()
                .map_err(poisoned)?
                .entry(key)
                .or_insert(d),
        ))
    }

    /// The CPU stage: check the options, estimate the camera, decode the photo, load the prop,
    /// place the props and set the light. Thread-safe. [`PropCache::check`] then
    /// [`PropCache::prepare_checked`].
    pub fn prepare(&self, args: &InsertOptions, options: JobOptions) -> Result<Prepared> {
        let t0 = Instant::now();
        let checked = self.check(args, options)?;
        self.prepare_checked(args, options, checked, t0)
    }

    /// The quick checks of a job, before anything slow starts: the outputs may be written (their
    /// folders exist, the images' extensions name a format), the options are in range, the photo
    /// reads as a JPEG or PNG within the pixel limit ([`io::read_photo`]; its bytes are kept for
    /// the decode), the `--at` points lie on it, and the prop and the objects file load (both
    /// kept).
    pub fn check(&self, args: &InsertOptions, options: JobOptions) -> Result<Checked> {
        let photo_path = args.photo.as_path();
        let output = args
            .output
            .clone()
            .unwrap_or_else(|| default_output(photo_path));
        if options.check_outputs {
            io::check_output(&output, photo_path, args.force)?;
            for p in [&args.overlay, &args.json, &args.export_scene]
                .into_iter()
                .flatten()
            {
                if p != Path::new("-") {
                    io::check_output(p, photo_path, args.force)?;
                }
            }
        } else {
            // Never the input photo, whatever else was decided about existing files.
            io::check_output(&output, photo_path, true)?;
        }
        if let Some(path) = &args.export_scene {
            scene_export::check_destination(path)?;
        }
        if !args.yaw.is_finite() {
            return Err(OptionsError::Invalid("--yaw must be a finite angle".into()).into());
        }
        let s = options.camera_height_scale;
        if !(s.is_finite() && s > 0.0) {
            return Err(OptionsError::Invalid(format!(
                "camera height scale {s}: must be a positive number"
            ))
            .into());
        }
        // The images are encoded by their extension: one that names no format fails now, not
        // after the render.
        io::image_format_of(&output)?;
        if let Some(overlay) = &args.overlay {
            io::image_format_of(overlay)?;
        }
        let photo = io::read_photo(photo_path, args.camera.input.max_pixels)?;
        // The `--at` points and the objects file are checked against the upright photo's size.
        let (w, h) = (f64::from(photo.width), f64::from(photo.height));
        let points: Vec<DVec2> = args.at.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
        scene::check_points_inside(&points, w, h).map_err(|source| Error::PlaceAt {
            path: photo_path.to_owned(),
            source,
        })?;
        let objects = args.camera.read_objects(w, h)?;
        let prop = timing::time("prop-load", || self.load_prop(&args.prop))?;
        Ok(Checked {
            output,
            photo_bytes: photo.bytes,
            prop,
            objects,
        })
    }

    /// [`PropCache::prepare`] after [`PropCache::check`]; `t0` is when the job began.
    pub fn prepare_checked(
        &self,
        args: &InsertOptions,
        options: JobOptions,
        checked: Checked,
        t0: Instant,
    ) -> Result<Prepared> {
        let Checked {
            output,
            photo_bytes,
            prop,
            objects,
        } = checked;
        let photo_path = args.photo.as_path();
        let prop_path = args.prop.as_path();
        let s = options.camera_height_scale;
        // A JPEG output is spliced into the photo's own file; where the splice cannot take it
        // (`io::jpeg_splice`), re-encoded at the input's quality (estimated from its tables).
        let jpeg_quality = io::jpeg_quality::estimate_quality(&photo_bytes);

        // The detector (libtorch and the box model: the slowest start-up step; MoveNet loads at
        // its first use) loads on a second thread while the photo decodes and is calibrated (its
        // lines: CPU work that would otherwise share the cores with the detection), and the
        // light's reading of the pixels is made. The first load also faults in the heap the
        // first detection will use (this thread's), as libtorch's `dlopen` leaves this core
        // idle: it holds the dynamic loader's lock for ~0.15 s, and the GPU start-up, which opens
        // its driver, waits behind it (docs/speed.md "The whole command against its floor").
        let first_load = args.camera.objects.is_none() && !self.has_detector(&args.camera.input);
        let (loaded, detector) = std::thread::scope(|s| {
            let detector = args.camera.objects.is_none().then(|| {
                s.spawn(|| timing::time("detector-load", || self.detector(&args.camera.input)))
            });
            let loaded = io::decode_photo(photo_path, &photo_bytes, args.camera.input.max_pixels)
                .map(|(photo, exif)| {
                    let cal = super::photo::calibrate_photo(
                        photo_path,
                        &photo,
                        exif.as_ref(),
                        &args.camera,
                    );
                    // While the detector loads, what the light will read of the pixels (after
                    // the detection it would be on the critical path).
                    let read = detector.is_some().then(|| {
                        timing::time("light-read", || super::light::PhotoReading::new(&photo))
                    });
                    if first_load {
                        let _ = memory::prefault_heap(memory::DETECTION_WORKING_SET_BYTES);
                    }
                    // How the photo is stored: a JPEG output is spliced into its file.
                    let orientation = exif.as_ref().map_or(1, |e| e.orientation);
                    (photo, cal, read, orientation)
                });
            (loaded, detector.map(|h| h.join()))
        });
        let (photo, cal, light_read, orientation) = loaded?;
        let cal = cal?;
        let source_jpeg = photo_bytes
            .starts_with(&[0xFF, 0xD8])
            .then_some((photo_bytes, orientation));
        let detector =
            match detector {
                None => None,
                Some(joined) => Some(joined.map_err(|_| {
                    Error::Internal("the detector start-up thread panicked".into())
                })??),
            };
        let (w, h) = (f64::from(photo.width()), f64::from(photo.height()));
        let objects = match objects {
            Some(given) => given,
            None => super::photo::objects_of(
                photo_path,
                &photo,
                &args.camera,
                detector.as_deref(),
                w,
                h,
            )?,
        };
        let mut est = super::photo::estimate_photo_calibrated(
            photo_path,
            &photo,
            &args.camera,
            cal,
            objects,
        )?;
        let estimate_ms = ms(t0);
        self.occlusion_map(prop_path, &prop)?;
        let size = prop_size(&prop, args.height)?;
        let mut cam = est.estimate.camera.camera;
        if s != 1.0 {
            cam.height_m *= s;
            est.json.camera.height_m *= s;
            est.json.camera.height_sigma_m *= s;
        }
        let extra_yaw = args.yaw.to_radians();
        // Poles and other upright outlines: no prop is placed where a nearer one crosses it.
        // People's own outlines are left out: their masks occlude (app::compose).
        let people: Vec<[f64; 4]> = (est.objects.iter())
            .filter(|o| o.class == crate::objects::ObjectClass::Person)
            .map(|o| crate::detect::segment::mask_box(&o.bbox))
            .collect();
        // The calibration's segments: no second LSD pass over the photo.
        let verticals = timing::time("verticals", || {
            crate::verticals::verticals_of_segments(&cam, &est.line_segments, &people)
        });
        let placed: Result<Layout> = if args.at.is_empty() {
            // Anchors are people standing in view, not only the height model's inliers: a
            // child, or a person a forced camera height makes 1.1 m tall, still stands there.
            let usable: Vec<bool> = est.objects.iter().map(|o| o.feet_visible).collect();
            scene::place_beside_people_clear_of(
                &cam,
                &est.objects,
                &usable,
                size,
                args.place,
                extra_yaw,
                &verticals,
            )
            .map_err(Error::Scene)
        } else {
            let pts: Vec<DVec2> = args.at.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
            scene::place_at_points(&cam, &pts, size, extra_yaw)
                .and_then(|mut layout| {
                    scene::drop_behind_verticals(&mut layout, &verticals).map(|()| layout)
                })
                .map_err(|source| Error::PlaceAt {
                    path: photo_path.to_owned(),
                    source,
                })
        };
        let placed = placed.and_then(|layout| {
            if layout.placements.is_empty() {
                if options.verbose {
                    // Why each person was passed over.
                    for n in &layout.notes {
                        eprintln!("note: {n}");
                    }
                }
                Err(nothing_to_stand_beside(photo_path, &est))
            } else {
                Ok(layout)
            }
        });
        let layout = match placed {
            Ok(layout) => layout,
            Err(refusal) => {
                // The overlay is what shows why: write it, with the reason, before refusing.
                if let Some(path) = &args.overlay {
                    let why = refusal.to_string();
                    let img = crate::overlay::draw_refusal(
                        &photo,
                        &est.estimate,
                        &est.objects,
                        Some(&est.level.line),
                        &why,
                    );
                    io::save_image(path, &img)?;
                }
                // The refusal names both options; the prior-height warning would repeat them.
                return Err(refusal);
            }
        };
        if options.verbose {
            for w in &est.warnings {
                eprintln!("warning: {w}");
            }
            for n in &layout.notes {
                eprintln!("note: {n}");
            }
        }
        let positions: Vec<glam::DVec3> = layout.placements.iter().map(|p| p.position).collect();
        let light = timing::time("light", || {
            job_light(args, &photo, &cam, &est, &positions, light_read.as_ref())
        })?;
        if options.verbose && light.source == super::light::LightSource::Default {
            eprintln!("note: {}", light.note);
        }
        est.json.lighting = Some(light.to_json());
        est.json.placements = Some(placements_json(&prop, args.height, &layout)?);
        Ok(Prepared {
            args: args.clone(),
            options,
            output,
            estimate: est,
            camera: cam,
            photo,
            jpeg_quality,
            source_jpeg,
            prop_path: prop_path.to_owned(),
            prop,
            size,
            layout,
            light,
            estimate_ms,
            prepare_ms: ms(t0),
        })
    }
}

impl Inserter {
    /// Open the GPU device and build the pipelines (expensive: do it once).
    pub fn new() -> Result<Self> {
        Self::with_cache(PropCache::default())
    }

    /// [`Inserter::new`] keeping the props already loaded into `cache`.
    pub fn with_cache(cache: PropCache) -> Result<Self> {
        let renderer = Renderer::new(&RendererOptions::default())?;
        Ok(Self::with_renderer(renderer, cache))
    }

    /// An inserter over a renderer opened elsewhere (e.g. on a start-up thread).
    pub fn with_renderer(renderer: Renderer, cache: PropCache) -> Self {
        Self {
            renderer,
            cache,
            gpu_props: Mutex::new(HashMap::new()),
        }
    }

    /// The renderer's adapter, for messages.
    pub fn adapter_description(&self) -> String {
        self.renderer.adapter_description()
    }

    /// Why the GPU device was lost, once it is: nothing more renders on this inserter.
    pub fn device_lost(&self) -> Option<String> {
        self.renderer.device_lost()
    }

    /// The CPU stage ([`PropCache::prepare`]) with this pipeline's prop cache. Thread-safe.
    pub fn prepare(&self, args: &InsertOptions, options: JobOptions) -> Result<Prepared> {
        self.cache.prepare(args, options)
    }

    fn gpu_prop(&self, path: &Path, prop: &Prop) -> Result<Arc<GpuProp>> {
        let mut cache = self.gpu_props.lock().map_err(poisoned)?;
        if let Some(g) = cache.get(path) {
            return Ok(Arc::clone(g));
        }
        let occlusion = self.cache.occlusion_map(path, prop)?;
        let g = Arc::new(
            self.renderer
                .upload_with_occlusion(prop, occlusion.as_ref().as_ref())?,
        );
        cache.insert(path.to_owned(), Arc::clone(&g));
        Ok(g)
    }

    /// The GPU stage: upload the prop if it is new, render the props and their shadows. Returns
    /// the frame and the time it took (ms).
    pub fn render(&self, p: &Prepared) -> Result<(Frame, f64)> {
        let t0 = Instant::now();
        let gpu = self.gpu_prop(&p.prop_path, &p.prop)?;
        let instances: Vec<Instance<'_>> = p
            .model_matrices()?
            .into_iter()
            .map(|model| Instance { prop: &gpu, model })
            .collect();
        let frame = self
            .renderer
            .render(&p.camera, &instances, &p.light.lighting)?;
        Ok((frame, ms(t0)))
    }

    /// [`Inserter::render`], with what the composite reads of the photo alone made meanwhile on
    /// other threads ([`super::compose::Ahead`]: the masks of the people who may stand in front
    /// of the props, [`super::compose::segment_ahead`], and the photo's edges and noise around
    /// them, [`super::compose::edges_ahead`]): CPU work, while the render leaves a core idle
    /// much of the time. What fails there is left for the composite to redo and report.
    pub fn render_and_segment(
        &self,
        p: &Prepared,
    ) -> Result<((Frame, f64), super::compose::Ahead)> {
        let (rendered, masks, edges) = std::thread::scope(|s| {
            let masks = s.spawn(|| {
                timing::time("segment-ahead", || {
                    super::compose::segment_ahead(&self.cache, p)
                })
            });
            let edges = s.spawn(|| timing::time("look-photo", || super::compose::edges_ahead(p)));
            (self.render(p), masks.join(), edges.join())
        });
        let ahead = super::compose::Ahead {
            masks: masks.ok().and_then(|r| r.ok()).flatten(),
            edges: edges.ok().and_then(|r| r.ok()),
        };
        Ok((rendered?, ahead))
    }

    /// The composite of a prepared job's frame as [`Inserter::finish`] makes it (the camera's
    /// look, occlusion by nearer people), without writing anything.
    pub fn composite(&self, p: &Prepared, frame: &Frame) -> Result<super::compose::Composited> {
        super::compose::composite_job(&self.cache, p, frame)
    }

    /// The last CPU stage: composite, encode and write the output (and layers, overlay, JSON).
    pub fn finish(&self, p: Prepared, frame: &Frame, render_ms: f64) -> Result<Finished> {
        self.finish_with(p, frame, render_ms, super::compose::Ahead::default())
    }

    /// [`Inserter::finish`] with what was made of the photo beside the render
    /// ([`Inserter::render_and_segment`]): the same output, sooner.
    pub fn finish_with(
        &self,
        p: Prepared,
        frame: &Frame,
        render_ms: f64,
        ahead: super::compose::Ahead,
    ) -> Result<Finished> {
        let t0 = Instant::now();
        let mut p = p;
        // The photo is composited in place: nothing below reads its own pixels again.
        let composited = timing::time("composite", || {
            super::compose::composite_job_into(&self.cache, &mut p, frame, ahead)
        })?;
        let args = &p.args;
        let est = &p.estimate;
        let (out, frame, occlusion) = (&composited.image, &composited.frame, &composited.occlusion);
        io::save_image_spliced(
            &p.output,
            out,
            p.jpeg_quality,
            p.source_jpeg.as_ref().map(|(b, o)| (b.as_slice(), *o)),
            |x0, y0, x1, y1| composite::frame_touches(frame, x0, y0, x1, y1),
        )?;
        if let Some(dir) = &args.layers {
            std::fs::create_dir_all(dir).map_err(|source| Error::LayersFolder {
                path: dir.clone(),
                source,
            })?;
            composite::write_layers_occluded(dir, frame, occlusion.as_ref())?;
            io::write_atomic(&dir.join("camera.json"), est.json.to_json().as_bytes())?;
        }
        if let Some(path) = &args.export_scene {
            let models = p.model_matrices()?;
            scene_export::write_scene(
                path,
                &SceneInputs {
                    camera: &p.camera,
                    lighting: &p.light.lighting,
                    prop: &p.prop,
                    models: &models,
                    photo: &args.photo,
                    prop_file: &p.prop_path,
                    look_blur_sigma_px: composited.look.blur_sigma_px,
                },
            )?;
        }
        if let Some(path) = &args.overlay {
            let img = crate::overlay::draw(out, &est.estimate, &est.objects, Some(&est.level.line));
            io::save_image(path, &img)?;
        }
        match args.json.as_deref() {
            Some(path) if path == Path::new("-") => println!("{}", est.json.to_json()),
            Some(path) => io::write_atomic(path, est.json.to_json().as_bytes())?,
            None => {}
        }
        Ok(Finished {
            output: p.output.clone(),
            placed: p.layout.placements.len(),
            prop_height_m: p.size.height,
            camera: est.json.clone(),
            warnings: est.warnings.clone(),
            estimate_ms: p.estimate_ms,
            prepare_ms: p.prepare_ms,
            render_ms,
            finish_ms: ms(t0),
        })
    }

    /// All three stages of one job, on this thread.
    pub fn insert(&self, args: &InsertOptions, options: JobOptions) -> Result<Finished> {
        let p = self.prepare(args, options)?;
        let (frame, render_ms) = self.render(&p)?;
        self.finish(p, &frame, render_ms)
    }
}

/// What the main command did.
#[derive(Debug, Clone)]
pub struct InsertOutcome {
    pub finished: Finished,
    /// The renderer's adapter, for messages.
    pub adapter: String,
    /// Wall-clock time of the whole job (ms).
    pub total_ms: f64,
}

/// The main job on one photo: the options are checked and the camera estimated while the GPU
/// device opens on another thread (bad input fails fast, and the driver compiles its shaders
/// meanwhile); then render, composite and write.
pub fn insert_photo(args: &InsertOptions, options: JobOptions) -> Result<InsertOutcome> {
    let t0 = Instant::now();
    let cache = PropCache::default();
    // A missing or unreadable photo or prop, a bad objects file, an output that exists or cannot
    // be written, a bad option: refused before the GPU start-up and the detector's load begin
    // (they take ~0.3–0.5 s that a refusal would wait for).
    let checked = cache.check(args, options)?;
    let gpu = std::thread::spawn(|| -> std::result::Result<Renderer, RenderError> {
        timing::time("gpu-start", || {
            let r = Renderer::new(&RendererOptions::default())?;
            r.warm_up()?;
            Ok(r)
        })
    });
    let prepared = timing::time("prepare", || {
        cache.prepare_checked(args, options, checked, t0)
    });
    let renderer = timing::time("gpu-wait", || gpu.join())
        .map_err(|_| Error::Internal("the GPU start-up thread panicked".into()))?;
    let p = prepared?;
    let inserter = Inserter::with_renderer(renderer?, cache);
    let ((frame, render_ms), ahead) = inserter.render_and_segment(&p)?;
    timing::record("render", render_ms);
    let finished = inserter.finish_with(p, &frame, render_ms, ahead)?;
    Ok(InsertOutcome {
        finished,
        adapter: inserter.adapter_description(),
        total_ms: ms(t0),
    })
}

/// The refusal when no prop could be placed: with the way out that fits what is known of the
/// camera (a measured or given height needs only a ground point).
fn nothing_to_stand_beside(photo_path: &Path, est: &super::photo::PhotoEstimate) -> Error {
    use crate::estimate::Source;
    use crate::objects::ObjectClass;
    let count = |class: ObjectClass| {
        (est.estimate.objects.iter())
            .filter(|o| o.used && o.inlier)
            .filter(|o| est.objects.get(o.index).is_some_and(|x| x.class == class))
            .count()
    };
    let (why, hint) = match est.estimate.camera.height_source {
        Source::Prior => (String::new(), super::NO_REFERENCE_HINT),
        Source::Objects => {
            let named: Vec<String> = [
                (ObjectClass::Car, "car", "cars"),
                (ObjectClass::Person, "person", "people"),
            ]
            .into_iter()
            .map(|(c, one, many)| {
                let n = count(c);
                (n, if n == 1 { one } else { many })
            })
            .filter(|&(n, _)| n > 0)
            .map(|(n, name)| format!("{n} {name}"))
            .collect();
            let from = if named.is_empty() {
                "the boxes".to_owned()
            } else {
                named.join(" and ")
            };
            (
                format!(" (the camera height is measured from {from})"),
                super::AT_HINT,
            )
        }
        _ => (" (the camera height is given)".to_owned(), super::AT_HINT),
    };
    Error::NothingToStandBeside {
        path: photo_path.to_owned(),
        why,
        hint,
    }
}
