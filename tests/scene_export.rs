//! `--export-scene`: the glTF scene, re-imported with the `gltf` crate, gives back the camera
//! projection of the props' corners; bad destinations fail in one line and leave no file.

use std::path::{Path, PathBuf};

use glam::{DMat4, DVec2, DVec3, Mat4, Vec2};
use svm_insert::camera::Camera;
use svm_insert::prop::{Prop, PropScale};
use svm_insert::render::view::{box_corners, transformed_corners};
use svm_insert::render::Lighting;
use svm_insert::scene_export::{write_scene, SceneInputs};

mod common;
use common::{assert_ok, bin, root, scratch};

/// Tolerance of the round trip (pixels), from the issue.
const TOLERANCE_PX: f64 = 0.1;

/// The camera as the file states it: yfov, aspect, the camera node's matrix, and the principal
/// point and image size from the camera's `extras`.
struct FileCamera {
    world_to_camera: DMat4,
    focal_px: f64,
    principal_point: DVec2,
}

impl FileCamera {
    fn project(&self, p: DVec3) -> DVec2 {
        let c = self.world_to_camera.transform_point3(p);
        assert!(c.z < 0.0, "corner behind the file's camera");
        let d = -c.z;
        DVec2::new(
            self.principal_point.x + self.focal_px * c.x / d,
            self.principal_point.y - self.focal_px * c.y / d,
        )
    }
}

fn node_matrix(n: &gltf::Node<'_>) -> DMat4 {
    Mat4::from_cols_array_2d(&n.transform().matrix()).as_dmat4()
}

/// Imports a scene and returns the file's camera, each prop node's world corners (the bounds
/// of its mesh under its matrix), and the raw JSON (for the extras).
fn import(path: &Path) -> (FileCamera, Vec<[DVec3; 8]>, serde_json::Value) {
    let (doc, _buffers, _images) = gltf::import(path).expect("the scene imports");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let extras = &json["cameras"][0]["extras"];
    let (w, h) = (
        extras["image_width_px"].as_f64().unwrap(),
        extras["image_height_px"].as_f64().unwrap(),
    );
    let pp = &extras["principal_point_px"];
    let principal_point = DVec2::new(pp[0].as_f64().unwrap(), pp[1].as_f64().unwrap());
    let cam_node = doc.nodes().find(|n| n.camera().is_some()).unwrap();
    let gltf_cam = cam_node.camera().unwrap();
    let gltf::camera::Projection::Perspective(persp) = gltf_cam.projection() else {
        panic!("not a perspective camera")
    };
    let aspect = f64::from(persp.aspect_ratio().unwrap());
    assert!((aspect - w / h).abs() < 1e-6, "aspect {aspect} vs {w}/{h}");
    let focal_px = 0.5 * h / (0.5 * f64::from(persp.yfov())).tan();
    let camera = FileCamera {
        world_to_camera: node_matrix(&cam_node).inverse(),
        focal_px,
        principal_point,
    };
    let mut props = Vec::new();
    for n in doc
        .nodes()
        .filter(|n| n.name().is_some_and(|s| s.starts_with("prop ")))
    {
        let mesh = n.mesh().unwrap();
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in mesh.primitives() {
            let b = p.bounding_box();
            lo = lo.min(DVec3::from(b.min.map(f64::from)));
            hi = hi.max(DVec3::from(b.max.map(f64::from)));
        }
        let m = node_matrix(&n);
        props.push(box_corners(lo, hi).map(|c| m.transform_point3(c)));
    }
    (camera, props, json)
}

fn max_difference(
    cam: &Camera,
    file: &FileCamera,
    lib: &[[DVec3; 8]],
    from_file: &[[DVec3; 8]],
) -> f64 {
    assert_eq!(lib.len(), from_file.len());
    let mut worst: f64 = 0.0;
    for (a, b) in lib.iter().zip(from_file) {
        for (pa, pb) in a.iter().zip(b) {
            let want = cam.project(*pa).unwrap();
            let got = file.project(*pb);
            worst = worst.max((want - got).length());
        }
    }
    worst
}

#[test]
fn round_trip_reproduces_the_projection_of_the_props_corners() {
    let base = scratch("scene-export");
    // The photo in a sibling folder of the scene's: referenced as `../photos/vtest.jpg`.
    let photo = base.join("photos/vtest.jpg");
    std::fs::create_dir_all(photo.parent().unwrap()).unwrap();
    std::fs::copy(root().join("assets/demo/vtest.jpg"), &photo).unwrap();
    let dir = base.join("scenes");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, prop_file) in [
        ("crate", root().join("assets/props/crate.glb")),
        ("chair", root().join("assets/props/chair.glb")),
    ] {
        let prop = Prop::load(&prop_file).unwrap();
        let bounds = prop.bounds().unwrap();
        // Pitch, roll and an off-centre principal point: everything glTF cannot say directly.
        let cam = Camera::with_principal_point(
            1280.0,
            720.0,
            900.0,
            DVec2::new(610.0, 395.0),
            14f64.to_radians(),
            -6f64.to_radians(),
            1.55,
        )
        .unwrap();
        let placements = [
            (-1.2f32, -6.0f32, 0.4f32),
            (1.5, -9.0, -1.1),
            (0.2, -4.0, 2.5),
        ];
        let models: Vec<Mat4> = placements
            .iter()
            .map(|&(x, z, yaw)| {
                prop.model_matrix(PropScale::Height(1.1), yaw, Vec2::new(x, z))
                    .unwrap()
            })
            .collect();
        let path = dir.join(format!("{name}.gltf"));
        write_scene(
            &path,
            &SceneInputs {
                camera: &cam,
                lighting: &Lighting::default(),
                prop: &prop,
                models: &models,
                photo: &photo,
                prop_file: &prop_file,
                look_blur_sigma_px: 0.0,
            },
        )
        .unwrap();
        let (file_cam, file_corners, json) = import(&path);
        let lib_corners: Vec<[DVec3; 8]> = models
            .iter()
            .map(|m| transformed_corners(m, bounds.min, bounds.max))
            .collect();
        let worst = max_difference(&cam, &file_cam, &lib_corners, &file_corners);
        println!("{name}: max corner difference {worst:.2e} px");
        assert!(worst < TOLERANCE_PX, "{name}: {worst} px");

        // The photo and the prop are referenced relative to the .gltf, and resolve.
        let bg = json["cameras"][0]["extras"]["background"].as_str().unwrap();
        assert_eq!(bg, "../photos/vtest.jpg");
        assert!(dir.join(bg).canonicalize().unwrap() == photo.canonicalize().unwrap());
        let p = json["nodes"][3]["extras"]["prop"].as_str().unwrap();
        assert!(dir.join(p).canonicalize().unwrap() == prop_file.canonicalize().unwrap());
        // The ground is a shadow catcher at y = 0; the sun a directional light.
        let ground = json["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["name"] == "ground")
            .unwrap();
        assert_eq!(ground["extras"]["shadow_catcher"], true);
        assert_eq!(
            json["extensions"]["KHR_lights_punctual"]["lights"][0]["type"],
            "directional"
        );
        assert!(json["extensionsUsed"]
            .as_array()
            .unwrap()
            .contains(&"KHR_lights_punctual".into()));
        // The props' material is the one the renderer shades (both props: glTF roughness 0.8).
        let mat = &prop.primitives[0].material;
        let exported = json["materials"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["name"] == "prop material 1")
            .unwrap();
        let pbr = &exported["pbrMetallicRoughness"];
        assert!((pbr["roughnessFactor"].as_f64().unwrap() - f64::from(mat.roughness)).abs() < 1e-6);
        assert!((pbr["metallicFactor"].as_f64().unwrap() - f64::from(mat.metallic)).abs() < 1e-6);
        assert!(
            mat.roughness < 1.0,
            "{name}: the test needs a prop that is not fully rough"
        );
    }
}

fn demo_run(extra: &[&str], scene: &Path) -> std::process::Output {
    let out_dir = scene.parent().map(PathBuf::from).unwrap_or_default();
    bin()
        .arg(root().join("assets/demo/vtest.jpg"))
        .arg("--objects")
        .arg(root().join("assets/demo/vtest.objects.json"))
        .arg("--prop")
        .arg(root().join("assets/props/crate.glb"))
        .args(["--height", "0.8", "-o"])
        .arg(out_dir.join("out.png"))
        .arg("--export-scene")
        .arg(scene)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn main_command_exports_the_scene_and_bad_destinations_fail_in_one_line() {
    let dir = scratch("scene-export-cli");
    let scene = dir.join("scene.gltf");
    let st = demo_run(
        &["--json", dir.join("camera.json").to_str().unwrap()],
        &scene,
    );
    assert_ok(&st);
    let (_file_cam, props, json) = import(&scene);
    assert!(!props.is_empty());
    // The exported camera is the estimate's.
    let est: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("camera.json")).unwrap()).unwrap();
    let h = json["cameras"][0]["extras"]["height_m"].as_f64().unwrap();
    assert!((h - est["camera"]["height_m"].as_f64().unwrap()).abs() < 1e-9);
    // The light and the camera a reference render needs: the sky (as the JSON's), the sunlit
    // ground's radiance, the gains on the props (exposure times white balance) and the look's
    // blur of the layers.
    let sun = json["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == "sun")
        .unwrap();
    let l = &est["lighting"];
    for c in 0..3 {
        let sky = sun["extras"]["ambient"][c].as_f64().unwrap();
        assert!((sky - l["sky"][c].as_f64().unwrap()).abs() < 1e-6);
        let gain = sun["extras"]["exposure"][c].as_f64().unwrap();
        let want = l["exposure"].as_f64().unwrap() * l["white_balance"][c].as_f64().unwrap();
        assert!((gain - want).abs() < 1e-5, "{gain} vs {want}");
        assert!(sun["extras"]["ground_radiance"][c].as_f64().unwrap() > 0.0);
    }
    let blur = json["cameras"][0]["extras"]["look_blur_sigma_px"]
        .as_f64()
        .unwrap();
    assert!(blur >= 0.0, "{blur}");

    // A missing folder, a .glb name: refused before any work, one line, exit 2, no file.
    for bad in [dir.join("no/such/scene.gltf"), dir.join("scene.glb")] {
        let st = demo_run(&["--force"], &bad);
        assert_eq!(st.status.code(), Some(2), "{bad:?}");
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("scene"), "{err}");
        assert!(!bad.exists());
    }
    // Existing file without --force: refused, left alone.
    let before = std::fs::read(&scene).unwrap();
    let st = demo_run(&[], &scene);
    assert_eq!(st.status.code(), Some(2));
    assert_eq!(std::fs::read(&scene).unwrap(), before);
    // A destination that cannot be replaced (a folder named *.gltf): one line, no temporary left.
    let blocked = dir.join("blocked.gltf");
    std::fs::create_dir_all(&blocked).unwrap();
    let st = demo_run(&["--force", "--quiet"], &blocked);
    assert_ne!(st.status.code(), Some(0));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(blocked.is_dir());
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn manifest_rows_export_their_scene_relative_to_the_manifest() {
    let dir = scratch("scene-export-batch");
    let input = dir.join("in");
    std::fs::create_dir_all(input.join("scenes")).unwrap();
    std::fs::copy(root().join("assets/demo/vtest.jpg"), input.join("a.jpg")).unwrap();
    std::fs::copy(
        root().join("assets/demo/vtest.objects.json"),
        input.join("a.objects.json"),
    )
    .unwrap();
    let manifest = input.join("rows.jsonl");
    std::fs::write(
        &manifest,
        r#"{"photo": "a.jpg", "objects": "a.objects.json", "export_scene": "scenes/a.gltf"}"#
            .to_owned()
            + "\n",
    )
    .unwrap();
    let st = bin()
        .arg("batch")
        .arg(&manifest)
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args(["--height", "1.0", "--jobs", "1", "-o"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_ok(&st);
    let scene = input.join("scenes/a.gltf");
    let (_cam, props, json) = import(&scene);
    assert!(!props.is_empty());
    assert_eq!(json["cameras"][0]["extras"]["background"], "../a.jpg");
}
