//! The tools around the method, as library code: PAPER.md §5's evaluation and ablation, the
//! accuracy study (what accuracy costs in time, against full-space FEM), the benchmarks and
//! their synthetic fixtures, the hard-case corpus, and the demo pipeline.
//!
//! The `physskin` binary only parses flags and prints; everything it runs lives here, so it
//! can be tested without the binary. Errors are `anyhow` reports: every caller (the binary,
//! the tests) shows them to a person and none matches on them, so a per-crate enum would
//! only rename strings. Progress goes through [`Progress`], which the binary implements.

pub mod ablate;
pub mod accuracy;
mod backend;
pub mod bench;
pub mod data;
pub mod demo;
pub mod eval;
mod hardcases;
mod plot_style;
mod progress;
pub mod refine;

pub use backend::{Backend, device, device_for_rank};
pub use hardcases::{Expectation, HardCase, MODEL_PLACEHOLDER, write_hard_cases};
pub use progress::{Progress, Silent};
