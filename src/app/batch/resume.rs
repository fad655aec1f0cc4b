//! Resuming a batch: which outputs are complete, default output names, leftovers of interrupted
//! writes.
//!
//! # Conventions
//! An output is complete when its header reads and it ends with its format's end marker; an
//! interrupted atomic write leaves `.NAME.tmp-PID` beside the output ([`crate::io`]).

use std::path::{Path, PathBuf};

use super::OutputFormat;

/// PNG files end with the IEND chunk: length 0, type `IEND`, CRC `AE 42 60 82` (PNG spec §11.2.5).
const PNG_TRAILER: [u8; 8] = [0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82];
/// JPEG files end with the EOI marker `FF D9` (ITU T.81 §B.2.1).
const JPEG_TRAILER: [u8; 2] = [0xFF, 0xD9];

/// Whether `path` holds a complete image: a readable header and the format's end marker.
pub fn output_is_complete(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(reader) = image::ImageReader::open(path).and_then(|r| r.with_guessed_format()) else {
        return false;
    };
    let format = reader.format();
    if reader.into_dimensions().is_err() {
        return false;
    }
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; 8];
    if f.seek(SeekFrom::End(-8)).is_err() || f.read_exact(&mut tail).is_err() {
        return false;
    }
    match format {
        Some(image::ImageFormat::Png) => tail == PNG_TRAILER,
        Some(image::ImageFormat::Jpeg) => tail[6..] == JPEG_TRAILER,
        _ => false,
    }
}

/// Remove leftovers of interrupted atomic writes of `output` (`.NAME.tmp-PID`).
pub(super) fn remove_stale_temps(output: &Path) {
    let dir = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    let Some(name) = output.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// The default output name of a photo: `STEM.svm.png` (or `.jpg`).
pub(super) fn default_name(photo: &Path, format: OutputFormat) -> PathBuf {
    let stem = photo
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "photo".into());
    let ext = match format {
        OutputFormat::Png => "png",
        OutputFormat::Jpg => "jpg",
    };
    PathBuf::from(format!("{stem}.svm.{ext}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn completeness_check() {
        let dir = std::env::temp_dir().join(format!("svm-batch-complete-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = image::RgbImage::from_pixel(16, 8, image::Rgb([10, 200, 30]));
        for ext in ["png", "jpg"] {
            let p = dir.join(format!("a.{ext}"));
            img.save(&p).unwrap();
            assert!(output_is_complete(&p), "{ext}");
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
            assert!(!output_is_complete(&p), "truncated {ext}");
        }
        assert!(!output_is_complete(&dir.join("missing.png")));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
