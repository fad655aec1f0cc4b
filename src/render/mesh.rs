//! GPU upload of a [`Prop`]: vertex/index buffers and one material bind group per primitive,
//! created once and reused across frames.
//!
//! # Conventions
//! Vertices are interleaved `[position xyz, normal xyz, uv]` (32 bytes, [`Vertex`]). Positions are
//! in the prop's own frame; the instance's model matrix places them in the world. Textures are
//! uploaded as `Rgba8UnormSrgb` (sampled as linear), base colours are linear.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use wgpu::util::DeviceExt;

use super::occlusion::SkyVolume;
use super::RenderError;
use crate::prop::{AlphaMode, Primitive, Prop, Texture};

/// One interleaved vertex.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
}

/// Vertex attributes of [`Vertex`] (shader locations 0–2).
pub const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 3] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2];

/// Buffer layout of [`Vertex`].
pub fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &VERTEX_ATTRIBUTES,
    }
}

/// Material uniform of the forward shader (`shaders/material.wgsl`'s `Material`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct MaterialUniform {
    base_color: [f32; 4],
    /// metallic, roughness, normal scale, occlusion strength
    pbr: [f32; 4],
    /// alpha mode (0 opaque, 1 mask, 2 blend), alpha cutoff, double-sided, specular
    mode: [f32; 4],
    /// has a metallic-roughness, a normal, an occlusion texture
    maps: [f32; 4],
    /// The prop's sky volume ([`SkyVolume`]): the box's lower corner (prop frame) and the
    /// offset off the surface it is read at (one texel: the filter then mixes no texel from
    /// inside the surface, whose rays start within the prop).
    sky_min: [f32; 4],
    /// The box's upper corner and whether there is a volume (0/1).
    sky_max: [f32; 4],
    /// Its texels per axis.
    sky_size: [f32; 4],
}

impl MaterialUniform {
    fn of(p: &Primitive) -> Self {
        let m = &p.material;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let (mode, cutoff) = match m.alpha_mode {
            AlphaMode::Opaque => (0.0, 0.0),
            AlphaMode::Mask(c) => (1.0, c),
            AlphaMode::Blend => (2.0, 0.0),
        };
        Self {
            base_color: p.base_color,
            pbr: [
                m.metallic,
                m.roughness,
                m.normal_scale,
                m.occlusion_strength,
            ],
            mode: [mode, cutoff, flag(m.double_sided), flag(m.specular)],
            maps: [
                flag(m.metallic_roughness.is_some()),
                flag(m.normal.is_some()),
                flag(m.occlusion.is_some()),
                0.0,
            ],
            sky_min: [0.0; 4],
            sky_max: [1.0, 1.0, 1.0, 0.0],
            sky_size: [1.0; 4],
        }
    }

    /// With the prop's sky volume.
    fn with_sky(mut self, sky: Option<&SkyVolume>) -> Self {
        if let Some(v) = sky {
            let size = v.size.map(|s| s as f32);
            let texel = (v.max - v.min) / (Vec3::from_array(size) - 1.0).max(Vec3::ONE);
            self.sky_min = [v.min.x, v.min.y, v.min.z, texel.max_element()];
            self.sky_max = [v.max.x, v.max.y, v.max.z, 1.0];
            self.sky_size = [size[0], size[1], size[2], 0.0];
        }
        self
    }
}

/// The sky volume as an `Rgba8Unorm` 3D texture: `b` (−1..1) as `0.5 + 0.5 b` in rgb, `a` in
/// alpha; a 1×1×1 texture of open sky without a volume.
fn upload_sky(ctx: &UploadContext<'_>, sky: Option<&SkyVolume>) -> wgpu::TextureView {
    let unit = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
    let (size, data) = match sky {
        Some(v) => (
            v.size.map(|s| s as u32),
            v.data
                .iter()
                .flat_map(|t| {
                    [
                        unit(0.5 + 0.5 * t[0]),
                        unit(0.5 + 0.5 * t[1]),
                        unit(0.5 + 0.5 * t[2]),
                        unit(t[3]),
                    ]
                })
                .collect::<Vec<u8>>(),
        ),
        None => ([1, 1, 1], vec![128, 128, 128, 255]),
    };
    let tex = ctx.device.create_texture_with_data(
        ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some("sky volume"),
            size: wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: size[2],
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &data,
    );
    tex.create_view(&wgpu::TextureViewDescriptor::default())
}

/// A texture with its mip chain on the GPU: sRGB (base colour) or linear (data maps).
fn upload_texture(ctx: &UploadContext<'_>, t: &Texture, srgb: bool) -> wgpu::TextureView {
    let (data, levels) = mip_chain_of(t, srgb);
    let tex = ctx.device.create_texture_with_data(
        ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some(if srgb { "base colour" } else { "material map" }),
            size: wgpu::Extent3d {
                width: t.width,
                height: t.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: levels,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: if srgb {
                wgpu::TextureFormat::Rgba8UnormSrgb
            } else {
                wgpu::TextureFormat::Rgba8Unorm
            },
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &data,
    );
    tex.create_view(&wgpu::TextureViewDescriptor::default())
}

/// One uploaded primitive.
#[derive(Debug)]
pub struct GpuPrimitive {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    pub material: wgpu::BindGroup,
    /// Blended by alpha (`AlphaMode::Blend`): the result depends on the drawing order.
    pub blended: bool,
    /// Both faces shaded (glTF `doubleSided`); otherwise the forward pass culls back faces,
    /// which its shader would discard.
    pub double_sided: bool,
}

/// A prop on the GPU, ready to be drawn any number of times. Create with
/// [`super::Renderer::upload`].
#[derive(Debug)]
pub struct GpuProp {
    pub primitives: Vec<GpuPrimitive>,
    /// Axis-aligned bounds of all positions in the prop's own frame.
    pub bounds_min: Vec3,
    pub bounds_max: Vec3,
    /// The sky-occlusion map of the ground around it (set by [`super::Renderer::upload`]).
    pub occlusion: Option<super::ground::GpuOcclusion>,
}

/// Bind group layout of a material (group 1 of the forward pass).
pub fn material_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("material"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            texture_entry(1),
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
            texture_entry(3),
            texture_entry(4),
            texture_entry(5),
            wgpu::BindGroupLayoutEntry {
                binding: 6,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D3,
                    multisampled: false,
                },
                count: None,
            },
        ],
    })
}

/// A material texture's layout entry (base colour: binding 1; metallic-roughness, normal,
/// occlusion: 3–5).
fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: true },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// Everything [`upload`] needs from the renderer.
pub struct UploadContext<'a> {
    pub device: &'a wgpu::Device,
    pub queue: &'a wgpu::Queue,
    pub layout: &'a wgpu::BindGroupLayout,
    pub sampler: &'a wgpu::Sampler,
    /// 1×1 white texture used when a primitive has none.
    pub white: &'a wgpu::TextureView,
    pub max_texture_dimension: u32,
}

/// Upload a prop, with its sky volume (from its [`super::occlusion::OcclusionMap`]) if any.
/// Errors on an empty prop, inconsistent arrays, out-of-range indices or a malformed texture.
pub fn upload(
    ctx: &UploadContext<'_>,
    prop: &Prop,
    sky: Option<&SkyVolume>,
) -> Result<GpuProp, RenderError> {
    let sky_view = upload_sky(ctx, sky);
    let mut bounds_min = Vec3::splat(f32::INFINITY);
    let mut bounds_max = Vec3::splat(f32::NEG_INFINITY);
    let mut primitives = Vec::with_capacity(prop.primitives.len());
    for (k, prim) in prop.primitives.iter().enumerate() {
        check_primitive(k, prim, ctx.max_texture_dimension)?;
        if prim.indices.is_empty() {
            continue;
        }
        for p in &prim.positions {
            let v = Vec3::from_array(*p);
            bounds_min = bounds_min.min(v);
            bounds_max = bounds_max.max(v);
        }
        let vertices: Vec<Vertex> = (0..prim.positions.len())
            .map(|i| Vertex {
                position: prim.positions[i],
                normal: prim.normals[i],
                uv: prim.uvs[i],
            })
            .collect();
        let vbuf = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("prop vertices"),
                contents: bytemuck::cast_slice(&vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
        let ibuf = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("prop indices"),
                contents: bytemuck::cast_slice(&prim.indices),
                usage: wgpu::BufferUsages::INDEX,
            });
        let ubuf = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("material"),
                contents: bytemuck::bytes_of(&MaterialUniform::of(prim).with_sky(sky)),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        let m = &prim.material;
        let own =
            |t: &Option<Texture>, srgb: bool| t.as_ref().map(|t| upload_texture(ctx, t, srgb));
        let views = [
            own(&prim.texture, true),
            own(&m.metallic_roughness, false),
            own(&m.normal, false),
            own(&m.occlusion, false),
        ];
        let view =
            |k: usize| wgpu::BindingResource::TextureView(views[k].as_ref().unwrap_or(ctx.white));
        let material = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("material"),
            layout: ctx.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: ubuf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: view(0),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(ctx.sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: view(1),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: view(2),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: view(3),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: wgpu::BindingResource::TextureView(&sky_view),
                },
            ],
        });
        primitives.push(GpuPrimitive {
            vertices: vbuf,
            indices: ibuf,
            index_count: prim.indices.len() as u32,
            material,
            blended: matches!(prim.material.alpha_mode, AlphaMode::Blend),
            double_sided: prim.material.double_sided,
        });
    }
    if primitives.is_empty() {
        return Err(RenderError::InvalidProp("the prop has no triangles".into()));
    }
    Ok(GpuProp {
        primitives,
        bounds_min,
        bounds_max,
        occlusion: None,
    })
}

/// The full mip chain of an sRGB texture, level 0 first, and its level count. Each level is a
/// 2×2 box filter of the one above in linear light, weighted by alpha (no dark fringes).
pub fn mip_chain(t: &Texture) -> (Vec<u8>, u32) {
    mip_chain_of(t, true)
}

/// [`mip_chain`] of an sRGB (`srgb`) or a linear data texture (a plain 2×2 box filter of each
/// channel: metallic-roughness, normals, occlusion).
pub fn mip_chain_of(t: &Texture, srgb: bool) -> (Vec<u8>, u32) {
    let mut data = t.rgba8.clone();
    let (mut w, mut h) = (t.width as usize, t.height as usize);
    let mut levels = 1;
    let mut level = t.rgba8.clone();
    let decode: Vec<f32> = (0..256)
        .map(|i| crate::color::srgb_to_linear(i as f32 / 255.0))
        .collect();
    while w > 1 || h > 1 {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let mut next = vec![0u8; nw * nh * 4];
        for y in 0..nh {
            for x in 0..nw {
                let mut acc = [0.0f32; 4];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let sx = (2 * x + dx).min(w - 1);
                    let sy = (2 * y + dy).min(h - 1);
                    let p = &level[(sy * w + sx) * 4..][..4];
                    let a = if srgb { f32::from(p[3]) / 255.0 } else { 1.0 };
                    for k in 0..3 {
                        let v = if srgb {
                            decode[p[k] as usize]
                        } else {
                            f32::from(p[k]) / 255.0
                        };
                        acc[k] += v * a;
                    }
                    acc[3] += if srgb { a } else { f32::from(p[3]) / 255.0 };
                }
                let o = &mut next[(y * nw + x) * 4..][..4];
                for k in 0..3 {
                    let c = if srgb {
                        let c = if acc[3] > 0.0 { acc[k] / acc[3] } else { 0.0 };
                        crate::color::linear_to_srgb(c)
                    } else {
                        acc[k] / 4.0
                    };
                    o[k] = (c * 255.0).round() as u8;
                }
                o[3] = (acc[3] / 4.0 * 255.0).round() as u8;
            }
        }
        data.extend_from_slice(&next);
        level = next;
        (w, h) = (nw, nh);
        levels += 1;
    }
    (data, levels)
}

fn check_primitive(k: usize, p: &Primitive, max_dim: u32) -> Result<(), RenderError> {
    let n = p.positions.len();
    if p.normals.len() != n || p.uvs.len() != n {
        return Err(RenderError::InvalidProp(format!(
            "primitive {k}: {n} positions but {} normals and {} uvs",
            p.normals.len(),
            p.uvs.len()
        )));
    }
    if !p.indices.len().is_multiple_of(3) {
        return Err(RenderError::InvalidProp(format!(
            "primitive {k}: {} indices is not a multiple of 3",
            p.indices.len()
        )));
    }
    if let Some(bad) = p.indices.iter().find(|&&i| i as usize >= n) {
        return Err(RenderError::InvalidProp(format!(
            "primitive {k}: index {bad} out of range ({n} vertices)"
        )));
    }
    if p.positions.iter().flatten().any(|c| !c.is_finite()) {
        return Err(RenderError::InvalidProp(format!(
            "primitive {k}: non-finite position"
        )));
    }
    let m = &p.material;
    let textures = [&p.texture, &m.metallic_roughness, &m.normal, &m.occlusion];
    for t in textures.into_iter().flatten() {
        if t.width == 0 || t.height == 0 || t.width > max_dim || t.height > max_dim {
            return Err(RenderError::InvalidProp(format!(
                "primitive {k}: texture size {}×{} not in 1..={max_dim}",
                t.width, t.height
            )));
        }
        if t.rgba8.len() != (t.width as usize) * (t.height as usize) * 4 {
            return Err(RenderError::InvalidProp(format!(
                "primitive {k}: texture has {} bytes, expected {}",
                t.rgba8.len(),
                t.width as usize * t.height as usize * 4
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mip_chain_sizes_and_values() {
        // 5×3 texture: levels 5×3, 2×1, 1×1.
        let t = Texture {
            width: 5,
            height: 3,
            rgba8: [255u8, 255, 255, 255].repeat(15),
        };
        let (data, levels) = mip_chain(&t);
        assert_eq!(levels, 3);
        assert_eq!(data.len(), (15 + 2 + 1) * 4);
        assert!(data.iter().all(|&b| b == 255));
        // Black/white checker averages to linear mid grey (sRGB 188), not sRGB 128.
        let t = Texture {
            width: 2,
            height: 2,
            rgba8: vec![
                0, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0, 255,
            ],
        };
        let (data, levels) = mip_chain(&t);
        assert_eq!(levels, 2);
        assert_eq!(&data[16..], &[188, 188, 188, 255]);
    }
}
