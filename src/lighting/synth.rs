//! Seeded synthetic street photos with a known sun, for the sun-estimate tests and benchmark
//! (`examples/bench_sun.rs`): people-like casters (two legs, a torso, a head) standing on a
//! textured ground, lit by a sun of known direction and a blue-tinted sky, ray-traced per pixel
//! with the sun's disc sampled for the penumbra; or the same scene under an overcast sky (no sun).
//!
//! # Conventions
//! As in [`super`] (the renderer's sun azimuth and elevation, radians) and [`crate::camera`].
//! Colours are linear until the photo is encoded to 8-bit sRGB.

use glam::{DVec2, DVec3};
use image::RgbImage;
use rand::{Rng, SeedableRng};

use super::Caster;
use crate::camera::{self, Camera, CameraError};
use crate::color::encode_u8;

/// Camera of the synthetic photos: eye level, looking slightly down, a phone's field of view.
const CAMERA_HEIGHT_M: f64 = 1.6;
const PITCH_DEG: f64 = 12.0;
const VFOV_DEG: f64 = 55.0;
/// People stand this far in front of the camera (metres along −z).
const DISTANCE_RANGE_M: (f64, f64) = (4.5, 13.0);
/// People are at least this far apart (metres), so one's shadow rarely covers another's feet.
const MIN_SEPARATION_M: f64 = 1.5;
/// Person heights, mean and spread (metres).
const PERSON_HEIGHT_M: (f64, f64) = (1.70, 0.07);
/// The body of a 1.71 m person (metres; scaled to the drawn height): legs (radius, half the gap
/// between them, top), torso (radius, top) and head (radius, centre height).
const LEG: (f64, f64, f64) = (0.07, 0.1, 0.85);
const TORSO: (f64, f64) = (0.19, 1.45);
const HEAD: (f64, f64) = (0.11, 1.6);
const BODY_HEIGHT_M: f64 = 1.71;
/// Half-width of a person's image box (metres): the torso's radius and the arms.
const BOX_HALF_WIDTH_M: f64 = 0.25;
/// Angular radius of the sun's disc (radians): 0.27°.
pub const SUN_RADIUS_RAD: f64 = 0.0047;
/// Sun-disc samples per ground pixel (penumbra).
const SUN_SAMPLES: usize = 4;
/// Ground albedo (linear) and the texture's relative amplitude at two scales (metres) and per
/// pixel: pavement with blotches and grain.
const GROUND_ALBEDO: [f32; 3] = [0.22, 0.21, 0.2];
const TEXTURE: [(f64, f32); 2] = [(0.9, 0.18), (0.2, 0.12)];
const GRAIN: f32 = 0.06;
/// Sky radiance seen above the horizon (linear).
const SKY_COLOUR: [f32; 3] = [0.5, 0.65, 0.9];

/// The light of a synthetic photo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// The sun: `(azimuth, elevation, irradiance)`, radians; `None` for an overcast sky.
    pub sun: Option<(f64, f64, f32)>,
    /// Sky radiance on the ground (linear RGB).
    pub sky: [f32; 3],
    /// The sun disc's angular radius (radians); the real sun's is [`SUN_RADIUS_RAD`].
    pub sun_radius: f64,
}

impl Light {
    /// A clear day: a white sun of irradiance 1 and a bluish sky.
    pub fn sunny(azimuth_deg: f64, elevation_deg: f64) -> Self {
        Self {
            sun: Some((azimuth_deg.to_radians(), elevation_deg.to_radians(), 1.0)),
            sky: [0.22, 0.27, 0.36],
            sun_radius: SUN_RADIUS_RAD,
        }
    }

    /// An overcast day: sky light only.
    pub fn overcast() -> Self {
        Self {
            sun: None,
            sky: [0.8, 0.8, 0.82],
            sun_radius: SUN_RADIUS_RAD,
        }
    }
}

/// A synthetic photo, its camera and its people.
#[derive(Debug, Clone)]
pub struct Scene {
    pub photo: RgbImage,
    pub camera: Camera,
    pub casters: Vec<Caster>,
}

/// A person: feet at `(x, 0, z)`, height `h`.
#[derive(Debug, Clone, Copy)]
struct Person {
    x: f64,
    z: f64,
    h: f64,
}

impl Person {
    /// The parameter of the ray's first hit on the body (beyond `t_min`).
    fn hit(&self, o: DVec3, d: DVec3, t_min: f64) -> Option<f64> {
        let k = self.h / BODY_HEIGHT_M;
        let mut best: Option<f64> = None;
        let mut keep = |t: Option<f64>| {
            if let Some(t) = t.filter(|&t| t > t_min) {
                best = Some(best.map_or(t, |b: f64| b.min(t)));
            }
        };
        for side in [-1.0, 1.0] {
            let c = DVec2::new(self.x + side * LEG.1 * k, self.z);
            keep(cylinder(o, d, c, LEG.0 * k, 0.0, LEG.2 * k, t_min));
        }
        let c = DVec2::new(self.x, self.z);
        keep(cylinder(
            o,
            d,
            c,
            TORSO.0 * k,
            LEG.2 * k,
            TORSO.1 * k,
            t_min,
        ));
        keep(sphere(
            o,
            d,
            DVec3::new(self.x, HEAD.1 * k, self.z),
            HEAD.0 * k,
            t_min,
        ));
        best
    }
}

/// First hit (beyond `t_min`) of the ray `o + t·d` on the vertical cylinder around `c` (x/z)
/// of radius `r` between heights `y0` and `y1`.
fn cylinder(o: DVec3, d: DVec3, c: DVec2, r: f64, y0: f64, y1: f64, t_min: f64) -> Option<f64> {
    let (ox, oz) = (o.x - c.x, o.z - c.y);
    let a = d.x * d.x + d.z * d.z;
    let b = 2.0 * (ox * d.x + oz * d.z);
    let cc = ox * ox + oz * oz - r * r;
    let (mut lo, mut hi) = if a < 1e-12 {
        if cc > 0.0 {
            return None;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let disc = b * b - 4.0 * a * cc;
        if disc < 0.0 {
            return None;
        }
        let q = disc.sqrt();
        ((-b - q) / (2.0 * a), (-b + q) / (2.0 * a))
    };
    if d.y.abs() > 1e-12 {
        let (t0, t1) = ((y0 - o.y) / d.y, (y1 - o.y) / d.y);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    } else if o.y < y0 || o.y > y1 {
        return None;
    }
    if lo > hi || hi <= t_min {
        return None;
    }
    Some(lo.max(t_min))
}

fn sphere(o: DVec3, d: DVec3, c: DVec3, r: f64, t_min: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let cc = oc.length_squared() - r * r;
    let a = d.length_squared();
    let disc = b * b - a * cc;
    if disc < 0.0 {
        return None;
    }
    let q = disc.sqrt();
    [(-b - q) / a, (-b + q) / a]
        .into_iter()
        .find(|&t| t > t_min)
}

/// Smooth value noise in [−1, 1] at ground point (x, z) with cells of `cell` metres.
fn value_noise(x: f64, z: f64, cell: f64, seed: u64) -> f32 {
    let (u, v) = (x / cell, z / cell);
    let (i, j) = (u.floor(), v.floor());
    let (fu, fv) = (u - i, v - j);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let h = |a: f64, b: f64| hash(a as i64, b as i64, seed);
    let top = h(i, j) + (h(i + 1.0, j) - h(i, j)) * s(fu) as f32;
    let bot = h(i, j + 1.0) + (h(i + 1.0, j + 1.0) - h(i, j + 1.0)) * s(fu) as f32;
    top + (bot - top) * s(fv) as f32
}

/// A hash of two integers and a seed to [−1, 1].
fn hash(a: i64, b: i64, seed: u64) -> f32 {
    let mut h = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

/// The sun's direction (toward it) in the renderer's convention.
fn to_sun(azimuth: f64, elevation: f64) -> DVec3 {
    let (se, ce) = elevation.sin_cos();
    DVec3::new(-ce * azimuth.sin(), se, ce * azimuth.cos())
}

/// A `width × height` photo of `people` people under `light`, drawn from `seed`.
pub fn scene(
    width: u32,
    height: u32,
    people: usize,
    light: &Light,
    seed: u64,
) -> Result<Scene, CameraError> {
    let f = camera::focal_from_vfov(VFOV_DEG.to_radians(), f64::from(height))?;
    let cam = Camera::new(
        f64::from(width),
        f64::from(height),
        f,
        PITCH_DEG.to_radians(),
        0.0,
        CAMERA_HEIGHT_M,
    )?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut persons: Vec<Person> = Vec::new();
    let mut casters = Vec::new();
    for _ in 0..people * 50 {
        if persons.len() == people {
            break;
        }
        let z = -rng.random_range(DISTANCE_RANGE_M.0..DISTANCE_RANGE_M.1);
        let half_view = -z * (0.5 * cam.width / cam.focal_px) * 0.8;
        let x = rng.random_range(-half_view..half_view);
        let h = PERSON_HEIGHT_M.0 + PERSON_HEIGHT_M.1 * rng.random_range(-1.0..1.0);
        if persons
            .iter()
            .any(|p| DVec2::new(p.x - x, p.z - z).length() < MIN_SEPARATION_M)
        {
            continue;
        }
        let corners = [
            DVec3::new(x - BOX_HALF_WIDTH_M, 0.0, z),
            DVec3::new(x + BOX_HALF_WIDTH_M, 0.0, z),
            DVec3::new(x - BOX_HALF_WIDTH_M, h, z),
            DVec3::new(x + BOX_HALF_WIDTH_M, h, z),
        ];
        let px: Vec<DVec2> = corners
            .iter()
            .filter_map(|&c| cam.project(c).ok())
            .collect();
        if px.len() < 4 {
            continue;
        }
        let (lo, hi) = px.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        if lo.x < 2.0 || lo.y < 2.0 || hi.x > cam.width - 2.0 || hi.y > cam.height - 2.0 {
            continue;
        }
        persons.push(Person { x, z, h });
        casters.push(Caster {
            foot_px: cam.project(DVec3::new(x, 0.0, z))?,
            height_m: h,
            bbox: [lo.x, lo.y, hi.x, hi.y],
        });
    }

    let rot = cam.rotation();
    let centre = cam.centre();
    let sun = light.sun.map(|(a, e, s)| (to_sun(a, e), s));
    // Sun-disc sample directions (a ring of the disc's half radius, plus the centre when one).
    let disc: Vec<DVec3> = match sun {
        None => Vec::new(),
        Some((l, _)) => {
            let u = l.cross(DVec3::Y).try_normalize().unwrap_or(DVec3::X);
            let v = l.cross(u);
            (0..SUN_SAMPLES)
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / SUN_SAMPLES as f64;
                    let r = 0.7 * light.sun_radius;
                    (l + (u * t.cos() + v * t.sin()) * r).normalize()
                })
                .collect()
        }
    };
    let mut photo = RgbImage::new(width, height);
    for (px, py, out) in photo.enumerate_pixels_mut() {
        let ray_c = DVec3::new(
            (f64::from(px) + 0.5 - cam.principal_point.x) / cam.focal_px,
            -(f64::from(py) + 0.5 - cam.principal_point.y) / cam.focal_px,
            -1.0,
        );
        let d = rot * ray_c;
        let body = persons
            .iter()
            .filter_map(|p| p.hit(centre, d, 1e-6))
            .min_by(f64::total_cmp);
        let ground_t = (d.y < -1e-9).then(|| centre.y / -d.y);
        let grain = GRAIN * hash(i64::from(px), i64::from(py), seed ^ 0xA5);
        let rgb: [f32; 3] = match (body, ground_t) {
            (Some(tb), g) if g.is_none_or(|tg| tb < tg) => {
                let p = centre + d * tb;
                let k = p.y / 1.7;
                let albedo = if k < 0.5 {
                    [0.05, 0.06, 0.12]
                } else if k < 0.85 {
                    [0.3, 0.08, 0.06]
                } else {
                    [0.5, 0.35, 0.28]
                };
                let lit: f32 = sun.map_or(0.0, |(_, s)| 0.5 * s);
                [0, 1, 2].map(|c| albedo[c] * (light.sky[c] + lit))
            }
            (_, Some(tg)) => {
                let p = centre + d * tg;
                let mut tex = 1.0 + grain;
                for (i, (cell, amp)) in TEXTURE.iter().enumerate() {
                    tex += amp * value_noise(p.x, p.z, *cell, seed + i as u64);
                }
                let direct = match sun {
                    None => 0.0,
                    Some((l, s)) => {
                        let near: Vec<&Person> = persons
                            .iter()
                            .filter(|q| {
                                let reach = q.h / l.y.max(0.05) * l.length() + 0.5;
                                DVec2::new(q.x - p.x, q.z - p.z).length() < reach
                            })
                            .collect();
                        let lit = disc
                            .iter()
                            .filter(|&&dir| near.iter().all(|q| q.hit(p, dir, 1e-6).is_none()))
                            .count();
                        s * l.y as f32 * lit as f32 / SUN_SAMPLES as f32
                    }
                };
                [0, 1, 2].map(|c| GROUND_ALBEDO[c] * tex * (light.sky[c] + direct))
            }
            _ => SKY_COLOUR,
        };
        out.0 = rgb.map(|v| encode_u8((v * (1.0 + 0.5 * grain)).max(0.0)));
    }
    Ok(Scene {
        photo,
        camera: cam,
        casters,
    })
}
