//! Scoring: the answers CSV read and mapped through the key to preferences for A and B, with
//! Wilson 95 % intervals and two-sided exact binomial p-values, overall and per participant.
//!
//! # Conventions
//! Answers are CSV `participant,pair,choice,response_ms,answered_at` with `choice` `left` or
//! `right`; a later answer to the same pair by the same participant wins.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::key::{Key, KeyPair};
use super::{stats, StudyError};

/// Schema tag of the JSON report.
pub const REPORT_SCHEMA: &str = "svm-insert/ab-report@1";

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
