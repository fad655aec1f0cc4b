//! Helpers shared by the integration tests (each test file has `mod common;`).
#![allow(dead_code)] // each test binary uses only some of them

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `svm-insert` binary under test.
pub fn bin() -> Command {
    Command::new(bin_path())
}

/// Path of the `svm-insert` binary under test.
pub fn bin_path() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_svm-insert"))
}

/// The repository root (shipped assets are below it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The main command on `photo` with the people of `objects`, standing the prop file `prop` at
/// `height` metres (the caller adds the output and the rest).
pub fn insert_command(photo: &Path, objects: &Path, prop: &Path, height: &str) -> Command {
    let mut c = bin();
    c.arg(photo)
        .arg("--objects")
        .arg(objects)
        .arg("--prop")
        .arg(prop)
        .args(["--height", height]);
    c
}

/// Writes `DIR/objects.json`: one person per box `[x0, y0, x1, y1]` (pixels); returns its path.
pub fn write_people(dir: &Path, boxes: impl IntoIterator<Item = [f64; 4]>) -> PathBuf {
    let objects: Vec<serde_json::Value> = boxes
        .into_iter()
        .map(|b| serde_json::json!({"class": "person", "bbox": b}))
        .collect();
    let path = dir.join("objects.json");
    std::fs::write(&path, serde_json::to_string(&objects).unwrap()).unwrap();
    path
}

/// A fresh, empty scratch folder for one test, under cargo's per-target scratch folder
/// (`CARGO_TARGET_TMPDIR`). The name is fixed, so each run empties the previous run's folder
/// instead of leaving one more behind (the names are unique across the test binaries).
pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("svm-insert-test-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Asserts that a finished command succeeded, showing its stderr when it did not.
#[track_caller]
pub fn assert_ok(out: &std::process::Output) {
    assert_ok_for("", out);
}

/// [`assert_ok`] with a label (the case of a loop) in front of the stderr.
#[track_caller]
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn assert_ok_for(label: &str, out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{label}{}{}",
        if label.is_empty() { "" } else { ": " },
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The committed test photos with their hand annotations (`annotations.json`).
pub fn test_photos_dir() -> PathBuf {
    root().join("assets/test/photos")
}

/// The `bbox` `[x1, y1, x2, y2]` of an object of `annotations.json`.
pub fn annotation_bbox(v: &serde_json::Value) -> [f64; 4] {
    let a: Vec<f64> = v["bbox"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    [a[0], a[1], a[2], a[3]]
}

/// The annotated test photos: (file name, its entry of `annotations.json`, the decoded photo).
pub fn annotated_test_photos() -> Vec<(String, serde_json::Value, image::RgbImage)> {
    let text = std::fs::read_to_string(test_photos_dir().join("annotations.json")).unwrap();
    let ann: serde_json::Value = serde_json::from_str(&text).unwrap();
    ann.as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| k.ends_with(".jpg"))
        .map(|(name, a)| {
            let img = image::open(test_photos_dir().join(name)).unwrap().to_rgb8();
            (name.clone(), a.clone(), img)
        })
        .collect()
}

/// A little-endian TIFF/EXIF block with IFD0 (Orientation, ExifIFD pointer) and an Exif IFD.
pub fn exif_app1(orientation: u16, exif_tags: &[(u16, u16, Vec<u32>)]) -> Vec<u8> {
    // Entry: tag, type (3 SHORT, 4 LONG, 5 RATIONAL), values (RATIONAL as num, den pairs).
    let mut ifd0 = vec![(0x0112u16, 3u16, vec![orientation as u32])];
    let ifd0_len = 2 + 12 * 2 + 4;
    let exif_off = 8 + ifd0_len;
    ifd0.push((0x8769, 4, vec![exif_off as u32]));
    let mut out = b"II*\0".to_vec();
    out.extend_from_slice(&8u32.to_le_bytes());
    let write_ifd = |out: &mut Vec<u8>, entries: &[(u16, u16, Vec<u32>)], start: usize| {
        let n = entries.len();
        let mut data_off = start + 2 + 12 * n + 4;
        let mut data = Vec::new();
        out.extend_from_slice(&(n as u16).to_le_bytes());
        for (tag, ty, vals) in entries {
            out.extend_from_slice(&tag.to_le_bytes());
            out.extend_from_slice(&ty.to_le_bytes());
            let count = if *ty == 5 { vals.len() / 2 } else { vals.len() };
            out.extend_from_slice(&(count as u32).to_le_bytes());
            match ty {
                3 => {
                    out.extend_from_slice(&(vals[0] as u16).to_le_bytes());
                    out.extend_from_slice(&[0, 0]);
                }
                4 => out.extend_from_slice(&vals[0].to_le_bytes()),
                _ => {
                    out.extend_from_slice(&(data_off as u32).to_le_bytes());
                    for v in vals {
                        data.extend_from_slice(&v.to_le_bytes());
                    }
                    data_off += 4 * vals.len();
                }
            }
        }
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&data);
    };
    write_ifd(&mut out, &ifd0, 8);
    assert_eq!(out.len(), exif_off);
    write_ifd(&mut out, exif_tags, exif_off);
    let mut app1 = vec![0xFF, 0xE1];
    let len = (2 + 6 + out.len()) as u16;
    app1.extend_from_slice(&len.to_be_bytes());
    app1.extend_from_slice(b"Exif\0\0");
    app1.extend_from_slice(&out);
    app1
}

pub fn jpeg_with_exif(img: &image::DynamicImage, app1: Option<Vec<u8>>) -> Vec<u8> {
    let mut jpg = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 95);
    img.write_with_encoder(enc).unwrap();
    match app1 {
        // Insert right after SOI (FF D8).
        Some(a) => [&jpg[..2], &a[..], &jpg[2..]].concat(),
        None => jpg,
    }
}
