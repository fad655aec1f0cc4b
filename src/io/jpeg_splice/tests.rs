use super::*;
use jpeg_encoder::{ColorType, SamplingFactor};

/// A deterministic photo-like image: gradients, edges and a fine texture.
fn photo(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let t = ((x * 7 + y * 13) % 17) as u8 * 3;
        let edge = if (x / 23 + y / 19) % 2 == 0 { 40 } else { 0 };
        image::Rgb([
            (x * 255 / w) as u8 / 2 + edge + t,
            (y * 255 / h) as u8 / 2 + t,
            ((x + y) % 256) as u8 / 3 + edge,
        ])
    })
}

struct Settings {
    sampling: SamplingFactor,
    restart: Option<u16>,
    optimized: bool,
    grey: bool,
}

fn encode(img: &RgbImage, s: &Settings) -> Vec<u8> {
    let mut out = Vec::new();
    let mut e = jpeg_encoder::Encoder::new(&mut out, 80);
    e.set_sampling_factor(s.sampling);
    if let Some(r) = s.restart {
        e.set_restart_interval(r);
    }
    let (w, h) = (img.width() as u16, img.height() as u16);
    if s.grey {
        let g: Vec<u8> = img.pixels().map(|p| p[1]).collect();
        e.encode(&g, w, h, ColorType::Luma).unwrap();
    } else {
        e.encode(img.as_raw(), w, h, ColorType::Rgb).unwrap();
    }
    if s.optimized {
        // Tables optimal for this image's symbols, which lack codes for others (jpeg-encoder's
        // own optimised files have one scan per component, which the splice does not take).
        out = splice_with(
            &out,
            &decode(&out),
            Orientation::UPRIGHT,
            |_, _, _, _| false,
            false,
        )
        .unwrap();
    }
    out
}

fn decode(bytes: &[u8]) -> RgbImage {
    image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
        .unwrap()
        .into_rgb8()
}

/// `(x0, y0, x1, y1)` rectangles overlap.
fn overlaps(a: [u32; 4], b: [u32; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// Splices a changed rectangle and checks both halves of the promise: outside the touched MCUs
/// the output decodes to the input's pixels bit for bit; inside, to the composite closely.
fn check(s: &Settings, w: u32, h: u32) {
    let original = encode(&photo(w, h), s);
    let decoded = decode(&original);
    let mut composite = decoded.clone();
    let rect = [w / 3, h / 4, w / 3 + 45, h / 4 + 37];
    for y in rect[1]..rect[3] {
        for x in rect[0]..rect[2] {
            composite.put_pixel(x, y, image::Rgb([250, (x % 200) as u8, 30]));
        }
    }
    let out = splice(
        &original,
        &composite,
        Orientation::UPRIGHT,
        |x0, y0, x1, y1| overlaps([x0, y0, x1, y1], rect),
    )
    .unwrap();
    let got = decode(&out);
    // Chroma subsampling factors: a decoder's interpolating chroma upsampling reads one chroma
    // sample across an MCU's edge, so pixels within one sample of a new block may change.
    let (f, g) = match s.sampling {
        _ if s.grey => (1, 1),
        SamplingFactor::F_2_2 | SamplingFactor::R_4_2_0 => (2, 2),
        SamplingFactor::F_2_1 | SamplingFactor::R_4_2_2 => (2, 1),
        _ => (1, 1),
    };
    let (mw, mh) = (8 * f, 8 * g);
    let near_touched = |x: u32, y: u32| {
        let (x, y) = (i64::from(x), i64::from(y));
        [-1i64, 0, 1].iter().any(|&i| {
            [-1i64, 0, 1].iter().any(|&j| {
                let (px, py) = (x + i * i64::from(f), y + j * i64::from(g));
                if px < 0 || py < 0 {
                    return false;
                }
                let (px, py) = (px as u32, py as u32);
                overlaps(
                    [
                        px / mw * mw,
                        py / mh * mh,
                        (px / mw + 1) * mw,
                        (py / mh + 1) * mh,
                    ],
                    rect,
                )
            })
        })
    };
    let mut err2 = 0f64;
    let mut n = 0f64;
    for y in 0..h {
        for x in 0..w {
            if !near_touched(x, y) {
                assert_eq!(got.get_pixel(x, y), decoded.get_pixel(x, y), "({x}, {y})");
            } else if overlaps([x, y, x + 1, y + 1], rect) {
                let (a, b) = (got.get_pixel(x, y), composite.get_pixel(x, y));
                // A grey JPEG holds the composite's luma.
                let luma =
                    0.299 * f64::from(b[0]) + 0.587 * f64::from(b[1]) + 0.114 * f64::from(b[2]);
                for c in 0..3 {
                    let want = if s.grey { luma } else { f64::from(b[c]) };
                    let d = f64::from(a[c]) - want;
                    err2 += d * d;
                    n += 1.0;
                }
            }
        }
    }
    let psnr = 10.0 * (255.0f64 * 255.0 / (err2 / n)).log10();
    assert!(
        psnr > 28.0,
        "PSNR {psnr:.1} dB inside the changed rectangle"
    );
    // Nothing changed: the same pixels everywhere, and with the photo's own tables the same scan.
    let same = splice(&original, &decoded, Orientation::UPRIGHT, |_, _, _, _| {
        false
    })
    .unwrap();
    assert_eq!(decode(&same), decoded);
    assert_eq!(same.len(), original.len());
    // Its coded data is the photo's, byte for byte (copied, or coded again with the same tables).
    let scan = |b: &[u8]| {
        let i = b.windows(2).position(|w| w == [0xFF, 0xDA]).unwrap();
        let len = usize::from(u16::from_be_bytes([b[i + 2], b[i + 3]]));
        b[i + 2 + len..].to_vec()
    };
    assert!(
        scan(&same) == scan(&original),
        "the untouched splice's scan differs"
    );
    // And with the photo's own tables (which have every code: the standard ones), a splice's
    // coded data starts with the photo's up to the first new MCU.
    let (a, b) = (scan(&out), scan(&original));
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let first_row = (rect[1] / mh) as usize;
    assert!(
        s.optimized
            || first_row == 0
            || common * 4 > b.len() * first_row / (h as usize / mh as usize + 1),
        "only {common} of {} bytes in common before the first new MCU row {first_row}",
        b.len()
    );
}

#[test]
fn spliced_blocks_keep_the_photo_elsewhere() {
    for sampling in [
        SamplingFactor::F_1_1,
        SamplingFactor::F_2_2,
        SamplingFactor::F_2_1,
    ] {
        for restart in [None, Some(7)] {
            for optimized in [false, true] {
                let s = Settings {
                    sampling,
                    restart,
                    optimized,
                    grey: false,
                };
                // Sizes that are not whole MCUs: the edge MCUs are padded.
                check(&s, 203, 141);
            }
        }
    }
}

#[test]
fn grey_photos_splice_too() {
    for optimized in [false, true] {
        let s = Settings {
            sampling: SamplingFactor::F_1_1,
            restart: Some(5),
            optimized,
            grey: true,
        };
        check(&s, 150, 99);
    }
}

#[test]
fn what_the_splice_does_not_handle_is_said() {
    let img = photo(64, 48);
    let mut prog = Vec::new();
    let mut e = jpeg_encoder::Encoder::new(&mut prog, 80);
    e.set_progressive(true);
    e.encode(img.as_raw(), 64, 48, ColorType::Rgb).unwrap();
    assert!(matches!(
        splice(&prog, &img, Orientation::UPRIGHT, |_, _, _, _| true),
        Err(SpliceError::Unsupported(_))
    ));
    let s = Settings {
        sampling: SamplingFactor::F_2_2,
        restart: None,
        optimized: false,
        grey: false,
    };
    let good = encode(&img, &s);
    assert!(matches!(
        splice(&good, &photo(65, 48), Orientation::UPRIGHT, |_, _, _, _| {
            true
        }),
        Err(SpliceError::Size { .. })
    ));
    assert!(matches!(
        splice(
            &good[..good.len() / 2],
            &img,
            Orientation::UPRIGHT,
            |_, _, _, _| true
        ),
        Err(SpliceError::Corrupt(_))
    ));
    assert!(matches!(
        splice(b"not a jpeg", &img, Orientation::UPRIGHT, |_, _, _, _| true),
        Err(SpliceError::Corrupt(_))
    ));
}

#[test]
fn app_segments_other_than_jfif_icc_and_adobe_are_dropped() {
    let img = photo(32, 32);
    let mut bytes = Vec::new();
    let mut e = jpeg_encoder::Encoder::new(&mut bytes, 80);
    e.add_exif_metadata(b"Exif\0\0fake").unwrap();
    e.add_icc_profile(b"not really a profile").unwrap();
    e.encode(img.as_raw(), 32, 32, ColorType::Rgb).unwrap();
    let out = splice(
        &bytes,
        &decode(&bytes),
        Orientation::UPRIGHT,
        |_, _, _, _| false,
    )
    .unwrap();
    let has = |b: &[u8], what: &[u8]| b.windows(what.len()).any(|w| w == what);
    assert!(has(&bytes, b"Exif\0\0") && !has(&out, b"Exif\0\0"));
    assert!(has(&out, b"ICC_PROFILE"));
}

#[test]
fn rotated_photos_are_spliced_in_their_stored_orientation() {
    // A photo stored on its side with EXIF orientation 6 (turn 90° clockwise to view), as phones
    // write portrait shots; the composite is upright, as the pipeline decodes it.
    let stored = photo(96, 64);
    let s = Settings {
        sampling: SamplingFactor::F_2_2,
        restart: None,
        optimized: false,
        grey: false,
    };
    let plain = encode(&stored, &s);
    let tiff = Orientation(6).exif_segment();
    // The same file with the orientation segment after SOI (it has no APP0 of its own to follow).
    let original = [&plain[..2], &tiff[..], &plain[2..]].concat();
    let upright_of = |bytes: &[u8]| {
        let mut img = image::DynamicImage::ImageRgb8(decode(bytes));
        let o = crate::io::exif::read_exif(bytes)
            .unwrap()
            .unwrap()
            .orientation;
        img.apply_orientation(image::metadata::Orientation::from_exif(o as u8).unwrap());
        img.into_rgb8()
    };
    let upright = upright_of(&original);
    assert_eq!(upright.dimensions(), (64, 96));
    let mut composite = upright.clone();
    let rect = [10u32, 50, 30, 70];
    for y in rect[1]..rect[3] {
        for x in rect[0]..rect[2] {
            composite.put_pixel(x, y, image::Rgb([255, 0, 255]));
        }
    }
    let out = splice(&original, &composite, Orientation(6), |x0, y0, x1, y1| {
        overlaps([x0, y0, x1, y1], rect)
    })
    .unwrap();
    // Viewed upright, the output is the composite where it changed and the photo elsewhere.
    let got = upright_of(&out);
    assert_eq!(got.dimensions(), (64, 96));
    let (mut near, mut same) = (0, 0);
    for (x, y, p) in got.enumerate_pixels() {
        // 16 px MCUs in stored pixels, one chroma sample (2 px) of blending beyond them.
        let grown = [
            rect[0].saturating_sub(18),
            rect[1].saturating_sub(18),
            rect[2] + 18,
            rect[3] + 18,
        ];
        if overlaps([x, y, x + 1, y + 1], grown) {
            near += 1;
        } else {
            assert_eq!(p, upright.get_pixel(x, y), "({x}, {y})");
            same += 1;
        }
        // Inside the rectangle, away from its edge (4:2:0 chroma averages 2 × 2 pixels there).
        let inner = [rect[0] + 2, rect[1] + 2, rect[2] - 2, rect[3] - 2];
        if overlaps([x, y, x + 1, y + 1], inner) {
            let c = composite.get_pixel(x, y);
            let d: i32 = (0..3)
                .map(|k| (i32::from(p[k]) - i32::from(c[k])).abs())
                .max()
                .unwrap();
            assert!(d < 60, "({x}, {y}): {p:?} for {c:?}");
        }
    }
    assert!(near > 0 && same > 1000);
}

#[test]
fn corrupt_files_are_refused_or_spliced_never_a_panic() {
    // Deterministic mutations of valid files (bytes flipped, cut short, segments repeated): the
    // splice must return, Ok or Err, whatever the bytes (library code does not panic).
    let img = photo(72, 40);
    let files: Vec<Vec<u8>> = [
        (SamplingFactor::F_2_2, Some(3), false),
        (SamplingFactor::F_1_1, None, true),
        (SamplingFactor::F_2_1, Some(1), false),
    ]
    .into_iter()
    .map(|(sampling, restart, optimized)| {
        let s = Settings {
            sampling,
            restart,
            optimized,
            grey: false,
        };
        encode(&img, &s)
    })
    .collect();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut ok, mut refused) = (0, 0);
    for i in 0..600 {
        let mut f = files[i % files.len()].clone();
        match next() % 3 {
            0 => {
                for _ in 0..1 + next() % 4 {
                    let at = (next() as usize) % f.len();
                    f[at] ^= 1 << (next() % 8);
                }
            }
            1 => f.truncate((next() as usize) % f.len()),
            _ => {
                let at = 2 + (next() as usize) % (f.len() / 4);
                let piece = f[at..at + 40.min(f.len() - at)].to_vec();
                f.splice(at..at, piece);
            }
        }
        let touched =
            |x0: u32, y0: u32, x1: u32, y1: u32| overlaps([x0, y0, x1, y1], [20, 10, 40, 30]);
        match splice(&f, &img, Orientation::UPRIGHT, touched) {
            Ok(_) => ok += 1,
            Err(_) => refused += 1,
        }
    }
    // Both outcomes occur: bit flips in the entropy data mostly still splice.
    assert!(ok > 0 && refused > 0, "ok {ok}, refused {refused}");
}
