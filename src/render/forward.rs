//! Forward pass: the props, shaded and shadowed, into a 4x-multisampled premultiplied colour
//! target resolved to one sample per pixel.
//!
//! # Conventions
//! Colour target [`super::COLOR_FORMAT`] (linear, premultiplied alpha, cleared to transparent);
//! depth [`super::DEPTH_FORMAT`] with reverse-Z (cleared to 0, `Greater`). Double-sided
//! materials' back faces are shaded with the flipped normal; single-sided ones' back faces are
//! culled (the shader discards a back face of a single-sided material: culled, it is not shaded
//! first — the same pixels, for a closed prop half the fragments).

use std::sync::OnceLock;

use super::mesh::vertex_layout;
use super::shadow::{draw_geometry, instance_runs, Pipelines};
use super::{instance_layout, shaders, DrawItem, COLOR_FORMAT, DEPTH_FORMAT};

/// Name of the forward shader's pipeline constant: whether the frame has sunlight on the props
/// (`shaders/forward.wgsl`).
const SUN_CONSTANT: &str = "SUN_ON_PROPS";

/// The forward pipelines: one per combination of sunlight on the props (the shader with or
/// without its shadow lookup) and face culling, each made at its first use (a batch without a
/// sun never compiles the sun's).
#[derive(Debug)]
pub struct ForwardPass {
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    samples: u32,
    /// Indexed by [`pipeline_index`].
    pipelines: [OnceLock<wgpu::RenderPipeline>; 4],
}

/// Index of the pipeline for sunlight on the props (`sun`) and back faces culled (`culled`).
fn pipeline_index(sun: bool, culled: bool) -> usize {
    usize::from(sun) * 2 + usize::from(culled)
}

/// Attachments of one forward pass.
pub struct ForwardTargets<'a> {
    /// Multisampled colour (None when rendering with one sample: draw straight into `resolve`).
    pub msaa_color: Option<&'a wgpu::TextureView>,
    pub resolve: &'a wgpu::TextureView,
    pub depth: &'a wgpu::TextureView,
    /// The frame's size in pixels: the pass draws into the targets' top-left corner of this size
    /// (the targets may be larger).
    pub size: (u32, u32),
}

impl ForwardPass {
    pub fn new(
        device: &wgpu::Device,
        globals_layout: &wgpu::BindGroupLayout,
        material_layout: &wgpu::BindGroupLayout,
        samples: u32,
    ) -> Self {
        let module = shaders::module(device, "forward.wgsl", shaders::FORWARD);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("forward"),
            bind_group_layouts: &[Some(globals_layout), Some(material_layout)],
            immediate_size: 0,
        });
        Self {
            module,
            layout,
            samples,
            pipelines: Default::default(),
        }
    }

    /// The pipeline for sunlight on the props (`sun`) and back faces culled (`culled`), made
    /// now if this is its first use.
    fn pipeline(&self, device: &wgpu::Device, sun: bool, culled: bool) -> &wgpu::RenderPipeline {
        self.pipelines[pipeline_index(sun, culled)].get_or_init(|| {
            let constants = [(SUN_CONSTANT, f64::from(u8::from(sun)))];
            let options = wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("forward"),
                layout: Some(&self.layout),
                vertex: wgpu::VertexState {
                    module: &self.module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout()), Some(instance_layout())],
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: culled.then_some(wgpu::Face::Back),
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Greater),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: self.samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &self.module,
                    entry_point: Some("fs_main"),
                    compilation_options: options,
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })
    }

    /// The pipelines of a frame with (`sun`) or without sunlight on the props (without: the
    /// shader without the shadow lookup, which would be multiplied by 0).
    pub fn pipelines(&self, device: &wgpu::Device, sun: bool) -> Pipelines<'_> {
        Pipelines {
            double_sided: self.pipeline(device, sun, false),
            culled: self.pipeline(device, sun, true),
        }
    }

    /// Record the forward pass with `pipelines` (of [`ForwardPass::pipelines`]).
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pipelines: &Pipelines<'_>,
        targets: &ForwardTargets<'_>,
        globals: &wgpu::BindGroup,
        instances: &wgpu::Buffer,
        items: &[DrawItem<'_>],
    ) {
        let (view, resolve_target) = match targets.msaa_color {
            Some(m) => (m, Some(targets.resolve)),
            None => (targets.resolve, None),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("forward"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: if resolve_target.is_some() {
                        wgpu::StoreOp::Discard
                    } else {
                        wgpu::StoreOp::Store
                    },
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: targets.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        let (w, h) = targets.size;
        pass.set_viewport(0.0, 0.0, w as f32, h as f32, 0.0, 1.0);
        pass.set_scissor_rect(0, 0, w, h);
        pass.set_bind_group(0, globals, &[]);
        pass.set_vertex_buffer(1, instances.slice(..));
        // Opaque and masked props: the nearest fragment wins whatever the order, so each run of
        // instances is one instanced draw per primitive; blended ones keep one draw per instance
        // (the order of their layers is the result).
        for (prop, range) in instance_runs(items) {
            if prop.primitives.iter().any(|p| p.blended) {
                for index in range {
                    draw_geometry(&mut pass, prop, index..index + 1, Some(pipelines));
                }
            } else {
                draw_geometry(&mut pass, prop, range, Some(pipelines));
            }
        }
    }
}
