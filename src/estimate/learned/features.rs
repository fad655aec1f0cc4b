//! The network's inputs: an object and a scene as the network sees them ([`ObjectInput`],
//! [`SceneInput`]), a padded batch of scenes as tensors with its per-object features
//! ([`Batch`]), and the tensor form of the camera model's box-top reprojection
//! ([`reproject_top`]).
//!
//! # Conventions
//! As in [`super`]: roll-rectified rows and columns measured from the principal point and divided
//! by the image height `H`; `v0 = −f·tan θ` is the horizon row in the same units. Tensors are f32
//! on the CPU, `[B, N]` per object (scenes × objects, padded, with a mask) and `[B, 1]` per scene.

#[cfg(svm_torch)]
use tch::Tensor;

#[cfg(svm_torch)]
use super::{torch, Result};
use crate::estimate::HeightPrior;
#[cfg(svm_torch)]
use crate::estimate::PERSON_HEIGHT_PRIOR;

/// Range of the implied ln camera height fed to the network (ln metres: 5 cm to 150 m).
#[cfg(svm_torch)]
const IMPLIED_LN_RANGE: (f64, f64) = (-3.0, 5.0);
/// Smallest `v_b − v0` (fraction of H) of an object the network takes: its foot must be below the
/// horizon, as for the estimator.
const MIN_BELOW_HORIZON: f64 = 1e-3;
/// Guard on the denominator of the reprojection, `1 + tan α_t · tan θ` (a top ray ~90° above the
/// optical axis).
#[cfg(svm_torch)]
const REPROJECT_EPS: f64 = 1e-3;

/// One object as the network sees it: roll-rectified rows and columns measured from the principal
/// point, divided by the image height; its class prior.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectInput {
    pub u_l: f64,
    pub u_r: f64,
    pub v_t: f64,
    pub v_b: f64,
    pub prior: HeightPrior,
    pub is_car: bool,
}

/// One scene as the network sees it: focal over image height, tan of the pitch, its objects.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneInput {
    pub focal: f64,
    pub tan_pitch: f64,
    pub objects: Vec<ObjectInput>,
}

impl SceneInput {
    /// Horizon row (normalised): `v0 = −f·tan θ`.
    pub fn horizon(&self) -> f64 {
        -self.focal * self.tan_pitch
    }

    /// Whether an object can stand on the ground under this scene's angles (foot below the horizon,
    /// foot ray less than 90° below the horizontal).
    pub fn takes(&self, v_b: f64, v_t: f64) -> bool {
        let b = v_b / self.focal;
        v_b - self.horizon() > MIN_BELOW_HORIZON && 1.0 - self.tan_pitch * b > 0.0 && v_t < v_b
    }
}

/// A padded batch of scenes (`[B, N]` per-object tensors, `[B, 1]` per-scene ones).
#[cfg(svm_torch)]
pub struct Batch {
    pub(super) u_l: Tensor,
    pub(super) u_r: Tensor,
    pub(super) v_t: Tensor,
    pub(super) v_b: Tensor,
    pub(super) mu: Tensor,
    pub(super) sigma: Tensor,
    pub(super) is_car: Tensor,
    pub(super) mask: Tensor,
    pub(super) focal: Tensor,
    pub(super) tan_pitch: Tensor,
    /// True camera heights `[B]` (training only).
    pub(super) h_true: Option<Tensor>,
    /// True object heights `[B, N]` (training only; padding 1 m, masked out).
    pub(super) h_obj_true: Option<Tensor>,
}

#[cfg(svm_torch)]
impl Batch {
    /// Pad scenes to the largest object count; `h_true` are their true camera heights (training).
    pub fn new(scenes: &[SceneInput], h_true: Option<&[f64]>) -> Result<Batch> {
        Batch::with_truth(scenes, h_true, None)
    }

    /// [`Batch::new`] with the true heights of each scene's objects too (training).
    pub fn with_truth(
        scenes: &[SceneInput],
        h_true: Option<&[f64]>,
        h_obj_true: Option<&[Vec<f64>]>,
    ) -> Result<Batch> {
        let b = scenes.len();
        let n = scenes
            .iter()
            .map(|s| s.objects.len())
            .max()
            .unwrap_or(0)
            .max(1);
        let mut cols: [Vec<f32>; 8] = Default::default();
        for s in scenes {
            for i in 0..n {
                let o = s.objects.get(i);
                let pad = ObjectInput {
                    u_l: 0.0,
                    u_r: 0.0,
                    v_t: 0.0,
                    v_b: 1.0,
                    prior: PERSON_HEIGHT_PRIOR,
                    is_car: false,
                };
                let p = o.copied().unwrap_or(pad);
                let vals = [
                    p.u_l,
                    p.u_r,
                    p.v_t,
                    p.v_b,
                    p.prior.mean,
                    p.prior.sigma,
                    f64::from(u8::from(p.is_car)),
                    f64::from(u8::from(o.is_some())),
                ];
                for (c, v) in cols.iter_mut().zip(vals) {
                    c.push(v as f32);
                }
            }
        }
        let shape = [b as i64, n as i64];
        let t = |v: &[f32]| -> Result<Tensor> {
            Tensor::f_from_slice(v)
                .and_then(|t| t.f_reshape(shape))
                .map_err(torch("batch"))
        };
        let per_scene = |f: &dyn Fn(&SceneInput) -> f64| -> Result<Tensor> {
            let v: Vec<f32> = scenes.iter().map(|s| f(s) as f32).collect();
            Tensor::f_from_slice(&v)
                .and_then(|t| t.f_reshape([b as i64, 1]))
                .map_err(torch("batch"))
        };
        let h_true = match h_true {
            Some(h) => {
                let v: Vec<f32> = h.iter().map(|&x| x as f32).collect();
                Some(Tensor::f_from_slice(&v).map_err(torch("batch"))?)
            }
            None => None,
        };
        let h_obj_true = match h_obj_true {
            Some(h) => {
                let mut v = Vec::with_capacity(b * n);
                for i in 0..b {
                    let row = h.get(i).map(Vec::as_slice).unwrap_or(&[]);
                    v.extend((0..n).map(|k| row.get(k).copied().unwrap_or(1.0) as f32));
                }
                Some(t(&v)?)
            }
            None => None,
        };
        Ok(Batch {
            u_l: t(&cols[0])?,
            u_r: t(&cols[1])?,
            v_t: t(&cols[2])?,
            v_b: t(&cols[3])?,
            mu: t(&cols[4])?,
            sigma: t(&cols[5])?,
            is_car: t(&cols[6])?,
            mask: t(&cols[7])?,
            focal: per_scene(&|s| s.focal)?,
            tan_pitch: per_scene(&|s| s.tan_pitch)?,
            h_true,
            h_obj_true,
        })
    }

    pub(super) fn box_height(&self) -> Tensor {
        (&self.v_b - &self.v_t).clamp_min(1e-4)
    }

    fn horizon(&self) -> Tensor {
        -(&self.focal * &self.tan_pitch)
    }

    /// ln of the camera height each object implies at its prior mean height (full perspective),
    /// clamped to [`IMPLIED_LN_RANGE`].
    fn implied_ln_camera_height(&self) -> Tensor {
        let tan_alpha = |v: &Tensor| -> Tensor {
            let x = v / &self.focal;
            let den: Tensor = 1.0 - &self.tan_pitch * &x;
            (&self.tan_pitch + &x) / den.clamp_min(REPROJECT_EPS)
        };
        let tb = tan_alpha(&self.v_b).clamp_min(MIN_BELOW_HORIZON);
        let ratio: Tensor = 1.0 - tan_alpha(&self.v_t) / tb;
        (self.mu.log() - ratio.clamp_min(1e-3).log()).clamp(IMPLIED_LN_RANGE.0, IMPLIED_LN_RANGE.1)
    }

    pub(super) fn features0(&self) -> Tensor {
        let v0 = self.horizon().expand_as(&self.v_b);
        let h_obj = &self.mu;
        let f = self.focal.expand_as(&self.v_b);
        let below = (&self.v_b - &v0).clamp_min(MIN_BELOW_HORIZON);
        Tensor::stack(
            &[
                v0.shallow_clone(),
                self.u_l.shallow_clone(),
                self.u_r.shallow_clone(),
                self.v_t.shallow_clone(),
                self.v_b.shallow_clone(),
                &self.v_t - &v0,
                &self.v_b - &v0,
                h_obj.shallow_clone(),
                f,
                self.is_car.shallow_clone(),
                self.box_height().log(),
                below.log(),
                self.implied_ln_camera_height(),
            ],
            -1,
        )
    }
}

/// The box-top row (normalised, from the principal point) of an object of height `h_obj` whose
/// foot is on row `v_b`, for a camera of height `h_cam`, focal `f` and pitch `tan θ`: the camera
/// model's `v = cy + f·tan(α − θ)` in tensor ops. `tan α_b = tan(θ + atan(v_b/f))`,
/// `tan α_t = (1 − h_obj/h_cam)·tan α_b`, `v_t = f·tan(α_t − θ)`.
#[cfg(svm_torch)]
pub fn reproject_top(
    v_b: &Tensor,
    h_obj: &Tensor,
    h_cam: &Tensor,
    focal: &Tensor,
    tan_pitch: &Tensor,
) -> Tensor {
    let b = v_b / focal;
    let tan_ab = (tan_pitch + &b) / (1.0 - tan_pitch * &b);
    let ratio: Tensor = 1.0 - h_obj / h_cam;
    let tan_at: Tensor = ratio * tan_ab;
    let den = (&tan_at * tan_pitch + 1.0).clamp_min(REPROJECT_EPS);
    focal * (tan_at - tan_pitch) / den
}
