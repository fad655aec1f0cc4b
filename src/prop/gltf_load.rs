//! The glTF 2.0 loader (`.glb` and `.gltf`).
//!
//! # Conventions
//! See the parent module. The `gltf` crate parses and validates the JSON (and the GLB container);
//! buffers and images are fetched here, through [`super::uri`], never by the `gltf` crate's own
//! importer, and accessors are decoded here with every range checked, so a hostile file can
//! neither make the loader read outside its folder nor index outside its buffers. The default
//! scene is loaded (else the first scene, else every root node); triangle lists, strips and fans
//! are kept, points and lines are skipped. Sparse accessors and accessors without a buffer view
//! are refused as unsupported.

use std::collections::HashMap;
use std::path::Path;

use glam::Mat4;
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use super::uri::{resolve_uri, Files, Target};
use super::{
    decode_texture, flat_shade, transform_primitive, AlphaMode, Budget, Material, Primitive, Prop,
    PropError, Result, Texture, DEFAULT_BASE_COLOR, MAX_NODE_DEPTH, MAX_TEXTURE_SIDE,
};

/// Most texels decoded over all of one prop's textures: the area of one
/// [`MAX_TEXTURE_SIDE`]² texture (256 MiB as RGBA8), so a file cannot exhaust memory with many
/// large images.
const MAX_TOTAL_TEXELS: u64 = MAX_TEXTURE_SIDE as u64 * MAX_TEXTURE_SIDE as u64;

/// The GLB header: magic `glTF`, version and total length, three little-endian u32s (glTF 2.0
/// spec, "Binary glTF Layout").
const GLB_HEADER_BYTES: usize = 12;

/// Refuses a GLB whose header declares a total length shorter than the header itself: the `gltf`
/// crate (1.4) subtracts the header size from it unchecked, which overflows (a panic with
/// overflow checks, found by fuzzing: `tests/fuzz_regressions/glb/`).
fn check_glb_header(path: &Path, bytes: &[u8]) -> Result<()> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    if let Some(len) = bytes.get(8..GLB_HEADER_BYTES) {
        let declared = u32::from_le_bytes([len[0], len[1], len[2], len[3]]);
        if (declared as usize) < GLB_HEADER_BYTES {
            return Err(PropError::BadGlb {
                path: path.to_path_buf(),
                why: format!(
                    "the header declares a total length of {declared} bytes, less than the \
                     {GLB_HEADER_BYTES}-byte header"
                ),
            });
        }
    }
    Ok(())
}

/// Loads a `.glb` or `.gltf` file.
pub(super) fn load(files: &dyn Files, path: &Path) -> Result<Prop> {
    let bytes = files.read(path)?;
    let gltf_error = |source| PropError::Gltf {
        path: path.to_path_buf(),
        source,
    };
    check_glb_header(path, &bytes)?;
    // Parse, check what the `gltf` crate's validation would index unchecked, then validate.
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(&bytes).map_err(gltf_error)?;
    drop(bytes);
    let json = document.into_json();
    check_unvalidated(&json).map_err(gltf_error)?;
    let gltf = gltf::Gltf {
        document: gltf::Document::from_json(json).map_err(gltf_error)?,
        blob,
    };
    let mut loader = Loader {
        files,
        path,
        buffers: Vec::new(),
        textures: HashMap::new(),
        texels: 0,
        budget: Budget::default(),
        prop: Prop::default(),
    };
    loader.load_buffers(&gltf.document, gltf.blob)?;
    let doc = &gltf.document;
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    if let Some(slot) = is_child.get_mut(c.index()) {
                        *slot = true;
                    }
                }
            }
            doc.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    let mut stack = Vec::new();
    for root in roots {
        loader.visit(&root, Mat4::IDENTITY, &mut stack)?;
    }
    Ok(loader.prop)
}

/// Fails (as a glTF validation error) on what the `gltf` crate (1.4) does not validate but
/// unwraps or indexes unchecked, panicking (both found by fuzzing, inputs in
/// `tests/fuzz_regressions/gltf/`): a primitive attribute naming an accessor that does not exist
/// (its validation looks up `POSITION` without a bounds check), and an image with neither a `uri`
/// nor a `bufferView`, or a `bufferView` (with or without a `uri`) without the `mimeType` the spec
/// then requires (`Image::source` unwraps them).
fn check_unvalidated(json: &gltf::json::Root) -> std::result::Result<(), gltf::Error> {
    let mut errors = Vec::new();
    for (i, image) in json.images.iter().enumerate() {
        let path = || gltf::json::Path::new().field("images").index(i);
        match (&image.uri, &image.buffer_view, &image.mime_type) {
            (None, None, _) => {
                errors.push((path().field("uri"), gltf::json::validation::Error::Missing))
            }
            (_, Some(_), None) => errors.push((
                path().field("mimeType"),
                gltf::json::validation::Error::Missing,
            )),
            _ => {}
        }
    }
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            for (semantic, index) in &primitive.attributes {
                if index.value() >= json.accessors.len() {
                    let name = match semantic {
                        gltf::json::validation::Checked::Valid(s) => s.to_string(),
                        gltf::json::validation::Checked::Invalid => "?".to_string(),
                    };
                    errors.push((
                        gltf::json::Path::new()
                            .field("meshes")
                            .index(m)
                            .field("primitives")
                            .index(p)
                            .field("attributes")
                            .key(&name),
                        gltf::json::validation::Error::IndexOutOfBounds,
                    ));
                }
            }
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(gltf::Error::Validation(errors))
    }
}

struct Loader<'a> {
    files: &'a dyn Files,
    path: &'a Path,
    buffers: Vec<Vec<u8>>,
    /// Decoded base-colour textures by image index.
    textures: HashMap<usize, Texture>,
    /// Texels decoded so far (against [`MAX_TOTAL_TEXELS`]).
    texels: u64,
    budget: Budget,
    prop: Prop,
}

/// A checked, strided view of an accessor's elements.
struct Elements<'b> {
    data: &'b [u8],
    stride: usize,
    count: usize,
    data_type: DataType,
    normalized: bool,
}

impl Elements<'_> {
    /// Component `c` of element `i` as f32 (normalised integers mapped to [0, 1] or [−1, 1]).
    fn get(&self, i: usize, c: usize) -> f32 {
        let size = self.data_type.size();
        let at = i * self.stride + c * size;
        let b = &self.data[at..at + size];
        let norm = self.normalized;
        match self.data_type {
            DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            DataType::U8 if norm => f32::from(b[0]) / 255.0,
            DataType::U8 => f32::from(b[0]),
            DataType::I8 if norm => (f32::from(b[0] as i8) / 127.0).max(-1.0),
            DataType::I8 => f32::from(b[0] as i8),
            DataType::U16 if norm => f32::from(u16::from_le_bytes([b[0], b[1]])) / 65535.0,
            DataType::U16 => f32::from(u16::from_le_bytes([b[0], b[1]])),
            DataType::I16 if norm => {
                (f32::from(i16::from_le_bytes([b[0], b[1]])) / 32767.0).max(-1.0)
            }
            DataType::I16 => f32::from(i16::from_le_bytes([b[0], b[1]])),
            DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        }
    }

    /// Element `i` of an integer scalar accessor as u64.
    fn index(&self, i: usize) -> u64 {
        let at = i * self.stride;
        let b = &self.data[at..];
        match self.data_type {
            DataType::U8 => u64::from(b[0]),
            DataType::U16 => u64::from(u16::from_le_bytes([b[0], b[1]])),
            _ => u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        }
    }
}

impl<'a> Loader<'a> {
    fn load_buffers(&mut self, doc: &gltf::Document, blob: Option<Vec<u8>>) -> Result<()> {
        let mut blob = blob;
        for buffer in doc.buffers() {
            let mut data = match buffer.source() {
                gltf::buffer::Source::Bin => blob.take().ok_or_else(|| PropError::Unsupported {
                    path: self.path.to_path_buf(),
                    what: format!(
                        "buffer {} refers to a GLB binary chunk that is missing",
                        buffer.index()
                    ),
                })?,
                gltf::buffer::Source::Uri(uri) => self.fetch(uri)?,
            };
            if data.len() < buffer.length() {
                return Err(PropError::ShortBuffer {
                    path: self.path.to_path_buf(),
                    buffer: buffer.index(),
                    actual: data.len(),
                    declared: buffer.length(),
                });
            }
            data.truncate(buffer.length());
            self.buffers.push(data);
        }
        Ok(())
    }

    /// Bytes behind a URI (file beside the asset or data URI).
    fn fetch(&self, uri: &str) -> Result<Vec<u8>> {
        match resolve_uri(self.files, self.path, uri)? {
            Target::File(p) => self.files.read(&p),
            Target::Data { bytes, .. } => Ok(bytes),
        }
    }

    fn visit(&mut self, node: &gltf::Node, parent: Mat4, stack: &mut Vec<usize>) -> Result<()> {
        if stack.len() >= MAX_NODE_DEPTH || stack.contains(&node.index()) {
            return Err(PropError::BadHierarchy {
                path: self.path.to_path_buf(),
                limit: MAX_NODE_DEPTH,
            });
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                if let Some(mut p) = self.primitive(&primitive)? {
                    transform_primitive(&mut p, &world);
                    self.prop.primitives.push(p);
                }
            }
        }
        stack.push(node.index());
        for child in node.children() {
            self.visit(&child, world, stack)?;
        }
        stack.pop();
        Ok(())
    }

    fn bad(&self, accessor: usize, why: impl Into<String>) -> PropError {
        bad(self.path, accessor, why)
    }

    /// [`elements`] on this file's buffers.
    fn elements(
        &self,
        accessor: &gltf::Accessor,
        dims: Dimensions,
        types: &[DataType],
    ) -> Result<Elements<'_>> {
        elements(self.path, &self.buffers, accessor, dims, types)
    }

    /// Decodes one primitive (in its mesh's local frame), or `None` for points and lines.
    fn primitive(&mut self, primitive: &gltf::Primitive) -> Result<Option<Primitive>> {
        let mode = primitive.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            return Ok(None);
        }
        let pos_acc =
            primitive
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| PropError::Unsupported {
                    path: self.path.to_path_buf(),
                    what: "a triangle primitive without POSITION".to_string(),
                })?;
        let pos = elements(
            self.path,
            &self.buffers,
            &pos_acc,
            Dimensions::Vec3,
            &[DataType::F32],
        )?;
        let n = pos.count;
        let index_acc = match primitive.indices() {
            Some(acc) => Some(elements(
                self.path,
                &self.buffers,
                &acc,
                Dimensions::Scalar,
                &[DataType::U8, DataType::U16, DataType::U32],
            )?),
            None => None,
        };
        let raw_count = index_acc.as_ref().map_or(n, |e| e.count);
        // A list, strip or fan of k indices gives at most 3k triangle-list indices: reserve that
        // before allocating anything, so a huge accessor fails fast.
        self.budget
            .check(self.path, n, raw_count.saturating_mul(3))?;
        let raw_indices: Vec<u64> = match &index_acc {
            Some(e) => (0..e.count).map(|i| e.index(i)).collect(),
            None => (0..n as u64).collect(),
        };
        let tri = triangulate(mode, &raw_indices);
        drop(raw_indices);
        if tri.is_empty() {
            return Ok(None);
        }
        self.budget.take(self.path, n, tri.len())?;
        let mut indices = Vec::with_capacity(tri.len());
        for i in tri {
            if i >= n as u64 {
                return Err(PropError::IndexOutOfRange {
                    path: self.path.to_path_buf(),
                    index: i,
                    vertex_count: n,
                });
            }
            indices.push(i as u32);
        }
        let positions: Vec<[f32; 3]> = (0..n)
            .map(|i| [pos.get(i, 0), pos.get(i, 1), pos.get(i, 2)])
            .collect();
        if positions.iter().flatten().any(|c| !c.is_finite()) {
            return Err(PropError::NonFinitePosition {
                path: self.path.to_path_buf(),
            });
        }

        let material = primitive.material();
        let pbr = material.pbr_metallic_roughness();
        let base_color = if material.index().is_some() {
            pbr.base_color_factor()
        } else {
            DEFAULT_BASE_COLOR
        };
        if base_color.iter().any(|c| !c.is_finite()) {
            return Err(PropError::Unsupported {
                path: self.path.to_path_buf(),
                what: "a non-finite baseColorFactor".to_string(),
            });
        }
        let (texture, uv_set) = match pbr.base_color_texture() {
            Some(info) => (
                Some(self.texture(&info.texture().source())?),
                info.tex_coord(),
            ),
            None => (None, 0),
        };
        let pbr_material = self.material(&material, uv_set)?;
        let uvs: Vec<[f32; 2]> = match primitive.get(&gltf::Semantic::TexCoords(uv_set)) {
            Some(acc) => {
                let e = self.elements(
                    &acc,
                    Dimensions::Vec2,
                    &[DataType::F32, DataType::U8, DataType::U16],
                )?;
                if e.count != n {
                    return Err(self.bad(acc.index(), format!("{} uvs for {n} positions", e.count)));
                }
                if e.data_type != DataType::F32 && !e.normalized {
                    return Err(self.bad(acc.index(), "integer uvs must be normalized"));
                }
                (0..n).map(|i| [e.get(i, 0), e.get(i, 1)]).collect()
            }
            None => vec![[0.0; 2]; n],
        };
        let normals: Option<Vec<[f32; 3]>> = match primitive.get(&gltf::Semantic::Normals) {
            Some(acc) => {
                let e = self.elements(&acc, Dimensions::Vec3, &[DataType::F32])?;
                if e.count != n {
                    return Err(self.bad(
                        acc.index(),
                        format!("{} normals for {n} positions", e.count),
                    ));
                }
                Some(
                    (0..n)
                        .map(|i| {
                            let v = glam::Vec3::new(e.get(i, 0), e.get(i, 1), e.get(i, 2));
                            v.normalize_or(glam::Vec3::Y).to_array()
                        })
                        .collect(),
                )
            }
            None => None,
        };
        let p = match normals {
            Some(normals) => Primitive {
                positions,
                normals,
                uvs,
                indices,
                base_color,
                texture,
                material: pbr_material,
            },
            None => {
                let f = flat_shade(&positions, &uvs, &indices);
                // Flat shading un-indexes: count the extra vertices too.
                self.budget
                    .take(self.path, f.positions.len().saturating_sub(n), 0)?;
                Primitive {
                    positions: f.positions,
                    normals: f.normals,
                    uvs: f.uvs,
                    indices: f.indices,
                    base_color,
                    texture,
                    material: pbr_material,
                }
            }
        };
        Ok(Some(p))
    }

    /// The material beyond the base colour. Its textures must use the base colour's texture
    /// coordinates (`uv_set`; TEXCOORD_0 without a base-colour texture): one set per primitive is
    /// loaded, so a texture on another set is refused.
    fn material(&mut self, m: &gltf::Material, uv_set: u32) -> Result<Material> {
        let pbr = m.pbr_metallic_roughness();
        let finite = |name: &str, v: f32| -> Result<f32> {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(PropError::Unsupported {
                    path: self.path.to_path_buf(),
                    what: format!("a non-finite {name}"),
                })
            }
        };
        let check_set = |name: &str, set: u32| -> Result<()> {
            if set == uv_set {
                Ok(())
            } else {
                Err(PropError::Unsupported {
                    path: self.path.to_path_buf(),
                    what: format!(
                        "a {name} on TEXCOORD_{set} (the base colour uses TEXCOORD_{uv_set})"
                    ),
                })
            }
        };
        let metallic_roughness = match pbr.metallic_roughness_texture() {
            Some(info) => {
                check_set("metallicRoughnessTexture", info.tex_coord())?;
                Some(self.texture(&info.texture().source())?)
            }
            None => None,
        };
        let (normal, normal_scale) = match m.normal_texture() {
            Some(info) => {
                check_set("normalTexture", info.tex_coord())?;
                (Some(self.texture(&info.texture().source())?), info.scale())
            }
            None => (None, 1.0),
        };
        let (occlusion, occlusion_strength) = match m.occlusion_texture() {
            Some(info) => {
                check_set("occlusionTexture", info.tex_coord())?;
                (
                    Some(self.texture(&info.texture().source())?),
                    info.strength(),
                )
            }
            None => (None, 1.0),
        };
        let alpha_mode = match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => {
                AlphaMode::Mask(finite("alphaCutoff", m.alpha_cutoff().unwrap_or(0.5))?)
            }
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        };
        Ok(Material {
            metallic: finite("metallicFactor", pbr.metallic_factor())?.clamp(0.0, 1.0),
            roughness: finite("roughnessFactor", pbr.roughness_factor())?.clamp(0.0, 1.0),
            metallic_roughness,
            normal,
            normal_scale: finite("normalTexture.scale", normal_scale)?,
            occlusion,
            occlusion_strength: finite("occlusionTexture.strength", occlusion_strength)?
                .clamp(0.0, 1.0),
            alpha_mode,
            double_sided: m.double_sided(),
            specular: true,
        })
    }

    /// Decodes (once) the image behind a base-colour texture.
    fn texture(&mut self, image: &gltf::Image) -> Result<Texture> {
        if let Some(t) = self.textures.get(&image.index()) {
            return Ok(t.clone());
        }
        let what = format!("image {}", image.index());
        let bytes: Vec<u8> = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let buffer =
                    self.buffers
                        .get(view.buffer().index())
                        .ok_or_else(|| PropError::Texture {
                            path: self.path.to_path_buf(),
                            what: what.clone(),
                            why: "its buffer was not loaded".to_string(),
                        })?;
                view.offset()
                    .checked_add(view.length())
                    .and_then(|end| buffer.get(view.offset()..end))
                    .ok_or_else(|| PropError::Texture {
                        path: self.path.to_path_buf(),
                        what: what.clone(),
                        why: format!("buffer view {} overruns its buffer", view.index()),
                    })?
                    .to_vec()
            }
            gltf::image::Source::Uri { uri, .. } => self.fetch(uri)?,
        };
        let texture = decode_texture(self.path, &what, &bytes)?;
        let texels = u64::from(texture.width) * u64::from(texture.height);
        self.texels = self.texels.saturating_add(texels);
        if self.texels > MAX_TOTAL_TEXELS {
            return Err(PropError::TooLarge {
                path: self.path.to_path_buf(),
                what: "the total texel count of the textures",
                size: self.texels,
                limit: MAX_TOTAL_TEXELS,
            });
        }
        self.textures.insert(image.index(), texture.clone());
        Ok(texture)
    }
}

fn bad(path: &Path, accessor: usize, why: impl Into<String>) -> PropError {
    PropError::BadAccessor {
        path: path.to_path_buf(),
        accessor,
        why: why.into(),
    }
}

/// Checks that `accessor` fits its buffer view and buffer and has one of the allowed shapes.
fn elements<'b>(
    path: &Path,
    buffers: &'b [Vec<u8>],
    accessor: &gltf::Accessor,
    dims: Dimensions,
    types: &[DataType],
) -> Result<Elements<'b>> {
    let idx = accessor.index();
    if accessor.sparse().is_some() {
        return Err(PropError::Unsupported {
            path: path.to_path_buf(),
            what: format!("sparse accessor {idx}"),
        });
    }
    if accessor.dimensions() != dims || !types.contains(&accessor.data_type()) {
        return Err(bad(
            path,
            idx,
            format!(
                "is {:?} {:?}, expected {:?} of {:?}",
                accessor.dimensions(),
                accessor.data_type(),
                dims,
                types
            ),
        ));
    }
    let view = accessor.view().ok_or_else(|| PropError::Unsupported {
        path: path.to_path_buf(),
        what: format!("accessor {idx} has no buffer view"),
    })?;
    let buffer = buffers
        .get(view.buffer().index())
        .ok_or_else(|| bad(path, idx, "its buffer was not loaded"))?;
    let view_end = view
        .offset()
        .checked_add(view.length())
        .filter(|&e| e <= buffer.len())
        .ok_or_else(|| {
            bad(
                path,
                idx,
                format!(
                    "buffer view {} (bytes {}+{}) overruns its {}-byte buffer",
                    view.index(),
                    view.offset(),
                    view.length(),
                    buffer.len()
                ),
            )
        })?;
    let view_data = &buffer[view.offset()..view_end];
    let elem = accessor.data_type().size() * dims.multiplicity();
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(bad(
            path,
            idx,
            format!("stride {stride} < element size {elem}"),
        ));
    }
    let count = accessor.count();
    if count == 0 {
        return Ok(Elements {
            data: &[],
            stride,
            count,
            data_type: accessor.data_type(),
            normalized: accessor.normalized(),
        });
    }
    let end = stride
        .checked_mul(count - 1)
        .and_then(|x| x.checked_add(elem))
        .and_then(|x| x.checked_add(accessor.offset()))
        .filter(|&e| e <= view_data.len())
        .ok_or_else(|| {
            bad(
                path,
                idx,
                format!(
                    "{count} elements of {elem} bytes (stride {stride}, offset {}) overrun \
                     its {}-byte buffer view",
                    accessor.offset(),
                    view_data.len()
                ),
            )
        })?;
    Ok(Elements {
        data: &view_data[accessor.offset()..end],
        stride,
        count,
        data_type: accessor.data_type(),
        normalized: accessor.normalized(),
    })
}

/// Triangle-list indices for a triangle list, strip or fan (glTF 2.0 spec §3.7.2.1 ordering,
/// which keeps strips and fans counter-clockwise). Trailing indices that make no whole triangle
/// are dropped.
fn triangulate(mode: Mode, idx: &[u64]) -> Vec<u64> {
    match mode {
        Mode::TriangleStrip => {
            let mut out = Vec::with_capacity(idx.len().saturating_sub(2) * 3);
            for i in 0..idx.len().saturating_sub(2) {
                let (b, c) = if i % 2 == 0 {
                    (i + 1, i + 2)
                } else {
                    (i + 2, i + 1)
                };
                out.extend([idx[i], idx[b], idx[c]]);
            }
            out
        }
        Mode::TriangleFan => {
            let mut out = Vec::with_capacity(idx.len().saturating_sub(2) * 3);
            for i in 1..idx.len().saturating_sub(1) {
                out.extend([idx[i], idx[i + 1], idx[0]]);
            }
            out
        }
        _ => idx[..idx.len() - idx.len() % 3].to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_and_fans_become_ccw_lists() {
        assert_eq!(
            triangulate(Mode::TriangleStrip, &[0, 1, 2, 3]),
            vec![0, 1, 2, 1, 3, 2]
        );
        assert_eq!(
            triangulate(Mode::TriangleFan, &[0, 1, 2, 3]),
            vec![1, 2, 0, 2, 3, 0]
        );
        assert_eq!(triangulate(Mode::Triangles, &[0, 1, 2, 3]), vec![0, 1, 2]);
        assert!(triangulate(Mode::TriangleStrip, &[0]).is_empty());
    }
}
