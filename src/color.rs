//! sRGB transfer functions and the 8-bit sRGB tables built on them: the colour foundation that the
//! renderer (texture mip chains) and the compositor share. It depends on no other module.
//!
//! # Conventions
//! Values are `f32` in 0..1. "sRGB" means the encoded value of the exact sRGB transfer function
//! (IEC 61966-2-1, with its linear segment near black); "linear" means linear light in the same
//! primaries. 8-bit sRGB bytes map to 0..1 as `byte / 255`; encoding rounds to the nearest byte.
//! Linear values outside [0, 1] are clamped when encoded.

/// sRGB-encoded value (0..1) → linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear value → sRGB-encoded (0..1), clamped to [0, 1].
pub fn linear_to_srgb(l: f32) -> f32 {
    let l = l.clamp(0.0, 1.0);
    if l <= 0.003_130_8 {
        l * 12.92
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

/// Linear value → sRGB byte, rounded to nearest (exact, through [`linear_to_srgb`]).
pub fn encode_u8(l: f32) -> u8 {
    (linear_to_srgb(l) * 255.0).round() as u8
}

/// Entries of the linear → sRGB-byte table: steps of 1/65535 in linear light are below 0.03 of an
/// 8-bit level even at the steepest part of the curve (slope 12.92 near black).
const ENCODE_LUT_SIZE: usize = 65536;

/// Table of [`encode_u8`] at `i / (ENCODE_LUT_SIZE − 1)`.
pub fn encode_lut() -> &'static [u8] {
    static LUT: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    LUT.get_or_init(|| {
        (0..ENCODE_LUT_SIZE)
            .map(|i| encode_u8(i as f32 / (ENCODE_LUT_SIZE - 1) as f32))
            .collect()
    })
}

/// Fast [`encode_u8`] through the table (input clamped to [0, 1]).
pub fn encode_fast(lut: &[u8], l: f32) -> u8 {
    let i = (l.clamp(0.0, 1.0) * (ENCODE_LUT_SIZE - 1) as f32).round() as usize;
    lut[i]
}

/// Linear value of every sRGB byte ([`srgb_to_linear`] of `byte / 255`).
pub fn decode_lut() -> [f32; 256] {
    let mut lut = [0.0; 256];
    for (i, v) in lut.iter_mut().enumerate() {
        *v = srgb_to_linear(i as f32 / 255.0);
    }
    lut
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip_is_exact_for_all_bytes() {
        let lut = decode_lut();
        for i in 0..=255u8 {
            assert_eq!(encode_u8(lut[i as usize]), i);
            assert_eq!(encode_fast(encode_lut(), lut[i as usize]), i);
        }
    }

    #[test]
    fn fast_encode_matches_exact_within_one_level() {
        for i in 0..=10_000 {
            let l = i as f32 / 10_000.0;
            let (a, b) = (encode_u8(l), encode_fast(encode_lut(), l));
            assert!(a.abs_diff(b) <= 1, "{l}: {a} vs {b}");
        }
        assert_eq!(encode_fast(encode_lut(), -1.0), 0);
        assert_eq!(encode_fast(encode_lut(), 2.0), 255);
    }
}
