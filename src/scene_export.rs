//! The scene as a glTF 2.0 document (`--export-scene FILE.gltf`): the matched camera, the ground,
//! the sun and every placed prop, for a 3D package (Blender: `tools/blender_import.py`).
//!
//! One self-contained JSON `.gltf` file: the geometry is in one buffer embedded as a base64
//! `data:` URI (no side-car `.bin`), written atomically ([`crate::io::write_atomic`]).
//!
//! # Conventions
//! * **Frame**: the crate's world ([`crate::camera`]): right-handed, `x` right, `y` up, metres,
//!   ground `y = 0`, camera at `(0, h, 0)`. This is glTF's own frame (`+y` up, metres), so nothing
//!   is converted. Every node carries a column-major `matrix`.
//! * **Camera** (node `"camera"`): a glTF perspective camera; its node matrix is the
//!   camera-to-world transform `[R | c]` with `R = Rx(−θ)·Rz(−φ)` (pitch and roll) and
//!   `c = (0, h, 0)`: the glTF camera frame (looking along `−z`, `y` up) is the crate's camera
//!   frame. `yfov = 2·atan(H / 2f)`, `aspectRatio = W / H`, `znear` = the renderer's near plane,
//!   no `zfar` (infinite). glTF has no principal point, so the camera's `extras` hold the full
//!   intrinsics in pixels (see [`CameraExtras`]): image size, focal, principal point (pixels,
//!   `x` right, `y` down, origin top-left), pitch/roll in degrees, the camera height, Blender's
//!   lens shift (`shift_x`, `shift_y`: fractions of the larger image side, sensor fit *Auto*;
//!   `shift_x = (W/2 − cx)/max(W, H)`, `shift_y = (cy − H/2)/max(W, H)`), and the photo as
//!   `background` (a `/`-separated path relative to the `.gltf`, absolute when no relative path
//!   exists; not percent-encoded), and `look_blur_sigma_px`, the camera look's blur on the
//!   composited props and shadows ([`SceneInputs::look_blur_sigma_px`]).
//! * **Ground** (node and mesh `"ground"`): a square of side `2 ·` [`GROUND_HALF_SIZE_M`] on
//!   `y = 0` centred under the camera, normal `+y`, `extras.shadow_catcher = true`; its base
//!   colour is the renderer's ground albedo (the light it bounces onto the props).
//! * **Sun** (node `"sun"`): a `KHR_lights_punctual` directional light, which shines along its
//!   node's `−z`; the node's `+z` is the direction toward the sun of the renderer
//!   ([`crate::render::view::sun_direction`]: azimuth 0 behind the camera, 90° on its left).
//!   `intensity` is the renderer's linear sun irradiance (not lux); `extras` hold elevation and
//!   azimuth (degrees), `ambient` (the sky's mean radiance, linear RGB), `ground_radiance` (the
//!   sunlit ground's, [`Lighting::ground_radiance`]), `ambient_sh` (the props' ambient light: the
//!   radiance's spherical-harmonic coefficients, [`Lighting::ambient_coefficients`]: the two
//!   hemispheres of `ambient` and `ground_radiance` plus the photo's variation around them),
//!   `exposure` (the gains on the props' radiance: the photo's exposure times its white balance),
//!   the shadow softness and opacity, and `sun_angle_deg`, the sun disc's angular diameter that
//!   gives the renderer's penumbra ([`crate::render::sun_angle`]).
//! * **Props** (nodes `"prop 1"`, …): each with the renderer's model matrix
//!   ([`crate::prop::model_matrix`]) and the prop's triangles in its own frame (positions,
//!   normals, texture coordinates, and the material the renderer shades: base colour factor and
//!   texture, metallic and roughness factors and texture, normal and occlusion textures, as PNG;
//!   a diffuse-only prop — OBJ, plain — as metallic 0, roughness 1), one mesh shared by all;
//!   `extras.prop` references the prop file (path as for `background`).

use std::path::{Component, Path, PathBuf};

use glam::{DMat4, DVec3, Mat4};
use serde::Serialize;
use serde_json::{json, Value};
use thiserror::Error;

use crate::camera::Camera;
use crate::io::{self, IoError};
use crate::prop::Prop;
use crate::render::sun_angle;
use crate::render::view::{camera_to_world, sun_direction, NEAR_M};
use crate::render::Lighting;

/// Half the side of the ground square (metres): 200 m × 200 m is past any prop a photo can show
/// large enough to matter, and small enough for a shadow catcher's precision.
pub const GROUND_HALF_SIZE_M: f64 = 100.0;

/// The schema name in the document's `asset.extras`.
pub const SCHEMA: &str = "svm-insert/scene@1";

/// glTF `bufferView.target` of vertex attributes (`ARRAY_BUFFER`, glTF 2.0 §5.11).
const TARGET_ARRAY_BUFFER: u32 = 34962;
/// glTF `bufferView.target` of indices (`ELEMENT_ARRAY_BUFFER`).
const TARGET_ELEMENT_ARRAY_BUFFER: u32 = 34963;
/// glTF `accessor.componentType` FLOAT (glTF 2.0 §5.1).
const COMPONENT_FLOAT: u32 = 5126;
/// glTF `accessor.componentType` UNSIGNED_INT.
const COMPONENT_UNSIGNED_INT: u32 = 5125;

/// Errors of the scene export.
#[derive(Debug, Error)]
pub enum SceneExportError {
    /// The destination is not a `.gltf` file name.
    #[error("{}: the scene is written as JSON glTF: the file name must end in .gltf", .0.display())]
    NotGltf(PathBuf),
    /// The destination's folder does not exist.
    #[error("{}: no such folder for the scene file", .0.display())]
    NoFolder(PathBuf),
    /// A value to export is not finite (a model matrix, the camera).
    #[error("cannot export the scene: {0} is not finite")]
    NotFinite(&'static str),
    /// A texture could not be encoded as PNG.
    #[error("cannot encode a prop texture as PNG: {0}")]
    Texture(String),
    /// Writing the file.
    #[error(transparent)]
    Io(#[from] IoError),
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, SceneExportError>;

/// The camera's `extras`: everything glTF's camera cannot say.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraExtras {
    /// Always the module's conventions, in words.
    pub convention: &'static str,
    pub image_width_px: f64,
    pub image_height_px: f64,
    pub focal_px: f64,
    /// `[cx, cy]`, pixels, `x` right, `y` down, origin top-left.
    pub principal_point_px: [f64; 2],
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub height_m: f64,
    /// Blender's lens shift, fraction of the larger image side: `(W/2 − cx)/max(W, H)`.
    pub shift_x: f64,
    /// Blender's lens shift, fraction of the larger image side: `(cy − H/2)/max(W, H)`.
    pub shift_y: f64,
    /// The photo, relative to the `.gltf` when possible.
    pub background: String,
}

/// The convention string stored in [`CameraExtras::convention`].
const CONVENTION: &str = "world: right-handed, x right, y up, metres, ground y = 0; camera node \
    = camera-to-world, looking along -z; pixels: x right, y down, origin top-left; pitch positive \
    looking down; roll positive when the horizon's right end is higher; shift: Blender lens shift, \
    fraction of the larger image side";

impl CameraExtras {
    /// The extras of `cam` with the photo at `background`.
    pub fn new(cam: &Camera, background: String) -> Self {
        let side = cam.width.max(cam.height);
        let pp = cam.principal_point;
        Self {
            convention: CONVENTION,
            image_width_px: cam.width,
            image_height_px: cam.height,
            focal_px: cam.focal_px,
            principal_point_px: [pp.x, pp.y],
            pitch_deg: cam.pitch.to_degrees(),
            roll_deg: cam.roll.to_degrees(),
            height_m: cam.height_m,
            shift_x: (0.5 * cam.width - pp.x) / side,
            shift_y: (pp.y - 0.5 * cam.height) / side,
            background,
        }
    }
}

/// What is exported.
#[derive(Debug, Clone, Copy)]
pub struct SceneInputs<'a> {
    pub camera: &'a Camera,
    pub lighting: &'a Lighting,
    /// The prop's triangles (one mesh, shared by every placement).
    pub prop: &'a Prop,
    /// The model matrix of each placement (prop frame → world), as the renderer used it.
    pub models: &'a [Mat4],
    /// The photo file (referenced, not embedded).
    pub photo: &'a Path,
    /// The prop file (referenced in each prop node's extras).
    pub prop_file: &'a Path,
    /// The Gaussian blur σ (pixels) the camera's look put on the props and their shadows in the
    /// composite and the `--layers` ([`crate::composite::look`]; 0 for none): a reference render
    /// compared with those layers needs the same.
    pub look_blur_sigma_px: f64,
}

/// Check a destination before any work: a `.gltf` name in an existing folder.
pub fn check_destination(path: &Path) -> Result<()> {
    let is_gltf = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf"));
    if !is_gltf {
        return Err(SceneExportError::NotGltf(path.to_owned()));
    }
    let dir = folder_of(path);
    if !dir.is_dir() {
        return Err(SceneExportError::NoFolder(path.to_owned()));
    }
    Ok(())
}

/// Write the scene to `path` (checked by [`check_destination`]) atomically.
pub fn write_scene(path: &Path, inputs: &SceneInputs<'_>) -> Result<()> {
    check_destination(path)?;
    let dir = folder_of(path);
    let doc = scene_document(
        inputs,
        &relative_reference(inputs.photo, &dir),
        &relative_reference(inputs.prop_file, &dir),
    )?;
    let text = serde_json::to_string_pretty(&doc)
        .map_err(|_| SceneExportError::NotFinite("a JSON number"))?;
    io::write_atomic(path, text.as_bytes())?;
    Ok(())
}

fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    }
}

/// `target` as a `/`-separated path relative to the folder `from`, or absolute when the two
/// share no root (or cannot be resolved: then as given).
pub fn relative_reference(target: &Path, from: &Path) -> String {
    let (Ok(t), Ok(f)) = (target.canonicalize(), from.canonicalize()) else {
        return slashes(target);
    };
    let tc: Vec<Component<'_>> = t.components().collect();
    let fc: Vec<Component<'_>> = f.components().collect();
    let common = tc.iter().zip(&fc).take_while(|(a, b)| a == b).count();
    if common == 0 || !matches!(tc.first(), Some(Component::RootDir | Component::Prefix(_))) {
        return slashes(&t);
    }
    if common < fc.len() && common <= 1 {
        // Only the root is shared: an absolute path is clearer than a climb to it.
        return slashes(&t);
    }
    let mut rel = PathBuf::new();
    for _ in common..fc.len() {
        rel.push("..");
    }
    for c in &tc[common..] {
        rel.push(c.as_os_str());
    }
    slashes(&rel)
}

fn slashes(p: &Path) -> String {
    let parts: Vec<String> = p
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let joined = parts.join("/");
    // A root component renders as "/", which the join would double.
    joined.replacen("//", "/", 1)
}

/// The glTF JSON document of the scene, with the photo and prop referenced as given.
pub fn scene_document(inputs: &SceneInputs<'_>, photo_ref: &str, prop_ref: &str) -> Result<Value> {
    let cam = inputs.camera;
    let cam_to_world = camera_to_world(cam);
    if !cam_to_world.is_finite() || !cam.focal_px.is_finite() {
        return Err(SceneExportError::NotFinite("the camera"));
    }
    if inputs.models.iter().any(|m| !m.is_finite()) {
        return Err(SceneExportError::NotFinite("a prop's model matrix"));
    }
    let mut b = Builder::default();

    // Ground: one quad, counter-clockwise seen from above.
    let s = GROUND_HALF_SIZE_M as f32;
    let ground_positions = [[-s, 0.0, -s], [-s, 0.0, s], [s, 0.0, s], [s, 0.0, -s]];
    let g = inputs.lighting.ground_albedo;
    let ground_material = b.material(json!({
        "name": "ground",
        "pbrMetallicRoughness": {
            "baseColorFactor": [g[0], g[1], g[2], 1.0],
            "metallicFactor": 0.0,
            "roughnessFactor": 1.0
        }
    }));
    let ground_prim = b.primitive(
        &ground_positions,
        &[[0.0, 1.0, 0.0]; 4],
        None,
        &[0, 1, 2, 0, 2, 3],
        ground_material,
    );
    let ground_mesh = b.mesh(json!({
        "name": "ground",
        "primitives": [ground_prim],
        "extras": { "shadow_catcher": true }
    }));

    // The prop's mesh.
    let mut prims = Vec::with_capacity(inputs.prop.primitives.len());
    for (i, p) in inputs.prop.primitives.iter().enumerate() {
        let texture = match &p.texture {
            Some(t) => Some(b.texture(t)?),
            None => None,
        };
        let c = p.base_color;
        let mat = &p.material;
        // The material the renderer shades (a diffuse-only prop, OBJ or plain, as fully rough).
        let (metallic, roughness) = if mat.specular {
            (mat.metallic, mat.roughness)
        } else {
            (0.0, 1.0)
        };
        let mut pbr = json!({
            "baseColorFactor": [c[0], c[1], c[2], c[3]],
            "metallicFactor": metallic,
            "roughnessFactor": roughness
        });
        if let Some(t) = texture {
            pbr["baseColorTexture"] = json!({ "index": t });
        }
        let mut maps = false;
        if let (true, Some(t)) = (mat.specular, &mat.metallic_roughness) {
            pbr["metallicRoughnessTexture"] = json!({ "index": b.texture(t)? });
            maps = true;
        }
        let mut material =
            json!({ "name": format!("prop material {}", i + 1), "pbrMetallicRoughness": pbr });
        if let Some(t) = &mat.normal {
            material["normalTexture"] =
                json!({ "index": b.texture(t)?, "scale": mat.normal_scale });
            maps = true;
        }
        if let Some(t) = &mat.occlusion {
            material["occlusionTexture"] =
                json!({ "index": b.texture(t)?, "strength": mat.occlusion_strength });
            maps = true;
        }
        let translucent_texels = p
            .texture
            .as_ref()
            .is_some_and(|t| t.rgba8.chunks_exact(4).any(|px| px[3] < u8::MAX));
        if c[3] < 1.0 || translucent_texels {
            material["alphaMode"] = json!("BLEND");
        }
        let m = b.material(material);
        let uvs = (p.texture.is_some() || maps).then_some(p.uvs.as_slice());
        prims.push(b.primitive(&p.positions, &p.normals, uvs, &p.indices, m));
    }
    let prop_mesh = b.mesh(json!({ "name": "prop", "primitives": prims }));

    // Nodes: camera, ground, sun, props.
    let extras = CameraExtras::new(cam, photo_ref.to_owned());
    let camera = json!({
        "name": "camera",
        "type": "perspective",
        "perspective": {
            "yfov": cam.vfov(),
            "aspectRatio": cam.width / cam.height,
            "znear": NEAR_M
        },
        "extras": extras
    });
    let mut camera = camera;
    camera["extras"]["look_blur_sigma_px"] = json!(inputs.look_blur_sigma_px.max(0.0));
    let l = inputs.lighting;
    let to_sun = sun_direction(l.sun_elevation, l.sun_azimuth);
    let mut nodes = vec![
        json!({ "name": "camera", "camera": 0, "matrix": cols(&cam_to_world),
                "extras": { "background": photo_ref } }),
        json!({ "name": "ground", "mesh": ground_mesh, "extras": { "shadow_catcher": true } }),
        json!({
            "name": "sun",
            "matrix": cols(&facing(to_sun)),
            "extensions": { "KHR_lights_punctual": { "light": 0 } },
            "extras": {
                "elevation_deg": l.sun_elevation.to_degrees(),
                "azimuth_deg": l.sun_azimuth.to_degrees(),
                "ambient": l.ambient,
                "ground_radiance": l.ground_radiance(),
                "ambient_sh": l.ambient_coefficients(),
                "exposure": l.exposure,
                "softness": l.softness,
                "sun_angle_deg": sun_angle(l.softness).to_degrees(),
                "shadow_opacity": l.shadow_opacity
            }
        }),
    ];
    for (i, m) in inputs.models.iter().enumerate() {
        nodes.push(json!({
            "name": format!("prop {}", i + 1),
            "mesh": prop_mesh,
            "matrix": m.to_cols_array(),
            "extras": { "prop": prop_ref }
        }));
    }
    let node_ids: Vec<usize> = (0..nodes.len()).collect();
    let mut doc = json!({
        "asset": {
            "version": "2.0",
            "generator": concat!("svm-insert ", env!("CARGO_PKG_VERSION")),
            "extras": { "schema": SCHEMA }
        },
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": { "KHR_lights_punctual": { "lights": [{
            "name": "sun",
            "type": "directional",
            "color": [1.0, 1.0, 1.0],
            "intensity": l.sun_intensity
        }]}},
        "scene": 0,
        "scenes": [{ "name": "svm-insert", "nodes": node_ids }],
        "nodes": nodes,
        "cameras": [camera],
        "meshes": b.meshes,
        "materials": b.materials,
        "accessors": b.accessors,
        "bufferViews": b.views,
    });
    if !b.textures.is_empty() {
        doc["textures"] = Value::Array(b.textures);
        doc["images"] = Value::Array(b.images);
        doc["samplers"] = json!([{}]);
    }
    doc["buffers"] = json!([{
        "byteLength": b.bin.len(),
        "uri": format!("data:application/octet-stream;base64,{}", base64(&b.bin))
    }]);
    Ok(doc)
}

/// A rotation whose `+z` points along `dir` (a unit vector), `+y` as close to world up as it can.
fn facing(dir: DVec3) -> DMat4 {
    let z = dir.normalize();
    let x = DVec3::Y.cross(z);
    let x = if x.length_squared() < 1e-12 {
        DVec3::X
    } else {
        x.normalize()
    };
    let y = z.cross(x);
    DMat4::from_cols(x.extend(0.0), y.extend(0.0), z.extend(0.0), glam::DVec4::W)
}

fn cols(m: &DMat4) -> [f64; 16] {
    m.to_cols_array()
}

/// The document's arrays as they grow, and the one binary buffer.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    materials: Vec<Value>,
    meshes: Vec<Value>,
    textures: Vec<Value>,
    images: Vec<Value>,
}

impl Builder {
    /// Append bytes as a buffer view (4-byte aligned), returning its index.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        let mut v = json!({ "buffer": 0, "byteOffset": offset, "byteLength": bytes.len() });
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.views.push(v);
        self.views.len() - 1
    }

    fn accessor(&mut self, a: Value) -> usize {
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn floats<const N: usize>(&mut self, data: &[[f32; N]], kind: &str, bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|f| f.to_le_bytes())
            .collect();
        let view = self.view(&bytes, Some(TARGET_ARRAY_BUFFER));
        let mut a = json!({
            "bufferView": view, "componentType": COMPONENT_FLOAT,
            "count": data.len(), "type": kind
        });
        if bounds {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            a["min"] = json!(lo.to_vec());
            a["max"] = json!(hi.to_vec());
        }
        self.accessor(a)
    }

    fn primitive(
        &mut self,
        positions: &[[f32; 3]],
        normals: &[[f32; 3]],
        uvs: Option<&[[f32; 2]]>,
        indices: &[u32],
        material: usize,
    ) -> Value {
        let pos = self.floats(positions, "VEC3", true);
        let nor = self.floats(normals, "VEC3", false);
        let bytes: Vec<u8> = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(TARGET_ELEMENT_ARRAY_BUFFER));
        let idx = self.accessor(json!({
            "bufferView": view, "componentType": COMPONENT_UNSIGNED_INT,
            "count": indices.len(), "type": "SCALAR"
        }));
        let mut attributes = json!({ "POSITION": pos, "NORMAL": nor });
        if let Some(uv) = uvs {
            attributes["TEXCOORD_0"] = json!(self.floats(uv, "VEC2", false));
        }
        json!({ "attributes": attributes, "indices": idx, "material": material })
    }

    fn material(&mut self, m: Value) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    fn mesh(&mut self, m: Value) -> usize {
        self.meshes.push(m);
        self.meshes.len() - 1
    }

    /// A texture from sRGB RGBA8 texels, embedded as PNG; returns the texture index.
    fn texture(&mut self, t: &crate::prop::Texture) -> Result<usize> {
        let img =
            image::RgbaImage::from_raw(t.width, t.height, t.rgba8.clone()).ok_or_else(|| {
                SceneExportError::Texture("texel count does not match its size".into())
            })?;
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| SceneExportError::Texture(e.to_string()))?;
        let view = self.view(&png, None);
        self.images
            .push(json!({ "bufferView": view, "mimeType": "image/png" }));
        self.textures
            .push(json!({ "source": self.images.len() - 1, "sampler": 0 }));
        Ok(self.textures.len() - 1)
    }
}

/// Standard base64 (RFC 4648 §4, with padding).
fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(char::from(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn sun_node_shines_away_from_the_sun() {
        let d = sun_direction(0.7, 0.4);
        let m = facing(d);
        let shine = m.transform_vector3(-DVec3::Z);
        assert!((shine + d).length() < 1e-12);
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        let up = facing(DVec3::Y);
        assert!((up.transform_vector3(DVec3::Z) - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn references_are_relative_when_they_can_be() {
        let dir = std::env::temp_dir().join(format!("svm-scene-ref-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("a/b")).unwrap();
        std::fs::write(dir.join("photo.jpg"), b"x").unwrap();
        assert_eq!(
            relative_reference(&dir.join("photo.jpg"), &dir.join("a/b")),
            "../../photo.jpg"
        );
        assert_eq!(
            relative_reference(&dir.join("photo.jpg"), &dir),
            "photo.jpg"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn destinations_are_checked() {
        assert!(matches!(
            check_destination(Path::new("scene.glb")),
            Err(SceneExportError::NotGltf(_))
        ));
        assert!(matches!(
            check_destination(Path::new("/no/such/folder/scene.gltf")),
            Err(SceneExportError::NoFolder(_))
        ));
    }
}
