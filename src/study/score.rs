//! Scoring: the answers CSV read and mapped through the key to preferences for A and B, with
//! Wilson 95 % intervals and two-sided exact binomial p-values, overall and per participant.
//!
//! # Conventions
//! Answers are CSV `participant,pair,choice,response_ms,answered_at` with `choice` `left`,
//! `right` or `tie` ("can't tell", offered by `ab-pairs --allow-tie`); a later answer to the same
//! pair by the same participant wins. Ties are counted apart: the preferences, their intervals
//! and the binomial test are over the answers that chose a side.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::key::{Key, KeyPair};
use super::{stats, StudyError};

/// Schema tag of the JSON report.
pub const REPORT_SCHEMA: &str = "svm-insert/ab-report@1";

/// What a participant answered for a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    Left,
    Right,
    /// "Can't tell".
    Tie,
}

impl Choice {
    /// The CSV value: `left`, `right`, `tie` (also `l`, `r`, `t`, and `can't tell`/`none`).
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "left" | "l" => Some(Choice::Left),
            "right" | "r" => Some(Choice::Right),
            "tie" | "t" | "can't tell" | "cant-tell" | "none" => Some(Choice::Tie),
            _ => None,
        }
    }
}

/// One answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub participant: String,
    pub pair: String,
    pub choice: Choice,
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
            let raw = get(cc);
            let choice = Choice::parse(&raw)
                .ok_or_else(|| bad(format!("line {line}: choice {raw:?} is not left/right/tie")))?;
            let a = Answer {
                participant: get(cp),
                pair: get(cq),
                choice,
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

/// Preference counts and statistics of one group: `n` answers chose a side (`a` + `b`), `ties`
/// answered "can't tell"; fractions, intervals and the p-value are over the `n`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preference {
    pub n: u64,
    pub a: u64,
    pub b: u64,
    #[serde(default)]
    pub ties: u64,
    pub a_frac: f64,
    pub a_ci95: [f64; 2],
    pub b_frac: f64,
    pub b_ci95: [f64; 2],
    pub p_value: f64,
}

impl Preference {
    /// Statistics of `a` preferences for A out of `n` answers that chose a side, and `ties`
    /// "can't tell" answers besides.
    pub fn with_ties(a: u64, n: u64, ties: u64) -> Self {
        Self {
            ties,
            ..Self::new(a, n)
        }
    }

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
            ties: 0,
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
    // comparison → participant → (A count, n choosing a side, ties)
    let mut counts: Vec<BTreeMap<String, (u64, u64, u64)>> =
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
        let e = c.entry(ans.participant.clone()).or_insert((0, 0, 0));
        let a_left = p.left == "A";
        match ans.choice {
            Choice::Tie => e.2 += 1,
            side => {
                e.0 += u64::from((side == Choice::Left) == a_left);
                e.1 += 1;
            }
        }
        used += 1;
        people.insert(ans.participant.clone());
    }
    let comparisons = key
        .comparisons
        .iter()
        .zip(counts)
        .map(|(c, per)| {
            let (a, n, t) = per
                .values()
                .fold((0, 0, 0), |(a, n, t), &(x, y, z)| (a + x, n + y, t + z));
            ComparisonReport {
                id: c.id,
                a: c.a.clone(),
                b: c.b.clone(),
                overall: Preference::with_ties(a, n, t),
                participants: per
                    .into_iter()
                    .map(|(who, (a, n, t))| (who, Preference::with_ties(a, n, t)))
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
/// Zhu et al. 2020); `n` counts the answers that chose a side, `ties` the "can't tell" ones.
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
            "  {:<20} {:>5} {:>5}  {:<24} {:<24} {:>9}\n",
            "participant", "n", "ties", "prefer A [95% CI]", "prefer B [95% CI]", "p"
        ));
        let mut line = |who: &str, p: &Preference| {
            s.push_str(&format!(
                "  {:<20} {:>5} {:>5}  {:<24} {:<24} {:>9.4}\n",
                who,
                p.n,
                p.ties,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::key::{page_html, Comparison, KeySide, KEY_SCHEMA, QUESTION};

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
            allow_tie: true,
        };
        let ans = |who: &str, pair: &str, left: bool| Answer {
            participant: who.into(),
            pair: pair.into(),
            choice: if left { Choice::Left } else { Choice::Right },
        };
        let tie = |who: &str, pair: &str| Answer {
            participant: who.into(),
            pair: pair.into(),
            choice: Choice::Tie,
        };
        let r = score(
            &key,
            &[
                ans("ann", "p001", true),  // A
                ans("ann", "p002", false), // A (B is on the left)
                ans("bob", "p001", false), // B
                ans("bob", "p009", true),  // unknown
                tie("cat", "p001"),
                tie("cat", "p002"),
            ],
        );
        assert_eq!(r.answers, 5);
        assert_eq!(r.participants, 3);
        assert_eq!(r.unknown_pairs, 1);
        let c = &r.comparisons[0];
        // Ties are counted apart; the test and the fractions are over the 3 that chose.
        assert_eq!(
            (c.overall.a, c.overall.b, c.overall.n, c.overall.ties),
            (2, 1, 3, 2)
        );
        assert_eq!(c.overall, Preference::with_ties(2, 3, 2));
        assert!((c.overall.a_frac - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(
            (c.participants["cat"].n, c.participants["cat"].ties),
            (0, 2)
        );
        assert_eq!(Choice::parse("TIE"), Some(Choice::Tie));
        assert_eq!(Choice::parse("up"), None);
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
        assert!(page.contains("\"allow_tie\":true"));
    }
}
