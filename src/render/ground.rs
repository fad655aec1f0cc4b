//! Ground shadow-catcher pass: a full-screen triangle that writes the shadow opacity of the
//! ground plane `y = 0` (sun shadow from the shadow map, with PCF, and the props' contact
//! occlusion) into a one-channel matte. The ground itself is never drawn.
//!
//! # Conventions
//! Matte [`super::MATTE_FORMAT`], 0 = photo unchanged, 1 = fully dark; one sample per pixel (the
//! shadow is soft, it needs no anti-aliasing), at half resolution for photos larger than
//! 2560 px (bilinearly up-sampled on read-back). Pixels whose ray misses the ground get 0.

use super::{shaders, MATTE_FORMAT};

/// The ground pipeline.
#[derive(Debug)]
pub struct GroundPass {
    pipeline: wgpu::RenderPipeline,
}

impl GroundPass {
    pub fn new(device: &wgpu::Device, globals_layout: &wgpu::BindGroupLayout) -> Self {
        let module = shaders::module(device, "ground.wgsl", shaders::GROUND);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ground"),
            bind_group_layouts: &[Some(globals_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("ground"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_ground"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_ground"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: MATTE_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        Self { pipeline }
    }

    /// Record the ground pass into `matte`.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        matte: &wgpu::TextureView,
        globals: &wgpu::BindGroup,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("ground"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: matte,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, globals, &[]);
        pass.draw(0..3, 0..1);
    }
}
