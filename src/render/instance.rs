//! Props placed in the world ([`Instance`]) and their per-instance GPU data: the model and normal
//! matrices of the instance buffer ([`instance_layout`]), one draw per prop ([`DrawItem`]), and the
//! ground footprints of the contact shadows.
//!
//! # Conventions
//! World as in [`crate::camera`]: metres, y up, the ground at y = 0. Matrices are column-major
//! f32 (WGSL's layout); a footprint is the prop's local x/z bounds mapped onto the ground.

use bytemuck::{Pod, Zeroable};
use glam::{DVec3, Mat3, Mat4};

use super::occlusion::MARGIN_FRACTION;
use super::{GpuProp, RenderError};

/// Contact-shadow radius as a fraction of the prop footprint's smaller half-size (its width).
const CONTACT_RADIUS_FRACTION: f64 = 0.6;
/// Bounds of the contact-shadow radius (metres).
const CONTACT_RADIUS_MIN_M: f64 = 0.05;
const CONTACT_RADIUS_MAX_M: f64 = 1.0;

/// One prop placed in the world.
#[derive(Debug, Clone, Copy)]
pub struct Instance<'a> {
    pub prop: &'a GpuProp,
    /// Prop frame → world (metres, y up, ground y = 0).
    pub model: Mat4,
}

/// One draw: a prop and its row in the instance buffer.
pub struct DrawItem<'a> {
    pub prop: &'a GpuProp,
    pub index: u32,
}

/// Per-instance vertex data: model matrix and normal matrix (columns).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(super) struct InstanceRaw {
    model: [[f32; 4]; 4],
    normal: [[f32; 4]; 3],
}

const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 7] = wgpu::vertex_attr_array![
    3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4,
    7 => Float32x4, 8 => Float32x4, 9 => Float32x4
];

/// Buffer layout of the per-instance data (shader locations 3–9).
pub fn instance_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<InstanceRaw>() as u64,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &INSTANCE_ATTRIBUTES,
    }
}

/// One prop's contact-shadow footprint, mirror of `Footprint` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(super) struct FootprintRaw {
    centre_u: [f32; 4],
    v_half: [f32; 4],
    params: [f32; 4],
}

impl FootprintRaw {
    /// Whether the ground pass gives this footprint the plain contact shadow (no occlusion map
    /// of its own: `shaders/common.wgsl` `contact_occlusion`, which skips a half side > 0).
    pub(super) fn is_plain(&self) -> bool {
        self.params[1].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
    }
}

/// The instance-buffer row of a model matrix; it must be finite and invertible.
pub(super) fn instance_raw(model: &Mat4) -> Result<InstanceRaw, RenderError> {
    let m3 = Mat3::from_mat4(*model);
    let det = m3.determinant();
    if !model.is_finite() || det.abs() < 1e-12 {
        return Err(RenderError::InvalidInstance(format!(
            "model matrix must be finite and invertible (det {det})"
        )));
    }
    let n = m3.inverse().transpose();
    Ok(InstanceRaw {
        model: model.to_cols_array_2d(),
        normal: [
            n.x_axis.extend(0.0).to_array(),
            n.y_axis.extend(0.0).to_array(),
            n.z_axis.extend(0.0).to_array(),
        ],
    })
}

/// A prop's footprint: its GPU form and its ground corners.
pub(super) struct Footprint {
    pub(super) raw: FootprintRaw,
    /// Ground corners of the footprint grown by the contact radius.
    pub(super) corners: [DVec3; 4],
}

/// The prop's footprint on the ground: its local x/z bounds mapped by `model`; with `mapped`, its
/// occlusion map ([`super::occlusion`]) is the one the ground pass binds, and the corners cover
/// the map's square too.
pub(super) fn footprint(model: &Mat4, prop: &GpuProp, mapped: bool) -> Footprint {
    let m = model.as_dmat4();
    let (lo, hi) = (prop.bounds_min.as_dvec3(), prop.bounds_max.as_dvec3());
    let mid = 0.5 * (lo + hi);
    let centre = m.transform_point3(DVec3::new(mid.x, lo.y, mid.z));
    let ax = m.transform_vector3(DVec3::new(0.5 * (hi.x - lo.x), 0.0, 0.0));
    let az = m.transform_vector3(DVec3::new(0.0, 0.0, 0.5 * (hi.z - lo.z)));
    let flat = |v: DVec3| glam::DVec2::new(v.x, v.z);
    let (hu, hv) = (flat(ax).length(), flat(az).length());
    let u = flat(ax).try_normalize().unwrap_or(glam::DVec2::X);
    let v = flat(az).try_normalize().unwrap_or(glam::DVec2::Y);
    let radius =
        (CONTACT_RADIUS_FRACTION * hu.min(hv)).clamp(CONTACT_RADIUS_MIN_M, CONTACT_RADIUS_MAX_M);
    let c2 = flat(centre);
    // The occlusion map's half side in world metres (the model's scale along x).
    let scale = if hi.x > lo.x {
        hu / (0.5 * (hi.x - lo.x))
    } else {
        0.0
    };
    let map_half = match (&prop.occlusion, mapped) {
        (Some(o), true) => f64::from(o.half_side) * scale,
        _ => 0.0,
    };
    // The map is read out to this far beyond the footprint (the occlusion's reach).
    let reach = if map_half > 0.0 {
        f64::from(MARGIN_FRACTION) * scale * f64::from(prop.bounds_max.y - prop.bounds_min.y)
    } else {
        0.0
    };
    let eu = u * (hu + radius.max(reach));
    let ev = v * (hv + radius.max(reach));
    let corner = |p: glam::DVec2| DVec3::new(p.x, 0.0, p.y);
    Footprint {
        raw: FootprintRaw {
            centre_u: [c2.x as f32, c2.y as f32, u.x as f32, u.y as f32],
            v_half: [v.x as f32, v.y as f32, hu as f32, hv as f32],
            params: [radius as f32, map_half as f32, reach as f32, 0.0],
        },
        corners: [
            corner(c2 + eu + ev),
            corner(c2 + eu - ev),
            corner(c2 - eu + ev),
            corner(c2 - eu - ev),
        ],
    }
}
