//! Prop loaders on the shipped assets (`assets/props`, made by `examples/make_props.rs`) and on
//! small glTF/OBJ files written by the tests themselves, including hostile ones.

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec2, Vec3};
use serde_json::{json, Value};
use svm_insert::prop::{
    Prop, PropError, PropScale, MAX_DATA_URI_BYTES, MAX_TOTAL_INDICES, MAX_TOTAL_VERTICES,
};

mod common;
use common::scratch;

fn asset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/props")
        .join(name)
}

/// Standard base64 with padding (RFC 4648 §4), for data URIs.
fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn png_bytes(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Vec<u8> {
    let img = image::RgbaImage::from_fn(w, h, |x, y| image::Rgba(f(x, y)));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// A 2 × 2 texture: red, green / blue, white (top row first).
fn quad_texture() -> Vec<u8> {
    png_bytes(2, 2, |x, y| match (x, y) {
        (0, 0) => [255, 0, 0, 255],
        (1, 0) => [0, 255, 0, 255],
        (0, 1) => [0, 0, 255, 255],
        _ => [255, 255, 255, 255],
    })
}

/// Binary data of one quad in the z = 0 plane, x, y in [0, 1]: 4 positions, 4 normals (+z),
/// 4 uvs, 6 u16 indices; returns (bytes, offsets of [pos, nrm, uv, idx]).
fn quad_buffer(positions: [[f32; 3]; 4]) -> (Vec<u8>, [usize; 4]) {
    let mut b = f32_bytes(&positions.concat());
    let n_off = b.len();
    b.extend(f32_bytes(&[0.0, 0.0, 1.0].repeat(4)));
    let uv_off = b.len();
    b.extend(f32_bytes(&[0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]));
    let i_off = b.len();
    for i in [0u16, 1, 2, 0, 2, 3] {
        b.extend(i.to_le_bytes());
    }
    (b, [0, n_off, uv_off, i_off])
}

const QUAD: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];

/// A glTF document for the quad buffer: one mesh, the given nodes and scene roots, an optional
/// texture from `image_uri`, and optionally no NORMAL attribute.
fn quad_gltf(
    buffer_uri: &str,
    len: usize,
    offs: [usize; 4],
    image_uri: Option<&str>,
    normals: bool,
    nodes: Value,
    roots: Value,
) -> Value {
    let mut attributes = json!({"POSITION": 0, "TEXCOORD_0": 2});
    if normals {
        attributes["NORMAL"] = json!(1);
    }
    let mut doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": roots}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": attributes, "indices": 3, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 1.0, 1.0]}}],
        "buffers": [{"uri": buffer_uri, "byteLength": len}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": offs[0], "byteLength": 48},
            {"buffer": 0, "byteOffset": offs[1], "byteLength": 48},
            {"buffer": 0, "byteOffset": offs[2], "byteLength": 32},
            {"buffer": 0, "byteOffset": offs[3], "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ]
    });
    if let Some(uri) = image_uri {
        doc["images"] = json!([{"uri": uri}]);
        doc["textures"] = json!([{"source": 0}]);
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
    }
    doc
}

fn simple_quad_gltf(buffer_uri: &str, image_uri: Option<&str>) -> Value {
    let (b, offs) = quad_buffer(QUAD);
    quad_gltf(
        buffer_uri,
        b.len(),
        offs,
        image_uri,
        true,
        json!([{"mesh": 0}]),
        json!([0]),
    )
}

fn write_json(path: &Path, doc: &Value) {
    std::fs::write(path, serde_json::to_vec_pretty(doc).unwrap()).unwrap();
}

/// Asserts that loading fails with an error matching `pred` whose message names the file.
fn assert_err(path: &Path, pred: impl Fn(&PropError) -> bool, what: &str) {
    match Prop::load(path) {
        Ok(_) => panic!("{what}: {} loaded but must be refused", path.display()),
        Err(e) => {
            assert!(pred(&e), "{what}: wrong error: {e}");
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            let msg = e.to_string();
            assert!(
                msg.contains(&name),
                "{what}: message does not name the file: {msg}"
            );
            assert!(
                !msg.contains('\n'),
                "{what}: message is not one line: {msg}"
            );
        }
    }
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

#[test]
fn shipped_props_load_with_expected_sizes() {
    for (name, height, textured) in [
        ("chair.glb", 1.0, true),
        ("chair.obj", 1.0, true),
        ("cone.glb", 0.70, true),
        ("crate.glb", 0.60, true),
        ("crate.obj", 0.60, true),
    ] {
        let prop = Prop::load(asset(name)).unwrap_or_else(|e| panic!("{e}"));
        let b = prop.bounds().unwrap();
        assert!((b.min.y).abs() < 1e-6, "{name} does not stand on y = 0");
        assert!(
            (b.size().y - height).abs() < 1e-5,
            "{name}: height {}",
            b.size().y
        );
        assert_eq!(
            prop.primitives.iter().any(|p| p.texture.is_some()),
            textured,
            "{name}"
        );
        for p in &prop.primitives {
            for n in &p.normals {
                assert!((Vec3::from(*n).length() - 1.0).abs() < 1e-5, "{name}");
            }
        }
    }
}

#[test]
fn gltf_and_obj_chairs_agree() {
    let glb = Prop::load(asset("chair.glb")).unwrap();
    let obj = Prop::load(asset("chair.obj")).unwrap();
    assert_eq!(glb.triangle_count(), obj.triangle_count());
    assert_eq!(
        glb.triangle_count(),
        6 * 12,
        "seat, 4 legs/posts, backrest: 12 triangles each"
    );
    let (a, b) = (glb.bounds().unwrap(), obj.bounds().unwrap());
    assert!(close(a.min, b.min) && close(a.max, b.max), "{a:?} vs {b:?}");
    // The same shading: the glTF material's roughness 0.8 is the MTL's Ns, both specular.
    let (mg, mo) = (&glb.primitives[0].material, &obj.primitives[0].material);
    assert!(mg.specular && mo.specular);
    assert!(
        (mg.roughness - 0.8).abs() < 1e-6 && (mo.roughness - 0.8).abs() < 1e-4,
        "{mg:?} {mo:?}"
    );
    assert_eq!((mg.metallic, mo.metallic), (0.0, 0.0));
    // Same base colour in both (MTL Kd written as the glTF linear factor) and the same generated
    // oak texture (issue 17: the chair is no longer one flat brown).
    assert_eq!(glb.primitives[0].base_color, obj.primitives[0].base_color);
    let (tg, to) = (
        glb.primitives[0].texture.as_ref().unwrap(),
        obj.primitives[0].texture.as_ref().unwrap(),
    );
    assert_eq!((tg.width, tg.height), (128, 128));
    assert_eq!(tg, to);
    // The glTF hierarchy was applied: the seat top at 0.46 m.
    let seat_top = glb.primitives[0]
        .positions
        .iter()
        .map(|p| p[1])
        .fold(f32::MIN, f32::max);
    assert!((seat_top - 0.46).abs() < 1e-5, "{seat_top}");
}

#[test]
fn gltf_and_obj_crates_have_same_texture_and_uvs() {
    let glb = Prop::load(asset("crate.glb")).unwrap();
    let obj = Prop::load(asset("crate.obj")).unwrap();
    let (tg, to) = (
        glb.primitives[0].texture.as_ref().unwrap(),
        obj.primitives[0].texture.as_ref().unwrap(),
    );
    assert_eq!((tg.width, tg.height), (128, 128));
    assert_eq!(tg, to);
    // Every (position, uv) corner of one appears in the other (OBJ v flipped back).
    let corners = |p: &Prop| {
        let mut v: Vec<[i64; 5]> = p.primitives[0]
            .indices
            .iter()
            .map(|&i| {
                let q = p.primitives[0].positions[i as usize];
                let t = p.primitives[0].uvs[i as usize];
                [q[0], q[1], q[2], t[0], t[1]].map(|x| (x * 1e4).round() as i64)
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(corners(&glb), corners(&obj));
}

#[test]
fn model_matrix_stands_the_chair_at_the_requested_height() {
    let chair = Prop::load(asset("chair.glb")).unwrap();
    let b = chair.bounds().unwrap();
    let yaw = 30f32.to_radians();
    let m = chair
        .model_matrix(PropScale::Height(1.7), yaw, Vec2::new(2.0, -6.0))
        .unwrap();
    let mut lo = Vec3::splat(f32::MAX);
    let mut hi = Vec3::splat(f32::MIN);
    for p in &chair.primitives {
        for q in &p.positions {
            let w = m.transform_point3(Vec3::from(*q));
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    assert!(lo.y.abs() < 1e-5 && (hi.y - 1.7).abs() < 1e-5, "{lo} {hi}");
    // The bottom centre of the bounds lands on the ground point.
    let c = m.transform_point3(Vec3::new(b.centre().x, b.min.y, b.centre().z));
    assert!(close(c, Vec3::new(2.0, 0.0, -6.0)), "{c}");
    // Yaw about +y: the front (+z) direction turns toward +x.
    let front = m.transform_vector3(Vec3::Z).normalize();
    assert!(
        close(front, Vec3::new(yaw.sin(), 0.0, yaw.cos())),
        "{front}"
    );
}

#[test]
fn gltf_with_external_bin_and_texture() {
    let dir = scratch("external");
    let (b, _) = quad_buffer(QUAD);
    std::fs::create_dir_all(dir.join("data")).unwrap();
    std::fs::write(dir.join("data/quad data.bin"), &b).unwrap();
    std::fs::write(dir.join("tex.png"), quad_texture()).unwrap();
    let path = dir.join("quad.gltf");
    write_json(
        &path,
        &simple_quad_gltf("data/quad%20data.bin", Some("./tex.png")),
    );
    let prop = Prop::load(&path).unwrap();
    assert_eq!(prop.primitives.len(), 1);
    let p = &prop.primitives[0];
    assert_eq!(p.positions, QUAD.to_vec());
    assert_eq!(p.indices, vec![0, 1, 2, 0, 2, 3]);
    assert_eq!(p.uvs[0], [0.0, 1.0]);
    assert_eq!(p.base_color, [0.5, 0.25, 1.0, 1.0]);
    let t = p.texture.as_ref().unwrap();
    assert_eq!((t.width, t.height), (2, 2));
    assert_eq!(&t.rgba8[0..4], &[255, 0, 0, 255], "top-left texel first");
    assert_eq!(
        &t.rgba8[8..12],
        &[0, 0, 255, 255],
        "second row is the bottom row"
    );
}

#[test]
fn gltf_with_data_uris() {
    let dir = scratch("datauri");
    let (b, _) = quad_buffer(QUAD);
    let buf_uri = format!("data:application/octet-stream;base64,{}", base64(&b));
    let img_uri = format!("data:image/png;base64,{}", base64(&quad_texture()));
    let path = dir.join("embedded.gltf");
    write_json(&path, &simple_quad_gltf(&buf_uri, Some(&img_uri)));
    let prop = Prop::load(&path).unwrap();
    let p = &prop.primitives[0];
    assert_eq!(p.positions, QUAD.to_vec());
    assert_eq!(p.texture.as_ref().unwrap().rgba8[4..8], [0, 255, 0, 255]);
}

#[test]
fn gltf_pbr_materials_are_loaded() {
    // Issue 17: metallic-roughness, normal and occlusion textures, alpha mode, double-sided.
    let dir = scratch("pbr");
    let (b, _) = quad_buffer(QUAD);
    let buf_uri = format!("data:application/octet-stream;base64,{}", base64(&b));
    let img_uri = format!("data:image/png;base64,{}", base64(&quad_texture()));
    let mut doc = simple_quad_gltf(&buf_uri, Some(&img_uri));
    doc["materials"][0] = json!({
        "pbrMetallicRoughness": {
            "baseColorTexture": {"index": 0},
            "metallicFactor": 0.25, "roughnessFactor": 0.6,
            "metallicRoughnessTexture": {"index": 0}
        },
        "normalTexture": {"index": 0, "scale": 0.5},
        "occlusionTexture": {"index": 0, "strength": 0.7},
        "alphaMode": "MASK", "alphaCutoff": 0.3, "doubleSided": true
    });
    let path = dir.join("pbr.gltf");
    write_json(&path, &doc);
    let prop = Prop::load(&path).unwrap();
    let m = &prop.primitives[0].material;
    assert_eq!((m.metallic, m.roughness), (0.25, 0.6));
    assert_eq!((m.normal_scale, m.occlusion_strength), (0.5, 0.7));
    assert_eq!(m.alpha_mode, svm_insert::prop::AlphaMode::Mask(0.3));
    assert!(m.double_sided && m.specular);
    for t in [&m.metallic_roughness, &m.normal, &m.occlusion] {
        assert_eq!(t.as_ref().unwrap().rgba8[4..8], [0, 255, 0, 255]);
    }
    // The defaults: opaque, single-sided, metallic and roughness 1, no maps.
    doc["materials"][0] = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}});
    write_json(&path, &doc);
    let m = Prop::load(&path).unwrap().primitives[0].material.clone();
    assert_eq!(m.alpha_mode, svm_insert::prop::AlphaMode::Opaque);
    assert!(!m.double_sided && m.normal.is_none() && m.occlusion.is_none());
    assert_eq!((m.metallic, m.roughness), (1.0, 1.0));
    // A map on another texture-coordinate set than the base colour's is refused.
    doc["materials"][0] = json!({
        "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}},
        "normalTexture": {"index": 0, "texCoord": 1}
    });
    write_json(&path, &doc);
    assert_err(
        &path,
        |e| e.to_string().contains("TEXCOORD_1"),
        "normal map on TEXCOORD_1",
    );
}

#[test]
fn node_hierarchy_transforms_are_applied() {
    let dir = scratch("hierarchy");
    let (b, offs) = quad_buffer(QUAD);
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    let rot = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let nodes = json!([
        {"translation": [10.0, 0.0, 0.0], "children": [1]},
        {"rotation": rot.to_array(), "scale": [2.0, 2.0, 2.0], "children": [2]},
        {"mesh": 0, "translation": [0.0, 1.0, 0.0]},
        // A mirrored instance: winding must be flipped to stay counter-clockwise.
        {"mesh": 0, "matrix": [-1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,
                               0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]}
    ]);
    let path = dir.join("tree.gltf");
    write_json(
        &path,
        &quad_gltf("q.bin", b.len(), offs, None, true, nodes, json!([0, 3])),
    );
    let prop = Prop::load(&path).unwrap();
    assert_eq!(prop.primitives.len(), 2);
    let m = Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0))
        * Mat4::from_scale_rotation_translation(Vec3::splat(2.0), rot, Vec3::ZERO)
        * Mat4::from_translation(Vec3::Y);
    for (q, got) in QUAD.iter().zip(&prop.primitives[0].positions) {
        let want = m.transform_point3(Vec3::from(*q));
        assert!(close(want, Vec3::from(*got)), "{want} vs {got:?}");
    }
    // The quad's +z normal, rotated 90° about y, points along +x.
    assert!(close(Vec3::from(prop.primitives[0].normals[0]), Vec3::X));
    // Mirrored copy: x negated, normal still +z, triangles still facing their normal.
    let p = &prop.primitives[1];
    assert_eq!(p.positions[1], [-1.0, 0.0, 0.0]);
    for tri in p.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| Vec3::from(p.positions[tri[k] as usize]));
        let face = (b - a).cross(c - a);
        assert!(face.dot(Vec3::from(p.normals[tri[0] as usize])) > 0.0);
    }
}

#[test]
fn missing_normals_are_generated_flat() {
    let dir = scratch("nonormals");
    // A tilted quad (a ramp rising along −z), so the face normal is not an axis.
    let ramp = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, -1.0],
        [0.0, 1.0, -1.0],
    ];
    let (b, offs) = quad_buffer(ramp);
    std::fs::write(dir.join("r.bin"), &b).unwrap();
    let path = dir.join("ramp.gltf");
    let mut doc = quad_gltf(
        "r.bin",
        b.len(),
        offs,
        None,
        false,
        json!([{"mesh": 0}]),
        json!([0]),
    );
    doc["accessors"][0]["max"] = json!([1.0, 1.0, 0.0]);
    doc["accessors"][0]["min"] = json!([0.0, 0.0, -1.0]);
    write_json(&path, &doc);
    let prop = Prop::load(&path).unwrap();
    let p = &prop.primitives[0];
    assert_eq!(
        p.positions.len(),
        6,
        "flat shading gives each triangle its own vertices"
    );
    assert_eq!(p.triangle_count(), 2);
    let want = Vec3::new(0.0, 1.0, 1.0).normalize();
    for n in &p.normals {
        assert!(close(Vec3::from(*n), want), "{n:?}");
    }
}

#[test]
fn obj_without_normals_or_mtl_gets_flat_normals_and_default_grey() {
    let dir = scratch("objplain");
    let path = dir.join("tri.obj");
    std::fs::write(
        &path,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 1 -1\nf 1 2 3\nf -4 -1 -2\n",
    )
    .unwrap();
    let prop = Prop::load(&path).unwrap();
    assert_eq!(prop.triangle_count(), 2);
    let p = &prop.primitives[0];
    assert!(close(Vec3::from(p.normals[0]), Vec3::Z));
    assert_eq!(p.base_color, [0.8, 0.8, 0.8, 1.0]);
}

// ---------------------------------------------------------------- hostile inputs

#[test]
fn gltf_uris_escaping_the_folder_are_refused_without_reading() {
    let root = scratch("escape");
    let dir = root.join("asset");
    std::fs::create_dir_all(&dir).unwrap();
    let (b, _) = quad_buffer(QUAD);
    // The targets exist, so only the path check can stop them.
    std::fs::write(root.join("secret.bin"), &b).unwrap();
    std::fs::write(root.join("secret.png"), quad_texture()).unwrap();
    std::fs::write(dir.join("ok.bin"), &b).unwrap();
    let secret = root.join("secret.bin");
    let abs = secret.to_string_lossy().to_string();
    let file_uri = format!("file://{abs}");
    for (i, (buffer, image)) in [
        ("../secret.bin", None),
        ("sub/../../secret.bin", None),
        ("%2E%2E/secret.bin", None),
        ("..\\secret.bin", None),
        (abs.as_str(), None),
        (file_uri.as_str(), None),
        ("file:secret.bin", None),
        ("https://example.com/secret.bin", None),
        ("ok.bin", Some("../secret.png")),
        ("ok.bin", Some(abs.replace(".bin", ".png").as_str())),
    ]
    .iter()
    .enumerate()
    {
        let path = dir.join(format!("escape{i}.gltf"));
        write_json(&path, &simple_quad_gltf(buffer, *image));
        assert_err(
            &path,
            |e| matches!(e, PropError::UnsafePath { .. }),
            &format!("{buffer} / {image:?}"),
        );
    }
}

#[cfg(unix)]
#[test]
fn symlink_out_of_the_folder_is_refused() {
    let root = scratch("symlink");
    let dir = root.join("asset");
    std::fs::create_dir_all(&dir).unwrap();
    let (b, _) = quad_buffer(QUAD);
    std::fs::write(root.join("secret.bin"), &b).unwrap();
    std::os::unix::fs::symlink(root.join("secret.bin"), dir.join("link.bin")).unwrap();
    let path = dir.join("link.gltf");
    write_json(&path, &simple_quad_gltf("link.bin", None));
    assert_err(
        &path,
        |e| matches!(e, PropError::UnsafePath { .. }),
        "symlink",
    );
}

#[test]
fn oversized_data_uri_is_refused() {
    let dir = scratch("bigdatauri");
    let payload = "A".repeat(MAX_DATA_URI_BYTES / 3 * 4 + 64);
    let path = dir.join("big.gltf");
    let mut doc = simple_quad_gltf(
        &format!("data:application/octet-stream;base64,{payload}"),
        None,
    );
    doc["buffers"][0]["byteLength"] = json!(MAX_DATA_URI_BYTES + 48);
    write_json(&path, &doc);
    assert_err(
        &path,
        |e| matches!(e, PropError::TooLarge { what, .. } if what.contains("data URI")),
        "data URI cap",
    );
}

#[test]
fn bad_data_uri_is_refused() {
    let dir = scratch("baddatauri");
    let path = dir.join("bad.gltf");
    write_json(
        &path,
        &simple_quad_gltf("data:application/octet-stream;base64,@@@@", None),
    );
    assert_err(
        &path,
        |e| matches!(e, PropError::BadDataUri { .. }),
        "bad base64",
    );
}

#[test]
fn too_many_vertices_are_refused() {
    let dir = scratch("vertexcap");
    // 400 k vertices instanced by 11 nodes: 4.4 M > MAX_TOTAL_VERTICES.
    let n = 400_000usize;
    let instances = MAX_TOTAL_VERTICES / n + 1;
    let mut b = Vec::with_capacity(n * 12);
    for i in 0..n {
        b.extend(f32_bytes(&[(i % 3) as f32, (i % 2) as f32, 0.0]));
    }
    std::fs::write(dir.join("big.bin"), &b).unwrap();
    let doc = json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": (0..instances).collect::<Vec<_>>()}],
        "nodes": vec![json!({"mesh": 0}); instances],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"uri": "big.bin", "byteLength": b.len()}],
        "bufferViews": [{"buffer": 0, "byteLength": b.len()}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3",
                       "min": [0.0, 0.0, 0.0], "max": [2.0, 1.0, 0.0]}]
    });
    let path = dir.join("many.gltf");
    write_json(&path, &doc);
    assert_err(
        &path,
        |e| matches!(e, PropError::TooLarge { what, .. } if what.contains("vertex")),
        "vertex cap",
    );
}

#[test]
fn accessor_and_view_ranges_are_checked() {
    let dir = scratch("ranges");
    let (b, offs) = quad_buffer(QUAD);
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    let base = || {
        quad_gltf(
            "q.bin",
            b.len(),
            offs,
            None,
            true,
            json!([{"mesh": 0}]),
            json!([0]),
        )
    };
    let mut cases: Vec<(&str, Value)> = Vec::new();
    let mut d = base();
    d["accessors"][0]["count"] = json!(1000);
    cases.push(("count overruns view", d));
    let mut d = base();
    d["accessors"][0]["byteOffset"] = json!(40);
    cases.push(("offset overruns view", d));
    let mut d = base();
    d["bufferViews"][0]["byteLength"] = json!(100_000);
    cases.push(("view overruns buffer", d));
    let mut d = base();
    d["buffers"][0]["byteLength"] = json!(100_000);
    cases.push(("buffer shorter than declared", d));
    let mut d = base();
    d["accessors"][0]["type"] = json!("VEC2");
    cases.push(("positions not VEC3", d));
    for (what, doc) in cases {
        let path = dir.join(format!("{}.gltf", what.replace(' ', "_")));
        write_json(&path, &doc);
        assert_err(
            &path,
            |e| match what {
                "buffer shorter than declared" => matches!(e, PropError::ShortBuffer { .. }),
                _ => matches!(e, PropError::BadAccessor { accessor: 0, .. }),
            },
            what,
        );
    }
}

#[test]
fn gltf_index_out_of_range_is_refused() {
    let dir = scratch("index");
    let (mut b, offs) = quad_buffer(QUAD);
    let last = b.len() - 2;
    b[last..].copy_from_slice(&7u16.to_le_bytes());
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    let path = dir.join("index.gltf");
    write_json(
        &path,
        &quad_gltf(
            "q.bin",
            b.len(),
            offs,
            None,
            true,
            json!([{"mesh": 0}]),
            json!([0]),
        ),
    );
    assert_err(
        &path,
        |e| {
            matches!(
                e,
                PropError::IndexOutOfRange {
                    index: 7,
                    vertex_count: 4,
                    ..
                }
            )
        },
        "index",
    );
}

#[test]
fn non_finite_positions_are_refused() {
    let dir = scratch("nan");
    for (i, bad) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY]
        .into_iter()
        .enumerate()
    {
        let mut q = QUAD;
        q[2][1] = bad;
        let (b, offs) = quad_buffer(q);
        let bin = format!("q{i}.bin");
        std::fs::write(dir.join(&bin), &b).unwrap();
        let path = dir.join(format!("nan{i}.gltf"));
        write_json(
            &path,
            &quad_gltf(
                &bin,
                b.len(),
                offs,
                None,
                true,
                json!([{"mesh": 0}]),
                json!([0]),
            ),
        );
        assert_err(
            &path,
            |e| matches!(e, PropError::NonFinitePosition { .. }),
            "nan",
        );
    }
    let obj = dir.join("nan.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n").unwrap();
    assert_err(
        &obj,
        |e| matches!(e, PropError::NonFinitePosition { .. }),
        "obj nan",
    );
}

#[test]
fn zero_height_props_are_refused() {
    let dir = scratch("flat");
    let flat = [
        [0.0, 0.5, 0.0],
        [1.0, 0.5, 0.0],
        [1.0, 0.5, -1.0],
        [0.0, 0.5, -1.0],
    ];
    let (b, offs) = quad_buffer(flat);
    std::fs::write(dir.join("f.bin"), &b).unwrap();
    let path = dir.join("flat.gltf");
    write_json(
        &path,
        &quad_gltf(
            "f.bin",
            b.len(),
            offs,
            None,
            true,
            json!([{"mesh": 0}]),
            json!([0]),
        ),
    );
    assert_err(
        &path,
        |e| matches!(e, PropError::ZeroSize { .. }),
        "flat gltf",
    );
    let obj = dir.join("flat.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n").unwrap();
    assert_err(
        &obj,
        |e| matches!(e, PropError::ZeroSize { .. }),
        "flat obj",
    );
    let empty = dir.join("empty.obj");
    std::fs::write(&empty, "v 0 0 0\n").unwrap();
    assert_err(
        &empty,
        |e| matches!(e, PropError::NoGeometry { .. }),
        "empty obj",
    );
}

#[test]
fn cyclic_hierarchy_is_refused() {
    let dir = scratch("cycle");
    let (b, offs) = quad_buffer(QUAD);
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    let nodes = json!([{"mesh": 0, "children": [1]}, {"children": [0]}]);
    let path = dir.join("cycle.gltf");
    write_json(
        &path,
        &quad_gltf("q.bin", b.len(), offs, None, true, nodes, json!([0])),
    );
    assert_err(
        &path,
        |e| matches!(e, PropError::BadHierarchy { .. }),
        "cycle",
    );
}

#[test]
fn malformed_gltf_and_unknown_extension_are_refused() {
    let dir = scratch("malformed");
    let path = dir.join("junk.glb");
    std::fs::write(&path, b"glTF\x02\x00\x00\x00\xff\xff\xff\xffnot really").unwrap();
    assert_err(&path, |e| matches!(e, PropError::Gltf { .. }), "junk glb");
    let path = dir.join("junk.gltf");
    std::fs::write(&path, b"{\"asset\": ").unwrap();
    assert_err(&path, |e| matches!(e, PropError::Gltf { .. }), "junk gltf");
    let path = dir.join("model.fbx");
    std::fs::write(&path, b"x").unwrap();
    assert_err(
        &path,
        |e| matches!(e, PropError::UnsupportedFormat { .. }),
        "fbx",
    );
    let path = dir.join("missing.glb");
    assert_err(&path, |e| matches!(e, PropError::Io { .. }), "missing");
}

#[test]
fn obj_bad_indices_are_refused() {
    let dir = scratch("objidx");
    for (i, face) in [
        "f 1 2 9",
        "f -1 -2 -9",
        "f 0 1 2",
        "f 1/5 2/1 3/1",
        "f 1//7 2//1 3//1",
    ]
    .iter()
    .enumerate()
    {
        let path = dir.join(format!("bad{i}.obj"));
        std::fs::write(
            &path,
            format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n{face}\n"),
        )
        .unwrap();
        assert_err(&path, |e| matches!(e, PropError::Obj { .. }), face);
    }
}

#[test]
fn obj_mtl_and_texture_paths_escaping_the_folder_are_refused() {
    let root = scratch("objescape");
    let dir = root.join("asset");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(root.join("secret.mtl"), "newmtl m\nKd 1 0 0\n").unwrap();
    std::fs::write(root.join("secret.png"), quad_texture()).unwrap();
    let secret_png = root.join("secret.png").to_string_lossy().to_string();
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n";
    let cases = [
        ("mtllib ../secret.mtl".to_string(), None),
        (
            format!("mtllib {}", root.join("secret.mtl").display()),
            None,
        ),
        ("mtllib file:secret.mtl".to_string(), None),
        (
            "mtllib ok.mtl".to_string(),
            Some("map_Kd ../secret.png".to_string()),
        ),
        (
            "mtllib ok.mtl".to_string(),
            Some(format!("map_Kd {secret_png}")),
        ),
        (
            "mtllib ok.mtl".to_string(),
            Some(format!("map_Kd -s 1 1 1 {secret_png}")),
        ),
    ];
    for (i, (mtllib, map)) in cases.iter().enumerate() {
        let mtl = format!("newmtl m\nKd 1 0 0\n{}\n", map.clone().unwrap_or_default());
        std::fs::write(dir.join("ok.mtl"), mtl).unwrap();
        let path = dir.join(format!("escape{i}.obj"));
        std::fs::write(&path, format!("{mtllib}\n{tri}")).unwrap();
        assert_err(&path, |e| matches!(e, PropError::UnsafePath { .. }), mtllib);
    }
}

#[test]
fn obj_with_mtl_texture_and_colour() {
    let dir = scratch("objtex");
    std::fs::write(dir.join("t.png"), quad_texture()).unwrap();
    std::fs::write(
        dir.join("m.mtl"),
        "newmtl a\nKd 0.25 0.5 1\nd 0.5\nmap_Kd t.png\nnewmtl b\nKd 0.1 0.2 0.3\n",
    )
    .unwrap();
    let path = dir.join("two.obj");
    std::fs::write(
        &path,
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n\
         usemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 1 3 2\n",
    )
    .unwrap();
    let prop = Prop::load(&path).unwrap();
    assert_eq!(prop.primitives.len(), 2);
    let a = prop
        .primitives
        .iter()
        .find(|p| p.texture.is_some())
        .unwrap();
    assert_eq!(a.base_color, [0.25, 0.5, 1.0, 0.5]);
    // OBJ vt (0, 0) is the bottom-left of the image: our v is 1 there.
    let i = a
        .positions
        .iter()
        .position(|p| *p == [0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(a.uvs[i], [0.0, 1.0]);
    let b = prop
        .primitives
        .iter()
        .find(|p| p.texture.is_none())
        .unwrap();
    assert_eq!(b.base_color, [0.1, 0.2, 0.3, 1.0]);
    // A missing MTL file is an error naming it.
    let path = dir.join("nomtl.obj");
    std::fs::write(
        &path,
        "mtllib nope.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    match Prop::load(&path) {
        Err(PropError::Io { path, .. }) => assert!(path.ends_with("nope.mtl")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn non_png_jpeg_texture_is_refused() {
    let dir = scratch("gif");
    let (b, _) = quad_buffer(QUAD);
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    std::fs::write(dir.join("t.gif"), b"GIF89a\x01\x00\x01\x00\x00\x00\x00;").unwrap();
    let path = dir.join("gif.gltf");
    write_json(&path, &simple_quad_gltf("q.bin", Some("t.gif")));
    assert_err(&path, |e| matches!(e, PropError::Texture { .. }), "gif");
}

#[test]
fn demo_photo_and_its_objects_file_agree() {
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo");
    let img = image::open(demo.join("vtest.jpg")).unwrap();
    assert_eq!((img.width(), img.height()), (768, 576));
    let objects: Value =
        serde_json::from_slice(&std::fs::read(demo.join("vtest.objects.json")).unwrap()).unwrap();
    let objects = objects.as_array().unwrap();
    assert_eq!(objects.len(), 6);
    for o in objects {
        assert_eq!(o["class"], "person");
        let b: Vec<f64> = o["bbox"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(b.len(), 4);
        assert!(
            b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= 768.0 && b[3] <= 576.0,
            "{b:?}"
        );
        // Standing people: taller than wide, and at least 50 px tall in this frame.
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        assert!(w > 0.0 && h > 1.5 * w && h > 50.0, "{b:?}");
    }
}

#[test]
fn sparse_accessors_are_refused_as_unsupported() {
    let dir = scratch("sparse");
    let (b, offs) = quad_buffer(QUAD);
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    let mut doc = quad_gltf(
        "q.bin",
        b.len(),
        offs,
        None,
        true,
        json!([{"mesh": 0}]),
        json!([0]),
    );
    doc["accessors"][0]["sparse"] = json!({"count": 1,
        "indices": {"bufferView": 3, "componentType": 5123},
        "values": {"bufferView": 0}});
    let path = dir.join("sparse.gltf");
    write_json(&path, &doc);
    assert_err(
        &path,
        |e| matches!(e, PropError::Unsupported { .. }),
        "sparse",
    );
}

#[test]
fn obj_face_bomb_is_refused_before_expansion() {
    let dir = scratch("objbomb");
    // One polygon with enough corners to triangulate into more than MAX_TOTAL_INDICES indices.
    let corners = MAX_TOTAL_INDICES / 3 + 3;
    let mut s = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\nf");
    s.reserve(corners * 2);
    for _ in 0..corners {
        s.push_str(" 1");
    }
    s.push('\n');
    let path = dir.join("bomb.obj");
    std::fs::write(&path, s).unwrap();
    assert_err(
        &path,
        |e| matches!(e, PropError::TooLarge { what, .. } if what.contains("index")),
        "face bomb",
    );
}

#[test]
fn jpeg_texture_is_decoded_to_rgba8() {
    let dir = scratch("jpeg");
    let (b, _) = quad_buffer(QUAD);
    std::fs::write(dir.join("q.bin"), &b).unwrap();
    // 16 × 8, left half sRGB (200, 40, 40), right half (40, 40, 200).
    let rgb = image::RgbImage::from_fn(16, 8, |x, _| {
        if x < 8 {
            image::Rgb([200, 40, 40])
        } else {
            image::Rgb([40, 40, 200])
        }
    });
    let mut jpg = std::io::Cursor::new(Vec::new());
    rgb.write_to(&mut jpg, image::ImageFormat::Jpeg).unwrap();
    std::fs::write(dir.join("t.jpg"), jpg.into_inner()).unwrap();
    let path = dir.join("jpeg.gltf");
    write_json(&path, &simple_quad_gltf("q.bin", Some("t.jpg")));
    let prop = Prop::load(&path).unwrap();
    let t = prop.primitives[0].texture.as_ref().unwrap();
    assert_eq!((t.width, t.height, t.rgba8.len()), (16, 8, 16 * 8 * 4));
    let texel = |x: usize, y: usize| &t.rgba8[(y * 16 + x) * 4..(y * 16 + x) * 4 + 4];
    let (l, r) = (texel(2, 4), texel(13, 4));
    assert!(l[0] > 150 && l[2] < 90 && l[3] == 255, "{l:?}");
    assert!(r[2] > 150 && r[0] < 90 && r[3] == 255, "{r:?}");
}
