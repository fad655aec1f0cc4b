//! A/B user studies: `ab-pairs` renders each photo under two settings and writes a blind study
//! page; `ab-report` turns the participants' answers into preferences with confidence intervals.
//!
//! # Conventions
//! Settings are [`crate::batch::settings`] `KEY=VALUE` lists applied over the shared options
//! (e.g. `method=fixed-height`, `camera-height=x0.8`, `prop=crate.glb`). `--a`/`--b` may be given
//! several times: the k-th `--a` and the k-th `--b` form comparison k. Left/right and the order of
//! the pairs are drawn from `--seed` (ChaCha-based [`rand::rngs::StdRng`]), so the same command
//! gives the same study. The key (`key.json`, `svm-insert/ab-key@1`) says which side is A; the page
//! (`index.html`) only knows pair ids and image files. Answers are CSV
//! `participant,pair,choice,response_ms,answered_at` with `choice` `left` or `right`.
//! Preferences are reported with Wilson 95 % intervals and a two-sided exact binomial p-value
//! against no preference.

pub mod stats;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use clap::Args;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::batch::manifest;
use crate::batch::settings::{Settings, SharedOptions};
use crate::cli::CliError;
use crate::insert::Inserter;
use crate::io;

/// Schema tag of the key.
pub const KEY_SCHEMA: &str = "svm-insert/ab-key@1";
/// Schema tag of the JSON report.
pub const REPORT_SCHEMA: &str = "svm-insert/ab-report@1";
/// The question of the paper's user study (Zhu et al. 2020, §5.3).
pub const QUESTION: &str = "Which looks more realistic with respect to the objects' size?";
/// The study page template; `__STUDY_JSON__` is replaced by the pairs.
const PAGE_TEMPLATE: &str = include_str!("page.html");
/// 64-bit FNV-1a offset basis and prime (Fowler–Noll–Vo), for the study id.
const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// Errors of the study commands.
#[derive(Debug, Error)]
pub enum StudyError {
    #[error("{0}")]
    Input(String),
    #[error("{path}: {why}")]
    Answers { path: PathBuf, why: String },
}

impl From<StudyError> for CliError {
    fn from(e: StudyError) -> Self {
        CliError::Input(e.to_string())
    }
}

/// `svm-insert ab-pairs`.
#[derive(Debug, Clone, Args)]
pub struct AbPairsArgs {
    /// Photos (or quoted globs, or manifests); objects from `STEM.objects.json` beside each photo.
    #[arg(required = true, value_name = "PHOTO")]
    pub photos: Vec<String>,
    /// Settings of side A, e.g. "method=map" (repeatable: one comparison per --a/--b).
    #[arg(long = "a", required = true, value_name = "SETTINGS")]
    pub a: Vec<String>,
    /// Settings of side B, e.g. "method=fixed-height" or "camera-height=x0.8".
    #[arg(long = "b", required = true, value_name = "SETTINGS")]
    pub b: Vec<String>,
    /// The study folder (created): pairs/, key.json, index.html.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub out: PathBuf,
    /// Seed of the left/right and order draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Comparisons drawn per photo (default: all of them).
    #[arg(long, value_name = "N")]
    pub per_image: Option<usize>,
    /// Overwrite an existing study in the folder.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub shared: SharedOptions,
}

/// `svm-insert ab-report`.
#[derive(Debug, Clone, Args)]
pub struct AbReportArgs {
    /// Answer files exported from the study page.
    #[arg(required = true, value_name = "ANSWERS.csv")]
    pub answers: Vec<PathBuf>,
    /// The study's key.json.
    #[arg(long, value_name = "FILE")]
    pub key: PathBuf,
    /// Print the `svm-insert/ab-report@1` JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One comparison: settings A against settings B.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub id: usize,
    pub a: String,
    pub b: String,
}

/// One side of a pair in the key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeySide {
    /// The full settings used.
    pub settings: String,
    pub image: String,
    /// The camera used (`camera` of `svm-insert/estimate@1`).
    pub camera: serde_json::Value,
}

/// One pair in the key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyPair {
    pub pair: String,
    pub photo: String,
    pub comparison: usize,
    /// Which setting is shown on the left: "A" or "B".
    pub left: String,
    pub a: KeySide,
    pub b: KeySide,
}

/// `key.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Key {
    pub schema: String,
    pub study: String,
    pub seed: u64,
    pub question: String,
    pub comparisons: Vec<Comparison>,
    pub pairs: Vec<KeyPair>,
}

#[derive(Serialize)]
struct PagePair<'a> {
    id: &'a str,
    left: &'a str,
    right: &'a str,
}

#[derive(Serialize)]
struct PageData<'a> {
    study: &'a str,
    question: &'a str,
    pairs: Vec<PagePair<'a>>,
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(FNV_OFFSET, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(FNV_PRIME)
    })
}

/// The study page for a key (self-contained; images by relative path).
pub fn page_html(key: &Key) -> Result<String, StudyError> {
    let pairs = key
        .pairs
        .iter()
        .map(|p| {
            let (l, r) = if p.left == "A" {
                (&p.a.image, &p.b.image)
            } else {
                (&p.b.image, &p.a.image)
            };
            PagePair {
                id: &p.pair,
                left: l,
                right: r,
            }
        })
        .collect();
    let data = PageData {
        study: &key.study,
        question: &key.question,
        pairs,
    };
    let json = serde_json::to_string(&data)
        .map_err(|e| StudyError::Input(format!("cannot write the page: {e}")))?;
    // Inside <script>, "</" could end the element early.
    let json = json.replace("</", "<\\/");
    Ok(PAGE_TEMPLATE.replace("__STUDY_JSON__", &json))
}

/// Run `svm-insert ab-pairs`.
pub fn run_pairs(args: &AbPairsArgs) -> Result<(), CliError> {
    if args.a.len() != args.b.len() {
        return Err(CliError::Input(format!(
            "{} --a but {} --b: give them in pairs",
            args.a.len(),
            args.b.len()
        )));
    }
    let base = args
        .shared
        .settings()
        .map_err(|e| CliError::Input(format!("options: {e}")))?;
    let mut comparisons = Vec::new();
    let mut sides = Vec::new();
    for (k, (a, b)) in args.a.iter().zip(&args.b).enumerate() {
        let sa = Settings::parse(a).map_err(|e| CliError::Input(format!("--a {a:?}: {e}")))?;
        let sb = Settings::parse(b).map_err(|e| CliError::Input(format!("--b {b:?}: {e}")))?;
        for (name, s) in [("--a", &sa), ("--b", &sb)] {
            base.overridden_by(s)
                .to_insert_args(Path::new("photo.jpg"), Path::new("out.jpg"))
                .map_err(|e| CliError::Input(format!("{name} {:?}: {e}", s.to_text())))?;
        }
        comparisons.push(Comparison {
            id: k,
            a: sa.to_text(),
            b: sb.to_text(),
        });
        sides.push((sa, sb));
    }
    if args.per_image == Some(0) {
        return Err(CliError::Input("--per-image must be at least 1".into()));
    }
    let key_path = args.out.join("key.json");
    if key_path.exists() && !args.force {
        return Err(CliError::Input(format!(
            "{}: a study exists there (pass --force to overwrite)",
            key_path.display()
        )));
    }
    let rows = manifest::read_inputs(&args.photos).map_err(|e| CliError::Input(e.to_string()))?;
    let pairs_dir = args.out.join("pairs");
    std::fs::create_dir_all(&pairs_dir)
        .map_err(|e| CliError::Input(format!("{}: cannot create: {e}", pairs_dir.display())))?;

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
                .and_then(|()| settings.to_insert_args(&row.photo, &args.out.join(&image)))
                .and_then(|(ia, opts)| inserter.insert(&ia, opts).map_err(|e| e.to_string()));
            match result {
                Ok(done) => rendered.push(KeySide {
                    settings: settings.to_text(),
                    image,
                    camera: serde_json::to_value(&done.camera.camera)
                        .unwrap_or(serde_json::Value::Null),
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
    let text = serde_json::to_string(&pairs).map_err(|e| CliError::Internal(e.to_string()))?;
    let key = Key {
        schema: KEY_SCHEMA.into(),
        study: format!("{:016x}", fnv1a(format!("{}:{text}", args.seed).as_bytes())),
        seed: args.seed,
        question: QUESTION.into(),
        comparisons,
        pairs,
    };
    let key_text =
        serde_json::to_string_pretty(&key).map_err(|e| CliError::Internal(e.to_string()))?;
    io::write_atomic(&key_path, format!("{key_text}\n").as_bytes())?;
    let page = page_html(&key)?;
    io::write_atomic(&args.out.join("index.html"), page.as_bytes())?;
    for f in &failures {
        eprintln!("failed: {f}");
    }
    eprintln!(
        "ab-pairs: {} pairs from {} photos ({} failed); open {} in a browser; key {}",
        key.pairs.len(),
        rows.len(),
        failures.len(),
        args.out.join("index.html").display(),
        key_path.display()
    );
    if failures.is_empty() {
        Ok(())
    } else {
        Err(CliError::Input(format!(
            "{} pairs could not be rendered",
            failures.len()
        )))
    }
}

/// One answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub participant: String,
    pub pair: String,
    /// The participant chose the left image.
    pub left: bool,
}

/// Read answer CSV files (later answers to the same pair by the same participant win).
pub fn read_answers(paths: &[PathBuf]) -> Result<Vec<Answer>, StudyError> {
    let mut out: Vec<Answer> = Vec::new();
    let mut seen: HashMap<(String, String), usize> = HashMap::new();
    for path in paths {
        let bad = |why: String| StudyError::Answers {
            path: path.clone(),
            why,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let mut rd = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers = rd.headers().map_err(|e| bad(e.to_string()))?.clone();
        let col = |name: &str| {
            headers
                .iter()
                .position(|h| h.eq_ignore_ascii_case(name))
                .ok_or_else(|| bad(format!("no `{name}` column")))
        };
        let (cp, cq, cc) = (col("participant")?, col("pair")?, col("choice")?);
        for rec in rd.records() {
            let rec = rec.map_err(|e| bad(e.to_string()))?;
            let line = rec.position().map_or(0, |p| p.line());
            let get = |i: usize| rec.get(i).unwrap_or("").to_owned();
            let left = match get(cc).to_ascii_lowercase().as_str() {
                "left" | "l" => true,
                "right" | "r" => false,
                other => {
                    return Err(bad(format!(
                        "line {line}: choice {other:?} is not left/right"
                    )))
                }
            };
            let a = Answer {
                participant: get(cp),
                pair: get(cq),
                left,
            };
            let k = (a.participant.clone(), a.pair.clone());
            match seen.get(&k) {
                Some(&i) => out[i] = a,
                None => {
                    seen.insert(k, out.len());
                    out.push(a);
                }
            }
        }
    }
    Ok(out)
}

/// Preference counts and statistics of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preference {
    pub n: u64,
    pub a: u64,
    pub b: u64,
    pub a_frac: f64,
    pub a_ci95: [f64; 2],
    pub b_frac: f64,
    pub b_ci95: [f64; 2],
    pub p_value: f64,
}

impl Preference {
    /// Statistics of `a` preferences for A out of `n`.
    pub fn new(a: u64, n: u64) -> Self {
        let b = n - a.min(n);
        let frac = |k: u64| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
        let (al, ah) = stats::wilson_interval(a, n, stats::Z_95);
        let (bl, bh) = stats::wilson_interval(b, n, stats::Z_95);
        Self {
            n,
            a,
            b,
            a_frac: frac(a),
            a_ci95: [al, ah],
            b_frac: frac(b),
            b_ci95: [bl, bh],
            p_value: stats::binomial_two_sided_p(a, n),
        }
    }
}

/// Results of one comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparisonReport {
    pub id: usize,
    pub a: String,
    pub b: String,
    pub overall: Preference,
    pub participants: BTreeMap<String, Preference>,
}

/// The `svm-insert/ab-report@1` document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyReport {
    pub schema: String,
    pub study: String,
    pub answers: usize,
    pub participants: usize,
    /// Answers naming a pair that is not in the key.
    pub unknown_pairs: usize,
    pub comparisons: Vec<ComparisonReport>,
}

/// Score answers against the key.
pub fn score(key: &Key, answers: &[Answer]) -> StudyReport {
    let pairs: HashMap<&str, &KeyPair> = key.pairs.iter().map(|p| (p.pair.as_str(), p)).collect();
    // comparison → participant → (A count, n)
    let mut counts: Vec<BTreeMap<String, (u64, u64)>> =
        vec![BTreeMap::new(); key.comparisons.len()];
    let mut unknown = 0;
    let mut used = 0;
    let mut people = std::collections::BTreeSet::new();
    for ans in answers {
        let Some(p) = pairs.get(ans.pair.as_str()) else {
            unknown += 1;
            continue;
        };
        let Some(c) = counts.get_mut(p.comparison) else {
            unknown += 1;
            continue;
        };
        let chose_a = ans.left == (p.left == "A");
        let e = c.entry(ans.participant.clone()).or_insert((0, 0));
        e.0 += u64::from(chose_a);
        e.1 += 1;
        used += 1;
        people.insert(ans.participant.clone());
    }
    let comparisons = key
        .comparisons
        .iter()
        .zip(counts)
        .map(|(c, per)| {
            let (a, n) = per.values().fold((0, 0), |(a, n), &(x, y)| (a + x, n + y));
            ComparisonReport {
                id: c.id,
                a: c.a.clone(),
                b: c.b.clone(),
                overall: Preference::new(a, n),
                participants: per
                    .into_iter()
                    .map(|(who, (a, n))| (who, Preference::new(a, n)))
                    .collect(),
            }
        })
        .collect();
    StudyReport {
        schema: REPORT_SCHEMA.into(),
        study: key.study.clone(),
        answers: used,
        participants: people.len(),
        unknown_pairs: unknown,
        comparisons,
    }
}

fn pct(frac: f64, ci: [f64; 2]) -> String {
    if frac.is_finite() {
        format!(
            "{:5.1}% [{:5.1}, {:5.1}]",
            100.0 * frac,
            100.0 * ci[0],
            100.0 * ci[1]
        )
    } else {
        format!("{:>21}", "—")
    }
}

/// The table: per comparison, the preference for each side with its Wilson 95 % interval and
/// the two-sided binomial p-value, overall and per participant (the layout of Table 2 of
/// Zhu et al. 2020).
pub fn format_table(r: &StudyReport) -> String {
    let mut s = format!(
        "A/B study {}: {} answers from {} participants{}\n",
        r.study,
        r.answers,
        r.participants,
        if r.unknown_pairs > 0 {
            format!(" ({} answers to unknown pairs ignored)", r.unknown_pairs)
        } else {
            String::new()
        }
    );
    for c in &r.comparisons {
        s.push_str(&format!(
            "\ncomparison {}: A = {}  vs  B = {}\n",
            c.id, c.a, c.b
        ));
        s.push_str(&format!(
            "  {:<20} {:>5}  {:<24} {:<24} {:>9}\n",
            "participant", "n", "prefer A [95% CI]", "prefer B [95% CI]", "p"
        ));
        let mut line = |who: &str, p: &Preference| {
            s.push_str(&format!(
                "  {:<20} {:>5}  {:<24} {:<24} {:>9.4}\n",
                who,
                p.n,
                pct(p.a_frac, p.a_ci95),
                pct(p.b_frac, p.b_ci95),
                p.p_value
            ));
        };
        line("all", &c.overall);
        for (who, p) in &c.participants {
            line(who, p);
        }
    }
    s
}

/// Run `svm-insert ab-report`.
pub fn run_report(args: &AbReportArgs) -> Result<(), CliError> {
    let text = io::read_text(&args.key)?;
    let key: Key = serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{}: not a study key: {e}", args.key.display())))?;
    if key.schema != KEY_SCHEMA {
        return Err(CliError::Input(format!(
            "{}: schema {:?}, expected {KEY_SCHEMA}",
            args.key.display(),
            key.schema
        )));
    }
    let answers = read_answers(&args.answers)?;
    let report = score(&key, &answers);
    if args.json {
        let t =
            serde_json::to_string_pretty(&report).map_err(|e| CliError::Internal(e.to_string()))?;
        println!("{t}");
    } else {
        print!("{}", format_table(&report));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side() -> KeySide {
        KeySide {
            settings: String::new(),
            image: "x.jpg".into(),
            camera: serde_json::Value::Null,
        }
    }

    #[test]
    fn scoring_maps_sides_through_the_key() {
        let key = Key {
            schema: KEY_SCHEMA.into(),
            study: "s".into(),
            seed: 0,
            question: QUESTION.into(),
            comparisons: vec![Comparison {
                id: 0,
                a: "method=map".into(),
                b: "method=fixed-height".into(),
            }],
            pairs: vec![
                KeyPair {
                    pair: "p001".into(),
                    photo: String::new(),
                    comparison: 0,
                    left: "A".into(),
                    a: side(),
                    b: side(),
                },
                KeyPair {
                    pair: "p002".into(),
                    photo: String::new(),
                    comparison: 0,
                    left: "B".into(),
                    a: side(),
                    b: side(),
                },
            ],
        };
        let ans = |who: &str, pair: &str, left: bool| Answer {
            participant: who.into(),
            pair: pair.into(),
            left,
        };
        let r = score(
            &key,
            &[
                ans("ann", "p001", true),  // A
                ans("ann", "p002", false), // A (B is on the left)
                ans("bob", "p001", false), // B
                ans("bob", "p009", true),  // unknown
            ],
        );
        assert_eq!(r.answers, 3);
        assert_eq!(r.unknown_pairs, 1);
        let c = &r.comparisons[0];
        assert_eq!((c.overall.a, c.overall.b, c.overall.n), (2, 1, 3));
        assert_eq!(c.participants["ann"].a, 2);
        assert_eq!(c.participants["bob"].b, 1);
        let t = format_table(&r);
        assert!(
            t.contains("method=fixed-height") && t.contains("ann"),
            "{t}"
        );
        // The page carries no side information.
        let page = page_html(&key).unwrap();
        assert!(page.contains("\"p002\"") && !page.contains("method=map"));
    }
}
