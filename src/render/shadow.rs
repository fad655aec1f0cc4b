//! Shadow pass: the props' depth seen from the sun into a `Depth32Float` shadow map.
//!
//! # Conventions
//! Orthographic light projection fitted to the props' bounds ([`super::view::fit_light`]),
//! depth 0 nearest the sun, cleared to 1 (no caster). The forward and ground passes read it with
//! a `LessEqual` comparison sampler (1 = lit) and PCF.

use super::mesh::{vertex_layout, GpuProp};
use super::{instance_layout, shaders, DrawItem};

/// Format of the shadow map.
pub const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Constant depth bias of the caster (depth units of Depth32Float); against shadow acne.
const CASTER_BIAS_CONSTANT: i32 = 2;
/// Slope-scaled depth bias of the caster; against acne on surfaces grazing the sun.
const CASTER_BIAS_SLOPE: f32 = 2.0;

/// The shadow-pass pipeline and the shadow map.
#[derive(Debug)]
pub struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    pub map_view: wgpu::TextureView,
    pub size: u32,
}

impl ShadowPass {
    pub fn new(device: &wgpu::Device, globals_layout: &wgpu::BindGroupLayout, size: u32) -> Self {
        let module = shaders::module(device, "shadow.wgsl", shaders::SHADOW);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(globals_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_shadow"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout()), Some(instance_layout())],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: SHADOW_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: wgpu::DepthBiasState {
                    constant: CASTER_BIAS_CONSTANT,
                    slope_scale: CASTER_BIAS_SLOPE,
                    clamp: 0.0,
                },
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let map = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow map"),
            size: wgpu::Extent3d {
                width: size,
                height: size,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: SHADOW_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let map_view = map.create_view(&wgpu::TextureViewDescriptor::default());
        Self {
            pipeline,
            map_view,
            size,
        }
    }

    /// Record the shadow pass.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        globals: &wgpu::BindGroup,
        instances: &wgpu::Buffer,
        items: &[DrawItem<'_>],
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.map_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, globals, &[]);
        pass.set_vertex_buffer(1, instances.slice(..));
        // Depth only: the order of the draws does not change the map.
        for (prop, range) in instance_runs(items) {
            draw_geometry(&mut pass, prop, range, None);
        }
    }
}

/// `items` as runs of consecutive instances of the same prop: each run's primitives are drawn
/// once, instanced, instead of once per instance (llvmpipe's cost is mostly per draw: ~19 ms of
/// its queue thread per chair and frame with one draw per primitive and instance).
pub fn instance_runs<'a>(items: &[DrawItem<'a>]) -> Vec<(&'a GpuProp, std::ops::Range<u32>)> {
    let mut runs: Vec<(&'a GpuProp, std::ops::Range<u32>)> = Vec::new();
    for item in items {
        match runs.last_mut() {
            Some((prop, range)) if std::ptr::eq(*prop, item.prop) && range.end == item.index => {
                range.end += 1;
            }
            _ => runs.push((item.prop, item.index..item.index + 1)),
        }
    }
    runs
}

/// The forward pass's two pipelines, one per kind of material.
pub struct Pipelines<'a> {
    /// Double-sided materials (no face culled).
    pub double_sided: &'a wgpu::RenderPipeline,
    /// Single-sided materials (back faces culled).
    pub culled: &'a wgpu::RenderPipeline,
}

/// Draw every primitive of `prop` as instances `instances`; with `materials` (the forward
/// pass), set each primitive's pipeline by its material's sidedness and bind the material at
/// group 1. Without, the pass's own pipeline draws every face.
pub fn draw_geometry(
    pass: &mut wgpu::RenderPass<'_>,
    prop: &GpuProp,
    instances: std::ops::Range<u32>,
    materials: Option<&Pipelines<'_>>,
) {
    for prim in &prop.primitives {
        if let Some(p) = materials {
            pass.set_pipeline(if prim.double_sided {
                p.double_sided
            } else {
                p.culled
            });
            pass.set_bind_group(1, &prim.material, &[]);
        }
        pass.set_vertex_buffer(0, prim.vertices.slice(..));
        pass.set_index_buffer(prim.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..prim.index_count, 0, instances.clone());
    }
}
