//! Self-supervised training of the skinning field (PAPER.md §3): elastic energy over random
//! subspace transforms (linear → Neo-Hookean), orthogonality, and the two gradients combined
//! by ConFIG inside an optimiser wrapper; config-driven runs with resolved configs, metrics
//! and atomic checkpoints; export of a run for the runtime.
//!
//! The caller passes the device (an autodiff one for training); nothing here picks one.

mod augment;
mod checkpoint;
mod config;
mod config_file;
mod conflict_free;
mod dataset;
mod distributed;
mod error;
mod events;
mod export;
mod latents;
mod loss;
mod material;
mod metrics;
mod modal_loss;
mod model_config;
mod optimizer_settings;
mod pretrain;
mod pretrain_config;
mod run;
mod schedule;
mod validation;

pub use checkpoint::{
    BestRecord, CHECKPOINT_FORMAT_VERSION, CheckpointPolicy, best_checkpoint, latest_checkpoint,
    verify_checkpoint,
};
pub use config::{
    BestMetric, DataConfig, LossConfig, LossTerm, NestedTraining, RunConfig, TrainConfig,
    TrainSettings,
};
pub use conflict_free::{
    CombineMode, ConflictFreeOptimizer, ConflictReport, PseudoMomentum, config_direction,
    flatten_gradients,
};
pub use dataset::{TrainingShape, load_shapes};
#[cfg(feature = "mpi")]
pub use distributed::MpiRanks;
pub use distributed::{
    Collective, SingleProcess, agree, check_parameters, check_same_config, owns, parameter_checksum,
};
pub use error::TrainError;
pub use events::{EventLog, read_scalars};
pub use export::{
    ORTHONORMALIZATION_POINTS, export_best, export_run, read_export, set_orthonormalized,
};
pub use latents::FrozenEncoder;
pub use loss::{
    Columns, LossPoints, deformation_gradients, elastic_loss, orthogonality_loss,
    prefix_deformation_gradients, prefix_elastic_loss, prefix_orthogonality_loss,
    prefix_smoothness_loss, smoothness_loss,
};
pub use material::{DeformationGradients, linear_elastic_energy, neohookean_energy};
pub use metrics::{OrthogonalityMetrics, orthogonality_metrics};
pub use modal_loss::prefix_modal_loss;
pub use model_config::ModelSection;
pub use optimizer_settings::AdamSettings;
pub use pretrain::{OccupancyIou, PretrainLog, PretrainSummary, pretrain};
pub use pretrain_config::{PretrainConfig, PretrainData, PretrainSettings};
pub use run::{AllReduceStats, Start, StepLog, TrainSummary, check_resumable, train, train_on};
pub use schedule::LearningRateSchedule;
pub use validation::Validation;
