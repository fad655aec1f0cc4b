//! Vanishing-point detection and the joint camera refinement.
//!
//! Two stages:
//!
//! 1. **Detection in the image** (multi-model RANSAC in homogeneous coordinates, so vanishing
//!    points at infinity are ordinary points with `w = 0`): the zenith VP from near-vertical
//!    segments, then up to [`MAX_HORIZONTAL`] further VPs by sequential RANSAC on the rest.
//!    Hypotheses for the focal length and orientation (from the zenith, from pairs of VPs taken
//!    as horizontal, from single VPs at the prior roll) are then scored by the length of the
//!    segments they explain: those through the zenith they imply or through a detected VP on
//!    their horizon ([`initialise`]).
//! 2. **Joint refinement on the Gaussian sphere**: pitch θ, roll φ, ln f and one azimuth ψₖ per
//!    horizontal direction (two Manhattan directions share one azimuth, ψ and ψ + 90°) minimise
//!    the robust (Cauchy) sum of the segments' interpretation-plane residuals `n·d`, each
//!    weighted by the segment's length, plus the Gaussian priors on θ, φ and f (EXIF or the
//!    generic prior). The covariance is the inverse Gauss–Newton Hessian.
//!
//! # Conventions
//!
//! Pixels and angles as in [`crate::camera`]. The camera-frame ray of pixel `(x, y)` is
//! `(x − cx, −(y − cy), −f)`; world up `(0, 1, 0)` seen from the camera is
//! `u = Rᵀ·ŷ = (−sin φ cos θ, cos φ cos θ, sin θ)`; the horizontal world direction of azimuth ψ is
//! `(sin ψ, 0, −cos ψ)`. VPs are reported as homogeneous pixel coordinates `[x, y, w]`
//! (`w = 0`: at infinity in direction `(x, y)`).

// Small dense linear algebra (Jacobi, Cholesky, normal equations) reads best with index loops.
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DVec2, DVec3};
use rand::{Rng, SeedableRng};

use super::lsd::Segment;

mod evidence;
pub use evidence::{image_residuals, ImageResiduals};

/// Most horizontal VPs searched for after the zenith.
pub const MAX_HORIZONTAL: usize = 4;
/// RANSAC inlier threshold on the sine of the angle between a segment and the line joining its
/// midpoint to the VP: sin 1.5° (typical of VP detectors on 640×480 images, e.g. Tardif 2009 uses
/// ~2 px endpoint distance; tuned on the even half of the development set).
const INLIER_SIN: f64 = 0.026;
/// Segments whose direction is within this angle of the image vertical may vote for the zenith:
/// 35° (covers roll up to ~25° plus perspective convergence at pitches up to ~±40°).
const VERTICAL_CANDIDATE_RAD: f64 = 35.0 * std::f64::consts::PI / 180.0;
/// RANSAC iterations per VP (pairs of segments; with 30 % inliers a pair is clean with p = 0.09,
/// so 300 draws miss with probability < 1e-12).
const RANSAC_ITERS: usize = 300;
/// Smallest support (sum of inlier lengths, in units of the image's larger side) for a VP.
const MIN_SUPPORT: f64 = 0.6;
/// Smallest number of inlier segments for a VP.
const MIN_INLIERS: usize = 4;
/// A horizontal VP candidate is accepted on a horizon hypothesis if its ray's elevation above
/// the horizontal plane is below this: 2° (tuned on the even half of the development set).
const HORIZON_ELEVATION_TOL: f64 = 2.0 * std::f64::consts::PI / 180.0;
/// Smallest distance of the zenith from the principal point, in units of the larger image side:
/// 0.5. The zenith lies f / tan|pitch| from the principal point, so this allows |pitch| up to 63°
/// for a normal lens (f = the larger side) and up to 31° for the widest of [`FOCAL_RANGE`].
const ZENITH_MIN_DISTANCE: f64 = 0.5;
/// Largest roll a pair of horizontal VPs may imply for its hypothesis to be tried: 0.8 rad (46°).
const MAX_PAIR_ROLL: f64 = 0.8;
/// Two horizontal directions count as a Manhattan pair if |cos| of their angle is below sin 5°.
const MANHATTAN_SIN: f64 = 0.087_155_742_747_658_17;
/// Score factor of a hypothesis whose horizontal VPs include a Manhattan pair: 1.05, a small
/// preference for the hypothesis that also explains orthogonality.
const MANHATTAN_BONUS: f64 = 1.05;
/// Weight of the focal prior in the hypothesis score, in units of the larger image side of
/// segment length per squared sigma: 0.01, small enough that only near-ties between hypotheses
/// that explain the same segments are decided by it (typical photos have 20–60 sides of segments).
const PRIOR_TIE_WEIGHT: f64 = 0.01;
/// Weight of the camera-orientation plausibility prior in the hypothesis score, in units of the
/// larger image side of segment length: 0.3 per unit of `ln(1 + z²)` for pitch and roll (`z` in
/// sigmas; a Cauchy prior). Segments of one structure (a parked car, a fence, a car's side) are
/// not independent evidence, so a bundle or two that imply an implausible camera are more likely
/// clutter than a steeply tilted photo: a camera pitched −30° and rolled −18° must explain about
/// 1.3 sides of segments (two typical bundles) more than a level one. The prior's cost grows only
/// logarithmically, so a strongly tilted camera that the lines clearly show (a building photo
/// has 20–60 sides of segments) still wins.
const PLAUSIBILITY_WEIGHT: f64 = 0.3;
/// Sigma of the roll in the plausibility prior: 5°, so |roll| beyond ~10° (2σ) is uncommon. A
/// judgement, not a fit: photographers level their shots (phone camera apps show a level guide),
/// vehicle, dash and surveillance cameras are mounted level, and a strongly tilted horizon is
/// usually deliberate and then clearly shown by the lines. The refinement keeps the wider
/// [`super::PRIOR_ROLL_SIGMA`] so that a roll the lines show is not pulled back; this sigma only
/// ranks the discrete interpretations. The pitch uses its prior sigma
/// ([`super::PRIOR_PITCH_SIGMA`], 15°).
const PLAUSIBLE_ROLL_SIGMA: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// Assignment gate of the refinement on the sphere: |n·d| < sin 2°.
const ASSIGN_SIN: f64 = 0.035;
/// Cauchy scale of the robust refinement, in units of the robust residual spread.
const CAUCHY_SCALE: f64 = 2.5;
/// Number of non-azimuth parameters of the refinement: pitch, roll, ln f, principal point x, y.
const NP_FIXED: usize = 5;
/// Prior sigma of the principal point offset from the image centre, as a fraction of the larger
/// side: 2 % (lens–sensor decentring of consumer cameras; the York Urban calibration has 2.4 %
/// of the height in y).
pub const PP_SIGMA: f64 = 0.02;
/// Whether the principal point is refined as a nuisance parameter (with the [`PP_SIGMA`] prior)
/// when the user gave none. Off: on the even half of the development set it changed the horizon
/// AUC by < 0.1 % and on synthetic Manhattan scenes its correlation with f pulled f off by 4 %.
const ESTIMATE_PRINCIPAL_POINT: bool = false;
/// Inflation of the robust residual spread for the covariance: segment errors are correlated
/// (lens distortion, imperfect world lines, shared edges), so the independent-noise covariance is
/// too optimistic. Set so that median |error|/sigma ≈ 0.67 on the even half of the development
/// set.
const NOISE_INFLATION: f64 = 8.0;
/// Plausible focal range as a multiple of the image's larger side: 0.3 (a ~13 mm-equivalent
/// ultra-wide is 0.42) to 5 (a ~150 mm-equivalent telephoto is 4.5).
pub const FOCAL_RANGE: (f64, f64) = (0.3, 5.0);

/// A VP found in the image.
#[derive(Debug, Clone)]
pub struct FoundVp {
    /// Homogeneous pixel coordinates `[x, y, w]`.
    pub point: [f64; 3],
    /// Indices of the inlier segments.
    pub inliers: Vec<usize>,
    /// Sum of inlier lengths, pixels.
    pub support: f64,
}

/// What the image-space detection found.
#[derive(Debug, Clone, Default)]
pub struct Detection {
    /// The zenith (vertical) VP, if found.
    pub zenith: Option<FoundVp>,
    /// Other VPs (candidates for horizontal directions), strongest first.
    pub others: Vec<FoundVp>,
}

struct Line {
    m: DVec2,
    dir: DVec2,
    len: f64,
    /// Homogeneous line through the endpoints in normalised coordinates.
    l: DVec3,
}

/// Image geometry helpers shared by the stages.
pub struct Frame {
    /// Principal point, pixels.
    pub pp: DVec2,
    /// Normalisation scale (the larger image side), pixels.
    pub scale: f64,
}

impl Frame {
    fn norm(&self, p: [f64; 2]) -> DVec2 {
        (DVec2::new(p[0], p[1]) - self.pp) / self.scale
    }
    /// Pixel homogeneous → the normalised homogeneous coordinates of [`Line`]s (the inverse of
    /// [`Self::to_pixel`], up to scale).
    fn normalise_pixel(&self, p: [f64; 3]) -> DVec3 {
        DVec3::new(
            p[0] - p[2] * self.pp.x,
            p[1] - p[2] * self.pp.y,
            p[2] * self.scale,
        )
    }
    /// Normalised homogeneous VP → pixel homogeneous.
    fn to_pixel(&self, v: DVec3) -> [f64; 3] {
        let v = v.normalize();
        [
            v.x * self.scale + v.z * self.pp.x,
            v.y * self.scale + v.z * self.pp.y,
            v.z,
        ]
    }
}

fn lines_of(segs: &[Segment], fr: &Frame) -> Vec<Line> {
    segs.iter()
        .map(|s| {
            let a = fr.norm(s.p1);
            let b = fr.norm(s.p2);
            let d = b - a;
            let len = d.length();
            Line {
                m: 0.5 * (a + b),
                dir: if len > 0.0 { d / len } else { DVec2::X },
                len,
                l: a.extend(1.0).cross(b.extend(1.0)),
            }
        })
        .collect()
}

/// Sine of the angle between a segment and the line from its midpoint to the VP `v`.
fn residual(line: &Line, v: DVec3) -> f64 {
    let d = DVec2::new(v.x - v.z * line.m.x, v.y - v.z * line.m.y);
    let n = d.length();
    if n < 1e-12 {
        return 1.0;
    }
    (line.dir.perp_dot(d) / n).abs()
}

/// Symmetric 3×3 eigenvector of the smallest eigenvalue (cyclic Jacobi).
fn smallest_eigvec(m: DMat3) -> DVec3 {
    let mut a = [
        [m.x_axis.x, m.y_axis.x, m.z_axis.x],
        [m.x_axis.y, m.y_axis.y, m.z_axis.y],
        [m.x_axis.z, m.y_axis.z, m.z_axis.z],
    ];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-300 {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let akp = a[k][p];
                let akq = a[k][q];
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let apk = a[p][k];
                let aqk = a[q][k];
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let vp = row[p];
                let vq = row[q];
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut best = 0;
    for i in 1..3 {
        if a[i][i] < a[best][best] {
            best = i;
        }
    }
    DVec3::new(v[0][best], v[1][best], v[2][best])
}

/// Least-squares VP of the given lines (length-weighted algebraic error), homogeneous.
fn fit_vp(lines: &[Line], idx: &[usize]) -> DVec3 {
    let mut m = DMat3::ZERO;
    for &i in idx {
        let l = lines[i].l;
        let n = l.truncate().length().max(1e-12);
        let l = l / n;
        let w = lines[i].len;
        m += DMat3::from_cols(l * l.x, l * l.y, l * l.z) * w;
    }
    smallest_eigvec(m)
}

fn ransac(
    lines: &[Line],
    cand: &[usize],
    voters: &[usize],
    rng: &mut rand::rngs::StdRng,
    accept: &dyn Fn(DVec3) -> bool,
) -> Option<(DVec3, Vec<usize>, f64)> {
    if cand.len() < 2 {
        return None;
    }
    // Length-weighted sampling through a cumulative table.
    let mut cum = Vec::with_capacity(cand.len());
    let mut acc = 0.0;
    for &i in cand {
        acc += lines[i].len;
        cum.push(acc);
    }
    let draw = |rng: &mut rand::rngs::StdRng| {
        let r = rng.random_range(0.0..acc);
        cand[cum.partition_point(|&c| c < r).min(cand.len() - 1)]
    };
    let score = |v: DVec3| -> f64 {
        voters
            .iter()
            .filter(|&&i| residual(&lines[i], v) < INLIER_SIN)
            .map(|&i| lines[i].len)
            .sum()
    };
    let mut best: Option<(DVec3, f64)> = None;
    for _ in 0..RANSAC_ITERS {
        let (a, b) = (draw(rng), draw(rng));
        if a == b {
            continue;
        }
        let v = lines[a].l.cross(lines[b].l);
        if v.length_squared() < 1e-24 {
            continue;
        }
        let v = v.normalize();
        if !accept(v) {
            continue;
        }
        let s = score(v);
        if best.is_none_or(|(_, bs)| s > bs) {
            best = Some((v, s));
        }
    }
    let (mut v, _) = best?;
    // Refit on the inliers twice.
    for _ in 0..2 {
        let inl: Vec<usize> = voters
            .iter()
            .copied()
            .filter(|&i| residual(&lines[i], v) < INLIER_SIN)
            .collect();
        if inl.len() < 2 {
            break;
        }
        let nv = fit_vp(lines, &inl);
        if accept(nv) {
            v = nv;
        }
    }
    let inl: Vec<usize> = voters
        .iter()
        .copied()
        .filter(|&i| residual(&lines[i], v) < INLIER_SIN)
        .collect();
    let s = inl.iter().map(|&i| lines[i].len).sum();
    Some((v, inl, s))
}

/// Whether a zenith at the normalised homogeneous point `v` is plausible: at infinity, or at least
/// [`ZENITH_MIN_DISTANCE`] from the principal point and more above/below it than beside it (roll
/// below 45°).
fn zenith_plausible(v: DVec3) -> bool {
    v.z.abs() < 1e-9 || {
        let p = v.truncate() / v.z;
        p.length() > ZENITH_MIN_DISTANCE && (p.y.abs() > p.x.abs())
    }
}

/// Detect the zenith and other VPs among the segments.
pub fn detect(segs: &[Segment], fr: &Frame, seed: u64) -> Detection {
    let lines = lines_of(segs, fr);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let all: Vec<usize> = (0..lines.len()).collect();
    let cos_tol = VERTICAL_CANDIDATE_RAD.cos();
    let vertical: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| lines[i].dir.y.abs() > cos_tol)
        .collect();
    let zen_ok = |v: DVec3| zenith_plausible(v);
    let ok = |(_, inl, s): &(DVec3, Vec<usize>, f64)| inl.len() >= MIN_INLIERS && *s >= MIN_SUPPORT;
    let mut det = Detection::default();
    let mut used = vec![false; lines.len()];
    if let Some(z) = ransac(&lines, &vertical, &vertical, &mut rng, &zen_ok).filter(ok) {
        for &i in &z.1 {
            used[i] = true;
        }
        det.zenith = Some(FoundVp {
            point: fr.to_pixel(z.0),
            inliers: z.1,
            support: z.2 * fr.scale,
        });
    }
    let any = |_: DVec3| true;
    for _ in 0..MAX_HORIZONTAL {
        let rest: Vec<usize> = all.iter().copied().filter(|&i| !used[i]).collect();
        let Some(h) = ransac(&lines, &rest, &rest, &mut rng, &any).filter(ok) else {
            break;
        };
        for &i in &h.1 {
            used[i] = true;
        }
        det.others.push(FoundVp {
            point: fr.to_pixel(h.0),
            inliers: h.1,
            support: h.2 * fr.scale,
        });
    }
    det
}

/// Camera-frame ray of a homogeneous pixel VP for focal `f`.
pub fn ray(p: [f64; 3], pp: DVec2, f: f64) -> DVec3 {
    DVec3::new(p[0] - p[2] * pp.x, -(p[1] - p[2] * pp.y), -p[2] * f).normalize()
}

/// World up seen from the camera, `u = Rz(φ)·Rx(θ)·ŷ`.
pub fn up_of(pitch: f64, roll: f64) -> DVec3 {
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    DVec3::new(-sr * cp, cr * cp, sp)
}

/// The zenith VP (homogeneous pixel `[x, y, w]`, `w = 0` at infinity) of a camera with the given
/// up vector ([`up_of`]), focal `f` and principal point `pp`.
pub fn zenith_pixel(up: DVec3, f: f64, pp: DVec2) -> [f64; 3] {
    let w = -up.z;
    [pp.x * w + f * up.x, pp.y * w - f * up.y, w]
}

/// Pitch and roll from the camera-frame up vector (sign chosen so that up is "up" in the image).
pub fn pitch_roll_of_up(u: DVec3) -> (f64, f64) {
    let u = if u.y < 0.0 { -u } else { u }.normalize();
    (u.z.clamp(-1.0, 1.0).asin(), (-u.x).atan2(u.y))
}

fn rot_t(pitch: f64, roll: f64) -> DMat3 {
    // Rᵀ = (Rx(−θ)·Rz(−φ))ᵀ = Rz(φ)·Rx(θ).
    DMat3::from_rotation_z(roll) * DMat3::from_rotation_x(pitch)
}

fn horiz_dir(pitch: f64, roll: f64, psi: f64) -> DVec3 {
    rot_t(pitch, roll) * DVec3::new(psi.sin(), 0.0, -psi.cos())
}

/// Azimuth of a camera-frame direction after removing its vertical component.
fn azimuth_of(d: DVec3, pitch: f64, roll: f64) -> f64 {
    let w = rot_t(pitch, roll).transpose() * d;
    w.x.atan2(-w.z)
}

/// Elevation (radians) of a camera-frame direction above the horizontal plane.
fn elevation(d: DVec3, up: DVec3) -> f64 {
    d.dot(up).clamp(-1.0, 1.0).asin().abs()
}

/// Gaussian prior on one parameter (mean, sigma); `None` sigma = fixed at the mean.
#[derive(Debug, Clone, Copy)]
pub struct Prior {
    /// Mean.
    pub mean: f64,
    /// Standard deviation; 0 fixes the parameter.
    pub sigma: f64,
}

/// Starting point of the refinement.
#[derive(Debug, Clone)]
pub struct Init {
    /// Pitch, radians.
    pub pitch: f64,
    /// Roll, radians.
    pub roll: f64,
    /// Focal, pixels.
    pub focal: f64,
    /// Horizontal VP indices into `Detection::others` that lie on the horizon.
    pub horizontal: Vec<usize>,
    /// Pairs of (indices into `horizontal`) judged orthogonal (Manhattan).
    pub manhattan: Option<(usize, usize)>,
    /// Whether the vertical direction takes part in the refinement (a zenith VP agrees with the
    /// hypothesis, or enough segments pass through the zenith it implies).
    pub use_zenith: bool,
    /// Score of the hypothesis: length of the segments through its VPs (units of the larger side).
    pub score: f64,
}

/// Length of the segments (in units of the frame's scale) that pass within [`INLIER_SIN`] of one
/// of the homogeneous pixel points `vps`; and, separately, of those whose best point is `vps[0]`.
fn consensus(lines: &[Line], fr: &Frame, vps: &[[f64; 3]]) -> (f64, f64) {
    let norm: Vec<DVec3> = vps.iter().map(|&p| fr.normalise_pixel(p)).collect();
    let (mut all, mut first) = (0.0, 0.0);
    for l in lines {
        let mut best = (INLIER_SIN, None);
        for (k, v) in norm.iter().enumerate() {
            let r = residual(l, *v);
            if r < best.0 {
                best = (r, Some(k));
            }
        }
        match best.1 {
            Some(0) => {
                all += l.len;
                first += l.len;
            }
            Some(_) => all += l.len,
            None => {}
        }
    }
    (all, first)
}

/// Choose the horizon/focal hypothesis best supported by the segments.
///
/// Hypotheses: for each candidate focal (the prior, and every pair of detected VPs that would be
/// orthogonal), the orientation implied by the zenith VP, by every pair of detected VPs taken as
/// two horizontal directions, by every single detected VP taken as horizontal at the prior roll,
/// and the prior itself. Each is scored by the total length of the segments that pass through one
/// of its VPs: the zenith it implies and the detected VPs that lie on its horizon. A wrong zenith
/// (for example ground lines steep in the image, mistaken for verticals) then loses to the
/// hypothesis that explains those lines as horizontal. The score is charged a heavy-tailed
/// plausibility cost of the camera's pitch and roll (`PLAUSIBILITY_WEIGHT`), so that a pair of
/// clutter VPs implying a steeply tilted camera loses to a level reading of fewer segments.
pub fn initialise(segs: &[Segment], det: &Detection, fr: &Frame, priors: &[Prior; 3]) -> Init {
    let (pp, scale) = (fr.pp, fr.scale);
    let (pitch0, roll0, focal_prior) = (priors[0].mean, priors[1].mean, priors[2].mean.exp());
    // Prior cost of a hypothesis: the Cauchy plausibility cost of pitch and roll and the
    // quadratic tie-breaking cost of ln f (a parameter with sigma 0 is the user's: every
    // hypothesis takes its value, so it costs nothing).
    let prior_cost = |x: [f64; 3]| -> f64 {
        let z = |i: usize, s: f64| ((x[i] - priors[i].mean) / s).powi(2);
        let mut c = 0.0;
        if priors[0].sigma > 0.0 {
            c += PLAUSIBILITY_WEIGHT * z(0, priors[0].sigma).ln_1p();
        }
        if priors[1].sigma > 0.0 {
            c += PLAUSIBILITY_WEIGHT * z(1, PLAUSIBLE_ROLL_SIGMA.min(priors[1].sigma)).ln_1p();
        }
        if priors[2].sigma > 0.0 {
            c += PRIOR_TIE_WEIGHT * z(2, priors[2].sigma);
        }
        c
    };
    let lines = lines_of(segs, fr);
    let (fmin, fmax) = (FOCAL_RANGE.0 * scale, FOCAL_RANGE.1 * scale);
    let mut focals = vec![focal_prior];
    let rel = |p: [f64; 3]| -> Option<DVec2> {
        (p[2].abs() > 1e-12).then(|| DVec2::new(p[0] / p[2], p[1] / p[2]) - pp)
    };
    if let Some(z) = det.zenith.as_ref().and_then(|z| rel(z.point)) {
        for h in det.others.iter().filter_map(|h| rel(h.point)) {
            let f2 = -z.dot(h);
            if f2 > 0.0 {
                focals.push(f2.sqrt());
            }
        }
    }
    let hs: Vec<Option<DVec2>> = det.others.iter().map(|h| rel(h.point)).collect();
    for i in 0..hs.len() {
        for j in (i + 1)..hs.len() {
            if let (Some(a), Some(b)) = (hs[i], hs[j]) {
                let f2 = -a.dot(b);
                if f2 > 0.0 {
                    focals.push(f2.sqrt());
                }
            }
        }
    }
    focals.retain(|f| (fmin..=fmax).contains(f));
    if priors[2].sigma == 0.0 {
        // The user's focal: the only candidate.
        focals = vec![focal_prior];
    }
    let zenith_tol = HORIZON_ELEVATION_TOL.cos();
    let mut best: Option<Init> = None;
    for &f in &focals {
        let mut orients: Vec<(f64, f64)> = Vec::new();
        if let Some(z) = &det.zenith {
            orients.push(pitch_roll_of_up(ray(z.point, pp, f)));
        }
        let rays: Vec<DVec3> = det.others.iter().map(|h| ray(h.point, pp, f)).collect();
        for i in 0..rays.len() {
            for j in (i + 1)..rays.len() {
                let u = rays[i].cross(rays[j]);
                if u.length() > 1e-6 {
                    let (p, r) = pitch_roll_of_up(u);
                    if r.abs() < MAX_PAIR_ROLL {
                        orients.push((p, r));
                    }
                }
            }
            // Single VP on the horizon with the prior roll: the pitch that makes it horizontal.
            let d = rays[i];
            let mut p = pitch0;
            for _ in 0..20 {
                let e = d.dot(up_of(p, roll0));
                let de = (d.dot(up_of(p + 1e-6, roll0)) - e) / 1e-6;
                if de.abs() < 1e-12 {
                    break;
                }
                p -= e / de;
            }
            if p.is_finite() && p.abs() < 1.2 {
                orients.push((p, roll0));
            }
        }
        orients.push((pitch0, roll0));
        for (pitch, roll) in orients {
            // The user's pitch or roll replace the hypothesis's.
            let pitch = if priors[0].sigma == 0.0 {
                pitch0
            } else {
                pitch
            };
            let roll = if priors[1].sigma == 0.0 { roll0 } else { roll };
            let up = up_of(pitch, roll);
            let horizontal: Vec<usize> = det
                .others
                .iter()
                .enumerate()
                .filter(|(_, h)| elevation(ray(h.point, pp, f), up) < HORIZON_ELEVATION_TOL)
                .map(|(i, _)| i)
                .collect();
            // The zenith this hypothesis implies, then its horizontal VPs.
            let zen = zenith_pixel(up, f, pp);
            let zen_norm = DVec3::new(f * up.x, -f * up.y, -up.z * scale);
            if !zenith_plausible(zen_norm) {
                continue;
            }
            let mut vps = vec![zen];
            vps.extend(horizontal.iter().map(|&i| det.others[i].point));
            let (mut score, vertical) = consensus(&lines, fr, &vps);
            // The zenith takes part in the refinement if the detected one agrees with this
            // hypothesis or enough segments pass through the implied one.
            let detected_agrees = det
                .zenith
                .as_ref()
                .is_some_and(|z| ray(z.point, pp, f).dot(up).abs() > zenith_tol);
            let use_zenith = detected_agrees || vertical >= MIN_SUPPORT;
            // Manhattan pair among the horizontal ones.
            let mut manhattan = None;
            let mut best_m = f64::MAX;
            for a in 0..horizontal.len() {
                for b in (a + 1)..horizontal.len() {
                    let da = ray(det.others[horizontal[a]].point, pp, f);
                    let db = ray(det.others[horizontal[b]].point, pp, f);
                    let c = da.dot(db).abs();
                    if c < MANHATTAN_SIN && c < best_m {
                        best_m = c;
                        manhattan = Some((a, b));
                    }
                }
            }
            if manhattan.is_some() {
                // Orthogonality is a constraint the hypothesis explains: small bonus.
                score *= MANHATTAN_BONUS;
            }
            // An implausible camera must explain clearly more segments than a plausible one.
            score -= prior_cost([pitch, roll, f.ln()]);
            let cand = Init {
                pitch,
                roll,
                focal: f,
                horizontal,
                manhattan,
                use_zenith,
                score,
            };
            if best.as_ref().is_none_or(|b| cand.score > b.score + 1e-9) {
                best = Some(cand);
            }
        }
    }
    best.unwrap_or(Init {
        pitch: pitch0,
        roll: roll0,
        focal: focal_prior,
        horizontal: Vec::new(),
        manhattan: None,
        use_zenith: false,
        score: 0.0,
    })
}

/// Options of [`refine`].
#[derive(Debug, Clone, Copy)]
pub struct RefineOptions {
    /// Priors of pitch, roll, ln f (sigma 0 fixes the value).
    pub priors: [Prior; 3],
    /// Whether the vertical direction takes part (a zenith VP was found).
    pub use_zenith: bool,
    /// The image's larger side, pixels.
    pub scale: f64,
    /// Hold the principal point at `pp`.
    pub pp_fixed: bool,
}

/// Result of the refinement.
#[derive(Debug, Clone)]
pub struct Refined {
    /// Pitch (radians) of the camera with the principal point at the image centre that has the
    /// refined horizon line.
    pub pitch: f64,
    /// Principal point estimated as a nuisance parameter (prior: the image centre).
    pub principal_point: DVec2,
    /// Roll, radians.
    pub roll: f64,
    /// Focal, pixels.
    pub focal: f64,
    /// Standard deviations of pitch, roll (radians) and ln f.
    pub sigma: [f64; 3],
    /// Data-only information (inverse variance) of pitch, roll, ln f (before the priors).
    pub data_info: [f64; 3],
    /// Horizontal directions' VPs (homogeneous pixel) after refinement.
    pub horizontal_vps: Vec<[f64; 3]>,
    /// Zenith VP (homogeneous pixel) after refinement.
    pub zenith_vp: [f64; 3],
    /// Segments assigned to a direction.
    pub assigned: usize,
    /// Whether the vertical direction took part (segments may be assigned to `zenith_vp`).
    pub use_zenith: bool,
}

struct SphereSeg {
    a: DVec2,
    b: DVec2,
    len: f64,
}

fn plane_normal(s: &SphereSeg, f: f64) -> DVec3 {
    let pa = DVec3::new(s.a.x, -s.a.y, -f);
    let pb = DVec3::new(s.b.x, -s.b.y, -f);
    pa.cross(pb).normalize_or_zero()
}

/// Solve a small dense symmetric positive system (Cholesky); returns the inverse too.
fn invert_spd(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut inv = vec![vec![0.0; n]; n];
    for c in 0..n {
        let mut y = vec![0.0; n];
        for i in 0..n {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for k in (i + 1)..n {
                s -= l[k][i] * inv[k][c];
            }
            inv[i][c] = s / l[i][i];
        }
    }
    Some(inv)
}

/// Joint robust refinement of (θ, φ, ln f, ψₖ) with Gaussian priors; see the module doc.
/// `priors` are for pitch, roll, ln f. `segs` in pixels.
pub fn refine(
    segs: &[Segment],
    pp: DVec2,
    det: &Detection,
    init: &Init,
    opts: &RefineOptions,
) -> Refined {
    let RefineOptions {
        priors,
        use_zenith,
        scale,
        pp_fixed,
    } = *opts;
    let ss: Vec<SphereSeg> = segs
        .iter()
        .map(|s| SphereSeg {
            a: DVec2::new(s.p1[0], s.p1[1]) - pp,
            b: DVec2::new(s.p2[0], s.p2[1]) - pp,
            len: s.length(),
        })
        .collect();
    let pp_sigma = PP_SIGMA * scale;
    let pp_fixed = pp_fixed || !ESTIMATE_PRINCIPAL_POINT;
    // Directions: 0 = vertical; then one azimuth per horizontal group (Manhattan pair shares).
    let mut psi: Vec<f64> = Vec::new();
    let mut dir_of_group: Vec<(usize, f64)> = Vec::new(); // (psi index, offset)
    let mut done = vec![false; init.horizontal.len()];
    if let Some((a, b)) = init.manhattan {
        let d = ray(det.others[init.horizontal[a]].point, pp, init.focal);
        psi.push(azimuth_of(d, init.pitch, init.roll));
        dir_of_group.push((0, 0.0));
        dir_of_group.push((0, std::f64::consts::FRAC_PI_2));
        done[a] = true;
        done[b] = true;
    }
    for (k, &h) in init.horizontal.iter().enumerate() {
        if done[k] {
            continue;
        }
        let d = ray(det.others[h].point, pp, init.focal);
        psi.push(azimuth_of(d, init.pitch, init.roll));
        dir_of_group.push((psi.len() - 1, 0.0));
    }
    let free = [
        priors[0].sigma > 0.0,
        priors[1].sigma > 0.0,
        priors[2].sigma > 0.0,
    ];
    let mut x = vec![init.pitch, init.roll, init.focal.ln()];
    for (i, p) in priors.iter().enumerate() {
        if !free[i] {
            x[i] = p.mean;
        }
    }
    x.extend_from_slice(&[0.0, 0.0]);
    x.extend_from_slice(&psi);
    let np = x.len();
    let dirs = |x: &[f64]| -> Vec<DVec3> {
        let mut v = vec![up_of(x[0], x[1])];
        for &(g, off) in &dir_of_group {
            v.push(horiz_dir(x[0], x[1], x[NP_FIXED + g] + off));
        }
        v
    };
    let normal = |s: &SphereSeg, x: &[f64]| -> DVec3 {
        let o = DVec2::new(x[3], x[4]);
        plane_normal(
            &SphereSeg {
                a: s.a - o,
                b: s.b - o,
                len: s.len,
            },
            x[2].exp(),
        )
    };
    // Assignment and robust scale.
    let assign = |x: &[f64]| -> Vec<Option<usize>> {
        let ds = dirs(x);
        ss.iter()
            .map(|s| {
                let n = normal(s, x);
                let mut best = None;
                let mut br = ASSIGN_SIN;
                for (k, d) in ds.iter().enumerate() {
                    if k == 0 && !use_zenith {
                        continue;
                    }
                    let r = n.dot(*d).abs();
                    if r < br {
                        br = r;
                        best = Some(k);
                    }
                }
                best
            })
            .collect()
    };
    let mut hinv: Option<Vec<Vec<f64>>> = None;
    let mut data_info = [0.0; 3];
    let mut asg = assign(&x);
    for outer in 0..4 {
        if outer > 0 {
            asg = assign(&x);
        }
        // Robust scale of length-weighted residuals r·len.
        let ds = dirs(&x);
        let mut rs: Vec<f64> = ss
            .iter()
            .zip(&asg)
            .filter_map(|(s, a)| a.map(|k| (normal(s, &x).dot(ds[k]) * s.len).abs()))
            .collect();
        if rs.len() < 3 {
            break;
        }
        rs.sort_by(f64::total_cmp);
        let sigma_px = NOISE_INFLATION * (1.4826 * rs[rs.len() / 2]).max(0.05);
        let resid = |x: &[f64], out: &mut Vec<f64>| {
            out.clear();
            let ds = dirs(x);
            for (s, a) in ss.iter().zip(&asg) {
                if let Some(k) = a {
                    out.push(normal(s, x).dot(ds[*k]) * s.len / sigma_px);
                }
            }
        };
        for _ in 0..6 {
            let mut r0 = Vec::new();
            resid(&x, &mut r0);
            let w: Vec<f64> = r0
                .iter()
                .map(|r| 1.0 / (1.0 + (r * NOISE_INFLATION / CAUCHY_SCALE).powi(2)))
                .collect();
            // Numeric Jacobian.
            let mut jac = vec![Vec::new(); np];
            let mut tmp = Vec::new();
            for j in 0..np {
                if (j < 3 && !free[j]) || (pp_fixed && (3..NP_FIXED).contains(&j)) {
                    jac[j] = vec![0.0; r0.len()];
                    continue;
                }
                let h = 1e-6;
                let mut xp = x.clone();
                xp[j] += h;
                resid(&xp, &mut tmp);
                // Sign flips of n·d for different k are impossible (same assignment, smooth).
                jac[j] = tmp.iter().zip(&r0).map(|(a, b)| (a - b) / h).collect();
            }
            let mut hm = vec![vec![0.0; np]; np];
            let mut g = vec![0.0; np];
            for i in 0..np {
                for j in 0..=i {
                    let s: f64 = (0..r0.len()).map(|k| w[k] * jac[i][k] * jac[j][k]).sum();
                    hm[i][j] = s;
                    hm[j][i] = s;
                }
                g[i] = (0..r0.len()).map(|k| w[k] * jac[i][k] * r0[k]).sum();
            }
            for i in 0..3 {
                data_info[i] = hm[i][i];
            }
            for i in 0..3 {
                if free[i] {
                    let iv = 1.0 / (priors[i].sigma * priors[i].sigma);
                    hm[i][i] += iv;
                    g[i] += iv * (x[i] - priors[i].mean);
                } else {
                    for j in 0..np {
                        hm[i][j] = 0.0;
                        hm[j][i] = 0.0;
                    }
                    hm[i][i] = 1.0;
                    g[i] = 0.0;
                }
            }
            for i in 3..NP_FIXED {
                if pp_fixed {
                    for j in 0..np {
                        hm[i][j] = 0.0;
                        hm[j][i] = 0.0;
                    }
                    hm[i][i] = 1.0;
                    g[i] = 0.0;
                } else {
                    let iv = 1.0 / (pp_sigma * pp_sigma);
                    hm[i][i] += iv;
                    g[i] += iv * x[i];
                }
            }
            for (j, row) in hm.iter_mut().enumerate().skip(NP_FIXED) {
                // Weak regulariser so azimuths without support stay defined.
                row[j] += 1e-6;
            }
            let Some(inv) = invert_spd(&hm) else {
                break;
            };
            let step: Vec<f64> = (0..np)
                .map(|i| -(0..np).map(|j| inv[i][j] * g[j]).sum::<f64>())
                .collect();
            hinv = Some(inv);
            for i in 0..np {
                x[i] += step[i];
            }
            // Keep the focal in range.
            x[2] = x[2].clamp((FOCAL_RANGE.0 * scale).ln(), (FOCAL_RANGE.1 * scale).ln());
            if step.iter().map(|s| s.abs()).fold(0.0, f64::max) < 1e-7 {
                break;
            }
        }
    }
    let mut sigma = [0.0; 3];
    for i in 0..3 {
        sigma[i] = match &hinv {
            Some(inv) if free[i] => inv[i][i].max(0.0).sqrt(),
            _ if free[i] => priors[i].sigma,
            _ => 0.0,
        };
    }
    let f = x[2].exp();
    let ds = dirs(&x);
    let ppe = pp + DVec2::new(x[3], x[4]);
    let to_px = |d: DVec3| -> [f64; 3] {
        // Pixel homogeneous of camera direction d: x = cx + f dx/(-dz), y = cy - f dy/(-dz).
        let w = -d.z;
        [ppe.x * w + f * d.x, ppe.y * w - f * d.y, w]
    };
    // The camera with the principal point at `pp` (the crate's convention) whose horizon line
    // matches the refined one: shift the rectified horizon offset by the principal-point offset
    // along the up direction (image y down): d_c = d' + (pp' − pp)·(sin φ, cos φ).
    let (sr, cr) = x[1].sin_cos();
    let d_est = -f * x[0].tan();
    let d_c = d_est + x[3] * sr + x[4] * cr;
    let pitch_c = (-d_c / f).atan();
    Refined {
        pitch: pitch_c,
        principal_point: ppe,
        roll: x[1],
        focal: f,
        sigma,
        data_info,
        horizontal_vps: ds[1..].iter().map(|&d| to_px(d)).collect(),
        zenith_vp: to_px(ds[0]),
        assigned: asg.iter().filter(|a| a.is_some()).count(),
        use_zenith,
    }
}
