//! What a long-running tool reports while it works. The binary prints it (bars, lines); the
//! tests stay [`Silent`].

use physskin_runtime::{FrameLog, SimulationSummary};
use physskin_train::{PretrainLog, PretrainSummary, StepLog, TrainSummary};

/// Progress sinks for the stages a tool drives: each stage asks for a fresh per-step printer
/// (so its clock and counters start with it) and reports its summary once.
pub trait Progress {
    /// A per-step printer for one pre-training run that logs every `every` steps.
    fn pretrain(&self, every: usize) -> Box<dyn FnMut(&PretrainLog)>;
    /// The pre-training run's summary.
    fn pretrained(&self, summary: &PretrainSummary);
    /// A per-step printer for one training run that logs every `every` steps.
    fn train(&self, every: usize) -> Box<dyn FnMut(&StepLog)>;
    /// The training run's summary.
    fn trained(&self, summary: &TrainSummary);
    /// A per-frame printer for one simulation.
    fn frames(&self) -> Box<dyn FnMut(&FrameLog)>;
    /// The simulation's summary.
    fn simulated(&self, summary: &SimulationSummary);
}

/// Reports nothing (tests, and callers that only want the result).
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn pretrain(&self, _: usize) -> Box<dyn FnMut(&PretrainLog)> {
        Box::new(|_| {})
    }
    fn pretrained(&self, _: &PretrainSummary) {}
    fn train(&self, _: usize) -> Box<dyn FnMut(&StepLog)> {
        Box::new(|_| {})
    }
    fn trained(&self, _: &TrainSummary) {}
    fn frames(&self) -> Box<dyn FnMut(&FrameLog)> {
        Box::new(|_| {})
    }
    fn simulated(&self, _: &SimulationSummary) {}
}
