//! `physskin train`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::Progress;
use physskin_train::{Start, TrainConfig, agree};

use crate::args::{BackendArg, RunParentArg};
use crate::progress::Printer;
use crate::ranks::Ranks;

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
    /// Train data parallel over the MPI job this process is a rank of (`mpirun -np N
    /// physskin train …`); also on when an MPI launcher started the process. Needs a build
    /// with `--features mpi`.
    #[arg(long)]
    distributed: bool,
}

/// Trains (or resumes) the run the config describes, alone or as one rank of an MPI job.
pub fn run(args: TrainArgs) -> Result<()> {
    let ranks = Ranks::open(args.distributed)?;
    let result = train(args, &ranks);
    ranks.finish(result)
}

fn train(args: TrainArgs, ranks: &Ranks) -> Result<()> {
    let group = ranks.collective();
    let mut cfg = agree(group, "reading the config", TrainConfig::from_file(&args.config))?;
    if let Some(out) = args.out.out {
        cfg.run.out_dir = out;
    }
    let device = args.backend.device_for_rank(ranks.local_rank())?;
    let start = match (args.resume, args.restart) {
        (true, _) => Start::Resume,
        (_, true) => Start::Restart,
        _ => Start::New,
    };
    if args.resume && group.is_root() {
        match physskin_train::latest_checkpoint(&cfg.run_dir()) {
            Ok((step, dir)) => println!("resuming from step {step} ({})", dir.display()),
            Err(_) => {
                println!("no checkpoint yet in {}; starting at step 0", cfg.run_dir().display())
            }
        }
    }
    let mut progress = Printer.train(cfg.train.log_every);
    if let Some(summary) = physskin_train::train_on(&cfg, &device, start, &mut progress, group)? {
        Printer.trained(&summary);
    }
    Ok(())
}
