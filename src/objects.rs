//! Scale-reference objects (people and cars) and the objects-file formats.
//!
//! # Conventions
//! Boxes are `[x1, y1, x2, y2]` in pixels (x right, y down, origin top-left; see [`crate::camera`]),
//! `x1 < x2`, `y1 < y2`: `y1` is the box top (`v_t`), `y2` its bottom (`v_b`). Keypoints are the 17
//! COCO keypoints as `[x, y, score]`.
//!
//! Two file formats are read by [`parse_objects`]:
//! * a plain list: `[{"class": "person", "bbox": [x1, y1, x2, y2], "score": 0.9}, …]` (`bbox_px` is
//!   accepted as a synonym of `bbox`; `keypoints` and `usable` are optional);
//! * a COCO annotation file for one image: `{"annotations": [{"bbox": [x, y, w, h],
//!   "category_id": 1}, …]}` (category 1 = person, 3 = car; other categories are ignored), or a
//!   bare list of such annotations.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// COCO category id of a person.
const COCO_PERSON: u64 = 1;
/// COCO category id of a car.
const COCO_CAR: u64 = 3;
/// Number of COCO person keypoints.
pub const COCO_KEYPOINTS: usize = 17;

/// Box-edge noise: the σ (pixels) of a box's top edge (`v_t`) and of its bottom edge (`v_b`),
/// which a detector knows apart (NanoDet-m's edge distributions: an edge hidden behind an occluder
/// or blurred by motion is flatter than a clear one). In files it is either one number (both
/// edges) or `{"top": σ_t, "bottom": σ_b}`; it is written as one number when the two are equal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(into = "EdgeNoiseRepr")]
pub struct EdgeNoise {
    /// σ of the top edge (pixels).
    pub top: f64,
    /// σ of the bottom edge (pixels).
    pub bottom: f64,
}

impl EdgeNoise {
    /// The same σ for both edges.
    pub fn both(sigma: f64) -> Self {
        Self {
            top: sigma,
            bottom: sigma,
        }
    }

    /// Both σ finite and ≥ 0.
    pub fn is_valid(&self) -> bool {
        [self.top, self.bottom]
            .iter()
            .all(|s| s.is_finite() && *s >= 0.0)
    }

    /// Valid, and not both zero.
    pub fn is_informative(&self) -> bool {
        self.is_valid() && self.top.max(self.bottom) > 0.0
    }

    /// Edge by edge, the larger σ.
    pub fn max(self, other: Self) -> Self {
        Self {
            top: self.top.max(other.top),
            bottom: self.bottom.max(other.bottom),
        }
    }
}

impl<'de> Deserialize<'de> for EdgeNoise {
    /// Either form of [`EdgeNoiseRepr`], with a message that says what is expected (serde's own
    /// names the private enum).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        EdgeNoiseRepr::deserialize(d).map(Self::from).map_err(|_| {
            serde::de::Error::custom(
                "box_noise_px must be a number of pixels or {\"top\": px, \"bottom\": px}",
            )
        })
    }
}

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum EdgeNoiseRepr {
    Both(f64),
    Edges { top: f64, bottom: f64 },
}

impl From<EdgeNoiseRepr> for EdgeNoise {
    fn from(r: EdgeNoiseRepr) -> Self {
        match r {
            EdgeNoiseRepr::Both(s) => Self::both(s),
            EdgeNoiseRepr::Edges { top, bottom } => Self { top, bottom },
        }
    }
}

impl From<EdgeNoise> for EdgeNoiseRepr {
    fn from(n: EdgeNoise) -> Self {
        if n.top == n.bottom {
            Self::Both(n.top)
        } else {
            Self::Edges {
                top: n.top,
                bottom: n.bottom,
            }
        }
    }
}

/// Errors reading objects.
#[derive(Debug, Error)]
pub enum ObjectsError {
    #[error("objects file is not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("objects file: {0}")]
    Format(String),
    #[error("object {index}: {why}")]
    BadObject { index: usize, why: String },
}

/// Classes of scale references.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectClass {
    Person,
    Car,
}

impl ObjectClass {
    /// Lower-case name, as in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            ObjectClass::Person => "person",
            ObjectClass::Car => "car",
        }
    }
}

impl std::str::FromStr for ObjectClass {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "person" | "people" | "pedestrian" => Ok(ObjectClass::Person),
            "car" | "cars" => Ok(ObjectClass::Car),
            other => Err(format!(
                "unknown object class {other:?} (expected person or car)"
            )),
        }
    }
}

/// One detected (or annotated) object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    pub class: ObjectClass,
    /// `[x1, y1, x2, y2]`, pixels.
    #[serde(rename = "bbox_px")]
    pub bbox: [f64; 4],
    /// Detector confidence in `[0, 1]`, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    /// 17 COCO keypoints `[x, y, score]`, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keypoints: Option<Vec<[f64; 3]>>,
    /// Height of the visible pose over the standing height (1 for an upright person; ≈0.6 for a
    /// sitting one), from keypoints. The height prior applies to the upright height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upright_ratio: Option<f64>,
    /// Whether the object may serve as a ground-standing scale reference.
    #[serde(default = "default_true")]
    pub usable: bool,
    /// Why it is not usable (or a note), empty otherwise.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    /// Whether its ground contact (a person's feet) is in view, so that a prop can stand beside
    /// it even when it is no scale reference (too small, head cut off, an outlier of the height
    /// model). True unless a detector saw otherwise.
    #[serde(default = "default_true", skip_serializing_if = "is_true")]
    pub feet_visible: bool,
    /// Box-edge noise (σ of the top and of the bottom edge, pixels; one number for both) added
    /// in quadrature to the estimator's relative term: a detector's own localisation error
    /// ([`crate::detect::Detection::box_noise_px`]); `None`: the relative term only (boxes drawn
    /// or labelled by hand).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_noise_px: Option<EdgeNoise>,
}

fn is_true(b: &bool) -> bool {
    *b
}

fn default_true() -> bool {
    true
}

impl Object {
    /// A usable object with just a class and a box.
    pub fn new(class: ObjectClass, bbox: [f64; 4]) -> Self {
        Self {
            class,
            bbox,
            score: None,
            keypoints: None,
            upright_ratio: None,
            usable: true,
            reason: String::new(),
            feet_visible: true,
            box_noise_px: None,
        }
    }

    /// Box top row.
    pub fn top(&self) -> f64 {
        self.bbox[1]
    }
    /// Box bottom row.
    pub fn bottom(&self) -> f64 {
        self.bbox[3]
    }
    /// Box centre column.
    pub fn centre_x(&self) -> f64 {
        0.5 * (self.bbox[0] + self.bbox[2])
    }
    /// Box height in pixels.
    pub fn box_height(&self) -> f64 {
        self.bbox[3] - self.bbox[1]
    }

    /// Check the box is well formed and inside a `width × height` image (with a tolerance of one
    /// pixel for rounding).
    pub fn validate(&self, width: f64, height: f64) -> Result<(), String> {
        let [x1, y1, x2, y2] = self.bbox;
        if !self.bbox.iter().all(|v| v.is_finite()) {
            return Err("box has a non-finite coordinate".into());
        }
        if x2 <= x1 || y2 <= y1 {
            return Err(format!("box [{x1}, {y1}, {x2}, {y2}] is empty or inverted"));
        }
        const TOL: f64 = 1.0;
        if x1 < -TOL || y1 < -TOL || x2 > width + TOL || y2 > height + TOL {
            return Err(format!(
                "box [{x1}, {y1}, {x2}, {y2}] lies outside the {width}×{height} image"
            ));
        }
        if let Some(s) = self.score {
            if !(0.0..=1.0).contains(&s) {
                return Err(format!("score {s} is not in [0, 1]"));
            }
        }
        if let Some(k) = &self.keypoints {
            if k.len() != COCO_KEYPOINTS {
                return Err(format!("{} keypoints, expected {COCO_KEYPOINTS}", k.len()));
            }
        }
        if let Some(r) = self.upright_ratio {
            if !(r.is_finite() && r > 0.0 && r <= 1.5) {
                return Err(format!("upright ratio {r} is not in (0, 1.5]"));
            }
        }
        if let Some(n) = self.box_noise_px {
            if !n.is_valid() {
                return Err(format!(
                    "box noise (top {} px, bottom {} px) is not finite and ≥ 0",
                    n.top, n.bottom
                ));
            }
        }
        Ok(())
    }
}

#[derive(Deserialize)]
struct PlainObject {
    class: String,
    #[serde(alias = "bbox_px")]
    bbox: [f64; 4],
    #[serde(default)]
    score: Option<f64>,
    #[serde(default)]
    keypoints: Option<Vec<[f64; 3]>>,
    #[serde(default)]
    upright_ratio: Option<f64>,
    #[serde(default = "default_true")]
    usable: bool,
    #[serde(default = "default_true")]
    feet_visible: bool,
    #[serde(default)]
    reason: String,
    #[serde(default)]
    box_noise_px: Option<EdgeNoise>,
}

#[derive(Deserialize)]
struct CocoAnnotation {
    bbox: [f64; 4],
    category_id: u64,
    #[serde(default)]
    score: Option<f64>,
    #[serde(default)]
    keypoints: Option<Vec<f64>>,
}

/// Parse an objects file (plain list or COCO, see the module doc) and validate every box against
/// the image size.
pub fn parse_objects(text: &str, width: f64, height: f64) -> Result<Vec<Object>, ObjectsError> {
    let value: serde_json::Value = serde_json::from_str(text)?;
    let objects = match &value {
        serde_json::Value::Array(items) if items.iter().all(|v| v.get("class").is_some()) => {
            plain(items)?
        }
        serde_json::Value::Array(items) => coco(items)?,
        serde_json::Value::Object(map) => match (map.get("annotations"), map.get("objects")) {
            (Some(serde_json::Value::Array(items)), _) => coco(items)?,
            (_, Some(serde_json::Value::Array(items))) => plain(items)?,
            _ => return Err(ObjectsError::Format(
                "expected a list of objects, an \"objects\" list or a COCO \"annotations\" list"
                    .into(),
            )),
        },
        _ => {
            return Err(ObjectsError::Format(
                "expected a JSON list of objects or a COCO annotation file".into(),
            ))
        }
    };
    for (index, o) in objects.iter().enumerate() {
        o.validate(width, height)
            .map_err(|why| ObjectsError::BadObject { index, why })?;
    }
    Ok(objects)
}

fn plain(items: &[serde_json::Value]) -> Result<Vec<Object>, ObjectsError> {
    items
        .iter()
        .enumerate()
        .map(|(index, v)| {
            let p: PlainObject =
                serde_json::from_value(v.clone()).map_err(|e| ObjectsError::BadObject {
                    index,
                    why: e.to_string(),
                })?;
            let class = p
                .class
                .parse()
                .map_err(|why| ObjectsError::BadObject { index, why })?;
            Ok(Object {
                class,
                bbox: p.bbox,
                score: p.score,
                keypoints: p.keypoints,
                upright_ratio: p.upright_ratio,
                usable: p.usable,
                reason: p.reason,
                feet_visible: p.feet_visible,
                box_noise_px: p.box_noise_px,
            })
        })
        .collect()
}

fn coco(items: &[serde_json::Value]) -> Result<Vec<Object>, ObjectsError> {
    let mut out = Vec::new();
    for (index, v) in items.iter().enumerate() {
        let a: CocoAnnotation =
            serde_json::from_value(v.clone()).map_err(|e| ObjectsError::BadObject {
                index,
                why: e.to_string(),
            })?;
        let class = match a.category_id {
            COCO_PERSON => ObjectClass::Person,
            COCO_CAR => ObjectClass::Car,
            _ => continue,
        };
        let [x, y, w, h] = a.bbox;
        let keypoints = match a.keypoints {
            Some(k) if k.len() == 3 * COCO_KEYPOINTS => {
                Some(k.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
            }
            Some(k) if k.is_empty() => None,
            Some(k) => {
                return Err(ObjectsError::BadObject {
                    index,
                    why: format!(
                        "{} keypoint values, expected {}",
                        k.len(),
                        3 * COCO_KEYPOINTS
                    ),
                })
            }
            None => None,
        };
        let mut o = Object::new(class, [x, y, x + w, y + h]);
        o.score = a.score;
        o.keypoints = keypoints;
        out.push(o);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_list() {
        let t = r#"[{"class":"person","bbox":[10,20,30,100],"score":0.9},
                    {"class":"car","bbox_px":[100,50,300,140]}]"#;
        let o = parse_objects(t, 640.0, 480.0).unwrap();
        assert_eq!(o.len(), 2);
        assert_eq!(o[0].class, ObjectClass::Person);
        assert_eq!(o[1].class, ObjectClass::Car);
        assert_eq!(o[1].bbox, [100.0, 50.0, 300.0, 140.0]);
        assert_eq!(o[0].score, Some(0.9));
    }

    #[test]
    fn coco_file() {
        let t = r#"{"images":[{"id":1}],"annotations":[
            {"bbox":[10,20,20,80],"category_id":1},
            {"bbox":[5,5,5,5],"category_id":18},
            {"bbox":[100,50,200,90],"category_id":3}]}"#;
        let o = parse_objects(t, 640.0, 480.0).unwrap();
        assert_eq!(o.len(), 2);
        assert_eq!(o[0].bbox, [10.0, 20.0, 30.0, 100.0]);
        assert_eq!(o[1].class, ObjectClass::Car);
    }

    #[test]
    fn bad_inputs() {
        assert!(parse_objects("not json", 640.0, 480.0).is_err());
        assert!(parse_objects("{}", 640.0, 480.0).is_err());
        let outside = r#"[{"class":"person","bbox":[10,20,30,1000]}]"#;
        let e = parse_objects(outside, 640.0, 480.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside"), "{e}");
        let inverted = r#"[{"class":"person","bbox":[30,20,10,100]}]"#;
        assert!(parse_objects(inverted, 640.0, 480.0).is_err());
        let unknown = r#"[{"class":"dog","bbox":[10,20,30,100]}]"#;
        assert!(parse_objects(unknown, 640.0, 480.0).is_err());
    }

    #[test]
    fn box_noise_is_one_number_or_one_per_edge() {
        let t = r#"[{"class":"car","bbox":[10,20,50,40],"box_noise_px":3.5},
            {"class":"car","bbox":[60,20,90,40],"box_noise_px":{"top":2.0,"bottom":6.0}},
            {"class":"car","bbox":[100,20,130,40]}]"#;
        let o = parse_objects(t, 640.0, 480.0).unwrap();
        assert_eq!(o[0].box_noise_px, Some(EdgeNoise::both(3.5)));
        let edges = EdgeNoise {
            top: 2.0,
            bottom: 6.0,
        };
        assert_eq!(o[1].box_noise_px, Some(edges));
        assert_eq!(o[2].box_noise_px, None);
        // written back: one number where the two agree, else both, and read the same
        let json = serde_json::to_string(&o).unwrap();
        assert!(json.contains(r#""box_noise_px":3.5"#), "{json}");
        assert!(
            json.contains(r#""box_noise_px":{"top":2.0,"bottom":6.0}"#),
            "{json}"
        );
        assert_eq!(parse_objects(&json, 640.0, 480.0).unwrap(), o);
        // a bad σ on either edge is refused
        for bad in [
            r#"{"top":-1.0,"bottom":2.0}"#,
            r#"{"top":1.0}"#,
            r#""wide""#,
        ] {
            let t = format!(r#"[{{"class":"car","bbox":[10,20,50,40],"box_noise_px":{bad}}}]"#);
            assert!(parse_objects(&t, 640.0, 480.0).is_err(), "{bad}");
        }
    }
}
