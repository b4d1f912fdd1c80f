//! [`Collective`] over MPI (rsmpi on Open MPI): the ranks `mpirun` started.

use std::cell::Cell;

use mpi::collective::SystemOperation;
use mpi::environment::Universe;
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;

use super::Collective;

/// The environment variable of the fault-injection hook the tests use:
/// `perturb:<rank>:<call>` makes that rank change the first element of its `<call>`-th
/// gradient sum (1-based) by 0.1 % (and 1e-3), as a faulty node would.
pub const FAULT_VAR: &str = "PHYSSKIN_MPI_FAULT";

/// This process's place in an MPI job (MPI is finalised when it is dropped).
pub struct MpiRanks {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
    /// (rank, call) of [`FAULT_VAR`].
    fault: Option<(usize, usize)>,
    sums: Cell<usize>,
    // Dropped last: finalises MPI.
    _universe: Universe,
}

impl MpiRanks {
    /// Joins the job `mpirun` started this process in (alone, a job of one rank).
    pub fn init() -> Result<Self, String> {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled)
            .ok_or("MPI was already initialised in this process")?;
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        let fault = match std::env::var(FAULT_VAR) {
            Ok(spec) => Some(parse_fault(&spec).ok_or_else(|| {
                format!("{FAULT_VAR} = {spec:?}: expected perturb:<rank>:<call>")
            })?),
            Err(_) => None,
        };
        Ok(MpiRanks { world, rank, size, fault, sums: Cell::new(0), _universe: universe })
    }

    /// Ends every rank of the job at once (`MPI_Abort`): for a failure on one rank that
    /// the others would otherwise wait for in their next collective.
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

fn parse_fault(spec: &str) -> Option<(usize, usize)> {
    let mut parts = spec.strip_prefix("perturb:")?.split(':');
    let rank = parts.next()?.parse().ok()?;
    let call = parts.next()?.parse().ok()?;
    parts.next().is_none().then_some((rank, call))
}

impl Collective for MpiRanks {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn sum_f32(&self, values: &mut [f32]) {
        let mine = values.to_vec();
        self.world.all_reduce_into(&mine[..], values, SystemOperation::sum());
        self.sums.set(self.sums.get() + 1);
        if self.fault == Some((self.rank, self.sums.get()))
            && let Some(v) = values.first_mut()
        {
            *v = *v * 1.001 + 1e-3;
        }
    }

    fn sum_f64(&self, values: &mut [f64]) {
        let mine = values.to_vec();
        self.world.all_reduce_into(&mine[..], values, SystemOperation::sum());
    }

    fn all_gather_bytes(&self, mine: &[u8]) -> Vec<Vec<u8>> {
        // Lengths first, then every payload padded to the longest.
        let mut lengths = vec![0u64; self.size];
        self.world.all_gather_into(&(mine.len() as u64), &mut lengths[..]);
        let width = lengths.iter().copied().max().unwrap_or(0) as usize;
        if width == 0 {
            // Nothing to send (MPI refuses empty buffers here).
            return vec![Vec::new(); self.size];
        }
        let mut padded = mine.to_vec();
        padded.resize(width, 0);
        let mut all = vec![0u8; width * self.size];
        self.world.all_gather_into(&padded[..], &mut all[..]);
        all.chunks(width).zip(&lengths).map(|(chunk, &n)| chunk[..n as usize].to_vec()).collect()
    }
}
