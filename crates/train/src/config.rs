//! Training configuration. The file schema is read with serde defaults and
//! `deny_unknown_fields` (burn's `#[derive(Config)]` ignores defaults when reading a file),
//! validated with key paths, and resolved: the `[model]` preset plus overrides becomes an
//! explicit [`SkinningFieldConfig`]. The resolved config is what a run writes to disk.
//!
//! Paths: inputs (`data.dir`, `model.encoder_run`) are taken from the config file's folder;
//! `run.out_dir` must stay below it and defaults to `runs` in the working directory (see
//! `physskin_geom::io::paths`).

use std::path::{Path, PathBuf};

use crate::ModelSection;
use crate::model_config::PathMode;
use serde::{Deserialize, Serialize};

use crate::config_file::ConfigFile;
use crate::{AdamSettings, CombineMode, TrainError};

/// `[run]`: naming, output and seeding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Run name; the run lives in `<out_dir>/<name>/`.
    pub name: String,
    /// Parent directory of runs: below the config file's folder when given, `runs` in the
    /// working directory when absent.
    pub out_dir: PathBuf,
    /// Seed for initialisation, sampling and transforms.
    pub seed: u64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig { name: "skeleton".into(), out_dir: PathBuf::new(), seed: 0 }
    }
}

/// `[data]`: where shapes come from and how they are sampled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Directory of `.obj` files (make one with `physskin data procedural`), from the
    /// config file's folder; `datasets/procedural` in the working directory when absent.
    pub dir: PathBuf,
    /// One mesh file to train on alone (per-object training, the Simplicits baseline): it
    /// is the training and the validation shape, and `dir` is not read. From the config
    /// file's folder.
    #[serde(skip_serializing_if = "is_empty_path")]
    pub shape: PathBuf,
    /// Shapes held out for validation metrics (the last ones in file-name order; with
    /// `manifest_split`, the first of the `val` rows, 0 = all of them).
    pub validation_shapes: usize,
    /// Take the train / validation split from `<dir>/manifest.tsv`'s `split` column
    /// (`train`, `val`; `test` rows are never read), as `physskin data procedural` writes it.
    pub manifest_split: bool,
    /// Use at most this many shapes (0 = all).
    pub max_shapes: usize,
    /// Surface samples per shape (loss points and encoder input come from these).
    pub surface_points: usize,
    /// Interior grid cells along the longest side.
    pub interior_resolution: usize,
}

fn is_empty_path(p: &Path) -> bool {
    p.as_os_str().is_empty()
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            dir: PathBuf::new(),
            shape: PathBuf::new(),
            validation_shapes: 1,
            manifest_split: false,
            max_shapes: 0,
            surface_points: 2048,
            interior_resolution: 24,
        }
    }
}

/// `[train]`: the optimisation loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainSettings {
    /// Optimiser steps.
    pub steps: usize,
    /// Micro-batches per step, each one shape with its own loss points and transforms;
    /// the step's gradient of each loss is their mean. Under MPI they are shared out over
    /// the ranks, so it must be a multiple of the rank count. Unset: one per rank (one for
    /// a single process), [`TrainSettings::micro_batches`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shapes_per_step: Option<usize>,
    /// Stop early after this many seconds of training (0 = no limit); the final
    /// checkpoint is still written.
    pub time_limit_s: f64,
    /// N, loss points per step (half surface, half interior, with replacement).
    pub points_per_step: usize,
    /// B, random transforms per step.
    pub transforms_per_step: usize,
    /// Standard deviation of every transform entry.
    pub transform_std: f64,
    /// Peak learning rate.
    pub lr: f64,
    /// Final learning rate of the cosine decay.
    pub lr_final: f64,
    /// Fraction of steps spent in the linear warm-up (load-bearing, PAPER.md §3).
    pub warmup_fraction: f64,
    /// How the loss gradients are combined: "config", "m-config" or "sum" (the
    /// "w/o ConFIG" ablation).
    pub combine: CombineMode,
    /// M-ConFIG's first- and second-moment decay rates.
    pub mconfig_betas: [f64; 2],
    /// Also validate (metrics and the validation loss, to validation.csv and TensorBoard)
    /// every this many steps; 0 = only at checkpoints. Every checkpoint is validated, and
    /// `checkpoints/best` is chosen among them.
    pub validate_every: usize,
    /// What "best" means for `checkpoints/best`.
    pub best_metric: BestMetric,
    /// Write TensorBoard event files to `<run>/tensorboard/`.
    pub tensorboard: bool,
    /// Write a checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Keep this many most recent checkpoints.
    pub keep_checkpoints: usize,
    /// Print a progress line every this many steps.
    pub log_every: usize,
    /// Points per validation shape for the orthogonality metrics (PAPER.md §5).
    pub validation_points: usize,
    /// A step with a non-finite loss is skipped (and logged); the run stops with an error
    /// after this many in a row.
    pub max_bad_steps: usize,
    /// `[train.adam]`: Adam's constants for ConFIG and the sum (M-ConFIG steps a plain
    /// SGD). Defaults β = [0.9, 0.999], ε = 1e-5, what every run used before the keys
    /// existed; left out of the resolved config while they are the defaults.
    #[serde(skip_serializing_if = "AdamSettings::is_default")]
    pub adam: AdamSettings,
    /// Under MPI, compare the ranks' parameter checksums every this many steps (and before
    /// every checkpoint); 0 = only before checkpoints. Ignored by a single process.
    #[serde(skip_serializing_if = "is_default_check_every")]
    pub parameter_check_every: usize,
    /// Nested handles: prefix sizes k < m whose first k learned columns (with the rigid
    /// one) are trained as a subspace of their own. Each step trains one of them, or all
    /// m, uniformly at random (nested dropout over a fixed set); the export records them,
    /// and the runtime may keep any prefix (`handles` of a scene object). Empty: not
    /// nested, every step trains all m.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub nested_handles: Vec<usize>,
    /// How a nested run trains its prefixes: "dropout" (the default: one prefix, or all m,
    /// a step) or "weighted" (all m every step, column i's transforms scaled so its
    /// elastic energy weighs the fraction of the prefixes that hold it, [`NestedTraining`]).
    #[serde(skip_serializing_if = "NestedTraining::is_default")]
    pub nested_training: NestedTraining,
}

/// How `train.nested_handles` trains the prefixes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NestedTraining {
    /// Nested dropout: each step trains one prefix, or all m, uniformly at random, every
    /// loss on that prefix alone.
    #[default]
    Dropout,
    /// Ordered energy weighting: every step trains all m, with column i's transform
    /// entries scaled by √c_i, c_i the fraction of the prefixes (all m counted) that hold
    /// column i. Linear elasticity's energy is quadratic in z and the entries are
    /// independent with zero mean, so the expected elastic loss is Σ_i c_i E_i: what
    /// nested dropout's is in expectation, without its variance, and with every step
    /// training every column.
    Weighted,
}

impl NestedTraining {
    fn is_default(&self) -> bool {
        *self == NestedTraining::Dropout
    }

    /// The factor on each column block's transform entries (m learned columns, then the
    /// rigid one at 1) for prefixes `nested` of `m` columns: √c_i in weighted mode with
    /// prefixes; `None` (the draws are used as drawn) otherwise.
    pub fn column_scales(self, nested: &[usize], m: usize) -> Option<Vec<f64>> {
        if self != NestedTraining::Weighted || nested.is_empty() {
            return None;
        }
        let sets = (nested.len() + 1) as f64;
        let learned = (0..m).map(|i| {
            // Prefixes holding column i (0-based): those of size > i, all m included.
            let holding = nested.iter().filter(|&&k| k > i).count() + 1;
            (holding as f64 / sets).sqrt()
        });
        Some(learned.chain([1.0]).collect())
    }
}

impl TrainSettings {
    /// Micro-batches per step for a run over `ranks` ranks: `shapes_per_step`, or one per
    /// rank when it is unset.
    pub fn micro_batches(&self, ranks: usize) -> usize {
        self.shapes_per_step.unwrap_or(ranks.max(1))
    }
}

/// `train.parameter_check_every`'s default.
const PARAMETER_CHECK_EVERY: usize = 50;

fn is_default_check_every(n: &usize) -> bool {
    *n == PARAMETER_CHECK_EVERY
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            steps: 600,
            shapes_per_step: None,
            time_limit_s: 0.0,
            points_per_step: 500,
            transforms_per_step: 128,
            transform_std: 0.2,
            lr: 5e-4,
            lr_final: 5e-5,
            warmup_fraction: 0.05,
            combine: CombineMode::ConFIG,
            mconfig_betas: [0.9, 0.999],
            validate_every: 0,
            best_metric: BestMetric::ValidationLoss,
            tensorboard: true,
            checkpoint_every: 200,
            keep_checkpoints: 3,
            log_every: 25,
            validation_points: 2000,
            max_bad_steps: 10,
            adam: AdamSettings::default(),
            parameter_check_every: PARAMETER_CHECK_EVERY,
            nested_handles: Vec::new(),
            nested_training: NestedTraining::Dropout,
        }
    }
}

/// The validation number that picks the best checkpoint (lower is better).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BestMetric {
    /// The sum of the trained losses on the validation shapes, at fixed seeded points and
    /// transforms and the final (Neo-Hookean) material, so values compare across steps.
    ValidationLoss,
    /// Mean Ω_orth over the validation shapes (PAPER.md §5).
    OmegaOrth,
    /// Mean κ_log over the validation shapes.
    KappaLog,
    /// The mean over the validation shapes of mean_i ln λ_i, the subspace's lowest
    /// non-rigid eigenvalues at the validation points (`loss.modal_modes`, the basis of
    /// `loss.modal_degree`). FEM's λ of a shape is a constant, so this ranks checkpoints as
    /// the mean log modal ratio against FEM does, without running FEM.
    Modal,
}

/// `[loss]`: constants of the three losses (PAPER.md §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossConfig {
    /// Young's modulus of the training material, Pa.
    pub youngs_modulus: f64,
    /// Poisson ratio of the training material.
    pub poisson_ratio: f64,
    /// V in L_pot = w · (V/N) · Σ ψ.
    pub volume: f64,
    /// w of the elastic term.
    pub elastic_weight: f64,
    /// Weight of the orthogonality term (× mean squared deviation of the Gram from I).
    pub orthogonality_weight: f64,
    /// Weight of the smoothness term (× mean over points of Σ_i ‖∇W_i‖²).
    pub smoothness_weight: f64,
    /// Train with the orthogonality loss (off = the "w/o L_orth" ablation).
    pub orth_loss: bool,
    /// Train with the smoothness loss (off = the "w/o L_smooth" ablation, and the
    /// authors' released code).
    pub smooth_loss: bool,
    /// Central finite-difference step for ∇W, normalised units.
    pub fd_step: f64,
    /// Divide each learned column by its ℓ2 norm over the step's points (off = the
    /// "w/o normalisation" ablation).
    pub normalize_columns: bool,
    /// Orthonormalise the learned columns over the step's points inside the forward pass
    /// (Gram–Schmidt in column order; needs `normalize_columns`). The elastic and smoothness
    /// losses then see the subspace in an orthonormal basis: minimising the energy of random
    /// z is a trace minimisation whose optimum is the span of the lowest modes, with no pull
    /// towards collapsing columns. L_orth, if on, conditions the raw (normalised) columns that
    /// Gram–Schmidt starts from. The export records it, and the runtime orthonormalises too.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub orthonormalize_columns: bool,
    /// Train with L_modal, the mean log of the subspace's lowest non-rigid free-vibration
    /// eigenvalues (the modal measure's quantity; `modal_loss.rs`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub modal_loss: bool,
    /// Weight of L_modal (ConFIG combines unit gradients, so this sets its value's scale in
    /// logs and in the validation loss only).
    pub modal_weight: f64,
    /// Non-rigid modes L_modal averages (the modal measure compares 6).
    pub modal_modes: usize,
    /// Degree of the hybrid basis's monomials L_modal puts beside the learned columns, as
    /// the runtime does (`BakeSettings::polynomial_degree`, 2 by default); 0: learned alone.
    pub modal_degree: usize,
    /// Laplacian eigenfunctions of the shape (physskin-sim's `SpectralFields`, the bake's
    /// `spectral_columns`, 8 by default) L_modal puts beside them too, so that the learned
    /// columns are trained for what the runtime's other columns lack; 0: none.
    pub modal_spectral: usize,
}

impl LossConfig {
    /// The losses a step trains, in the order their gradients reach the combiner.
    pub fn active(&self) -> Vec<LossTerm> {
        let mut v = vec![LossTerm::Elastic];
        if self.orth_loss {
            v.push(LossTerm::Orthogonality);
        }
        if self.smooth_loss {
            v.push(LossTerm::Smoothness);
        }
        if self.modal_loss {
            v.push(LossTerm::Modal);
        }
        v
    }
}

/// One of the self-supervised losses: the paper's three (PAPER.md §3) and L_modal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossTerm {
    /// L_pot.
    Elastic,
    /// L_orth.
    Orthogonality,
    /// L_smooth.
    Smoothness,
    /// L_modal (`loss.modal_loss`).
    Modal,
}

impl LossTerm {
    /// How many there are (the length of per-term value arrays, indexed by `term as usize`).
    pub const COUNT: usize = 4;

    /// Its name in logs and metrics.
    pub fn name(self) -> &'static str {
        match self {
            LossTerm::Elastic => "elastic",
            LossTerm::Orthogonality => "orthogonality",
            LossTerm::Smoothness => "smoothness",
            LossTerm::Modal => "modal",
        }
    }
}

impl Default for LossConfig {
    fn default() -> Self {
        LossConfig {
            youngs_modulus: 5e5,
            poisson_ratio: 0.45,
            volume: 0.5,
            elastic_weight: 0.1,
            orthogonality_weight: 1e6,
            smoothness_weight: 1.0,
            orth_loss: true,
            smooth_loss: true,
            fd_step: 1e-7f64.sqrt(),
            normalize_columns: true,
            orthonormalize_columns: false,
            modal_loss: false,
            modal_weight: 1.0,
            modal_modes: 6,
            modal_degree: 2,
            modal_spectral: 8,
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct TrainFile {
    run: RunConfig,
    data: DataConfig,
    model: crate::model_config::ModelFile,
    train: TrainSettings,
    loss: LossConfig,
}

/// A resolved, validated training configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// `[run]`.
    pub run: RunConfig,
    /// `[data]`.
    pub data: DataConfig,
    /// `[model]`, explicit (with the pre-trained encoder's run).
    pub model: ModelSection,
    /// `[train]`.
    pub train: TrainSettings,
    /// `[loss]`.
    pub loss: LossConfig,
}

impl TrainConfig {
    /// Reads, resolves and validates a config file, which may come from anyone: its
    /// `run.out_dir` must stay below the file's folder.
    pub fn from_file(path: &Path) -> Result<TrainConfig, TrainError> {
        Self::read_file(path)
    }

    /// Parses TOML built by the caller's own code; `path` names the source in errors and
    /// is the folder relative inputs are taken from. `run.out_dir` is taken as given.
    pub fn from_toml(text: &str, path: &Path) -> Result<TrainConfig, TrainError> {
        Self::read_toml(text, path)
    }

    /// Reads the resolved `config.toml` of a run directory, paths as written. For reading
    /// inputs and comparing; nothing is written where its `run.out_dir` says.
    pub fn from_run(run_dir: &Path) -> Result<TrainConfig, TrainError> {
        Self::read_run(run_dir)
    }

    /// The run directory `<out_dir>/<name>`.
    pub fn run_dir(&self) -> PathBuf {
        self.run.out_dir.join(&self.run.name)
    }

    /// The resolved config as TOML (what `config.toml` in a run holds).
    pub fn to_toml(&self) -> Result<String, TrainError> {
        toml::to_string_pretty(self).map_err(|e| TrainError::Config {
            path: self.run_dir().join("config.toml"),
            message: format!("cannot write the resolved config: {e}"),
        })
    }

    /// Refuses missing inputs, bad names and zero counts, then bad numbers
    /// (`validate_numbers`), naming the key.
    fn validate(&self, path: &Path) -> Result<(), TrainError> {
        let bad = |key: &str, value: String, reason: &str| bad_value(path, key, value, reason);
        if self.model.encoder_run.is_none() && self.model.init_from.is_none() {
            return bad(
                "model.encoder_run",
                "(missing)".into(),
                "training needs a pre-trained encoder: run `physskin pretrain --config configs/pretrain_tiny.toml` and set model.encoder_run to its run directory",
            );
        }
        if !physskin_geom::io::paths::is_plain_file_name(&self.run.name) {
            return bad(
                "run.name",
                format!("{:?}", self.run.name),
                "must be a non-empty file name",
            );
        }
        let t = &self.train;
        for (key, v) in [
            ("train.steps", t.steps),
            ("train.shapes_per_step", t.shapes_per_step.unwrap_or(1)),
            ("train.points_per_step", t.points_per_step),
            ("train.transforms_per_step", t.transforms_per_step),
            ("train.checkpoint_every", t.checkpoint_every),
            ("train.keep_checkpoints", t.keep_checkpoints),
            ("train.log_every", t.log_every),
            ("train.validation_points", t.validation_points),
            ("train.max_bad_steps", t.max_bad_steps),
            ("data.surface_points", self.data.surface_points),
        ] {
            if v == 0 {
                return bad(key, "0".into(), "must be at least 1");
            }
        }
        let m = self.model.decoder.handles;
        let nested = &t.nested_handles;
        if let Some(&k) = nested.iter().find(|&&k| k == 0 || k >= m) {
            return bad(
                "train.nested_handles",
                format!("{nested:?}"),
                &format!(
                    "each prefix must be at least 1 and below model.decoder.handles = {m} (all {m} are always trained too); {k} is not"
                ),
            );
        }
        if nested.windows(2).any(|w| w[0] >= w[1]) {
            return bad(
                "train.nested_handles",
                format!("{nested:?}"),
                "list the prefixes once each, in increasing order",
            );
        }
        if t.nested_training == NestedTraining::Weighted && nested.is_empty() {
            return bad(
                "train.nested_training",
                "\"weighted\"".into(),
                "weights the prefixes of train.nested_handles, which is empty: list the prefixes, or leave the key out",
            );
        }
        if self.model.encoder.input_points > self.data.surface_points {
            return bad(
                "data.surface_points",
                self.data.surface_points.to_string(),
                "must be at least model.encoder.input_points",
            );
        }
        if self.loss.orthonormalize_columns && !self.loss.normalize_columns {
            return bad(
                "loss.orthonormalize_columns",
                "true".into(),
                "needs loss.normalize_columns = true (orthonormal columns are normalised ones); set both, or leave orthonormalize_columns out",
            );
        }
        if self.loss.modal_loss && !(1..=24).contains(&self.loss.modal_modes) {
            return bad(
                "loss.modal_modes",
                self.loss.modal_modes.to_string(),
                "must lie in 1..=24 (the modal measure compares 6)",
            );
        }
        if self.loss.modal_degree > 4 {
            return bad(
                "loss.modal_degree",
                self.loss.modal_degree.to_string(),
                "must lie in 0..=4, as the runtime's polynomial degree",
            );
        }
        if self.loss.modal_spectral > physskin_sim::MAX_SPECTRAL_COLUMNS {
            return bad(
                "loss.modal_spectral",
                self.loss.modal_spectral.to_string(),
                &format!(
                    "must lie in 0..={}, as the runtime's bake.spectral_columns",
                    physskin_sim::MAX_SPECTRAL_COLUMNS
                ),
            );
        }
        if self.data.interior_resolution < 4 {
            return bad(
                "data.interior_resolution",
                self.data.interior_resolution.to_string(),
                "must be at least 4",
            );
        }
        self.validate_numbers(path)
    }

    /// Refuses non-finite, negative or out-of-range rates, weights and material constants,
    /// naming the key.
    fn validate_numbers(&self, path: &Path) -> Result<(), TrainError> {
        let bad = |key: &str, value: String, reason: &str| bad_value(path, key, value, reason);
        let t = &self.train;
        for (key, v) in [
            ("train.lr", t.lr),
            ("train.lr_final", t.lr_final),
            ("train.transform_std", t.transform_std),
            ("loss.youngs_modulus", self.loss.youngs_modulus),
            ("loss.volume", self.loss.volume),
            ("loss.fd_step", self.loss.fd_step),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(key, v.to_string(), "must be a positive finite number");
            }
        }
        for (key, v) in [
            ("loss.elastic_weight", self.loss.elastic_weight),
            ("loss.orthogonality_weight", self.loss.orthogonality_weight),
            ("loss.smoothness_weight", self.loss.smoothness_weight),
            ("loss.modal_weight", self.loss.modal_weight),
            ("train.time_limit_s", t.time_limit_s),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(key, v.to_string(), "must be a finite number ≥ 0");
            }
        }
        for (i, b) in t.mconfig_betas.iter().enumerate() {
            if !(0.0..1.0).contains(b) {
                return bad(
                    &format!("train.mconfig_betas[{i}]"),
                    b.to_string(),
                    "must lie in [0, 1)",
                );
            }
        }
        t.adam.check(path, "train.adam")?;
        if !(0.0..1.0).contains(&t.warmup_fraction) {
            return bad(
                "train.warmup_fraction",
                t.warmup_fraction.to_string(),
                "must lie in [0, 1)",
            );
        }
        if !(self.loss.poisson_ratio > -1.0 && self.loss.poisson_ratio < 0.5) {
            return bad(
                "loss.poisson_ratio",
                self.loss.poisson_ratio.to_string(),
                "must lie in (-1, 0.5)",
            );
        }
        Ok(())
    }
}

/// The error for `key` = `value` in config `path`, and why it is refused.
fn bad_value(path: &Path, key: &str, value: String, reason: &str) -> Result<(), TrainError> {
    Err(TrainError::Value {
        path: path.to_path_buf(),
        key: key.into(),
        value,
        reason: reason.into(),
    })
}

impl ConfigFile for TrainConfig {
    fn parse(text: &str, path: &Path, mode: PathMode) -> Result<TrainConfig, TrainError> {
        let file: TrainFile = toml::from_str(text)
            .map_err(|e| TrainError::Config { path: path.to_path_buf(), message: e.to_string() })?;
        let model = file.model.resolve(path, mode)?;
        let mut run = file.run;
        run.out_dir = mode.output(path, "run.out_dir", &run.out_dir, "runs")?;
        let mut data = file.data;
        data.dir = mode.input(path, &data.dir, "datasets/procedural");
        if !data.shape.as_os_str().is_empty() {
            data.shape = mode.input(path, &data.shape, "");
        }
        let config = TrainConfig { run, data, model, train: file.train, loss: file.loss };
        config.validate(path)?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pre-training run directory with just its config, enough to resolve `encoder_run`.
    fn encoder_run() -> PathBuf {
        let dir = std::env::temp_dir().join(format!("physskin-cfg-encoder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pre =
            crate::PretrainConfig::from_toml("[model]\npreset = \"tiny\"\n", Path::new("p.toml"))
                .unwrap();
        std::fs::write(dir.join("config.toml"), toml::to_string(&pre).unwrap()).unwrap();
        dir
    }

    fn with_encoder(extra: &str) -> String {
        format!("[model]\nencoder_run = {:?}\n{extra}", encoder_run().display().to_string())
    }

    /// `model.init_from` takes the sizes of the exported model; a preset, an encoder run
    /// or a disagreeing override beside it, and a file that is no export, are refused by
    /// key. Orthonormalised columns need normalised ones.
    #[test]
    fn init_from_takes_the_models_sizes_and_refuses_what_contradicts_it() {
        let dir = std::env::temp_dir().join(format!("physskin-cfg-init-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let field = physskin_model::SkinningFieldConfig::tiny();
        let header = physskin_model::ExportHeader {
            model: field.clone(),
            weights: physskin_model::WeightConvention {
                normalize_columns: true,
                normalization_points: 500,
                encoder_points: 512,
                fd_step: 3e-4,
                orthonormalization_points: 20_000,
            },
            provenance: physskin_model::Provenance {
                run: "r".into(),
                step: 1,
                training_shapes: 1,
                physskin_version: "0".into(),
            },
            nested_handles: Vec::new(),
        };
        let weights = vec![0u8; field.parameter_count() as usize * 4];
        let model = dir.join("m.psk");
        std::fs::write(&model, physskin_model::encode_export(&header, &weights)).unwrap();
        let init = |extra: &str| {
            format!("[model]\ninit_from = {:?}\n{extra}", model.display().to_string())
        };
        let c = TrainConfig::from_toml(&init(""), Path::new("c.toml")).unwrap();
        assert_eq!(c.model.field(), field);
        assert!(c.model.encoder_run.is_none());
        let again = TrainConfig::from_toml(&c.to_toml().unwrap(), Path::new("r.toml")).unwrap();
        assert_eq!(again, c);
        let junk = dir.join("junk.psk");
        std::fs::write(&junk, b"not a model").unwrap();
        let cases = [
            (init("preset = \"tiny\"\n"), vec!["model.preset", "init_from"]),
            (
                format!("{}encoder_run = {:?}\n", init(""), encoder_run().display().to_string()),
                vec!["model.encoder_run", "one of the two"],
            ),
            (init("[model.decoder]\nhandles = 3\n"), vec!["model", "differs from the sizes"]),
            (
                format!("[model]\ninit_from = {:?}\n", junk.display().to_string()),
                vec!["model.init_from", "junk.psk", "PHYSSKIN"],
            ),
            (
                with_encoder("[loss]\nnormalize_columns = false\northonormalize_columns = true\n"),
                vec!["loss.orthonormalize_columns", "normalize_columns = true"],
            ),
        ];
        for (text, needles) in cases {
            let e = TrainConfig::from_toml(&text, Path::new("c.toml")).unwrap_err().to_string();
            for n in needles {
                assert!(e.contains(n), "{n:?} not in: {e}");
            }
        }
    }

    /// The release's decoder FFN (1×, ReLU) on the tiny preset, written back by its key.
    #[test]
    fn the_ffn_overrides_apply_and_round_trip() {
        let text = with_encoder("[model.decoder]\nffn_ratio = 1\nffn_activation = \"relu\"\n");
        let c = TrainConfig::from_toml(&text, Path::new("c.toml")).unwrap();
        assert_eq!(c.model.decoder.ffn_ratio, 1);
        assert_eq!(c.model.decoder.ffn_activation, physskin_model::FfnActivation::Relu);
        let resolved = c.to_toml().unwrap();
        assert!(resolved.contains("ffn_ratio = 1"), "{resolved}");
        assert_eq!(TrainConfig::from_toml(&resolved, Path::new("resolved.toml")).unwrap(), c);
    }

    #[test]
    fn defaults_apply_and_resolved_config_round_trips() {
        let c = TrainConfig::from_toml(
            &format!("{}\n[train]\nsteps = 7\n", with_encoder("[model.decoder]\nhandles = 4\n")),
            Path::new("c.toml"),
        )
        .unwrap();
        assert_eq!(c.train.steps, 7);
        assert_eq!(c.train.lr, 5e-4);
        assert_eq!(c.model.decoder.handles, 4);
        assert_eq!(
            c.model.decoder.width,
            physskin_model::SkinningFieldConfig::tiny().decoder.width
        );
        let again =
            TrainConfig::from_toml(&c.to_toml().unwrap(), Path::new("resolved.toml")).unwrap();
        assert_eq!(again, c);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let cases = [
            (format!("{}[train]\nstepz = 7\n", with_encoder("")), vec!["c.toml", "stepz", "steps"]),
            (
                format!("{}[loss]\npoisson_ratio = 0.5\n", with_encoder("")),
                vec!["loss.poisson_ratio", "0.5"],
            ),
            ("[model]\npreset = \"huge\"\n".to_string(), vec!["model.preset"]),
            (format!("{}[train]\nsteps = \"many\"\n", with_encoder("")), vec!["steps"]),
            ("[train]\nsteps = 3\n".to_string(), vec!["model.encoder_run", "physskin pretrain"]),
            (
                with_encoder("[model.encoder]\nwidth = 96\n"),
                vec!["model.encoder", "differs from the pre-trained encoder"],
            ),
            (with_encoder("[model.decoder]\nwidht = 96\n"), vec!["widht", "width"]),
            (
                with_encoder("[model.decoder]\nffn_ratio = 0\n"),
                vec!["model.decoder.ffn_ratio = 0", "at least 1"],
            ),
            (
                with_encoder("[model.decoder]\nffn_activation = \"swish\"\n"),
                vec!["swish", "gelu", "relu"],
            ),
            (
                with_encoder("[model.decoder]\nhandles = 16\n[train]\nnested_handles = [4, 16]\n"),
                vec!["train.nested_handles", "below model.decoder.handles = 16", "16 is not"],
            ),
            (
                with_encoder("[model.decoder]\nhandles = 16\n[train]\nnested_handles = [0]\n"),
                vec!["train.nested_handles", "at least 1"],
            ),
            (
                with_encoder("[model.decoder]\nhandles = 16\n[train]\nnested_handles = [8, 4]\n"),
                vec!["train.nested_handles", "increasing order"],
            ),
            (
                with_encoder("[train]\nnested_training = \"weighted\"\n"),
                vec!["train.nested_training", "train.nested_handles, which is empty"],
            ),
            (
                with_encoder("[train]\nnested_training = \"sampled\"\n"),
                vec!["nested_training", "dropout", "weighted"],
            ),
            (
                with_encoder("[train]\nshapes_per_step = 0\n"),
                vec!["train.shapes_per_step", "at least 1"],
            ),
        ];
        for (text, needles) in cases {
            let e = TrainConfig::from_toml(&text, Path::new("c.toml")).unwrap_err().to_string();
            for n in needles {
                assert!(e.contains(n), "missing {n:?} in: {e}");
            }
        }
    }

    #[test]
    fn adam_keys_default_to_burns_values_and_are_checked_by_key() {
        let c = TrainConfig::from_toml(&with_encoder(""), Path::new("c.toml")).unwrap();
        assert_eq!(c.train.adam, AdamSettings { betas: [0.9, 0.999], epsilon: 1e-5 });
        // Defaults stay out of config.toml, so runs from before the keys still resume.
        assert!(!c.to_toml().unwrap().contains("adam"));
        let text =
            format!("{}[train.adam]\nbetas = [0.8, 0.99]\nepsilon = 1e-8\n", with_encoder(""));
        let set = TrainConfig::from_toml(&text, Path::new("c.toml")).unwrap();
        assert_eq!(set.train.adam, AdamSettings { betas: [0.8, 0.99], epsilon: 1e-8 });
        let again = TrainConfig::from_toml(&set.to_toml().unwrap(), Path::new("r.toml")).unwrap();
        assert_eq!(again, set);
        for (keys, needle) in [
            ("betas = [1.0, 0.999]", "train.adam.betas[0]"),
            ("betas = [0.9, nan]", "train.adam.betas[1]"),
            ("epsilon = 0.0", "train.adam.epsilon"),
            ("epsilon = nan", "train.adam.epsilon"),
            ("epsilonn = 1.0", "epsilonn"),
        ] {
            let text = format!("{}[train.adam]\n{keys}\n", with_encoder(""));
            let e = TrainConfig::from_toml(&text, Path::new("c.toml")).unwrap_err().to_string();
            assert!(e.contains(needle), "missing {needle:?} in: {e}");
        }
    }

    #[test]
    fn weighted_nesting_weighs_each_column_by_the_prefixes_that_hold_it() {
        let w = NestedTraining::Weighted.column_scales(&[4, 8, 16], 32).unwrap();
        assert_eq!(w.len(), 33);
        let c: Vec<f64> = w.iter().map(|x| x * x).collect();
        // Columns 1-4 are in all four sets (4, 8, 16, 32), 5-8 in three, 9-16 in two,
        // 17-32 in the full set alone; the rigid column always counts fully.
        for (i, want) in [(0, 1.0), (3, 1.0), (4, 0.75), (7, 0.75), (8, 0.5), (15, 0.5)] {
            assert!((c[i] - want).abs() < 1e-12, "column {i}: {} against {want}", c[i]);
        }
        assert!(c[16..32].iter().all(|&x| (x - 0.25).abs() < 1e-12));
        assert_eq!(w[32], 1.0);
        // Dropout, or no prefixes, leaves the draws as they are.
        assert!(NestedTraining::Dropout.column_scales(&[4, 8, 16], 32).is_none());
        assert!(NestedTraining::Weighted.column_scales(&[], 8).is_none());
    }
}
