//! COCO person keypoints: how many a skeleton has and the indices the usability checks read.
//!
//! Shared by the pose network (`movenet`, which produces skeletons) and the usability checks
//! (`usability`, which read them), so that neither depends on the other for them; this module
//! depends on no other.
//!
//! # Conventions
//! A skeleton is [`NUM_KEYPOINTS`] `[x, y, score]` triples in COCO order (see [`super`]'s
//! conventions): nose, left eye, right eye, left ear, right ear, left shoulder, right shoulder,
//! left elbow, right elbow, left wrist, right wrist, left hip, right hip, left knee, right knee,
//! left ankle, right ankle. "Left" and "right" are the person's own sides.

/// COCO keypoints per person.
pub const NUM_KEYPOINTS: usize = 17;
/// Nose.
pub const NOSE: usize = 0;
/// Right ear (last head keypoint: 0..=4 are nose, eyes, ears).
pub const RIGHT_EAR: usize = 4;
/// Left shoulder.
pub const L_SHOULDER: usize = 5;
/// Right shoulder.
pub const R_SHOULDER: usize = 6;
/// Left hip.
pub const L_HIP: usize = 11;
/// Right hip.
pub const R_HIP: usize = 12;
/// Left knee.
pub const L_KNEE: usize = 13;
/// Right knee.
pub const R_KNEE: usize = 14;
/// Left ankle.
pub const L_ANKLE: usize = 15;
/// Right ankle.
pub const R_ANKLE: usize = 16;
