//! svm-insert: single-view metrology in the wild.
//!
//! Pipeline: [`camera`] (model and conversions) → detect → calibrate/[`estimate`] → [`scene`]
//! (placement) → [`render`] → [`composite`]; [`cli`] is the command line over it. The conventions
//! (pixels x right, y down; metres; pitch positive looking down; roll positive when the horizon's
//! right end is higher) are stated once, in [`camera`].
pub mod batch;
pub mod calibrate;
pub mod camera;
pub mod cli;
pub mod color;
pub mod composite;
pub mod detect;
pub mod estimate;
pub mod insert;
pub mod io;
pub mod objects;
pub mod overlay;
pub mod prop;
pub mod render;
pub mod report;
pub mod scene;
pub mod study;
