//! The detector across the libtorch plugin's ABI ([`crate::torch`]): `svm-insert`'s [`Detector`]
//! is a handle to one loaded in the plugin, with the same methods; the plugin's side is
//! [`serve`].
//!
//! Operations (JSON requests; the image's RGB8 pixels beside them):
//!
//! | op | request | reply |
//! |---|---|---|
//! | `detect.new` | [`DetectorOptions`] | [`Handle`] |
//! | `detect.drop` | [`Handle`] | `null` |
//! | `detect.boxes` | [`ImageRequest`] + pixels | `[RawBox]` without keypoints |
//! | `detect.raw` | [`ImageRequest`] + pixels | `[RawBox]` with skeletons, before the usability verdict |
//! | `detect.poses` | [`ImageRequest`] + pixels | `[Pose]` of the whole image |
//!
//! # Conventions
//! As in [`super`]. The usability verdict ([`super::usability::judge`]) is made on this side:
//! it needs no model.

use serde::{Deserialize, Serialize};

#[cfg(not(svm_torch))]
use super::{check_image, movenet, usability, Detection, DetectorOptions, RawBox, Result};

/// A model loaded in the plugin.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Handle {
    pub handle: u64,
}

/// An image for a detector: its size (the pixels go beside the request, RGB8, row-major).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ImageRequest {
    pub handle: u64,
    pub width: u32,
    pub height: u32,
}

/// The detector (a handle to the models loaded in the libtorch plugin, which loads on the first
/// detector).
#[cfg(not(svm_torch))]
#[derive(Debug)]
pub struct Detector {
    handle: u64,
    opts: DetectorOptions,
}

#[cfg(not(svm_torch))]
impl Detector {
    /// Loads the models (NanoDet or the custom model, and MoveNet unless `pose` is `Off`).
    pub fn new(opts: &DetectorOptions) -> Result<Self> {
        let h: Handle = crate::torch::call_json("detect.new", opts, &[], None)?;
        Ok(Self {
            handle: h.handle,
            opts: opts.clone(),
        })
    }

    /// The options this detector was made with.
    pub fn options(&self) -> &DetectorOptions {
        &self.opts
    }

    fn on_image<T: serde::de::DeserializeOwned>(
        &self,
        op: &str,
        img: &image::RgbImage,
    ) -> Result<T> {
        check_image(img)?;
        let req = ImageRequest {
            handle: self.handle,
            width: img.width(),
            height: img.height(),
        };
        Ok(crate::torch::call_json(op, &req, img.as_raw(), None)?)
    }

    /// Person and car boxes (NMS'd) without keypoints or usability analysis.
    pub fn detect_boxes(&self, img: &image::RgbImage) -> Result<Vec<RawBox>> {
        self.on_image("detect.boxes", img)
    }

    /// Raw MoveNet skeletons on the whole image (letterboxed), in image pixels.
    pub fn poses_whole_image(&self, img: &image::RgbImage) -> Result<Vec<movenet::Pose>> {
        self.on_image("detect.poses", img)
    }

    /// The boxes of [`Detector::detect`] with their skeletons, before the usability verdict.
    pub fn detect_raw(&self, img: &image::RgbImage) -> Result<Vec<RawBox>> {
        self.on_image("detect.raw", img)
    }

    /// Detects people and cars, attaches skeletons to people and judges each object's usability.
    pub fn detect(&self, img: &image::RgbImage) -> Result<Vec<Detection>> {
        let (w, h) = img.dimensions();
        Ok(usability::judge(
            &self.detect_raw(img)?,
            w,
            h,
            &self.opts.usability,
        ))
    }
}

#[cfg(not(svm_torch))]
impl Drop for Detector {
    fn drop(&mut self) {
        // The models stay loaded in the plugin if this fails; nothing else can be done here.
        let _ = crate::torch::call_json::<_, serde_json::Value>(
            "detect.drop",
            &Handle {
                handle: self.handle,
            },
            &[],
            None,
        );
    }
}

/// The plugin's side: runs a `detect.*` operation (`None` for other operations).
#[cfg(svm_torch)]
pub fn serve(op: &str, request: &[u8], pixels: &[u8]) -> Option<Result<Vec<u8>, String>> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};

    use super::Detector;

    static DETECTORS: OnceLock<Mutex<HashMap<u64, Arc<Detector>>>> = OnceLock::new();
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let table = DETECTORS.get_or_init(Default::default);
    let parse = |what: &str| format!("{op}: bad request: {what}");
    let reply = |v: serde_json::Result<Vec<u8>>| v.map_err(|e| format!("{op}: {e}"));
    let image = |req: &ImageRequest| -> Result<image::RgbImage, String> {
        image::RgbImage::from_raw(req.width, req.height, pixels.to_vec())
            .ok_or_else(|| parse("the pixels do not fill width × height × 3"))
    };
    let find = |h: u64| -> Result<Arc<Detector>, String> {
        table
            .lock()
            .map_err(|_| format!("{op}: a detector call panicked"))?
            .get(&h)
            .cloned()
            .ok_or_else(|| format!("{op}: no detector {h}"))
    };
    let run = || -> Result<Vec<u8>, String> {
        match op {
            "detect.new" => {
                let opts: super::DetectorOptions =
                    serde_json::from_slice(request).map_err(|e| parse(&e.to_string()))?;
                let d = Detector::new(&opts).map_err(|e| e.to_string())?;
                let handle = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                table
                    .lock()
                    .map_err(|_| format!("{op}: a detector call panicked"))?
                    .insert(handle, Arc::new(d));
                reply(serde_json::to_vec(&Handle { handle }))
            }
            "detect.drop" => {
                let h: Handle =
                    serde_json::from_slice(request).map_err(|e| parse(&e.to_string()))?;
                table
                    .lock()
                    .map_err(|_| format!("{op}: a detector call panicked"))?
                    .remove(&h.handle);
                Ok(b"null".to_vec())
            }
            _ => {
                let req: ImageRequest =
                    serde_json::from_slice(request).map_err(|e| parse(&e.to_string()))?;
                let d = find(req.handle)?;
                let img = image(&req)?;
                let e = |e: super::DetectError| e.to_string();
                match op {
                    "detect.boxes" => reply(serde_json::to_vec(&d.detect_boxes(&img).map_err(e)?)),
                    "detect.raw" => reply(serde_json::to_vec(&d.detect_raw(&img).map_err(e)?)),
                    "detect.poses" => {
                        reply(serde_json::to_vec(&d.poses_whole_image(&img).map_err(e)?))
                    }
                    _ => Err(format!("unknown operation {op}")),
                }
            }
        }
    };
    op.starts_with("detect.").then(run)
}
