//! Data-parallel training across processes (ranks): what the loop needs from the group
//! ([`Collective`]), the one-process group ([`SingleProcess`]), and the checks that keep
//! the ranks in step ([`agree`], [`check_same_config`], [`check_parameters`]).
//!
//! Every rank runs the same loop on the same parameters and draws the same step (one
//! sampler, seeded alike). A step is `train.shapes_per_step` micro-batches (one shape, its
//! loss points and its transforms each; unset, one per rank); rank r computes the micro-batches j with
//! j mod ranks = r ([`owns`]), so no sample is computed twice. Each loss's flattened
//! gradient is summed over the rank's micro-batches, summed over the ranks, divided by the
//! micro-batch count, and only then combined (ConFIG, M-ConFIG or the sum). Every rank
//! applies the identical update, so the ranks stay bit-identical; [`check_parameters`]
//! proves it every `train.parameter_check_every` steps and before every checkpoint.
//! Only rank 0 writes the run directory.
//!
//! The transport is MPI (`mpi` feature, [`MpiRanks`]); tests can supply their own.

mod agreement;
#[cfg(feature = "mpi")]
mod mpi_ranks;

pub use agreement::{agree, check_parameters, check_same_config, owns, parameter_checksum};
#[cfg(feature = "mpi")]
pub use mpi_ranks::MpiRanks;

/// The group of ranks a run trains with. Every rank must make the same calls in the same
/// order (they are collective); only one thread calls them.
pub trait Collective {
    /// This process's rank, 0-based; rank 0 writes the run.
    fn rank(&self) -> usize;
    /// How many ranks train together.
    fn size(&self) -> usize;
    /// Replaces `values` by their element-wise sum over the ranks.
    fn sum_f32(&self, values: &mut [f32]);
    /// Replaces `values` by their element-wise sum over the ranks.
    fn sum_f64(&self, values: &mut [f64]);
    /// Every rank's `mine`, in rank order.
    fn all_gather_bytes(&self, mine: &[u8]) -> Vec<Vec<u8>>;
    /// Whether this rank writes the run directory, logs and checkpoints.
    fn is_root(&self) -> bool {
        self.rank() == 0
    }
}

/// A run of one process: every collective is the identity.
#[derive(Debug, Clone, Copy, Default)]
pub struct SingleProcess;

impl Collective for SingleProcess {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn sum_f32(&self, _values: &mut [f32]) {}
    fn sum_f64(&self, _values: &mut [f64]) {}
    fn all_gather_bytes(&self, mine: &[u8]) -> Vec<Vec<u8>> {
        vec![mine.to_vec()]
    }
}
