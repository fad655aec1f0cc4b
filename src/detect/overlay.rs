//! Drawing detections onto an image (for `svm-insert detect --overlay FILE`).
//!
//! # Conventions
//! Pixels as in [`super`]. Usable objects are drawn green, unusable ones red (people) or orange
//! (cars); the amodal person box is drawn thin in cyan; keypoints with score ≥ `min_keypoint_score`
//! as small yellow squares joined by the COCO skeleton.

use super::Detection;

/// COCO skeleton (pairs of keypoint indices), as drawn by the COCO API.
pub const SKELETON: [(usize, usize); 16] = [
    (15, 13),
    (13, 11),
    (16, 14),
    (14, 12),
    (11, 12),
    (5, 11),
    (6, 12),
    (5, 6),
    (5, 7),
    (6, 8),
    (7, 9),
    (8, 10),
    (0, 1),
    (0, 2),
    (1, 3),
    (2, 4),
];

const GREEN: [u8; 3] = [40, 220, 60];
const RED: [u8; 3] = [230, 40, 40];
const ORANGE: [u8; 3] = [250, 150, 20];
const CYAN: [u8; 3] = [40, 220, 230];
const YELLOW: [u8; 3] = [250, 240, 40];

/// Returns a copy of `img` with the detections drawn on it.
pub fn draw(img: &image::RgbImage, dets: &[Detection], min_keypoint_score: f64) -> image::RgbImage {
    let mut out = img.clone();
    let thick = ((img.width().max(img.height()) as f64 / 500.0).ceil() as i64).max(1);
    for d in dets {
        let colour = match (d.usable, d.class) {
            (true, _) => GREEN,
            (false, super::ObjectClass::Person) => RED,
            (false, super::ObjectClass::Car) => ORANGE,
        };
        rect(&mut out, &d.bbox_px, colour, thick);
        if let Some(a) = &d.amodal_bbox_px {
            rect(&mut out, a, CYAN, 1);
        }
        if let Some(k) = &d.keypoints {
            for &(a, b) in &SKELETON {
                if k[a][2] >= min_keypoint_score && k[b][2] >= min_keypoint_score {
                    line(&mut out, [k[a][0], k[a][1]], [k[b][0], k[b][1]], YELLOW);
                }
            }
            for p in k.iter().filter(|p| p[2] >= min_keypoint_score) {
                rect(
                    &mut out,
                    &[p[0] - 1.5, p[1] - 1.5, p[0] + 1.5, p[1] + 1.5],
                    YELLOW,
                    2,
                );
            }
        }
    }
    out
}

fn put(img: &mut image::RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, image::Rgb(c));
    }
}

fn rect(img: &mut image::RgbImage, b: &[f64; 4], c: [u8; 3], thick: i64) {
    let (x1, y1, x2, y2) = (
        b[0].round() as i64,
        b[1].round() as i64,
        b[2].round() as i64,
        b[3].round() as i64,
    );
    for t in 0..thick {
        for x in x1..=x2 {
            put(img, x, y1 + t, c);
            put(img, x, y2 - t, c);
        }
        for y in y1..=y2 {
            put(img, x1 + t, y, c);
            put(img, x2 - t, y, c);
        }
    }
}

fn line(img: &mut image::RgbImage, a: [f64; 2], b: [f64; 2], c: [u8; 3]) {
    let n = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as i64;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        put(
            img,
            (a[0] + t * (b[0] - a[0])).round() as i64,
            (a[1] + t * (b[1] - a[1])).round() as i64,
            c,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::ObjectClass;

    #[test]
    fn draws_box_and_keypoints_in_their_colours() {
        let img = image::RgbImage::new(100, 80);
        let mut k = vec![[0.0, 0.0, 0.0]; 17];
        k[0] = [50.0, 30.0, 0.9];
        let d = Detection {
            class: ObjectClass::Person,
            bbox_px: [10.0, 10.0, 60.0, 70.0],
            score: 0.9,
            keypoints: Some(k),
            usable: false,
            reason: "feet not visible".into(),
            feet_visible: false,
            amodal_bbox_px: None,
            upright_ratio: None,
            box_only: false,
            box_noise_px: None,
        };
        let out = draw(&img, &[d], 0.3);
        assert_eq!(out.get_pixel(10, 40).0, RED);
        assert_eq!(out.get_pixel(35, 10).0, RED);
        assert_eq!(out.get_pixel(50, 30).0, YELLOW);
        assert_eq!(out.get_pixel(35, 40).0, [0, 0, 0]);
        assert_eq!(out.get_pixel(90, 75).0, [0, 0, 0]);
    }
}
