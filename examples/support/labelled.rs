//! The labelled-frames format of the development sets (`DIR/gt.json`: KITTI, York Urban), shared
//! by `bench_real` and `bench_detect --labels`.
//!
//! # Conventions
//! A list of frames: `file` (relative to `DIR`), `height` and `focal_px` (pixels), optionally
//! `horizon.{y_at_left_px, y_at_right_px}`, `camera_height_m`, and `objects` with `class`
//! (KITTI's labels: Car, Van, Pedestrian, Cyclist, …), `bbox_px` `[x1, y1, x2, y2]`, `height_m`
//! (the 3D box height) and `usable_reference`.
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
    pub height: f64,
    pub focal_px: f64,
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
