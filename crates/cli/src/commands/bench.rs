//! `physskin bench …`: cost tables (medians of repeated runs).

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;
use physskin_lab::Backend;
use physskin_lab::bench;

/// The `physskin bench` subcommands.
#[derive(Debug, Subcommand)]
pub enum BenchKind {
    /// Encoder forward, decoder forward and forward + backward per preset and backend.
    Model {
        /// Presets to time: a name, or NAME:ffnR for R× GELU decoder FFNs (paper:ffn4 is the
        /// paper preset before it matched the release).
        #[arg(long, value_delimiter = ',', default_value = "tiny,small,paper")]
        presets: Vec<String>,
        /// Backends to time.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "flex,ndarray")]
        backends: Vec<Backend>,
        /// Query-point counts.
        #[arg(long, value_delimiter = ',', default_value = "1000,10000")]
        points: Vec<usize>,
        /// Timed repetitions per cell (after one warm-up).
        #[arg(long, default_value_t = 5)]
        runs: usize,
    },
    /// The bake of an unseen mesh (one network pass) at each vertex count.
    Bake {
        /// Exported model.
        #[arg(long, default_value = "runs/demo/model.psk")]
        model: PathBuf,
        /// Vertex counts of the baked torus.
        #[arg(long, value_delimiter = ',', default_value = "10000,127000")]
        vertices: Vec<usize>,
        /// Cubature points.
        #[arg(long, default_value_t = 1000)]
        cubature: usize,
        /// Spectral columns of the basis (`bake.spectral_columns`).
        #[arg(long, default_value_t = physskin_runtime::DEFAULT_SPECTRAL_COLUMNS)]
        spectral: usize,
        /// Inference backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
        /// Timed bakes (after one warm-up).
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// One training step (both losses' forward + backward, ConFIG, Adam) per preset and
    /// backend: median time and the step's peak memory.
    TrainStep {
        /// Presets to time.
        #[arg(long, value_delimiter = ',', default_value = "tiny,paper")]
        presets: Vec<String>,
        /// Backends to time.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "flex")]
        backends: Vec<Backend>,
        /// Random transforms per step (the paper's 1024).
        #[arg(long, default_value_t = 1024)]
        transforms: usize,
        /// Loss points per step (the paper's 1000).
        #[arg(long, default_value_t = 1000)]
        points: usize,
        /// Timed steps (after one warm-up step; M-ConFIG: a multiple of 3 times each loss
        /// equally).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Gradient combinations: config (three losses per step) and/or m-config (one).
        #[arg(long, value_delimiter = ',', default_value = "config", value_parser = parse_combine)]
        combine: Vec<physskin_train::CombineMode>,
        /// Losses a step: 3 (elastic, orthogonality, smoothness, as `physskin train`) or 2
        /// (without smoothness, the authors' release's step).
        #[arg(long, default_value_t = 3)]
        losses: usize,
    },
    /// Each hot kernel of a simulation step alone (energy, gradient, Hessian, solve, contact,
    /// skinning); `--baseline` prints the ratio to an earlier `--json`.
    Kernels {
        /// Learned columns m.
        #[arg(long, default_value_t = 16)]
        handles: usize,
        /// Cubature points.
        #[arg(long, default_value_t = 1000)]
        cubature: usize,
        /// Output vertices.
        #[arg(long, default_value_t = 10_000)]
        vertices: usize,
        /// Timed repetitions per kernel.
        #[arg(long, default_value_t = 30)]
        runs: usize,
        /// Also write the rows as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// An earlier `--json` to compare with.
        #[arg(long)]
        baseline: Option<PathBuf>,
    },
    /// Simulation step cost by vertices, handles, cubature, Newton mode and effect
    /// (`--scene table`), or the FEM peers' box drop (`--scene box-drop`).
    Sim {
        /// `table` (every knob and effect) or `box-drop` (the ../shared/peers scene).
        #[arg(long, value_enum, default_value = "table")]
        scene: SimScene,
        /// Timed steps per row (after the warm-up steps).
        #[arg(long, default_value_t = 40)]
        steps: usize,
        /// box-drop: lattice vertices per side (22 → 10,648 vertices, 47 → 103,823).
        #[arg(long, value_delimiter = ',', default_value = "22,47")]
        lattice: Vec<usize>,
        /// box-drop: learned columns m.
        #[arg(long, default_value_t = 16)]
        handles: usize,
        /// box-drop and handles: cubature points.
        #[arg(long, default_value_t = 1000)]
        cubature: usize,
        /// handles: a nested export, timed at each of its prefixes and its m_max.
        #[arg(long)]
        nested: Option<PathBuf>,
        /// handles: exports trained for one m each, timed beside the prefixes.
        #[arg(long, value_delimiter = ',')]
        separate: Vec<PathBuf>,
        /// handles: vertices of the baked torus.
        #[arg(long, default_value_t = 10_000)]
        vertices: usize,
        /// handles: polynomial degrees of the hybrid basis (0 = learned columns alone; 2 is
        /// the scenes' default).
        #[arg(long, value_delimiter = ',', default_value = "0,2")]
        degrees: Vec<usize>,
        /// handles: the bakes' inference backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
        /// Also write the rows as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

/// Which simulator benchmark `bench sim` runs.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum SimScene {
    /// Every knob and effect.
    Table,
    /// The FEM peers' box drop (../shared/peers).
    BoxDrop,
    /// One nested model's prefixes beside models trained for each m, baked on a torus.
    Handles,
}

/// `config`, `m-config` or `sum`, as in `train.combine`.
fn parse_combine(s: &str) -> Result<physskin_train::CombineMode, String> {
    use physskin_train::CombineMode as C;
    [C::ConFIG, C::MConFIG, C::Sum]
        .into_iter()
        .find(|c| c.name() == s)
        .ok_or_else(|| format!("{s:?} is not one of config, m-config, sum"))
}

/// Runs one benchmark and prints its table.
pub fn run(kind: BenchKind) -> Result<()> {
    match kind {
        BenchKind::Model { presets, backends, points, runs } => {
            anyhow::ensure!(runs >= 1, "--runs must be at least 1");
            bench::model(&presets, &backends, &points, runs)
        }
        BenchKind::Bake { model, vertices, cubature, spectral, backend, runs } => {
            let opts =
                bench::BakeBenchOptions { model, vertices, cubature, spectral, backend, runs };
            bench::bake_bench(&opts)
        }
        BenchKind::TrainStep { presets, backends, transforms, points, runs, combine, losses } => {
            bench::train_step(&bench::TrainStepOptions {
                presets,
                backends,
                transforms,
                points,
                runs,
                combine,
                losses,
            })
        }
        BenchKind::Kernels { handles, cubature, vertices, runs, json, baseline } => {
            let opts = bench::KernelOptions { handles, cubature, vertices, runs, json, baseline };
            bench::kernels(&opts).map(drop)
        }
        BenchKind::Sim {
            scene,
            steps,
            lattice,
            handles,
            cubature,
            nested,
            separate,
            vertices,
            degrees,
            backend,
            json,
        } => match scene {
            SimScene::Table => bench::sim(&bench::SimBenchOptions { steps, json }),
            SimScene::BoxDrop => {
                let opts =
                    bench::BoxDropOptions { frames: steps, lattice, handles, cubature, json };
                bench::box_drop(&opts).map(drop)
            }
            SimScene::Handles => {
                let nested = nested.ok_or_else(|| {
                    anyhow::anyhow!(
                        "--scene handles needs --nested MODEL.psk (a model trained with train.nested_handles)"
                    )
                })?;
                bench::handles_bench(&bench::HandleBenchOptions {
                    nested,
                    separate,
                    vertices,
                    cubature,
                    degrees,
                    steps,
                    backend,
                    json,
                })
            }
        },
    }
}
