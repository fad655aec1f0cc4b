//! Headless wgpu renderer: props standing on the ground plane, lit by a directional sun with a
//! shadow map, plus a shadow matte of the (invisible) ground, read back to the CPU.
//!
//! Structure (after rerun's `re_renderer`): a long-lived [`Renderer`] owns the device, queue,
//! pipelines, samplers and the shadow map, created once; [`Renderer::upload`] turns a
//! [`Prop`](crate::prop::Prop) into a reusable [`GpuProp`]; [`Renderer::render`] takes the
//! per-frame data (camera, instances, lighting) and returns a [`Frame`]. One file per pass:
//! [`shadow`], [`forward`], [`ground`]; matrices in [`view`]; WGSL in `shaders/` ([`shaders`]).
//!
//! ```no_run
//! # use svm_insert::{camera::Camera, prop::Prop, render::*};
//! # fn main() -> Result<(), RenderError> {
//! # let prop = Prop::default();
//! let r = Renderer::new(&RendererOptions::default())?;
//! let chair = r.upload(&prop)?;
//! let cam = Camera::new(1920.0, 1080.0, 1400.0, 0.1, 0.0, 1.6).map_err(RenderError::Camera)?;
//! let model = glam::Mat4::from_translation(glam::Vec3::new(0.5, 0.0, -5.0));
//! let frame = r.render(&cam, &[Instance { prop: &chair, model }], &Lighting::default())?;
//! # Ok(()) }
//! ```
//!
//! # Conventions
//! * Camera and world as in [`crate::camera`]; the projection reproduces
//!   [`Camera::project`] exactly (reverse-Z, see [`view`]).
//! * **Sun**: `sun_elevation` is the angle above the ground plane (radians, (0, π/2]);
//!   `sun_azimuth` is measured in the ground plane from the camera's *backward* direction
//!   (world `+z`, the sun behind the camera) turning toward the camera's *left* (world `−x`):
//!   0 = sun behind the camera (shadows fall straight away from it), π/2 = sun on the left
//!   (shadows fall to the right), π = sun in front (back-lit), −π/2 = sun on the right. The
//!   unit vector toward the sun is `(−cos e·sin a, sin e, cos e·cos a)`. The default (e = 45°,
//!   a = 45°) is a sun from the upper left behind the camera: the prop's front is lit and its
//!   shadow falls behind it to the right.
//! * **Frame**: only a rectangle of the image ([`Frame::rect`]) that contains every prop and its
//!   shadow is rendered; outside it the prop alpha and the shadow are exactly 0. Prop colour is
//!   linear RGB premultiplied by alpha (4x MSAA resolved); the shadow matte is the ground's
//!   opacity in 0..1 (multiply the photo by `1 − shadow`); for photos larger than 2560 px it is
//!   rendered at half resolution and bilinearly up-sampled (the shadow is soft).
//! * **Threads**: `Renderer` is `Send + Sync`; `upload` and `render` take an internal lock, so
//!   frames are rendered one at a time. [`Renderer::warm_up`] hides the driver's first-draw
//!   shader compilation (≈0.2–0.5 s on lavapipe) when run while inputs load.
//! * Output size = camera image size (`Camera::width × height`, integers), up to the device's
//!   maximum texture size.

pub mod context;
pub mod fault;
pub mod forward;
pub mod ground;
pub mod mesh;
pub mod shaders;
pub mod shadow;
pub mod view;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use bytemuck::{Pod, Zeroable};
use glam::{DVec3, Mat3, Mat4};
use thiserror::Error;
use wgpu::util::DeviceExt;

pub use context::{AdapterPreference, GpuContext};
pub use mesh::GpuProp;
pub use view::PixelRect;

use crate::camera::{Camera, CameraError};
use crate::prop::Prop;

/// Colour target format of the prop pass (linear, premultiplied).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Depth format of the prop pass.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Format of the ground shadow matte.
pub const MATTE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
/// Most props whose contact shadow is drawn (size of the footprint array in `common.wgsl`).
pub const MAX_CONTACT_SHADOWS: usize = 32;
/// Row pitch alignment of texture → buffer copies (WebGPU `COPY_BYTES_PER_ROW_ALIGNMENT`).
const ROW_ALIGN: u32 = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
/// Largest PCF filter radius (metres on the light's image plane) at `softness = 1`; about the
/// penumbra of a chair-sized object in sunlight.
const MAX_PCF_RADIUS_M: f64 = 0.08;
/// Receiver depth bias (metres along the sun direction) against shadow acne.
const RECEIVER_BIAS_M: f64 = 0.01;
/// Contact-shadow radius as a fraction of the prop footprint's smaller half-size (its width).
const CONTACT_RADIUS_FRACTION: f64 = 0.6;
/// Bounds of the contact-shadow radius (metres).
const CONTACT_RADIUS_MIN_M: f64 = 0.05;
const CONTACT_RADIUS_MAX_M: f64 = 1.0;

/// Errors of the renderer.
#[derive(Debug, Error)]
pub enum RenderError {
    #[error(
        "no GPU adapter found ({0}). Install a Vulkan driver: on Debian/Ubuntu \
         `apt-get install mesa-vulkan-drivers libvulkan1` (software renderer lavapipe)"
    )]
    NoAdapter(String),
    #[error("could not open the GPU device: {0}")]
    Device(String),
    #[error("invalid prop: {0}")]
    InvalidProp(String),
    #[error("invalid renderer option: {0}")]
    InvalidOption(String),
    #[error("image {width}×{height} is larger than the device's maximum texture size {max}")]
    TooLarge { width: u32, height: u32, max: u32 },
    #[error("invalid camera: {0}")]
    Camera(CameraError),
    #[error("invalid lighting: {0}")]
    InvalidLighting(String),
    #[error("invalid instance transform: {0}")]
    InvalidInstance(String),
    #[error("GPU read-back failed: {0}")]
    Readback(String),
    #[error("GPU error: {0}")]
    Gpu(String),
    /// The device stopped working (driver reset, GPU removed): nothing more renders on it.
    #[error("the GPU device was lost ({0})")]
    DeviceLost(String),
    /// The GPU could not allocate what a frame needs (the device stays usable).
    #[error("the GPU ran out of memory: {0}")]
    OutOfMemory(String),
}

/// Options of [`Renderer::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RendererOptions {
    /// Which adapter to prefer.
    pub adapter: AdapterPreference,
    /// MSAA samples for the props: 4 (default) or 1.
    pub msaa_samples: u32,
    /// Side of the square shadow map in texels.
    pub shadow_map_size: u32,
}

/// Image side (pixels) of the [`Renderer::warm_up`] frame.
const WARM_UP_SIZE_PX: f64 = 64.0;

/// Default shadow-map side (texels): ~1 mm texels over a 1 m chair plus margins.
pub const DEFAULT_SHADOW_MAP_SIZE: u32 = 2048;

impl Default for RendererOptions {
    fn default() -> Self {
        Self {
            adapter: AdapterPreference::HighPerformance,
            msaa_samples: 4,
            shadow_map_size: DEFAULT_SHADOW_MAP_SIZE,
        }
    }
}

/// One prop placed in the world.
#[derive(Debug, Clone, Copy)]
pub struct Instance<'a> {
    pub prop: &'a GpuProp,
    /// Prop frame → world (metres, y up, ground y = 0).
    pub model: Mat4,
}

/// The sun, the ambient light and the shadow strengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Sun elevation above the ground plane, radians, in (0, π/2].
    pub sun_elevation: f64,
    /// Sun azimuth, radians (see the module doc's "Conventions").
    pub sun_azimuth: f64,
    /// Shadow edge softness in [0, 1]: 0 = hard (one bilinear PCF tap), 1 = widest penumbra.
    pub softness: f32,
    /// Linear RGB ambient light (e.g. from the photo, by the compositor's `ambient_from_photo`).
    pub ambient: [f32; 3],
    /// Sun irradiance on a surface facing it (linear, white).
    pub sun_intensity: f32,
    /// Fraction of the ground's light that the sun provides, in [0, 1]: the opacity of a full
    /// sun shadow on the ground.
    pub shadow_opacity: f32,
    /// Darkening of the ground right under a prop (contact shadow), in [0, 1].
    pub contact_strength: f32,
}

/// Default sun elevation: 45°.
pub const DEFAULT_SUN_ELEVATION: f64 = std::f64::consts::FRAC_PI_4;
/// Default sun azimuth: 45° (behind the camera, to its left: light from the upper left).
pub const DEFAULT_SUN_AZIMUTH: f64 = std::f64::consts::FRAC_PI_4;
/// Default ambient level: a neutral grey sky that leaves sun-facing sides ~2.5× brighter than
/// shaded ones, as in daylight.
pub const DEFAULT_AMBIENT: f32 = 0.35;
/// Default sun irradiance.
pub const DEFAULT_SUN_INTENSITY: f32 = 0.9;
/// Default opacity of a full sun shadow on the ground (sunlit ground is ~2.5× brighter than
/// shade on a clear day).
pub const DEFAULT_SHADOW_OPACITY: f32 = 0.6;
/// Default contact-shadow strength.
pub const DEFAULT_CONTACT_STRENGTH: f32 = 0.45;

impl Default for Lighting {
    fn default() -> Self {
        Self {
            sun_elevation: DEFAULT_SUN_ELEVATION,
            sun_azimuth: DEFAULT_SUN_AZIMUTH,
            softness: 0.5,
            ambient: [DEFAULT_AMBIENT; 3],
            sun_intensity: DEFAULT_SUN_INTENSITY,
            shadow_opacity: DEFAULT_SHADOW_OPACITY,
            contact_strength: DEFAULT_CONTACT_STRENGTH,
        }
    }
}

/// A rendered frame, on the CPU.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Full image size (the camera's).
    pub width: u32,
    pub height: u32,
    /// The rendered rectangle; outside it everything is transparent and unshadowed.
    pub rect: PixelRect,
    /// Prop colour, linear premultiplied RGBA, `rect.width × rect.height`, row-major.
    pub prop: Vec<[f32; 4]>,
    /// Ground shadow opacity 0..1, `rect.width × rect.height`, row-major.
    pub shadow: Vec<f32>,
}

impl Frame {
    /// An empty frame (nothing drawn).
    pub fn empty(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            rect: PixelRect::default(),
            prop: Vec::new(),
            shadow: Vec::new(),
        }
    }
    /// Premultiplied linear RGBA of full-image pixel `(x, y)`.
    pub fn prop_at(&self, x: u32, y: u32) -> [f32; 4] {
        if self.rect.contains(x, y) {
            self.prop[self.index(x, y)]
        } else {
            [0.0; 4]
        }
    }
    /// Shadow opacity of full-image pixel `(x, y)`.
    pub fn shadow_at(&self, x: u32, y: u32) -> f32 {
        if self.rect.contains(x, y) {
            self.shadow[self.index(x, y)]
        } else {
            0.0
        }
    }
    fn index(&self, x: u32, y: u32) -> usize {
        (y - self.rect.y) as usize * self.rect.width as usize + (x - self.rect.x) as usize
    }
}

/// One draw: a prop and its row in the instance buffer.
pub struct DrawItem<'a> {
    pub prop: &'a GpuProp,
    pub index: u32,
}

/// Per-instance vertex data: model matrix and normal matrix (columns).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct InstanceRaw {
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

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct FootprintRaw {
    centre_u: [f32; 4],
    v_half: [f32; 4],
    params: [f32; 4],
}

/// Mirror of `Globals` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct GlobalsRaw {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    cam_to_world: [[f32; 4]; 4],
    intrinsics: [f32; 4],
    rect: [f32; 4],
    sun_dir: [f32; 4],
    ambient: [f32; 4],
    shadow: [f32; 4],
    counts: [f32; 4],
    footprints: [FootprintRaw; MAX_CONTACT_SHADOWS],
}

/// Render targets and read-back buffers for one rectangle size, kept between frames.
struct Targets {
    width: u32,
    height: u32,
    msaa_color: Option<wgpu::TextureView>,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    matte: wgpu::Texture,
    matte_view: wgpu::TextureView,
    color_buf: wgpu::Buffer,
    matte_buf: wgpu::Buffer,
    /// Matte texels per side are `ceil(width / matte_scale)` × `ceil(height / matte_scale)`.
    matte_scale: u32,
    matte_width: u32,
    matte_height: u32,
    color_pitch: u32,
    matte_pitch: u32,
}

/// The long-lived renderer. Create once; render many frames.
pub struct Renderer {
    ctx: GpuContext,
    samples: u32,
    globals_buf: wgpu::Buffer,
    globals_bg: wgpu::BindGroup,
    shadow_globals_bg: wgpu::BindGroup,
    material_layout: wgpu::BindGroupLayout,
    material_sampler: wgpu::Sampler,
    white_view: wgpu::TextureView,
    shadow: shadow::ShadowPass,
    forward: forward::ForwardPass,
    ground: ground::GroundPass,
    targets: Mutex<Option<Targets>>,
    /// IEEE half → f32 for every bit pattern (read-back of the Rgba16Float target).
    half_lut: Vec<f32>,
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
        // Not counted as a frame for the test-only faults.
        self.render_frame(
            &cam,
            &[Instance { prop: &gpu, model }],
            &Lighting::default(),
        )?;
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
        );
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

    /// [`Renderer::render`] without the device-loss check and the frame count.
    fn render_frame(
        &self,
        camera: &Camera,
        instances: &[Instance<'_>],
        lighting: &Lighting,
    ) -> Result<Frame, RenderError> {
        let (width, height) = image_size(camera)?;
        let max = self.ctx.max_texture_dimension;
        if width > max || height > max {
            return Err(RenderError::TooLarge { width, height, max });
        }
        check_lighting(lighting)?;
        if instances.is_empty() {
            return Ok(Frame::empty(width, height));
        }
        let to_sun = view::sun_direction(lighting.sun_elevation, lighting.sun_azimuth);

        // World bounds of the casters, footprints, and the points whose image the frame covers.
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        let mut raws = Vec::with_capacity(instances.len());
        let mut footprints = [FootprintRaw::zeroed(); MAX_CONTACT_SHADOWS];
        let mut cover = Vec::with_capacity(instances.len() * 24);
        for (k, inst) in instances.iter().enumerate() {
            raws.push(instance_raw(&inst.model)?);
            let corners =
                view::transformed_corners(&inst.model, inst.prop.bounds_min, inst.prop.bounds_max);
            for c in corners {
                lo = lo.min(c);
                hi = hi.max(c);
                cover.push(c);
            }
            let fp = footprint(&inst.model, inst.prop);
            if k < MAX_CONTACT_SHADOWS {
                footprints[k] = fp.raw;
            }
            cover.extend_from_slice(&fp.corners);
        }
        lo.y = lo.y.min(0.0);
        let fit = view::fit_light(lo, hi, to_sun, self.shadow.size);
        let pcf_radius_m = f64::from(lighting.softness) * MAX_PCF_RADIUS_M;
        // Ground shadow of each caster corner (along −to_sun), grown by the PCF radius.
        let grow = pcf_radius_m + fit.texel_m * 2.0;
        let casters: Vec<DVec3> = cover.iter().take(instances.len() * 8).copied().collect();
        for c in casters {
            let g = c - to_sun * (c.y.max(0.0) / to_sun.y);
            for (dx, dz) in [(-grow, -grow), (-grow, grow), (grow, -grow), (grow, grow)] {
                cover.push(DVec3::new(g.x + dx, 0.0, g.z + dz));
            }
        }
        let rect = view::covering_rect(camera, &cover, width, height);
        if rect.is_empty() {
            return Ok(Frame::empty(width, height));
        }

        let globals = GlobalsRaw {
            view_proj: view::view_projection(camera, &rect).to_cols_array_2d(),
            light_view_proj: fit.view_proj.to_cols_array_2d(),
            cam_to_world: view::camera_to_world(camera).as_mat4().to_cols_array_2d(),
            intrinsics: [
                camera.focal_px as f32,
                camera.principal_point.x as f32,
                camera.principal_point.y as f32,
                matte_scale(width, height) as f32,
            ],
            rect: [
                rect.x as f32,
                rect.y as f32,
                rect.width as f32,
                rect.height as f32,
            ],
            sun_dir: [
                to_sun.x as f32,
                to_sun.y as f32,
                to_sun.z as f32,
                lighting.sun_intensity,
            ],
            ambient: [
                lighting.ambient[0],
                lighting.ambient[1],
                lighting.ambient[2],
                0.0,
            ],
            shadow: [
                1.0 / self.shadow.size as f32,
                (RECEIVER_BIAS_M / fit.depth_range_m) as f32,
                (pcf_radius_m / fit.texel_m).max(1.0) as f32,
                lighting.shadow_opacity,
            ],
            counts: [
                instances.len().min(MAX_CONTACT_SHADOWS) as f32,
                lighting.contact_strength,
                0.0,
                0.0,
            ],
            footprints,
        };
        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        // One frame at a time: the lock also keeps the error scopes below from interleaving
        // between threads (with wgpu's `std` feature off they are global, not thread-local).
        let mut guard = self
            .targets
            .lock()
            .map_err(|_| RenderError::Readback("render targets lock poisoned".into()))?;
        let oom_scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        queue.write_buffer(&self.globals_buf, 0, bytemuck::bytes_of(&globals));
        let instance_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("instances"),
            contents: bytemuck::cast_slice(&raws),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let items: Vec<DrawItem<'_>> = instances
            .iter()
            .enumerate()
            .map(|(i, inst)| DrawItem {
                prop: inst.prop,
                index: i as u32,
            })
            .collect();

        let scale = matte_scale(width, height);
        let reuse = matches!(&*guard, Some(t) if t.width == rect.width && t.height == rect.height && t.matte_scale == scale);
        if !reuse {
            *guard = Some(self.create_targets(rect.width, rect.height, scale));
        }
        let t = guard
            .as_ref()
            .ok_or_else(|| RenderError::Readback("render targets missing".into()))?;

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        self.shadow
            .encode(&mut encoder, &self.shadow_globals_bg, &instance_buf, &items);
        self.forward.encode(
            &mut encoder,
            &forward::ForwardTargets {
                msaa_color: t.msaa_color.as_ref(),
                resolve: &t.resolve_view,
                depth: &t.depth_view,
            },
            &self.globals_bg,
            &instance_buf,
            &items,
        );
        self.ground
            .encode(&mut encoder, &t.matte_view, &self.globals_bg);
        for (tex, buf, pitch, w, h) in [
            (
                &t.resolve,
                &t.color_buf,
                t.color_pitch,
                rect.width,
                rect.height,
            ),
            (
                &t.matte,
                &t.matte_buf,
                t.matte_pitch,
                t.matte_width,
                t.matte_height,
            ),
        ] {
            let extent = wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            };
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: tex,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(pitch),
                        rows_per_image: Some(h),
                    },
                },
                extent,
            );
        }
        queue.submit([encoder.finish()]);
        if let Err(e) = pop_scopes(validation_scope, oom_scope) {
            // The targets may be the failed allocation: rebuild them next time.
            *guard = None;
            return Err(e);
        }

        let color = self.read_buffer(&t.color_buf)?;
        let matte = self.read_buffer(&t.matte_buf)?;
        if let Some(e) = self.ctx.take_uncaptured() {
            t.color_buf.unmap();
            t.matte_buf.unmap();
            *guard = None;
            return Err(RenderError::Gpu(e));
        }
        let (w, h) = (rect.width as usize, rect.height as usize);
        let mut prop = Vec::with_capacity(w * h);
        for y in 0..h {
            let row = &color[y * t.color_pitch as usize..][..w * 8];
            prop.extend(row.chunks_exact(8).map(|px| {
                let c = |i: usize| {
                    self.half_lut[u16::from_le_bytes([px[2 * i], px[2 * i + 1]]) as usize]
                };
                [c(0), c(1), c(2), c(3)]
            }));
        }
        let shadow = upsample_matte(
            &MatteReadback {
                bytes: &matte,
                pitch: t.matte_pitch as usize,
                scale: t.matte_scale,
                width: t.matte_width as usize,
                height: t.matte_height as usize,
            },
            w,
            h,
        );
        t.color_buf.unmap();
        t.matte_buf.unmap();
        Ok(Frame {
            width,
            height,
            rect,
            prop,
            shadow,
        })
    }

    /// Map a read-back buffer, wait for the GPU, copy its bytes out.
    fn read_buffer(&self, buf: &wgpu::Buffer) -> Result<Vec<u8>, RenderError> {
        let (tx, rx) = std::sync::mpsc::channel();
        buf.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            // The receiver outlives this callback (we wait for it below).
            let _ = tx.send(r);
        });
        self.ctx
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let view = buf
            .slice(..)
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        Ok(view.to_vec())
    }

    fn create_targets(&self, width: u32, height: u32, matte_scale: u32) -> Targets {
        let device = &self.ctx.device;
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let tex = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let msaa_color = (self.samples > 1).then(|| {
            tex("msaa colour", COLOR_FORMAT, self.samples, attach)
                .create_view(&wgpu::TextureViewDescriptor::default())
        });
        let resolve = tex(
            "prop colour",
            COLOR_FORMAT,
            1,
            attach | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = tex("depth", DEPTH_FORMAT, self.samples, attach);
        let matte_width = width.div_ceil(matte_scale);
        let matte_height = height.div_ceil(matte_scale);
        let matte = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow matte"),
            size: wgpu::Extent3d {
                width: matte_width,
                height: matte_height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: MATTE_FORMAT,
            usage: attach | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let color_pitch = align_up(width * 8, ROW_ALIGN);
        let matte_pitch = align_up(matte_width, ROW_ALIGN);
        let buf = |label, pitch: u32, rows: u32| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: u64::from(pitch) * u64::from(rows),
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        };
        Targets {
            width,
            height,
            msaa_color,
            resolve_view: resolve.create_view(&wgpu::TextureViewDescriptor::default()),
            resolve,
            depth_view: depth.create_view(&wgpu::TextureViewDescriptor::default()),
            matte_view: matte.create_view(&wgpu::TextureViewDescriptor::default()),
            matte,
            color_buf: buf("colour read-back", color_pitch, height),
            matte_buf: buf("matte read-back", matte_pitch, matte_height),
            matte_scale,
            matte_width,
            matte_height,
            color_pitch,
            matte_pitch,
        }
    }
}

/// Images whose larger side exceeds this (pixels) get a half-resolution ground matte: the shadow
/// is soft, and the ground pass (PCF per pixel) dominates the frame time at 4000 × 3000.
const HALF_RES_MATTE_ABOVE_PX: u32 = 2560;

/// Down-scale factor of the ground matte for an image size (1 or 2).
fn matte_scale(width: u32, height: u32) -> u32 {
    if width.max(height) > HALF_RES_MATTE_ABOVE_PX {
        2
    } else {
        1
    }
}

/// A read-back matte: rows of `pitch` bytes, `width × height` texels, `scale` down-sampling.
struct MatteReadback<'a> {
    bytes: &'a [u8],
    pitch: usize,
    scale: u32,
    width: usize,
    height: usize,
}

/// The read-back matte at the full `w × h` rectangle resolution (bilinear when it was rendered
/// smaller).
fn upsample_matte(m: &MatteReadback<'_>, w: usize, h: usize) -> Vec<f32> {
    let texel = |x: usize, y: usize| f32::from(m.bytes[y * m.pitch + x]) / 255.0;
    if m.scale == 1 {
        let mut out = Vec::with_capacity(w * h);
        for y in 0..h {
            out.extend((0..w).map(|x| texel(x, y)));
        }
        return out;
    }
    let s = m.scale as f32;
    let (mw, mh) = (m.width, m.height);
    // Texel (i, j) of the matte is centred on full-resolution pixel coordinate s·(i + ½).
    let coord = |p: usize, n: usize| {
        let c = ((p as f32 + 0.5) / s - 0.5).max(0.0);
        let i0 = (c as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        (i0, i1, c - i0 as f32)
    };
    let xs: Vec<(usize, usize, f32)> = (0..w).map(|x| coord(x, mw)).collect();
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let (y0, y1, fy) = coord(y, mh);
        out.extend(xs.iter().map(|&(x0, x1, fx)| {
            let top = texel(x0, y0) * (1.0 - fx) + texel(x1, y0) * fx;
            let bottom = texel(x0, y1) * (1.0 - fx) + texel(x1, y1) * fx;
            top * (1.0 - fy) + bottom * fy
        }));
    }
    out
}

/// Pop a validation scope then its enclosing out-of-memory scope, turning errors into
/// [`RenderError::Gpu`].
fn pop_scopes(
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

fn align_up(v: u32, a: u32) -> u32 {
    v.div_ceil(a) * a
}

/// Integer image size of a camera.
fn image_size(camera: &Camera) -> Result<(u32, u32), RenderError> {
    let ok = |v: f64| v.fract() == 0.0 && v >= 1.0 && v <= f64::from(u32::MAX);
    if !ok(camera.width) || !ok(camera.height) {
        return Err(RenderError::Camera(CameraError::InvalidParameter {
            name: "image size",
            value: camera.width,
            why: "width and height must be positive integers",
        }));
    }
    Ok((camera.width as u32, camera.height as u32))
}

fn check_lighting(l: &Lighting) -> Result<(), RenderError> {
    let e = l.sun_elevation;
    if !(e.is_finite() && e > 0.0 && e <= std::f64::consts::FRAC_PI_2) {
        return Err(RenderError::InvalidLighting(format!(
            "sun elevation {:.2}° must be in (0°, 90°]",
            e.to_degrees()
        )));
    }
    if !l.sun_azimuth.is_finite() {
        return Err(RenderError::InvalidLighting(
            "sun azimuth must be finite".into(),
        ));
    }
    for (name, v) in [
        ("softness", l.softness),
        ("shadow_opacity", l.shadow_opacity),
        ("contact_strength", l.contact_strength),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(RenderError::InvalidLighting(format!(
                "{name} {v} must be in [0, 1]"
            )));
        }
    }
    if !(l.sun_intensity.is_finite() && l.sun_intensity >= 0.0)
        || l.ambient.iter().any(|a| !a.is_finite() || *a < 0.0)
    {
        return Err(RenderError::InvalidLighting(
            "sun intensity and ambient must be finite and ≥ 0".into(),
        ));
    }
    Ok(())
}

fn instance_raw(model: &Mat4) -> Result<InstanceRaw, RenderError> {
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

struct Footprint {
    raw: FootprintRaw,
    /// Ground corners of the footprint grown by the contact radius.
    corners: [DVec3; 4],
}

/// The prop's footprint on the ground: its local x/z bounds mapped by `model`.
fn footprint(model: &Mat4, prop: &GpuProp) -> Footprint {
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
    let eu = u * (hu + radius);
    let ev = v * (hv + radius);
    let corner = |p: glam::DVec2| DVec3::new(p.x, 0.0, p.y);
    Footprint {
        raw: FootprintRaw {
            centre_u: [c2.x as f32, c2.y as f32, u.x as f32, u.y as f32],
            v_half: [v.x as f32, v.y as f32, hu as f32, hv as f32],
            params: [radius as f32, 0.0, 0.0, 0.0],
        },
        corners: [
            corner(c2 + eu + ev),
            corner(c2 + eu - ev),
            corner(c2 - eu + ev),
            corner(c2 - eu - ev),
        ],
    }
}

/// IEEE 754 binary16 → f32.
fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let man = f32::from(h & 0x3ff);
    match exp {
        0 => sign * man * (2.0f32).powi(-24),
        31 => {
            if man == 0.0 {
                sign * f32::INFINITY
            } else {
                f32::NAN
            }
        }
        _ => sign * (1.0 + man / 1024.0) * (2.0f32).powi(exp - 15),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_conversion() {
        assert_eq!(half_to_f32(0x3c00), 1.0);
        assert_eq!(half_to_f32(0x0000), 0.0);
        assert_eq!(half_to_f32(0xc000), -2.0);
        assert_eq!(half_to_f32(0x3800), 0.5);
        assert_eq!(half_to_f32(0x0001), 2f32.powi(-24));
        assert!(half_to_f32(0x7c00).is_infinite());
        assert!(half_to_f32(0x7e00).is_nan());
    }

    #[test]
    fn matte_upsampling() {
        // 2×2 matte of a 4×3 rectangle at scale 2, pitch 4 bytes.
        let bytes = [0u8, 255, 9, 9, 0, 255, 9, 9];
        let m = MatteReadback {
            bytes: &bytes,
            pitch: 4,
            scale: 2,
            width: 2,
            height: 2,
        };
        let up = upsample_matte(&m, 4, 3);
        assert_eq!(up.len(), 12);
        for row in up.chunks(4) {
            // Left border clamps to texel 0, right border to texel 1, halfway in between.
            assert_eq!(row[0], 0.0);
            assert!((row[1] - 0.25).abs() < 1e-6 && (row[2] - 0.75).abs() < 1e-6);
            assert_eq!(row[3], 1.0);
        }
        let same = MatteReadback { scale: 1, ..m };
        assert_eq!(upsample_matte(&same, 2, 2), vec![0.0, 1.0, 0.0, 1.0]);
        assert_eq!(matte_scale(1920, 1080), 1);
        assert_eq!(matte_scale(4000, 3000), 2);
    }

    #[test]
    fn lighting_validation() {
        assert!(check_lighting(&Lighting::default()).is_ok());
        let bad = Lighting {
            sun_elevation: 0.0,
            ..Default::default()
        };
        assert!(check_lighting(&bad).is_err());
        let bad = Lighting {
            softness: 1.5,
            ..Default::default()
        };
        assert!(check_lighting(&bad).is_err());
    }

    #[test]
    fn globals_layout_matches_wgsl_size() {
        // The Rust mirror must have exactly the size naga computes for the WGSL struct.
        let module = naga::front::wgsl::parse_str(shaders::COMMON).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let size_of = |name: &str| {
            let (handle, _) = module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(name))
                .unwrap();
            layouter[handle].size as usize
        };
        assert_eq!(std::mem::size_of::<GlobalsRaw>(), size_of("Globals"));
        assert_eq!(std::mem::size_of::<FootprintRaw>(), size_of("Footprint"));
    }
}
