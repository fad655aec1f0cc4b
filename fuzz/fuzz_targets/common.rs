//! What the fuzz targets run (shared with the regression tests in `tests/fuzz_regressions.rs`,
//! which include this file), and the multi-file input format of the prop targets.
//!
//! An input is the main file's bytes, then any number of extra files, each introduced by
//! [`FILE_MARKER`] followed by its name and a newline: `MAIN\n--file:NAME\nBYTES\n--file:…`.
//! The files go into a [`MemoryFolder`] beside the main file, so buffers, materials and textures
//! are resolved without touching the disk (and references that leave the folder are refused by
//! the same checks as on disk).

use std::path::Path;

use svm_insert::app::batch::manifest::{parse_csv, parse_jsonl};
use svm_insert::objects::parse_objects;
use svm_insert::prop::{MemoryFolder, Prop, PropScale};

/// Image size the objects target checks boxes against (a 12 MP photo).
pub const OBJECTS_IMAGE: (f64, f64) = (4000.0, 3000.0);

/// Introduces an extra file in a fuzz input.
pub const FILE_MARKER: &[u8] = b"\n--file:";

/// Splits an input into the main file and a folder holding the main file (as `main_name`) and
/// the extra files.
pub fn folder(data: &[u8], main_name: &str) -> MemoryFolder {
    let mut parts = split(data, FILE_MARKER).into_iter();
    let mut folder = MemoryFolder::new();
    folder.insert(main_name, parts.next().unwrap_or_default().to_vec());
    for part in parts {
        let (name, bytes) = match part.iter().position(|&b| b == b'\n') {
            Some(nl) => (&part[..nl], &part[nl + 1..]),
            None => (part, &[][..]),
        };
        let name = String::from_utf8_lossy(name);
        if !name.is_empty() {
            folder.insert(name.as_ref(), bytes.to_vec());
        }
    }
    folder
}

fn split<'a>(data: &'a [u8], sep: &[u8]) -> Vec<&'a [u8]> {
    let mut out = Vec::new();
    let mut rest = data;
    while let Some(at) = rest.windows(sep.len()).position(|w| w == sep) {
        out.push(&rest[..at]);
        rest = &rest[at + sep.len()..];
    }
    out.push(rest);
    out
}

/// Loads `main_name` from the input's folder and, when it loads, uses it the way the pipeline
/// does (bounds, placement matrix), so a prop that loads but breaks later is found too.
pub fn load_and_use(data: &[u8], main_name: &str) {
    let folder = folder(data, main_name);
    if let Ok(prop) = Prop::load_from_memory(main_name, &folder) {
        // `load` promises a valid prop: bounds exist and it can be stood at 1 m.
        let bounds = prop.bounds();
        assert!(bounds.is_some(), "a loaded prop has bounds");
        let m = prop.model_matrix(PropScale::Height(1.0), 0.6, glam_vec2());
        assert!(m.is_ok(), "a loaded prop can be placed: {m:?}");
        let _ = prop.model_matrix(PropScale::Native, -2.0, glam_vec2());
    }
}

fn glam_vec2() -> glam::Vec2 {
    glam::Vec2::new(0.5, -3.0)
}

/// The objects target: the input is an objects file's text (plain list or COCO), parsed against
/// an [`OBJECTS_IMAGE`]-sized image; every object it returns must pass its own validation.
pub fn objects(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (w, h) = OBJECTS_IMAGE;
    if let Ok(objects) = parse_objects(text, w, h) {
        for o in &objects {
            assert!(
                o.validate(w, h).is_ok(),
                "parsed object fails validation: {o:?}"
            );
        }
    }
}

/// The manifest target: the first byte picks the format (even: JSON Lines, odd: CSV), the rest
/// is the manifest's text. Every row read without an error is turned into the main command's
/// arguments, as the batch does.
pub fn manifest(data: &[u8]) {
    let Some((&format, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let mut rows = Vec::new();
    if format % 2 == 0 {
        parse_jsonl(text, Path::new("dir/manifest.jsonl"), &mut rows);
    } else if parse_csv(text, Path::new("dir/manifest.csv"), &mut rows).is_err() {
        return;
    }
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row.index, i, "rows are numbered in order");
        if row.error.is_none() {
            let _ = row
                .settings
                .to_insert_options(&row.photo, Path::new("out/x.svm.png"));
        }
    }
}
