//! The paper's evaluation metrics: the box-top reprojection error [`l_vt`] and the camera- and
//! object-height errors [`e_hcam`], [`e_hobj`].
//!
//! # Conventions
//! Rows in pixels (y down), heights in metres; slices are paired index by index and the shorter
//! one decides the count; an empty input gives NaN.

/// The paper's L_vt: mean over objects of `|v_t,det − v_t| / box height`.
pub fn l_vt(detected_tops: &[f64], reprojected_tops: &[f64], box_heights: &[f64]) -> f64 {
    let n = detected_tops
        .len()
        .min(reprojected_tops.len())
        .min(box_heights.len());
    if n == 0 {
        return f64::NAN;
    }
    (0..n)
        .map(|i| (detected_tops[i] - reprojected_tops[i]).abs() / box_heights[i])
        .sum::<f64>()
        / n as f64
}

/// The paper's E_hcam: absolute camera-height error (metres).
pub fn e_hcam(estimated: f64, truth: f64) -> f64 {
    (estimated - truth).abs()
}

/// The paper's E_hobj: mean absolute object-height error (metres).
pub fn e_hobj(estimated: &[f64], truth: &[f64]) -> f64 {
    let n = estimated.len().min(truth.len());
    if n == 0 {
        return f64::NAN;
    }
    (0..n).map(|i| (estimated[i] - truth[i]).abs()).sum::<f64>() / n as f64
}
