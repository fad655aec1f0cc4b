//! File input and output: atomic writes and guarded image loading.
//!
//! # Conventions
//! Every output is written to a temporary file in the destination's folder and renamed over the
//! destination once complete, so an interrupted run never leaves a half-written file. Images larger
//! than [`DEFAULT_MAX_PIXELS`] are refused from their header, before any pixel is decoded.
//! Output images are encoded by their extension (`.png`, `.jpg`/`.jpeg`).

pub mod cache;
pub mod exif;
pub mod jpeg_quality;
pub mod jpeg_splice;
pub mod jpeg_strips;

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// Largest image accepted by default (pixels): 100 MP, four times a 24 MP camera — a guard against
/// decompression bombs, configurable with `--max-pixels`.
pub const DEFAULT_MAX_PIXELS: u64 = 100_000_000;

/// Errors of file input/output.
#[derive(Debug, Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a readable image: {why}")]
    Image { path: PathBuf, why: String },
    #[error("{path}: image of {width}×{height} pixels exceeds the limit of {limit} pixels (--max-pixels)")]
    TooLarge {
        path: PathBuf,
        width: u32,
        height: u32,
        limit: u64,
    },
    #[error("{path}: refusing to overwrite the input photo")]
    WouldOverwriteInput { path: PathBuf },
    #[error("{path}: exists (pass --force to overwrite)")]
    Exists { path: PathBuf },
    #[error("{path}: unknown output format (use .png, .jpg or .jpeg)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: cannot write: the folder {} does not exist", folder.display())]
    MissingFolder { path: PathBuf, folder: PathBuf },
    #[error("{path}: cannot encode: {why}")]
    Encode { path: PathBuf, why: String },
}

impl IoError {
    /// Whether the failure is the machine's (writing, encoding) rather than the input's.
    pub fn is_internal(&self) -> bool {
        matches!(self, IoError::Write { .. } | IoError::Encode { .. })
    }
}

/// Read a whole file.
pub fn read(path: &Path) -> Result<Vec<u8>, IoError> {
    fs::read(path).map_err(|source| IoError::Read {
        path: path.to_owned(),
        source,
    })
}

/// Read a whole text file.
pub fn read_text(path: &Path) -> Result<String, IoError> {
    fs::read_to_string(path).map_err(|source| IoError::Read {
        path: path.to_owned(),
        source,
    })
}

/// Write `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Write to `path` atomically with a writer callback.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut fs::File) -> std::io::Result<()>,
) -> Result<(), IoError> {
    let err = |source| IoError::Write {
        path: path.to_owned(),
        source,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        write(&mut f)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(err(e));
    }
    Ok(())
}

/// Check an output path: never the input photo; existing files only with `force`.
pub fn check_output(output: &Path, input: &Path, force: bool) -> Result<(), IoError> {
    let same = match (fs::canonicalize(output), fs::canonicalize(input)) {
        (Ok(a), Ok(b)) => a == b,
        _ => output == input,
    };
    if same {
        return Err(IoError::WouldOverwriteInput {
            path: output.to_owned(),
        });
    }
    if output.exists() && !force {
        return Err(IoError::Exists {
            path: output.to_owned(),
        });
    }
    let folder = output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !folder.is_dir() {
        return Err(IoError::MissingFolder {
            path: output.to_owned(),
            folder: folder.to_owned(),
        });
    }
    Ok(())
}

/// The image format an output path's extension names: PNG (`.png`) or JPEG (`.jpg`, `.jpeg`),
/// in any case.
pub fn image_format_of(path: &Path) -> Result<image::ImageFormat, IoError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => Ok(image::ImageFormat::Png),
        Some("jpg") | Some("jpeg") => Ok(image::ImageFormat::Jpeg),
        _ => Err(IoError::UnknownFormat {
            path: path.to_owned(),
        }),
    }
}

/// Image dimensions from the header only (no pixel decoding), with the pixel limit enforced.
pub fn image_dimensions(path: &Path, max_pixels: u64) -> Result<(u32, u32), IoError> {
    let bytes = read(path)?;
    dimensions_of(path, &bytes, max_pixels)
}

fn dimensions_of(path: &Path, bytes: &[u8], max_pixels: u64) -> Result<(u32, u32), IoError> {
    let bad = |why: String| IoError::Image {
        path: path.to_owned(),
        why,
    };
    if bytes.is_empty() {
        return Err(bad("the file is empty".into()));
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| bad(e.to_string()))?;
    if reader.format().is_none() {
        return Err(bad("unknown image format (expected JPEG or PNG)".into()));
    }
    if reader.format() == Some(image::ImageFormat::Jpeg) && !jpeg_is_complete(bytes) {
        return Err(bad(
            "truncated JPEG (no end-of-image marker after the image data)".into(),
        ));
    }
    let (w, h) = reader.into_dimensions().map_err(|e| bad(e.to_string()))?;
    if w == 0 || h == 0 {
        return Err(bad("the image has no pixels".into()));
    }
    if u64::from(w) * u64::from(h) > max_pixels {
        return Err(IoError::TooLarge {
            path: path.to_owned(),
            width: w,
            height: h,
            limit: max_pixels,
        });
    }
    Ok((w, h))
}

/// Whether a JPEG stream has its end-of-image marker after the main image's scan data. JPEG
/// decoders fill a truncated scan with grey instead of failing; this finds the first start-of-scan
/// by walking the marker segments (so an EXIF thumbnail's markers inside APP1 do not count) and
/// then looks for EOI (`FF D9`) after it.
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    const SOI: [u8; 2] = [0xFF, 0xD8];
    const SOS: u8 = 0xDA;
    if bytes.len() < 4 || bytes[..2] != SOI {
        return false;
    }
    let mut i = 2;
    while i + 4 <= bytes.len() {
        if bytes[i] != 0xFF {
            return false;
        }
        let marker = bytes[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
        if marker == SOS {
            let scan = i + 2 + len;
            return bytes
                .get(scan..)
                .is_some_and(|rest| rest.windows(2).any(|w| w == [0xFF, 0xD9]));
        }
        i += 2 + len;
    }
    false
}

/// Decode an image to 8-bit RGB (16-bit, grey, palette, alpha and CMYK JPEGs are converted),
/// refusing images over `max_pixels` before decoding.
pub fn load_rgb(path: &Path, max_pixels: u64) -> Result<image::RgbImage, IoError> {
    let bytes = read(path)?;
    decode_rgb(path, &bytes, max_pixels)
}

/// Load a photo as 8-bit RGB with its EXIF orientation applied (all 8 codes), and its EXIF, with
/// the pixel limit enforced before decoding. Boxes and points given by the user refer to this
/// upright image. [`read_photo`] then [`decode_photo`].
pub fn load_photo(
    path: &Path,
    max_pixels: u64,
) -> Result<(image::RgbImage, Option<exif::ExifInfo>), IoError> {
    let photo = read_photo(path, max_pixels)?;
    decode_photo(path, &photo.bytes, max_pixels)
}

/// A photo file read by [`read_photo`], not yet decoded.
#[derive(Debug, Clone)]
pub struct PhotoFile {
    /// The file's bytes.
    pub bytes: Vec<u8>,
    /// Width of the upright photo (EXIF orientation applied), pixels.
    pub width: u32,
    /// Height of the upright photo, pixels.
    pub height: u32,
}

/// A photo's bytes, read and checked without decoding them: the file exists and reads, its format
/// is JPEG or PNG, a JPEG is complete, and its header's size is within `max_pixels`; with the
/// upright size from the header (EXIF orientations 5–8 turn it a quarter). What fails here fails
/// in a millisecond, before any slow start-up step is begun.
pub fn read_photo(path: &Path, max_pixels: u64) -> Result<PhotoFile, IoError> {
    let bytes = crate::timing::time("read", || read(path))?;
    let (w, h) = dimensions_of(path, &bytes, max_pixels)?;
    let quarter_turn = exif::read_exif(&bytes)
        .unwrap_or(None)
        .is_some_and(|i| (5..=8).contains(&i.orientation));
    let (width, height) = if quarter_turn { (h, w) } else { (w, h) };
    Ok(PhotoFile {
        bytes,
        width,
        height,
    })
}

/// The second half of [`load_photo`]: decode bytes [`read_photo`] read, upright, with their EXIF.
pub fn decode_photo(
    path: &Path,
    bytes: &[u8],
    max_pixels: u64,
) -> Result<(image::RgbImage, Option<exif::ExifInfo>), IoError> {
    let t0 = std::time::Instant::now();
    let mut img = image::DynamicImage::ImageRgb8(decode_rgb(path, bytes, max_pixels)?);
    // A malformed EXIF block must not make the photo unreadable: treat it as absent.
    let exif = exif::read_exif(bytes).unwrap_or(None);
    if let Some(o) = exif
        .as_ref()
        .and_then(|i| image::metadata::Orientation::from_exif(i.orientation as u8))
    {
        img.apply_orientation(o);
    }
    let img = img.into_rgb8();
    crate::timing::record("decode", t0.elapsed().as_secs_f64() * 1e3);
    Ok((img, exif))
}

/// Quality of JPEG outputs: the `image` crate's default, which the outputs had before they were
/// encoded by `jpeg-encoder` (the IJG scaling of the Annex K tables at 75).
pub const JPEG_QUALITY: u8 = 75;

/// Encode an image as `format` (PNG: the `image` crate's default compression; JPEG: baseline,
/// [`JPEG_QUALITY`], no chroma subsampling — the settings of the `image` crate's encoder that
/// wrote them before — by `jpeg-encoder`, several times faster).
pub fn encode_image(img: &image::RgbImage, format: image::ImageFormat) -> Result<Vec<u8>, String> {
    encode_image_at(img, format, JPEG_QUALITY)
}

/// [`encode_image`] with a JPEG at `quality` (clamped to 1..=100; PNG ignores it).
pub fn encode_image_at(
    img: &image::RgbImage,
    format: image::ImageFormat,
    quality: u8,
) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    if format == image::ImageFormat::Jpeg {
        let too_large = || format!("{}×{} exceeds JPEG's 65535 px", img.width(), img.height());
        let w = u16::try_from(img.width()).map_err(|_| too_large())?;
        let h = u16::try_from(img.height()).map_err(|_| too_large())?;
        // In strips on the machine's cores, joined with restart markers: the same pixels as one
        // encode (jpeg_strips).
        bytes = jpeg_strips::encode_rgb(img.as_raw(), w, h, quality, 0)?;
    } else {
        img.write_to(&mut std::io::Cursor::new(&mut bytes), format)
            .map_err(|e| e.to_string())?;
    }
    Ok(bytes)
}

/// Encode an image by the output's extension (PNG or JPEG, [`encode_image`]) and write it
/// atomically.
pub fn save_image(path: &Path, img: &image::RgbImage) -> Result<(), IoError> {
    save_image_with_quality(path, img, None)
}

/// [`save_image`], a JPEG at `jpeg_quality` (1..=100; `None`: [`JPEG_QUALITY`]).
pub fn save_image_with_quality(
    path: &Path,
    img: &image::RgbImage,
    jpeg_quality: Option<u8>,
) -> Result<(), IoError> {
    let format = image_format_of(path)?;
    let quality = jpeg_quality.unwrap_or(JPEG_QUALITY);
    let bytes =
        crate::timing::time("encode", || encode_image_at(img, format, quality)).map_err(|why| {
            IoError::Encode {
                path: path.to_owned(),
                why,
            }
        })?;
    crate::timing::time("write", || write_atomic(path, &bytes))
}

/// [`save_image_with_quality`], and a JPEG output of a JPEG photo spliced into the photo's own
/// file where it can be ([`jpeg_splice::splice`]): `source` is the photo's JPEG as read and its
/// EXIF orientation (`img`, the composite, is upright), `touched(x0, y0, x1, y1)` says whether the
/// composite may have changed a pixel of that rectangle of `img`. Blocks it did not touch keep
/// their coefficients; a photo the splice does not take (progressive, CMYK, …) is re-encoded at
/// `jpeg_quality` instead.
pub fn save_image_spliced(
    path: &Path,
    img: &image::RgbImage,
    jpeg_quality: Option<u8>,
    source: Option<(&[u8], u16)>,
    touched: impl Fn(u32, u32, u32, u32) -> bool,
) -> Result<(), IoError> {
    let format = image_format_of(path)?;
    let spliced = match source {
        Some((src, o)) if format == image::ImageFormat::Jpeg => {
            let orientation = jpeg_splice::Orientation::from_exif(o.max(1));
            orientation.and_then(|o| {
                crate::timing::time("encode", || jpeg_splice::splice(src, img, o, touched)).ok()
            })
        }
        _ => None,
    };
    match spliced {
        Some(bytes) => crate::timing::time("write", || write_atomic(path, &bytes)),
        None => save_image_with_quality(path, img, jpeg_quality),
    }
}

/// [`load_rgb`] on bytes already read.
pub fn decode_rgb(path: &Path, bytes: &[u8], max_pixels: u64) -> Result<image::RgbImage, IoError> {
    dimensions_of(path, bytes, max_pixels)?;
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| IoError::Image {
            path: path.to_owned(),
            why: e.to_string(),
        })?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(max_pixels.saturating_mul(16));
    reader.limits(limits);
    let img = reader.decode().map_err(|e| IoError::Image {
        path: path.to_owned(),
        why: e.to_string(),
    })?;
    // `into_rgb8` keeps an RGB8 decode's buffer (a 12 MP photo is 36 MB; `to_rgb8` copied it).
    Ok(img.into_rgb8())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_and_guards() {
        let dir = std::env::temp_dir().join(format!("svm-io-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.txt");
        write_atomic(&p, b"hello").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"hello");
        assert!(matches!(
            check_output(&p, &dir.join("x"), false),
            Err(IoError::Exists { .. })
        ));
        assert!(check_output(&p, &dir.join("x"), true).is_ok());
        assert!(matches!(
            check_output(&p, &p, true),
            Err(IoError::WouldOverwriteInput { .. })
        ));
        // No temporary file is left behind.
        let left: Vec<_> = fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        // A write into a missing folder fails cleanly, and the check says so before any work.
        assert!(write_atomic(&dir.join("missing/b.txt"), b"x").is_err());
        assert!(matches!(
            check_output(&dir.join("missing/b.png"), &dir.join("x"), true),
            Err(IoError::MissingFolder { folder, .. }) if folder == dir.join("missing")
        ));
        // A bare file name is in the current folder, which exists.
        assert!(check_output(Path::new("b.png"), &dir.join("x"), true).is_ok());
        assert!(matches!(
            image_format_of(Path::new("a.JPEG")),
            Ok(image::ImageFormat::Jpeg)
        ));
        assert!(matches!(
            image_format_of(Path::new("a.bmp")),
            Err(IoError::UnknownFormat { .. })
        ));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn jpeg_output_decodes_at_the_image_crates_quality() {
        // A gradient with a fine checker: both smooth areas and high frequencies.
        let img = image::RgbImage::from_fn(97, 61, |x, y| {
            let c = ((x * 2 + y) % 256) as u8 ^ if (x + y) % 2 == 0 { 24 } else { 0 };
            image::Rgb([c, (y * 4 % 256) as u8, 255 - c])
        });
        let ours = encode_image(&img, image::ImageFormat::Jpeg).unwrap();
        assert!(jpeg_is_complete(&ours));
        let mut theirs = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut theirs, JPEG_QUALITY)
            .encode_image(&img)
            .unwrap();
        let err = |bytes: &[u8]| {
            let back = image::load_from_memory(bytes).unwrap().to_rgb8();
            assert_eq!(back.dimensions(), img.dimensions());
            let se: f64 = img
                .as_raw()
                .iter()
                .zip(back.as_raw())
                .map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2))
                .sum();
            se / img.as_raw().len() as f64
        };
        let (ours_mse, theirs_mse) = (err(&ours), err(&theirs));
        assert!(
            ours_mse <= 1.1 * theirs_mse,
            "mse {ours_mse} vs the image crate's {theirs_mse}"
        );
        assert!(encode_image(&image::RgbImage::new(70_000, 1), image::ImageFormat::Jpeg).is_err());
    }

    #[test]
    fn image_guards() {
        let p = Path::new("x.png");
        assert!(dimensions_of(p, b"", 100).is_err());
        assert!(dimensions_of(p, b"this is text, not an image", 100).is_err());
        let mut png = Vec::new();
        image::RgbImage::new(20, 10)
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        assert_eq!(dimensions_of(p, &png, 1000).unwrap(), (20, 10));
        assert!(matches!(
            dimensions_of(p, &png, 100),
            Err(IoError::TooLarge { .. })
        ));
        assert!(decode_rgb(p, &png[..png.len() / 2], 1000).is_err());
        let mut jpg = Vec::new();
        image::RgbImage::from_pixel(64, 48, image::Rgb([10, 200, 30]))
            .write_to(
                &mut std::io::Cursor::new(&mut jpg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        assert!(jpeg_is_complete(&jpg));
        assert_eq!(dimensions_of(p, &jpg, 10_000).unwrap(), (64, 48));
        for cut in [jpg.len() - 2, jpg.len() / 2, 10] {
            assert!(!jpeg_is_complete(&jpg[..cut]));
            assert!(dimensions_of(p, &jpg[..cut], 10_000).is_err());
        }
    }
}
