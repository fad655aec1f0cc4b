//! The labelled-frames format of the development sets (`DIR/gt.json`: KITTI, York Urban), shared
//! by `bench_real` and `bench_detect --labels`.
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
}

/// Read `DIR/gt.json`.
pub fn read_frames(dir: &Path) -> Result<Vec<Frame>, String> {
    let path = dir.join("gt.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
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
