//! End to end, with the segmentation network (issue 17): on the demo photo a chair standing behind
//! the front-right person is hidden by them — the person's pixels (network mask ≥ 0.5) are the
//! photo's, unchanged — while a chair standing in front of them is drawn over them; `--layers`
//! writes the occlusion matte.

use std::path::Path;

mod common;
use common::{assert_ok, bin, root, scratch};
use svm_insert::detect::segment::Segmenter;

/// The front-right person of `assets/demo/vtest.objects.json` (feet at y = 371, 13.4 m away).
const PERSON: [f64; 4] = [669.0, 257.0, 713.0, 371.0];

/// The main command on the demo (its objects file, the chair, 1 m) with `extra` arguments, writing
/// `dir/out.png` and the layers into `dir/layers`.
fn demo(dir: &Path, extra: &[&str]) -> std::process::Output {
    let st = bin()
        .arg(root().join("assets/demo/vtest.jpg"))
        .arg("--objects")
        .arg(root().join("assets/demo/vtest.objects.json"))
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .args(["--height", "1.0", "--force", "-o"])
        .arg(dir.join("out.png"))
        .arg("--layers")
        .arg(dir.join("layers"))
        .args(extra)
        .output()
        .unwrap();
    assert_ok(&st);
    st
}

fn run(dir: &Path, at: &str) -> (image::RgbImage, image::GrayImage) {
    demo(dir, &["--at", at]);
    (
        image::open(dir.join("out.png")).unwrap().to_rgb8(),
        image::open(dir.join("layers/occlusion.png"))
            .unwrap()
            .to_luma8(),
    )
}

#[test]
fn the_demo_person_hides_a_chair_behind_them_but_not_one_in_front() {
    let photo = image::open(root().join("assets/demo/vtest.jpg"))
        .unwrap()
        .to_rgb8();
    let mask = Segmenter::new(1)
        .unwrap()
        .segment(&photo, &[PERSON])
        .unwrap()
        .remove(0);
    let dir = scratch("insert-occlusion");
    let in_mask = |f: &dyn Fn(u32, u32) -> bool| {
        let (mut n, mut hits) = (0usize, 0usize);
        for y in mask.y0..mask.y0 + mask.height {
            for x in mask.x0..mask.x0 + mask.width {
                if mask.at(x, y) >= 0.5 {
                    n += 1;
                    hits += usize::from(f(x, y));
                }
            }
        }
        (n, hits)
    };

    // Behind (feet 40 px higher than the person's: farther away), overlapping their body.
    let (out, matte) = run(&dir, "695,331");
    let (n, same) = in_mask(&|x, y| out.get_pixel(x, y) == photo.get_pixel(x, y));
    assert!(n > 1000, "{n}");
    let share = same as f64 / n as f64;
    assert!(share >= 0.99, "{share} of the person's pixels unchanged");
    // The chair was drawn (beside the person) and the matte covers the person over it.
    let changed = out
        .enumerate_pixels()
        .filter(|(x, y, p)| *p != photo.get_pixel(*x, *y))
        .count();
    assert!(changed > 300, "{changed}");
    let (_, matte_on) = in_mask(&|x, y| matte.get_pixel(x, y).0[0] == 255);
    assert!(matte_on > 200, "{matte_on}");

    // In front (feet 30 px lower: nearer), the chair covers part of the person.
    let (out, matte) = run(&dir, "690,400");
    let (_, changed) = in_mask(&|x, y| out.get_pixel(x, y) != photo.get_pixel(x, y));
    assert!(changed > 200, "{changed}");
    assert!(matte.pixels().all(|p| p.0[0] == 0));
}

#[test]
fn no_chair_is_placed_behind_the_nearer_lamp_post() {
    // The demo's lamp post stands at x ≈ 430 px, its foot at y ≈ 390 px; a chair at (435, 330)
    // would stand behind it, one at (300, 400) is clear.
    let dir = scratch("insert-pole");
    let st = demo(&dir, &["--at", "435,330", "--at", "300,400"]);
    let stdout = String::from_utf8_lossy(&st.stdout);
    let stderr = String::from_utf8_lossy(&st.stderr);
    assert!(stdout.contains("placed 1 prop"), "{stdout}");
    assert!(
        stderr.contains("not placed: an upright outline standing nearer"),
        "{stderr}"
    );
    // Beside the people (the default), no chair lands behind it either: no chair's pixel lies on
    // the post's column between its foot and the lamp (the prop layer; faint ground shadows and
    // sky occlusion may reach it).
    demo(&dir, &[]);
    let layers = dir.join("layers");
    let prop = image::open(layers.join("prop.png")).unwrap().to_rgba8();
    assert!(prop.pixels().filter(|p| p.0[3] > 0).count() > 1000);
    for y in 60..385 {
        for x in 424..436 {
            assert_eq!(prop.get_pixel(x, y).0[3], 0, "({x}, {y})");
        }
    }
}
