//! The JPEG quality of a photo, estimated from its luminance quantisation table, so that a JPEG
//! output can be re-encoded at the input's quality.
//!
//! Encoders built on the IJG library (libjpeg, libjpeg-turbo, mozjpeg's defaults, the `image`
//! crate, most phones' and editors') scale the example luminance table of ITU-T T.81 Annex K by
//! `S = 5000 / q` (q < 50) or `200 − 2q`, `T = ⌊(T₀ · S + 50) / 100⌋` clamped to 1..255 (8-bit
//! tables). The estimate is the quality whose scaled table is nearest (least sum of absolute
//! differences) to the photo's table 0; for a camera's own tables it is the IJG quality that
//! quantises about as coarsely.
//!
//! # Conventions
//! Qualities are the IJG scale, 1..=100.

/// ITU-T T.81 Annex K, Table K.1 (luminance), in natural (row-major) order.
const STD_LUMINANCE: [u16; 64] = [
    16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55, 14, 13, 16, 24, 40, 57, 69, 56,
    14, 17, 22, 29, 51, 87, 80, 62, 18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81, 104, 113,
    92, 49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99,
];

/// Natural index of the k-th coefficient in zig-zag order (T.81 Figure A.6), the order DQT stores.
pub(crate) const ZIGZAG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
];

/// The IJG-scaled luminance table of a quality, natural order.
fn scaled_table(q: u32) -> [u16; 64] {
    let s = if q < 50 { 5000 / q } else { 200 - 2 * q };
    STD_LUMINANCE.map(|t| ((u32::from(t) * s + 50) / 100).clamp(1, 255) as u16)
}

/// Quantisation table 0 of a JPEG file (natural order), if its header has one.
pub fn luminance_table(bytes: &[u8]) -> Option<[u16; 64]> {
    if bytes.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut i = 2;
    while i + 4 <= bytes.len() {
        if bytes[i] != 0xFF {
            return None;
        }
        let marker = bytes[i + 1];
        // Markers without a length: fill bytes, RSTn, TEM.
        if marker == 0xFF {
            i += 1;
            continue;
        }
        if (0xD0..=0xD7).contains(&marker) || marker == 0x01 {
            i += 2;
            continue;
        }
        // Start of scan or end of image: no table before it.
        if marker == 0xDA || marker == 0xD9 {
            return None;
        }
        let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
        let seg = bytes.get(i + 4..i + 2 + len)?;
        if marker == 0xDB {
            let mut j = 0;
            while j < seg.len() {
                let (precision, id) = (seg[j] >> 4, seg[j] & 0x0F);
                let n = if precision == 0 { 64 } else { 128 };
                let values = seg.get(j + 1..j + 1 + n)?;
                if id == 0 {
                    let mut t = [0u16; 64];
                    for (k, &nat) in ZIGZAG.iter().enumerate() {
                        t[nat] = if precision == 0 {
                            u16::from(values[k])
                        } else {
                            u16::from_be_bytes([values[2 * k], values[2 * k + 1]])
                        };
                    }
                    return Some(t);
                }
                j += 1 + n;
            }
        }
        i += 2 + len;
    }
    None
}

/// The IJG quality (1..=100) whose luminance table is nearest to this JPEG's, if it is a JPEG
/// with one.
pub fn estimate_quality(bytes: &[u8]) -> Option<u8> {
    let t = luminance_table(bytes)?;
    (1..=100u32)
        .min_by_key(|&q| {
            scaled_table(q)
                .iter()
                .zip(&t)
                .map(|(&a, &b)| u32::from(a.abs_diff(b)))
                .sum::<u32>()
        })
        .map(|q| q as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jpeg(q: u8) -> Vec<u8> {
        let img = image::RgbImage::from_fn(32, 24, |x, y| {
            image::Rgb([(x * 7) as u8, (y * 9) as u8, 90])
        });
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, q)
            .encode_image(&img)
            .unwrap();
        out
    }

    #[test]
    fn the_quality_of_an_encoded_jpeg_is_recovered() {
        for q in [30u8, 50, 75, 85, 92, 98] {
            assert_eq!(estimate_quality(&jpeg(q)), Some(q), "quality {q}");
        }
    }

    #[test]
    fn not_a_jpeg_has_no_quality() {
        assert_eq!(estimate_quality(b"\x89PNG\r\n"), None);
        assert_eq!(estimate_quality(&[0xFF, 0xD8, 0xFF]), None);
        assert_eq!(estimate_quality(&[]), None);
    }
}
