//! Composing a job's rendered frame with its photo ([`composite_job`]): the camera's look (the
//! photo's blur where the props stand, then its grain; [`crate::composite::look`]) and occlusion
//! of the props by nearer people ([`occlusion`]): which detected (or given) people can stand in
//! front of a rendered prop, their masks from the segmentation network, and the mattes the
//! composite applies ([`crate::composite::occlusion`]).
//!
//! A person is a candidate when their feet (the bottom centre of their box) stand nearer than a
//! prop whose image box meets their mask's rectangle, and the frame draws some of a prop there;
//! only then is the segmentation network (and with it libtorch) loaded, once per [`PropCache`],
//! and run, on the candidates alone. A prop's shadow alone does not call for it: props placed
//! beside people keep clear of every person's box (`scene`), so the main command with `--objects`
//! needs no network unless a prop is placed behind someone (`--at`); a candidate's mask then hides
//! the shadow behind them too.
//!
//! # Conventions
//! As in [`crate::composite::occlusion`]: ground distances in metres from the point under the
//! camera.

use std::sync::Arc;

use glam::{DVec2, DVec3};

use super::insert::{Prepared, PropCache};
use super::{Error, Result};
use crate::composite::composite_in_place;
use crate::composite::look::{self, Look};
use crate::composite::occlusion::{
    box_corners, ground_distance_at, Occluder, Occlusion, PropExtent,
};
use crate::detect::segment::{mask_rect, PersonMask, Segmenter};
use crate::objects::ObjectClass;
use crate::render::Frame;
use crate::timing;

impl PropCache {
    /// The person-segmentation network, loaded once (`threads`: libtorch threads, as for the
    /// detector).
    pub fn segmenter(&self, threads: usize) -> Result<Arc<Segmenter>> {
        let mut slot = self.segmenter.lock().map_err(|_| {
            Error::Internal("a worker thread panicked holding the segmenter".into())
        })?;
        if let Some(s) = slot.as_ref() {
            return Ok(Arc::clone(s));
        }
        let s = Arc::new(Segmenter::new(threads).map_err(Error::Detector)?);
        *slot = Some(Arc::clone(&s));
        Ok(s)
    }
}

/// Where each placed prop lies in the image and how far away it stands.
pub fn prop_extents(p: &Prepared) -> Result<Vec<PropExtent>> {
    let b = p
        .prop
        .bounds()
        .ok_or_else(|| Error::Prop("the prop has no geometry".into()))?;
    let corners = box_corners(b.min.as_dvec3(), b.max.as_dvec3());
    Ok(p.model_matrices()?
        .iter()
        .filter_map(|m| {
            let world: Vec<DVec3> = corners
                .iter()
                .map(|&c| m.as_dmat4().transform_point3(c))
                .collect();
            PropExtent::from_corners(&p.camera, &world)
        })
        .collect())
}

/// A shadow fainter than this (the far tail of a contact shadow) is not worth the segmentation
/// network: it darkens a person standing over it by under 4 %.
const VISIBLE_SHADOW: f32 = 0.04;

/// Whether the frame draws anything (prop or a visible shadow) inside the image rectangle
/// `[x0, y0, x1, y1)`.
fn draws_within(frame: &Frame, [x0, y0, x1, y1]: [u32; 4]) -> bool {
    let r = frame.rect;
    let (xa, xb) = (x0.max(r.x), x1.min(r.x + r.width));
    let (ya, yb) = (y0.max(r.y), y1.min(r.y + r.height));
    (ya..yb).any(|y| {
        (xa..xb).any(|x| {
            let i = ((y - r.y) * r.width + (x - r.x)) as usize;
            frame.prop[i][3] > 0.0 || frame.shadow[i] > VISIBLE_SHADOW
        })
    })
}

/// The people that can stand in front of a prop: nearer than a prop whose image box meets their
/// mask's rectangle (their boxes, ground distances and mask rectangles). The frame's own test
/// (it draws some of a prop there) comes after, in [`occlusion`].
fn candidates(p: &Prepared, props: &[PropExtent]) -> Vec<([f64; 4], f64, [u32; 4])> {
    let (w, h) = (p.photo.width(), p.photo.height());
    p.estimate
        .objects
        .iter()
        .filter(|o| o.class == ObjectClass::Person)
        .filter_map(|o| {
            let b = o.bbox;
            let feet = DVec2::new(0.5 * (b[0] + b[2]), b[3]);
            let d = ground_distance_at(&p.camera, feet);
            let m = mask_rect(&b, w, h);
            let behind = props.iter().any(|e| {
                let q = e.bbox_px;
                d < e.distance_m
                    && f64::from(m[0]) < q[2]
                    && f64::from(m[2]) > q[0]
                    && f64::from(m[1]) < q[3]
                    && f64::from(m[3]) > q[1]
            });
            behind.then_some((b, d, m))
        })
        .collect()
}

/// People's masks segmented before the frame exists ([`segment_ahead`]), for the boxes they were
/// made for.
#[derive(Debug)]
pub struct EarlyMasks {
    boxes: Vec<[f64; 4]>,
    masks: Vec<PersonMask>,
}

/// What the composite reads of the photo alone, made while the GPU renders the frame
/// ([`Inserter::render_and_segment`](super::insert::Inserter::render_and_segment)): the masks of
/// [`segment_ahead`] and the photo's edges and noise around the props ([`edges_ahead`]). The
/// composite made with it is the one made without.
#[derive(Debug, Default)]
pub struct Ahead {
    pub(super) masks: Option<EarlyMasks>,
    pub(super) edges: Option<look::PhotoEdges>,
}

impl Ahead {
    /// Whether people's masks were made (someone may stand in front of a prop).
    pub fn has_masks(&self) -> bool {
        self.masks.is_some()
    }
}

/// The photo's side of the look around the job's props ([`look::PhotoEdges`]), which needs no
/// frame: the main command measures it beside the render.
pub fn edges_ahead(p: &Prepared) -> Result<look::PhotoEdges> {
    let boxes: Vec<[f64; 4]> = prop_extents(p)?.iter().map(|e| e.bbox_px).collect();
    Ok(look::PhotoEdges::measure(&p.photo, &boxes))
}

/// The masks of every person that can stand in front of a prop, made before the frame is rendered
/// (the main command runs this beside the render: the segmentation is CPU work and the render
/// leaves a core idle for much of its time). `None` when there is no candidate (the network is
/// then not loaded). [`occlusion`] uses them when the frame keeps the same people, the
/// usual case, and segments its own otherwise, so the composite is the same either way.
pub fn segment_ahead(cache: &PropCache, p: &Prepared) -> Result<Option<EarlyMasks>> {
    let props = prop_extents(p)?;
    let boxes: Vec<[f64; 4]> = candidates(p, &props).iter().map(|c| c.0).collect();
    if boxes.is_empty() {
        return Ok(None);
    }
    let masks = segment(cache, p, &boxes)?;
    Ok(Some(EarlyMasks { boxes, masks }))
}

fn segment(cache: &PropCache, p: &Prepared, boxes: &[[f64; 4]]) -> Result<Vec<PersonMask>> {
    cache
        .segmenter(p.args.camera.input.threads)?
        .segment(&p.photo, boxes)
        .map_err(|source| Error::Detect {
            path: p.args.photo.clone(),
            source,
        })
}

/// The occlusion of `frame` by the nearer people of the photo, or `None` when no person can
/// stand in front of it (the network is then not run). The masks of [`segment_ahead`], if they
/// were made, are used when they are for the same people; else the network runs on this frame's
/// candidates.
pub fn occlusion(
    cache: &PropCache,
    p: &Prepared,
    frame: &Frame,
    early: Option<EarlyMasks>,
) -> Result<Option<Occlusion>> {
    let r = frame.rect;
    if r.is_empty() {
        return Ok(None);
    }
    let props = prop_extents(p)?;
    let candidates: Vec<([f64; 4], f64)> = candidates(p, &props)
        .into_iter()
        .filter(|&(_, _, m)| draws_within(frame, m))
        .map(|(b, d, _)| (b, d))
        .collect();
    if candidates.is_empty() {
        return Ok(None);
    }
    let boxes: Vec<[f64; 4]> = candidates.iter().map(|c| c.0).collect();
    let masks = match early {
        Some(e) if e.boxes == boxes => e.masks,
        _ => segment(cache, p, &boxes)?,
    };
    let occluders: Vec<Occluder> = masks
        .into_iter()
        .zip(&candidates)
        .map(|(m, &(_, d))| Occluder {
            x0: m.x0,
            y0: m.y0,
            width: m.width,
            height: m.height,
            alpha: m.alpha,
            distance_m: d,
        })
        .collect();
    let occ = Occlusion::build(&p.camera, frame, &occluders, &props);
    Ok((!occ.is_empty()).then_some(occ))
}

/// Seed of the grain added to the props (the same inputs give the same output).
const GRAIN_SEED: u64 = 17;

/// A job's composite and what went into it.
#[derive(Debug, Clone)]
pub struct Composited {
    /// The photo with the props.
    pub image: image::RgbImage,
    /// The frame as composited (blurred to the photo's sharpness).
    pub frame: Frame,
    /// What stood in front of the props, if anything.
    pub occlusion: Option<Occlusion>,
    /// The photo's look as measured around the props.
    pub look: Look,
}

/// The composite of a job: the frame blurred to the photo's sharpness around the props, occluded
/// by nearer people, over the photo (the shadow tinted as the job's light says), with the photo's
/// grain on the props.
pub fn composite_job(cache: &PropCache, p: &Prepared, frame: &Frame) -> Result<Composited> {
    composite_job_with(cache, p, frame, Ahead::default())
}

/// [`composite_job`] with what was made of the photo beside the render ([`Ahead`]).
pub fn composite_job_with(
    cache: &PropCache,
    p: &Prepared,
    frame: &Frame,
    ahead: Ahead,
) -> Result<Composited> {
    let (look, frame, occlusion) = measure_and_occlude(cache, p, frame, ahead)?;
    let weights = p.light.shadow_weights;
    composited_onto(p.photo.clone(), weights, look, frame, occlusion)
}

/// [`composite_job_with`] composited into the job's own photo, which it takes (`p.photo` is left
/// empty): for the caller that is done with the photo once it is composited ([`super::insert`]'s
/// finish), one copy of it less (36 MB at 12 MP). The same image as [`composite_job_with`].
pub fn composite_job_into(
    cache: &PropCache,
    p: &mut Prepared,
    frame: &Frame,
    ahead: Ahead,
) -> Result<Composited> {
    let (look, frame, occlusion) = measure_and_occlude(cache, p, frame, ahead)?;
    let weights = p.light.shadow_weights;
    composited_onto(
        std::mem::take(&mut p.photo),
        weights,
        look,
        frame,
        occlusion,
    )
}

/// What the composite reads of the photo before it changes any pixel: its look around the props
/// (and the frame blurred to it) and what stands in front of them.
fn measure_and_occlude(
    cache: &PropCache,
    p: &Prepared,
    frame: &Frame,
    ahead: Ahead,
) -> Result<(Look, Frame, Option<Occlusion>)> {
    let edges = match ahead.edges {
        Some(e) => e,
        None => timing::time("look-photo", || edges_ahead(p))?,
    };
    let look = timing::time("look-measure", || edges.look(frame));
    let frame = timing::time("look-blur", || look::blur_frame(frame, look.blur_sigma_px));
    let occlusion = timing::time("occlusion", || occlusion(cache, p, &frame, ahead.masks))?;
    Ok((look, frame, occlusion))
}

/// The frame over `image` (the job's photo or a copy of it), the shadow tinted by
/// `shadow_weights` (the job's light), and the photo's grain where the props show.
fn composited_onto(
    mut image: image::RgbImage,
    shadow_weights: [f32; 3],
    look: Look,
    frame: Frame,
    occlusion: Option<Occlusion>,
) -> Result<Composited> {
    timing::time("blend", || {
        composite_in_place(&mut image, &frame, shadow_weights, occlusion.as_ref())
    })?;
    timing::time("grain", || {
        look::add_grain(
            &mut image,
            &frame,
            occlusion.as_ref(),
            look.noise_sigma,
            GRAIN_SEED,
        )
    });
    Ok(Composited {
        image,
        frame,
        occlusion,
        look,
    })
}
