//! Adapter and device creation (headless: no window, no surface).
//!
//! # Conventions
//! One [`GpuContext`] per [`super::Renderer`], created once. The device is requested with the
//! adapter's own limits so that large photos (4000 × 3000 and more) fit in one texture.

use std::sync::{Arc, Mutex};

use super::RenderError;

/// The wgpu device and queue plus what we learnt about the adapter.
#[derive(Debug)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Adapter name, driver and backend, for logs and the benchmark table.
    pub adapter_info: wgpu::AdapterInfo,
    /// Largest 2-D texture side the device accepts.
    pub max_texture_dimension: u32,
    /// Whether 4x MSAA works for the colour and depth formats the renderer uses.
    pub msaa4_supported: bool,
    /// Why the device was lost (driver reset, GPU removed, destroyed), once wgpu reports it.
    lost: Arc<Mutex<Option<String>>>,
    /// The first GPU error that no error scope caught (wgpu's default would panic).
    uncaptured: Arc<Mutex<Option<String>>>,
}

/// How to pick the adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdapterPreference {
    /// A discrete/integrated GPU when there is one, else a software rasteriser (lavapipe).
    #[default]
    HighPerformance,
    /// Ask for the software fallback adapter (lavapipe on Linux).
    Software,
}

impl GpuContext {
    /// Create an instance, pick an adapter and open a device. Blocks (uses `pollster`).
    pub fn new(preference: AdapterPreference) -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::PRIMARY;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: preference == AdapterPreference::Software,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let limits = adapter.limits();
        let msaa4_supported = [super::COLOR_FORMAT, super::DEPTH_FORMAT].iter().all(|f| {
            adapter
                .get_texture_format_features(*f)
                .flags
                .sample_count_supported(4)
        });
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("svm-insert device"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let lost = Arc::new(Mutex::new(None));
        let slot = Arc::clone(&lost);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut s) = slot.lock() {
                s.get_or_insert(format!("{reason:?}: {message}"));
            }
        });
        let uncaptured = Arc::new(Mutex::new(None));
        let slot = Arc::clone(&uncaptured);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut s) = slot.lock() {
                s.get_or_insert(e.to_string());
            }
        }));
        Ok(Self {
            device,
            queue,
            adapter_info,
            max_texture_dimension: limits.max_texture_dimension_2d,
            msaa4_supported,
            lost,
            uncaptured,
        })
    }

    /// Why the device was lost, once it is (it then stays lost: open a new context).
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|s| s.clone())
    }

    /// Marks the device lost with `why` (kept if wgpu reports a reason later) and destroys it.
    pub fn lose(&self, why: &str) {
        if let Ok(mut s) = self.lost.lock() {
            s.get_or_insert_with(|| why.to_string());
        }
        self.device.destroy();
    }

    /// The first GPU error no error scope caught since the last call, if any.
    pub fn take_uncaptured(&self) -> Option<String> {
        self.uncaptured.lock().ok().and_then(|mut s| s.take())
    }

    /// One line describing the adapter: `name (backend, device type, driver)`.
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!(
            "{} ({:?}, {:?}, {} {})",
            i.name, i.backend, i.device_type, i.driver, i.driver_info
        )
    }
}
