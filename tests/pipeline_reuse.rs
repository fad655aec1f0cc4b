//! The main pipeline reuses the calibration's line segments for the upright outlines
//! (`crate::verticals`) instead of a second LSD pass: the same segments, so the same verticals.

mod common;

use common::root;
use svm_insert::calibrate::{self, UserCamera};

#[test]
fn the_calibrations_segments_are_those_of_a_second_lsd_pass() {
    let photo = image::open(root().join("assets/demo/vtest.jpg")).unwrap();
    let cal = calibrate::calibrate(&photo, None, &UserCamera::default()).unwrap();
    let again = calibrate::detect_segments(&photo);
    assert!(again.len() > 100, "{} segments", again.len());
    assert_eq!(cal.line_segments, again);
    let cam = cal.camera(1.6).unwrap();
    let rgb = photo.to_rgb8();
    assert_eq!(
        svm_insert::verticals::verticals_of_segments(&cam, &cal.line_segments, &[]),
        svm_insert::verticals::find_verticals(&cam, &rgb, &[])
    );
}
