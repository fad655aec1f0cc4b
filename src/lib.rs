//! svm-insert: single-view metrology in the wild.
pub mod camera;
