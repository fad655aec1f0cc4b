//! svm-insert: single-view metrology in the wild.
//!
//! The pipeline is photo → [`detect`] → [`calibrate`] → [`estimate`] → [`scene`] → [`render`] →
//! [`composite`], in layers that import only downward (`ARCHITECTURE.md`; checked by
//! `tests/architecture.rs`):
//! - [`cli`]: clap definitions, printing, exit codes (the only place `CliError` and clap exist);
//! - [`app`]: the use cases (estimate a photo, insert, batch, A/B study) on plain option structs;
//! - domain: [`detect`], [`calibrate`], [`estimate`], [`scene`], [`render`], [`composite`],
//!   [`overlay`], [`report`], [`scene_export`], [`study`];
//! - foundations: [`camera`], [`color`], [`objects`], [`io`], [`prop`], [`timing`], [`torch`] (the libtorch plugin's
//!   ABI and loader).
//!
//! The conventions (pixels x right, y down, origin top-left; metres; pitch positive looking down;
//! roll positive when the horizon's right end is higher) are stated once, in [`camera`].

// Layer 4: the command line.
pub mod cli;

// Layer 3: the use cases.
pub mod app;

// Layer 2: the domain.
pub mod calibrate;
pub mod composite;
pub mod detect;
pub mod estimate;
pub mod lighting;
pub mod overlay;
pub mod render;
pub mod report;
pub mod scene;
pub mod scene_export;
pub mod study;
pub mod verticals;

// Layer 1: the foundations.
pub mod camera;
pub mod color;
pub mod io;
pub mod objects;
pub mod prop;
pub mod timing;
pub mod torch;
