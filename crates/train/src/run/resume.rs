//! What a checkpoint restores: the model, the optimiser and where the data stream stands
//! ([`TrainState`]), loaded with every mismatch named; and [`check_resumable`], the same
//! checks without the data or the encoder.

use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use physskin_model::SkinningDecoder;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::read_checkpoint;
use crate::{ConflictFreeOptimizer, TrainConfig, TrainError};

/// Everything a step changes and a checkpoint keeps.
pub(super) struct TrainState {
    /// The decoder being trained (on the autodiff device).
    pub model: SkinningDecoder,
    /// The combiner and its inner optimiser.
    pub optim: ConflictFreeOptimizer,
    /// The sampler of shapes, points and transforms.
    pub rng: ChaCha8Rng,
    /// The current epoch's shape order.
    pub order: Vec<usize>,
    /// Optimiser steps taken.
    pub steps_done: usize,
}

impl TrainState {
    /// A fresh state at step 0 for `shapes` training shapes: the decoder initialised on
    /// `device` (seed it first for a reproducible run), the optimiser of
    /// `train.combine`, the sampler seeded from `run.seed`.
    pub(super) fn new(config: &TrainConfig, device: &Device, shapes: usize) -> Self {
        let model =
            SkinningDecoder::init(&config.model.decoder, config.model.encoder.width, device);
        let t = &config.train;
        let optim = ConflictFreeOptimizer::for_settings(
            t.combine,
            config.loss.active().len(),
            (t.mconfig_betas[0], t.mconfig_betas[1]),
            &t.adam,
        );
        TrainState {
            model,
            optim,
            rng: ChaCha8Rng::seed_from_u64(config.run.seed ^ 0x9e37_79b9_7f4a_7c15),
            order: (0..shapes).collect(),
            steps_done: 0,
        }
    }

    /// Loads checkpoint `dir` into this freshly initialised state: what `--resume` does,
    /// with every mismatch (damaged file, other architecture, other data split) named.
    pub(super) fn restore(self, dir: &Path, shapes: usize) -> Result<Self, TrainError> {
        let ckpt = read_checkpoint(dir)?;
        let bad = |message: String| TrainError::Checkpoint { path: dir.to_path_buf(), message };
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(ckpt.model))
            .map_err(|e| bad(format!("model.bpk is not a readable burnpack record: {e}")))?;
        let model = self.model.try_load_record(record).map_err(|e| {
            bad(format!("model.bpk does not match the config's [model.decoder]: {e}"))
        })?;
        let optim = self
            .optim
            .with_state(Bytes::from_bytes_vec(ckpt.optimizer), &ckpt.combiner)
            .map_err(|e| bad(format!("optimizer.bin / combiner.bin do not restore: {e}")))?;
        let mut sorted = ckpt.order.clone();
        sorted.sort_unstable();
        if sorted != (0..shapes).collect::<Vec<_>>() {
            return Err(bad(format!(
                "written for a training split of {} shapes, the config's data has {shapes}; resume with the data the run started with",
                ckpt.order.len()
            )));
        }
        let mut rng = self.rng;
        rng.set_word_pos(ckpt.rng_word_pos);
        Ok(TrainState { model, optim, rng, order: ckpt.order, steps_done: ckpt.steps_done })
    }
}

/// Whether `--resume` could continue from checkpoint directory `dir` under `config` (with
/// `shapes` training shapes): the checks and loads it does, without the data or encoder.
/// Returns the checkpoint's step count.
pub fn check_resumable(
    config: &TrainConfig,
    dir: &Path,
    shapes: usize,
    device: &Device,
) -> Result<usize, TrainError> {
    let device = device.clone().autodiff();
    TrainState::new(config, &device, shapes).restore(dir, shapes).map(|s| s.steps_done)
}
