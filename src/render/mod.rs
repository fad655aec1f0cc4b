//! Headless wgpu renderer: props standing on the ground plane, lit by a directional sun with a
//! shadow map, plus a shadow matte of the (invisible) ground, read back to the CPU.
//!
//! Structure (after rerun's `re_renderer`): a long-lived [`Renderer`] owns the device, queue,
//! pipelines, samplers and the shadow map, created once (the forward and ground passes'
//! pipelines one per combination of their shaders' pipeline constants, each at its first use:
//! llvmpipe runs the code behind a false uniform branch, so a frame without a sun gets a shader
//! without the sun's lookups); [`Renderer::upload`] turns a
//! [`Prop`](crate::prop::Prop) into a reusable [`GpuProp`]; [`Renderer::render`] takes the
//! per-frame data (camera, instances, lighting) and returns a [`Frame`]. One file per pass:
//! [`shadow`], [`forward`], [`ground`]; matrices in [`view`]; WGSL in `shaders/` ([`shaders`]).
//! The renderer itself is in `renderer.rs`, a frame's encoding and read-back in `encode.rs`, the
//! frame in `frame.rs`, instances and their footprints in `instance.rs`, lighting in `lighting.rs`.
//!
//! ```no_run
//! # // The plugin crate (`torch/`) compiles these files too, as `svm_insert_torch`.
//! # #[cfg(svm_torch)] extern crate svm_insert_torch as svm_insert;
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
//!   [`Camera::project`](crate::camera::Camera::project) exactly (reverse-Z, see [`view`]).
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
pub mod occlusion;
pub mod runtime_dir;
pub mod shaders;
pub mod shadow;
pub mod view;

mod encode;
mod frame;
mod instance;
mod lighting;
mod renderer;

use thiserror::Error;

pub use context::{AdapterPreference, GpuContext};
pub use frame::Frame;
pub use instance::{instance_layout, DrawItem, Instance};
pub use lighting::{
    sun_angle, Lighting, DEFAULT_AMBIENT, DEFAULT_CONTACT_STRENGTH, DEFAULT_GROUND_ALBEDO,
    DEFAULT_SHADOW_OPACITY, DEFAULT_SUN_AZIMUTH, DEFAULT_SUN_ELEVATION, DEFAULT_SUN_INTENSITY,
};
pub use mesh::GpuProp;
pub use renderer::Renderer;
pub use runtime_dir::{ensure_runtime_dir, PrivateRuntimeDir, RuntimeDirError};
pub use view::PixelRect;

use crate::camera::CameraError;

/// Colour target format of the prop pass (linear, premultiplied).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Depth format of the prop pass.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Format of the ground shadow matte.
pub const MATTE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
/// Most props whose contact shadow is drawn (size of the footprint array in `common.wgsl`).
pub const MAX_CONTACT_SHADOWS: usize = 32;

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
