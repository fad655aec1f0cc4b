//! The blur of the camera's look ([`blur_frame`]): the rendered frame (prop and shadow) blurred
//! by a Gaussian over its rectangle grown by 3σ, separably, computed only within the kernel's
//! reach of what is not zero.
//!
//! # Conventions
//! As in [`super`]: image pixels, σ in pixels.

use super::MAX_THREADS;
use crate::render::{Frame, PixelRect};

/// Normalised 1-D Gaussian kernel of σ (radius ⌈3σ⌉).
fn kernel(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter().map(|v| (v / s) as f32).collect()
}

/// The frame blurred by a Gaussian of `sigma` pixels (prop colour, alpha and shadow), over its
/// rectangle grown by 3σ (clipped to the image). `sigma` ≤ 0 returns it unchanged.
pub fn blur_frame(frame: &Frame, sigma: f64) -> Frame {
    if sigma.is_nan() || sigma <= 0.0 || frame.rect.is_empty() {
        return frame.clone();
    }
    let k = kernel(sigma);
    let rad = (k.len() / 2) as u32;
    let r = frame.rect;
    let x0 = r.x.saturating_sub(rad);
    let y0 = r.y.saturating_sub(rad);
    let x1 = (r.x + r.width + rad).min(frame.width);
    let y1 = (r.y + r.height + rad).min(frame.height);
    let nr = PixelRect {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    };
    let (nw, nh) = (nr.width as usize, nr.height as usize);
    // The prop (RGBA) and the shadow are each blurred from the frame's own planes into the grown
    // rectangle (no padded copy of them: 12 MP frames span megapixels, and every buffer is pages
    // the kernel must fault in), only where they are non-zero (the prop covers a small part of
    // the rectangle its shadows span).
    let place = Placement {
        width: r.width as usize,
        height: r.height as usize,
        dx: (r.x - x0) as usize,
        dy: (r.y - y0) as usize,
        out_width: nw,
        out_height: nh,
    };
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get().min(MAX_THREADS));
    let mut prop = vec![[0f32; 4]; nw * nh];
    blur_plane::<4>(
        frame.prop.as_flattened(),
        place,
        &k,
        threads,
        prop.as_flattened_mut(),
    );
    let mut shadow = vec![0f32; nw * nh];
    blur_plane::<1>(&frame.shadow, place, &k, threads, &mut shadow);
    Frame {
        width: frame.width,
        height: frame.height,
        rect: nr,
        prop,
        shadow,
    }
}

/// Runs `[start, end)` of the pixels of `row` (`C` channels each) with a non-zero channel; runs
/// at most `gap` pixels apart are merged.
fn nonzero_runs<const C: usize>(row: &[f32], gap: usize) -> Vec<(usize, usize)> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (x, px) in row.chunks_exact(C).enumerate() {
        if px.iter().any(|v| *v != 0.0) {
            match runs.last_mut() {
                Some(run) if x <= run.1 + gap => run.1 = x + 1,
                _ => runs.push((x, x + 1)),
            }
        }
    }
    runs
}

/// Zero pixels between two runs that a column pass reads as one (fewer, longer multiply-adds).
const COLUMN_RUN_GAP_PX: usize = 16;

/// Where a blurred plane's input lies in its output: a `width × height` input at `(dx, dy)` in a
/// `out_width × out_height` output, zero around it.
#[derive(Debug, Clone, Copy)]
struct Placement {
    width: usize,
    height: usize,
    dx: usize,
    dy: usize,
    out_width: usize,
    out_height: usize,
}

/// A plane of `C`-channel pixels (row-major, flat; placed in the output as `place` says) blurred
/// by the separable kernel `k` (odd length, centred) into `dst` (zeroed, the output's size), rows
/// split over `threads`. Only outputs within the kernel's reach of a non-zero input are computed
/// — the rest is zero, and a sum of zeros is exactly zero — and each output is its taps'
/// products summed in the kernel's order, as pixel by pixel (taps that read the zeros around the
/// input are left out: adding `+0.0` to a sum of non-negative products changes nothing); the
/// work is done as shifted multiply-adds over the flat channels (vectorised).
fn blur_plane<const C: usize>(
    src: &[f32],
    place: Placement,
    k: &[f32],
    threads: usize,
    dst: &mut [f32],
) {
    let rad = k.len() / 2;
    let (nw, nh) = (place.out_width, place.out_height);
    let stride = nw * C;
    let rows_per = nh.div_ceil(threads.max(1)).max(1);
    // Along the rows: the outputs of runs closer than the kernel's width overlap, so such runs
    // are merged and every output is computed once. Output column t reads input column
    // t + q − rad − dx for tap q, which must lie in the input row.
    // Each row of `mid` also gets the runs of pixels it wrote (merged as the column pass reads
    // them): the column pass then reads only those, and never touches — or faults in — the rows
    // and the stretches of `mid` that stayed zero. The runs may hold zeros; adding them changes
    // nothing.
    let mut mid = vec![0f32; nh * stride];
    let runs: Vec<Vec<(usize, usize)>> = std::thread::scope(|scope| {
        let workers: Vec<_> = mid
            .chunks_mut(rows_per * stride)
            .enumerate()
            .map(|(c, rows)| {
                scope.spawn(move || {
                    rows.chunks_mut(stride)
                        .enumerate()
                        .map(|(r, out)| row_pass::<C>(src, place, k, c * rows_per + r, out))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| {
                w.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    });
    debug_assert_eq!(runs.len(), nh);
    // Along the columns, a row at a time: each output row is the kernel-weighted sum of the
    // input rows around it, in the kernel's order, read in memory order; only the written runs
    // of each input row are added (adding zeros changes nothing).
    std::thread::scope(|scope| {
        for (c, rows) in dst.chunks_mut(rows_per * stride).enumerate() {
            let (mid, runs) = (&mid, &runs);
            scope.spawn(move || {
                for (r, out) in rows.chunks_mut(stride).enumerate() {
                    let y = c * rows_per + r;
                    for (q, &kv) in k.iter().enumerate() {
                        let Some(sy) = (y + q).checked_sub(rad).filter(|&sy| sy < nh) else {
                            continue;
                        };
                        let row = &mid[sy * stride..][..stride];
                        for &(s, e) in &runs[sy] {
                            let (o, v) = (&mut out[C * s..C * e], &row[C * s..C * e]);
                            for (o, v) in o.iter_mut().zip(v) {
                                *o += kv * v;
                            }
                        }
                    }
                }
            });
        }
    });
}

/// The row pass of [`blur_plane`] for output row `y` (`out`, zero): the kernel along the input
/// row it holds, where that row is non-zero. Returns the runs of `out` it wrote, those closer
/// than [`COLUMN_RUN_GAP_PX`] merged.
fn row_pass<const C: usize>(
    src: &[f32],
    place: Placement,
    k: &[f32],
    y: usize,
    out: &mut [f32],
) -> Vec<(usize, usize)> {
    let rad = k.len() / 2;
    let nw = place.out_width;
    let in_stride = place.width * C;
    let mut written: Vec<(usize, usize)> = Vec::new();
    let Some(sy) = y.checked_sub(place.dy).filter(|&sy| sy < place.height) else {
        return written;
    };
    let line = &src[sy * in_stride..][..in_stride];
    let shift = rad + place.dx;
    for (s, e) in nonzero_runs::<C>(line, 2 * rad) {
        let (t0, t1) = ((s + place.dx).saturating_sub(rad), (e + shift).min(nw));
        for (q, &kv) in k.iter().enumerate() {
            let a = t0.max(shift.saturating_sub(q));
            let b = t1.min((place.width + shift).saturating_sub(q));
            if a >= b {
                continue;
            }
            let input = &line[C * (a + q - shift)..C * (b + q - shift)];
            for (o, v) in out[C * a..C * b].iter_mut().zip(input) {
                *o += kv * v;
            }
        }
        if t0 < t1 {
            match written.last_mut() {
                Some(run) if t0 <= run.1 + COLUMN_RUN_GAP_PX => run.1 = run.1.max(t1),
                _ => written.push((t0, t1)),
            }
        }
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_spreads_and_keeps_the_total() {
        let rect = PixelRect {
            x: 10,
            y: 10,
            width: 3,
            height: 3,
        };
        let mut prop = vec![[0.0; 4]; 9];
        prop[4] = [0.5, 0.5, 0.5, 1.0];
        let f = Frame {
            width: 40,
            height: 40,
            rect,
            prop,
            shadow: vec![0.0; 9],
        };
        let b = blur_frame(&f, 1.0);
        assert!(b.rect.width > 3 && b.rect.x < 10);
        let total: f32 = b.prop.iter().map(|p| p[3]).sum();
        assert!((total - 1.0).abs() < 1e-4, "{total}");
        assert!(b.prop_at(11, 11)[3] < 0.5 && b.prop_at(12, 11)[3] > 0.0);
        assert_eq!(blur_frame(&f, 0.0), f);
    }

    fn frame_of(
        width: u32,
        height: u32,
        rect: PixelRect,
        prop: Vec<[f32; 4]>,
        shadow: Vec<f32>,
    ) -> Frame {
        Frame {
            width,
            height,
            rect,
            prop,
            shadow,
        }
    }

    fn px_rect(x: u32, y: u32, width: u32, height: u32) -> PixelRect {
        PixelRect {
            x,
            y,
            width,
            height,
        }
    }

    #[test]
    fn blur_matches_a_plain_separable_convolution_bit_for_bit() {
        // Sparse seeded content in a rectangle whose grown rectangle the image clips on the left
        // and top (the rect starts 2 px in, the kernel reaches 5) but not on the right and bottom.
        let (w, h) = (50u32, 40u32);
        let rect = px_rect(2, 1, 23, 17);
        let n = (rect.width * rect.height) as usize;
        let mut seed = 11u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        let (mut prop, mut shadow) = (vec![[0.0f32; 4]; n], vec![0.0f32; n]);
        for i in 0..n {
            if next() < 0.2 {
                prop[i] = [next(), next(), next(), next()];
            }
            if next() < 0.3 {
                shadow[i] = next();
            }
        }
        let f = frame_of(w, h, rect, prop, shadow);
        let sigma = 1.6;
        let b = blur_frame(&f, sigma);
        let k = kernel(sigma);
        let rad = (k.len() / 2) as i64;
        assert_eq!(
            (b.rect.x, b.rect.y, b.rect.width, b.rect.height),
            (0, 0, 2 + 23 + rad as u32, 1 + 17 + rad as u32)
        );
        // The frame's value of channel `c` at image pixel (x, y): prop channels 0–3, shadow 4.
        let at = |x: i64, y: i64, c: usize| -> f32 {
            let (rx, ry) = (x - i64::from(rect.x), y - i64::from(rect.y));
            if rx < 0 || ry < 0 || rx >= i64::from(rect.width) || ry >= i64::from(rect.height) {
                return 0.0;
            }
            let i = (ry * i64::from(rect.width) + rx) as usize;
            if c < 4 {
                f.prop[i][c]
            } else {
                f.shadow[i]
            }
        };
        let (x0, y0) = (i64::from(b.rect.x), i64::from(b.rect.y));
        let (x1, y1) = (x0 + i64::from(b.rect.width), y0 + i64::from(b.rect.height));
        for c in 0..5 {
            // Along the rows, then the columns, each sum in the kernel's order, within the grown
            // rectangle.
            let mid = |x: i64, y: i64| -> f32 {
                let mut acc = 0.0f32;
                for (q, &kv) in k.iter().enumerate() {
                    let sx = x + q as i64 - rad;
                    if sx >= x0 && sx < x1 {
                        acc += kv * at(sx, y, c);
                    }
                }
                acc
            };
            for y in y0..y1 {
                for x in x0..x1 {
                    let mut acc = 0.0f32;
                    for (q, &kv) in k.iter().enumerate() {
                        let sy = y + q as i64 - rad;
                        if sy >= y0 && sy < y1 {
                            acc += kv * mid(x, sy);
                        }
                    }
                    let got = if c < 4 {
                        b.prop_at(x as u32, y as u32)[c]
                    } else {
                        b.shadow_at(x as u32, y as u32)
                    };
                    assert_eq!(got.to_bits(), acc.to_bits(), "channel {c} at ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn far_apart_props_blur_as_each_would_alone() {
        // A 60 × 50 rectangle with a dot of prop near one corner and a dot of shadow near the
        // other: each blurs into the same 7 × 7 pattern (σ 1, radius 3), wherever it lies, and
        // the empty space between them stays exactly zero.
        let (w, h) = (60u32, 50u32);
        let rect = px_rect(0, 0, w, h);
        let mut prop = vec![[0.0; 4]; (w * h) as usize];
        let mut shadow = vec![0.0; (w * h) as usize];
        prop[(5 * w + 6) as usize] = [0.2, 0.4, 0.6, 1.0];
        shadow[(44 * w + 52) as usize] = 0.8;
        let f = frame_of(w, h, rect, prop, shadow);
        let b = blur_frame(&f, 1.0);
        for dy in -3i32..=3 {
            for dx in -3i32..=3 {
                let a = b.prop_at((6 + dx) as u32, (5 + dy) as u32)[3];
                let s = b.shadow_at((52 + dx) as u32, (44 + dy) as u32);
                assert!((s - 0.8 * a).abs() < 1e-6, "({dx}, {dy}): {s} vs {a}");
                assert!(a > 0.0);
            }
        }
        for y in 0..h {
            for x in 0..w {
                let (near_prop, near_shadow) = (
                    x.abs_diff(6) <= 3 && y.abs_diff(5) <= 3,
                    x.abs_diff(52) <= 3 && y.abs_diff(44) <= 3,
                );
                if !near_prop {
                    assert_eq!(b.prop_at(x, y), [0.0; 4], "({x}, {y})");
                }
                if !near_shadow {
                    assert_eq!(b.shadow_at(x, y), 0.0, "({x}, {y})");
                }
            }
        }
    }
}
