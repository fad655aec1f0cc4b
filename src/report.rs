//! Machine-readable results (`svm-insert/estimate@1`) and the human-readable summary.
//!
//! # Conventions
//! JSON angles are in degrees (`_deg`), lengths in metres (`_m`), image quantities in pixels
//! (`_px`); conventions as in [`crate::camera`]. Values that cannot be computed are `null`.

use serde::Serialize;

use crate::estimate::{Estimate, Method};
use crate::objects::Object;

/// Schema tag of the estimate JSON.
pub const ESTIMATE_SCHEMA: &str = "svm-insert/estimate@1";

#[derive(Debug, Clone, Serialize)]
pub struct ImageInfo {
    pub path: String,
    pub width: u32,
    pub height: u32,
}

#[derive(Debug, Clone, Serialize)]
pub struct HorizonJson {
    pub y_at_left_px: f64,
    pub y_at_right_px: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SourcesJson {
    pub horizon: &'static str,
    pub focal: &'static str,
    pub height: &'static str,
}

#[derive(Debug, Clone, Serialize)]
pub struct CameraJson {
    pub focal_px: f64,
    pub vfov_deg: f64,
    pub principal_point_px: [f64; 2],
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub horizon: HorizonJson,
    pub height_m: f64,
    pub height_sigma_m: f64,
    pub sources: SourcesJson,
    pub pitch_sigma_deg: f64,
    pub focal_sigma_px: f64,
    pub focal_35mm: f64,
    pub method: Method,
}

#[derive(Debug, Clone, Serialize)]
pub struct ObjectJson {
    pub class: &'static str,
    pub bbox_px: [f64; 4],
    pub score: Option<f64>,
    pub height_m: f64,
    pub height_sigma_m: f64,
    pub inlier: bool,
    pub reprojected_top_px: f64,
    pub residual_px: f64,
    pub inlier_prob: f64,
    pub distance_m: f64,
    pub usable: bool,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub reason: String,
    pub keypoints: Option<Vec<[f64; 3]>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EstimateJson {
    pub schema: &'static str,
    pub image: ImageInfo,
    pub camera: CameraJson,
    pub objects: Vec<ObjectJson>,
}

impl EstimateJson {
    /// Build the JSON document of an estimate.
    pub fn new(image: ImageInfo, objects: &[Object], e: &Estimate) -> Self {
        let c = &e.camera.camera;
        let line = c.horizon_line();
        let camera = CameraJson {
            focal_px: c.focal_px,
            vfov_deg: c.vfov().to_degrees(),
            principal_point_px: [c.principal_point.x, c.principal_point.y],
            pitch_deg: c.pitch.to_degrees(),
            roll_deg: c.roll.to_degrees(),
            horizon: HorizonJson {
                y_at_left_px: line.y_at_left,
                y_at_right_px: line.y_at_right,
            },
            height_m: c.height_m,
            height_sigma_m: e.camera.height_sigma_m,
            sources: SourcesJson {
                horizon: e.camera.horizon_source.name(),
                focal: e.camera.focal_source.name(),
                height: e.camera.height_source.name(),
            },
            pitch_sigma_deg: e.camera.pitch_sigma.to_degrees(),
            focal_sigma_px: e.camera.focal_sigma_px,
            focal_35mm: c.focal_35mm(),
            method: e.method,
        };
        let objects = objects
            .iter()
            .zip(&e.objects)
            .map(|(o, r)| ObjectJson {
                class: o.class.name(),
                bbox_px: o.bbox,
                score: o.score,
                height_m: r.height_m,
                height_sigma_m: r.height_sigma_m,
                inlier: r.inlier,
                reprojected_top_px: r.reprojected_top_px,
                residual_px: r.residual_px,
                inlier_prob: r.inlier_prob,
                distance_m: r.distance_m,
                usable: o.usable,
                reason: o.reason.clone(),
                keypoints: o.keypoints.clone(),
            })
            .collect();
        Self {
            schema: ESTIMATE_SCHEMA,
            image,
            camera,
            objects,
        }
    }

    /// Pretty JSON text (non-finite numbers become `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// A short human-readable summary.
    pub fn summary(&self) -> String {
        let c = &self.camera;
        let mut s = format!(
            "{} ({}×{})\ncamera: height {:.2} ± {:.2} m [{}], pitch {:+.1}° ± {:.1}° [{}], roll {:+.1}°, \
             vfov {:.1}° (f = {:.0} px, {:.0} mm equiv.) [{}], horizon y {:.0}…{:.0} px  (method {})\n",
            self.image.path,
            self.image.width,
            self.image.height,
            c.height_m,
            c.height_sigma_m,
            c.sources.height,
            c.pitch_deg,
            c.pitch_sigma_deg,
            c.sources.horizon,
            c.roll_deg,
            c.vfov_deg,
            c.focal_px,
            c.focal_35mm,
            c.sources.focal,
            c.horizon.y_at_left_px,
            c.horizon.y_at_right_px,
            c.method.name(),
        );
        for (i, o) in self.objects.iter().enumerate() {
            let status = if !o.usable {
                format!("not used: {}", o.reason)
            } else if o.inlier {
                "inlier".to_string()
            } else {
                format!("outlier (p_inlier {:.2})", o.inlier_prob)
            };
            s.push_str(&format!(
                "  #{i:<2} {:<6} box [{:.0}, {:.0}, {:.0}, {:.0}]  height {} m  at {} m  top residual {} px  {status}\n",
                o.class,
                o.bbox_px[0],
                o.bbox_px[1],
                o.bbox_px[2],
                o.bbox_px[3],
                fmt_opt(o.height_m, 2),
                fmt_opt(o.distance_m, 1),
                fmt_opt(o.residual_px, 1),
            ));
        }
        s
    }
}

fn fmt_opt(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "—".into()
    }
}
