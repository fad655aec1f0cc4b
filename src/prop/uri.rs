//! Safe resolution of the URIs and paths an asset refers to: relative paths inside the asset's
//! folder and `data:` URIs only; capped reads.
//!
//! # Conventions
//! A reference is resolved against the folder of the asset file that contains it. It is refused,
//! before anything is opened, when it is absolute (`/…`, `\…`, `C:…`), has a URI scheme (`file:`,
//! `http:`, …; `data:` is decoded instead), or has a `..` segment; `/` and `\` both separate
//! segments. After that lexical check, a target that exists is canonicalised (this only reads
//! metadata) and refused when symbolic links put it outside the canonical asset folder.
//!
//! Files are read through a [`Files`] source: the file system ([`Disk`]) or a [`MemoryFolder`]
//! (an asset and the files beside it held in memory, for tests and fuzzing); both go through the
//! same lexical checks, and both cap what they return at [`MAX_FILE_BYTES`].

use std::collections::HashMap;
use std::io::Read;
use std::path::{Component, Path, PathBuf};

use super::{PropError, Result, MAX_DATA_URI_BYTES, MAX_FILE_BYTES};

/// Where the loaders read an asset and the files it refers to from.
pub(super) trait Files {
    /// The whole file at `path` (already resolved), capped at [`MAX_FILE_BYTES`].
    fn read(&self, path: &Path) -> Result<Vec<u8>>;
    /// True when `full` (inside `folder` lexically) is really outside it, through symbolic links.
    fn leaves_folder(&self, folder: &Path, full: &Path) -> bool;
}

/// The file system.
pub(super) struct Disk;

impl Files for Disk {
    fn read(&self, path: &Path) -> Result<Vec<u8>> {
        read_capped(path, path)
    }

    fn leaves_folder(&self, folder: &Path, full: &Path) -> bool {
        match (folder.canonicalize(), full.canonicalize()) {
            (Ok(real_folder), Ok(real_full)) => !real_full.starts_with(&real_folder),
            _ => false,
        }
    }
}

/// A virtual folder of files held in memory: an asset and the buffers, materials and textures
/// it refers to, by relative path (`/`-separated; `./` prefixes are ignored). Loading from it
/// ([`super::Prop::load_from_memory`]) applies the same reference checks as loading from disk: a
/// reference with `..`, an absolute path or a scheme is refused even when the folder holds a file
/// of that name. There are no symbolic links in it.
#[derive(Debug, Clone, Default)]
pub struct MemoryFolder {
    files: HashMap<PathBuf, Vec<u8>>,
}

impl MemoryFolder {
    /// An empty folder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the file `name` (a relative path).
    pub fn insert(&mut self, name: impl AsRef<Path>, bytes: Vec<u8>) {
        self.files.insert(normalise(name.as_ref()), bytes);
    }

    /// Number of files held.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// True when no file is held.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

/// `path` without `.` segments and roots, so `./a/b` and `a/b` name the same file.
fn normalise(path: &Path) -> PathBuf {
    path.components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s),
            _ => None,
        })
        .collect()
}

impl Files for MemoryFolder {
    fn read(&self, path: &Path) -> Result<Vec<u8>> {
        let bytes = self
            .files
            .get(&normalise(path))
            .ok_or_else(|| PropError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "no such file in the in-memory folder",
                ),
            })?;
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(PropError::TooLarge {
                path: path.to_path_buf(),
                what: "the file size in bytes",
                size: bytes.len() as u64,
                limit: MAX_FILE_BYTES,
            });
        }
        Ok(bytes.clone())
    }

    fn leaves_folder(&self, _folder: &Path, _full: &Path) -> bool {
        false
    }
}

/// Reads a whole file, refusing files over [`MAX_FILE_BYTES`] (checked on the metadata and again
/// while reading, in case the file grows).
fn read_capped(path: &Path, names: &Path) -> Result<Vec<u8>> {
    let io = |source| PropError::Io {
        path: names.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let too_large = |size| PropError::TooLarge {
        path: names.to_path_buf(),
        what: "the file size in bytes",
        size,
        limit: MAX_FILE_BYTES,
    };
    if len > MAX_FILE_BYTES {
        return Err(too_large(len));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Where a resolved reference points.
pub(super) enum Target {
    /// A file inside the asset's folder.
    File(PathBuf),
    /// The decoded payload of a `data:` URI (its media type is not needed: textures are
    /// recognised by their magic bytes).
    Data { bytes: Vec<u8> },
}

/// Resolves a glTF URI (RFC 3986 reference, percent-encoded) found in `asset`.
pub(super) fn resolve_uri(files: &dyn Files, asset: &Path, uri: &str) -> Result<Target> {
    if let Some(rest) = uri.strip_prefix("data:") {
        return decode_data_uri(asset, rest);
    }
    if has_scheme(uri) {
        return Err(unsafe_path(
            asset,
            uri,
            "only relative paths and data: URIs are allowed",
        ));
    }
    let decoded =
        percent_decode(uri).ok_or_else(|| unsafe_path(asset, uri, "bad percent-encoding"))?;
    resolve_relative(files, asset, uri, &decoded).map(Target::File)
}

/// Resolves a plain relative path (OBJ `mtllib`, MTL `map_Kd`) found in `asset`.
pub(super) fn resolve_path(files: &dyn Files, asset: &Path, reference: &str) -> Result<PathBuf> {
    if has_scheme(reference) {
        return Err(unsafe_path(
            asset,
            reference,
            "only relative paths are allowed",
        ));
    }
    resolve_relative(files, asset, reference, reference)
}

fn unsafe_path(asset: &Path, uri: &str, why: &'static str) -> PropError {
    PropError::UnsafePath {
        path: asset.to_path_buf(),
        uri: uri.to_string(),
        why,
    }
}

/// True when `s` starts with `scheme:` (RFC 3986: a letter, then letters, digits, `+`, `-`, `.`).
/// Also true for Windows drive letters (`C:`), which are refused the same way.
fn has_scheme(s: &str) -> bool {
    match s.find(':') {
        Some(colon) => {
            let scheme = &s[..colon];
            let mut chars = scheme.chars();
            matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
                && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'))
        }
        None => false,
    }
}

/// The lexical and symlink checks; `shown` is the reference as written (for the error).
fn resolve_relative(
    files: &dyn Files,
    asset: &Path,
    shown: &str,
    reference: &str,
) -> Result<PathBuf> {
    if reference.is_empty() {
        return Err(unsafe_path(asset, shown, "empty path"));
    }
    if reference.contains('\0') {
        return Err(unsafe_path(asset, shown, "NUL in path"));
    }
    if reference.starts_with('/') || reference.starts_with('\\') {
        return Err(unsafe_path(asset, shown, "absolute paths are not allowed"));
    }
    let mut rel = PathBuf::new();
    for segment in reference.split(['/', '\\']) {
        match segment {
            "" | "." => {}
            ".." => {
                return Err(unsafe_path(
                    asset,
                    shown,
                    "`..` would leave the asset's folder",
                ));
            }
            s => rel.push(s),
        }
    }
    // Second line of defence: a segment that the platform still reads as a root, a prefix or a
    // parent (e.g. a Windows drive) is refused too.
    if rel.components().any(|c| !matches!(c, Component::Normal(_))) {
        return Err(unsafe_path(asset, shown, "not a plain relative path"));
    }
    if rel.as_os_str().is_empty() {
        return Err(unsafe_path(asset, shown, "empty path"));
    }
    let folder = asset_folder(asset);
    let full = folder.join(&rel);
    if files.leaves_folder(&folder, &full) {
        return Err(unsafe_path(
            asset,
            shown,
            "a symbolic link leads outside the asset's folder",
        ));
    }
    Ok(full)
}

/// The folder that holds `asset` (`.` for a bare file name).
pub(super) fn asset_folder(asset: &Path) -> PathBuf {
    match asset.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Decodes the part of a data URI after `data:`: `[<media type>][;base64],<data>`.
fn decode_data_uri(asset: &Path, rest: &str) -> Result<Target> {
    let bad = |why| PropError::BadDataUri {
        path: asset.to_path_buf(),
        why,
    };
    let (header, data) = rest
        .split_once(',')
        .ok_or(bad("no ',' after the media type"))?;
    // Base64 grows data by 4/3, percent-encoding by up to 3: refuse before decoding anything.
    let too_large = |size: u64| PropError::TooLarge {
        path: asset.to_path_buf(),
        what: "a data URI's payload in bytes",
        size,
        limit: MAX_DATA_URI_BYTES as u64,
    };
    let is_base64 = header.ends_with(";base64");
    let bytes = if is_base64 {
        let estimate = (data.len() as u64 / 4) * 3;
        if estimate > MAX_DATA_URI_BYTES as u64 + 3 {
            return Err(too_large(estimate));
        }
        base64_decode(data).ok_or(bad("invalid base64"))?
    } else {
        percent_decode(data)
            .ok_or(bad("invalid percent-encoding"))?
            .into_bytes()
    };
    if bytes.len() > MAX_DATA_URI_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(Target::Data { bytes })
}

/// Standard base64 (RFC 4648 §4) with optional `=` padding; `None` on any other character.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    fn value(c: u8) -> Option<u32> {
        match c {
            b'A'..=b'Z' => Some(u32::from(c - b'A')),
            b'a'..=b'z' => Some(u32::from(c - b'a') + 26),
            b'0'..=b'9' => Some(u32::from(c - b'0') + 52),
            b'+' => Some(62),
            b'/' => Some(63),
            _ => None,
        }
    }
    let trimmed = s.trim_end_matches('=');
    if s.len() - trimmed.len() > 2 {
        return None;
    }
    let bytes = trimmed.as_bytes();
    if bytes.len() % 4 == 1 {
        return None;
    }
    let mut out = Vec::with_capacity(bytes.len() / 4 * 3 + 2);
    for chunk in bytes.chunks(4) {
        let mut acc = 0u32;
        for (k, &c) in chunk.iter().enumerate() {
            acc |= value(c)? << (18 - 6 * k);
        }
        let [_, b0, b1, b2] = acc.to_be_bytes();
        out.push(b0);
        if chunk.len() > 2 {
            out.push(b1);
        }
        if chunk.len() > 3 {
            out.push(b2);
        }
    }
    Some(out)
}

/// Decodes `%XX` escapes; `None` on a malformed escape or a result that is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = s.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_known_vectors() {
        // RFC 4648 §10 test vectors.
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64_decode(enc).as_deref(), Some(plain.as_bytes()));
        }
        assert!(base64_decode("Zm9v!").is_none());
        assert!(base64_decode("Z").is_none());
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.png").as_deref(), Some("a b.png"));
        assert_eq!(percent_decode("%2e%2e/x").as_deref(), Some("../x"));
        assert!(percent_decode("%zz").is_none());
        assert!(percent_decode("%2").is_none());
    }

    #[test]
    fn escaping_references_are_refused() {
        let asset = Path::new("/nonexistent/dir/model.gltf");
        for uri in [
            "../secret.bin",
            "a/../../secret.bin",
            "%2e%2e/secret.bin",
            "/etc/passwd",
            "\\windows\\x",
            "..\\x.bin",
            "file:///etc/passwd",
            "file:secret.bin",
            "http://example.com/x.bin",
            "C:/x.bin",
            "",
        ] {
            assert!(
                matches!(
                    resolve_uri(&Disk, asset, uri),
                    Err(PropError::UnsafePath { .. })
                ),
                "{uri}"
            );
        }
        match resolve_uri(&Disk, asset, "tex/a%20b.png") {
            Ok(Target::File(p)) => assert_eq!(p, Path::new("/nonexistent/dir/tex/a b.png")),
            _ => panic!("relative URI refused"),
        }
    }
}
