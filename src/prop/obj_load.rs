//! The Wavefront OBJ (+ MTL) loader, on `tobj`.
//!
//! # Conventions
//! See the parent module. Faces are triangulated (fans) and re-indexed to one index per vertex.
//! `mtllib` and `map_Kd` paths are resolved by [`super::uri`] (both relative to the OBJ's
//! folder, never leaving it) and read here, not by `tobj`. From the MTL: `Kd` (linear
//! RGB; missing → [`DEFAULT_DIFFUSE`], or white when a `map_Kd` texture is given), `d` (alpha,
//! default 1) and `map_Kd` (PNG or JPEG; options such as `-s 1 1 1` before the file name are
//! skipped, the file name is the last word). Out-of-range or zero face indices, and negative
//! indices reaching before the first vertex, are `tobj` errors ([`PropError::Obj`]).

use std::cell::RefCell;
use std::collections::HashMap;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::uri::{resolve_path, Files};
use super::{
    decode_texture, flat_shade, Budget, Primitive, Prop, PropError, Result, Texture,
    MAX_TEXTURE_SIDE, MAX_TOTAL_INDICES,
};

/// Diffuse colour of faces without a material or a `Kd`: 0.8 grey, Blender's default material
/// base colour (and its OBJ exporter's `Kd` for it).
const DEFAULT_DIFFUSE: [f32; 3] = [0.8, 0.8, 0.8];
/// Most texels decoded over all of one prop's textures (as for glTF): one
/// [`MAX_TEXTURE_SIDE`]² texture.
const MAX_TOTAL_TEXELS: u64 = MAX_TEXTURE_SIDE as u64 * MAX_TEXTURE_SIDE as u64;

/// Loads an `.obj` file and the `.mtl` files it names.
pub(super) fn load(files: &dyn Files, path: &Path) -> Result<Prop> {
    let bytes = files.read(path)?;
    precheck_faces(path, &bytes)?;
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // The first error met while loading an MTL (tobj's callback cannot return ours).
    let mtl_error: RefCell<Option<PropError>> = RefCell::new(None);
    let loaded = tobj::load_obj_buf(&mut BufReader::new(&bytes[..]), &options, |mtl| {
        match load_mtl(files, path, mtl) {
            Ok(r) => r,
            // A missing or unreadable MTL file is an error too (naming that file).
            Err(e) => {
                mtl_error.borrow_mut().get_or_insert(e);
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    });
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let (models, materials) = loaded.map_err(|source| PropError::Obj {
        path: path.to_path_buf(),
        source,
    })?;
    let materials = materials.map_err(|source| PropError::Obj {
        path: path.to_path_buf(),
        source,
    })?;

    let mut textures: HashMap<PathBuf, Texture> = HashMap::new();
    let mut texels = 0u64;
    let mut budget = Budget::default();
    let mut prop = Prop::default();
    for model in models {
        let mesh = model.mesh;
        if mesh.indices.is_empty() {
            continue;
        }
        let n = mesh.positions.len() / 3;
        budget.take(path, n, mesh.indices.len())?;
        let positions: Vec<[f32; 3]> = mesh
            .positions
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        if positions.iter().flatten().any(|c| !c.is_finite()) {
            return Err(PropError::NonFinitePosition {
                path: path.to_path_buf(),
            });
        }
        if let Some(&bad) = mesh.indices.iter().find(|&&i| i as usize >= n) {
            return Err(PropError::IndexOutOfRange {
                path: path.to_path_buf(),
                index: u64::from(bad),
                vertex_count: n,
            });
        }
        let uvs: Vec<[f32; 2]> = if mesh.texcoords.len() == 2 * n {
            // OBJ's v runs up from the bottom of the image; ours runs down from the top.
            mesh.texcoords
                .chunks_exact(2)
                .map(|c| [c[0], 1.0 - c[1]])
                .collect()
        } else {
            vec![[0.0; 2]; n]
        };
        let material = mesh.material_id.and_then(|i| materials.get(i));
        let pbr = material.map_or_else(crate::prop::Material::default, mtl_material);
        let (base_color, texture) = match material {
            Some(m) => {
                let texture = match &m.diffuse_texture {
                    Some(t) => {
                        let file = texture_file(t);
                        let tex_path = resolve_path(files, path, file)?;
                        let tex = match textures.get(&tex_path) {
                            Some(t) => t.clone(),
                            None => {
                                let bytes = files.read(&tex_path)?;
                                let tex = decode_texture(path, file, &bytes)?;
                                texels = texels
                                    .saturating_add(u64::from(tex.width) * u64::from(tex.height));
                                if texels > MAX_TOTAL_TEXELS {
                                    return Err(PropError::TooLarge {
                                        path: path.to_path_buf(),
                                        what: "the total texel count of the textures",
                                        size: texels,
                                        limit: MAX_TOTAL_TEXELS,
                                    });
                                }
                                textures.insert(tex_path, tex.clone());
                                tex
                            }
                        };
                        Some(tex)
                    }
                    None => None,
                };
                let kd = m.diffuse.unwrap_or(if texture.is_some() {
                    [1.0; 3]
                } else {
                    DEFAULT_DIFFUSE
                });
                let alpha = m.dissolve.unwrap_or(1.0);
                let c = [kd[0], kd[1], kd[2], alpha];
                if c.iter().any(|v| !v.is_finite()) {
                    return Err(PropError::Unsupported {
                        path: path.to_path_buf(),
                        what: format!("a non-finite Kd or d in material {:?}", m.name),
                    });
                }
                (c.map(|v| v.clamp(0.0, 1.0)), texture)
            }
            None => (
                [
                    DEFAULT_DIFFUSE[0],
                    DEFAULT_DIFFUSE[1],
                    DEFAULT_DIFFUSE[2],
                    1.0,
                ],
                None,
            ),
        };
        let primitive = if mesh.normals.len() == 3 * n {
            let normals = mesh
                .normals
                .chunks_exact(3)
                .map(|c| {
                    glam::Vec3::new(c[0], c[1], c[2])
                        .normalize_or(glam::Vec3::Y)
                        .to_array()
                })
                .collect();
            Primitive {
                positions,
                normals,
                uvs,
                indices: mesh.indices,
                base_color,
                texture,
                material: pbr.clone(),
            }
        } else {
            let f = flat_shade(&positions, &uvs, &mesh.indices);
            budget.take(path, f.positions.len().saturating_sub(n), 0)?;
            Primitive {
                positions: f.positions,
                normals: f.normals,
                uvs: f.uvs,
                indices: f.indices,
                base_color,
                texture,
                material: pbr.clone(),
            }
        };
        prop.primitives.push(primitive);
    }
    Ok(prop)
}

/// Counts the triangle-list indices the `f` lines will produce (a face of k corners gives
/// 3(k − 2)) and refuses the file before `tobj` expands it when that exceeds
/// [`MAX_TOTAL_INDICES`]; with one index per corner this also bounds the vertex count.
fn precheck_faces(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut indices = 0usize;
    for line in bytes.split(|&b| b == b'\n') {
        let mut words = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|w| !w.is_empty());
        if words.next() == Some(&b"f"[..]) {
            indices = indices.saturating_add(3 * words.count().saturating_sub(2));
        }
    }
    if indices > MAX_TOTAL_INDICES {
        return Err(PropError::TooLarge {
            path: path.to_path_buf(),
            what: "the index count",
            size: indices as u64,
            limit: MAX_TOTAL_INDICES as u64,
        });
    }
    Ok(())
}

/// MTL statements that `tobj` (4.0) reads with an unchecked conversion to three numbers: with
/// fewer than three values it panics (found by fuzzing: `tests/fuzz_regressions/obj/`).
const MTL_COLOUR_KEYS: [&str; 4] = ["Ka", "Kd", "Ks", "Ke"];

/// Refuses an MTL file with a colour statement of fewer than three values, naming the line.
fn precheck_mtl(path: &Path, bytes: &[u8]) -> Result<()> {
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let text = String::from_utf8_lossy(line);
        let mut words = text.split_whitespace();
        if let Some(key) = words.next().filter(|k| MTL_COLOUR_KEYS.contains(k)) {
            let values = words.count();
            if values < 3 {
                return Err(PropError::BadMtlLine {
                    path: path.to_path_buf(),
                    line: n + 1,
                    why: format!("{key} needs three numbers (r g b), found {values} values"),
                });
            }
        }
    }
    Ok(())
}

/// The file name in a `map_Kd` value: the whole value, or its last word when options come first.
fn texture_file(value: &str) -> &str {
    let v = value.trim();
    if v.starts_with('-') {
        v.split_whitespace().last().unwrap_or(v)
    } else {
        v
    }
}

/// Reads an MTL file named by `mtllib` in `obj`, after checking it stays in the OBJ's folder.
/// The outer error is ours (unsafe path, unreadable or malformed file); the inner result is
/// always `Ok`, in the form `tobj` wants back from its callback.
fn load_mtl(files: &dyn Files, obj: &Path, mtl: &Path) -> Result<tobj::MTLLoadResult> {
    let reference = mtl.to_string_lossy();
    let file = resolve_path(files, obj, &reference)?;
    let bytes = files.read(&file)?;
    precheck_mtl(&file, &bytes)?;
    match tobj::load_mtl_buf(&mut BufReader::new(&bytes[..])) {
        Err(source) => Err(PropError::Obj { path: file, source }),
        ok => Ok(ok),
    }
}

/// The shading of an MTL material: diffuse only (as before materials) unless it has a specular
/// colour `Ks` above zero, then the glTF-like specular shading with the roughness of its Phong
/// exponent `Ns` (`r = √(2 / (Ns + 2))`, the Blinn-Phong ↔ Beckmann correspondence; `Ns` 0 when
/// missing: fully rough), dielectric.
fn mtl_material(m: &tobj::Material) -> crate::prop::Material {
    let ks = m.specular.unwrap_or([0.0; 3]);
    if !ks.iter().any(|&k| k.is_finite() && k > 0.0) {
        return crate::prop::Material::default();
    }
    let ns = m
        .shininess
        .filter(|v| v.is_finite())
        .unwrap_or(0.0)
        .max(0.0);
    crate::prop::Material {
        roughness: (2.0 / (ns + 2.0)).sqrt().clamp(0.0, 1.0),
        specular: true,
        ..crate::prop::Material::default()
    }
}
