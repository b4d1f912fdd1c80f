//! Flags several commands share, defined once.

use std::path::PathBuf;

use clap::Args;
use physskin_lab::Backend;

/// `--backend`: where the network runs.
#[derive(Debug, Clone, Copy, Args)]
pub struct BackendArg {
    /// Compute backend for the network (training and inference).
    #[arg(long, value_enum, default_value = "flex")]
    pub backend: Backend,
}

impl BackendArg {
    /// The device `--backend` names (the one place the binary chooses one).
    pub fn device(self) -> anyhow::Result<burn::prelude::Device> {
        physskin_lab::device(self.backend)
    }

    /// The device for an MPI rank with node-local rank `local_rank` (a GPU of its own
    /// under wgpu; `None`: a single process, [`BackendArg::device`]).
    pub fn device_for_rank(
        self,
        local_rank: Option<usize>,
    ) -> anyhow::Result<burn::prelude::Device> {
        physskin_lab::device_for_rank(self.backend, local_rank)
    }
}

/// `--out` for commands that write runs: the parent folder of the run(s).
#[derive(Debug, Clone, Args)]
pub struct RunParentArg {
    /// Parent directory of the run (overrides run.out_dir; any path).
    #[arg(long)]
    pub out: Option<PathBuf>,
}
