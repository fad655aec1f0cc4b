//! The search for the sun in the cast shadows (see the module doc of [`super`]).

use glam::DVec2;
use image::RgbImage;

use super::sky::luminance;
use super::{
    check_size, shadow_direction, Caster, GroundProjector, LightingError, SunEstimate, SunFinding,
};
use crate::camera::Camera;
use crate::color::decode_lut;

/// The photo is box-filtered by an integer factor until its long side is at most this (pixels):
/// a person's shadow stays several pixels wide, and a 1080p photo is read in ~5 ms.
const WORK_LONG_SIDE: u32 = 1024;
/// At most this many casters are searched (the largest in the image first).
const MAX_CASTERS: usize = 16;
/// Azimuths of the coarse search (3° apart).
const COARSE_STEPS: usize = 120;
/// The fine search: ± this many degrees around the coarse best, in steps of `FINE_STEP_DEG`.
const FINE_SPAN_DEG: f64 = 3.0;
const FINE_STEP_DEG: f64 = 0.5;
/// The lateral offsets below are for a caster of this height (an adult, metres); they scale
/// with the caster's height.
const REF_HEIGHT_M: f64 = 1.7;
/// Step between stations along the ground ray, as a fraction of the caster's height (5 cm).
const STEP_FRAC: f64 = 0.03;
/// The first station (a fraction of the height, 10 cm): the feet themselves are not ground.
const START_FRAC: f64 = 0.06;
/// A shadow must show within this distance of the feet (fraction of the height, 0.4 m).
const MAX_START_GAP_FRAC: f64 = 0.25;
/// The coarse search looks this far along the ray (fraction of the height, 1.5 m): the first
/// part of every shadow, whatever the sun's height.
const SHORT_FRAC: f64 = 0.9;
/// The lowest sun measured (degrees): shadows up to `height / tan 8°` (≈ 7 heights) long.
const MIN_ELEVATION_DEG: f64 = 8.0;
/// Samples across the shadow's core (metres from the ray, for a 1.7 m caster): inside the
/// shadow of a body ≥ 0.2 m wide.
const CORE_OFFSETS_M: [f64; 3] = [-0.06, 0.0, 0.06];
/// The lit references beside the shadow, on both sides (metres from the ray): outside a
/// shoulder-wide (0.45 m) shadow with a margin.
const REF_OFFSET_M: f64 = 0.5;
/// Darkness (1 − core/reference luminance) a station must exceed to count as shadow in the
/// coarse search: above the ground texture's scatter between points 0.5 m apart.
const DARKNESS_THRESHOLD: f64 = 0.12;
/// A caster supports an azimuth when its shadow score (metres of ground × darkness above the
/// threshold) reaches this: e.g. 0.4 m of a 0.27-dark shadow.
const MIN_CASTER_SCORE: f64 = 0.06;
/// A single caster must show twice the evidence (nobody else confirms its direction).
const SINGLE_CASTER_FACTOR: f64 = 2.0;
/// The supporting shadows must be at least this dark on average (fraction of the lit ground's
/// luminance): fainter runs are ground texture.
const MIN_MEAN_DARKNESS: f64 = 0.15;
/// A caster agrees with the consensus when its own best azimuth is within this (degrees).
const AGREE_DEG: f64 = 15.0;
/// Boxes hide the ground behind the caster: they are grown by this fraction of their height.
const BOX_MARGIN_FRAC: f64 = 0.03;
/// Ramp widths tried for the shadow tip (metres, for a 1.7 m caster), crisp to soft: the
/// hardness is where the best fit falls on this log scale.
const TIP_WIDTHS_M: [f64; 6] = [0.04, 0.08, 0.16, 0.32, 0.64, 1.28];

/// The photo in linear light at the search's working resolution (box-filtered by an integer
/// factor to a long side of at most [`WORK_LONG_SIDE`]): all that [`estimate_sun`] reads of the
/// pixels, made from the photo alone ([`SunPhoto::new`]) so that a caller can make it before the
/// camera and the casters are known ([`estimate_sun_in`]).
#[derive(Debug, Clone)]
pub struct SunPhoto {
    /// The photo's size, pixels.
    size: (u32, u32),
    width: usize,
    height: usize,
    /// Full-image pixels per working pixel.
    scale: f64,
    rgb: Vec<[f32; 3]>,
}

/// A [`SunPhoto`] and which of its pixels the boxes hide.
struct Work<'a> {
    photo: &'a SunPhoto,
    hidden: Vec<bool>,
}

impl SunPhoto {
    /// Reads `photo` (about 5 ms at 1080p, 25 ms at 12 MP).
    pub fn new(photo: &RgbImage) -> Self {
        let long = photo.width().max(photo.height());
        let k = long.div_ceil(WORK_LONG_SIDE).max(1);
        let (w, h) = (photo.width() / k, photo.height() / k);
        let lut = decode_lut();
        let raw: &[u8] = photo.as_raw();
        let stride = photo.width() as usize * 3;
        let ku = k as usize;
        let norm = 1.0 / (ku * ku) as f32;
        let mut rgb = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h as usize {
            for x in 0..w as usize {
                let mut s = [0.0f32; 3];
                for dy in 0..ku {
                    let row = &raw[(y * ku + dy) * stride + x * ku * 3..][..ku * 3];
                    for px in row.chunks_exact(3) {
                        for c in 0..3 {
                            s[c] += lut[px[c] as usize];
                        }
                    }
                }
                rgb.push(s.map(|v| v * norm));
            }
        }
        Self {
            size: photo.dimensions(),
            width: w as usize,
            height: h as usize,
            scale: f64::from(k),
            rgb,
        }
    }
}

impl<'a> Work<'a> {
    fn new(photo: &'a SunPhoto, boxes: &[[f64; 4]]) -> Self {
        let (w, h, kf) = (photo.width, photo.height, photo.scale);
        let mut hidden = vec![false; w * h];
        for b in boxes {
            let m = BOX_MARGIN_FRAC * (b[3] - b[1]).abs();
            let clampx = |v: f64| (v / kf).clamp(0.0, w as f64) as usize;
            let clampy = |v: f64| (v / kf).clamp(0.0, h as f64) as usize;
            let (x0, x1) = (clampx(b[0] - m), clampx((b[2] + m).ceil()));
            let (y0, y1) = (clampy(b[1] - m), clampy((b[3] + m).ceil()));
            for y in y0..y1 {
                hidden[y * w + x0..y * w + x1].fill(true);
            }
        }
        Self { photo, hidden }
    }

    /// Bilinear linear-RGB sample at a full-image pixel position; `None` outside the image or
    /// on a hidden pixel.
    #[inline]
    fn sample(&self, p: DVec2) -> Option<[f32; 3]> {
        let SunPhoto {
            width,
            scale,
            ref rgb,
            height,
            ..
        } = *self.photo;
        let x = p.x / scale - 0.5;
        let y = p.y / scale - 0.5;
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (x0, y0) = (x as usize, y as usize);
        if x0 + 1 >= width || y0 + 1 >= height {
            return None;
        }
        let i = y0 * width + x0;
        let near =
            if x - x0 as f64 > 0.5 { 1 } else { 0 } + if y - y0 as f64 > 0.5 { width } else { 0 };
        if self.hidden[i + near] {
            return None;
        }
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let (a, b) = (rgb[i], rgb[i + 1]);
        let (c, d) = (rgb[i + width], rgb[i + width + 1]);
        let mut out = [0.0f32; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bot = c[k] + (d[k] - c[k]) * fx;
            out[k] = top + (bot - top) * fy;
        }
        Some(out)
    }
}

/// One station along a caster's ground ray: the shadow core's and the lit references' colours.
#[derive(Debug, Clone, Copy)]
struct Station {
    /// Distance from the feet (metres).
    s: f64,
    core: [f32; 3],
    reference: [f32; 3],
    /// 1 − core/reference luminance.
    darkness: f64,
}

/// A caster on the ground.
struct Ground {
    x: f64,
    z: f64,
    height: f64,
}

/// The stations from `from` to `to` (fractions of the height) along azimuth `azimuth`; `None`
/// where the core or both references are hidden or outside.
fn profile(
    work: &Work,
    proj: &GroundProjector,
    g: &Ground,
    azimuth: f64,
    (from, to): (f64, f64),
) -> Vec<Option<Station>> {
    let d = shadow_direction(azimuth);
    let n = DVec2::new(-d.y, d.x);
    let k = g.height / REF_HEIGHT_M;
    let step = STEP_FRAC * g.height;
    let count = (((to - from) * g.height) / step).floor() as usize + 1;
    let at = |s: f64, t: f64| {
        let q = DVec2::new(g.x, g.z) + d * s + n * (t * k);
        proj.project(q.x, q.y).and_then(|px| work.sample(px))
    };
    (0..count)
        .map(|j| {
            let s = from * g.height + j as f64 * step;
            let mut core = [0.0f32; 3];
            let mut nc = 0;
            for t in CORE_OFFSETS_M {
                if let Some(c) = at(s, t) {
                    (0..3).for_each(|i| core[i] += c[i]);
                    nc += 1;
                }
            }
            let mut reference = [0.0f32; 3];
            let mut nr = 0;
            for t in [-REF_OFFSET_M, REF_OFFSET_M] {
                if let Some(c) = at(s, t) {
                    (0..3).for_each(|i| reference[i] += c[i]);
                    nr += 1;
                }
            }
            if nc == 0 || nr == 0 {
                return None;
            }
            let core = core.map(|v| v / nc as f32);
            let reference = reference.map(|v| v / nr as f32);
            let lr = luminance(reference);
            if lr <= 1e-5 {
                return None;
            }
            let darkness = (1.0 - f64::from(luminance(core) / lr)).clamp(-1.0, 1.0);
            Some(Station {
                s,
                core,
                reference,
                darkness,
            })
        })
        .collect()
}

/// The darker run that starts at the feet: the prefix of the profile that maximises
/// Σ (darkness − threshold) · step.
#[derive(Debug, Clone, Copy)]
struct Run {
    /// The score (metres × darkness above the threshold).
    score: f64,
    /// Index of the run's last station.
    end: usize,
    /// Its end, metres from the feet (half a step past the last station).
    length: f64,
    /// Mean darkness of its stations.
    mean_darkness: f64,
    /// No visible station follows the run: its end may be hidden (a lower bound).
    censored: bool,
}

fn best_run(stations: &[Option<Station>], threshold: f64, step: f64, max_gap: f64) -> Option<Run> {
    let first = stations.iter().flatten().next()?;
    let start = stations
        .first()
        .and_then(|s| s.map(|s| s.s))
        .unwrap_or(first.s);
    if first.s - start > max_gap {
        return None;
    }
    let (mut cum, mut best, mut end) = (0.0, 0.0, None);
    for (j, st) in stations.iter().enumerate() {
        if let Some(st) = st {
            cum += (st.darkness - threshold) * step;
            if cum > best {
                best = cum;
                end = Some(j);
            }
        }
    }
    let end = end?;
    let run: Vec<&Station> = stations[..=end].iter().flatten().collect();
    let mean_darkness = run.iter().map(|s| s.darkness).sum::<f64>() / run.len() as f64;
    let censored = stations[end + 1..].iter().all(Option::is_none);
    Some(Run {
        score: best,
        end,
        length: stations[end].map(|s| s.s).unwrap_or(0.0) + 0.5 * step,
        mean_darkness,
        censored,
    })
}

/// Angle difference wrapped to (−π, π].
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if r <= -std::f64::consts::PI {
        r + t
    } else {
        r
    }
}

/// Estimate the sun from the cast shadows of `casters` (see the module doc of [`super`]).
/// `hidden` are further image boxes whose ground is not visible (other people, cars).
pub fn estimate_sun(
    photo: &RgbImage,
    camera: &Camera,
    casters: &[Caster],
    hidden: &[[f64; 4]],
) -> Result<SunFinding, LightingError> {
    search(Pixels::Photo(photo), camera, casters, hidden)
}

/// [`estimate_sun`] on the photo that `sun` was read from.
pub fn estimate_sun_in(
    sun: &SunPhoto,
    camera: &Camera,
    casters: &[Caster],
    hidden: &[[f64; 4]],
) -> Result<SunFinding, LightingError> {
    search(Pixels::Read(sun), camera, casters, hidden)
}

/// The pixels the search reads: the photo (read only if a caster is searched) or its reading.
enum Pixels<'a> {
    Photo(&'a RgbImage),
    Read(&'a SunPhoto),
}

fn search(
    pixels: Pixels<'_>,
    camera: &Camera,
    casters: &[Caster],
    hidden: &[[f64; 4]],
) -> Result<SunFinding, LightingError> {
    check_size(
        match pixels {
            Pixels::Photo(p) => p.dimensions(),
            Pixels::Read(s) => s.size,
        },
        camera,
    )?;
    let mut casters: Vec<&Caster> = casters
        .iter()
        .filter(|c| c.height_m.is_finite() && c.height_m > 0.0 && c.foot_px.is_finite())
        .collect();
    if casters.is_empty() {
        return Ok(SunFinding::NoSun(
            "nobody stands in view to cast a shadow".into(),
        ));
    }
    casters.sort_by(|a, b| {
        let h = |c: &Caster| c.bbox[3] - c.bbox[1];
        h(b).total_cmp(&h(a))
    });
    casters.truncate(MAX_CASTERS);
    let mut boxes: Vec<[f64; 4]> = casters.iter().map(|c| c.bbox).collect();
    boxes.extend_from_slice(hidden);
    let read;
    let sun = match pixels {
        Pixels::Photo(p) => {
            read = SunPhoto::new(p);
            &read
        }
        Pixels::Read(s) => s,
    };
    let work = Work::new(sun, &boxes);
    let proj = GroundProjector::new(camera);
    let grounds: Vec<Ground> = casters
        .iter()
        .filter_map(|c| {
            let p = camera.ground_point(c.foot_px).ok()?;
            Some(Ground {
                x: p.x,
                z: p.z,
                height: c.height_m,
            })
        })
        .collect();
    if grounds.is_empty() {
        return Ok(SunFinding::NoSun(
            "no caster's feet are on the ground in front of the camera".into(),
        ));
    }

    // Coarse search: every caster's short profile at every azimuth.
    let short = (START_FRAC, SHORT_FRAC);
    let score_at = |g: &Ground, az: f64| -> Option<Run> {
        let st = profile(&work, &proj, g, az, short);
        best_run(
            &st,
            DARKNESS_THRESHOLD,
            STEP_FRAC * g.height,
            MAX_START_GAP_FRAC * g.height,
        )
    };
    let azimuths: Vec<f64> = (0..COARSE_STEPS)
        .map(|k| -std::f64::consts::PI + std::f64::consts::TAU * k as f64 / COARSE_STEPS as f64)
        .collect();
    let table: Vec<Vec<f64>> = grounds
        .iter()
        .map(|g| {
            azimuths
                .iter()
                .map(|&a| score_at(g, a).map_or(0.0, |r| r.score))
                .collect()
        })
        .collect();
    let total = |k: usize| table.iter().map(|row| row[k]).sum::<f64>();
    let coarse = (0..COARSE_STEPS)
        .max_by(|&a, &b| total(a).total_cmp(&total(b)))
        .unwrap_or(0);
    if total(coarse) <= 0.0 {
        return Ok(SunFinding::NoSun(
            "no cast shadow at anyone's feet (overcast, indoors or night?)".into(),
        ));
    }
    // Fine search around it.
    let mut best = (azimuths[coarse], f64::NEG_INFINITY);
    let fine_n = (FINE_SPAN_DEG / FINE_STEP_DEG) as i32;
    for i in -fine_n..=fine_n {
        let a = azimuths[coarse] + (f64::from(i) * FINE_STEP_DEG).to_radians();
        let s: f64 = grounds
            .iter()
            .map(|g| score_at(g, a).map_or(0.0, |r| r.score))
            .sum();
        if s > best.1 {
            best = (a, s);
        }
    }
    let azimuth = wrap(best.0);

    // Who supports it: a shadow along it, and the caster's own best direction close to it.
    let mut support = Vec::new();
    let mut with_data = 0usize;
    for (i, g) in grounds.iter().enumerate() {
        let st = profile(&work, &proj, g, azimuth, short);
        if st.iter().flatten().count() >= 3 {
            with_data += 1;
        }
        let Some(run) = best_run(
            &st,
            DARKNESS_THRESHOLD,
            STEP_FRAC * g.height,
            MAX_START_GAP_FRAC * g.height,
        ) else {
            continue;
        };
        let own = (0..COARSE_STEPS)
            .max_by(|&a, &b| table[i][a].total_cmp(&table[i][b]))
            .map_or(azimuth, |k| azimuths[k]);
        if run.score >= MIN_CASTER_SCORE && wrap(own - azimuth).abs() <= AGREE_DEG.to_radians() {
            support.push((i, run));
        }
    }
    let needed = with_data.div_ceil(2).max(1);
    if support.len() < needed {
        return Ok(SunFinding::NoSun(format!(
            "the darker ground at the feet of {} of {with_data} people does not line up into one sun direction",
            support.len()
        )));
    }
    if support.len() == 1 && support[0].1.score < SINGLE_CASTER_FACTOR * MIN_CASTER_SCORE {
        return Ok(SunFinding::NoSun(
            "only one faint shadow-like run at one person's feet".into(),
        ));
    }
    let mean_dark =
        support.iter().map(|(_, r)| r.mean_darkness).sum::<f64>() / support.len() as f64;
    if mean_dark < MIN_MEAN_DARKNESS {
        return Ok(SunFinding::NoSun(format!(
            "the darker runs at the feet are too faint ({:.0} % darker than the ground beside them) to be sun shadows",
            100.0 * mean_dark
        )));
    }

    // Length, colour and tip of each supporting shadow along the full ray.
    let long_to = 1.0 / MIN_ELEVATION_DEG.to_radians().tan();
    let mut lengths: Vec<(f64, bool)> = Vec::new();
    let (mut core_sum, mut ref_sum) = ([0.0f64; 3], [0.0f64; 3]);
    let mut tip_points: Vec<(f64, f64, f64)> = Vec::new(); // (offset from tip / scale, darkness / mean, scale)
    for (i, short_run) in &support {
        let g = &grounds[*i];
        let st = profile(&work, &proj, g, azimuth, (START_FRAC, long_to));
        let step = STEP_FRAC * g.height;
        let half = 0.5 * short_run.mean_darkness;
        let Some(run) = best_run(&st, half, step, MAX_START_GAP_FRAC * g.height) else {
            continue;
        };
        lengths.push((g.height / run.length, run.censored));
        for s in st[..=run.end].iter().flatten() {
            if s.s <= 0.8 * run.length {
                for c in 0..3 {
                    core_sum[c] += f64::from(s.core[c]);
                    ref_sum[c] += f64::from(s.reference[c]);
                }
            }
        }
        let k = g.height / REF_HEIGHT_M;
        for s in st.iter().flatten() {
            let x = s.s - run.length;
            if x.abs() <= 2.0 * TIP_WIDTHS_M[TIP_WIDTHS_M.len() - 1] * k {
                tip_points.push((x / k, s.darkness / run.mean_darkness.max(1e-3), k));
            }
        }
    }
    if lengths.is_empty() {
        return Ok(SunFinding::NoSun(
            "the shadows' lengths could not be measured".into(),
        ));
    }
    // Elevation: median of the uncensored shadows' tan e = height / length (all, if every one
    // runs out of view).
    let mut tans: Vec<f64> = lengths.iter().filter(|l| !l.1).map(|l| l.0).collect();
    if tans.is_empty() {
        tans = lengths.iter().map(|l| l.0).collect();
    }
    tans.sort_by(f64::total_cmp);
    let elevation = tans[tans.len() / 2].atan();

    let ratio = [0, 1, 2].map(|c| (core_sum[c] / ref_sum[c].max(1e-9)) as f32);
    let lum_core = luminance(core_sum.map(|v| v as f32));
    let lum_ref = luminance(ref_sum.map(|v| v as f32)).max(1e-9);
    let keep = (lum_core / lum_ref).clamp(0.0, 1.0);
    let tint = ratio.map(|r| if keep > 1e-3 { r / keep } else { 1.0 });

    Ok(SunFinding::Found(SunEstimate {
        azimuth,
        elevation,
        hardness: tip_hardness(&tip_points),
        density: 1.0 - keep,
        tint,
        casters: support.len(),
    }))
}

/// Hardness from the shadows' tips: the ramp width (of [`TIP_WIDTHS_M`]) that best fits the
/// normalised darkness around the tips, mapped to 1 (narrowest) … 0 (widest) on a log scale.
fn tip_hardness(points: &[(f64, f64, f64)]) -> f32 {
    if points.len() < 4 {
        return 0.5;
    }
    let sse = |w: f64| -> f64 {
        points
            .iter()
            .map(|&(x, d, _)| {
                let m = (0.5 - x / w).clamp(0.0, 1.0);
                (d.clamp(-0.5, 1.5) - m).powi(2)
            })
            .sum()
    };
    let best = TIP_WIDTHS_M
        .iter()
        .enumerate()
        .min_by(|a, b| sse(*a.1).total_cmp(&sse(*b.1)))
        .map_or(0, |(i, _)| i);
    1.0 - best as f32 / (TIP_WIDTHS_M.len() - 1) as f32
}
