//! An on-disk cache of data derived from inputs alone (a prop's contact-shadow map), so that a
//! later run with the same input skips the work. It is an optimisation only: every read is
//! checked by its caller, any failure (no cache folder, a missing, torn or foreign file, a
//! read-only disk) means "compute it", and nothing here is ever an error of the command.
//!
//! Entries are files named by the SHA-256 of everything they were computed from
//! ([`key`]), written to a temporary file and renamed into place, so that a reader sees a whole
//! file or none; concurrent writers of one key write the same bytes.
//!
//! # Where
//! `$SVM_INSERT_CACHE_DIR` if set (set empty, the cache is off), else
//! `$XDG_CACHE_HOME/svm-insert`, else `$HOME/.cache/svm-insert` ([`dir`]).

use std::fs;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use sha2::{Digest, Sha256};

/// The environment variable that names the cache folder (empty: no cache).
pub const CACHE_DIR_ENV: &str = "SVM_INSERT_CACHE_DIR";

/// The cache folder, if there is one (see the module doc).
pub fn dir() -> Option<PathBuf> {
    if let Some(v) = std::env::var_os(CACHE_DIR_ENV) {
        return (!v.is_empty()).then(|| PathBuf::from(v));
    }
    let base = match std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()) {
        Some(x) => PathBuf::from(x),
        None => PathBuf::from(std::env::var_os("HOME").filter(|v| !v.is_empty())?).join(".cache"),
    };
    Some(base.join("svm-insert"))
}

/// SHA-256 of `parts`, each prefixed by its length (so that no two different lists of parts
/// hash alike by running into each other), as lower-case hex.
pub fn key(parts: &[&[u8]]) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn entry(kind: &str, key: &str) -> Option<PathBuf> {
    Some(dir()?.join(kind).join(format!("{key}.bin")))
}

/// The bytes stored under `kind`/`key`, if any (unchecked: the caller validates them).
pub fn read(kind: &str, key: &str) -> Option<Vec<u8>> {
    fs::read(entry(kind, key)?).ok()
}

/// Stores `bytes` under `kind`/`key`, best effort: `false` if it could not (no cache folder, a
/// read-only disk); a reader then simply finds nothing. No `fsync`: a file torn by a crash is
/// caught by the reader's checks.
pub fn write(kind: &str, key: &str, bytes: &[u8]) -> bool {
    static SERIAL: AtomicU64 = AtomicU64::new(0);
    let Some(path) = entry(kind, key) else {
        return false;
    };
    let Some(folder) = path.parent() else {
        return false;
    };
    let tmp = folder.join(format!(
        ".{key}.tmp-{}-{}",
        std::process::id(),
        SERIAL.fetch_add(1, Ordering::Relaxed)
    ));
    let written = fs::create_dir_all(folder).is_ok()
        && fs::File::create(&tmp)
            .and_then(|mut f| f.write_all(bytes))
            .is_ok()
        && fs::rename(&tmp, &path).is_ok();
    if !written {
        let _ = fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_separate_their_parts() {
        assert_eq!(key(&[b"ab", b"c"]), key(&[b"ab", b"c"]));
        assert_ne!(key(&[b"ab", b"c"]), key(&[b"a", b"bc"]));
        assert_eq!(key(&[]).len(), 64);
    }
}
