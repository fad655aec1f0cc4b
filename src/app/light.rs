//! The light of a job: the user's sun (`--sun-azimuth`, `--sun-elevation`, `--sun-from-shadow`),
//! else the sun measured from the photo's cast shadows ([`crate::lighting`]), else no sun — sky
//! light and contact shadows only — and, from the same measurement, the shadows' density, tint
//! and softness; with the record of it for the JSON ([`LightingJson`]).
//!
//! # Conventions
//! Degrees in options and JSON, radians in [`Lighting`]; the sun's azimuth is the renderer's
//! ([`crate::render`]). Light levels are linear. Where the photo's shadows are measured, the sun's
//! irradiance and the sky's colour are chosen so that the renderer's ground shadow has the
//! measured density and tint ([`crate::lighting::sky`]); otherwise the density follows from the
//! sun's height and the sky the photo's ambient sets. The photo's exposure and white balance
//! come from the ground around the props under that light ([`crate::lighting::exposure`]), and
//! the props' ambient light is the photo seen as a light probe, as spherical harmonics at the
//! model's sky and ground levels ([`crate::lighting::environment`]).

use glam::{DVec2, DVec3};

use super::options::{
    InsertOptions, OptionsError, DEFAULT_SHADOW_SOFTNESS, DEFAULT_SUN_AZIMUTH_DEG,
    DEFAULT_SUN_ELEVATION_DEG,
};
use super::photo::PhotoEstimate;
use super::Result;
use crate::camera::Camera;
use crate::composite;
use crate::lighting::environment::{PhotoCells, PhotoEnvironment};
use crate::lighting::exposure::{self, CameraResponse};
use crate::lighting::{self, sky, Caster, SunEstimate, SunFinding};
use crate::objects::ObjectClass;
use crate::render::{Lighting, DEFAULT_GROUND_ALBEDO, DEFAULT_SUN_INTENSITY};
use crate::report::{LightingJson, SunJson};

/// People whose estimated height is outside this range (metres) cast shadows of the class
/// prior's height instead (a sitting person, a bad box).
const CASTER_HEIGHT_RANGE_M: (f64, f64) = (1.2, 2.1);
/// The person prior's mean height (metres; the estimator's person prior).
const PERSON_HEIGHT_M: f64 = 1.70;
/// Without a sun, the sky gives all the light: the ambient is raised by this factor so the ground
/// gets as much light as from the default sun and sky together
/// ((0.35 + 0.9·sin 45°) / 0.35 ≈ 2.8).
const OVERCAST_SKY_GAIN: f32 = 2.8;
/// The sun's irradiance is kept below this when it is derived from a measured density (a
/// near-black shadow under a low sun would ask for a blinding sun).
const MAX_SUN_IRRADIANCE: f32 = 3.0;
/// A photo's shadow tint is trusted to this far from grey per channel.
const TINT_RANGE: (f32, f32) = (0.7, 1.4);
/// The ground albedo, exposure and white balance are measured over this radius around each prop
/// (metres), on a grid of `ALBEDO_GRID`² ground points.
const ALBEDO_RADIUS_M: f64 = 1.5;
const ALBEDO_GRID: usize = 9;

/// Where the light came from (`lighting.source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightSource {
    /// Measured from the photo's cast shadows.
    Shadows,
    /// Given by the user.
    User,
    /// Nothing given or found: sky light only.
    Default,
}

impl LightSource {
    pub fn name(self) -> &'static str {
        match self {
            LightSource::Shadows => "shadows",
            LightSource::User => "user",
            LightSource::Default => "default",
        }
    }
}

/// The light of a job and its record.
#[derive(Debug, Clone, PartialEq)]
pub struct JobLight {
    pub lighting: Lighting,
    /// Per-channel weights of the shadow matte when compositing (the tint; 1 = grey).
    pub shadow_weights: [f32; 3],
    pub source: LightSource,
    /// Whether the renderer's sun shines (false: sky light only).
    pub has_sun: bool,
    pub hardness: f32,
    pub density: f32,
    pub tint: [f32; 3],
    /// The photo's exposure gain and white balance (the renderer's `exposure` is their product).
    pub exposure: f32,
    pub white_balance: [f32; 3],
    pub note: String,
}

impl JobLight {
    /// The `lighting` object of the JSON.
    pub fn to_json(&self) -> LightingJson {
        let l = &self.lighting;
        LightingJson {
            source: self.source.name().into(),
            sun: self.has_sun.then(|| SunJson {
                azimuth_deg: l.sun_azimuth.to_degrees(),
                elevation_deg: l.sun_elevation.to_degrees(),
                irradiance: l.sun_intensity,
            }),
            hardness: self.hardness,
            softness: l.softness,
            shadow_density: l.shadow_opacity,
            shadow_tint: self.tint,
            sky: l.ambient,
            contact_strength: l.contact_strength,
            ground_albedo: l.ground_albedo,
            ambient_sh: l.ambient_sh,
            exposure: self.exposure,
            white_balance: self.white_balance,
            note: self.note.clone(),
        }
    }
}

/// The renderer's lighting from a run's JSON `lighting` (the reverse of [`JobLight::to_json`]).
pub fn lighting_from_json(j: &LightingJson) -> Lighting {
    let sun = j.sun.unwrap_or(SunJson {
        azimuth_deg: 0.0,
        elevation_deg: 90.0,
        irradiance: 0.0,
    });
    Lighting {
        sun_elevation: sun.elevation_deg.to_radians(),
        sun_azimuth: sun.azimuth_deg.to_radians(),
        softness: j.softness,
        ambient: j.sky,
        sun_intensity: sun.irradiance,
        shadow_opacity: j.shadow_density,
        contact_strength: j.contact_strength,
        ground_albedo: j.ground_albedo,
        ambient_sh: j.ambient_sh,
        exposure: j.white_balance.map(|w| w * j.exposure),
    }
}

fn invalid(msg: String) -> super::Error {
    OptionsError::Invalid(msg).into()
}

/// Check the user's light options.
fn check(args: &InsertOptions) -> Result<()> {
    if let Some(e) = args.sun_elevation {
        if !(e > 0.0 && e <= 90.0) {
            return Err(invalid(format!(
                "--sun-elevation {e}: must be in (0, 90] degrees"
            )));
        }
    }
    if let Some(a) = args.sun_azimuth {
        if !(a.is_finite() && a.abs() <= 360.0) {
            return Err(invalid(format!(
                "--sun-azimuth {a}: must be in [−360, 360] degrees"
            )));
        }
    }
    if let Some(s) = args.shadow_softness {
        if !(0.0..=1.0).contains(&s) {
            return Err(invalid(format!("--shadow-softness {s}: must be in [0, 1]")));
        }
    }
    Ok(())
}

/// The standing people as shadow casters, and the other objects' boxes (their ground is hidden).
pub fn casters(est: &PhotoEstimate) -> (Vec<Caster>, Vec<[f64; 4]>) {
    let mut casters = Vec::new();
    let mut hidden = Vec::new();
    for (i, o) in est.objects.iter().enumerate() {
        if o.class == ObjectClass::Person && o.feet_visible {
            let h = est
                .estimate
                .objects
                .get(i)
                .map(|r| r.height_m)
                .filter(|h| (CASTER_HEIGHT_RANGE_M.0..=CASTER_HEIGHT_RANGE_M.1).contains(h))
                .unwrap_or(PERSON_HEIGHT_M);
            let b = o.bbox;
            casters.push(Caster {
                foot_px: DVec2::new(0.5 * (b[0] + b[2]), b[3]),
                height_m: h,
                bbox: b,
            });
        } else {
            hidden.push(o.bbox);
        }
    }
    (casters, hidden)
}

/// The height of the object at a `--sun-from-shadow` foot: the given one, else the person whose
/// box bottom holds the foot.
fn foot_height(foot: DVec2, given: Option<f64>, casters: &[Caster]) -> Option<f64> {
    given.or_else(|| {
        casters
            .iter()
            .filter(|c| {
                let b = c.bbox;
                let tol = 0.1 * (b[3] - b[1]);
                foot.x >= b[0] && foot.x <= b[2] && (foot.y - b[3]).abs() <= tol
            })
            .min_by(|a, b| {
                (a.foot_px - foot)
                    .length()
                    .total_cmp(&(b.foot_px - foot).length())
            })
            .map(|c| c.height_m)
    })
}

/// The photo's mean linear colour on a grid of ground points around each prop (outside every
/// object's box); `None` without ground in view.
fn ground_mean(
    photo: &image::RgbImage,
    cam: &Camera,
    positions: &[DVec3],
    boxes: &[[f64; 4]],
) -> Option<[f32; 3]> {
    let lut = crate::color::decode_lut();
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    for p in positions {
        for j in 0..ALBEDO_GRID {
            for i in 0..ALBEDO_GRID {
                let t =
                    |k: usize| (2.0 * k as f64 / (ALBEDO_GRID - 1) as f64 - 1.0) * ALBEDO_RADIUS_M;
                let g = DVec3::new(p.x + t(i), 0.0, p.z + t(j));
                let Ok(q) = cam.project(g) else { continue };
                let inside = q.x >= 0.0 && q.y >= 0.0 && q.x < cam.width && q.y < cam.height;
                let hidden = boxes
                    .iter()
                    .any(|b| q.x >= b[0] && q.x <= b[2] && q.y >= b[1] && q.y <= b[3]);
                if !inside || hidden || q.y <= cam.horizon_row() {
                    continue;
                }
                let px = photo.get_pixel(q.x as u32, q.y as u32);
                for c in 0..3 {
                    sum[c] += f64::from(lut[px.0[c] as usize]);
                }
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum.map(|s| (s / n as f64) as f32))
}

/// The photo's camera response and the props' ambient light, for a light `l` whose sun and sky
/// are decided: the exposure, white balance and ground albedo from the photo's ground around the
/// props (`mean`, [`ground_mean`]) under the light it receives — the sun's `irradiance · sin e`
/// and the sky as the photo's environment colours it, with the cast that makes that ground grey
/// taken out ([`PhotoEnvironment::sky_colour`]; so that a cast of the whole photo scales the
/// white balance, not the sky) —, and the environment's coefficients at the sky's and that sunlit
/// ground's levels. Without ground in view: neutral, the default albedo; without an environment:
/// two uniform hemispheres.
fn respond(
    l: &mut Lighting,
    env: Option<&PhotoEnvironment>,
    mean: Option<[f32; 3]>,
) -> CameraResponse {
    let direct = l.sun_intensity * l.sun_elevation.sin().max(0.0) as f32;
    let cast = mean.map_or([1.0; 3], exposure::grey_world);
    let sky = env.map_or(l.ambient, |e| e.sky_colour(l.ambient, cast));
    let light = sky.map(|s| direct + s);
    let r = match mean {
        Some(g) => CameraResponse::from_ground(g, light),
        None => CameraResponse::neutral([DEFAULT_GROUND_ALBEDO; 3]),
    };
    l.ground_albedo = r.albedo;
    l.exposure = r.gains();
    // The sky the props and the ground receive is the photo's colour of it: `ambient` is that
    // sky (same luminance, so the shadow density above is unchanged), for the JSON, the ground's
    // radiance and the scene export (a path tracer's world must be this sky, not the grey one).
    l.ambient = sky;
    let ground: [f32; 3] = std::array::from_fn(|c| r.albedo[c] * light[c]);
    l.ambient_sh = env.map(|e| e.radiance(sky, ground));
    r
}

/// What the light of a job reads of the photo's pixels, read from the photo alone: the main
/// command reads it while the detector loads (the camera and the casters it needs come later),
/// so that [`job_light`] only looks things up in it (~40 ms less after the detection at 12 MP).
#[derive(Debug, Clone)]
pub struct PhotoReading {
    cells: PhotoCells,
    sun: lighting::SunPhoto,
}

impl PhotoReading {
    /// Reads `photo` (~7 ms at 1080p, ~37 ms at 12 MP).
    pub fn new(photo: &image::RgbImage) -> Self {
        Self {
            cells: PhotoCells::new(photo),
            sun: lighting::SunPhoto::new(photo),
        }
    }
}

/// Decide the light of a job (see the module doc); `positions` are where the props stand (world,
/// for the ground albedo around them).
pub fn job_light(
    args: &InsertOptions,
    photo: &image::RgbImage,
    cam: &Camera,
    est: &PhotoEstimate,
    positions: &[DVec3],
    read: Option<&PhotoReading>,
) -> Result<JobLight> {
    check(args)?;
    let ambient = composite::ambient_from_photo(photo);
    // The photo as a light probe (needs a camera of the photo's size; without it, uniform light).
    let env = match read {
        Some(r) => PhotoEnvironment::measure_cells(&r.cells, cam),
        None => PhotoEnvironment::measure(photo, cam),
    }
    .ok();
    let (casters, hidden) = casters(est);
    let finding = match read {
        Some(r) => lighting::estimate_sun_in(&r.sun, cam, &casters, &hidden),
        None => lighting::estimate_sun(photo, cam, &casters, &hidden),
    }
    .map_err(|e| super::Error::Internal(e.to_string()))?;
    let measured: Option<SunEstimate> = match &finding {
        SunFinding::Found(s) => Some(*s),
        SunFinding::NoSun(_) => None,
    };

    // The direction: the user's, else the photo's.
    let user_dir: Option<(f64, f64, String)> = if let Some(sfs) = args.sun_from_shadow {
        let foot = DVec2::new(sfs.foot.0, sfs.foot.1);
        let tip = DVec2::new(sfs.tip.0, sfs.tip.1);
        let height = foot_height(foot, sfs.height_m, &casters);
        let (az, el) = match (height, args.sun_elevation) {
            (_, Some(e)) => {
                let (a, _) = lighting::sun_from_shadow(cam, foot, tip, 1.0)
                    .map_err(|e| invalid(e.to_string()))?;
                (a, e.to_radians())
            }
            (Some(h), None) => lighting::sun_from_shadow(cam, foot, tip, h)
                .map_err(|e| invalid(e.to_string()))?,
            (None, None) => {
                return Err(invalid(
                    "--sun-from-shadow: no person stands at the foot point; give the object's \
                     height as a fifth value (FOOT_X,FOOT_Y,TIP_X,TIP_Y,HEIGHT_M) or --sun-elevation"
                        .into(),
                ))
            }
        };
        Some((az, el, "the sun from --sun-from-shadow".into()))
    } else if args.sun_azimuth.is_some() || args.sun_elevation.is_some() {
        let az = args.sun_azimuth.unwrap_or(DEFAULT_SUN_AZIMUTH_DEG);
        let el = args.sun_elevation.unwrap_or(DEFAULT_SUN_ELEVATION_DEG);
        Some((
            az.to_radians(),
            el.to_radians(),
            "the sun from --sun-azimuth/--sun-elevation".into(),
        ))
    } else {
        None
    };

    let sky_lum = sky::luminance(ambient).max(1e-3);
    let (source, azimuth, elevation, note) = if let Some((a, e, n)) = &user_dir {
        (LightSource::User, *a, *e, n.clone())
    } else if let Some(m) = &measured {
        (
            LightSource::Shadows,
            m.azimuth,
            m.elevation,
            format!("measured from the cast shadows of {} people", m.casters),
        )
    } else {
        let why = match &finding {
            SunFinding::NoSun(why) => why.clone(),
            SunFinding::Found(_) => String::new(),
        };
        let sky = ambient.map(|a| a * OVERCAST_SKY_GAIN);
        let all_boxes: Vec<[f64; 4]> = est.objects.iter().map(|o| o.bbox).collect();
        let mut l = Lighting {
            sun_elevation: std::f64::consts::FRAC_PI_2,
            sun_azimuth: 0.0,
            softness: args.shadow_softness.unwrap_or(1.0),
            ambient: sky,
            sun_intensity: 0.0,
            shadow_opacity: 0.0,
            ..Lighting::default()
        };
        let r = respond(
            &mut l,
            env.as_ref(),
            ground_mean(photo, cam, positions, &all_boxes),
        );
        return Ok(JobLight {
            lighting: l,
            shadow_weights: [1.0; 3],
            source: LightSource::Default,
            has_sun: false,
            hardness: 0.0,
            density: 0.0,
            tint: [1.0; 3],
            exposure: r.exposure,
            white_balance: r.white_balance,
            note: format!("no sun: {why}; sky light and contact shadows only"),
        });
    };

    // Density and tint: the photo's where its shadows were measured, else the sun's height and
    // the sky's.
    let (sun_intensity, density, tint, ambient, hardness) = match measured {
        Some(m) => {
            let tint = m.tint.map(|t| t.clamp(TINT_RANGE.0, TINT_RANGE.1));
            let sun = sky::sun_for_density(m.density, elevation, sky_lum)
                .unwrap_or(MAX_SUN_IRRADIANCE)
                .min(MAX_SUN_IRRADIANCE);
            let density = sky::shadow_density(sun, elevation, sky_lum);
            let sky_rgb = sky::sky_for_tint(density, tint, sun, elevation);
            (sun, density, tint, sky_rgb, m.hardness)
        }
        None => {
            let sun = DEFAULT_SUN_INTENSITY;
            let density = sky::shadow_density(sun, elevation, sky_lum);
            (
                sun,
                density,
                [1.0; 3],
                ambient,
                1.0 - DEFAULT_SHADOW_SOFTNESS,
            )
        }
    };
    let softness = args.shadow_softness.unwrap_or(1.0 - hardness);
    let keep = 1.0 - density;
    let shadow_weights = if density > 1e-3 {
        tint.map(|t| ((1.0 - keep * t) / density).clamp(0.0, 2.0))
    } else {
        [1.0; 3]
    };
    let all_boxes: Vec<[f64; 4]> = est.objects.iter().map(|o| o.bbox).collect();
    let mut lighting = Lighting {
        sun_elevation: elevation,
        sun_azimuth: azimuth,
        softness,
        ambient,
        sun_intensity,
        shadow_opacity: density,
        ..Lighting::default()
    };
    let r = respond(
        &mut lighting,
        env.as_ref(),
        ground_mean(photo, cam, positions, &all_boxes),
    );
    Ok(JobLight {
        lighting,
        shadow_weights,
        source,
        has_sun: true,
        hardness: 1.0 - softness,
        density,
        tint,
        exposure: r.exposure,
        white_balance: r.white_balance,
        note,
    })
}
