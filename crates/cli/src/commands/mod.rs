//! One module per subcommand: its flags (`#[derive(Args)]`) and a `run` that calls the
//! libraries and prints.

pub mod ablate;
pub mod accuracy;
pub mod bench;
pub mod data;
pub mod demo;
pub mod eval;
pub mod export;
pub mod pretrain;
pub mod refine;
pub mod simulate;
pub mod train;
