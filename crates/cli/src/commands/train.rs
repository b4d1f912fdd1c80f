//! `physskin train`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::Progress;
use physskin_train::{Start, TrainConfig};

use crate::args::{BackendArg, RunParentArg};
use crate::progress::Printer;

/// Flags of `physskin train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training config (see configs/skeleton.toml).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    out: RunParentArg,
    #[command(flatten)]
    backend: BackendArg,
    /// Continue the run from its newest checkpoint (after a crash or a time limit).
    #[arg(long, conflicts_with = "restart")]
    resume: bool,
    /// Discard the run's checkpoints and metrics and start again at step 0.
    #[arg(long)]
    restart: bool,
}

/// Trains (or resumes) the run the config describes.
pub fn run(args: TrainArgs) -> Result<()> {
    let mut cfg = TrainConfig::from_file(&args.config)?;
    if let Some(out) = args.out.out {
        cfg.run.out_dir = out;
    }
    let device = args.backend.device()?;
    let start = match (args.resume, args.restart) {
        (true, _) => Start::Resume,
        (_, true) => Start::Restart,
        _ => Start::New,
    };
    if args.resume {
        match physskin_train::latest_checkpoint(&cfg.run_dir()) {
            Ok((step, dir)) => println!("resuming from step {step} ({})", dir.display()),
            Err(_) => {
                println!("no checkpoint yet in {}; starting at step 0", cfg.run_dir().display())
            }
        }
    }
    let summary =
        physskin_train::train(&cfg, &device, start, &mut Printer.train(cfg.train.log_every))?;
    Printer.trained(&summary);
    Ok(())
}
