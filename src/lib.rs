//! svm-insert: single-view metrology in the wild.
//!
//! Pipeline: [`camera`] (model and conversions) → detect → calibrate/estimate → scene (placement)
//! → render → composite. See each module's "Conventions" section; the conventions are stated once,
//! in [`camera`].
pub mod calibrate;
pub mod camera;
pub mod prop;
