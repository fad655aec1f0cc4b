//! The photo jobs of the look benchmarks (`bench_look`, `bench_exposure`): the shipped demo photo
//! with its objects file, then each photo named on the command line (or the first `max` of each
//! folder), a one-colour chair standing at a fixed fraction of the frame under a given camera
//! height.
//!
//! # Conventions
//! `at_frac` is `(x / width, y / height)` of the chair's footprint; arguments starting with `--`
//! take one value and are not photos.

use std::path::{Path, PathBuf};

use svm_insert::app::options::InsertOptions;
use svm_insert::prop::PropScale;

/// The value after `--name` in `args`.
pub fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// The shipped chair's shape with the material `mtl` (an OBJ `.mtl` text for its one material,
/// `wood`), written under a new folder named `name` in the temporary directory.
pub fn flat_chair(root: &Path, name: &str, mtl: &str) -> std::io::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    std::fs::copy(root.join("assets/props/chair.obj"), dir.join("chair.obj"))?;
    std::fs::write(dir.join("chair.mtl"), mtl)?;
    Ok(dir.join("chair.obj"))
}

/// The demo job, then one job per photo of `args` (see the module doc).
pub fn photo_jobs(
    root: &Path,
    args: &[String],
    chair: &Path,
    max: usize,
    at_frac: (f64, f64),
    camera_height_m: f64,
) -> Result<Vec<InsertOptions>, Box<dyn std::error::Error>> {
    let mut jobs = Vec::new();
    let mut demo = InsertOptions::new(&root.join("assets/demo/vtest.jpg"), chair);
    demo.height = PropScale::Height(1.0);
    demo.camera.objects = Some(root.join("assets/demo/vtest.objects.json"));
    jobs.push(demo);
    let mut skip_next = false;
    for a in args {
        if std::mem::take(&mut skip_next) {
            continue;
        }
        if a.starts_with("--") {
            skip_next = true;
            continue;
        }
        let p = Path::new(a);
        let photos: Vec<PathBuf> = if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|q| {
                    q.extension()
                        .is_some_and(|e| e == "jpg" || e == "png" || e == "jpeg")
                })
                .collect();
            v.sort();
            v.truncate(max);
            v
        } else {
            vec![p.to_owned()]
        };
        for photo in photos {
            let (w, h) = image::image_dimensions(&photo)?;
            let mut o = InsertOptions::new(&photo, chair);
            o.height = PropScale::Height(1.0);
            o.at = vec![(at_frac.0 * f64::from(w), at_frac.1 * f64::from(h))];
            o.camera.camera_height = Some(camera_height_m);
            jobs.push(o);
        }
    }
    Ok(jobs)
}
