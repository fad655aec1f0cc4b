//! The main job: estimate the camera, stand props beside the people, render, composite, write.
//!
//! # Conventions
//! As in [`crate::camera`]; `--yaw` is the turn away from facing the camera, counter-clockwise seen
//! from above; the sun's azimuth is the renderer's ([`crate::render`]): 0 behind the camera, 90° on
//! its left.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{DVec2, Vec2};

use crate::cli::{estimate_photo_with, save_image, CliError, InsertArgs};
use crate::composite;
use crate::io;
use crate::prop::{Prop, PropScale};
use crate::render::{Instance, Lighting, RenderError, Renderer, RendererOptions};
use crate::scene::{self, Layout, PropSize};

/// Default output name: `PHOTO.svm.png` beside the photo.
pub fn default_output(photo: &Path) -> PathBuf {
    let stem = photo
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "photo".into());
    photo.with_file_name(format!("{stem}.svm.png"))
}

fn render_error(e: RenderError) -> CliError {
    match e {
        RenderError::Camera(_)
        | RenderError::InvalidLighting(_)
        | RenderError::InvalidInstance(_) => CliError::Input(e.to_string()),
        other => CliError::Internal(other.to_string()),
    }
}

/// Lighting from the command line, with the ambient tinted from the photo.
pub fn lighting(args: &InsertArgs, photo: &image::RgbImage) -> Result<Lighting, CliError> {
    if !(args.sun_elevation > 0.0 && args.sun_elevation <= 90.0) {
        return Err(CliError::Input(format!(
            "--sun-elevation {}: must be in (0, 90] degrees",
            args.sun_elevation
        )));
    }
    if !(args.sun_azimuth.is_finite() && args.sun_azimuth.abs() <= 360.0) {
        return Err(CliError::Input(format!(
            "--sun-azimuth {}: must be in [−360, 360] degrees",
            args.sun_azimuth
        )));
    }
    if !(0.0..=1.0).contains(&args.shadow_softness) {
        return Err(CliError::Input(format!(
            "--shadow-softness {}: must be in [0, 1]",
            args.shadow_softness
        )));
    }
    Ok(Lighting {
        sun_elevation: args.sun_elevation.to_radians(),
        sun_azimuth: args.sun_azimuth.to_radians(),
        softness: args.shadow_softness,
        ambient: composite::ambient_from_photo(photo),
        ..Lighting::default()
    })
}

/// Bounding-cylinder size of a prop after scaling.
pub fn prop_size(prop: &Prop, scale: PropScale) -> Result<PropSize, CliError> {
    let b = prop
        .bounds()
        .ok_or_else(|| CliError::Input("the prop has no geometry".into()))?;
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

/// Run the main command.
pub fn run(args: &InsertArgs) -> Result<(), CliError> {
    let t0 = Instant::now();
    let photo_path = args
        .photo
        .as_deref()
        .ok_or_else(|| CliError::Input("no photo given".into()))?;
    let prop_path = args
        .prop
        .as_deref()
        .ok_or_else(|| CliError::Input("no prop given (--prop FILE)".into()))?;
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| default_output(photo_path));
    io::check_output(&output, photo_path, args.force)?;
    for p in [&args.overlay, &args.json].into_iter().flatten() {
        if p != Path::new("-") {
            io::check_output(p, photo_path, args.force)?;
        }
    }
    if !args.yaw.is_finite() {
        return Err(CliError::Input("--yaw must be a finite angle".into()));
    }

    let (photo, exif) = io::load_photo(photo_path, args.camera.max_pixels)?;
    let est = estimate_photo_with(photo_path, &photo, exif.as_ref(), &args.camera, None)?;
    let t_est = t0.elapsed();
    let prop = Prop::load(prop_path).map_err(|e| CliError::Input(e.to_string()))?;
    let size = prop_size(&prop, args.height)?;
    let cam = est.estimate.camera.camera;
    let extra_yaw = args.yaw.to_radians();
    let layout: Layout = if args.at.is_empty() {
        let usable: Vec<bool> = est.estimate.objects.iter().map(|o| o.inlier).collect();
        scene::place_beside_people(&cam, &est.objects, &usable, size, args.place, extra_yaw)
            .map_err(|e| CliError::Input(e.to_string()))?
    } else {
        let pts: Vec<DVec2> = args.at.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
        scene::place_at_points(&cam, &pts, size, extra_yaw)
            .map_err(|e| CliError::Input(format!("{}: {e}", photo_path.display())))?
    };
    for n in &layout.notes {
        eprintln!("note: {n}");
    }
    if layout.placements.is_empty() {
        return Err(CliError::Input(format!(
            "{}: no usable person to stand the prop beside; pass --at X,Y (an image point on the ground)",
            photo_path.display()
        )));
    }
    let light = lighting(args, &photo)?;

    let t_render = Instant::now();
    let renderer = Renderer::new(&RendererOptions::default()).map_err(render_error)?;
    let gpu = renderer.upload(&prop).map_err(render_error)?;
    let mut instances = Vec::with_capacity(layout.placements.len());
    for p in &layout.placements {
        let model = prop
            .model_matrix(
                args.height,
                p.yaw as f32,
                Vec2::new(p.position.x as f32, p.position.z as f32),
            )
            .map_err(|e| CliError::Input(e.to_string()))?;
        instances.push(Instance { prop: &gpu, model });
    }
    let frame = renderer
        .render(&cam, &instances, &light)
        .map_err(render_error)?;
    let out =
        composite::composite(&photo, &frame).map_err(|e| CliError::Internal(e.to_string()))?;
    let t_render = t_render.elapsed();
    save_image(&output, &out)?;

    if let Some(dir) = &args.layers {
        std::fs::create_dir_all(dir).map_err(|e| {
            CliError::Input(format!(
                "{}: cannot create the layers folder: {e}",
                dir.display()
            ))
        })?;
        let internal = |e: composite::CompositeError| CliError::Internal(e.to_string());
        let prop_layer = composite::prop_layer(&frame).map_err(internal)?;
        let shadow_layer = composite::shadow_layer(&frame).map_err(internal)?;
        write_png(&dir.join("prop.png"), &prop_layer)?;
        write_png(&dir.join("shadow.png"), &shadow_layer)?;
        io::write_atomic(&dir.join("camera.json"), est.json.to_json().as_bytes())?;
    }
    if let Some(path) = &args.overlay {
        let img = crate::overlay::draw(&out, &est.estimate, &est.objects);
        save_image(path, &img)?;
    }
    match args.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{}", est.json.to_json()),
        Some(p) => io::write_atomic(p, est.json.to_json().as_bytes())?,
        None => {}
    }
    eprint!("{}", est.json.summary());
    eprintln!(
        "placed {} prop(s) of {:.2} m; wrote {} (estimate {:.0} ms, render+composite {:.0} ms on {}, total {:.0} ms)",
        layout.placements.len(),
        size.height,
        output.display(),
        t_est.as_secs_f64() * 1e3,
        t_render.as_secs_f64() * 1e3,
        renderer.adapter_description(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    Ok(())
}

fn write_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<(), CliError>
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
    .map_err(|e| CliError::Internal(format!("{}: cannot encode: {e}", path.display())))?;
    io::write_atomic(path, &bytes)?;
    Ok(())
}
