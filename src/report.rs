//! Machine-readable results (`svm-insert/estimate@1`) and the human-readable summary.
//!
//! # Conventions
//! JSON angles are in degrees (`_deg`), lengths in metres (`_m`), image quantities in pixels
//! (`_px`); conventions as in [`crate::camera`]. Values that cannot be computed are `null`.

use serde::{Deserialize, Serialize};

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

impl From<crate::camera::HorizonLine> for HorizonJson {
    fn from(l: crate::camera::HorizonLine) -> Self {
        Self {
            y_at_left_px: l.y_at_left,
            y_at_right_px: l.y_at_right,
        }
    }
}

impl HorizonJson {
    /// The line it describes.
    pub fn line(&self) -> crate::camera::HorizonLine {
        crate::camera::HorizonLine {
            y_at_left: self.y_at_left_px,
            y_at_right: self.y_at_right_px,
        }
    }
}

/// What decided each camera value: `user`, `vanishing-points`, `exif`, `objects` (the estimation
/// method, from the people and cars), `prior`.
#[derive(Debug, Clone, Serialize)]
pub struct SourcesJson {
    /// The horizon and the pitch.
    pub horizon: &'static str,
    pub focal: &'static str,
    pub height: &'static str,
    /// The roll (the calibration's, or `objects` where the boxes refined it; absent where no
    /// calibration ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roll: Option<&'static str>,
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
    /// The estimation method that ran; it decided the values whose source is `objects`.
    pub method: Method,
    /// The level horizon: the lines' level, where the horizon above is the ground plane's
    /// (`crate::estimate::level_horizon`; absent where no calibration ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub level: Option<LevelJson>,
}

/// The level horizon (`camera.level`): pitch and roll of the horizontal plane through the camera
/// and its horizon line, where `camera.pitch_deg`, `roll_deg` and `horizon` are the ground
/// plane's (they differ by the ground's slope).
#[derive(Debug, Clone, Serialize)]
pub struct LevelJson {
    pub pitch_deg: f64,
    pub pitch_sigma_deg: f64,
    pub roll_deg: f64,
    pub horizon: HorizonJson,
}

impl LevelJson {
    pub fn new(l: &crate::estimate::LevelHorizon) -> Self {
        Self {
            pitch_deg: l.pitch.to_degrees(),
            pitch_sigma_deg: l.pitch_sigma.to_degrees(),
            roll_deg: l.roll.to_degrees(),
            horizon: l.line.into(),
        }
    }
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
    /// The light the props were rendered with (main command only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lighting: Option<LightingJson>,
    /// Where each prop stands (main command only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placements: Option<Vec<PlacementJson>>,
}

/// The sun's direction and strength (`lighting.sun`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SunJson {
    /// Degrees: 0 behind the camera, 90 on its left (the renderer's convention).
    pub azimuth_deg: f64,
    /// Degrees above the ground plane.
    pub elevation_deg: f64,
    /// Linear sun irradiance on a surface facing it (the renderer's and Blender's sun strength).
    pub irradiance: f32,
}

/// The light of a run (`lighting`): where it came from (`source`: `shadows` — measured from the
/// photo's cast shadows, `user` — `--sun-*` options, `default` — no sun found, sky light only),
/// the sun (`null` without one) and the shadows' look.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightingJson {
    pub source: String,
    pub sun: Option<SunJson>,
    /// Shadow edge hardness 0 (soft) … 1 (crisp); `softness` = 1 − hardness, the renderer's.
    pub hardness: f32,
    pub softness: f32,
    /// Opacity of a full sun shadow on the ground.
    pub shadow_density: f32,
    /// The shadow's colour relative to its darkness (linear RGB; bluer for sky-lit shadows).
    pub shadow_tint: [f32; 3],
    /// Sky (ambient) light, linear RGB.
    pub sky: [f32; 3],
    /// Strength of the contact shadow under the props.
    pub contact_strength: f32,
    /// Albedo of the ground around the props (linear RGB; the light it bounces onto them).
    pub ground_albedo: [f32; 3],
    /// The props' ambient light: the photo's sky and ground as a light probe, nine radiance
    /// coefficients of the real spherical harmonics of order ≤ 2 (linear RGB each; world y up;
    /// order `1; y, z, x; xy, yz, 3y² − 1, xz, x² − z²`, `lighting::environment`); absent: two
    /// uniform hemispheres, `sky` above and the sunlit ground below.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ambient_sh: Option<crate::lighting::environment::Sh9>,
    /// The photo's exposure gain on the props' radiance (1 = none; `lighting::exposure`).
    #[serde(default = "unit_gain")]
    pub exposure: f32,
    /// The photo's white-balance gains on the props' radiance (linear RGB, luminance 1).
    #[serde(default = "unit_gains")]
    pub white_balance: [f32; 3],
    /// What decided the light, in words (e.g. why no sun was found).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

fn unit_gain() -> f32 {
    1.0
}

fn unit_gains() -> [f32; 3] {
    [1.0; 3]
}

/// One placed prop (`placements[]`): the world position of its footprint's centre (metres; x
/// right, y up, +z behind the camera, ground y = 0), its turn about the vertical (degrees, as in
/// `prop::model_matrix`: positive turns the prop's front, its +z, toward +x; 0 faces a camera
/// straight ahead of it) and the uniform scale applied to the prop file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlacementJson {
    pub position_m: [f64; 3],
    pub yaw_deg: f64,
    pub scale: f64,
}

/// What a run's JSON holds to reproduce it: the lighting and the placements.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RunJson {
    pub lighting: LightingJson,
    pub placements: Vec<PlacementJson>,
}

impl RunJson {
    /// Read the lighting and placements back from a run's JSON (`--json`, `camera.json`).
    pub fn parse(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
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
            horizon: line.into(),
            height_m: c.height_m,
            height_sigma_m: e.camera.height_sigma_m,
            sources: SourcesJson {
                horizon: e.camera.horizon_source.name(),
                focal: e.camera.focal_source.name(),
                height: e.camera.height_source.name(),
                roll: None,
            },
            pitch_sigma_deg: e.camera.pitch_sigma.to_degrees(),
            focal_sigma_px: e.camera.focal_sigma_px,
            focal_35mm: c.focal_35mm(),
            method: e.method,
            level: None,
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
            lighting: None,
            placements: None,
        }
    }

    /// Pretty JSON text (non-finite numbers become `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// A short human-readable summary. Each value is followed by what decided it in brackets;
    /// the estimation method is named only beside the values it decided (source `objects`), so a
    /// camera the user, the photo's lines or the priors fixed names no method.
    pub fn summary(&self) -> String {
        let c = &self.camera;
        let src = |s: &str| {
            if s == "objects" {
                format!("[objects, method {}]", c.method.name())
            } else {
                format!("[{s}]")
            }
        };
        let roll = c
            .sources
            .roll
            .map(|r| format!(" {}", src(r)))
            .unwrap_or_default();
        let mut s = format!(
            "{} ({}×{})\ncamera: height {:.2} ± {:.2} m {}, pitch {:+.1}° ± {:.1}° {}, roll {:+.1}°{roll}, \
             vfov {:.1}° (f = {:.0} px, {:.0} mm equiv.) {}, horizon y {:.0}…{:.0} px\n",
            self.image.path,
            self.image.width,
            self.image.height,
            c.height_m,
            c.height_sigma_m,
            src(c.sources.height),
            c.pitch_deg,
            c.pitch_sigma_deg,
            src(c.sources.horizon),
            c.roll_deg,
            c.vfov_deg,
            c.focal_px,
            c.focal_35mm,
            src(c.sources.focal),
            c.horizon.y_at_left_px,
            c.horizon.y_at_right_px,
        );
        if let Some(l) = &c.level {
            let apart = crate::estimate::lines_apart_px(&l.horizon.line(), &c.horizon.line());
            if apart >= crate::estimate::LEVEL_SHOWN_PX {
                s.push_str(&format!(
                    "level: pitch {:+.1}° ± {:.1}°, roll {:+.1}°, horizon y {:.0}…{:.0} px (the \
                     lines' level; the horizon above is the ground plane's, which the people \
                     and cars stand on)\n",
                    l.pitch_deg,
                    l.pitch_sigma_deg,
                    l.roll_deg,
                    l.horizon.y_at_left_px,
                    l.horizon.y_at_right_px,
                ));
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::estimate::{estimate, CameraKnowledge, EstimateOptions, Knowledge, Source};
    use crate::objects::ObjectClass;
    use glam::DVec3;

    fn summary_for(height: Knowledge) -> String {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
        let cam = Camera::new(640.0, 480.0, f, 0.05, 0.0, 1.6).unwrap();
        let objs: Vec<Object> = [-5.0, -8.0]
            .iter()
            .map(|&z| {
                let foot = cam.project(DVec3::new(0.5, 0.0, z)).unwrap();
                let head = cam.project(DVec3::new(0.5, 1.7, z)).unwrap();
                Object::new(
                    ObjectClass::Person,
                    [foot.x - 20.0, head.y, foot.x + 20.0, foot.y],
                )
            })
            .collect();
        let fixed = |v| Knowledge::Fixed {
            value: v,
            source: Source::User,
        };
        let known = CameraKnowledge {
            pitch: fixed(0.05),
            focal_px: fixed(f),
            height_m: height,
            ..Default::default()
        };
        let e = estimate(640.0, 480.0, &objs, &known, &EstimateOptions::default()).unwrap();
        let image = ImageInfo {
            path: "p.jpg".into(),
            width: 640,
            height: 480,
        };
        let mut j = EstimateJson::new(image, &objs, &e);
        j.camera.sources.roll = Some("user");
        j.summary()
    }

    /// Issue 19.3: every value says what decided it; the method only beside what it decided.
    #[test]
    fn the_summary_names_each_source_and_the_method_only_where_it_decided() {
        let measured = summary_for(Knowledge::Unknown);
        assert!(measured.contains("m [objects, method map]"), "{measured}");
        assert!(measured.contains("[user]"), "{measured}");
        assert!(measured.contains("roll +0.0° [user]"), "{measured}");
        let given = summary_for(Knowledge::Fixed {
            value: 1.6,
            source: Source::User,
        });
        assert!(!given.contains("method"), "{given}");
        let first_line = given.lines().nth(1).unwrap();
        assert_eq!(first_line.matches("[user]").count(), 4, "{given}");
    }
}
