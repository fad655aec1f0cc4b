//! The A/B study use cases: render each photo under two settings into blind pairs with a key and
//! a study page ([`make_pairs`]), and score the participants' answers ([`score_answers`]).
//!
//! # Conventions
//! As in [`crate::study`]: the k-th `a` and the k-th `b` settings form comparison k; left/right
//! and the order of the pairs are drawn from the seed (ChaCha-based [`rand::rngs::StdRng`]) up
//! front, so the same options give the same study.

use std::path::{Path, PathBuf};

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use super::batch::manifest;
use super::batch::settings::Settings;
use super::insert::Inserter;
use super::{Error, Result};
use crate::io;
use crate::study::{
    page_html, read_answers, score, study_id, Comparison, Key, KeyPair, KeySide, StudyError,
    StudyReport, KEY_SCHEMA, QUESTION,
};

/// Options of [`make_pairs`].
#[derive(Debug, Clone, PartialEq)]
pub struct PairsOptions {
    /// Photos (or globs, or manifests).
    pub photos: Vec<String>,
    /// Settings of side A of each comparison (`KEY=VALUE …`).
    pub a: Vec<String>,
    /// Settings of side B of each comparison.
    pub b: Vec<String>,
    /// The study folder (created): pairs/, key.json, index.html.
    pub out: PathBuf,
    /// Seed of the left/right and order draws.
    pub seed: u64,
    /// Comparisons drawn per photo (default: all of them).
    pub per_image: Option<usize>,
    /// Overwrite an existing study in the folder.
    pub force: bool,
    /// Offer a "can't tell" answer on the page (`choice` = `tie` in the answers).
    pub allow_tie: bool,
    /// Settings shared by every side (a side's own values win).
    pub shared: Settings,
}

/// What [`make_pairs`] wrote.
#[derive(Debug, Clone)]
pub struct PairsOutcome {
    pub key: Key,
    pub key_path: PathBuf,
    pub page_path: PathBuf,
    /// Photos read.
    pub photos: usize,
    /// `SOURCE (side): error` of each pair that could not be rendered.
    pub failures: Vec<String>,
    /// `SOURCE (side): warning` of the sides rendered with a warning (e.g. a prior camera height).
    pub warnings: Vec<String>,
}

impl PairsOutcome {
    /// Success, or the error the command ends with when pairs failed.
    pub fn result(&self) -> std::result::Result<(), StudyError> {
        if self.failures.is_empty() {
            Ok(())
        } else {
            Err(StudyError::Input(format!(
                "{} pairs could not be rendered",
                self.failures.len()
            )))
        }
    }
}

fn input(msg: String) -> Error {
    StudyError::Input(msg).into()
}

/// Render the study's pairs and write `key.json` and `index.html` into the study folder.
pub fn make_pairs(args: &PairsOptions) -> Result<PairsOutcome> {
    if args.a.len() != args.b.len() {
        return Err(input(format!(
            "{} --a but {} --b: give them in pairs",
            args.a.len(),
            args.b.len()
        )));
    }
    let base = &args.shared;
    let mut comparisons = Vec::new();
    let mut sides = Vec::new();
    for (k, (a, b)) in args.a.iter().zip(&args.b).enumerate() {
        let sa = Settings::parse(a).map_err(|e| input(format!("--a {a:?}: {e}")))?;
        let sb = Settings::parse(b).map_err(|e| input(format!("--b {b:?}: {e}")))?;
        for (name, s) in [("--a", &sa), ("--b", &sb)] {
            base.overridden_by(s)
                .to_insert_options(Path::new("photo.jpg"), Path::new("out.jpg"))
                .map_err(|e| input(format!("{name} {:?}: {e}", s.to_text())))?;
        }
        comparisons.push(Comparison {
            id: k,
            a: sa.to_text(),
            b: sb.to_text(),
        });
        sides.push((sa, sb));
    }
    if args.per_image == Some(0) {
        return Err(input("--per-image must be at least 1".into()));
    }
    let key_path = args.out.join("key.json");
    if key_path.exists() && !args.force {
        return Err(input(format!(
            "{}: a study exists there (pass --force to overwrite)",
            key_path.display()
        )));
    }
    let rows = manifest::read_inputs(&args.photos).map_err(|e| input(e.to_string()))?;
    let pairs_dir = args.out.join("pairs");
    std::fs::create_dir_all(&pairs_dir)
        .map_err(|e| input(format!("{}: cannot create: {e}", pairs_dir.display())))?;

    // Draw everything up front, so the study depends on the seed alone.
    let mut rng = rand::rngs::StdRng::seed_from_u64(args.seed);
    let per = args
        .per_image
        .unwrap_or(comparisons.len())
        .min(comparisons.len());
    let mut plan: Vec<(usize, usize, bool)> = Vec::new(); // (row, comparison, A on the left)
    for (r, _) in rows.iter().enumerate() {
        let mut ks: Vec<usize> = (0..comparisons.len()).collect();
        ks.shuffle(&mut rng);
        ks.truncate(per);
        ks.sort_unstable();
        for k in ks {
            plan.push((r, k, rng.random_bool(0.5)));
        }
    }
    plan.shuffle(&mut rng);

    let inserter = Inserter::new()?;
    let mut pairs = Vec::new();
    let mut failures = Vec::new();
    let mut warnings = Vec::new();
    for (n, &(r, k, a_left)) in plan.iter().enumerate() {
        let row = &rows[r];
        let id = format!("p{:03}", n + 1);
        let mut rendered = Vec::new();
        let (sa, sb) = &sides[k];
        for (side, s, on_left) in [("a", sa, a_left), ("b", sb, !a_left)] {
            let settings = base.overridden_by(&row.settings).overridden_by(s);
            let image = format!("pairs/{id}-{}.jpg", if on_left { "left" } else { "right" });
            let result = row
                .error
                .clone()
                .map_or(Ok(()), Err)
                .and_then(|()| settings.to_insert_options(&row.photo, &args.out.join(&image)))
                .and_then(|(ia, opts)| inserter.insert(&ia, opts).map_err(|e| e.to_string()));
            match result {
                Ok(done) => rendered.push({
                    warnings.extend(
                        done.warnings
                            .iter()
                            .map(|w| format!("{} ({side}): {w}", row.source)),
                    );
                    KeySide {
                        settings: settings.to_text(),
                        image,
                        camera: serde_json::to_value(&done.camera.camera)
                            .unwrap_or(serde_json::Value::Null),
                    }
                }),
                Err(e) => {
                    failures.push(format!("{} ({side}): {e}", row.source));
                    break;
                }
            }
        }
        if rendered.len() == 2 {
            let b = rendered.pop();
            let a = rendered.pop();
            if let (Some(a), Some(b)) = (a, b) {
                pairs.push(KeyPair {
                    pair: id,
                    photo: row.photo.display().to_string(),
                    comparison: k,
                    left: if a_left { "A".into() } else { "B".into() },
                    a,
                    b,
                });
            }
        }
    }
    let text = serde_json::to_string(&pairs).map_err(|e| Error::Internal(e.to_string()))?;
    let key = Key {
        schema: KEY_SCHEMA.into(),
        study: study_id(args.seed, &text),
        seed: args.seed,
        question: QUESTION.into(),
        comparisons,
        pairs,
        allow_tie: args.allow_tie,
    };
    let key_text =
        serde_json::to_string_pretty(&key).map_err(|e| Error::Internal(e.to_string()))?;
    io::write_atomic(&key_path, format!("{key_text}\n").as_bytes())?;
    let page = page_html(&key)?;
    let page_path = args.out.join("index.html");
    io::write_atomic(&page_path, page.as_bytes())?;
    Ok(PairsOutcome {
        key,
        key_path,
        page_path,
        photos: rows.len(),
        failures,
        warnings,
    })
}

/// Read a study key and answer files and score them.
pub fn score_answers(key_path: &Path, answers: &[PathBuf]) -> Result<StudyReport> {
    let text = io::read_text(key_path)?;
    let key: Key = serde_json::from_str(&text)
        .map_err(|e| input(format!("{}: not a study key: {e}", key_path.display())))?;
    if key.schema != KEY_SCHEMA {
        return Err(input(format!(
            "{}: schema {:?}, expected {KEY_SCHEMA}",
            key_path.display(),
            key.schema
        )));
    }
    let answers = read_answers(answers)?;
    Ok(score(&key, &answers))
}
