//! Regression tests from fuzzing (`fuzz/`, `tools/fuzz.sh`): every input a fuzz target crashed
//! on is kept under `tests/fuzz_regressions/TARGET/` and run here through the same code the
//! target runs (`fuzz/fuzz_targets/common.rs`, included below), without the fuzzer. The seed
//! corpora are checked too: every seed must load or parse, so the fuzzers start from valid files.

use std::path::{Path, PathBuf};

use svm_insert::prop::Prop;

#[path = "../fuzz/fuzz_targets/common.rs"]
#[allow(dead_code)]
mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The files in `dir` (none when it does not exist), sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The name the prop targets give the main file, by target.
fn main_name(target: &str) -> &'static str {
    match target {
        "gltf" => "model.gltf",
        "glb" => "model.glb",
        _ => "model.obj",
    }
}

/// Runs `target`'s code on `data` (panics, as the fuzz target would crash, on a bug).
fn run_target(target: &str, data: &[u8]) {
    match target {
        "gltf" | "glb" | "obj" => common::load_and_use(data, main_name(target)),
        "objects" => common::objects(data),
        "manifest" => common::manifest(data),
        other => panic!("unknown fuzz target {other}"),
    }
}

const TARGETS: [&str; 5] = ["gltf", "glb", "obj", "objects", "manifest"];

#[test]
fn prop_seeds_load_and_are_usable() {
    let mut n = 0;
    for target in ["gltf", "glb", "obj"] {
        let seeds = files(&root().join("fuzz/corpus").join(target));
        assert!(!seeds.is_empty(), "no seeds for {target}");
        for seed in seeds {
            let data = std::fs::read(&seed).unwrap();
            let folder = common::folder(&data, main_name(target));
            let prop = Prop::load_from_memory(main_name(target), &folder)
                .unwrap_or_else(|e| panic!("{}: {e}", seed.display()));
            assert!(prop.bounds().is_some(), "{}", seed.display());
            n += 1;
        }
    }
    assert!(n >= 10, "{n} prop seeds");
}

#[test]
fn objects_and_manifest_seeds_parse() {
    let (w, h) = common::OBJECTS_IMAGE;
    for seed in files(&root().join("fuzz/corpus/objects")) {
        let text = std::fs::read_to_string(&seed).unwrap();
        let objects = svm_insert::objects::parse_objects(&text, w, h)
            .unwrap_or_else(|e| panic!("{}: {e}", seed.display()));
        assert!(!objects.is_empty(), "{}", seed.display());
    }
    for seed in files(&root().join("fuzz/corpus/manifest")) {
        let data = std::fs::read(&seed).unwrap();
        let text = std::str::from_utf8(&data[1..]).unwrap();
        let mut rows = Vec::new();
        if data[0] % 2 == 0 {
            svm_insert::app::batch::manifest::parse_jsonl(text, Path::new("m.jsonl"), &mut rows);
        } else {
            svm_insert::app::batch::manifest::parse_csv(text, Path::new("m.csv"), &mut rows)
                .unwrap();
        }
        assert!(!rows.is_empty(), "{}", seed.display());
        for r in &rows {
            assert!(r.error.is_none(), "{}: {:?}", seed.display(), r.error);
        }
    }
}

#[test]
fn in_memory_loading_keeps_the_reference_checks() {
    // A glTF whose buffer climbs out of its folder is refused, even though the in-memory folder
    // holds a file of that name (the `..` is dropped when it is stored).
    let seed = std::fs::read(root().join("fuzz/corpus/gltf/chair.gltf")).unwrap();
    let text = String::from_utf8_lossy(&seed).replace("\"model.bin\"", "\"../model.bin\"");
    let folder = common::folder(text.as_bytes(), "model.gltf");
    let err = Prop::load_from_memory("model.gltf", &folder).unwrap_err();
    assert!(err.to_string().contains("refusing to follow"), "{err}");
}

/// Every crash input found by the fuzzers, through its target's code: no panic.
#[test]
fn fuzz_crash_inputs_do_not_panic() {
    let mut n = 0;
    for target in TARGETS {
        for input in files(&root().join("tests/fuzz_regressions").join(target)) {
            let data = std::fs::read(&input).unwrap();
            let r = std::panic::catch_unwind(|| run_target(target, &data));
            assert!(r.is_ok(), "{target}: {} panics", input.display());
            n += 1;
        }
    }
    eprintln!("{n} fuzz regression inputs");
}

/// The crash inputs of the prop targets are refused with a one-line loader error, by name.
fn refused(target: &str, file: &str, needle: &str) {
    let data = std::fs::read(
        root()
            .join("tests/fuzz_regressions")
            .join(target)
            .join(file),
    )
    .unwrap();
    let folder = common::folder(&data, main_name(target));
    let err = Prop::load_from_memory(main_name(target), &folder)
        .unwrap_err()
        .to_string();
    assert!(err.contains(needle), "{file}: {err}");
    assert_eq!(err.lines().count(), 1, "{file}: {err}");
}

#[test]
fn gltf_position_accessor_out_of_range_is_an_error_not_a_panic() {
    // gltf-json 1.4.1's validation indexed the POSITION accessor unchecked (mesh.rs:151).
    for file in [
        "position-accessor-out-of-range-1.gltf",
        "position-accessor-out-of-range-2.gltf",
    ] {
        refused("gltf", file, "invalid glTF");
    }
    // The same in a GLB: the JSON chunk of a minimal GLB names accessor 5 of none.
    let json =
        br#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":5}}]}]}"#;
    let mut glb = Vec::new();
    let total = 12 + 8 + json.len() as u32;
    for v in [0x4654_6C67u32, 2, total, json.len() as u32, 0x4E4F_534A] {
        glb.extend_from_slice(&v.to_le_bytes());
    }
    glb.extend_from_slice(json);
    let mut folder = svm_insert::prop::MemoryFolder::new();
    folder.insert("model.glb", glb);
    let err = Prop::load_from_memory("model.glb", &folder)
        .unwrap_err()
        .to_string();
    assert!(err.contains("invalid glTF"), "{err}");
    assert!(
        err.contains("meshes[0].primitives[0].attributes[\"POSITION\"]"),
        "{err}"
    );
}

#[test]
fn gltf_image_without_source_or_mime_type_is_an_error_not_a_panic() {
    // gltf 1.4.1's Image::source unwrapped `uri`, and `mimeType` when a bufferView is given.
    refused("gltf", "image-without-uri.gltf", "images[0].uri");
    let seed = std::fs::read(root().join("fuzz/corpus/gltf/triangle-texture.gltf")).unwrap();
    let text = String::from_utf8_lossy(&seed);
    for (image, needle) in [
        (r#"{"name":"x"}"#, "images[0].uri"),
        (r#"{"bufferView":0}"#, "images[0].mimeType"),
        (
            r#"{"bufferView":0,"uri":"tex/t.png"}"#,
            "images[0].mimeType",
        ),
    ] {
        let t = text.replace(r#"{"uri":"tex/t.png"}"#, image);
        assert_ne!(t, text);
        let folder = common::folder(t.as_bytes(), "model.gltf");
        let err = Prop::load_from_memory("model.gltf", &folder)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("invalid glTF") && err.contains(needle),
            "{image}: {err}"
        );
    }
}

#[test]
fn props_whose_extent_overflows_are_refused_at_load() {
    // Finite coordinates near ±f32::MAX give an infinite size: such a prop loaded but could not
    // be placed (the fuzz targets' placement check caught it); now loading refuses it.
    let mut folder = svm_insert::prop::MemoryFolder::new();
    folder.insert(
        "model.obj",
        b"v 0 -3e38 0\nv 1 3e38 0\nv 0 0 1\nf 1 2 3\n".to_vec(),
    );
    let err = Prop::load_from_memory("model.obj", &folder)
        .unwrap_err()
        .to_string();
    assert!(err.contains("extent is not finite"), "{err}");
    // The same prop at a sane scale loads.
    folder.insert(
        "model.obj",
        b"v 0 -3 0\nv 1 3 0\nv 0 0 1\nf 1 2 3\n".to_vec(),
    );
    assert!(Prop::load_from_memory("model.obj", &folder).is_ok());
}

#[test]
fn glb_header_length_below_the_header_size_is_an_error_not_an_overflow() {
    // gltf 1.4.1 computed `header.length - 12` unchecked (binary.rs:252): an overflow panic in
    // builds with overflow checks (tests, fuzzing), a huge bogus length otherwise.
    refused(
        "glb",
        "header-length-below-12.glb",
        "invalid GLB: the header declares",
    );
    for declared in [0u32, 11] {
        let mut glb = b"glTF".to_vec();
        glb.extend_from_slice(&2u32.to_le_bytes());
        glb.extend_from_slice(&declared.to_le_bytes());
        glb.extend_from_slice(&[0; 20]);
        let mut folder = svm_insert::prop::MemoryFolder::new();
        folder.insert("model.glb", glb);
        let err = Prop::load_from_memory("model.glb", &folder)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(&format!("total length of {declared} bytes")),
            "{err}"
        );
    }
}

#[test]
fn mtl_colour_with_fewer_than_three_values_is_an_error_not_a_panic() {
    // tobj 4.0.5 converted Ka/Kd/Ks/Ke values to [f32; 3] with an unwrap (lib.rs:783).
    refused("obj", "mtl-kd-short.obj", "needs three numbers");
    for (line, ok) in [
        ("Kd 0.5", false),
        ("Ka", false),
        ("  Ks 1 1\r", false),
        ("Ke 1 1 1", true),
        ("Kd 0.1 0.2 0.3 0.4", true),
    ] {
        let mut folder = svm_insert::prop::MemoryFolder::new();
        folder.insert(
            "model.obj",
            b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n".to_vec(),
        );
        folder.insert("m.mtl", format!("newmtl x\n{line}\n").into_bytes());
        let r = Prop::load_from_memory("model.obj", &folder);
        match (r, ok) {
            (Ok(_), true) => {}
            (Err(e), false) => {
                let e = e.to_string();
                assert!(
                    e.contains("m.mtl: line 2:") && e.contains("needs three"),
                    "{line}: {e}"
                );
            }
            (r, _) => panic!("{line:?}: {r:?}"),
        }
    }
}
