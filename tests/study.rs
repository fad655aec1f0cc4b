//! `ab-pairs` and `ab-report` from the command line (the page itself is tested in a browser by
//! `study_browser.rs`): deterministic draws, several comparisons, per-image sampling, a bad photo
//! that does not lose the others, and the report's counts and statistics.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{assert_ok, bin, root, scratch};

fn photos(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for i in 0..n {
        std::fs::copy(
            root().join("assets/demo/vtest.jpg"),
            dir.join(format!("s{i}.jpg")),
        )
        .unwrap();
        std::fs::copy(
            root().join("assets/demo/vtest.objects.json"),
            dir.join(format!("s{i}.objects.json")),
        )
        .unwrap();
    }
}

fn pairs(study: &Path, photos: &Path, seed: &str, extra: &[&str]) -> std::process::Output {
    bin()
        .arg("ab-pairs")
        .arg(photos.join("*.jpg"))
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args(["--height", "1.0", "--place", "largest"])
        .args(["--a", "method=map", "--b", "method=fixed-height"])
        .args(["--a", "method=map", "--b", "method=map camera-height=x0.7"])
        .args(["--seed", seed, "-o"])
        .arg(study)
        .args(extra)
        .output()
        .unwrap()
}

fn key(study: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(study.join("key.json")).unwrap()).unwrap()
}

#[test]
fn pairs_are_deterministic_blind_and_scored() {
    let dir = scratch("study-cli");
    let ph = dir.join("photos");
    photos(&ph, 3);
    let (s1, s2) = (dir.join("s1"), dir.join("s2"));
    for s in [&s1, &s2] {
        let st = pairs(s, &ph, "5", &[]);
        assert_ok(&st);
    }
    let (k1, k2) = (key(&s1), key(&s2));
    assert_eq!(k1, k2, "same seed, same study");
    let p = k1["pairs"].as_array().unwrap();
    // 3 photos × 2 comparisons.
    assert_eq!(p.len(), 6);
    for c in 0..2 {
        assert_eq!(p.iter().filter(|x| x["comparison"] == c).count(), 3);
    }
    // The camera-height perturbation is recorded in the key: 0.7 × the estimate.
    let q = p.iter().find(|x| x["comparison"] == 1).unwrap();
    let (ha, hb) = (
        q["a"]["camera"]["height_m"].as_f64().unwrap(),
        q["b"]["camera"]["height_m"].as_f64().unwrap(),
    );
    assert!((hb / ha - 0.7).abs() < 1e-9, "{ha} {hb}");
    // Both images exist and differ; the page knows no settings.
    for x in p {
        let a = image::open(s1.join(x["a"]["image"].as_str().unwrap())).unwrap();
        let b = image::open(s1.join(x["b"]["image"].as_str().unwrap())).unwrap();
        assert_ne!(a.to_rgb8(), b.to_rgb8());
    }
    let page = std::fs::read_to_string(s1.join("index.html")).unwrap();
    assert!(!page.contains("fixed-height") && !page.contains("\"left\":\"A\""));
    // Refuses to overwrite a study; another seed draws other sides.
    let st = pairs(&s1, &ph, "5", &[]);
    assert_eq!(st.status.code(), Some(2));
    let s3 = dir.join("s3");
    let st = pairs(&s3, &ph, "6", &["--per-image", "1"]);
    assert_ok(&st);
    assert_eq!(key(&s3)["pairs"].as_array().unwrap().len(), 3);

    // Answers: ann prefers A in every pair, bob prefers B in comparison 0; a repeated answer
    // counts once (the last); an unknown pair is ignored.
    let mut csv = String::from("participant,pair,choice,response_ms,answered_at\n");
    for x in p {
        let id = x["pair"].as_str().unwrap();
        let a_side = if x["left"] == "A" { "left" } else { "right" };
        let b_side = if x["left"] == "A" { "right" } else { "left" };
        csv.push_str(&format!("ann,{id},{b_side},100,t\n"));
        csv.push_str(&format!("ann,{id},{a_side},100,t\n"));
        if x["comparison"] == 0 {
            csv.push_str(&format!("bob,{id},{b_side},100,t\n"));
        }
    }
    csv.push_str("bob,p999,left,1,t\n");
    let answers = dir.join("answers.csv");
    std::fs::write(&answers, csv).unwrap();
    let st = bin()
        .arg("ab-report")
        .arg(&answers)
        .arg("--key")
        .arg(s1.join("key.json"))
        .arg("--json")
        .output()
        .unwrap();
    assert_ok(&st);
    let r: Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(r["participants"], 2);
    assert_eq!(r["unknown_pairs"], 1);
    let c0 = &r["comparisons"][0];
    assert_eq!(c0["overall"]["n"], 6);
    assert_eq!(c0["overall"]["a"], 3);
    assert_eq!(c0["participants"]["ann"]["a"], 3);
    assert_eq!(c0["participants"]["bob"]["b"], 3);
    assert!((c0["overall"]["p_value"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    let c1 = &r["comparisons"][1];
    assert_eq!(c1["overall"]["a"], 3);
    // 3 of 3: p = 2 / 8; Wilson [0.4385, 1].
    assert!((c1["overall"]["p_value"].as_f64().unwrap() - 0.25).abs() < 1e-12);
    assert!((c1["overall"]["a_ci95"][0].as_f64().unwrap() - 0.4385).abs() < 1e-4);
    let st = bin()
        .arg("ab-report")
        .arg(&answers)
        .arg("--key")
        .arg(s1.join("key.json"))
        .output()
        .unwrap();
    let t = String::from_utf8_lossy(&st.stdout);
    assert!(t.contains("100.0% [ 43.9, 100.0]"), "{t}");
    // A bad answers file is an input error.
    std::fs::write(
        dir.join("bad.csv"),
        "participant,pair,choice\nann,p001,up\n",
    )
    .unwrap();
    let st = bin()
        .arg("ab-report")
        .arg(dir.join("bad.csv"))
        .arg("--key")
        .arg(s1.join("key.json"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("left/right"));
}

#[test]
fn a_bad_photo_does_not_lose_the_others() {
    let dir = scratch("study-bad");
    let ph = dir.join("photos");
    photos(&ph, 2);
    std::fs::write(ph.join("zz.jpg"), b"not a photo").unwrap();
    let study = dir.join("study");
    let st = bin()
        .arg("ab-pairs")
        .arg(ph.join("*.jpg"))
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args(["--a", "method=map", "--b", "method=hoiem", "-o"])
        .arg(&study)
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("zz.jpg"));
    assert_eq!(key(&study)["pairs"].as_array().unwrap().len(), 2);
    assert!(study.join("index.html").is_file());
    // Unequal --a/--b and unknown settings are refused before any work.
    let st = bin()
        .arg("ab-pairs")
        .arg(ph.join("s0.jpg"))
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args([
            "--a",
            "method=map",
            "--a",
            "method=hoiem",
            "--b",
            "method=map",
            "-o",
        ])
        .arg(dir.join("x"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    let st = bin()
        .arg("ab-pairs")
        .arg(ph.join("s0.jpg"))
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args(["--a", "colour=red", "--b", "method=map", "-o"])
        .arg(dir.join("y"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("colour"));
    assert!(!dir.join("y").exists());
}

/// Issue 19.5: `tie` answers ("can't tell", `ab-pairs --allow-tie`) are counted apart, and the
/// preferences and the binomial test are over the answers that chose a side.
#[test]
fn ab_report_counts_ties_apart() {
    let dir = scratch("study-ties");
    let side = |img: &str| serde_json::json!({"settings": "", "image": img, "camera": null});
    let pairs: Vec<Value> = (1..=8)
        .map(|i| {
            serde_json::json!({
                "pair": format!("p{i:03}"), "photo": "x.jpg", "comparison": 0,
                "left": if i % 2 == 0 { "A" } else { "B" },
                "a": side("a.jpg"), "b": side("b.jpg"),
            })
        })
        .collect();
    let key = serde_json::json!({
        "schema": "svm-insert/ab-key@1", "study": "s", "seed": 0, "question": "q",
        "allow_tie": true,
        "comparisons": [{"id": 0, "a": "method=map", "b": "method=fixed-height"}],
        "pairs": pairs,
    });
    let key_path = dir.join("key.json");
    std::fs::write(&key_path, key.to_string()).unwrap();
    // 6 answers choose A (A is left on even pairs), 2 are ties.
    let mut csv = String::from("participant,pair,choice,response_ms,answered_at\n");
    for i in 1..=8 {
        let choice = match i {
            7 | 8 => "tie",
            _ if i % 2 == 0 => "left",
            _ => "right",
        };
        csv.push_str(&format!("ann,p{i:03},{choice},900,2025-01-01T00:00:00Z\n"));
    }
    let answers = dir.join("answers.csv");
    std::fs::write(&answers, csv).unwrap();
    let st = bin()
        .arg("ab-report")
        .arg(&answers)
        .arg("--key")
        .arg(&key_path)
        .arg("--json")
        .output()
        .unwrap();
    assert_ok(&st);
    let r: Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(r["answers"], 8);
    let o = &r["comparisons"][0]["overall"];
    assert_eq!(
        (o["n"].as_u64(), o["a"].as_u64(), o["ties"].as_u64()),
        (Some(6), Some(6), Some(2))
    );
    // 6 of 6: two-sided p = 2 / 64.
    assert!(
        (o["p_value"].as_f64().unwrap() - 2.0 / 64.0).abs() < 1e-12,
        "{o}"
    );
    assert!((o["a_frac"].as_f64().unwrap() - 1.0).abs() < 1e-12, "{o}");
    let st = bin()
        .arg("ab-report")
        .arg(&answers)
        .arg("--key")
        .arg(&key_path)
        .output()
        .unwrap();
    assert_ok(&st);
    let t = String::from_utf8_lossy(&st.stdout);
    assert!(t.contains("ties"), "{t}");
    // A key without `allow_tie` (older studies) still reads.
    let mut old = key.clone();
    old.as_object_mut().unwrap().remove("allow_tie");
    std::fs::write(&key_path, old.to_string()).unwrap();
    let st = bin()
        .arg("ab-report")
        .arg(&answers)
        .arg("--key")
        .arg(&key_path)
        .output()
        .unwrap();
    assert_ok(&st);
}
