//! The study's key (`key.json`, `svm-insert/ab-key@1`: which side of each pair is A, the full
//! settings and cameras) and the blind study page made from it.
//!
//! # Conventions
//! The page knows only pair ids and image files (relative paths); the key says which side is A.
//! The study id is a 64-bit FNV-1a hash of the seed and the pairs, so the same study gets the
//! same id.

use serde::{Deserialize, Serialize};

use super::StudyError;

/// Schema tag of the key.
pub const KEY_SCHEMA: &str = "svm-insert/ab-key@1";
/// The question of the paper's user study (Zhu et al. 2020, §5.3).
pub const QUESTION: &str = "Which looks more realistic with respect to the objects' size?";
/// The study page template; `__STUDY_JSON__` is replaced by the pairs.
const PAGE_TEMPLATE: &str = include_str!("page.html");
/// 64-bit FNV-1a offset basis and prime (Fowler–Noll–Vo), for the study id.
const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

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
    /// The page offers a "can't tell" answer (`ab-pairs --allow-tie`); absent in older keys.
    #[serde(default)]
    pub allow_tie: bool,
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
    allow_tie: bool,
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
        allow_tie: key.allow_tie,
        pairs,
    };
    let json = serde_json::to_string(&data)
        .map_err(|e| StudyError::Input(format!("cannot write the page: {e}")))?;
    // Inside <script>, "</" could end the element early.
    let json = json.replace("</", "<\\/");
    Ok(PAGE_TEMPLATE.replace("__STUDY_JSON__", &json))
}

/// The study id of `seed` and the serialised pairs.
pub fn study_id(seed: u64, pairs_json: &str) -> String {
    format!("{:016x}", fnv1a(format!("{seed}:{pairs_json}").as_bytes()))
}
