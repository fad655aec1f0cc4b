//! The layer guard (ARCHITECTURE.md): every `crate::…` path in `src/` names a module of the same
//! or a lower layer, the top-level modules import each other without circles, and clap and
//! `CliError` live only in the command line. Reads the sources; builds nothing.
//!
//! Layers, top to bottom: `cli` → `app` → the domain → the foundations. Modules of one layer may
//! use each other as long as no circle forms.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layer of each top-level module (higher imports lower). A new module must be added here.
const LAYERS: &[(&str, u8)] = &[
    ("cli", 4),
    ("app", 3),
    ("calibrate", 2),
    ("composite", 2),
    ("detect", 2),
    ("estimate", 2),
    ("lighting", 2),
    ("overlay", 2),
    ("render", 2),
    ("report", 2),
    ("scene", 2),
    ("scene_export", 2),
    ("study", 2),
    ("verticals", 2),
    ("camera", 1),
    ("color", 1),
    ("io", 1),
    ("objects", 1),
    ("prop", 1),
    ("timing", 1),
    ("torch", 1),
];

/// Names that only the command line may use.
const CLI_ONLY: &[&str] = &["clap::", "CliError"];

fn layer(module: &str) -> Option<u8> {
    LAYERS.iter().find(|(m, _)| *m == module).map(|&(_, l)| l)
}

/// The top-level module a source file belongs to (`src/app/batch/mod.rs` → `app`), or `None`
/// for the crate root files.
fn module_of(rel: &Path) -> Option<String> {
    let first = rel.components().next()?.as_os_str().to_string_lossy();
    let name = first.trim_end_matches(".rs");
    (name != "lib" && name != "main").then(|| name.to_owned())
}

/// The modules named by `crate::NAME` paths in the code (comments skipped).
fn crate_refs(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let code = line.trim_start();
        if code.starts_with("//") {
            continue;
        }
        let code = code.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            // `crate::{a, b}` groups: each name inside the braces.
            if name.is_empty() && after.starts_with('{') {
                let inner = after[1..].split('}').next().unwrap_or("");
                for part in inner.split(',') {
                    let n: String = part
                        .trim()
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect();
                    if !n.is_empty() {
                        out.insert(n);
                    }
                }
            } else if !name.is_empty() {
                out.insert(name);
            }
            rest = after;
        }
    }
    out
}

/// Check a tree of sources (`relative path → text`); the violations, one line each.
fn check(files: &BTreeMap<PathBuf, String>) -> Vec<String> {
    let mut errors = Vec::new();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (rel, text) in files {
        let Some(from) = module_of(rel) else { continue };
        let Some(from_layer) = layer(&from) else {
            errors.push(format!(
                "{}: module `{from}` has no layer in tests/architecture.rs",
                rel.display()
            ));
            continue;
        };
        if from != "cli" {
            for name in CLI_ONLY {
                if text
                    .lines()
                    .any(|l| !l.trim_start().starts_with("//") && l.contains(name))
                {
                    errors.push(format!(
                        "{}: uses `{name}`, which belongs to the command line only",
                        rel.display()
                    ));
                }
            }
        }
        for to in crate_refs(text) {
            if to == from {
                continue;
            }
            match layer(&to) {
                None => errors.push(format!(
                    "{}: `crate::{to}` is not a module with a layer",
                    rel.display()
                )),
                Some(l) if l > from_layer => errors.push(format!(
                    "{}: `{from}` (layer {from_layer}) imports `crate::{to}` from the higher layer {l}",
                    rel.display()
                )),
                Some(_) => {
                    edges.entry(from.clone()).or_default().insert(to);
                }
            }
        }
    }
    if let Some(cycle) = find_cycle(&edges) {
        errors.push(format!("import circle: {}", cycle.join(" → ")));
    }
    errors
}

/// A circle in the module graph, as the list of modules around it (first repeated at the end).
fn find_cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|n| n == node) {
            let mut c = path[i..].to_vec();
            c.push(node.to_owned());
            return Some(c);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_owned());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    for start in edges.keys() {
        if let Some(c) = visit(start, edges, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

fn read_tree(dir: &Path, root: &Path, out: &mut BTreeMap<PathBuf, String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            read_tree(&path, root, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(root).unwrap().to_owned();
            out.insert(rel, std::fs::read_to_string(&path).unwrap());
        }
    }
}

#[test]
fn the_sources_import_only_downward_without_circles() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = BTreeMap::new();
    read_tree(&root, &root, &mut files);
    assert!(files.len() > 40, "read only {} files", files.len());
    let errors = check(&files);
    assert!(
        errors.is_empty(),
        "layer violations:\n{}",
        errors.join("\n")
    );
}

#[test]
fn the_guard_catches_upward_imports_circles_and_clap_below_the_cli() {
    let tree = |files: &[(&str, &str)]| -> BTreeMap<PathBuf, String> {
        files
            .iter()
            .map(|(p, t)| (PathBuf::from(p), (*t).to_owned()))
            .collect()
    };
    // Downward and same-layer imports pass; comments do not count.
    let ok = tree(&[
        ("cli/mod.rs", "use crate::app::Error;\nuse clap::Parser;"),
        ("app/insert.rs", "use crate::{render, scene::Layout};"),
        (
            "composite.rs",
            "use crate::render::Frame;\n/// See [`crate::app`].",
        ),
        ("render/mesh.rs", "use crate::color::srgb_to_linear;"),
    ]);
    assert_eq!(check(&ok), Vec::<String>::new());
    // A foundation reaching up into the use cases.
    let up = tree(&[("camera.rs", "fn f() -> crate::app::Result<()> { Ok(()) }")]);
    let e = check(&up);
    assert!(e.len() == 1 && e[0].contains("higher layer"), "{e:?}");
    // Inside a brace group too.
    let up = tree(&[("scene.rs", "use crate::{camera, cli::CliError};")]);
    assert!(check(&up).iter().any(|e| e.contains("higher layer")));
    // A circle between two domain modules.
    let circle = tree(&[
        ("render/mod.rs", "use crate::composite::x;"),
        ("composite.rs", "use crate::render::Frame;"),
    ]);
    let e = check(&circle);
    assert!(e.iter().any(|e| e.contains("import circle")), "{e:?}");
    // clap below the command line, and a module without a layer.
    let misplaced = tree(&[
        ("app/batch/mod.rs", "#[derive(clap::Args)]"),
        ("gui.rs", ""),
    ]);
    let e = check(&misplaced);
    assert!(e.iter().any(|e| e.contains("command line only")), "{e:?}");
    assert!(e.iter().any(|e| e.contains("no layer")), "{e:?}");
}

/// The dependency names of a `[dependencies]` table of a manifest.
fn dependency_names(manifest: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut inside = false;
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            inside = line == "[dependencies]";
            continue;
        }
        if inside && !line.starts_with('#') {
            if let Some((name, _)) = line.split_once('=') {
                out.insert(name.trim().to_owned());
            }
        }
    }
    out
}

/// The libtorch plugin (`torch/`) compiles the same sources, so it needs every dependency the
/// library has (a dependency added to one manifest only breaks the other build).
#[test]
fn the_plugin_has_every_dependency_of_the_library() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| std::fs::read_to_string(root.join(p)).unwrap();
    let lib = dependency_names(&read("Cargo.toml"));
    let plugin = dependency_names(&read("torch/Cargo.toml"));
    assert!(
        lib.contains("image") && plugin.contains("tch"),
        "{lib:?} {plugin:?}"
    );
    let missing: Vec<&String> = lib
        .iter()
        .filter(|d| *d != "svm-insert-torch" && !plugin.contains(*d))
        .collect();
    assert!(missing.is_empty(), "torch/Cargo.toml lacks {missing:?}");
}
