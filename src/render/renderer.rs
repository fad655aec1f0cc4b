//! The long-lived [`Renderer`]: it opens the device, builds the pipelines, the samplers and the
//! shadow map once, uploads props, and renders frames (the per-frame work is in `encode.rs`), one
//! at a time behind a lock; device loss and the test-only faults ([`super::fault`]) are handled
//! here.
//!
//! # Conventions
//! As in [`super`]. Every GPU operation runs inside an out-of-memory and a validation error scope,
//! popped by [`pop_scopes`]; once the device is lost every later call fails with
//! [`RenderError::DeviceLost`].

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use glam::Mat4;
use wgpu::util::DeviceExt;

use super::encode::{GlobalsRaw, Targets};
use super::frame::{half_to_f32, Frame};
use super::{
    fault, forward, ground, mesh, occlusion, shadow, GpuContext, GpuProp, Instance, Lighting,
    RenderError, RendererOptions,
};
use crate::camera::Camera;
use crate::prop::Prop;

/// Image side (pixels) of the [`Renderer::warm_up`] frame.
const WARM_UP_SIZE_PX: f64 = 64.0;
/// Most samples along a texture footprint's long axis (anisotropic filtering; 16 is the usual
/// hardware maximum and what WebGPU allows): a seat seen at a grazing angle covers a long, thin
/// stretch of its texture, which one isotropic mip level blurs across its short axis too, where
/// a path tracer's pixel averages just that stretch.
const MAX_ANISOTROPY: u16 = 16;

/// The long-lived renderer. Create once; render many frames.
pub struct Renderer {
    pub(super) ctx: GpuContext,
    pub(super) samples: u32,
    pub(super) globals_buf: wgpu::Buffer,
    pub(super) globals_bg: wgpu::BindGroup,
    pub(super) shadow_globals_bg: wgpu::BindGroup,
    material_layout: wgpu::BindGroupLayout,
    material_sampler: wgpu::Sampler,
    white_view: wgpu::TextureView,
    pub(super) shadow: shadow::ShadowPass,
    pub(super) forward: forward::ForwardPass,
    pub(super) ground: ground::GroundPass,
    pub(super) targets: Mutex<Option<Targets>>,
    /// IEEE half → f32 for every bit pattern (read-back of the Rgba16Float target).
    pub(super) half_lut: Vec<f32>,
    /// Test-only injected fault ([`fault`]).
    fault: Option<fault::Fault>,
    /// Frames that reached the GPU (counts for [`fault`]).
    frames: AtomicUsize,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.ctx.describe())
            .field("samples", &self.samples)
            .field("shadow_map_size", &self.shadow.size)
            .finish()
    }
}

impl Renderer {
    /// Open the device and build the pipelines. Errors with installation advice when no adapter
    /// exists.
    pub fn new(options: &RendererOptions) -> Result<Self, RenderError> {
        if options.msaa_samples != 1 && options.msaa_samples != 4 {
            return Err(RenderError::InvalidOption(format!(
                "msaa_samples must be 1 or 4, not {}",
                options.msaa_samples
            )));
        }
        let fault = fault::from_env()?;
        if fault == Some(fault::Fault::NoAdapter) {
            return Err(RenderError::NoAdapter(format!(
                "simulated by {}=no-adapter",
                fault::FAULT_ENV
            )));
        }
        let ctx = GpuContext::new(options.adapter)?;
        if options.shadow_map_size == 0 || options.shadow_map_size > ctx.max_texture_dimension {
            return Err(RenderError::InvalidOption(format!(
                "shadow_map_size {} not in 1..={}",
                options.shadow_map_size, ctx.max_texture_dimension
            )));
        }
        let samples = if options.msaa_samples == 4 && ctx.msaa4_supported {
            4
        } else {
            1
        };
        let device = &ctx.device;
        let oom_scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let globals_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<GlobalsRaw>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_entry = wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[
                uniform_entry,
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let shadow_globals_layout =
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("shadow globals"),
                entries: &[uniform_entry],
            });
        let material_layout = mesh::material_layout(device);
        let shadow =
            shadow::ShadowPass::new(device, &shadow_globals_layout, options.shadow_map_size);
        let forward = forward::ForwardPass::new(device, &globals_layout, &material_layout, samples);
        let ground = ground::GroundPass::new(device, &globals_layout);
        let compare_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow compare"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let material_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("base colour"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            anisotropy_clamp: MAX_ANISOTROPY,
            ..Default::default()
        });
        let globals_bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: globals_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&shadow.map_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&compare_sampler),
                },
            ],
        });
        let shadow_globals_bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow globals"),
            layout: &shadow_globals_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals_buf.as_entire_binding(),
            }],
        });
        let white = device.create_texture_with_data(
            &ctx.queue,
            &wgpu::TextureDescriptor {
                label: Some("white"),
                size: wgpu::Extent3d {
                    width: 1,
                    height: 1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8UnormSrgb,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &[255, 255, 255, 255],
        );
        let white_view = white.create_view(&wgpu::TextureViewDescriptor::default());
        let half_lut = (0..=u16::MAX).map(half_to_f32).collect();
        pop_scopes(validation_scope, oom_scope)?;
        Ok(Self {
            ctx,
            samples,
            globals_buf,
            globals_bg,
            shadow_globals_bg,
            material_layout,
            material_sampler,
            white_view,
            shadow,
            forward,
            ground,
            targets: Mutex::new(None),
            half_lut,
            fault,
            frames: AtomicUsize::new(0),
        })
    }

    /// Why the device was lost, once it is: every later frame fails, open a new renderer.
    pub fn device_lost(&self) -> Option<String> {
        self.ctx.lost()
    }

    /// Fails with [`RenderError::DeviceLost`] when the device is lost.
    fn check_lost(&self) -> Result<(), RenderError> {
        match self.ctx.lost() {
            Some(why) => Err(RenderError::DeviceLost(why)),
            None => Ok(()),
        }
    }

    /// Counts a frame that is about to reach the GPU and applies an injected fault.
    fn count_frame(&self) -> Result<(), RenderError> {
        let done = self.frames.fetch_add(1, Ordering::SeqCst);
        match self.fault {
            Some(fault::Fault::DeviceLostAfter(n)) if done >= n => {
                self.ctx.lose(&format!(
                    "simulated by {}=device-lost-after={n}",
                    fault::FAULT_ENV
                ));
                self.check_lost()
            }
            Some(fault::Fault::OutOfMemoryAfter(n)) if done >= n => Err(RenderError::OutOfMemory(
                format!("simulated by {}=oom-after={n}", fault::FAULT_ENV),
            )),
            _ => Ok(()),
        }
    }

    /// After a failed GPU operation: [`RenderError::DeviceLost`] when the device is the cause,
    /// else `e`.
    fn lost_or(&self, e: RenderError) -> RenderError {
        match self.ctx.lost() {
            Some(why) => RenderError::DeviceLost(why),
            None => e,
        }
    }

    /// Render one tiny throw-away frame so that drivers which compile shader variants lazily
    /// (llvmpipe/lavapipe JIT-compiles them at the first draw, ~0.5 s) do it now. Call it on a
    /// background thread while the photo and props load to hide that latency.
    pub fn warm_up(&self) -> Result<(), RenderError> {
        crate::timing::quietly(|| self.warm_up_frame())
    }

    fn warm_up_frame(&self) -> Result<(), RenderError> {
        let n = [0.0, 1.0, 0.0];
        let tri = Prop {
            primitives: vec![crate::prop::Primitive {
                positions: vec![[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 1.0, 0.0]],
                normals: vec![n; 3],
                uvs: vec![[0.0; 2]; 3],
                indices: vec![0, 1, 2],
                base_color: [1.0; 4],
                // Textured, with mips, like real props: the sampling code is compiled too.
                texture: Some(crate::prop::Texture {
                    width: 4,
                    height: 4,
                    rgba8: vec![200; 64],
                }),
                material: crate::prop::Material::default(),
            }],
        };
        let gpu = self.upload(&tri)?;
        let cam = Camera::new(
            WARM_UP_SIZE_PX,
            WARM_UP_SIZE_PX,
            WARM_UP_SIZE_PX,
            0.0,
            0.0,
            1.0,
        )
        .map_err(RenderError::Camera)?;
        let model = Mat4::from_translation(glam::Vec3::new(0.0, 0.0, -3.0));
        // Not counted as frames for the test-only faults. Once with a sun and once without: the
        // passes' shaders differ (pipeline constants, `forward.rs` and `ground.rs`), and the
        // real frame's lighting is not known yet.
        let sunny = Lighting::default();
        let sunless = Lighting {
            sun_intensity: 0.0,
            shadow_opacity: 0.0,
            ..sunny
        };
        for lighting in [&sunny, &sunless] {
            self.render_frame(&cam, &[Instance { prop: &gpu, model }], lighting)?;
        }
        Ok(())
    }

    /// `name (backend, device type, driver)` of the adapter in use.
    pub fn adapter_description(&self) -> String {
        self.ctx.describe()
    }

    /// MSAA samples actually used (4 unless the adapter lacks it or 1 was asked for).
    pub fn msaa_samples(&self) -> u32 {
        self.samples
    }

    /// Upload a prop once; draw it in any number of frames and instances.
    pub fn upload(&self, prop: &Prop) -> Result<GpuProp, RenderError> {
        let occlusion = crate::timing::time("occlusion-map", || occlusion::occlusion_map(prop));
        self.upload_with_occlusion(prop, occlusion.as_ref())
    }

    /// [`Renderer::upload`] with the prop's contact-shadow map made beforehand
    /// ([`occlusion::occlusion_map`] of the same prop: CPU work that callers may overlap with
    /// other work).
    pub fn upload_with_occlusion(
        &self,
        prop: &Prop,
        occlusion: Option<&occlusion::OcclusionMap>,
    ) -> Result<GpuProp, RenderError> {
        // Same lock as `render`, so that error scopes never interleave between threads.
        let _guard = self
            .targets
            .lock()
            .map_err(|_| RenderError::Readback("render targets lock poisoned".into()))?;
        self.check_lost()?;
        let device = &self.ctx.device;
        let oom_scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let gpu = mesh::upload(
            &mesh::UploadContext {
                device: &self.ctx.device,
                queue: &self.ctx.queue,
                layout: &self.material_layout,
                sampler: &self.material_sampler,
                white: &self.white_view,
                max_texture_dimension: self.ctx.max_texture_dimension,
            },
            prop,
            occlusion.and_then(|m| m.sky.as_ref()),
        )
        .map(|mut g| {
            g.occlusion =
                occlusion.map(|m| self.ground.upload_occlusion(device, &self.ctx.queue, m));
            g
        });
        pop_scopes(validation_scope, oom_scope).map_err(|e| self.lost_or(e))?;
        gpu.map_err(|e| self.lost_or(e))
    }

    /// Render the props and the ground shadow for `camera` and read them back. Fails with
    /// [`RenderError::DeviceLost`] once the device is lost (for good: later calls fail too) and
    /// with [`RenderError::OutOfMemory`] when the frame does not fit in GPU memory.
    pub fn render(
        &self,
        camera: &Camera,
        instances: &[Instance<'_>],
        lighting: &Lighting,
    ) -> Result<Frame, RenderError> {
        self.check_lost()?;
        if !instances.is_empty() {
            self.count_frame()?;
        }
        self.render_frame(camera, instances, lighting)
            .map_err(|e| self.lost_or(e))
    }
}

/// Pop a validation scope then its enclosing out-of-memory scope, turning errors into
/// [`RenderError::Gpu`].
pub(super) fn pop_scopes(
    validation: wgpu::ErrorScopeGuard,
    oom: wgpu::ErrorScopeGuard,
) -> Result<(), RenderError> {
    let v = pollster::block_on(validation.pop());
    let o = pollster::block_on(oom.pop());
    match (v, o) {
        (_, Some(e)) | (Some(e @ wgpu::Error::OutOfMemory { .. }), None) => {
            Err(RenderError::OutOfMemory(e.to_string()))
        }
        (Some(e), None) => Err(RenderError::Gpu(e.to_string())),
        (None, None) => Ok(()),
    }
}
