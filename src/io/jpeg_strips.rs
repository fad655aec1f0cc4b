//! Baseline JPEG encoded in horizontal strips on several threads, stitched into one stream with
//! restart markers.
//!
//! A baseline JPEG's entropy-coded data can be cut into *restart intervals* of a fixed number of
//! MCUs: at each `RSTm` marker the DC predictions restart from zero and the bit stream is padded to
//! a byte with 1-bits (ITU T.81 §F.1.2.3, B.2.4.4). An interval is therefore exactly what an encoder
//! writes for a strip of MCU rows encoded as an image of its own, with the same tables. So each
//! strip is encoded by [`jpeg_encoder`] on its own thread, and the strips' scan data are joined
//! under the first strip's headers, with the frame height patched to the whole image's, a `DRI`
//! segment giving the strip's MCU count, and `RST0`–`RST7` (cyclic) between the strips.
//!
//! The DCT coefficients are the ones a single encoder computes (4:4:4 sampling, so an MCU is an
//! 8×8 block of each component and every strip but the last is a whole number of MCU rows; the
//! last is padded as the whole image's last MCU row would be), so the decoded pixels are the same
//! bit for bit. The size changes by a few bytes a strip either way: the `DRI` segment and the
//! markers, each strip's first DC terms coded from zero, and the 0x00 bytes stuffed after 0xFF
//! bytes of a bit stream aligned differently.
//!
//! # Conventions
//! `rgb` is packed 8-bit RGB, row-major, top row first, `width × height × 3` bytes.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Side of an MCU in pixels with 4:4:4 sampling (one 8×8 block per component; T.81 A.2).
const MCU_PX: usize = 8;
/// Largest restart interval a `DRI` segment can state (a 16-bit MCU count, T.81 B.2.4.4).
const MAX_RESTART_INTERVAL: usize = u16::MAX as usize;
/// Images below this many pixels are encoded in one piece: a strip's thread costs tens of
/// microseconds, a 0.25 MP image encodes in ~4 ms on one core (measured with `bench_command`'s
/// encoder table), so smaller ones gain nothing.
pub const MIN_PARALLEL_PIXELS: u64 = 1 << 18;
/// Strips an image is cut into (more where the restart interval's 16-bit limit requires): a fixed
/// count, so that the file's bytes do not depend on the machine's core count; four keep two or
/// four cores busy to the end.
const STRIPS: usize = 4;
/// Threads used at most.
const MAX_THREADS: usize = STRIPS;

// JPEG markers (T.81 Table B.1).
const SOF0: u8 = 0xC0;
const SOS: u8 = 0xDA;
const EOI: u8 = 0xD9;
const DRI: u8 = 0xDD;
const RST0: u8 = 0xD0;

/// Encodes `rgb` (`width × height`) as a baseline 4:4:4 JPEG at `quality`, in strips on up to
/// `threads` threads (`0`: as many as the machine has, at most [`MAX_THREADS`]). An image under
/// [`MIN_PARALLEL_PIXELS`] is a plain single encode; a larger one is always cut into the same
/// strips (one thread encodes them one after another), so the bytes do not depend on `threads`.
pub fn encode_rgb(
    rgb: &[u8],
    width: u16,
    height: u16,
    quality: u8,
    threads: usize,
) -> Result<Vec<u8>, String> {
    let (w, h) = (usize::from(width), usize::from(height));
    if rgb.len() != w * h * 3 {
        return Err(format!(
            "{} bytes for a {w}×{h} RGB image (expected {})",
            rgb.len(),
            w * h * 3
        ));
    }
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .min(MAX_THREADS);
    let plan = Plan::new(w, h);
    if plan.strips < 2 || (w as u64) * (h as u64) < MIN_PARALLEL_PIXELS {
        return encode_one(rgb, width, height, quality);
    }
    let rows = plan.mcu_rows_per_strip * MCU_PX;
    let row_bytes = w * 3;
    let next = AtomicUsize::new(0);
    let mut parts: Vec<Option<Result<Vec<u8>, String>>> = (0..plan.strips).map(|_| None).collect();
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads.clamp(1, plan.strips))
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= plan.strips {
                            break;
                        }
                        let y0 = i * rows;
                        let y1 = (y0 + rows).min(h);
                        // y1 − y0 ≤ height, which is a u16.
                        let strip_h = u16::try_from(y1 - y0).unwrap_or(u16::MAX);
                        let data = &rgb[y0 * row_bytes..y1 * row_bytes];
                        done.push((i, encode_one(data, width, strip_h, quality)));
                    }
                    done
                })
            })
            .collect();
        for worker in workers {
            match worker.join() {
                Ok(done) => {
                    for (i, r) in done {
                        parts[i] = Some(r);
                    }
                }
                Err(_) => {
                    parts.clear();
                }
            }
        }
    });
    if parts.len() != plan.strips {
        return Err("a JPEG strip's encoding thread panicked".into());
    }
    let mut encoded = Vec::with_capacity(plan.strips);
    for p in parts {
        encoded.push(p.ok_or("a JPEG strip was not encoded")??);
    }
    stitch(&encoded, height, plan.restart_interval())
}

/// How the image is cut: strips of whole MCU rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Plan {
    mcus_per_row: usize,
    mcu_rows_per_strip: usize,
    strips: usize,
}

impl Plan {
    /// [`STRIPS`] strips, or more where one strip's MCUs would exceed the largest restart
    /// interval.
    fn new(width: usize, height: usize) -> Self {
        let mcus_per_row = width.div_ceil(MCU_PX).max(1);
        let mcu_rows = height.div_ceil(MCU_PX).max(1);
        // ≥ 1: a JPEG is at most 65535 px wide, 8192 MCUs.
        let max_rows = (MAX_RESTART_INTERVAL / mcus_per_row).max(1);
        let wanted = mcu_rows.div_ceil(max_rows).max(STRIPS);
        let mcu_rows_per_strip = mcu_rows.div_ceil(wanted).min(max_rows);
        Self {
            mcus_per_row,
            mcu_rows_per_strip,
            strips: mcu_rows.div_ceil(mcu_rows_per_strip),
        }
    }

    fn restart_interval(&self) -> u16 {
        // ≤ MAX_RESTART_INTERVAL by construction.
        u16::try_from(self.mcus_per_row * self.mcu_rows_per_strip).unwrap_or(u16::MAX)
    }
}

/// One baseline 4:4:4 JPEG of `rgb`, by `jpeg_encoder` (standard Huffman tables).
fn encode_one(rgb: &[u8], width: u16, height: u16, quality: u8) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut bytes, quality.clamp(1, 100));
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_4_4);
    enc.encode(rgb, width, height, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| e.to_string())?;
    Ok(bytes)
}

/// Where one encoded strip's parts are: the headers before the scan, the frame header's height
/// field, the scan header, the entropy-coded data.
#[derive(Debug, PartialEq, Eq)]
struct Layout {
    /// `[0, sos)`: SOI and every segment before the scan header.
    sos: usize,
    /// Offset of the frame header's 16-bit height.
    height_at: usize,
    /// `[sos, data)`: the scan header; `[data, eoi)`: the entropy-coded data.
    data: usize,
    eoi: usize,
}

/// Finds the parts of a single-scan baseline JPEG as `jpeg_encoder` writes it.
fn layout(jpeg: &[u8]) -> Result<Layout, String> {
    let bad = |why: &str| Err(format!("unexpected JPEG strip layout: {why}"));
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return bad("no SOI");
    }
    if jpeg[jpeg.len() - 2..] != [0xFF, EOI] {
        return bad("no EOI at the end");
    }
    let mut at = 2;
    let mut height_at = None;
    while at + 4 <= jpeg.len() {
        if jpeg[at] != 0xFF {
            return bad("a segment does not start with a marker");
        }
        let marker = jpeg[at + 1];
        let len = usize::from(u16::from_be_bytes([jpeg[at + 2], jpeg[at + 3]]));
        if len < 2 || at + 2 + len > jpeg.len() {
            return bad("a segment's length runs past the end");
        }
        match marker {
            SOF0 => {
                if len < 7 {
                    return bad("short frame header");
                }
                height_at = Some(at + 5);
            }
            SOS => {
                let Some(height_at) = height_at else {
                    return bad("a scan before the frame header");
                };
                return Ok(Layout {
                    sos: at,
                    height_at,
                    data: at + 2 + len,
                    eoi: jpeg.len() - 2,
                });
            }
            _ => {}
        }
        at += 2 + len;
    }
    bad("no scan")
}

/// The strips' scans joined under the first strip's headers (height patched, `DRI` added), with
/// `RSTm` between them.
fn stitch(strips: &[Vec<u8>], height: u16, restart_interval: u16) -> Result<Vec<u8>, String> {
    let Some(first) = strips.first() else {
        return Err("no JPEG strips".into());
    };
    let l0 = layout(first)?;
    let mut layouts = Vec::with_capacity(strips.len());
    let mut total = first.len() + 6;
    for s in strips {
        let l = layout(s)?;
        total += l.eoi - l.data + 2;
        layouts.push(l);
    }
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&first[..l0.sos]);
    out[l0.height_at..l0.height_at + 2].copy_from_slice(&height.to_be_bytes());
    out.extend_from_slice(&[0xFF, DRI, 0x00, 0x04]);
    out.extend_from_slice(&restart_interval.to_be_bytes());
    out.extend_from_slice(&first[l0.sos..l0.data]);
    for (i, (s, l)) in strips.iter().zip(&layouts).enumerate() {
        if i > 0 {
            // i − 1 mod 8 < 8.
            out.extend_from_slice(&[0xFF, RST0 + ((i - 1) % 8) as u8]);
        }
        out.extend_from_slice(&s[l.data..l.eoi]);
    }
    out.extend_from_slice(&[0xFF, EOI]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded image with edges, gradients and noise in every channel.
    fn photo(w: usize, h: usize) -> Vec<u8> {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut v = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let n = (s % 23) as usize;
                let edge = if (x / 37 + y / 29) % 2 == 0 { 60 } else { 0 };
                v.push(((x * 255 / w + n + edge) % 256) as u8);
                v.push(((y * 255 / h + 2 * n) % 256) as u8);
                v.push((((x + y) * 7 + edge + n) % 256) as u8);
            }
        }
        v
    }

    fn decode(jpeg: &[u8]) -> image::RgbImage {
        image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg)
            .expect("decodes")
            .to_rgb8()
    }

    #[test]
    fn strips_decode_to_the_single_encoders_pixels() {
        // Heights that are and are not whole MCU rows, widths with a partial MCU column.
        for (w, h, threads) in [(640, 480, 2), (1001, 777, 3), (517, 1203, 2), (800, 600, 7)] {
            let rgb = photo(w, h);
            let (w16, h16) = (w as u16, h as u16);
            let one = encode_one(&rgb, w16, h16, 90).expect("encodes");
            let striped = encode_rgb(&rgb, w16, h16, 90, threads).expect("encodes");
            assert_ne!(one, striped, "{w}×{h}: striped at all");
            let (a, b) = (decode(&one), decode(&striped));
            assert_eq!(b.dimensions(), (w as u32, h as u32));
            assert!(a == b, "{w}×{h}, {threads} threads: pixels differ");
            // The markers, a strip's first DC terms coded from zero and the stuffed 0xFF bytes
            // of a differently aligned bit stream: a few bytes either way per strip.
            let strips = Plan::new(w, h).strips as i64;
            let grown = striped.len() as i64 - one.len() as i64;
            assert!(grown.abs() <= 100 * strips, "{w}×{h}: {grown} bytes more");
        }
    }

    #[test]
    fn a_small_image_is_one_encode_and_the_bytes_do_not_depend_on_the_threads() {
        let small = photo(200, 100);
        let one = encode_one(&small, 200, 100, 75).expect("encodes");
        assert_eq!(encode_rgb(&small, 200, 100, 75, 4).expect("encodes"), one);
        // A 1-core machine writes the same file as a 2- or 8-core one.
        let rgb = photo(640, 480);
        let on_one = encode_rgb(&rgb, 640, 480, 75, 1).expect("encodes");
        assert_ne!(on_one, encode_one(&rgb, 640, 480, 75).expect("encodes"));
        for threads in [2, 3, 8] {
            assert_eq!(
                encode_rgb(&rgb, 640, 480, 75, threads).expect("encodes"),
                on_one
            );
        }
    }

    #[test]
    fn strips_respect_the_restart_intervals_limit() {
        // 4000 px wide: 500 MCUs a row, at most 131 MCU rows (1048 px) per interval.
        let p = Plan::new(4000, 3000);
        assert_eq!((p.mcu_rows_per_strip, p.strips), (94, 4), "{p:?}");
        assert!(p.restart_interval() as usize <= MAX_RESTART_INTERVAL);
        // The widest JPEG: 8192 MCUs a row, at most 7 MCU rows per interval.
        let p = Plan::new(65535, 320);
        assert_eq!((p.mcu_rows_per_strip, p.strips), (7, 6), "{p:?}");
        assert!(p.restart_interval() as usize <= MAX_RESTART_INTERVAL);
        // A 1080p photo: strips of 34 MCU rows, the last of 33.
        assert_eq!(
            Plan::new(1920, 1080),
            Plan {
                mcus_per_row: 240,
                mcu_rows_per_strip: 34,
                strips: 4
            }
        );
    }

    #[test]
    fn a_wrong_buffer_size_is_an_error() {
        assert!(encode_rgb(&[0; 10], 4, 4, 75, 2).is_err());
    }

    #[test]
    fn a_layout_without_a_scan_is_an_error() {
        assert!(layout(&[0xFF, 0xD8, 0xFF, EOI]).is_err());
        assert!(layout(&[0x00, 0x00, 0xFF, EOI]).is_err());
        assert!(stitch(&[], 8, 1).is_err());
    }
}
