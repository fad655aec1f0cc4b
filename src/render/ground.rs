//! Ground shadow-catcher pass: a full-screen triangle that writes the shadow opacity of the
//! ground plane `y = 0` into a one-channel matte: the sun's share of the ground's light times
//! what the shadow map hides of it (PCSS), and the sky's share times the sky the props' real
//! geometry hides ([`super::occlusion`], one map per prop bound as group 1 here). The ground
//! itself is never drawn.
//!
//! # Conventions
//! Matte [`super::MATTE_FORMAT`], 0 = photo unchanged, 1 = fully dark; one sample per pixel (the
//! shadow is soft, it needs no anti-aliasing), at half resolution for photos larger than
//! 2560 px (bilinearly up-sampled on read-back). Pixels whose ray misses the ground get 0.

use std::sync::OnceLock;

use super::occlusion::{OcclusionMap, MAP_SIZE};
use super::{shaders, MATTE_FORMAT};

/// A prop's sky-occlusion map on the GPU: the group-1 bind group of the ground pass.
#[derive(Debug)]
pub struct GpuOcclusion {
    pub bind_group: wgpu::BindGroup,
    /// Half the side of the covered square, in the prop's own units.
    pub half_side: f32,
    /// The prop's mean albedo ([`OcclusionMap::albedo`]).
    pub albedo: f32,
}

/// Where a frame's ground pass draws.
pub struct MatteTarget<'a> {
    pub matte: &'a wgpu::TextureView,
    /// The frame's matte in texels: the top-left corner of a target that may be larger.
    pub size: (u32, u32),
    /// The number of rectangles in the globals' `shaded` (0: the whole matte is drawn), each
    /// drawn as its own quad.
    pub shaded: u32,
}

/// Names of the ground shader's pipeline constants (`shaders/ground.wgsl`): whether the frame
/// has a sun share on the ground, and whether some footprint has no occlusion map.
const SUN_CONSTANT: &str = "SUN_ON_GROUND";
const PLAIN_CONSTANT: &str = "PLAIN_FOOTPRINTS";

/// Which parts of the ground shader a frame needs (the pipeline constants of the same names);
/// the others would add exact zeros.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GroundVariant {
    /// A sun share on the ground: the sun's shadow through the shadow map (PCSS).
    pub sun: bool,
    /// Some footprint without an occlusion map: its plain contact shadow.
    pub plain_footprints: bool,
}

impl GroundVariant {
    fn index(self) -> usize {
        usize::from(self.sun) * 2 + usize::from(self.plain_footprints)
    }
}

/// The ground pipelines (one per [`GroundVariant`], each made at its first use) and the layout
/// of its occlusion maps.
#[derive(Debug)]
pub struct GroundPass {
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    /// Indexed by [`GroundVariant::index`].
    pipelines: [OnceLock<wgpu::RenderPipeline>; 4],
    occlusion_layout: wgpu::BindGroupLayout,
    occlusion_sampler: wgpu::Sampler,
    /// A map of no occlusion, for frames whose props have none.
    pub(super) no_occlusion: wgpu::BindGroup,
}

impl GroundPass {
    pub fn new(device: &wgpu::Device, globals_layout: &wgpu::BindGroupLayout) -> Self {
        let module = shaders::module(device, "ground.wgsl", shaders::GROUND);
        let occlusion_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("occlusion"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let occlusion_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("occlusion"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ground"),
            bind_group_layouts: &[Some(globals_layout), Some(&occlusion_layout)],
            immediate_size: 0,
        });
        // A new texture reads as zeros: no occlusion.
        let empty = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("no occlusion"),
            size: wgpu::Extent3d {
                width: 1,
                height: 1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let no_occlusion = occlusion_group(
            device,
            &occlusion_layout,
            &empty.create_view(&wgpu::TextureViewDescriptor::default()),
            &occlusion_sampler,
        );
        Self {
            module,
            layout,
            pipelines: Default::default(),
            occlusion_layout,
            occlusion_sampler,
            no_occlusion,
        }
    }

    /// The pipeline of `variant`, made now if this is its first use.
    pub fn pipeline(&self, device: &wgpu::Device, variant: GroundVariant) -> &wgpu::RenderPipeline {
        self.pipelines[variant.index()].get_or_init(|| {
            let constants = [
                (SUN_CONSTANT, f64::from(u8::from(variant.sun))),
                (
                    PLAIN_CONSTANT,
                    f64::from(u8::from(variant.plain_footprints)),
                ),
            ];
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("ground"),
                layout: Some(&self.layout),
                vertex: wgpu::VertexState {
                    module: &self.module,
                    entry_point: Some("vs_ground"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &self.module,
                    entry_point: Some("fs_ground"),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        ..Default::default()
                    },
                    targets: &[Some(wgpu::ColorTargetState {
                        format: MATTE_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })
    }

    /// Upload a prop's occlusion map (R8Unorm, [`MAP_SIZE`]² texels).
    pub fn upload_occlusion(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        map: &OcclusionMap,
    ) -> GpuOcclusion {
        use wgpu::util::DeviceExt;
        let bytes: Vec<u8> = map
            .data
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        let side = MAP_SIZE as u32;
        let texture = device.create_texture_with_data(
            queue,
            &wgpu::TextureDescriptor {
                label: Some("occlusion map"),
                size: wgpu::Extent3d {
                    width: side,
                    height: side,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &bytes,
        );
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        GpuOcclusion {
            bind_group: occlusion_group(
                device,
                &self.occlusion_layout,
                &view,
                &self.occlusion_sampler,
            ),
            half_side: map.half_side,
            albedo: map.albedo,
        }
    }

    /// Record the ground pass into `target` with `pipeline` (of [`GroundPass::pipeline`]) and
    /// the occlusion map of one of the props.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::RenderPipeline,
        target: &MatteTarget<'_>,
        globals: &wgpu::BindGroup,
        occlusion: &wgpu::BindGroup,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("ground"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target.matte,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        // The matte's texels of this frame: the top-left corner of a target that may be larger.
        let (w, h) = target.size;
        pass.set_viewport(0.0, 0.0, w as f32, h as f32, 0.0, 1.0);
        pass.set_scissor_rect(0, 0, w, h);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, globals, &[]);
        pass.set_bind_group(1, occlusion, &[]);
        // `shaders/ground.wgsl` `vs_ground`: a full-screen triangle, or a quad per rectangle.
        if target.shaded == 0 {
            pass.draw(0..3, 0..1);
        } else {
            pass.draw(0..6, 0..target.shaded);
        }
    }
}

fn occlusion_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    view: &wgpu::TextureView,
    sampler: &wgpu::Sampler,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("occlusion"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(view),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    })
}
