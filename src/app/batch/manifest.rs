//! Batch inputs: manifests (JSON Lines, CSV), photo globs and single photos, as rows.
//!
//! # Conventions
//! A manifest row names `photo` (required), optionally `output`, `id`, and any setting of
//! [`super::settings::KEYS`] (`prop`, `height`, `objects`, `pitch`, `at`, `sun-elevation`, `yaw`, …;
//! `_` may stand for `-`). Relative paths in a manifest are relative to the manifest's folder,
//! except `output`, which is relative to the batch's output folder. In CSV, a header row names the
//! columns, empty cells are unset, and `at`/`prior` take several values separated by `;`. In JSON
//! Lines, each non-blank line not starting with `#` is an object; numbers are accepted for numeric
//! settings and `at` may be a list of `[x, y]`. Photos given directly (or by a glob) use the
//! objects file `STEM.objects.json` beside the photo when there is one. Rows are numbered from 0
//! in input order; the numbering decides sharding.

use std::path::{Path, PathBuf};

use thiserror::Error;

use super::settings::{normalise_key, Settings};

/// Errors that stop a whole input (a single bad row is reported instead).
#[derive(Debug, Error)]
pub enum ManifestError {
    #[error("{path}: {why}")]
    Unreadable { path: PathBuf, why: String },
    #[error("{path}: {why}")]
    Invalid { path: PathBuf, why: String },
    #[error("{pattern}: bad glob pattern: {why}")]
    Glob { pattern: String, why: String },
    #[error("{pattern}: no file matches")]
    NoMatch { pattern: String },
}

/// One row of work (or a row that could not be read, with its error).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// 0-based, over all inputs in order.
    pub index: usize,
    /// Where it came from: `FILE:LINE` or the photo path.
    pub source: String,
    pub id: Option<String>,
    pub photo: PathBuf,
    /// As given (relative to the output folder when relative); `None`: the default name.
    pub output: Option<PathBuf>,
    pub settings: Settings,
    /// Why this row cannot run (a bad manifest line); reported as a failed row.
    pub error: Option<String>,
}

/// Sidecar objects file of a photo: `STEM.objects.json` in the same folder.
pub fn sidecar_objects(photo: &Path) -> PathBuf {
    let stem = photo
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    photo.with_file_name(format!("{stem}.objects.json"))
}

fn has_glob_chars(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// Read all inputs into rows.
pub fn read_inputs(inputs: &[String]) -> Result<Vec<Row>, ManifestError> {
    let mut rows = Vec::new();
    for input in inputs {
        let lower = input.to_ascii_lowercase();
        if lower.ends_with(".jsonl") || lower.ends_with(".ndjson") {
            let path = PathBuf::from(input);
            let text = read(&path)?;
            parse_jsonl(&text, &path, &mut rows);
        } else if lower.ends_with(".csv") {
            let path = PathBuf::from(input);
            let text = read(&path)?;
            parse_csv(&text, &path, &mut rows)?;
        } else if has_glob_chars(input) {
            let paths = glob::glob(input).map_err(|e| ManifestError::Glob {
                pattern: input.clone(),
                why: e.to_string(),
            })?;
            let mut found: Vec<PathBuf> = paths
                .filter_map(Result::ok)
                .filter(|p| p.is_file())
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(ManifestError::NoMatch {
                    pattern: input.clone(),
                });
            }
            for p in found {
                push_photo(&mut rows, p);
            }
        } else {
            push_photo(&mut rows, PathBuf::from(input));
        }
    }
    Ok(rows)
}

fn read(path: &Path) -> Result<String, ManifestError> {
    std::fs::read_to_string(path).map_err(|e| ManifestError::Unreadable {
        path: path.to_owned(),
        why: e.to_string(),
    })
}

fn push_photo(rows: &mut Vec<Row>, photo: PathBuf) {
    let mut settings = Settings::new();
    let side = sidecar_objects(&photo);
    if side.is_file() {
        // `objects` is a known key: this cannot fail.
        let _ = settings.set("objects", &side.to_string_lossy());
    }
    rows.push(Row {
        index: rows.len(),
        source: photo.display().to_string(),
        id: None,
        photo,
        output: None,
        settings,
        error: None,
    });
}

fn base_dir(manifest: &Path) -> PathBuf {
    match manifest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    }
}

/// Build a row from `(key, values)` cells.
fn row_from_cells(
    index: usize,
    source: String,
    dir: &Path,
    cells: Vec<(String, Vec<String>)>,
) -> Row {
    let mut row = Row {
        index,
        source,
        id: None,
        photo: PathBuf::new(),
        output: None,
        settings: Settings::new(),
        error: None,
    };
    let mut errors = Vec::new();
    for (key, values) in cells {
        let k = key.trim().to_ascii_lowercase().replace('_', "-");
        match k.as_str() {
            "photo" | "image" => {
                if let Some(v) = values.first() {
                    row.photo = dir.join(v);
                }
            }
            "output" => row.output = values.first().map(PathBuf::from),
            "id" => row.id = values.first().cloned(),
            _ => match normalise_key(&k) {
                Ok(k) => {
                    for v in values {
                        if let Err(e) = row.settings.set(&k, &v) {
                            errors.push(e);
                        }
                    }
                }
                Err(e) => errors.push(e),
            },
        }
    }
    row.settings.resolve_paths(dir);
    if row.photo.as_os_str().is_empty() {
        errors.push("no photo given (column/field `photo`)".into());
    }
    if !errors.is_empty() {
        row.error = Some(format!("{}: {}", row.source, errors.join("; ")));
    }
    row
}

fn json_value_text(v: &serde_json::Value) -> Option<String> {
    match v {
        serde_json::Value::Null => None,
        serde_json::Value::String(s) => Some(s.clone()),
        serde_json::Value::Number(n) => Some(n.to_string()),
        serde_json::Value::Bool(b) => Some(b.to_string()),
        serde_json::Value::Array(a) => Some(
            a.iter()
                .filter_map(json_value_text)
                .collect::<Vec<_>>()
                .join(","),
        ),
        serde_json::Value::Object(_) => Some(v.to_string()),
    }
}

/// Parse a JSON Lines manifest; a bad line becomes a row with an error.
pub fn parse_jsonl(text: &str, path: &Path, rows: &mut Vec<Row>) {
    let dir = base_dir(path);
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let source = format!("{}:{}", path.display(), n + 1);
        let index = rows.len();
        let value: serde_json::Value = match serde_json::from_str(line) {
            Ok(v) => v,
            Err(e) => {
                rows.push(bad_row(index, source, format!("not JSON: {e}")));
                continue;
            }
        };
        let Some(obj) = value.as_object() else {
            rows.push(bad_row(index, source, "expected a JSON object".into()));
            continue;
        };
        let mut cells = Vec::new();
        for (k, v) in obj {
            let nk = k.to_ascii_lowercase().replace('_', "-");
            let values: Vec<String> = match v {
                // `at: [[x, y], …]` and `prior: ["person=1.7,0.09", …]`: several values.
                serde_json::Value::Array(a)
                    if (nk == "at" && a.iter().all(|p| p.is_array() || p.is_string()))
                        || nk == "prior" =>
                {
                    a.iter().filter_map(json_value_text).collect()
                }
                other => json_value_text(other).into_iter().collect(),
            };
            cells.push((k.clone(), values));
        }
        rows.push(row_from_cells(index, source, &dir, cells));
    }
}

fn bad_row(index: usize, source: String, why: String) -> Row {
    Row {
        index,
        error: Some(format!("{source}: {why}")),
        source,
        id: None,
        photo: PathBuf::new(),
        output: None,
        settings: Settings::new(),
    }
}

/// Parse a CSV manifest (with a header row); a bad record becomes a row with an error.
pub fn parse_csv(text: &str, path: &Path, rows: &mut Vec<Row>) -> Result<(), ManifestError> {
    let dir = base_dir(path);
    let mut reader = csv::ReaderBuilder::new()
        .flexible(false)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| ManifestError::Invalid {
            path: path.to_owned(),
            why: format!("bad header row: {e}"),
        })?
        .clone();
    if !headers
        .iter()
        .any(|h| h.eq_ignore_ascii_case("photo") || h.eq_ignore_ascii_case("image"))
    {
        return Err(ManifestError::Invalid {
            path: path.to_owned(),
            why: "the header row has no `photo` column".into(),
        });
    }
    for rec in reader.records() {
        let index = rows.len();
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                let line = e.position().map(|p| p.line()).unwrap_or(0);
                rows.push(bad_row(
                    index,
                    format!("{}:{line}", path.display()),
                    e.to_string(),
                ));
                continue;
            }
        };
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let source = format!("{}:{line}", path.display());
        let mut cells = Vec::new();
        for (h, v) in headers.iter().zip(rec.iter()) {
            if v.is_empty() {
                continue;
            }
            let nk = h.to_ascii_lowercase().replace('_', "-");
            let values: Vec<String> = if nk == "at" || nk == "prior" {
                v.split(';')
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .map(String::from)
                    .collect()
            } else {
                vec![v.to_owned()]
            };
            cells.push((h.to_owned(), values));
        }
        rows.push(row_from_cells(index, source, &dir, cells));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jsonl_rows_and_bad_lines() {
        let text = r#"
# a comment
{"photo": "a.jpg", "prop": "chair.glb", "height": 1.0, "at": [[10, 20], [30, 40]], "sun_elevation": 30}
not json
{"photo": "b.jpg", "colour": "red"}
{"prop": "x.glb"}
{"photo": "/abs/c.jpg", "output": "c.png", "id": "c", "pitch": -5}
"#;
        let mut rows = Vec::new();
        parse_jsonl(text, Path::new("dir/m.jsonl"), &mut rows);
        assert_eq!(rows.len(), 5);
        let r = &rows[0];
        assert_eq!(r.photo, Path::new("dir/a.jpg"));
        assert_eq!(r.settings.get("prop"), Some("dir/chair.glb"));
        assert_eq!(r.settings.get("height"), Some("1.0"));
        assert_eq!(r.settings.get("sun-elevation"), Some("30"));
        let ats: Vec<&str> = r
            .settings
            .pairs()
            .iter()
            .filter(|(k, _)| k == "at")
            .map(|(_, v)| v.as_str())
            .collect();
        assert_eq!(ats, vec!["10,20", "30,40"]);
        assert!(r.error.is_none());
        assert!(rows[1].error.as_deref().unwrap().contains("m.jsonl:4"));
        assert!(rows[2].error.as_deref().unwrap().contains("colour"));
        assert!(rows[3].error.as_deref().unwrap().contains("photo"));
        assert_eq!(rows[4].photo, Path::new("/abs/c.jpg"));
        assert_eq!(rows[4].output.as_deref(), Some(Path::new("c.png")));
        assert_eq!(rows[4].id.as_deref(), Some("c"));
        assert_eq!(rows[4].settings.get("pitch"), Some("-5"));
        assert_eq!(
            rows.iter().map(|r| r.index).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
    }

    #[test]
    fn csv_rows() {
        let text = "photo,prop,height,at,sun_azimuth,output\n\
                    a.jpg,chair.glb,1.0,,,\n\
                    b.jpg,,native,\"10,20;30,40\",-90,b.jpg\n\
                    c.jpg,x.glb\n";
        let mut rows = Vec::new();
        parse_csv(text, Path::new("m.csv"), &mut rows).unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[0].photo, Path::new("./a.jpg"));
        assert_eq!(rows[0].settings.get("prop"), Some("./chair.glb"));
        assert_eq!(rows[0].settings.get("at"), None);
        assert_eq!(rows[1].settings.get("sun-azimuth"), Some("-90"));
        assert_eq!(
            rows[1]
                .settings
                .pairs()
                .iter()
                .filter(|(k, _)| k == "at")
                .count(),
            2
        );
        assert_eq!(rows[1].output.as_deref(), Some(Path::new("b.jpg")));
        // A short record is a bad row, not a failed manifest.
        assert!(rows[2].error.is_some());
        let mut rows = Vec::new();
        assert!(parse_csv("prop,height\nx,1\n", Path::new("m.csv"), &mut rows).is_err());
    }
}
