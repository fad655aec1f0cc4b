//! A rendered frame on the CPU ([`Frame`]) and the read-back helpers that fill it: the ground
//! matte's resolution and bilinear up-sampling, and the IEEE half → f32 conversion of the colour
//! target.
//!
//! # Conventions
//! As in [`super`]: full-image pixel coordinates (x right, y down); a frame stores only its
//! rendered rectangle ([`Frame::rect`]), row-major; prop colour is linear premultiplied RGBA and
//! the shadow matte is the ground's opacity in 0..1.

use super::PixelRect;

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

/// Images whose larger side exceeds this (pixels) get a half-resolution ground matte: the shadow
/// is soft, and the ground pass (PCF per pixel) dominates the frame time at 4000 × 3000.
const HALF_RES_MATTE_ABOVE_PX: u32 = 2560;

/// Down-scale factor of the ground matte for an image size (1 or 2).
pub(super) fn matte_scale(width: u32, height: u32) -> u32 {
    if width.max(height) > HALF_RES_MATTE_ABOVE_PX {
        2
    } else {
        1
    }
}

/// A read-back matte: rows of `pitch` bytes, `width × height` texels, `scale` down-sampling.
pub(super) struct MatteReadback<'a> {
    pub(super) bytes: &'a [u8],
    pub(super) pitch: usize,
    pub(super) scale: u32,
    pub(super) width: usize,
    pub(super) height: usize,
}

/// The read-back matte at the full `w × h` rectangle resolution (bilinear when it was rendered
/// smaller).
pub(super) fn upsample_matte(m: &MatteReadback<'_>, w: usize, h: usize) -> Vec<f32> {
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

/// IEEE 754 binary16 → f32.
pub(super) fn half_to_f32(h: u16) -> f32 {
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
}
