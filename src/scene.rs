//! Placement of props on the ground plane, beside the people in the photo or at given points.
//!
//! # Conventions
//! World frame of [`crate::camera`]: `x` right, `y` up, ground `y = 0`, the camera at
//! `(0, h_cam, 0)` looking along `−z` at zero pitch. A prop is described by its bounding cylinder
//! (radius and height, metres) after scaling; its *front* is its own `+z` axis and `yaw` turns it
//! about `+y` (counter-clockwise seen from above), so yaw 0 faces a camera straight ahead of it.

use glam::{DVec2, DVec3};
use thiserror::Error;

use crate::camera::Camera;
use crate::objects::{Object, ObjectClass};
use crate::verticals::{nearer_crossing, Vertical};

/// Clearance between a person's side and the prop's bounding cylinder (metres).
const SIDE_GAP_M: f64 = 0.15;
/// Half-width of a person seen from the front (metres), when the box does not say better:
/// about half the shoulder breadth of an adult (≈ 0.45 m shoulders).
const PERSON_HALF_WIDTH_M: f64 = 0.25;
/// People whose box comes closer than this to the image border (fraction of the image's shorter
/// side) are cut off or about to be: skipped as anchors.
const BORDER_MARGIN_FRAC: f64 = 0.01;
/// A prop's image box must stay this far inside the frame (pixels).
const FRAME_MARGIN_PX: f64 = 2.0;
/// Two people overlap when their boxes' intersection exceeds this fraction of the smaller box.
const OVERLAP_FRAC: f64 = 0.15;
/// Default turn of the prop away from facing the camera: a three-quarter view (degrees).
pub const DEFAULT_THREE_QUARTER_DEG: f64 = 35.0;
/// Farther side offsets tried when the nearest one collides (multiples of the first offset).
const OFFSET_STEPS: [f64; 3] = [1.0, 1.6, 2.4];

/// Errors of placement.
#[derive(Debug, Error)]
pub enum SceneError {
    #[error("--at {x},{y}: the point is not on the ground in front of the camera (at or above the horizon)")]
    AtAboveHorizon { x: f64, y: f64 },
    #[error("--at {x},{y}: the point is outside the image")]
    AtOutside { x: f64, y: f64 },
    #[error("invalid prop size: radius {radius} m, height {height} m")]
    BadProp { radius: f64, height: f64 },
    #[error(
        "--at: every point given ({count}) puts the prop behind a nearer upright outline (a pole \
         or post crossing it); choose other points"
    )]
    BehindUpright { count: usize },
}

/// Which people get a prop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlaceMode {
    /// One beside each usable person.
    #[default]
    All,
    /// Only beside the largest (nearest) usable person.
    Largest,
    /// Beside the N largest usable people.
    Count(usize),
}

impl std::str::FromStr for PlaceMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "all" => Ok(PlaceMode::All),
            "largest" => Ok(PlaceMode::Largest),
            n => match n.parse::<usize>() {
                Ok(k) if k > 0 => Ok(PlaceMode::Count(k)),
                _ => Err(format!(
                    "--place {n:?}: expected all, largest or a positive count"
                )),
            },
        }
    }
}

/// The size of a prop for placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropSize {
    /// Radius of its bounding cylinder about the vertical axis (metres).
    pub radius: f64,
    /// Height (metres).
    pub height: f64,
}

/// One placed prop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Ground point (world, `y = 0`).
    pub position: DVec3,
    /// Yaw about `+y`, radians.
    pub yaw: f64,
    /// The person it stands beside, if any.
    pub anchor: Option<usize>,
    /// Image box of its bounding cylinder `[x1, y1, x2, y2]`.
    pub image_box: [f64; 4],
}

/// The outcome of placement: the props and a note per person skipped.
#[derive(Debug, Clone, Default)]
pub struct Layout {
    pub placements: Vec<Placement>,
    pub notes: Vec<String>,
}

/// Yaw that turns a prop at `position` to face the camera, plus `extra` (radians).
pub fn facing_camera_yaw(position: DVec3, extra: f64) -> f64 {
    (-position.x).atan2(-position.z) + extra
}

/// Image box of a prop's bounding cylinder at a ground point.
fn image_box(camera: &Camera, at: DVec3, size: PropSize) -> Option<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for &(dx, dz) in &[(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        for &y in &[0.0, size.height] {
            let p = camera
                .project(at + DVec3::new(dx * size.radius, y, dz * size.radius))
                .ok()?;
            b[0] = b[0].min(p.x);
            b[1] = b[1].min(p.y);
            b[2] = b[2].max(p.x);
            b[3] = b[3].max(p.y);
        }
    }
    Some(b)
}

fn overlap(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    w * h
}

fn area(a: &[f64; 4]) -> f64 {
    (a[2] - a[0]).max(0.0) * (a[3] - a[1]).max(0.0)
}

fn inside_frame(camera: &Camera, b: &[f64; 4]) -> bool {
    b[0] >= FRAME_MARGIN_PX
        && b[1] >= FRAME_MARGIN_PX
        && b[2] <= camera.width - FRAME_MARGIN_PX
        && b[3] <= camera.height - FRAME_MARGIN_PX
}

/// Place props beside people. `usable[i]` says whether object `i` may anchor a prop (a person
/// whose feet are in view, whether or not they are a scale reference); only people anchor props;
/// every object's box is kept clear.
pub fn place_beside_people(
    camera: &Camera,
    objects: &[Object],
    usable: &[bool],
    size: PropSize,
    mode: PlaceMode,
    extra_yaw: f64,
) -> Result<Layout, SceneError> {
    place_beside_people_clear_of(camera, objects, usable, size, mode, extra_yaw, &[])
}

/// [`place_beside_people`], never where a nearer upright outline (a pole) crosses the prop's box.
pub fn place_beside_people_clear_of(
    camera: &Camera,
    objects: &[Object],
    usable: &[bool],
    size: PropSize,
    mode: PlaceMode,
    extra_yaw: f64,
    verticals: &[Vertical],
) -> Result<Layout, SceneError> {
    check_size(size)?;
    let mut layout = Layout::default();
    let margin = BORDER_MARGIN_FRAC * camera.width.min(camera.height);
    let mut anchors: Vec<usize> = Vec::new();
    for (i, o) in objects.iter().enumerate() {
        if o.class != ObjectClass::Person {
            continue;
        }
        if !usable.get(i).copied().unwrap_or(false) {
            layout
                .notes
                .push(format!("person #{i}: skipped (feet not in view)"));
            continue;
        }
        let [x1, y1, x2, y2] = o.bbox;
        if x1 < margin || y1 < margin || x2 > camera.width - margin || y2 > camera.height - margin {
            layout.notes.push(format!(
                "person #{i}: skipped (too close to the image border)"
            ));
            continue;
        }
        let crowded = objects.iter().enumerate().any(|(j, p)| {
            j != i
                && p.class == ObjectClass::Person
                && overlap(&o.bbox, &p.bbox) > OVERLAP_FRAC * area(&o.bbox).min(area(&p.bbox))
        });
        if crowded {
            layout
                .notes
                .push(format!("person #{i}: skipped (overlaps another person)"));
            continue;
        }
        anchors.push(i);
    }
    // Largest boxes first: they are nearest and best measured.
    anchors.sort_by(|&a, &b| objects[b].box_height().total_cmp(&objects[a].box_height()));
    let limit = match mode {
        PlaceMode::All => anchors.len(),
        PlaceMode::Largest => 1,
        PlaceMode::Count(n) => n,
    };
    for &i in &anchors {
        if layout.placements.len() >= limit {
            break;
        }
        let o = &objects[i];
        let foot = DVec2::new(o.centre_x(), o.bottom());
        let Ok(ground) = camera.ground_point(foot) else {
            layout.notes.push(format!(
                "person #{i}: skipped (feet at or above the horizon)"
            ));
            continue;
        };
        // The person's half-width on the ground, from the box (at the foot depth).
        let left = camera.ground_point(DVec2::new(o.bbox[0], o.bottom()));
        let right = camera.ground_point(DVec2::new(o.bbox[2], o.bottom()));
        let half = match (left, right) {
            (Ok(l), Ok(r)) => (0.5 * (r - l).length()).max(PERSON_HALF_WIDTH_M),
            _ => PERSON_HALF_WIDTH_M,
        };
        // Sideways = the camera's right direction on the ground.
        let side = {
            let r = camera.rotation() * DVec3::X;
            DVec3::new(r.x, 0.0, r.z).normalize_or(DVec3::X)
        };
        let base = half + SIDE_GAP_M + size.radius;
        // Try the side toward the image centre first, then the other, then farther out.
        let toward_centre = if foot.x < 0.5 * camera.width {
            1.0
        } else {
            -1.0
        };
        let mut placed = None;
        'search: for step in OFFSET_STEPS {
            for dir in [toward_centre, -toward_centre] {
                let at = ground + side * (dir * base * step);
                let Some(b) = image_box(camera, at, size) else {
                    continue;
                };
                // The prop's foot must be on the ground below the horizon, in the frame, and clear
                // of every object and every prop already placed.
                if camera
                    .ground_point(DVec2::new(0.5 * (b[0] + b[2]), b[3]))
                    .is_err()
                {
                    continue;
                }
                if !inside_frame(camera, &b) {
                    continue;
                }
                if objects.iter().any(|p| overlap(&b, &p.bbox) > 0.0) {
                    continue;
                }
                if nearer_crossing(verticals, &b, at.x.hypot(at.z)).is_some() {
                    continue;
                }
                if layout
                    .placements
                    .iter()
                    .any(|p| overlap(&b, &p.image_box) > 0.0)
                {
                    continue;
                }
                placed = Some(Placement {
                    position: at,
                    yaw: facing_camera_yaw(at, extra_yaw),
                    anchor: Some(i),
                    image_box: b,
                });
                break 'search;
            }
        }
        match placed {
            Some(p) => layout.placements.push(p),
            None => layout.notes.push(format!(
                "person #{i}: skipped (no free ground beside them inside the frame)"
            )),
        }
    }
    Ok(layout)
}

/// Drop the placements a nearer upright outline crosses, with a note for each; an error when that
/// leaves none of them.
pub fn drop_behind_verticals(
    layout: &mut Layout,
    verticals: &[Vertical],
) -> Result<(), SceneError> {
    let before = layout.placements.len();
    let mut notes = Vec::new();
    layout.placements.retain(|p| {
        let d = p.position.x.hypot(p.position.z);
        match nearer_crossing(verticals, &p.image_box, d) {
            Some(v) => {
                notes.push(format!(
                    "prop at ({:.1}, {:.1}) m not placed: an upright outline standing nearer \
                     ({:.1} m, image x {:.0}) crosses it",
                    p.position.x, p.position.z, v.distance_m, v.bottom.x
                ));
                false
            }
            None => true,
        }
    });
    layout.notes.extend(notes);
    if before > 0 && layout.placements.is_empty() {
        return Err(SceneError::BehindUpright { count: before });
    }
    Ok(())
}

/// Place props at image points on the ground (`--at X,Y`).
pub fn place_at_points(
    camera: &Camera,
    points: &[DVec2],
    size: PropSize,
    extra_yaw: f64,
) -> Result<Layout, SceneError> {
    check_size(size)?;
    check_points_inside(points, camera.width, camera.height)?;
    let mut layout = Layout::default();
    for &p in points {
        let ground = camera
            .ground_point(p)
            .map_err(|_| SceneError::AtAboveHorizon { x: p.x, y: p.y })?;
        let b =
            image_box(camera, ground, size).ok_or(SceneError::AtAboveHorizon { x: p.x, y: p.y })?;
        layout.placements.push(Placement {
            position: ground,
            yaw: facing_camera_yaw(ground, extra_yaw),
            anchor: None,
            image_box: b,
        });
    }
    Ok(layout)
}

/// Every point lies in the `width × height` image (its edges included).
pub fn check_points_inside(points: &[DVec2], width: f64, height: f64) -> Result<(), SceneError> {
    match points
        .iter()
        .find(|p| !(p.x >= 0.0 && p.y >= 0.0 && p.x <= width && p.y <= height))
    {
        Some(p) => Err(SceneError::AtOutside { x: p.x, y: p.y }),
        None => Ok(()),
    }
}

fn check_size(size: PropSize) -> Result<(), SceneError> {
    if size.radius.is_finite() && size.radius > 0.0 && size.height.is_finite() && size.height > 0.0
    {
        Ok(())
    } else {
        Err(SceneError::BadProp {
            radius: size.radius,
            height: size.height,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 1080.0).unwrap();
        Camera::new(1920.0, 1080.0, f, 8f64.to_radians(), 0.0, 1.6).unwrap()
    }

    fn person(c: &Camera, x: f64, z: f64) -> Object {
        let foot = c.project(DVec3::new(x, 0.0, -z)).unwrap();
        let head = c.project(DVec3::new(x, 1.7, -z)).unwrap();
        let w = 0.22 * (foot.y - head.y);
        Object::new(
            ObjectClass::Person,
            [foot.x - w, head.y, foot.x + w, foot.y],
        )
    }

    const CHAIR: PropSize = PropSize {
        radius: 0.35,
        height: 1.0,
    };

    #[test]
    fn props_stand_beside_people_without_touching() {
        let c = cam();
        let objs = vec![person(&c, -1.5, 6.0), person(&c, 1.5, 8.0)];
        let l = place_beside_people(&c, &objs, &[true, true], CHAIR, PlaceMode::All, 0.0).unwrap();
        assert_eq!(l.placements.len(), 2, "{:?}", l.notes);
        for p in &l.placements {
            let a = p.anchor.unwrap();
            let foot = c
                .ground_point(DVec2::new(objs[a].centre_x(), objs[a].bottom()))
                .unwrap();
            // Same depth as the person's feet, to the side.
            assert!((p.position.z - foot.z).abs() < 1e-9);
            assert!((p.position.x - foot.x).abs() > 0.5);
            assert_eq!(p.position.y, 0.0);
            for o in &objs {
                assert_eq!(overlap(&p.image_box, &o.bbox), 0.0);
            }
            assert!(inside_frame(&c, &p.image_box));
        }
        let l =
            place_beside_people(&c, &objs, &[true, true], CHAIR, PlaceMode::Largest, 0.0).unwrap();
        assert_eq!(l.placements.len(), 1);
        assert_eq!(l.placements[0].anchor, Some(0));
    }

    #[test]
    fn border_and_crowded_people_are_skipped() {
        let c = cam();
        let mut edge = person(&c, 0.0, 6.0);
        let w = edge.bbox[2] - edge.bbox[0];
        edge.bbox[0] = 0.0;
        edge.bbox[2] = w;
        let a = person(&c, 1.0, 7.0);
        let mut b = a.clone();
        b.bbox[0] += 5.0;
        b.bbox[2] += 5.0;
        let objs = vec![edge, a, b];
        let l = place_beside_people(&c, &objs, &[true; 3], CHAIR, PlaceMode::All, 0.0).unwrap();
        assert!(l.placements.is_empty());
        assert_eq!(l.notes.len(), 3);
        assert!(l.notes[0].contains("border"));
        assert!(l.notes[1].contains("overlaps"));
    }

    #[test]
    fn at_points() {
        let c = cam();
        let l = place_at_points(&c, &[DVec2::new(960.0, 900.0)], CHAIR, 0.0).unwrap();
        assert_eq!(l.placements.len(), 1);
        assert!(l.placements[0].position.z < 0.0);
        let above = DVec2::new(960.0, c.horizon_row() - 10.0);
        assert!(matches!(
            place_at_points(&c, &[above], CHAIR, 0.0),
            Err(SceneError::AtAboveHorizon { .. })
        ));
        assert!(place_at_points(&c, &[DVec2::new(-5.0, 900.0)], CHAIR, 0.0).is_err());
    }

    #[test]
    fn yaw_faces_the_camera() {
        // Straight ahead: yaw 0 faces the camera (+z toward it).
        assert!(facing_camera_yaw(DVec3::new(0.0, 0.0, -5.0), 0.0).abs() < 1e-12);
        // To the right of the camera, the prop turns left (negative yaw about +y... toward −x).
        let y = facing_camera_yaw(DVec3::new(3.0, 0.0, -3.0), 0.0);
        let front = DVec3::new(y.sin(), 0.0, y.cos());
        let to_cam = DVec3::new(-3.0, 0.0, 3.0).normalize();
        assert!((front - to_cam).length() < 1e-9);
    }
}
