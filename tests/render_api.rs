//! API behaviour of the renderer on a real adapter (lavapipe in CI): empty scenes, large photos,
//! the full-frame fallback, error cases and layer export.

mod render_support;

use glam::{Mat4, Vec3};
use render_support::{box_prop, chair, photo, renderer};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::{composite, write_layers};
use svm_insert::prop::{Primitive, Prop};
use svm_insert::render::{Instance, Lighting, RenderError};

fn camera(w: u32, h: u32) -> Camera {
    let f = focal_from_vfov(55f64.to_radians(), f64::from(h)).unwrap();
    Camera::new(f64::from(w), f64::from(h), f, 8f64.to_radians(), 0.0, 1.6).unwrap()
}

#[test]
fn no_instances_gives_an_empty_frame_and_an_unchanged_photo() {
    let cam = camera(320, 240);
    let frame = renderer().render(&cam, &[], &Lighting::default()).unwrap();
    assert!(frame.rect.is_empty());
    let img = photo(&cam);
    assert_eq!(composite(&img, &frame).unwrap(), img);
}

#[test]
fn large_photo_4000x3000_renders_a_cropped_rect() {
    let cam = camera(4000, 3000);
    let r = renderer();
    let gpu = r.upload(&chair()).unwrap();
    let model = Mat4::from_translation(Vec3::new(0.3, 0.0, -4.0));
    let frame = r
        .render(
            &cam,
            &[Instance { prop: &gpu, model }],
            &Lighting::default(),
        )
        .unwrap();
    assert_eq!((frame.width, frame.height), (4000, 3000));
    assert!(frame.rect.width > 100 && frame.rect.width < 4000);
    assert_eq!(frame.prop.len(), frame.rect.area());
    let opaque = frame.prop.iter().filter(|p| p[3] > 0.99).count();
    assert!(opaque > 10_000, "{opaque}");
    // The foot of the front-right leg is where the camera model says.
    let foot = cam
        .project(glam::DVec3::new(0.3 + 0.2, 0.0, -4.0 + 0.22))
        .unwrap();
    assert!(frame.prop_at(foot.x as u32, foot.y as u32 - 2)[3] > 0.5);
    assert!(frame.prop_at(foot.x as u32, foot.y as u32 + 3)[3] < 0.5);
    // The (half-resolution) ground matte: the seat's shadow behind-right of the chair (default
    // sun from the upper left, behind the camera), nothing to its left, nothing far away.
    let shadow_at = |x: f64, z: f64| {
        let q = cam.project(glam::DVec3::new(x, 0.0, z)).unwrap();
        frame.shadow_at(q.x as u32, q.y as u32)
    };
    assert!(shadow_at(0.3 + 0.32, -4.0 - 0.32) > 0.4);
    // 0.38 m to its left only the faint sky occlusion of the seat and legs reaches (a path
    // tracer has it too).
    assert!(shadow_at(0.3 - 0.6, -4.0) < 0.05);
    assert_eq!(shadow_at(3.0, -4.0), 0.0);
}

#[test]
fn prop_reaching_behind_the_camera_is_clipped_at_the_near_plane() {
    let cam = camera(320, 240);
    let r = renderer();
    // A long low wall from in front of the camera to behind it.
    let wall = r
        .upload(&box_prop(
            Vec3::new(0.5, 0.0, -6.0),
            Vec3::new(0.7, 0.4, 2.0),
            [0.5, 0.5, 0.5, 1.0],
        ))
        .unwrap();
    let frame = r
        .render(
            &cam,
            &[Instance {
                prop: &wall,
                model: Mat4::IDENTITY,
            }],
            &Lighting::default(),
        )
        .unwrap();
    // The wall is on the right: the rectangle reaches the right and bottom borders only.
    let r = frame.rect;
    assert!(r.x > 0 && r.x + r.width == 320, "{r:?}");
    assert!(r.y + r.height == 240, "{r:?}");
    // Its far and near parts are drawn where the camera model puts them (clipped, not wrapped).
    for p in [
        glam::DVec3::new(0.5, 0.2, -6.0),
        glam::DVec3::new(0.5, 0.35, -2.0),
    ] {
        let q = cam.project(p).unwrap();
        assert!(frame.prop_at(q.x as u32 + 1, q.y as u32)[3] > 0.5, "{p}");
    }
    assert_eq!(frame.prop_at(r.x + 1, r.y + 1)[3], 0.0);
}

#[test]
fn errors_are_reported() {
    let r = renderer();
    assert!(matches!(
        r.upload(&Prop::default()),
        Err(RenderError::InvalidProp(_))
    ));
    let bad = Prop {
        primitives: vec![Primitive {
            positions: vec![[0.0; 3]; 3],
            normals: vec![[0.0, 1.0, 0.0]; 3],
            uvs: vec![[0.0; 2]; 3],
            indices: vec![0, 1, 7],
            base_color: [1.0; 4],
            texture: None,
            material: Default::default(),
        }],
    };
    assert!(matches!(r.upload(&bad), Err(RenderError::InvalidProp(_))));
    let cube = r
        .upload(&box_prop(Vec3::ZERO, Vec3::ONE, [1.0; 4]))
        .unwrap();
    let cam = camera(320, 240);
    let singular = Instance {
        prop: &cube,
        model: Mat4::ZERO,
    };
    assert!(matches!(
        r.render(&cam, &[singular], &Lighting::default()),
        Err(RenderError::InvalidInstance(_))
    ));
    let huge = camera(100_000, 240);
    assert!(matches!(
        r.render(&huge, &[], &Lighting::default()),
        Err(RenderError::TooLarge { .. })
    ));
    let night = Lighting {
        sun_elevation: -0.1,
        ..Default::default()
    };
    assert!(matches!(
        r.render(&cam, &[], &night),
        Err(RenderError::InvalidLighting(_))
    ));
}

#[test]
fn layers_are_written_at_full_size() {
    let cam = camera(320, 240);
    let r = renderer();
    let gpu = r.upload(&chair()).unwrap();
    let model = Mat4::from_translation(Vec3::new(0.0, 0.0, -4.0));
    let frame = r
        .render(
            &cam,
            &[Instance { prop: &gpu, model }],
            &Lighting::default(),
        )
        .unwrap();
    let dir = std::env::temp_dir().join(format!("svm-render-layers-{}", std::process::id()));
    let paths = write_layers(&dir, &frame).unwrap();
    let prop = image::open(&paths.prop).unwrap().to_rgba8();
    let shadow = image::open(&paths.shadow).unwrap().to_luma8();
    assert_eq!(prop.dimensions(), (320, 240));
    assert_eq!(shadow.dimensions(), (320, 240));
    assert!(prop.pixels().any(|p| p.0[3] == 255));
    assert!(shadow.pixels().any(|p| p.0[0] > 50));
    assert_eq!(prop.get_pixel(0, 0).0[3], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn warm_up_renders_without_error() {
    renderer().warm_up().unwrap();
}

/// The renderer keeps its targets between frames and grows them only when a frame needs more
/// (each pass then draws into their top-left corner): a frame after a larger one is the frame a
/// fresh renderer gives, bit for bit; several instances of one prop (drawn instanced) too.
#[test]
fn kept_larger_targets_change_no_pixel() {
    let cam = camera(960, 540);
    let lighting = Lighting::default();
    fn scene(gpu: &svm_insert::render::GpuProp) -> Vec<Instance<'_>> {
        [(-1.2, -5.0), (0.4, -4.2), (1.5, -6.5)]
            .iter()
            .map(|&(x, z)| Instance {
                prop: gpu,
                model: Mat4::from_translation(Vec3::new(x, 0.0, z)),
            })
            .collect()
    }
    let fresh = renderer();
    let gpu = fresh.upload(&chair()).unwrap();
    let expected = fresh.render(&cam, &scene(&gpu), &lighting).unwrap();

    let kept = renderer();
    let gpu = kept.upload(&chair()).unwrap();
    // A near chair first: a taller rectangle than the scene's (targets the scene's frame fits in,
    // or replaced by its own when much larger).
    let near = [Instance {
        prop: &gpu,
        model: Mat4::from_translation(Vec3::new(0.0, 0.0, -1.6)),
    }];
    let big = kept.render(&cam, &near, &lighting).unwrap();
    assert!(
        big.rect.height > expected.rect.height,
        "{:?} {:?}",
        big.rect,
        expected.rect
    );
    let again = kept.render(&cam, &scene(&gpu), &lighting).unwrap();
    assert!(again.prop.iter().filter(|p| p[3] > 0.99).count() > 1_000);
    assert!(again.shadow.iter().filter(|&&s| s > 0.2).count() > 1_000);
    assert!(again == expected, "a frame after a larger one differs");
    // A slightly larger frame (the same chairs a little nearer): targets kept at its size.
    let nearer: Vec<Instance<'_>> = scene(&gpu)
        .into_iter()
        .map(|i| Instance {
            model: Mat4::from_translation(Vec3::new(0.0, 0.0, 0.3)) * i.model,
            ..i
        })
        .collect();
    let slightly = kept.render(&cam, &nearer, &lighting).unwrap();
    assert!(
        slightly.rect.width >= expected.rect.width && slightly.rect.height > expected.rect.height,
        "{:?} {:?}",
        slightly.rect,
        expected.rect
    );
    let after = kept.render(&cam, &scene(&gpu), &lighting).unwrap();
    assert!(
        after == expected,
        "a frame after a slightly larger one differs"
    );
}
