//! `physskin pretrain`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::Progress;

use crate::args::{BackendArg, RunParentArg};
use crate::progress::Printer;

/// Flags of `physskin pretrain`.
#[derive(Debug, Args)]
pub struct PretrainArgs {
    /// Pre-training config (see configs/pretrain_tiny.toml).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    out: RunParentArg,
    #[command(flatten)]
    backend: BackendArg,
}

/// Pre-trains the encoder the config describes.
pub fn run(args: PretrainArgs) -> Result<()> {
    let mut cfg = physskin_train::PretrainConfig::from_file(&args.config)?;
    if let Some(out) = args.out.out {
        cfg.run.out_dir = out;
    }
    let device = args.backend.device()?;
    let summary =
        physskin_train::pretrain(&cfg, &device, &mut Printer.pretrain(cfg.pretrain.log_every))?;
    Printer.pretrained(&summary);
    Ok(())
}
