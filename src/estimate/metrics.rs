//! The paper's evaluation metrics: the box-top reprojection error [`l_vt`] and the camera- and
//! object-height errors [`e_hcam`], [`e_hobj`]; and the standard horizon metric of "Horizon Lines
//! in the Wild" (Workman et al. 2016), [`horizon_error`] and [`horizon_auc`].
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

/// Largest horizon error of the AUC metric, in image heights (the standard 0.25).
pub const HORIZON_AUC_MAX_ERROR: f64 = 0.25;

/// The horizon error of one image: the larger of the vertical distances between the two
/// horizons at x = 0 and at x = width, over the image height. Horizons as `(y at x = 0,
/// y at x = width)` in pixels.
pub fn horizon_error(estimated: (f64, f64), truth: (f64, f64), image_height: f64) -> f64 {
    (estimated.0 - truth.0)
        .abs()
        .max((estimated.1 - truth.1).abs())
        / image_height
}

/// The area under the cumulative distribution of horizon errors over
/// `[0, HORIZON_AUC_MAX_ERROR]`, normalised to 1 for a perfect method (NaN for no images).
pub fn horizon_auc(errors: &[f64]) -> f64 {
    if errors.is_empty() {
        return f64::NAN;
    }
    errors
        .iter()
        .map(|e| (HORIZON_AUC_MAX_ERROR - e.min(HORIZON_AUC_MAX_ERROR)) / HORIZON_AUC_MAX_ERROR)
        .sum::<f64>()
        / errors.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizon_metric() {
        assert_eq!(horizon_error((100.0, 110.0), (104.0, 100.0), 200.0), 0.05);
        // Perfect, a fifth of the range, and beyond the range.
        let auc = horizon_auc(&[0.0, 0.05, 0.5]);
        assert!((auc - (1.0 + 0.8 + 0.0) / 3.0).abs() < 1e-12, "{auc}");
        assert!(horizon_auc(&[]).is_nan());
    }
}
