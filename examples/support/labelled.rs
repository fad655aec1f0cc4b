//! The labelled-frames format of the development sets (`DIR/gt.json`: KITTI, York Urban), shared
//! by `bench_real`, `bench_detect --labels` and (`--scale`) `bench_calibrate`.
//!
//! # Conventions
//! A list of frames: `file` (relative to `DIR`), `height` and `focal_px` (pixels), optionally
//! `horizon.{y_at_left_px, y_at_right_px}`, `camera_height_m`, and `objects` with `class`
//! (KITTI's labels: Car, Van, Pedestrian, Cyclist, …), `bbox_px` `[x1, y1, x2, y2]`, `height_m`
//! (the 3D box height) and `usable_reference`; `width` and `principal_point_px` for
//! [`ground_offsets`], which also reads KITTI's own labels (`DIR/label_2/STEM.txt`) where they are.
#![allow(dead_code)] // each benchmark reads only some of the fields

use std::path::Path;

use serde::Deserialize;
use svm_insert::objects::ObjectClass;

#[derive(Deserialize)]
pub struct Horizon {
    pub y_at_left_px: f64,
    pub y_at_right_px: f64,
}

#[derive(Deserialize)]
pub struct GtObject {
    pub class: String,
    pub bbox_px: [f64; 4],
    #[serde(default)]
    pub height_m: Option<f64>,
    #[serde(default)]
    pub usable_reference: bool,
}

#[derive(Deserialize)]
pub struct Frame {
    pub file: String,
    #[serde(default)]
    pub width: Option<f64>,
    pub height: f64,
    pub focal_px: f64,
    #[serde(default)]
    pub principal_point_px: Option<[f64; 2]>,
    #[serde(default)]
    pub horizon: Option<Horizon>,
    #[serde(default)]
    pub camera_height_m: Option<f64>,
    #[serde(default)]
    pub objects: Vec<GtObject>,
    /// `[sx, sy]`, the factors its photo was shrunk by, where [`scaled_gt`] made the frame.
    #[serde(default)]
    pub shrunk_by: Option<[f64; 2]>,
    /// `[x0, y0]`, where its photo was cut, where [`cropped_gt`] made the frame.
    #[serde(default)]
    pub cropped_at: Option<[f64; 2]>,
}

impl Frame {
    /// The frame's photo as its ground truth sees it: cut where [`cropped_gt`] made the frame,
    /// shrunk to its size where [`scaled_gt`] did, else as loaded.
    pub fn photo_of(&self, img: image::RgbImage) -> image::RgbImage {
        match (self.shrunk_by, self.cropped_at, self.width) {
            (Some(_), _, Some(w)) => shrink(&img, w, self.height),
            (_, Some(at), Some(w)) => crop(&img, at, w, self.height),
            _ => img,
        }
    }
}

/// Read `DIR/gt.json`; with `scale` (`--scale S`), the ground truth of its photos shrunk by S
/// ([`scaled_gt`]); with `crop` (`--crop C`), of their centre C ([`cropped_gt`]). Not both.
pub fn read_frames(
    dir: &Path,
    scale: Option<f64>,
    crop: Option<f64>,
) -> Result<Vec<Frame>, String> {
    let path = dir.join("gt.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let text = match (scale, crop) {
        (Some(_), Some(_)) => return Err("--scale and --crop cannot be combined".into()),
        (Some(s), None) => scaled_gt(&text, s),
        (None, Some(c)) => cropped_gt(&text, c),
        (None, None) => Ok(text),
    }
    .map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// `--scale S` (0 < S ≤ 1): the text of a `gt.json` for its photos shrunk by S, as a smaller
/// camera or a thumbnail would show them: each frame's photo is to be shrunk to
/// `round(width·S) × round(height·S)` ([`shrink`]), and its pixel quantities are scaled by the
/// factors that size gives along each axis (`width`, `height`, `focal_px`, `principal_point_px`,
/// `horizon`, the objects' `bbox_px`); metres and angles are kept, and `shrunk_by` records the
/// factors. Every frame needs `width` and `height`.
pub fn scaled_gt(text: &str, scale: f64) -> Result<String, String> {
    let size = by_fraction("--scale", scale)?;
    each_frame_resized(text, "--scale", size, |f, [w, h], [nw, nh]| {
        let (sx, sy) = (nw / w, nh / h);
        // JSON pointers: a field the frame lacks stays absent.
        let times = |f: &mut serde_json::Value, at: &str, k: f64| {
            if let Some(v) = f.pointer_mut(at) {
                if let Some(x) = v.as_f64() {
                    *v = serde_json::json!(x * k);
                }
            }
        };
        times(f, "/focal_px", sy);
        times(f, "/principal_point_px/0", sx);
        times(f, "/principal_point_px/1", sy);
        times(f, "/horizon/y_at_left_px", sy);
        times(f, "/horizon/y_at_right_px", sy);
        let n = f["objects"].as_array().map_or(0, Vec::len);
        for o in 0..n {
            for (i, k) in [sx, sy, sx, sy].into_iter().enumerate() {
                times(f, &format!("/objects/{o}/bbox_px/{i}"), k);
            }
        }
        f["shrunk_by"] = serde_json::json!([sx, sy]);
        Ok(())
    })
}

/// The new size of a photo shrunk or cut to `fraction` of each side (0 < fraction ≤ 1, checked as
/// option `name`).
fn by_fraction(name: &str, fraction: f64) -> Result<impl Fn([f64; 2]) -> [f64; 2], String> {
    if !(fraction > 0.0 && fraction <= 1.0) {
        return Err(format!("{name} {fraction} must be in (0, 1]"));
    }
    Ok(move |[w, h]: [f64; 2]| {
        [
            (w * fraction).round().max(1.0),
            (h * fraction).round().max(1.0),
        ]
    })
}

/// The frames of a `gt.json` text, each given `edit(frame, [width, height], [new width, new
/// height])` for its photo resized to `size([width, height])` (option `name`'s), then its new
/// size; the edited text.
fn each_frame_resized(
    text: &str,
    name: &str,
    size: impl Fn([f64; 2]) -> [f64; 2],
    mut edit: impl FnMut(&mut serde_json::Value, [f64; 2], [f64; 2]) -> Result<(), String>,
) -> Result<String, String> {
    let mut gt: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let frames = gt.as_array_mut().ok_or("gt.json must be a list")?;
    for f in frames {
        let (Some(w), Some(h)) = (f["width"].as_f64(), f["height"].as_f64()) else {
            return Err(format!("{name} needs each frame's width and height"));
        };
        let new = size([w, h]);
        edit(f, [w, h], new)?;
        f["width"] = serde_json::json!(new[0]);
        f["height"] = serde_json::json!(new[1]);
    }
    serde_json::to_string(&gt).map_err(|e| e.to_string())
}

/// `--crop C` (0 < C ≤ 1): the text of a `gt.json` for the centre `C` of its photos, as a zoomed
/// (cropped, telephoto) photo of the same scene: each photo is cut to
/// `round(width·C) × round(height·C)` at `cropped_at` `[x0, y0]` ([`crop`]); the focal is kept,
/// so the field of view narrows; the horizon, the principal point and the objects' boxes move by
/// the offset, objects not wholly inside are dropped, and `vfov_deg` is recomputed. Every frame
/// needs `width`, `height` and `focal_px`.
pub fn cropped_gt(text: &str, c: f64) -> Result<String, String> {
    each_frame_resized(text, "--crop", by_fraction("--crop", c)?, cut)
}

/// `--portrait`: the text of a `gt.json` for the centre 3 : 4 portrait cut of each landscape
/// photo, at its full height, as [`cropped_gt`] cuts (portrait photos stay as they are): the
/// shape most phone photos have, from the landscape development sets.
pub fn portrait_gt(text: &str) -> Result<String, String> {
    let portrait = |[w, h]: [f64; 2]| {
        if w > h {
            [(0.75 * h).round().max(1.0), h]
        } else {
            [w, h]
        }
    };
    each_frame_resized(text, "--portrait", portrait, cut)
}

/// A frame cut from `[w, h]` to its centre `[nw, nh]` (see [`cropped_gt`]).
fn cut(f: &mut serde_json::Value, [w, h]: [f64; 2], [nw, nh]: [f64; 2]) -> Result<(), String> {
    let focal = f["focal_px"]
        .as_f64()
        .ok_or("a cut needs each frame's focal_px")?;
    let (x0, y0) = (((w - nw) / 2.0).floor(), ((h - nh) / 2.0).floor());
    if let (Some(yl), Some(yr)) = (
        f.pointer("/horizon/y_at_left_px").and_then(|v| v.as_f64()),
        f.pointer("/horizon/y_at_right_px").and_then(|v| v.as_f64()),
    ) {
        let y = |x: f64| yl + (yr - yl) * x / w;
        f["horizon"] = serde_json::json!({
            "y_at_left_px": y(x0) - y0,
            "y_at_right_px": y(x0 + nw) - y0,
        });
    }
    if let Some(pp) = f["principal_point_px"]
        .as_array()
        .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]))
    {
        f["principal_point_px"] = serde_json::json!([pp[0] - x0, pp[1] - y0]);
    }
    if let Some(objects) = f["objects"].as_array() {
        let inside: Vec<serde_json::Value> = objects
            .iter()
            .filter_map(|o| {
                let b: Vec<f64> = o["bbox_px"]
                    .as_array()?
                    .iter()
                    .filter_map(|v| v.as_f64())
                    .collect();
                let b = [
                    b.first()? - x0,
                    b.get(1)? - y0,
                    b.get(2)? - x0,
                    b.get(3)? - y0,
                ];
                (b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= nw && b[3] <= nh).then(|| {
                    let mut o = o.clone();
                    o["bbox_px"] = serde_json::json!(b);
                    o
                })
            })
            .collect();
        f["objects"] = serde_json::Value::Array(inside);
    }
    f["vfov_deg"] = serde_json::json!(2.0 * (0.5 * nh / focal).atan().to_degrees());
    f["cropped_at"] = serde_json::json!([x0, y0]);
    Ok(())
}

/// The `w × h` cut of a photo at `[x0, y0]`: the photos of a [`cropped_gt`] frame.
pub fn crop(img: &image::RgbImage, at: [f64; 2], w: f64, h: f64) -> image::RgbImage {
    image::imageops::crop_imm(img, at[0] as u32, at[1] as u32, w as u32, h as u32).to_image()
}

/// A photo shrunk to `w × h` (Lanczos3): the photos of a [`scaled_gt`] frame.
pub fn shrink(img: &image::RgbImage, w: f64, h: f64) -> image::RgbImage {
    image::imageops::resize(
        img,
        w as u32,
        h as u32,
        image::imageops::FilterType::Lanczos3,
    )
}

/// The reference class of a labelled object (vans, trucks, cyclists are none).
pub fn reference_class(label: &str) -> Option<ObjectClass> {
    match label.to_ascii_lowercase().as_str() {
        "car" => Some(ObjectClass::Car),
        "pedestrian" | "person" => Some(ObjectClass::Person),
        _ => None,
    }
}

/// How far above (+) or below (−) the ground-truth ground plane each usable labelled reference
/// stands (metres), where the frame's folder has KITTI's labels (`label_2/STEM.txt`, whose 3-D box
/// gives the bottom centre in camera coordinates, y down): the plane is the one whose vanishing
/// line is the frame's `horizon` (its normal `Kᵀ l` under the frame's focal and principal point)
/// at `camera_height_m` below the camera. A reference off that plane cannot give the camera's
/// height above it to a one-plane model, whatever its box. Empty without labels, horizon,
/// camera height or principal point.
pub fn ground_offsets(dir: &Path, frame: &Frame) -> Vec<f64> {
    let (Some(hz), Some(h), Some([cx, cy]), Some(w)) = (
        &frame.horizon,
        frame.camera_height_m,
        frame.principal_point_px,
        frame.width,
    ) else {
        return Vec::new();
    };
    let Some(stem) = Path::new(&frame.file).file_stem() else {
        return Vec::new();
    };
    let labels = dir.join("label_2").join(stem).with_extension("txt");
    let Ok(text) = std::fs::read_to_string(labels) else {
        return Vec::new();
    };
    // the horizon line through (0, y_left) and (w, y_right), homogeneous
    let l = [hz.y_at_left_px - hz.y_at_right_px, w, -w * hz.y_at_left_px];
    let f = frame.focal_px;
    let n = [f * l[0], f * l[1], cx * l[0] + cy * l[1] + l[2]];
    let len = n.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sign = if n[1] < 0.0 { -1.0 } else { 1.0 };
    let down = n.map(|v| sign * v / len);
    text.lines()
        .filter_map(|line| {
            let v: Vec<&str> = line.split_whitespace().collect();
            let num = |i: usize| v.get(i).and_then(|t| t.parse::<f64>().ok());
            let bbox = [num(4)?, num(5)?, num(6)?, num(7)?];
            let usable = frame.objects.iter().any(|o| {
                o.usable_reference
                    && o.bbox_px
                        .iter()
                        .zip(&bbox)
                        .all(|(a, b)| (a - b).abs() < 0.5)
            });
            let p = [num(11)?, num(12)?, num(13)?];
            usable.then(|| h - down.iter().zip(&p).map(|(a, b)| a * b).sum::<f64>())
        })
        .collect()
}
