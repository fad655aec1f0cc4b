//! Per-row settings: main-command options as `KEY=VALUE` pairs, turned into [`InsertOptions`] by
//! the value parsers the command line uses too ([`crate::app::options`]), so every value is
//! checked exactly as on the command line.
//!
//! # Conventions
//! A key is a main-command option's long name without the dashes (`sun-elevation`; `_` is read as
//! `-`); values are as on the command line (degrees, metres). `at` and `prior` may repeat; for the
//! other keys the last value wins. `camera-height=xS` (e.g. `x0.8`) is not a known height but a
//! factor on the estimated one (a perturbation for studies).

use std::path::Path;

use crate::app::insert::JobOptions;
use crate::app::options::InsertOptions;

/// Keys accepted in manifests, `--set` and study settings.
pub const KEYS: [&str; 23] = [
    "prop",
    "height",
    "yaw",
    "place",
    "at",
    "sun-elevation",
    "sun-azimuth",
    "sun-from-shadow",
    "shadow-softness",
    "objects",
    "horizon-y",
    "pitch",
    "roll",
    "vfov",
    "focal-px",
    "focal-35mm",
    "principal-point",
    "camera-height",
    "method",
    "prior",
    "max-pixels",
    "layers",
    "export-scene",
];

/// Keys that may be given more than once.
const MULTI_KEYS: [&str; 2] = ["at", "prior"];

/// Keys whose values are paths (resolved against a manifest's folder).
pub const PATH_KEYS: [&str; 4] = ["prop", "objects", "layers", "export-scene"];

/// An ordered list of `KEY=VALUE` settings.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Settings {
    pairs: Vec<(String, String)>,
}

/// Normalise a key (`sun_elevation` → `sun-elevation`, lower case) and check it is known.
pub fn normalise_key(key: &str) -> Result<String, String> {
    let k = key.trim().to_ascii_lowercase().replace('_', "-");
    let k = k.trim_start_matches("--").to_owned();
    if KEYS.contains(&k.as_str()) {
        Ok(k)
    } else {
        Err(format!(
            "unknown setting {key:?} (known: {})",
            KEYS.join(", ")
        ))
    }
}

impl Settings {
    /// No settings.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a setting (for single-valued keys, replacing an earlier value).
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        let k = normalise_key(key)?;
        if !MULTI_KEYS.contains(&k.as_str()) {
            self.pairs.retain(|(q, _)| *q != k);
        }
        self.pairs.push((k, value.trim().to_owned()));
        Ok(())
    }

    /// Parse `KEY=VALUE` pairs separated by white space or commas outside values, e.g.
    /// `"method=fixed-height camera-height=x0.8"`. A value with spaces is not supported.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut s = Self::new();
        for tok in text.split_whitespace() {
            let (k, v) = tok
                .split_once('=')
                .ok_or_else(|| format!("expected KEY=VALUE, got {tok:?}"))?;
            s.set(k, v)?;
        }
        Ok(s)
    }

    /// `self` with every key of `over` replaced by `over`'s values.
    pub fn overridden_by(&self, over: &Settings) -> Settings {
        let mut pairs: Vec<(String, String)> = self
            .pairs
            .iter()
            .filter(|(k, _)| !over.pairs.iter().any(|(q, _)| q == k))
            .cloned()
            .collect();
        pairs.extend(over.pairs.iter().cloned());
        Settings { pairs }
    }

    /// The value of a single-valued key.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.pairs
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// The pairs, in order.
    pub fn pairs(&self) -> &[(String, String)] {
        &self.pairs
    }

    /// Resolve relative path values against `dir`.
    pub fn resolve_paths(&mut self, dir: &Path) {
        for (k, v) in &mut self.pairs {
            if PATH_KEYS.contains(&k.as_str())
                && !v.is_empty()
                && Path::new(v.as_str()).is_relative()
            {
                *v = dir.join(v.as_str()).to_string_lossy().into_owned();
            }
        }
    }

    /// `KEY=VALUE …` text (the inverse of [`Settings::parse`]).
    pub fn to_text(&self) -> String {
        self.pairs
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The main command's options for `photo` → `output` with these settings, each value checked
    /// as on the command line, and the job options (`camera-height=xS`).
    pub fn to_insert_options(
        &self,
        photo: &Path,
        output: &Path,
    ) -> Result<(InsertOptions, JobOptions), String> {
        let mut options = JobOptions {
            check_outputs: false,
            verbose: false,
            ..JobOptions::default()
        };
        let prop = match self.get("prop") {
            Some(p) if !p.is_empty() => p,
            _ => {
                return Err("no prop given (--prop FILE, or a `prop` field in the manifest)".into())
            }
        };
        let mut args = InsertOptions::new(photo, Path::new(prop));
        args.output = Some(output.to_owned());
        for (k, v) in &self.pairs {
            if k == "camera-height" {
                if let Some(f) = v.strip_prefix(['x', 'X', '*']) {
                    let f: f64 = f
                        .parse()
                        .map_err(|_| format!("camera-height={v}: expected xFACTOR, e.g. x0.8"))?;
                    if !(f.is_finite() && f > 0.0) {
                        return Err(format!("camera-height={v}: the factor must be positive"));
                    }
                    options.camera_height_scale = f;
                    continue;
                }
            }
            args.set(k, v)?;
        }
        args.camera.check_conflicts().map_err(|e| e.to_string())?;
        Ok((args, options))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_override_and_check() {
        let base = Settings::parse("prop=x.glb height=1.0 method=map at=10,20").unwrap();
        let over = Settings::parse("method=fixed-height camera-height=x0.8 at=30,40").unwrap();
        let s = base.overridden_by(&over);
        assert_eq!(s.get("method"), Some("fixed-height"));
        assert_eq!(s.get("height"), Some("1.0"));
        let (args, opts) = s
            .to_insert_options(Path::new("p.jpg"), Path::new("o.png"))
            .unwrap();
        assert_eq!(opts.camera_height_scale, 0.8);
        assert_eq!(args.at, vec![(30.0, 40.0)]);
        assert_eq!(args.camera.method, crate::estimate::Method::FixedHeight);
        assert_eq!(args.output.as_deref(), Some(Path::new("o.png")));
        assert!(!opts.check_outputs);
        // Values are checked by the main command's parser.
        let bad = Settings::parse("prop=x.glb height=-1").unwrap();
        let e = bad
            .to_insert_options(Path::new("p.jpg"), Path::new("o.png"))
            .unwrap_err();
        assert!(e.contains("height"), "{e}");
        assert!(Settings::parse("colour=red").is_err());
        assert!(Settings::parse("novalue").is_err());
        assert!(Settings::parse("height=1")
            .unwrap()
            .to_insert_options(Path::new("p.jpg"), Path::new("o.png"))
            .unwrap_err()
            .contains("prop"));
        let neg = Settings::parse("prop=x.glb pitch=-5 sun_azimuth=-90").unwrap();
        let (a, _) = neg
            .to_insert_options(Path::new("p.jpg"), Path::new("o.png"))
            .unwrap();
        assert_eq!(a.camera.pitch, Some(-5.0));
        assert_eq!(a.sun_azimuth, Some(-90.0));
        assert!(Settings::parse("prop=x.glb camera-height=x0")
            .unwrap()
            .to_insert_options(Path::new("p.jpg"), Path::new("o.png"))
            .is_err());
    }
}
