//! Builds the shipped props procedurally and writes them as glTF 2.0 binary (`.glb`) and as
//! Wavefront OBJ + MTL (+ PNG textures):
//!
//! * `chair.glb`, `chair.obj` + `chair.mtl` + `chair.png`: a 1.0 m oak chair (seat, four legs,
//!   backrest) with a generated wood-grain texture ([`oak_texture`]). The glTF version is a node
//!   hierarchy (a root node, one child node per part, the leg and post meshes
//!   instanced twice); the OBJ version has the same triangles with the node offsets baked in.
//! * `cone.glb`: a 0.70 m traffic cone, an orange base plate and a body textured with an
//!   orange/white striped PNG.
//! * `crate.glb`, `crate.obj` + `crate.mtl` + `crate.png`: a 0.60 m wooden crate with a generated
//!   plank texture.
//!
//! Run: `cargo run --example make_props [-- OUT_DIR]` (default `assets/props` in the crate).
//! The output is deterministic (no random generator, fixed PNG encoder), so re-running it gives
//! identical files.
//!
//! # Conventions
//! Metres, `y` up, the ground at `y = 0`, the props' fronts facing `+z` (glTF). Colours are linear
//! RGB in glTF `baseColorFactor` and MTL `Kd`; texture texels are sRGB. glTF texture coordinates
//! have their origin at the top-left; OBJ `vt` is written as `1 − v` (origin bottom-left).

use std::error::Error;
use std::f32::consts::TAU;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

/// Linear-RGB wood colour of the chair (sRGB ≈ (160, 105, 60), a mid oak).
const WOOD_LINEAR: [f32; 4] = [0.352, 0.141, 0.045, 1.0];
/// Linear-RGB traffic orange (sRGB ≈ (255, 100, 0), close to RAL 2009 traffic orange).
const ORANGE_LINEAR: [f32; 4] = [1.0, 0.127, 0.0, 1.0];
/// Perceptual roughness of every shipped prop's material (glTF `roughnessFactor`; MTL `Ns` from it):
/// unfinished wood and plastic, a faint broad highlight.
const ROUGHNESS: f64 = 0.8;
/// White, used as the base colour factor under textures (the texture alone gives the colour).
const WHITE: [f32; 4] = [1.0, 1.0, 1.0, 1.0];
/// Chair: total height (top of the back posts), metres. The user-study prop of the paper is 1 m.
const CHAIR_HEIGHT: f32 = 1.0;
/// Chair seat: width (x), depth (z), thickness, height of its top surface (typical dining chair).
const SEAT: [f32; 4] = [0.44, 0.42, 0.04, 0.46];
/// Chair legs and back posts: square section side, metres.
const LEG: f32 = 0.04;
/// Backrest panel: height, thickness, and height of its top edge.
const BACKREST: [f32; 3] = [0.26, 0.025, 0.95];
/// Traffic cone: total height, base plate side and thickness, body radius at bottom and top
/// (proportions of a common 700 mm road cone).
const CONE: [f32; 5] = [0.70, 0.38, 0.03, 0.15, 0.025];
/// Sides of the cone's body.
const CONE_SEGMENTS: usize = 32;
/// Crate side, metres.
const CRATE: f32 = 0.60;

/// glTF component type and buffer-view target codes (glTF 2.0 spec §5.1.3, §5.11.4).
const GL_FLOAT: u32 = 5126;
const GL_UNSIGNED_INT: u32 = 5125;
const GL_ARRAY_BUFFER: u32 = 34962;
const GL_ELEMENT_ARRAY_BUFFER: u32 = 34963;
/// glTF sampler codes: LINEAR, LINEAR_MIPMAP_LINEAR, REPEAT (glTF 2.0 spec §5.26).
const GL_LINEAR: u32 = 9729;
const GL_LINEAR_MIPMAP_LINEAR: u32 = 9987;
const GL_REPEAT: u32 = 10497;
/// GLB container magic, version and chunk types (glTF 2.0 spec §4.4).
const GLB_MAGIC: u32 = 0x4654_6C67;
const GLB_VERSION: u32 = 2;
const GLB_CHUNK_JSON: u32 = 0x4E4F_534A;
const GLB_CHUNK_BIN: u32 = 0x004E_4942;

/// One triangle mesh with one material.
#[derive(Default, Clone)]
struct Mesh {
    name: String,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
    indices: Vec<u32>,
    material: usize,
}

impl Mesh {
    fn new(name: &str, material: usize) -> Self {
        Mesh {
            name: name.to_string(),
            material,
            ..Default::default()
        }
    }

    /// Adds an axis-aligned box centred at `c` with sides `s`: 6 faces × 4 vertices, outward
    /// normals, counter-clockwise from outside, each face mapped to the whole texture.
    fn add_box(&mut self, c: [f32; 3], s: [f32; 3]) {
        let h = [0.5 * s[0], 0.5 * s[1], 0.5 * s[2]];
        // (normal, u axis, v axis): u to the right, v up as seen from outside.
        let faces: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
            ([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]),
            ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
            ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
            ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
            ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            ([0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ];
        for (n, u, v) in faces {
            let base = self.positions.len() as u32;
            for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let p: [f32; 3] =
                    std::array::from_fn(|k| c[k] + h[k] * (n[k] + su * u[k] + sv * v[k]));
                self.positions.push(p);
                self.normals.push(n);
                // glTF v runs down: the face's top edge (sv = +1) is v = 0.
                self.uvs.push([0.5 * (su + 1.0), 0.5 * (1.0 - sv)]);
            }
            self.indices
                .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
}

struct Material {
    name: &'static str,
    color: [f32; 4],
    /// Index into `Asset::images`.
    image: Option<usize>,
}

struct Node {
    name: String,
    mesh: Option<usize>,
    translation: [f32; 3],
    children: Vec<usize>,
}

/// A prop: materials, PNG images (file name, bytes), meshes and a node tree.
struct Asset {
    materials: Vec<Material>,
    images: Vec<(String, Vec<u8>)>,
    meshes: Vec<Mesh>,
    nodes: Vec<Node>,
    roots: Vec<usize>,
}

fn chair() -> Result<Asset, Box<dyn Error>> {
    let [sw, sd, st, sy] = SEAT;
    let leg_h = sy - st;
    let post_h = CHAIR_HEIGHT;
    let [bh, bt, btop] = BACKREST;
    let x = 0.5 * sw - 0.5 * LEG;
    let z = 0.5 * sd - 0.5 * LEG;
    let mut seat = Mesh::new("seat", 0);
    seat.add_box([0.0; 3], [sw, st, sd]);
    let mut leg = Mesh::new("front leg", 0);
    leg.add_box([0.0; 3], [LEG, leg_h, LEG]);
    let mut post = Mesh::new("back post", 0);
    post.add_box([0.0; 3], [LEG, post_h, LEG]);
    let mut back = Mesh::new("backrest", 0);
    back.add_box([0.0; 3], [sw - 2.0 * LEG, bh, bt]);
    let part = |name: &str, mesh: usize, t: [f32; 3]| Node {
        name: name.to_string(),
        mesh: Some(mesh),
        translation: t,
        children: vec![],
    };
    let nodes = vec![
        Node {
            name: "chair".to_string(),
            mesh: None,
            translation: [0.0; 3],
            children: (1..=6).collect(),
        },
        part("seat", 0, [0.0, sy - 0.5 * st, 0.0]),
        part("front leg left", 1, [-x, 0.5 * leg_h, z]),
        part("front leg right", 1, [x, 0.5 * leg_h, z]),
        part("back post left", 2, [-x, 0.5 * post_h, -z]),
        part("back post right", 2, [x, 0.5 * post_h, -z]),
        part("backrest", 3, [0.0, btop - 0.5 * bh, -z]),
    ];
    Ok(Asset {
        materials: vec![Material {
            name: "wood",
            color: WHITE,
            image: Some(0),
        }],
        images: vec![("chair.png".to_string(), png(&oak_texture())?)],
        meshes: vec![seat, leg, post, back],
        nodes,
        roots: vec![0],
    })
}

fn cone() -> Result<Asset, Box<dyn Error>> {
    let [height, plate, plate_t, r0, r1] = CONE;
    let mut base = Mesh::new("base", 0);
    base.add_box([0.0, 0.5 * plate_t, 0.0], [plate, plate_t, plate]);
    let mut body = Mesh::new("body", 1);
    // Side: a frustum from y = plate_t (radius r0) to y = height (radius r1), smooth normals.
    let slope = (r0 - r1) / (height - plate_t);
    for i in 0..=CONE_SEGMENTS {
        let a = TAU * i as f32 / CONE_SEGMENTS as f32;
        let (s, c) = a.sin_cos();
        let n = {
            let v = [s, slope, c];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / l, v[1] / l, v[2] / l]
        };
        let u = i as f32 / CONE_SEGMENTS as f32;
        body.positions.push([r1 * s, height, r1 * c]);
        body.normals.push(n);
        body.uvs.push([u, 0.0]);
        body.positions.push([r0 * s, plate_t, r0 * c]);
        body.normals.push(n);
        body.uvs.push([u, 1.0]);
    }
    for i in 0..CONE_SEGMENTS as u32 {
        let (t0, b0, t1, b1) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
        // Counter-clockwise seen from outside (angle a grows from +z toward +x).
        body.indices.extend([t0, b0, b1, t0, b1, t1]);
    }
    // Top cap (a flat disc, orange like the top of the texture).
    let centre = body.positions.len() as u32;
    body.positions.push([0.0, height, 0.0]);
    body.normals.push([0.0, 1.0, 0.0]);
    body.uvs.push([0.5, 0.0]);
    for i in 0..=CONE_SEGMENTS {
        let a = TAU * i as f32 / CONE_SEGMENTS as f32;
        body.positions.push([r1 * a.sin(), height, r1 * a.cos()]);
        body.normals.push([0.0, 1.0, 0.0]);
        body.uvs.push([i as f32 / CONE_SEGMENTS as f32, 0.0]);
    }
    for i in 0..CONE_SEGMENTS as u32 {
        body.indices
            .extend([centre, centre + 1 + i, centre + 2 + i]);
    }
    Ok(Asset {
        materials: vec![
            Material {
                name: "orange",
                color: ORANGE_LINEAR,
                image: None,
            },
            Material {
                name: "stripes",
                color: WHITE,
                image: Some(0),
            },
        ],
        images: vec![("cone.png".to_string(), png(&stripes_texture())?)],
        meshes: vec![base, body],
        nodes: vec![
            Node {
                name: "cone".to_string(),
                mesh: None,
                translation: [0.0; 3],
                children: vec![1, 2],
            },
            Node {
                name: "base".to_string(),
                mesh: Some(0),
                translation: [0.0; 3],
                children: vec![],
            },
            Node {
                name: "body".to_string(),
                mesh: Some(1),
                translation: [0.0; 3],
                children: vec![],
            },
        ],
        roots: vec![0],
    })
}

fn crate_box() -> Result<Asset, Box<dyn Error>> {
    let mut mesh = Mesh::new("crate", 0);
    mesh.add_box([0.0, 0.5 * CRATE, 0.0], [CRATE; 3]);
    Ok(Asset {
        materials: vec![Material {
            name: "crate wood",
            color: WHITE,
            image: Some(0),
        }],
        images: vec![("crate.png".to_string(), png(&wood_texture())?)],
        meshes: vec![mesh],
        nodes: vec![Node {
            name: "crate".to_string(),
            mesh: Some(0),
            translation: [0.0; 3],
            children: vec![],
        }],
        roots: vec![0],
    })
}

/// 16 × 64 sRGB texture for the cone body: orange with two white reflective bands (top of the
/// image = top of the cone).
fn stripes_texture() -> image::RgbaImage {
    image::RgbaImage::from_fn(16, 64, |_, y| {
        let band = (14..24).contains(&y) || (32..40).contains(&y);
        if band {
            image::Rgba([240, 240, 235, 255])
        } else {
            image::Rgba([255, 100, 0, 255])
        }
    })
}

/// A 32-bit integer hash (Chris Wellons' "lowbias32"): the textures' deterministic grain.
fn hash(x: u32) -> u32 {
    let mut x = x ^ (x >> 16);
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// 128 × 128 sRGB oak texture for the chair: grain along the texture's v axis (each box face maps
/// to the whole texture, v up the face: along the legs and posts), three growth rings across u that
/// waver slowly along v, per-column streaks and fine pores; a hash rather than a random generator
/// so the file is reproducible. Coarse on purpose: a face is often only 20–60 px on screen, where a
/// fine grain would be averaged away by the mipmaps. Its mean is close to the earlier flat colour,
/// [`WOOD_LINEAR`] (sRGB ≈ (160, 105, 60)).
fn oak_texture() -> image::RgbaImage {
    const SIDE: u32 = 128;
    let mean = WOOD_LINEAR.map(|c| {
        // Linear → sRGB code value.
        let s = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        s * 255.0
    });
    image::RgbaImage::from_fn(SIDE, SIDE, |x, y| {
        let (fx, fy) = (x as f32 / SIDE as f32, y as f32 / SIDE as f32);
        // Rings: a sine across u whose phase wavers slowly along v.
        let waver = 0.25 * (TAU * (fy + 0.2)).sin() + 0.08 * (TAU * 3.0 * fy).sin();
        let ring = (TAU * (3.0 * fx + waver)).sin();
        let late = ring.max(0.0).powi(2); // dark latewood bands
        let streak = (hash(x / 2 + 17) % 100) as f32 / 100.0;
        let pore = (hash(x * 7919 + (y / 2) * 104_729) % 100) as f32 / 100.0;
        let shade = 1.0 + 0.14 - 0.3 * late - 0.1 * streak - 0.06 * pore;
        let c = |k: usize| (mean[k] * shade).round().clamp(0.0, 255.0) as u8;
        image::Rgba([c(0), c(1), c(2), 255])
    })
}

/// 128 × 128 sRGB plank texture for the crate: five horizontal planks with a deterministic grain
/// (a hash, not a random generator, so the file is reproducible), dark gaps, and a frame.
fn wood_texture() -> image::RgbaImage {
    const SIDE: u32 = 128;
    const PLANK: u32 = SIDE / 5;
    const FRAME: u32 = 10;
    image::RgbaImage::from_fn(SIDE, SIDE, |x, y| {
        let plank = y / PLANK;
        let inner = FRAME..SIDE - FRAME;
        let frame = !inner.contains(&x) || !inner.contains(&y);
        let gap = y % PLANK == 0
            || (frame
                && (x == FRAME || x == SIDE - FRAME - 1 || y == FRAME || y == SIDE - FRAME - 1));
        // Grain: streaks along x that vary slowly, per plank.
        let streak = hash(plank * 977 + (y % PLANK) / 2) % 24;
        let fine = hash(x / 6 + 131 * y + 7919 * plank) % 10;
        let tone = 150 + streak as i32 + fine as i32 - if frame { 25 } else { 0 };
        if gap {
            image::Rgba([70, 45, 25, 255])
        } else {
            let t = tone.clamp(0, 255);
            image::Rgba([t as u8, (t * 7 / 10) as u8, (t * 4 / 10) as u8, 255])
        }
    })
}

fn png(img: &image::RgbaImage) -> Result<Vec<u8>, Box<dyn Error>> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

/// Appends `bytes` to the binary chunk (4-byte aligned) and returns its buffer view index.
fn push_view(
    bin: &mut Vec<u8>,
    views: &mut Vec<Value>,
    bytes: &[u8],
    target: Option<u32>,
) -> usize {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let mut v = json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()});
    if let Some(t) = target {
        v["target"] = json!(t);
    }
    bin.extend_from_slice(bytes);
    views.push(v);
    views.len() - 1
}

fn write_glb(asset: &Asset, path: &Path) -> Result<(), Box<dyn Error>> {
    let mut bin = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut meshes = Vec::new();
    for m in &asset.meshes {
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for p in &m.positions {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        let n = m.positions.len();
        let v = push_view(
            &mut bin,
            &mut views,
            bytemuck::cast_slice(&m.positions),
            Some(GL_ARRAY_BUFFER),
        );
        accessors.push(
            json!({"bufferView": v, "componentType": GL_FLOAT, "count": n,
            "type": "VEC3", "min": min, "max": max}),
        );
        let v = push_view(
            &mut bin,
            &mut views,
            bytemuck::cast_slice(&m.normals),
            Some(GL_ARRAY_BUFFER),
        );
        accessors
            .push(json!({"bufferView": v, "componentType": GL_FLOAT, "count": n, "type": "VEC3"}));
        let mut attributes =
            json!({"POSITION": accessors.len() - 2, "NORMAL": accessors.len() - 1});
        // Texture coordinates only where a texture uses them (keeps the Khronos validator quiet).
        if asset.materials[m.material].image.is_some() {
            let v = push_view(
                &mut bin,
                &mut views,
                bytemuck::cast_slice(&m.uvs),
                Some(GL_ARRAY_BUFFER),
            );
            accessors.push(
                json!({"bufferView": v, "componentType": GL_FLOAT, "count": n, "type": "VEC2"}),
            );
            attributes["TEXCOORD_0"] = json!(accessors.len() - 1);
        }
        let v = push_view(
            &mut bin,
            &mut views,
            bytemuck::cast_slice(&m.indices),
            Some(GL_ELEMENT_ARRAY_BUFFER),
        );
        accessors.push(json!({"bufferView": v, "componentType": GL_UNSIGNED_INT,
            "count": m.indices.len(), "type": "SCALAR"}));
        meshes.push(json!({"name": m.name, "primitives": [{
            "attributes": attributes,
            "indices": accessors.len() - 1, "material": m.material, "mode": 4}]}));
    }
    let mut images = Vec::new();
    for (name, bytes) in &asset.images {
        let v = push_view(&mut bin, &mut views, bytes, None);
        images.push(json!({"name": name, "bufferView": v, "mimeType": "image/png"}));
    }
    let textures: Vec<Value> = (0..asset.images.len())
        .map(|i| json!({"sampler": 0, "source": i}))
        .collect();
    let materials: Vec<Value> = asset
        .materials
        .iter()
        .map(|m| {
            let mut pbr =
                json!({"baseColorFactor": m.color, "metallicFactor": 0.0, "roughnessFactor": ROUGHNESS});
            if let Some(i) = m.image {
                pbr["baseColorTexture"] = json!({"index": i});
            }
            json!({"name": m.name, "pbrMetallicRoughness": pbr})
        })
        .collect();
    let nodes: Vec<Value> = asset
        .nodes
        .iter()
        .map(|n| {
            let mut v = json!({"name": n.name});
            if let Some(m) = n.mesh {
                v["mesh"] = json!(m);
            }
            if n.translation != [0.0; 3] {
                v["translation"] = json!(n.translation);
            }
            if !n.children.is_empty() {
                v["children"] = json!(n.children);
            }
            v
        })
        .collect();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "svm-insert examples/make_props.rs"},
        "scene": 0,
        "scenes": [{"nodes": asset.roots}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    if !images.is_empty() {
        doc["images"] = json!(images);
        doc["textures"] = json!(textures);
        doc["samplers"] = json!([{"magFilter": GL_LINEAR, "minFilter": GL_LINEAR_MIPMAP_LINEAR,
            "wrapS": GL_REPEAT, "wrapT": GL_REPEAT}]);
    }
    let mut json_bytes = serde_json::to_vec(&doc)?;
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    for word in [GLB_MAGIC, GLB_VERSION, u32::try_from(total)?] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    out.extend_from_slice(&u32::try_from(json_bytes.len())?.to_le_bytes());
    out.extend_from_slice(&GLB_CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&u32::try_from(bin.len())?.to_le_bytes());
    out.extend_from_slice(&GLB_CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin);
    std::fs::write(path, out)?;
    Ok(())
}

/// Writes `stem.obj` and `stem.mtl` (and the PNG textures) into `dir`, baking node translations.
fn write_obj(asset: &Asset, dir: &Path, stem: &str) -> Result<(), Box<dyn Error>> {
    let mut obj = String::new();
    writeln!(
        obj,
        "# {stem}: written by svm-insert examples/make_props.rs (metres, y up)"
    )?;
    writeln!(obj, "mtllib {stem}.mtl")?;
    let mut base = 1usize;
    let mut stack: Vec<(usize, [f32; 3])> = asset.roots.iter().map(|&r| (r, [0.0; 3])).collect();
    let mut order = Vec::new();
    while let Some((i, parent)) = stack.pop() {
        let n = &asset.nodes[i];
        let t = std::array::from_fn(|k| parent[k] + n.translation[k]);
        order.push((i, t));
        for &c in n.children.iter().rev() {
            stack.push((c, t));
        }
    }
    for (i, t) in order {
        let node = &asset.nodes[i];
        let Some(mi) = node.mesh else { continue };
        let m = &asset.meshes[mi];
        writeln!(obj, "o {}", node.name.replace(' ', "_"))?;
        writeln!(
            obj,
            "usemtl {}",
            asset.materials[m.material].name.replace(' ', "_")
        )?;
        for p in &m.positions {
            writeln!(obj, "v {} {} {}", p[0] + t[0], p[1] + t[1], p[2] + t[2])?;
        }
        for uv in &m.uvs {
            writeln!(obj, "vt {} {}", uv[0], 1.0 - uv[1])?;
        }
        for n in &m.normals {
            writeln!(obj, "vn {} {} {}", n[0], n[1], n[2])?;
        }
        for tri in m.indices.chunks_exact(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| i as usize + base);
            writeln!(obj, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?;
        }
        base += m.positions.len();
    }
    let mut mtl = String::new();
    writeln!(
        mtl,
        "# {stem}: written by svm-insert examples/make_props.rs (Kd is linear RGB)"
    )?;
    for m in &asset.materials {
        writeln!(mtl, "newmtl {}", m.name.replace(' ', "_"))?;
        writeln!(mtl, "Kd {} {} {}", m.color[0], m.color[1], m.color[2])?;
        writeln!(mtl, "d {}", m.color[3])?;
        // The glTF material's specular (dielectric, roughness ROUGHNESS) in MTL terms:
        // Ks > 0 turns it on, Ns = 2 / r² − 2 gives the same roughness (src/prop/obj_load.rs).
        writeln!(mtl, "Ks 0.04 0.04 0.04")?;
        writeln!(mtl, "Ns {:.4}", 2.0 / (ROUGHNESS * ROUGHNESS) - 2.0)?;
        writeln!(mtl, "illum 2")?;
        if let Some(i) = m.image {
            let (name, bytes) = &asset.images[i];
            std::fs::write(dir.join(name), bytes)?;
            writeln!(mtl, "map_Kd {name}")?;
        }
    }
    std::fs::write(dir.join(format!("{stem}.obj")), obj)?;
    std::fs::write(dir.join(format!("{stem}.mtl")), mtl)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let dir: PathBuf = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/props"));
    std::fs::create_dir_all(&dir)?;
    let chair = chair()?;
    write_glb(&chair, &dir.join("chair.glb"))?;
    write_obj(&chair, &dir, "chair")?;
    write_glb(&cone()?, &dir.join("cone.glb"))?;
    let crate_asset = crate_box()?;
    write_glb(&crate_asset, &dir.join("crate.glb"))?;
    write_obj(&crate_asset, &dir, "crate")?;
    for name in [
        "chair.glb",
        "chair.obj",
        "cone.glb",
        "crate.glb",
        "crate.obj",
    ] {
        let prop = svm_insert::prop::Prop::load(dir.join(name))?;
        let b = prop.bounds().ok_or("no bounds")?;
        println!(
            "{:<10} {:>5} triangles  bounds min {:.3?} max {:.3?}",
            name,
            prop.triangle_count(),
            b.min.to_array(),
            b.max.to_array()
        );
    }
    Ok(())
}
