//! `physskin export`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

/// Flags of `physskin export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Run directory (`runs/<name>`).
    run: PathBuf,
    /// Output file (e.g. `runs/<name>/model.psk`).
    #[arg(long)]
    out: PathBuf,
    /// Export the best checkpoint by validation (checkpoints/best), not the newest.
    #[arg(long)]
    best: bool,
    /// Have the runtime orthonormalise the learned columns (the same span, an orthonormal
    /// basis of it; a model trained with loss.orthonormalize_columns already does).
    #[arg(long)]
    orthonormalize: bool,
}

/// Writes the run's newest (or best) checkpoint as one model file.
pub fn run(args: ExportArgs) -> Result<()> {
    // Exporting reads and writes parameters only; the CPU backend is always there.
    let device = burn::prelude::Device::flex();
    let header = if args.best {
        physskin_train::export_best(&args.run, &args.out, &device)?
    } else {
        physskin_train::export_run(&args.run, &args.out, &device)?
    };
    let header =
        if args.orthonormalize { physskin_train::set_orthonormalized(&args.out)? } else { header };
    let nested = if header.is_nested() {
        format!(", nested: any k ≤ m, trained at k = {:?} and m", header.nested_handles)
    } else {
        String::new()
    };
    let ortho = if header.weights.orthonormalization_points > 0 {
        ", columns orthonormalised at run time"
    } else {
        ""
    };
    println!(
        "exported {} (step {}, m = {}{nested}{ortho}) to {}",
        args.run.display(),
        header.provenance.step,
        header.model.handles(),
        args.out.display()
    );
    Ok(())
}
