//! The ranks `physskin train` trains with: this process alone, or the MPI job that
//! `mpirun` started it in (the `mpi` feature). Also what each rank runs on: its share of
//! the cores, and under wgpu the GPU of its local rank.

use anyhow::Result;
#[cfg(not(feature = "mpi"))]
use anyhow::bail;
use physskin_train::{Collective, SingleProcess, TrainError};

/// The MPI launchers' variables for the job's size, the node-local rank and the node-local
/// size (Open MPI, then MPICH / Intel MPI's Hydra, then PMIx).
const SIZE_VARS: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"];
#[cfg(feature = "mpi")]
const LOCAL_RANK_VARS: [&str; 2] = ["OMPI_COMM_WORLD_LOCAL_RANK", "MPI_LOCALRANKID"];
#[cfg(feature = "mpi")]
const LOCAL_SIZE_VARS: [&str; 2] = ["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"];

fn env_number(vars: &[&str]) -> Option<usize> {
    vars.iter().find_map(|v| std::env::var(v).ok()?.parse().ok())
}

/// How to get a binary that trains under MPI.
#[cfg(not(feature = "mpi"))]
const HOW_TO_BUILD: &str = "install Open MPI (`apt-get install libopenmpi-dev openmpi-bin \
     libclang-dev` on Debian) and rebuild with `cargo build --release -p physskin-cli \
     --features mpi`";

/// The group this process trains in.
pub enum Ranks {
    /// One process.
    Single(SingleProcess),
    /// A rank of an MPI job.
    #[cfg(feature = "mpi")]
    Mpi(physskin_train::MpiRanks),
}

impl Ranks {
    /// Joins the MPI job when `distributed` is asked for or a launcher started this
    /// process (its variables are set); else one process. Without the `mpi` feature both
    /// are refused with how to build it: N processes of one run must never each write it.
    pub fn open(distributed: bool) -> Result<Ranks> {
        let launched = env_number(&SIZE_VARS);
        #[cfg(feature = "mpi")]
        if distributed || launched.is_some() {
            let ranks = physskin_train::MpiRanks::init().map_err(anyhow::Error::msg)?;
            share_the_cores(ranks.size());
            return Ok(Ranks::Mpi(ranks));
        }
        #[cfg(not(feature = "mpi"))]
        if distributed {
            bail!("--distributed: this physskin was built without MPI support; {HOW_TO_BUILD}");
        } else if let Some(n) = launched.filter(|&n| n > 1) {
            bail!(
                "this process is one of {n} ranks started by an MPI launcher, but this physskin \
                 was built without MPI support, so every rank would train the same run on its \
                 own; {HOW_TO_BUILD}"
            );
        }
        let _ = (distributed, launched);
        Ok(Ranks::Single(SingleProcess))
    }

    /// The group as the trainer sees it.
    pub fn collective(&self) -> &dyn Collective {
        match self {
            Ranks::Single(s) => s,
            #[cfg(feature = "mpi")]
            Ranks::Mpi(m) => m,
        }
    }

    /// This rank's index on its node, under a launcher (selects its GPU).
    pub fn local_rank(&self) -> Option<usize> {
        match self {
            Ranks::Single(_) => None,
            #[cfg(feature = "mpi")]
            Ranks::Mpi(_) => env_number(&LOCAL_RANK_VARS),
        }
    }

    /// Ends the command with `result`. One process: as is. Several ranks: an error every
    /// rank reached alike (agreed by the trainer) is printed once, by rank 0, and every rank
    /// exits 1 after shutting MPI down; an error of this rank alone is printed with its rank
    /// and ends the whole job (`MPI_Abort`), so no rank waits for it forever.
    ///
    /// Rank 0 prints the agreed error before any rank may exit: the launcher ends the job at
    /// the first non-zero exit, and a rank 0 that printed only after MPI's shutdown lost its
    /// message when another rank exited first (seen in CI, two ranks on two busy cores).
    pub fn finish(self, result: Result<()>) -> Result<()> {
        let Err(e) = result else {
            return Ok(());
        };
        let collective = self.collective();
        let (rank, size) = (collective.rank(), collective.size());
        if size == 1 {
            return Err(e);
        }
        let agreed = matches!(
            e.downcast_ref::<TrainError>(),
            Some(TrainError::Ranks { .. } | TrainError::Diverged { .. })
        );
        if agreed {
            if rank == 0 {
                eprintln!("error: {e:#}");
            }
            // An all-gather is a barrier: no rank exits before rank 0 has printed.
            collective.all_gather_bytes(&[]);
            // MPI is shut down (finalised) when the group is dropped, before the exit.
            #[allow(clippy::drop_non_drop)]
            drop(self);
            std::process::exit(1);
        }
        eprintln!("error on rank {rank} of {size}: {e:#}");
        match self {
            #[cfg(feature = "mpi")]
            Ranks::Mpi(m) => m.abort(1),
            Ranks::Single(_) => Err(e),
        }
    }
}

/// Unless `RAYON_NUM_THREADS` says otherwise, each of this node's ranks takes an equal
/// share of its cores, so that N ranks on one machine do not oversubscribe it.
#[cfg(feature = "mpi")]
fn share_the_cores(size: usize) {
    if size <= 1 || std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return;
    }
    let local = env_number(&LOCAL_SIZE_VARS).unwrap_or(1).max(1);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Before any tensor work, so the global pool is not built yet; if it were, it stays.
    let _ = rayon::ThreadPoolBuilder::new().num_threads((cores / local).max(1)).build_global();
}
