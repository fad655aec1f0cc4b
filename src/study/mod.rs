//! A/B user studies: the key and the blind study page ([`key`]), and the participants' answers
//! scored into preferences with confidence intervals ([`score`](mod@score), [`stats`]). Rendering
//! the pairs is a use case of the application layer (`app::study`).
//!
//! # Conventions
//! Settings are `KEY=VALUE` lists (`app::batch::settings`) applied over the shared options (e.g.
//! `method=fixed-height`, `camera-height=x0.8`, `prop=crate.glb`). `--a`/`--b` may be given
//! several times: the k-th `--a` and the k-th `--b` form comparison k. Left/right and the order of
//! the pairs are drawn from `--seed` (ChaCha-based [`rand::rngs::StdRng`]), so the same command
//! gives the same study. The key (`key.json`, `svm-insert/ab-key@1`) says which side is A; the page
//! (`index.html`) only knows pair ids and image files. Answers are CSV
//! `participant,pair,choice,response_ms,answered_at` with `choice` `left`, `right` or `tie`
//! (`--allow-tie`'s "can't tell"). Preferences are reported with Wilson 95 % intervals and a
//! two-sided exact binomial p-value against no preference, over the answers that chose a side;
//! ties are counted apart.

pub mod key;
pub mod score;
pub mod stats;

use std::path::PathBuf;

use thiserror::Error;

pub use key::{page_html, study_id, Comparison, Key, KeyPair, KeySide, KEY_SCHEMA, QUESTION};
pub use score::{
    format_table, read_answers, score, Answer, Choice, ComparisonReport, Preference, StudyReport,
    REPORT_SCHEMA,
};

/// Errors of the study commands.
#[derive(Debug, Error)]
pub enum StudyError {
    #[error("{0}")]
    Input(String),
    #[error("{}: {why}", path.display())]
    Answers { path: PathBuf, why: String },
}
