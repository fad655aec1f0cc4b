//! Diagnostic overlay in the style of the paper's figures: usable references' boxes in green, the
//! unusable and the outliers in red, boxes with the reprojected top in blue, the horizon dashed in
//! yellow (the ground plane's; the level horizon dotted in cyan where it is apart from it,
//! [`crate::estimate::level_horizon`]), a 1 m ground grid in light grey that fades with distance and stops before its lines
//! merge, the camera printed at the top and a legend of the colours below it.
//!
//! # Conventions
//! Drawn over an sRGB photo in pixel coordinates (x right, y down); the ground grid lies on the
//! plane `y = 0` of the world frame of [`crate::camera`], lines every [`GRID_STEP_M`] metres.

use glam::{DVec2, DVec3};
use image::{Rgb, RgbImage};

use crate::camera::{Camera, HorizonLine};
use crate::estimate::{lines_apart_px, Estimate, LEVEL_SHOWN_PX};
use crate::objects::Object;

/// Ground-grid spacing (metres).
pub const GRID_STEP_M: f64 = 1.0;
/// Grid half-width to each side of the camera (metres).
const GRID_HALF_WIDTH_M: f64 = 20.0;
/// Grid depth (metres ahead of the camera).
const GRID_DEPTH_M: f64 = 40.0;
/// Colours.
const GREEN: Rgb<u8> = Rgb([40, 220, 60]);
const BLUE: Rgb<u8> = Rgb([40, 120, 255]);
const HORIZON: Rgb<u8> = Rgb([255, 220, 40]);
const LEVEL: Rgb<u8> = Rgb([60, 230, 230]);
const GRID: Rgb<u8> = Rgb([230, 230, 230]);
const RED: Rgb<u8> = Rgb([255, 60, 60]);
const TEXT: Rgb<u8> = Rgb([255, 255, 255]);
/// Dash and gap length of the horizon line (pixels).
const DASH_PX: f64 = 14.0;
/// Dot and gap length of the level horizon's line (pixels): dotted, unlike the horizon's dashes.
const DOT_PX: f64 = 3.0;

/// Draw the overlay over a copy of the photo, with the level horizon where one is given and it is
/// [`LEVEL_SHOWN_PX`] or more from the camera's (the ground plane's).
pub fn draw(
    photo: &RgbImage,
    estimate: &Estimate,
    objects: &[Object],
    level: Option<&HorizonLine>,
) -> RgbImage {
    let mut img = photo.clone();
    let cam = &estimate.camera.camera;
    let thick = ((img.width().min(img.height()) as f64) / 400.0)
        .round()
        .max(1.0) as i64;
    draw_grid(&mut img, cam, (thick / 2).max(1));
    let line = cam.horizon_line();
    let level = level.filter(|l| lines_apart_px(l, &line) >= LEVEL_SHOWN_PX);
    if let Some(l) = level {
        draw_broken_line(&mut img, cam.width, l, DOT_PX, 2.0 * DOT_PX, LEVEL, thick);
    }
    draw_broken_line(&mut img, cam.width, &line, DASH_PX, DASH_PX, HORIZON, thick);
    for (o, r) in objects.iter().zip(&estimate.objects) {
        let colour = if !o.usable || (r.used && !r.inlier) {
            RED
        } else {
            GREEN
        };
        draw_box(&mut img, o.bbox, colour, thick);
        if r.used && r.reprojected_top_px.is_finite() {
            let mut rb = o.bbox;
            rb[1] = r.reprojected_top_px;
            let inset = 2.0 * thick as f64;
            rb[0] += inset;
            rb[2] -= inset;
            draw_box(&mut img, rb, BLUE, thick);
        }
    }
    let text = format!(
        "camera height {:.2} m  f {:.0} mm (35mm eq.)  pitch {:+.1} deg  roll {:+.1} deg",
        cam.height_m,
        cam.focal_35mm(),
        cam.pitch.to_degrees(),
        cam.roll.to_degrees()
    );
    let scale = text_scale(&img);
    draw_banner(&mut img, &text, scale);
    draw_legend(&mut img, scale, level.is_some());
    img
}

/// A horizon line across an image `width` wide, in pieces `on` long with `off` between them.
fn draw_broken_line(
    img: &mut RgbImage,
    width: f64,
    line: &HorizonLine,
    on: f64,
    off: f64,
    c: Rgb<u8>,
    thick: i64,
) {
    let (a, b) = (
        DVec2::new(0.0, line.y_at_left),
        DVec2::new(width, line.y_at_right),
    );
    let len = (b - a).length();
    let mut t = 0.0;
    while t < len {
        let p = a + (b - a) * (t / len);
        let q = a + (b - a) * ((t + on).min(len) / len);
        draw_line(img, p, q, c, thick);
        t += on + off;
    }
}

/// [`draw`], with the reason a command refused written on a red band across the bottom (wrapped
/// to the image's width), so that the overlay of a refused run shows why.
pub fn draw_refusal(
    photo: &RgbImage,
    estimate: &Estimate,
    objects: &[Object],
    level: Option<&HorizonLine>,
    reason: &str,
) -> RgbImage {
    let mut img = draw(photo, estimate, objects, level);
    let scale = text_scale(&img);
    let per_line = ((img.width().saturating_sub(6 * scale)) / (GLYPH_PX * scale)).max(1) as usize;
    let lines = wrap(&format!("refused: {reason}"), per_line);
    let line_h = (GLYPH_PX + 4) * scale;
    let band = (lines.len() as u32 * line_h + 4 * scale).min(img.height());
    let top = img.height() - band;
    for y in top..img.height() {
        for x in 0..img.width() {
            let p = img.get_pixel_mut(x, y);
            // Darkened, and tinted red.
            p.0 = [p.0[0] / 3 + 90, p.0[1] / 4, p.0[2] / 4];
        }
    }
    for (i, l) in lines.iter().enumerate() {
        draw_text(
            &mut img,
            l,
            3 * scale,
            top + 2 * scale + i as u32 * line_h,
            scale,
            TEXT,
        );
    }
    img
}

/// Greedy word wrap to at most `width` characters per line (longer words are cut).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        while word.len() > width {
            if !cur.is_empty() {
                lines.push(std::mem::take(&mut cur));
            }
            lines.push(word.drain(..width).collect());
        }
        let word: String = word.into_iter().collect();
        let n = cur.chars().count();
        if n > 0 && n + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(&word);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

/// Below this on-screen spacing between neighbouring grid lines (pixels) a grid piece is not
/// drawn: closer lines merge into a solid band towards the horizon. Two line widths plus a gap
/// of a few pixels keeps every drawn line distinguishable.
const GRID_MIN_SPACING_PX: f64 = 6.0;
/// At and above this spacing (pixels) a grid line is drawn at full strength; between the two it
/// fades linearly, so the grid thins out with distance instead of stopping at an edge.
const GRID_FULL_SPACING_PX: f64 = 40.0;
/// Pieces each grid line is cut into: the part behind the camera is skipped, and each piece gets
/// its own fade.
const GRID_PIECES: usize = 80;

/// Strength (0…1) of the grid at a ground point, from the on-screen spacing of the neighbouring
/// line along `across` (the direction to the next parallel line, one grid step long).
fn grid_strength(cam: &Camera, p: DVec3, across: DVec3) -> f64 {
    let (Ok(a), Ok(b)) = (cam.project(p), cam.project(p + across * GRID_STEP_M)) else {
        return 0.0;
    };
    let spacing = (b - a).length();
    if !spacing.is_finite() || spacing < GRID_MIN_SPACING_PX {
        return 0.0;
    }
    ((spacing - GRID_MIN_SPACING_PX) / (GRID_FULL_SPACING_PX - GRID_MIN_SPACING_PX)).clamp(0.0, 1.0)
}

fn draw_grid(img: &mut RgbImage, cam: &Camera, thick: i64) {
    let steps = (GRID_HALF_WIDTH_M / GRID_STEP_M) as i64;
    let depth_steps = (GRID_DEPTH_M / GRID_STEP_M) as i64;
    // The camera's forward and right directions on the ground.
    let fwd = {
        let f = cam.rotation() * DVec3::NEG_Z;
        DVec3::new(f.x, 0.0, f.z).normalize_or(DVec3::NEG_Z)
    };
    let right = DVec3::new(-fwd.z, 0.0, fwd.x);
    let seg = |img: &mut RgbImage, p: DVec3, q: DVec3, across: DVec3| {
        for k in 0..GRID_PIECES {
            let a = p + (q - p) * (k as f64 / GRID_PIECES as f64);
            let b = p + (q - p) * ((k + 1) as f64 / GRID_PIECES as f64);
            // The fade of the piece's far end: the spacing shrinks with distance.
            let strength = grid_strength(cam, a, across).min(grid_strength(cam, b, across));
            if strength <= 0.0 {
                continue;
            }
            if let (Ok(pa), Ok(pb)) = (cam.project(a), cam.project(b)) {
                draw_line_blend(img, pa, pb, GRID, thick, strength);
            }
        }
    };
    for i in -steps..=steps {
        let x = i as f64 * GRID_STEP_M;
        seg(
            img,
            right * x + fwd * 0.5,
            right * x + fwd * GRID_DEPTH_M,
            right,
        );
    }
    for j in 1..=depth_steps {
        let z = j as f64 * GRID_STEP_M;
        seg(
            img,
            fwd * z - right * GRID_HALF_WIDTH_M,
            fwd * z + right * GRID_HALF_WIDTH_M,
            fwd,
        );
    }
}

/// The legend of the colours, on a dark box below the banner at the left; the level horizon's
/// entry where it is drawn.
fn draw_legend(img: &mut RgbImage, scale: u32, with_level: bool) {
    let mut entries: Vec<(Rgb<u8>, &str)> = vec![
        (GREEN, "person/car: a usable reference"),
        (RED, "not usable, or an outlier"),
        (BLUE, "top reprojected by the camera"),
        (HORIZON, "horizon (dashed)"),
    ];
    if with_level {
        entries.push((LEVEL, "level horizon (dotted)"));
    }
    entries.push((GRID, "1 m ground grid"));
    let line_h = (GLYPH_PX + 3) * scale;
    let swatch = GLYPH_PX * scale;
    let widest = entries
        .iter()
        .map(|(_, t)| t.len() as u32)
        .max()
        .unwrap_or(0);
    let (x0, y0) = (2 * scale, (GLYPH_PX + 8) * scale);
    let w = (swatch + 3 * scale + widest * GLYPH_PX * scale + 4 * scale).min(img.width());
    let h = entries.len() as u32 * line_h + 3 * scale;
    for y in y0..(y0 + h).min(img.height()) {
        for x in x0..(x0 + w).min(img.width()) {
            let p = img.get_pixel_mut(x, y);
            for ch in p.0.iter_mut() {
                *ch /= 3;
            }
        }
    }
    for (i, (c, text)) in entries.iter().enumerate() {
        let y = y0 + 2 * scale + i as u32 * line_h;
        for sy in 0..swatch {
            for sx in 0..swatch {
                let (x, yy) = (x0 + 2 * scale + sx, y + sy);
                if x < img.width() && yy < img.height() {
                    img.put_pixel(x, yy, *c);
                }
            }
        }
        draw_text(img, text, x0 + 5 * scale + swatch, y, scale, TEXT);
    }
}

fn draw_box(img: &mut RgbImage, b: [f64; 4], c: Rgb<u8>, thick: i64) {
    let [x1, y1, x2, y2] = b;
    let p = |x, y| DVec2::new(x, y);
    draw_line(img, p(x1, y1), p(x2, y1), c, thick);
    draw_line(img, p(x2, y1), p(x2, y2), c, thick);
    draw_line(img, p(x2, y2), p(x1, y2), c, thick);
    draw_line(img, p(x1, y2), p(x1, y1), c, thick);
}

/// A line of the given thickness (square pen), clipped to the image.
pub fn draw_line(img: &mut RgbImage, a: DVec2, b: DVec2, c: Rgb<u8>, thick: i64) {
    draw_line_blend(img, a, b, c, thick, 1.0);
}

/// [`draw_line`] mixed over the image with the given strength (0 = invisible, 1 = opaque).
pub fn draw_line_blend(
    img: &mut RgbImage,
    a: DVec2,
    b: DVec2,
    c: Rgb<u8>,
    thick: i64,
    strength: f64,
) {
    let mix = strength.clamp(0.0, 1.0);
    if !(a.is_finite() && b.is_finite()) {
        return;
    }
    let (w, h) = (img.width() as f64, img.height() as f64);
    // Clip the segment to the (slightly enlarged) image rectangle (Liang–Barsky).
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let d = b - a;
    for (p, q) in [
        (-d.x, a.x + 2.0),
        (d.x, w + 2.0 - a.x),
        (-d.y, a.y + 2.0),
        (d.y, h + 2.0 - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return;
    }
    let (a, b) = (a + d * t0, a + d * t1);
    let n = (b - a).abs().max_element().ceil().max(1.0) as usize;
    let r0 = -(thick - 1) / 2;
    for k in 0..=n {
        let p = a + (b - a) * (k as f64 / n as f64);
        for dy in r0..r0 + thick {
            for dx in r0..r0 + thick {
                let (x, y) = (p.x.floor() as i64 + dx, p.y.floor() as i64 + dy);
                if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
                    let p = img.get_pixel_mut(x as u32, y as u32);
                    for (ch, &target) in p.0.iter_mut().zip(&c.0) {
                        let v = f64::from(*ch) + (f64::from(target) - f64::from(*ch)) * mix;
                        *ch = v.round().clamp(0.0, 255.0) as u8;
                    }
                }
            }
        }
    }
}

/// Side of a glyph of the bitmap font (pixels, before scaling).
const GLYPH_PX: u32 = 8;

/// Text scale for an image: one font pixel per 900 image columns, rounded up.
fn text_scale(img: &RgbImage) -> u32 {
    ((img.width() as f64) / 900.0).ceil().max(1.0) as u32
}

/// Text on a dark band across the top of the image (8×8 bitmap font, scaled).
fn draw_banner(img: &mut RgbImage, text: &str, scale: u32) {
    let band = (GLYPH_PX * scale + 6 * scale).min(img.height());
    for y in 0..band {
        for x in 0..img.width() {
            let p = img.get_pixel_mut(x, y);
            for ch in p.0.iter_mut() {
                *ch /= 3;
            }
        }
    }
    draw_text(img, text, 3 * scale, 3 * scale, scale, TEXT);
}

/// Text in the 8×8 bitmap font, scaled, its top-left corner at (x0, y0); clipped to the image.
fn draw_text(img: &mut RgbImage, text: &str, x0: u32, y0: u32, scale: u32, c: Rgb<u8>) {
    use font8x8::UnicodeFonts;
    let mut x0 = x0;
    for ch in text.chars() {
        let glyph = font8x8::BASIC_FONTS.get(ch).unwrap_or([0; 8]);
        for (gy, row) in glyph.iter().enumerate() {
            for gx in 0..GLYPH_PX {
                if row & (1 << gx) != 0 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let (x, y) = (x0 + gx * scale + sx, y0 + gy as u32 * scale + sy);
                            if x < img.width() && y < img.height() {
                                img.put_pixel(x, y, c);
                            }
                        }
                    }
                }
            }
        }
        x0 += GLYPH_PX * scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::{estimate, CameraKnowledge, EstimateOptions, Knowledge, Source};
    use crate::objects::ObjectClass;

    /// Pitch 0.05 rad and focal `f` given by the user.
    fn given_camera(f: f64) -> CameraKnowledge {
        let fixed = |v| Knowledge::Fixed {
            value: v,
            source: Source::User,
        };
        CameraKnowledge {
            pitch: fixed(0.05),
            focal_px: fixed(f),
            ..Default::default()
        }
    }

    #[test]
    fn overlay_draws_boxes_horizon_and_grid() {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
        let cam = Camera::new(640.0, 480.0, f, 0.05, 0.0, 1.6).unwrap();
        let foot = cam.project(DVec3::new(0.5, 0.0, -5.0)).unwrap();
        let head = cam.project(DVec3::new(0.5, 1.7, -5.0)).unwrap();
        let objs = vec![Object::new(
            ObjectClass::Person,
            [foot.x - 20.0, head.y, foot.x + 20.0, foot.y],
        )];
        let known = given_camera(f);
        let e = estimate(640.0, 480.0, &objs, &known, &EstimateOptions::default()).unwrap();
        let photo = RgbImage::from_pixel(640, 480, Rgb([0, 0, 0]));
        let img = draw(&photo, &e, &objs, None);
        let count = |c: Rgb<u8>| img.pixels().filter(|p| **p == c).count();
        assert!(count(GREEN) > 100);
        assert!(count(BLUE) > 100);
        assert!(count(HORIZON) > 200);
        assert!(count(GRID) > 500);
        // The horizon row carries the dashes; nothing is drawn far above it except the banner.
        let v0 = cam.horizon_row().round() as u32;
        assert!((0..640).any(|x| *img.get_pixel(x, v0) == HORIZON));
        // Banner text is white.
        assert!((0..20).any(|y| (0..640).any(|x| *img.get_pixel(x, y) == Rgb([255, 255, 255]))));
    }

    #[test]
    fn the_level_horizon_is_dotted_where_it_is_apart_from_the_ground() {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
        let known = given_camera(f);
        let e = estimate(640.0, 480.0, &[], &known, &EstimateOptions::default()).unwrap();
        let ground = e.camera.camera.horizon_line();
        let photo = RgbImage::from_pixel(640, 480, Rgb([0, 0, 0]));
        let count = |img: &RgbImage, c: Rgb<u8>| img.pixels().filter(|p| **p == c).count();
        // 20 px below the ground's horizon: drawn on its row, and named in the legend.
        let level = HorizonLine {
            y_at_left: ground.y_at_left + 20.0,
            y_at_right: ground.y_at_right + 20.0,
        };
        let img = draw(&photo, &e, &[], Some(&level));
        let row = level.y_at_left.round() as u32;
        let on_row = (0..640)
            .filter(|&x| *img.get_pixel(x, row) == LEVEL)
            .count();
        // Dotted: a third of the row at most (dots of 3 px, gaps of 6 px), and more than a few dots.
        assert!(on_row > 40 && on_row < 640 / 2, "{on_row}");
        assert!(count(&img, HORIZON) > 200);
        // The same line as the ground's (within a pixel): not drawn, no legend entry.
        let same = HorizonLine {
            y_at_left: ground.y_at_left + 0.5,
            y_at_right: ground.y_at_right + 0.5,
        };
        let img_same = draw(&photo, &e, &[], Some(&same));
        assert_eq!(count(&img_same, LEVEL), 0);
        assert_eq!(img_same, draw(&photo, &e, &[], None));
    }

    /// Issue 19.4: the grid thins out with distance and stops before its lines merge into a band
    /// under the horizon; near the camera it is drawn at full strength.
    #[test]
    fn the_grid_fades_and_leaves_the_horizon_clear() {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
        let cam = Camera::new(640.0, 480.0, f, 0.05, 0.0, 1.6).unwrap();
        let photo = RgbImage::from_pixel(640, 480, Rgb([0, 0, 0]));
        let mut img = photo.clone();
        draw_grid(&mut img, &cam, 1);
        let lit = |y: u32| (0..640).filter(|&x| img.get_pixel(x, y).0[0] > 0).count();
        let v0 = cam.horizon_row().round() as u32;
        // Just under the horizon (the far end of the 40 m grid): nothing, not a band.
        for y in v0..v0 + 6 {
            assert_eq!(lit(y), 0, "row {y} (horizon {v0})");
        }
        // The bottom rows (ground a few metres away) carry full-strength lines.
        let full = (400..480)
            .flat_map(|y| (0..640).map(move |x| (x, y)))
            .filter(|&(x, y)| *img.get_pixel(x, y) == GRID)
            .count();
        assert!(full > 200, "{full}");
        // And in between the lines are fainter than the grid colour.
        let faint = (v0..400)
            .flat_map(|y| (0..640).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x, y).0[0];
                p > 0 && p < GRID.0[0]
            })
            .count();
        assert!(faint > 100, "{faint}");
    }

    #[test]
    fn a_refused_overlay_carries_the_reason_in_red() {
        let f = crate::camera::focal_from_vfov(50f64.to_radians(), 480.0).unwrap();
        let known = CameraKnowledge {
            pitch: Knowledge::Fixed {
                value: 0.05,
                source: Source::User,
            },
            focal_px: Knowledge::Fixed {
                value: f,
                source: Source::User,
            },
            ..Default::default()
        };
        let e = estimate(640.0, 480.0, &[], &known, &EstimateOptions::default()).unwrap();
        let photo = RgbImage::from_pixel(640, 480, Rgb([0, 0, 0]));
        let img = draw_refusal(&photo, &e, &[], None, "a reason long enough to be wrapped onto a second line of the band at the bottom of the image");
        let red_rows = (400..480)
            .filter(|&y| {
                let p = img.get_pixel(639, y).0;
                p[0] >= 90 && p[1] < 40
            })
            .count();
        assert!(red_rows > 20, "{red_rows}");
        assert_eq!(wrap("aa bb cc", 5), ["aa bb", "cc"]);
        assert_eq!(wrap("abcdefg", 3), ["abc", "def", "g"]);
    }
}
