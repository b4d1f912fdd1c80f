//! `physskin ablate`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::ablate::{AblateOptions, ablate};

use crate::args::{BackendArg, RunParentArg};
use crate::progress::Printer;

/// Flags of `physskin ablate`.
#[derive(Debug, Args)]
pub struct AblateArgs {
    /// Training config of the full model (see configs/ablate_tiny.toml).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    out: RunParentArg,
    /// Variants to run (default: all): full, no_normalization, no_oni, no_config,
    /// no_orth, no_smooth.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Shapes to evaluate on: a folder or manifest (default: the config's data
    /// manifest, split test).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Split of a manifest given by --data.
    #[arg(long)]
    split: Option<String>,
    /// Evaluation points per shape.
    #[arg(long, default_value_t = 20000)]
    points: usize,
    #[command(flatten)]
    backend: BackendArg,
}

/// Trains, exports and evaluates every variant asked for.
pub fn run(args: AblateArgs) -> Result<()> {
    let device = args.backend.device()?;
    let opts = AblateOptions {
        config: args.config,
        out: args.out.out,
        only: args.only,
        data: args.data,
        split: args.split,
        points: args.points,
    };
    ablate(&opts, &device, &Printer)
}
