//! `physskin demo`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::args::BackendArg;
use crate::progress::Printer;

/// Flags of `physskin demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Working directory for the demo's data, run and frames.
    #[arg(long, default_value = "runs/demo")]
    out: PathBuf,
    #[command(flatten)]
    backend: BackendArg,
    /// Skip data, pre-training and training: simulate with this exported model (the
    /// shipped one is runs/pretrained/model.psk).
    #[arg(long)]
    pretrained: Option<PathBuf>,
}

/// Runs the whole chain.
pub fn run(args: DemoArgs) -> Result<()> {
    let device = args.backend.device()?;
    physskin_lab::demo::run(&args.out, &device, args.pretrained.as_deref(), &Printer)
}
