//! The study page in a real browser: Debian's `chromium`, headless, driven over the DevTools
//! protocol (`--remote-debugging-pipe`, through two FIFOs). The test generates a study with
//! `ab-pairs`, answers pairs with key presses (with an undo in between, and a second page that
//! continues from the stored answers), exports the
//! CSV with the `E` key, and checks `ab-report --json` against the key. Without chromium the test
//! FAILS: CI installs it (`apt-get install -y chromium`).

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

mod common;
use common::{assert_ok, bin, root, scratch};

/// How long any single wait on the browser may take.
const WAIT: Duration = Duration::from_secs(60);

fn find_chromium() -> PathBuf {
    let candidates = ["chromium", "chromium-browser"];
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            for c in candidates {
                let p = dir.join(c);
                if p.is_file() {
                    return p;
                }
            }
        }
    }
    panic!(
        "chromium not found on PATH: the study-page test needs Debian's chromium \
         (apt-get install -y chromium); CI installs it in .ci/run"
    );
}

struct Browser {
    child: Child,
    tx: File,
    rx: mpsc::Receiver<Value>,
    next_id: u64,
    session: Option<String>,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Browser {
    fn launch(dir: &Path) -> Browser {
        let chromium = find_chromium();
        let fin = dir.join("cdp-in");
        let fout = dir.join("cdp-out");
        for f in [&fin, &fout] {
            let st = Command::new("mkfifo").arg(f).status().unwrap();
            assert!(st.success(), "mkfifo failed");
        }
        let profile = dir.join("profile");
        std::fs::create_dir_all(&profile).unwrap();
        let child = Command::new("sh")
            .arg("-c")
            .arg(r#"exec "$0" "$@" 3<"$SVM_CDP_IN" 4>"$SVM_CDP_OUT""#)
            .arg(&chromium)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--no-default-browser-check",
                "--remote-debugging-pipe",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .env("SVM_CDP_IN", &fin)
            .env("SVM_CDP_OUT", &fout)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("cannot start chromium");
        // The shell opens fd 3 (our writer) first, then fd 4 (our reader).
        let tx = OpenOptions::new().write(true).open(&fin).unwrap();
        let out = File::open(&fout).unwrap();
        let (send, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(out);
            loop {
                let mut buf = Vec::new();
                match r.read_until(0, &mut buf) {
                    Ok(0) | Err(_) => return,
                    Ok(_) => {
                        if buf.last() == Some(&0) {
                            buf.pop();
                        }
                        if let Ok(v) = serde_json::from_slice::<Value>(&buf) {
                            if send.send(v).is_err() {
                                return;
                            }
                        }
                    }
                }
            }
        });
        Browser {
            child,
            tx,
            rx,
            next_id: 1,
            session: None,
        }
    }

    fn call_in(&mut self, session: Option<String>, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        self.tx.write_all(&bytes).unwrap();
        self.tx.flush().unwrap();
        let t0 = Instant::now();
        loop {
            let left = WAIT.saturating_sub(t0.elapsed());
            let v = self
                .rx
                .recv_timeout(left)
                .unwrap_or_else(|_| panic!("no answer from chromium to {method}"));
            if v["id"] == json!(id) {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
    }

    fn browser_call(&mut self, method: &str, params: Value) -> Value {
        self.call_in(None, method, params)
    }

    fn call(&mut self, method: &str, params: Value) -> Value {
        let s = self.session.clone();
        self.call_in(s, method, params)
    }

    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        );
        r["result"]["value"].clone()
    }

    fn wait_for(&mut self, expr: &str, want: Value) {
        let t0 = Instant::now();
        loop {
            let v = self.eval(expr);
            if v == want {
                return;
            }
            assert!(
                t0.elapsed() < WAIT,
                "waited for {expr} == {want}, still {v}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Polls `expr` until it reads `want` or `within` has passed; the last value read.
    fn poll(&mut self, expr: &str, want: &Value, within: Duration) -> Value {
        let t0 = Instant::now();
        loop {
            let v = self.eval(expr);
            if &v == want || t0.elapsed() >= within {
                return v;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits until a new page of the same origin (`url`) reads `expr` as `want`: what a new page
    /// of the same study reads from local storage. Chromium hands a page's localStorage writes to
    /// its browser process asynchronously, and a page reads its storage once, when it loads; so a
    /// new tab that read none is closed and another opened. In about one run in ten, headless
    /// Chromium's new tabs read an empty storage for the whole wait while the first tab's holds
    /// the answers (`localStorage.length` 1 there, 0 in every new tab, same URL); after
    /// [`NEW_TAB_TRIES`] such tabs the first tab itself loads the study anew, as a reload or a
    /// reopened browser would, and must read them.
    fn wait_for_in_other_page(&mut self, url: &str, expr: &str, want: Value) {
        /// How long one page is given to load and show the stored state.
        const PAGE_WAIT: Duration = Duration::from_secs(3);
        /// New tabs tried before the first tab loads the study anew.
        const NEW_TAB_TRIES: usize = 3;
        for _ in 0..NEW_TAB_TRIES {
            let target =
                self.browser_call("Target.createTarget", json!({"url": url}))["targetId"].clone();
            let att = self.browser_call(
                "Target.attachToTarget",
                json!({"targetId": target, "flatten": true}),
            );
            let mine = self
                .session
                .replace(att["sessionId"].as_str().unwrap().to_owned());
            let v = self.poll(expr, &want, PAGE_WAIT);
            self.session = mine;
            self.browser_call("Target.closeTarget", json!({"targetId": target}));
            if v == want {
                return;
            }
        }
        self.call("Page.navigate", json!({"url": url}));
        self.wait_for(expr, want);
    }

    fn key(&mut self, key: &str) {
        let (code, vk, text) = match key {
            "ArrowLeft" => ("ArrowLeft", 37, ""),
            "ArrowRight" => ("ArrowRight", 39, ""),
            "ArrowDown" => ("ArrowDown", 40, ""),
            "Enter" => ("Enter", 13, "\r"),
            "Backspace" => ("Backspace", 8, ""),
            "1" => ("Digit1", 49, "1"),
            "2" => ("Digit2", 50, "2"),
            "3" => ("Digit3", 51, "3"),
            "e" => ("KeyE", 69, "e"),
            other => panic!("no key code for {other}"),
        };
        let mut down = json!({"type": "keyDown", "key": key, "code": code,
            "windowsVirtualKeyCode": vk, "nativeVirtualKeyCode": vk});
        if !text.is_empty() {
            down["text"] = json!(text);
        }
        self.call("Input.dispatchKeyEvent", down);
        self.call(
            "Input.dispatchKeyEvent",
            json!({"type": "keyUp", "key": key, "code": code,
                "windowsVirtualKeyCode": vk, "nativeVirtualKeyCode": vk}),
        );
    }
}

fn wait_for_file(dir: &Path, ext: &str) -> PathBuf {
    let t0 = Instant::now();
    loop {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let p = e.path();
                if p.extension().is_some_and(|x| x == ext) {
                    return p;
                }
            }
        }
        assert!(
            t0.elapsed() < WAIT,
            "no .{ext} file appeared in {}",
            dir.display()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Three copies of the demo photo and a study of one comparison over them (`extra`: more
/// `ab-pairs` arguments); the key's pairs.
fn make_study(dir: &Path, extra: &[&str]) -> (PathBuf, Vec<Value>) {
    let photos = dir.join("photos");
    std::fs::create_dir_all(&photos).unwrap();
    for i in 1..=3 {
        std::fs::copy(
            root().join("assets/demo/vtest.jpg"),
            photos.join(format!("s{i}.jpg")),
        )
        .unwrap();
        std::fs::copy(
            root().join("assets/demo/vtest.objects.json"),
            photos.join(format!("s{i}.objects.json")),
        )
        .unwrap();
    }
    let study = dir.join("study");
    let st = bin()
        .arg("ab-pairs")
        .arg(photos.join("*.jpg"))
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args(["--height", "1.0", "--place", "largest"])
        .args(["--a", "method=map", "--b", "camera-height=x0.6"])
        .args(["--seed", "7", "-o"])
        .arg(&study)
        .args(extra)
        .output()
        .unwrap();
    assert_ok(&st);
    let key: Value =
        serde_json::from_str(&std::fs::read_to_string(study.join("key.json")).unwrap()).unwrap();
    let pairs = key["pairs"].as_array().unwrap().clone();
    assert_eq!(pairs.len(), 3);
    // The page has no A/B information.
    let page = std::fs::read_to_string(study.join("index.html")).unwrap();
    assert!(!page.contains("camera-height"));
    (study, pairs)
}

/// Chromium on the study page with downloads into `DIR/downloads`, participant `who` started,
/// the first pair shown.
fn open_page(dir: &Path, study: &Path, who: &str) -> (Browser, PathBuf) {
    let downloads = dir.join("downloads");
    std::fs::create_dir_all(&downloads).unwrap();
    let mut b = Browser::launch(dir);
    b.browser_call(
        "Browser.setDownloadBehavior",
        json!({"behavior": "allow", "downloadPath": downloads.to_str().unwrap()}),
    );
    let targets = b.browser_call("Target.getTargets", json!({}));
    let target = targets["targetInfos"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["type"] == "page")
        .map(|t| t["targetId"].clone())
        .unwrap_or_else(|| {
            b.browser_call("Target.createTarget", json!({"url": "about:blank"}))["targetId"].clone()
        });
    let att = b.browser_call(
        "Target.attachToTarget",
        json!({"targetId": target, "flatten": true}),
    );
    b.session = Some(att["sessionId"].as_str().unwrap().to_owned());
    b.call("Page.enable", json!({}));
    let url = format!("file://{}", study.join("index.html").display());
    b.call("Page.navigate", json!({"url": url}));
    b.wait_for(
        "document.readyState === 'complete' && !!window.svmStudy",
        json!(true),
    );
    // Images load from the folder, offline.
    b.wait_for(
        "document.getElementById('intro').classList.contains('hidden')",
        json!(false),
    );
    b.call("Input.insertText", json!({"text": who}));
    b.key("Enter");
    b.wait_for("document.body.dataset.pair", json!("p001"));
    b.wait_for(
        "(() => { const i = document.getElementById('left'); return i.complete && i.naturalWidth; })()",
        json!(768),
    );
    (b, downloads)
}

/// Whether an element is shown (it and no ancestor hidden).
const SHOWN: &str = "((id) => { for (let e = document.getElementById(id); e; e = e.parentElement) { if (e.classList.contains('hidden')) return false; } return true; })";

#[test]
fn study_page_answers_export_and_report() {
    let dir = scratch("study-browser");
    let (study, pairs) = make_study(&dir, &[]);
    let (mut b, downloads) = open_page(&dir, &study, "ann");
    // The key hints are on every pair; without --allow-tie there is no "can't tell", and its
    // key does nothing.
    b.wait_for(&format!("{SHOWN}('keys')"), json!(true));
    b.wait_for(&format!("{SHOWN}('tie')"), json!(false));
    b.key("3");
    b.wait_for("document.body.dataset.pair", json!("p001"));

    // Answer: p001 left (arrow), p002 right (arrow) then undo and answer left with "1"; a new
    // page of the study (a reload, a browser reopened) continues from local storage at p003,
    // answered there right with "2".
    b.key("ArrowLeft");
    b.wait_for("document.body.dataset.pair", json!("p002"));
    b.key("ArrowRight");
    b.wait_for("document.body.dataset.pair", json!("p003"));
    b.key("Backspace");
    b.wait_for("document.body.dataset.pair", json!("p002"));
    b.key("1");
    b.wait_for("document.body.dataset.pair", json!("p003"));
    let url = format!("file://{}", study.join("index.html").display());
    // The new page is a second tab first rather than a reload of this one: twice under CPU load
    // a reloaded page read an older state than the one its last writes had stored (once from
    // before its last two answers, once empty) while a second page read the stored one; and
    // where new tabs read none, this tab loads the study anew (see `wait_for_in_other_page`).
    b.wait_for_in_other_page(
        &url,
        "document.readyState === 'complete' && !!window.svmStudy && document.body.dataset.answered + ':' + document.body.dataset.pair",
        json!("2:p003"),
    );
    b.wait_for("document.body.dataset.pair", json!("p003"));
    b.key("2");
    b.wait_for("document.body.dataset.answered", json!("3"));
    b.wait_for(
        "document.getElementById('done').classList.contains('hidden')",
        json!(false),
    );
    b.key("e");
    let csv = wait_for_file(&downloads, "csv");
    drop(b);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "participant,pair,choice,response_ms,answered_at");
    assert_eq!(lines.len(), 4, "{text}");
    assert!(lines[1].starts_with("ann,p001,left,"), "{text}");
    assert!(lines[2].starts_with("ann,p002,left,"), "{text}");
    assert!(lines[3].starts_with("ann,p003,right,"), "{text}");

    // The expected counts, from the key.
    let chose = [("p001", "left"), ("p002", "left"), ("p003", "right")];
    let mut want_a = 0;
    for (id, side) in chose {
        let p = pairs.iter().find(|p| p["pair"] == id).unwrap();
        let a_left = p["left"] == "A";
        if (side == "left") == a_left {
            want_a += 1;
        }
    }
    let st = bin()
        .arg("ab-report")
        .arg(&csv)
        .arg("--key")
        .arg(study.join("key.json"))
        .arg("--json")
        .output()
        .unwrap();
    assert_ok(&st);
    let rep: Value = serde_json::from_slice(&st.stdout).unwrap();
    let c = &rep["comparisons"][0];
    assert_eq!(c["overall"]["n"], 3);
    assert_eq!(c["overall"]["a"], want_a);
    assert_eq!(c["overall"]["b"], 3 - want_a);
    assert_eq!(c["participants"]["ann"]["a"], want_a);
    assert_eq!(rep["participants"], 1);
    // And the table.
    let st = bin()
        .arg("ab-report")
        .arg(&csv)
        .arg("--key")
        .arg(study.join("key.json"))
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&st.stdout);
    assert!(
        table.contains("camera-height=x0.6") && table.contains("ann"),
        "{table}"
    );
}

/// Issue 19.5: `ab-pairs --allow-tie` pages offer "can't tell" (key and button), with the key
/// hints on every pair; `tie` answers reach the CSV, and `ab-report` counts them apart and tests
/// the rest.
#[test]
fn allow_tie_pages_offer_cant_tell() {
    let dir = scratch("study-browser-tie");
    let (study, pairs) = make_study(&dir, &["--allow-tie"]);
    let (mut b, downloads) = open_page(&dir, &study, "bea");
    b.wait_for(&format!("{SHOWN}('tie')"), json!(true));
    b.wait_for(
        "document.getElementById('keys').textContent.includes(\"can't tell\")",
        json!(true),
    );
    // p001 can't tell with "3", p002 with the button, p003 left with the arrow; the hints stay.
    b.key("3");
    b.wait_for("document.body.dataset.pair", json!("p002"));
    b.wait_for(&format!("{SHOWN}('keys') && {SHOWN}('tie')"), json!(true));
    b.eval("document.getElementById('tie').click()");
    b.wait_for("document.body.dataset.pair", json!("p003"));
    b.key("ArrowDown");
    b.wait_for("document.body.dataset.answered", json!("3"));
    // Undo the last tie and answer left instead.
    b.key("Backspace");
    b.wait_for("document.body.dataset.pair", json!("p003"));
    b.key("ArrowLeft");
    b.wait_for("document.body.dataset.answered", json!("3"));
    b.key("e");
    let csv = wait_for_file(&downloads, "csv");
    drop(b);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    assert!(lines[1].starts_with("bea,p001,tie,"), "{text}");
    assert!(lines[2].starts_with("bea,p002,tie,"), "{text}");
    assert!(lines[3].starts_with("bea,p003,left,"), "{text}");
    let p3 = pairs.iter().find(|p| p["pair"] == "p003").unwrap();
    let want_a = u64::from(p3["left"] == "A");
    let st = bin()
        .arg("ab-report")
        .arg(&csv)
        .arg("--key")
        .arg(study.join("key.json"))
        .arg("--json")
        .output()
        .unwrap();
    assert_ok(&st);
    let rep: Value = serde_json::from_slice(&st.stdout).unwrap();
    let c = &rep["comparisons"][0]["overall"];
    assert_eq!(c["ties"], 2, "{rep}");
    assert_eq!(c["n"], 1, "{rep}");
    assert_eq!(c["a"], want_a, "{rep}");
    // One answer that chose: p = 1 whichever side.
    assert!(
        (c["p_value"].as_f64().unwrap() - 1.0).abs() < 1e-12,
        "{rep}"
    );
}
