//! One frame's work ([`Renderer::render`] without the device-loss check and the frame count): the
//! rectangle that covers the props and their shadows, the frame's uniforms ([`GlobalsRaw`]), the
//! shadow, forward and ground passes encoded into one command buffer, the copies to the read-back
//! buffers, and the read-back into a [`Frame`]. The forward pass (multisampled) covers only the
//! props' own rectangle inside the frame's (the shadows reach further); the ground pass the whole
//! rectangle. The render targets ([`Targets`]) are kept between frames and replaced, in steps of
//! [`TARGET_STEP_PX`], only when a frame needs more or much less
//! ([`SHRINK_ABOVE_AREA_RATIO`]): each pass draws into the top-left corner of its targets
//! (viewport and scissor of the frame's size).
//!
//! # Conventions
//! As in [`super`]. Read-back rows are padded to [`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`]; the
//! colour target is Rgba16Float (8 bytes per pixel), the matte R8Unorm.

use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use wgpu::util::DeviceExt;

use super::frame::{matte_scale, upsample_matte, Frame, MatteReadback};
use super::ground::{GroundVariant, MatteTarget};
use super::instance::{footprint, instance_raw, DrawItem, FootprintRaw};
use super::lighting::check_lighting;
use super::renderer::pop_scopes;
use super::{
    forward, sun_angle, view, Instance, Lighting, PixelRect, RenderError, Renderer, COLOR_FORMAT,
    DEPTH_FORMAT, MATTE_FORMAT, MAX_CONTACT_SHADOWS,
};
use crate::camera::{Camera, CameraError};
use crate::lighting::environment::{BAND_IRRADIANCE, SH_COEFFS};

/// Row pitch alignment of texture → buffer copies (WebGPU `COPY_BYTES_PER_ROW_ALIGNMENT`).
const ROW_ALIGN: u32 = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
/// Largest penumbra radius and blocker-search radius, in shadow-map texels: the WGSL constant
/// `MAX_PENUMBRA_TEXELS` in `shaders/common.wgsl`.
const MAX_PENUMBRA_TEXELS: f64 = 256.0;
/// Receiver depth bias (metres along the sun direction) against shadow acne.
const RECEIVER_BIAS_M: f64 = 0.01;
/// Render targets are allocated in multiples of this many pixels per side, so that a batch's
/// frames of slightly different sizes reuse them instead of allocating (and the driver zeroing)
/// new ones for every photo; a larger target only costs its clear.
const TARGET_STEP_PX: u32 = 64;
/// Kept targets larger than this times a frame's own area (in [`TARGET_STEP_PX`] steps) are
/// replaced by the frame's own: lavapipe clears and resolves the whole attachment whatever the
/// viewport, and a batch's largest frame made the targets ~2× the area of a typical one
/// (`bench_batch`'s 50 photos: 1856 × 448 kept against ~1300 × 300 used). 1.5 measured ~10 ms
/// less rasteriser CPU per 1080p photo than never shrinking, and no more than replacing them
/// on every size change (docs/speed.md, "Batch, sixth pass").
const SHRINK_ABOVE_AREA_RATIO: f64 = 1.5;

/// Mirror of `Globals` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(super) struct GlobalsRaw {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    cam_to_world: [[f32; 4]; 4],
    intrinsics: [f32; 4],
    rect: [f32; 4],
    prop_rect: [f32; 4],
    sun_dir: [f32; 4],
    ambient: [f32; 4],
    shadow: [f32; 4],
    counts: [f32; 4],
    ground: [f32; 4],
    exposure: [f32; 4],
    sh: [[f32; 4]; SH_COEFFS],
    footprints: [FootprintRaw; MAX_CONTACT_SHADOWS],
    shaded: [[f32; 4]; MAX_CONTACT_SHADOWS],
}

/// Render targets and read-back buffers, kept between frames (each part grows on its own).
#[derive(Default)]
pub(super) struct Targets {
    prop: Option<PropTargets>,
    matte: Option<MatteTargets>,
}

/// The forward pass's targets and read-back buffer, `width × height` allocated.
struct PropTargets {
    width: u32,
    height: u32,
    msaa_color: Option<wgpu::TextureView>,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    buf: wgpu::Buffer,
}

/// The ground matte and its read-back buffer, `width × height` texels allocated.
struct MatteTargets {
    width: u32,
    height: u32,
    matte: wgpu::Texture,
    matte_view: wgpu::TextureView,
    buf: wgpu::Buffer,
}

/// Whether targets of `have` (width, height) hold `need`.
fn holds(have: Option<(u32, u32)>, need: (u32, u32)) -> bool {
    have.is_some_and(|(w, h)| w >= need.0 && h >= need.1)
}

/// Pixel area of a (width, height).
fn area((w, h): (u32, u32)) -> f64 {
    f64::from(w) * f64::from(h)
}

/// Whether targets of `have` serve a frame of `need`: they hold it and are not more than
/// [`SHRINK_ABOVE_AREA_RATIO`] times the area [`grown`] would allocate for it alone.
fn fits(have: Option<(u32, u32)>, need: (u32, u32)) -> bool {
    holds(have, need)
        && have.is_some_and(|h| area(h) <= SHRINK_ABOVE_AREA_RATIO * area(grown(None, need)))
}

/// The size to allocate for `need`, in steps of [`TARGET_STEP_PX`]: at least what is there
/// (`have`) when that is not too large for it (a frame needing more in one direction keeps
/// the other), else `need`'s own.
fn grown(have: Option<(u32, u32)>, need: (u32, u32)) -> (u32, u32) {
    let own = (
        align_up(need.0, TARGET_STEP_PX),
        align_up(need.1, TARGET_STEP_PX),
    );
    let (w, h) = have.unwrap_or((0, 0));
    let kept = (own.0.max(w), own.1.max(h));
    if area(kept) <= SHRINK_ABOVE_AREA_RATIO * area(own) {
        kept
    } else {
        own
    }
}

/// The rectangles the ground pass shades, one per instance (the image of its box, its
/// footprint's contact-shadow reach and — with a sun share on the ground — its shadow's landing
/// grown by the widest penumbra, the points the frame's rectangle covers for all of them), as
/// full-image `[x0, y0, x1, y1]` grown
/// by one matte texel (`scale` pixels: a texel's centre may lie outside a rectangle its area
/// reaches), and how many there are: 0 (shade the whole frame's rectangle) above
/// [`MAX_CONTACT_SHADOWS`] instances.
fn shaded_rects(
    camera: &Camera,
    covers: &[Vec<DVec3>],
    scale: u32,
) -> ([[f32; 4]; MAX_CONTACT_SHADOWS], f32) {
    let mut out = [[0.0f32; 4]; MAX_CONTACT_SHADOWS];
    if covers.len() > MAX_CONTACT_SHADOWS {
        return (out, 0.0);
    }
    let (w, h) = (camera.width as u32, camera.height as u32);
    let s = scale as f32;
    for (o, pts) in out.iter_mut().zip(covers) {
        let r = view::covering_rect(camera, pts, w, h);
        // An instance wholly out of view: a rectangle no pixel centre is in.
        *o = if r.is_empty() {
            [-1.0, -1.0, -1.0, -1.0]
        } else {
            [
                r.x as f32 - s,
                r.y as f32 - s,
                (r.x + r.width) as f32 + s,
                (r.y + r.height) as f32 + s,
            ]
        };
    }
    (out, covers.len() as f32)
}

/// The props' own rectangle (the image of their bounding boxes) inside the frame's `rect`; a
/// 1 × 1 corner of `rect` when no prop is in view (only their shadows).
fn prop_rect_within(props: PixelRect, rect: &PixelRect) -> PixelRect {
    let x0 = props.x.max(rect.x);
    let y0 = props.y.max(rect.y);
    let x1 = (props.x + props.width).min(rect.x + rect.width);
    let y1 = (props.y + props.height).min(rect.y + rect.height);
    if props.is_empty() || x1 <= x0 || y1 <= y0 {
        return PixelRect {
            x: rect.x,
            y: rect.y,
            width: 1,
            height: 1,
        };
    }
    PixelRect {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    }
}

impl Renderer {
    /// [`Renderer::render`] without the device-loss check and the frame count.
    pub(super) fn render_frame(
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
        let mut prop_corners = Vec::with_capacity(instances.len() * 8);
        // The same points of each instance alone: the ground pass shades only its own
        // rectangles inside the frame's (props far apart leave most of it unshadowed).
        let mut covers: Vec<Vec<DVec3>> = Vec::with_capacity(instances.len());
        // The ground pass binds one occlusion map: the first prop's; instances of other props
        // fall back to their footprint's contact shadow.
        let mapped = instances[0].prop;
        for (k, inst) in instances.iter().enumerate() {
            raws.push(instance_raw(&inst.model)?);
            let corners =
                view::transformed_corners(&inst.model, inst.prop.bounds_min, inst.prop.bounds_max);
            for c in corners {
                lo = lo.min(c);
                hi = hi.max(c);
                cover.push(c);
                prop_corners.push(c);
            }
            let fp = footprint(&inst.model, inst.prop, std::ptr::eq(inst.prop, mapped));
            if k < MAX_CONTACT_SHADOWS {
                footprints[k] = fp.raw;
            }
            cover.extend_from_slice(&fp.corners);
            let mut own = corners.to_vec();
            own.extend_from_slice(&fp.corners);
            covers.push(own);
        }
        lo.y = lo.y.min(0.0);
        // Where each caster corner's shadow lands on the ground (along −to_sun).
        let landing: Vec<DVec3> = instances
            .iter()
            .flat_map(|inst| {
                view::transformed_corners(&inst.model, inst.prop.bounds_min, inst.prop.bounds_max)
            })
            .map(|c| c - to_sun * (c.y.max(0.0) / to_sun.y))
            .collect();
        let fit = view::fit_light_reaching(lo, hi, to_sun, self.shadow.size, &landing);
        // PCSS: the penumbra radius in texels is the receiver's depth behind its blocker (light
        // depth units) times this.
        let half_angle_tan = (0.5 * sun_angle(lighting.softness)).tan();
        let penumbra_per_depth = fit.depth_range_m * half_angle_tan / fit.texel_m;
        // Ground shadow of each caster corner (along −to_sun), grown by the widest penumbra.
        let grow = penumbra_per_depth.min(MAX_PENUMBRA_TEXELS) * fit.texel_m + fit.texel_m * 2.0;
        // Eight corners per instance, in the instances' order. Without a sun share on the
        // ground (no sun) the ground pass casts no sun shadow: only the props and their contact
        // shadows grow the frame.
        let sun_on_ground = lighting.shadow_opacity > 0.0;
        for (i, g) in landing.iter().enumerate().filter(|_| sun_on_ground) {
            for (dx, dz) in [(-grow, -grow), (-grow, grow), (grow, -grow), (grow, grow)] {
                let p = DVec3::new(g.x + dx, 0.0, g.z + dz);
                cover.push(p);
                if let Some(own) = covers.get_mut(i / 8) {
                    own.push(p);
                }
            }
        }
        let rect = view::covering_rect(camera, &cover, width, height);
        if rect.is_empty() {
            return Ok(Frame::empty(width, height));
        }
        let prop_rect = prop_rect_within(
            view::covering_rect(camera, &prop_corners, width, height),
            &rect,
        );
        let (shaded, shaded_count) = shaded_rects(camera, &covers, matte_scale(width, height));

        let g = lighting.ground_radiance();
        let ground = [g[0], g[1], g[2], 0.0];
        // The shader evaluates E/π: the radiance coefficients convolved with the Lambert lobe.
        let coefficients = lighting.ambient_coefficients();
        let sh: [[f32; 4]; SH_COEFFS] = std::array::from_fn(|k| {
            let c = coefficients[k].map(|v| v * BAND_IRRADIANCE[k]);
            [c[0], c[1], c[2], 0.0]
        });
        let e = lighting.exposure;
        let globals = GlobalsRaw {
            view_proj: view::view_projection(camera, &prop_rect).to_cols_array_2d(),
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
            prop_rect: [
                (prop_rect.x - rect.x) as f32,
                (prop_rect.y - rect.y) as f32,
                prop_rect.width as f32,
                prop_rect.height as f32,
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
                penumbra_per_depth as f32,
                lighting.shadow_opacity,
            ],
            counts: [
                instances.len().min(MAX_CONTACT_SHADOWS) as f32,
                lighting.contact_strength,
                occluder_keep(
                    lighting,
                    &ground,
                    mapped.occlusion.as_ref().map_or(0.0, |o| o.albedo),
                ),
                shaded_count,
            ],
            ground,
            exposure: [e[0], e[1], e[2], 0.0],
            sh,
            footprints,
            shaded,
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
        let (pw, ph) = (prop_rect.width, prop_rect.height);
        let (mw, mh) = (rect.width.div_ceil(scale), rect.height.div_ceil(scale));
        let t = guard.get_or_insert_with(Targets::default);
        let have = t.prop.as_ref().map(|p| (p.width, p.height));
        if !fits(have, (pw, ph)) {
            let (w, h) = grown(have, (pw, ph));
            t.prop = Some(self.create_prop_targets(w, h));
        }
        let have = t.matte.as_ref().map(|m| (m.width, m.height));
        if !fits(have, (mw, mh)) {
            let (w, h) = grown(have, (mw, mh));
            t.matte = Some(self.create_matte_targets(w, h));
        }
        let (Some(pt), Some(mt)) = (t.prop.as_ref(), t.matte.as_ref()) else {
            return Err(RenderError::Readback("render targets missing".into()));
        };
        let color_pitch = align_up(pw * 8, ROW_ALIGN);
        let matte_pitch = align_up(mw, ROW_ALIGN);

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        // The shadow map is read only where the sun lights something (the ground's sun share,
        // the props' sun): without a sun it is neither drawn nor cleared.
        if sun_on_ground || lighting.sun_intensity > 0.0 {
            self.shadow
                .encode(&mut encoder, &self.shadow_globals_bg, &instance_buf, &items);
        }
        self.forward.encode(
            &mut encoder,
            &self.forward.pipelines(device, lighting.sun_intensity > 0.0),
            &forward::ForwardTargets {
                msaa_color: pt.msaa_color.as_ref(),
                resolve: &pt.resolve_view,
                depth: &pt.depth_view,
                size: (pw, ph),
            },
            &self.globals_bg,
            &instance_buf,
            &items,
        );
        let occlusion = mapped
            .occlusion
            .as_ref()
            .map_or(&self.ground.no_occlusion, |o| &o.bind_group);
        let variant = GroundVariant {
            sun: sun_on_ground,
            plain_footprints: footprints[..instances.len().min(MAX_CONTACT_SHADOWS)]
                .iter()
                .any(FootprintRaw::is_plain),
        };
        self.ground.encode(
            &mut encoder,
            self.ground.pipeline(device, variant),
            &MatteTarget {
                matte: &mt.matte_view,
                size: (mw, mh),
                shaded: shaded_count as u32,
            },
            &self.globals_bg,
            occlusion,
        );
        for (tex, buf, pitch, w, h) in [
            (&pt.resolve, &pt.buf, color_pitch, pw, ph),
            (&mt.matte, &mt.buf, matte_pitch, mw, mh),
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
        let t_gpu = std::time::Instant::now();
        queue.submit([encoder.finish()]);
        if let Err(e) = pop_scopes(validation_scope, oom_scope) {
            // The targets may be the failed allocation: rebuild them next time.
            *guard = None;
            return Err(e);
        }

        // Read in place, mapped (a 12 MP frame's read-backs are megabytes that a copy would
        // fault in again).
        let color_len = u64::from(color_pitch) * u64::from(ph);
        let matte_len = u64::from(matte_pitch) * u64::from(mh);
        self.map_for_reading(&pt.buf, color_len)?;
        if let Err(e) = self.map_for_reading(&mt.buf, matte_len) {
            pt.buf.unmap();
            return Err(e);
        }
        if let Some(e) = self.ctx.take_uncaptured() {
            pt.buf.unmap();
            mt.buf.unmap();
            *guard = None;
            return Err(RenderError::Gpu(e));
        }
        crate::timing::record("render-gpu", t_gpu.elapsed().as_secs_f64() * 1e3);
        let frame = self.frame_from_mapped(
            (width, height),
            rect,
            prop_rect,
            Mapped {
                buf: &pt.buf,
                len: color_len,
                pitch: color_pitch,
            },
            (
                Mapped {
                    buf: &mt.buf,
                    len: matte_len,
                    pitch: matte_pitch,
                },
                scale,
                (mw, mh),
            ),
        );
        pt.buf.unmap();
        mt.buf.unmap();
        frame
    }

    /// The frame (`width × height`, drawn over `rect`) from the mapped read-backs of the props'
    /// colour over `prop_rect` and of the shadow matte (its scale and size in texels).
    fn frame_from_mapped(
        &self,
        (width, height): (u32, u32),
        rect: PixelRect,
        prop_rect: PixelRect,
        color: Mapped<'_>,
        (matte, scale, (mw, mh)): (Mapped<'_>, u32, (u32, u32)),
    ) -> Result<Frame, RenderError> {
        let (color_view, color_pitch) = (color.view()?, color.pitch as usize);
        let (pw, ph) = (prop_rect.width, prop_rect.height);
        let (w, h) = (rect.width as usize, rect.height as usize);
        // Transparent outside the props' rectangle, as the forward pass clears its target.
        let mut prop = vec![[0.0f32; 4]; w * h];
        let (ox, oy) = (
            (prop_rect.x - rect.x) as usize,
            (prop_rect.y - rect.y) as usize,
        );
        let pw = pw as usize;
        for y in 0..ph as usize {
            let row = &color_view[y * color_pitch..][..pw * 8];
            let out = &mut prop[(oy + y) * w + ox..][..pw];
            for (o, px) in out.iter_mut().zip(row.chunks_exact(8)) {
                let c = |i: usize| {
                    self.half_lut[u16::from_le_bytes([px[2 * i], px[2 * i + 1]]) as usize]
                };
                *o = [c(0), c(1), c(2), c(3)];
            }
        }
        drop(color_view);
        let matte_view = matte.view()?;
        let shadow = upsample_matte(
            &MatteReadback {
                bytes: &matte_view,
                pitch: matte.pitch as usize,
                scale,
                width: mw as usize,
                height: mh as usize,
            },
            w,
            h,
        );
        Ok(Frame {
            width,
            height,
            rect,
            prop,
            shadow,
        })
    }

    /// Map the first `len` bytes of a read-back buffer for reading ([`Mapped`]) and wait for
    /// the GPU.
    fn map_for_reading(&self, buf: &wgpu::Buffer, len: u64) -> Result<(), RenderError> {
        let (tx, rx) = std::sync::mpsc::channel();
        buf.slice(..len).map_async(wgpu::MapMode::Read, move |r| {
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
            .map_err(|e| RenderError::Readback(e.to_string()))
    }

    /// The forward pass's targets and read-back buffer for `width × height` pixels.
    fn create_prop_targets(&self, width: u32, height: u32) -> PropTargets {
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
        PropTargets {
            width,
            height,
            msaa_color,
            resolve_view: resolve.create_view(&wgpu::TextureViewDescriptor::default()),
            resolve,
            depth_view: depth.create_view(&wgpu::TextureViewDescriptor::default()),
            buf: self.readback_buffer("colour read-back", align_up(width * 8, ROW_ALIGN), height),
        }
    }

    /// The ground matte and its read-back buffer for `width × height` texels.
    fn create_matte_targets(&self, width: u32, height: u32) -> MatteTargets {
        let matte = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow matte"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: MATTE_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        MatteTargets {
            width,
            height,
            matte_view: matte.create_view(&wgpu::TextureViewDescriptor::default()),
            matte,
            buf: self.readback_buffer("matte read-back", align_up(width, ROW_ALIGN), height),
        }
    }

    fn readback_buffer(&self, label: &str, pitch: u32, rows: u32) -> wgpu::Buffer {
        self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: u64::from(pitch) * u64::from(rows),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        })
    }
}

/// The first `len` bytes of a read-back buffer mapped for reading, rows `pitch` bytes apart.
struct Mapped<'a> {
    buf: &'a wgpu::Buffer,
    len: u64,
    pitch: u32,
}

impl Mapped<'_> {
    /// The mapped bytes, read where they are (a copy would fault megabytes in again).
    fn view(&self) -> Result<wgpu::BufferView, RenderError> {
        self.buf
            .slice(..self.len)
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))
    }
}

/// The share of the hidden sky's light that the ground really loses: the surfaces that hide the
/// sky send back what they reflect, and they face every way — on average half toward the sky and
/// half toward the sunlit ground — so `1 − albedo · (sky + ground) / (2 · sky)` in luminance.
fn occluder_keep(l: &Lighting, ground: &[f32; 4], albedo: f32) -> f32 {
    let lum = crate::lighting::sky::luminance;
    let sky = lum(l.ambient);
    if sky <= 1e-6 {
        return 1.0;
    }
    let g = lum([ground[0], ground[1], ground[2]]);
    (1.0 - albedo * (sky + g) / (2.0 * sky)).clamp(0.0, 1.0)
}

/// `v` rounded up to a multiple of `a`.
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::shaders;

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

    #[test]
    fn targets_grow_in_steps_and_shrink_only_when_much_larger() {
        assert!(!holds(None, (1, 1)) && !fits(None, (1, 1)));
        assert_eq!(grown(None, (100, 30)), (128, 64));
        assert!(holds(Some((128, 64)), (100, 30)) && holds(Some((128, 64)), (128, 64)));
        assert!(fits(Some((128, 64)), (100, 30)));
        assert!(!holds(Some((128, 64)), (129, 10)) && !fits(Some((128, 64)), (129, 10)));
        // Wider but lower: the height kept (the frame's own steps are 192 × 64 too).
        assert_eq!(grown(Some((128, 64)), (130, 10)), (192, 64));
        // Wider, and the kept height would make them over 1.5× the frame's own: its own.
        assert_eq!(grown(Some((128, 192)), (130, 10)), (192, 64));
        // Much larger than a frame needs: replaced by its own size; up to 1.5× kept.
        assert!(!fits(Some((1856, 448)), (1300, 300)));
        assert_eq!(grown(Some((1856, 448)), (1300, 300)), (1344, 320));
        assert!(fits(Some((1344, 384)), (1300, 300)));
    }

    #[test]
    fn props_rectangle_is_clipped_to_the_frames() {
        let rect = PixelRect {
            x: 10,
            y: 20,
            width: 100,
            height: 50,
        };
        let inside = PixelRect {
            x: 30,
            y: 25,
            width: 20,
            height: 10,
        };
        assert_eq!(prop_rect_within(inside, &rect), inside);
        let over = PixelRect {
            x: 0,
            y: 60,
            width: 40,
            height: 40,
        };
        let clipped = PixelRect {
            x: 10,
            y: 60,
            width: 30,
            height: 10,
        };
        assert_eq!(prop_rect_within(over, &rect), clipped);
        // No prop in view (only shadows): one pixel at the frame's corner.
        let corner = PixelRect {
            x: 10,
            y: 20,
            width: 1,
            height: 1,
        };
        assert_eq!(prop_rect_within(PixelRect::default(), &rect), corner);
    }

    #[test]
    fn each_instance_is_shaded_over_the_image_of_its_own_points() {
        let cam = Camera::new(640.0, 480.0, 500.0, 0.2, 0.0, 1.6).unwrap();
        let near = vec![DVec3::new(-1.0, 0.0, -4.0), DVec3::new(-0.5, 0.8, -4.5)];
        let far = vec![DVec3::new(1.0, 0.0, -8.0), DVec3::new(1.4, 0.5, -8.2)];
        let behind = vec![DVec3::new(0.0, 0.0, 5.0)];
        let (rects, n) = shaded_rects(&cam, &[near.clone(), far.clone(), behind], 2);
        assert_eq!(n, 3.0);
        for (r, pts) in rects.iter().zip([&near, &far]) {
            for p in pts {
                let q = cam.project(*p).unwrap();
                let (x, y) = (q.x as f32, q.y as f32);
                assert!(
                    x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3],
                    "{q:?} {r:?}"
                );
            }
        }
        // The two rectangles are apart: the ground between them is not shaded.
        assert!(rects[0][2] < rects[1][0]);
        // Out of view: no pixel centre is in it.
        assert!(rects[2][2] < 0.0 && rects[2][3] < 0.0);
        // More instances than the shader holds: the whole frame's rectangle is shaded.
        let many = vec![near; MAX_CONTACT_SHADOWS + 1];
        assert_eq!(shaded_rects(&cam, &many, 1).1, 0.0);
    }
}
