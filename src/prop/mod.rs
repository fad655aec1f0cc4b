//! 3D props (glTF 2.0 and OBJ) loaded into a renderer-neutral triangle form, their bounds, and the
//! model matrix that stands them on the ground at a metric height.
//!
//! [`Prop::load`] picks the loader by extension: `.glb`/`.gltf` (glTF 2.0: node hierarchy, several
//! meshes and primitives, metallic-roughness base colour factor and base-colour texture, buffers
//! and images from the GLB binary chunk, from files beside the asset or from `data:` URIs) and
//! `.obj` (+ `.mtl`: diffuse colour `Kd`, dissolve `d`, diffuse texture `map_Kd`).
//!
//! # Conventions
//! * **Frame**: the asset's own frame, right-handed, `y` **up**, lengths in **metres** (the glTF
//!   convention; OBJ files are read the same way). The node hierarchy is already applied: every
//!   [`Primitive`] is in one common prop frame. The *front* of a prop faces `+z` (glTF's convention),
//!   so at zero yaw it faces a camera that looks along `−z`.
//! * **Colours**: `Primitive::base_color` is **linear** RGBA (glTF `baseColorFactor`; for OBJ the
//!   MTL `Kd` is taken as linear RGB and `d` as alpha). Texture texels are **sRGB-encoded** RGBA8
//!   (straight, not premultiplied alpha), row-major, top row first.
//! * **Texture coordinates** follow glTF: origin at the **top-left** of the image, `v` down. OBJ
//!   `vt` (origin bottom-left, `v` up) is converted with `v ← 1 − v`.
//! * **Winding**: triangles are counter-clockwise seen from the side their normal points to. Node
//!   transforms with a negative determinant have their winding flipped so this still holds.
//! * **Normals**: unit length, transformed by the inverse transpose of the node matrix. When an
//!   asset has none, *flat* normals are generated (the glTF 2.0 spec requires flat normals then),
//!   which duplicates vertices so each triangle owns its three.
//! * **Yaw** ([`model_matrix`]): an angle in radians about `+y`, right-handed: positive yaw turns
//!   the prop's front (`+z`) toward `+x`, i.e. counter-clockwise seen from above.
//!
//! # Hostile inputs
//! Loaders never panic and never read outside the asset's folder: any URI or path that is absolute,
//! has a scheme (`file:`, `http:` …, only `data:` is accepted), or climbs with `..` is refused
//! before anything is opened, and a relative path that a symbolic link turns into one outside the
//! folder is refused too. File, data-URI, texture, vertex and index sizes are capped (the `MAX_*`
//! constants), accessor and index ranges are checked, positions must be finite and the prop must
//! have a non-zero height. Each failure is one [`PropError`] naming the file.

mod gltf_load;
mod obj_load;
mod uri;

pub use uri::MemoryFolder;
use uri::{Disk, Files};

use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Vec2, Vec3};
use thiserror::Error;

/// Largest asset file (`.glb`, `.gltf`, `.bin`, `.obj`, `.mtl`, texture) read, in bytes: 256 MiB,
/// far above any prop (a detailed game-ready prop is a few MiB) and small enough to fit in memory.
pub const MAX_FILE_BYTES: u64 = 256 * 1024 * 1024;
/// Largest decoded payload of one `data:` URI, in bytes: 64 MiB (embedded buffers are meant for
/// small assets; large ones use the GLB binary chunk).
pub const MAX_DATA_URI_BYTES: usize = 64 * 1024 * 1024;
/// Most vertices in one prop, all primitives and instances together: 4 M (a dense photogrammetry
/// scan of a chair is ~1 M; the renderer keeps vertices in one GPU buffer).
pub const MAX_TOTAL_VERTICES: usize = 4_000_000;
/// Most triangle indices in one prop, all primitives and instances together: 3 × 4 M triangles.
pub const MAX_TOTAL_INDICES: usize = 12_000_000;
/// Largest texture side in texels: 8192, the `max_texture_dimension_2d` that wgpu's default
/// limits guarantee.
pub const MAX_TEXTURE_SIDE: u32 = 8192;
/// Deepest glTF node hierarchy followed; deeper (or cyclic) hierarchies are refused. Real assets
/// rarely exceed ~20 levels (character rigs).
pub const MAX_NODE_DEPTH: usize = 64;
/// Smallest vertical extent (metres, asset units) a prop may have: below this it cannot be scaled
/// to a height (1 µm, far below any real prop, far above f32 rounding at metre scale).
pub const MIN_VERTICAL_EXTENT: f32 = 1e-6;
/// Base colour used when a glTF primitive has no material: white, per the glTF 2.0 spec's default
/// material (`baseColorFactor` [1, 1, 1, 1]).
const DEFAULT_BASE_COLOR: [f32; 4] = [1.0, 1.0, 1.0, 1.0];

/// Errors of prop loading and placement. Every loading error names the file it is about.
#[derive(Debug, Error)]
pub enum PropError {
    /// The file could not be opened or read.
    #[error("cannot read {}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The extension is not one of `.glb`, `.gltf`, `.obj`.
    #[error("{}: unsupported prop format (expected .glb, .gltf or .obj)", .path.display())]
    UnsupportedFormat { path: PathBuf },
    /// The glTF JSON or GLB container is malformed or fails glTF validation.
    #[error("{}: invalid glTF: {source}", .path.display())]
    Gltf {
        path: PathBuf,
        #[source]
        source: gltf::Error,
    },
    /// The GLB container's header is malformed (checked before the `gltf` crate reads it).
    #[error("{}: invalid GLB: {why}", .path.display())]
    BadGlb { path: PathBuf, why: String },
    /// The OBJ or MTL file is malformed (including face indices out of range).
    #[error("{}: invalid OBJ/MTL: {source}", .path.display())]
    Obj {
        path: PathBuf,
        #[source]
        source: tobj::LoadError,
    },
    /// An MTL statement is malformed (checked before `tobj` reads the file).
    #[error("{}: line {line}: {why}", .path.display())]
    BadMtlLine {
        path: PathBuf,
        line: usize,
        why: String,
    },
    /// A URI or path inside the asset would leave the asset's folder (absolute path, `..`,
    /// `file:` or another scheme); nothing was read.
    #[error("{}: refusing to follow {uri:?}: {why}", .path.display())]
    UnsafePath {
        path: PathBuf,
        uri: String,
        why: &'static str,
    },
    /// A `data:` URI is malformed.
    #[error("{}: bad data URI: {why}", .path.display())]
    BadDataUri { path: PathBuf, why: &'static str },
    /// A size limit (one of the `MAX_*` constants) was exceeded.
    #[error("{}: {what} is {size}, over the limit of {limit}", .path.display())]
    TooLarge {
        path: PathBuf,
        what: &'static str,
        size: u64,
        limit: u64,
    },
    /// An accessor, buffer view or buffer does not fit the data it points into, or has the wrong
    /// type for its use.
    #[error("{}: accessor {accessor}: {why}", .path.display())]
    BadAccessor {
        path: PathBuf,
        accessor: usize,
        why: String,
    },
    /// A buffer holds fewer bytes than it declares.
    #[error("{}: buffer {buffer} holds {actual} bytes but declares {declared}", .path.display())]
    ShortBuffer {
        path: PathBuf,
        buffer: usize,
        actual: usize,
        declared: usize,
    },
    /// A triangle index points past the vertices of its primitive.
    #[error("{}: index {index} out of range ({vertex_count} vertices)", .path.display())]
    IndexOutOfRange {
        path: PathBuf,
        index: u64,
        vertex_count: usize,
    },
    /// A vertex position (after the node transforms) is NaN or infinite.
    #[error("{}: vertex position is not finite (NaN or infinity)", .path.display())]
    NonFinitePosition { path: PathBuf },
    /// The prop has no triangles.
    #[error("{}: the prop has no triangles", .path.display())]
    NoGeometry { path: PathBuf },
    /// The prop's vertical extent is zero (or below [`MIN_VERTICAL_EXTENT`]), so it cannot be
    /// stood up or scaled to a height.
    #[error("{}: the prop's vertical extent {extent} is too small to scale", .path.display())]
    ZeroSize { path: PathBuf, extent: f32 },
    /// The prop's extent overflows (coordinates near the f32 limit): it cannot be scaled.
    #[error("{}: the prop's extent is not finite (coordinates too large)", .path.display())]
    InfiniteExtent { path: PathBuf },
    /// The node hierarchy is cyclic or deeper than [`MAX_NODE_DEPTH`].
    #[error("{}: node hierarchy is cyclic or deeper than {limit} levels", .path.display())]
    BadHierarchy { path: PathBuf, limit: usize },
    /// A texture could not be decoded (only PNG and JPEG are accepted).
    #[error("{}: cannot decode texture {what}: {why}", .path.display())]
    Texture {
        path: PathBuf,
        what: String,
        why: String,
    },
    /// Something valid but outside what the loaders support (sparse accessors, accessors without a
    /// buffer view, non-finite material factors, …).
    #[error("{}: unsupported: {what}", .path.display())]
    Unsupported { path: PathBuf, what: String },
    /// A placement parameter of [`model_matrix`] is out of range.
    #[error("invalid prop placement parameter {name} = {value}: {why}")]
    InvalidPlacement {
        name: &'static str,
        value: f32,
        why: &'static str,
    },
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, PropError>;

/// An RGBA8 texture, sRGB-encoded, row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub rgba8: Vec<u8>,
}

/// How a material's alpha is used (glTF 2.0 `alphaMode`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AlphaMode {
    /// Alpha ignored: fully opaque.
    Opaque,
    /// Opaque where alpha ≥ the cutoff, absent elsewhere.
    Mask(f32),
    /// Blended by alpha.
    Blend,
}

/// The glTF 2.0 metallic-roughness material beyond the base colour. Textures share the
/// primitive's texture coordinates and are linear (not sRGB), RGBA8.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Metalness factor in [0, 1] (multiplies the texture's blue channel).
    pub metallic: f32,
    /// Perceptual roughness factor in [0, 1] (multiplies the texture's green channel).
    pub roughness: f32,
    /// `metallicRoughnessTexture`: G roughness, B metallic.
    pub metallic_roughness: Option<Texture>,
    /// `normalTexture` (tangent space, +Y up in the image) and its scale.
    pub normal: Option<Texture>,
    pub normal_scale: f32,
    /// `occlusionTexture` (R: ambient occlusion) and its strength.
    pub occlusion: Option<Texture>,
    pub occlusion_strength: f32,
    pub alpha_mode: AlphaMode,
    /// Whether back faces are drawn (with their normals flipped).
    pub double_sided: bool,
    /// Whether the surface gets a specular (GGX) sun highlight and Fresnel-weighted ambient: true
    /// for glTF materials (metallic-roughness by definition); false for OBJ and plain primitives,
    /// which are shaded diffuse (Lambert) as before.
    pub specular: bool,
}

impl Default for Material {
    /// Diffuse only, alpha blended, double-sided: how props were shaded before materials.
    fn default() -> Self {
        Self {
            metallic: 0.0,
            roughness: 1.0,
            metallic_roughness: None,
            normal: None,
            normal_scale: 1.0,
            occlusion: None,
            occlusion_strength: 1.0,
            alpha_mode: AlphaMode::Blend,
            double_sided: true,
            specular: false,
        }
    }
}

/// One triangle list with one material.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    /// Vertex positions (already transformed by the node hierarchy), y up.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<[f32; 3]>,
    /// Texture coordinates, one per position (zeros when the asset has none).
    pub uvs: Vec<[f32; 2]>,
    /// Triangle indices into the vertex arrays.
    pub indices: Vec<u32>,
    /// Linear RGBA base colour factor (multiplies the texture).
    pub base_color: [f32; 4],
    /// Optional base-colour texture.
    pub texture: Option<Texture>,
    /// The rest of the material (metallic-roughness, normal and occlusion maps, alpha mode).
    pub material: Material,
}

impl Primitive {
    /// Number of triangles (`indices.len() / 3`).
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// A loaded prop: all its primitives in one common frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prop {
    pub primitives: Vec<Primitive>,
}

/// An axis-aligned bounding box, in the prop's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest x, y, z.
    pub min: Vec3,
    /// Largest x, y, z.
    pub max: Vec3,
}

impl Aabb {
    /// `max − min`.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// Centre point, `(min + max) / 2`.
    pub fn centre(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
}

/// How a prop is scaled by [`model_matrix`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PropScale {
    /// Scale uniformly so the vertical (`y`) extent is exactly this many metres.
    Height(f32),
    /// Keep the asset's own size (for assets authored in metres).
    Native,
}

impl Prop {
    /// Loads a prop, choosing the loader by the file's extension (`.glb`, `.gltf`, `.obj`; case
    /// does not matter). The result has at least one triangle, finite positions and a non-zero
    /// height (see [`Prop::validate`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Prop> {
        Self::load_with(&Disk, path.as_ref())
    }

    /// Loads the prop `name` (a relative path, whose extension picks the loader as in
    /// [`Prop::load`]) from an in-memory folder that also holds the files it refers to. The same
    /// checks apply as on disk: references leaving the folder are refused, sizes are capped.
    pub fn load_from_memory(name: impl AsRef<Path>, folder: &MemoryFolder) -> Result<Prop> {
        Self::load_with(folder, name.as_ref())
    }

    fn load_with(files: &dyn Files, path: &Path) -> Result<Prop> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        let prop = match ext.as_deref() {
            Some("glb") | Some("gltf") => gltf_load::load(files, path)?,
            Some("obj") => obj_load::load(files, path)?,
            _ => {
                return Err(PropError::UnsupportedFormat {
                    path: path.to_path_buf(),
                })
            }
        };
        prop.validate(path)?;
        Ok(prop)
    }

    /// Checks what every loaded prop guarantees: at least one triangle, all indices in range,
    /// finite positions, one normal and one uv per position, a finite extent, and a vertical
    /// extent of at least [`MIN_VERTICAL_EXTENT`]. `path` only names the asset in the error.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let mut triangles = 0usize;
        for p in &self.primitives {
            let n = p.positions.len();
            if p.normals.len() != n || p.uvs.len() != n {
                return Err(PropError::Unsupported {
                    path: path.to_path_buf(),
                    what: format!(
                        "{} positions but {} normals and {} uvs",
                        n,
                        p.normals.len(),
                        p.uvs.len()
                    ),
                });
            }
            if p.positions.iter().flatten().any(|c| !c.is_finite()) {
                return Err(PropError::NonFinitePosition {
                    path: path.to_path_buf(),
                });
            }
            if let Some(&bad) = p.indices.iter().find(|&&i| i as usize >= n) {
                return Err(PropError::IndexOutOfRange {
                    path: path.to_path_buf(),
                    index: u64::from(bad),
                    vertex_count: n,
                });
            }
            triangles += p.triangle_count();
        }
        if triangles == 0 {
            return Err(PropError::NoGeometry {
                path: path.to_path_buf(),
            });
        }
        let size = self.bounds().map(|b| b.size()).unwrap_or(Vec3::ZERO);
        if !size.is_finite() {
            return Err(PropError::InfiniteExtent {
                path: path.to_path_buf(),
            });
        }
        let extent = size.y;
        if extent.is_nan() || extent < MIN_VERTICAL_EXTENT {
            return Err(PropError::ZeroSize {
                path: path.to_path_buf(),
                extent,
            });
        }
        Ok(())
    }

    /// The axis-aligned bounds of all vertices that triangles use, or `None` when there are none.
    pub fn bounds(&self) -> Option<Aabb> {
        let mut min = Vec3::splat(f32::INFINITY);
        let mut max = Vec3::splat(f32::NEG_INFINITY);
        let mut any = false;
        for p in &self.primitives {
            for &i in &p.indices {
                if let Some(&q) = p.positions.get(i as usize) {
                    let q = Vec3::from(q);
                    min = min.min(q);
                    max = max.max(q);
                    any = true;
                }
            }
        }
        any.then_some(Aabb { min, max })
    }

    /// Total number of triangles over all primitives.
    pub fn triangle_count(&self) -> usize {
        self.primitives.iter().map(Primitive::triangle_count).sum()
    }

    /// Total number of vertices over all primitives.
    pub fn vertex_count(&self) -> usize {
        self.primitives.iter().map(|p| p.positions.len()).sum()
    }

    /// The model matrix that stands this prop on the ground; see [`model_matrix`].
    pub fn model_matrix(&self, scale: PropScale, yaw: f32, ground: Vec2) -> Result<Mat4> {
        let bounds = self.bounds().ok_or(PropError::InvalidPlacement {
            name: "bounds",
            value: 0.0,
            why: "the prop has no triangles",
        })?;
        model_matrix(&bounds, scale, yaw, ground)
    }
}

/// The model matrix (prop frame → world, f32) that, in this order:
/// 1. moves the prop so its lowest point is on `y = 0` and its bounds are centred on the origin in
///    `x` and `z`;
/// 2. scales it uniformly by `h / (max.y − min.y)` for [`PropScale::Height`]`(h)` (1 for
///    [`PropScale::Native`]);
/// 3. turns it by `yaw` radians about `+y` (positive turns `+z` toward `+x`);
/// 4. translates it to the ground point `(ground.x, 0, ground.y)`: `ground` holds world `x` and `z`.
///
/// So `M = T(ground) · R_y(yaw) · S(s) · T(−centre_x, −min_y, −centre_z)`.
pub fn model_matrix(bounds: &Aabb, scale: PropScale, yaw: f32, ground: Vec2) -> Result<Mat4> {
    if !yaw.is_finite() {
        return Err(PropError::InvalidPlacement {
            name: "yaw",
            value: yaw,
            why: "must be finite",
        });
    }
    for (name, value) in [("ground.x", ground.x), ("ground.z", ground.y)] {
        if !value.is_finite() {
            return Err(PropError::InvalidPlacement {
                name,
                value,
                why: "must be finite",
            });
        }
    }
    let extent = bounds.size().y;
    if !(extent.is_finite() && extent >= MIN_VERTICAL_EXTENT && bounds.min.is_finite()) {
        return Err(PropError::InvalidPlacement {
            name: "bounds height",
            value: extent,
            why: "the prop's vertical extent must be finite and non-zero",
        });
    }
    let s = match scale {
        PropScale::Native => 1.0,
        PropScale::Height(h) => {
            if !(h.is_finite() && h > 0.0) {
                return Err(PropError::InvalidPlacement {
                    name: "height",
                    value: h,
                    why: "must be finite and positive (metres)",
                });
            }
            h / extent
        }
    };
    let c = bounds.centre();
    let to_origin = Mat4::from_translation(Vec3::new(-c.x, -bounds.min.y, -c.z));
    Ok(Mat4::from_translation(Vec3::new(ground.x, 0.0, ground.y))
        * Mat4::from_rotation_y(yaw)
        * Mat4::from_scale(Vec3::splat(s))
        * to_origin)
}

/// Running totals used to enforce [`MAX_TOTAL_VERTICES`] and [`MAX_TOTAL_INDICES`] while
/// loading, before the data is allocated.
#[derive(Debug, Default)]
struct Budget {
    vertices: usize,
    indices: usize,
}

impl Budget {
    /// Reserves room for `vertices` more vertices and `indices` more indices, or fails.
    fn take(&mut self, path: &Path, vertices: usize, indices: usize) -> Result<()> {
        self.check(path, vertices, indices)?;
        self.vertices += vertices;
        self.indices += indices;
        Ok(())
    }

    /// Fails when `vertices` more vertices or `indices` more indices would not fit; reserves
    /// nothing.
    fn check(&self, path: &Path, vertices: usize, indices: usize) -> Result<()> {
        let v = self.vertices.saturating_add(vertices);
        if v > MAX_TOTAL_VERTICES {
            return Err(PropError::TooLarge {
                path: path.to_path_buf(),
                what: "the vertex count",
                size: v as u64,
                limit: MAX_TOTAL_VERTICES as u64,
            });
        }
        let i = self.indices.saturating_add(indices);
        if i > MAX_TOTAL_INDICES {
            return Err(PropError::TooLarge {
                path: path.to_path_buf(),
                what: "the index count",
                size: i as u64,
                limit: MAX_TOTAL_INDICES as u64,
            });
        }
        Ok(())
    }
}

/// Replaces a primitive's vertices by one copy per triangle corner with the triangle's flat
/// normal (for assets without normals). Degenerate triangles get `+y`.
fn flat_shade(positions: &[[f32; 3]], uvs: &[[f32; 2]], indices: &[u32]) -> FlatMesh {
    let mut out = FlatMesh {
        positions: Vec::with_capacity(indices.len()),
        normals: Vec::with_capacity(indices.len()),
        uvs: Vec::with_capacity(indices.len()),
        indices: Vec::with_capacity(indices.len()),
    };
    for tri in indices.chunks_exact(3) {
        let get = |k: usize| {
            let i = tri[k] as usize;
            (
                positions.get(i).copied().unwrap_or([0.0; 3]),
                uvs.get(i).copied().unwrap_or([0.0; 2]),
            )
        };
        let corners = [get(0), get(1), get(2)];
        let [a, b, c] = corners.map(|(p, _)| Vec3::from(p));
        let n = (b - a).cross(c - a).normalize_or(Vec3::Y);
        for (p, uv) in corners {
            out.indices.push(out.positions.len() as u32);
            out.positions.push(p);
            out.normals.push(n.to_array());
            out.uvs.push(uv);
        }
    }
    out
}

/// The result of [`flat_shade`].
struct FlatMesh {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
    indices: Vec<u32>,
}

/// Applies a node matrix to positions and normals (normals by the inverse transpose, then
/// renormalised) and flips the triangle winding when the matrix mirrors.
fn transform_primitive(p: &mut Primitive, m: &Mat4) {
    if *m == Mat4::IDENTITY {
        return;
    }
    let nm = Mat3::from_mat4(*m).inverse().transpose();
    for q in &mut p.positions {
        *q = m.transform_point3(Vec3::from(*q)).to_array();
    }
    for n in &mut p.normals {
        *n = (nm * Vec3::from(*n)).normalize_or(Vec3::Y).to_array();
    }
    if m.determinant() < 0.0 {
        for tri in p.indices.chunks_exact_mut(3) {
            tri.swap(1, 2);
        }
    }
}

/// Checks a decoded texture's size against [`MAX_TEXTURE_SIDE`] and converts it to RGBA8.
fn decode_texture(path: &Path, what: &str, bytes: &[u8]) -> Result<Texture> {
    let err = |why: String| PropError::Texture {
        path: path.to_path_buf(),
        what: what.to_string(),
        why,
    };
    let format = image::guess_format(bytes).map_err(|e| err(e.to_string()))?;
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        return Err(err(format!("{format:?} is not PNG or JPEG")));
    }
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| err(e.to_string()))?;
    let rgba = img.to_rgba8();
    Ok(Texture {
        width: rgba.width(),
        height: rgba.height(),
        rgba8: rgba.into_raw(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_prop(min: [f32; 3], max: [f32; 3]) -> Prop {
        Prop {
            primitives: vec![Primitive {
                positions: vec![min, max, [min[0], max[1], min[2]]],
                normals: vec![[0.0, 1.0, 0.0]; 3],
                uvs: vec![[0.0; 2]; 3],
                indices: vec![0, 1, 2],
                base_color: DEFAULT_BASE_COLOR,
                texture: None,
                material: Material::default(),
            }],
        }
    }

    #[test]
    fn model_matrix_scales_grounds_centres_turns_and_moves() {
        let prop = unit_prop([1.0, 2.0, 3.0], [3.0, 6.0, 5.0]);
        let m = prop
            .model_matrix(
                PropScale::Height(1.0),
                std::f32::consts::FRAC_PI_2,
                Vec2::new(10.0, -5.0),
            )
            .unwrap();
        // Bottom centre goes to the ground point.
        let p = m.transform_point3(Vec3::new(2.0, 2.0, 4.0));
        assert!((p - Vec3::new(10.0, 0.0, -5.0)).length() < 1e-5, "{p}");
        // Top is at exactly 1 m.
        let top = m.transform_point3(Vec3::new(2.0, 6.0, 4.0));
        assert!((top.y - 1.0).abs() < 1e-6);
        // +z front (scaled by 1/4) turns toward +x under positive yaw.
        let front = m.transform_point3(Vec3::new(2.0, 2.0, 5.0));
        assert!(
            (front - Vec3::new(10.25, 0.0, -5.0)).length() < 1e-5,
            "{front}"
        );
    }

    #[test]
    fn model_matrix_native_keeps_size() {
        let prop = unit_prop([-1.0, -0.5, -1.0], [1.0, 1.5, 1.0]);
        let m = prop
            .model_matrix(PropScale::Native, 0.0, Vec2::ZERO)
            .unwrap();
        let top = m.transform_point3(Vec3::new(0.0, 1.5, 0.0));
        assert!((top - Vec3::new(0.0, 2.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn model_matrix_rejects_bad_parameters() {
        let prop = unit_prop([0.0; 3], [1.0; 3]);
        for (s, yaw) in [
            (PropScale::Height(0.0), 0.0),
            (PropScale::Height(-1.0), 0.0),
            (PropScale::Height(f32::NAN), 0.0),
            (PropScale::Native, f32::INFINITY),
        ] {
            assert!(matches!(
                prop.model_matrix(s, yaw, Vec2::ZERO),
                Err(PropError::InvalidPlacement { .. })
            ));
        }
        let flat = unit_prop([0.0; 3], [1.0, 0.0, 1.0]);
        assert!(flat
            .model_matrix(PropScale::Native, 0.0, Vec2::ZERO)
            .is_err());
    }

    #[test]
    fn flat_shade_gives_face_normals() {
        let f = flat_shade(
            &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[],
            &[0, 1, 2],
        );
        assert_eq!(f.positions.len(), 3);
        for n in f.normals {
            assert_eq!(n, [0.0, 0.0, 1.0]);
        }
    }

    #[test]
    fn mirrored_transform_flips_winding_and_keeps_normals_outward() {
        let mut p = unit_prop([0.0; 3], [1.0; 3]).primitives.remove(0);
        transform_primitive(&mut p, &Mat4::from_scale(Vec3::new(-1.0, 2.0, 1.0)));
        assert_eq!(p.indices, vec![0, 2, 1]);
        assert_eq!(p.positions[1], [-1.0, 2.0, 1.0]);
        assert_eq!(p.normals[0], [0.0, 1.0, 0.0]);
    }
}
