//! `physskin`: procedural data, training, export, simulation and the end-to-end demo.

mod ablate;
mod accuracy;
mod backend;
mod bench;
mod demo;
mod eval;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use physskin_runtime::{Scene, SceneOverrides};
use physskin_train::{StepLog, TrainConfig};

use backend::Backend;

#[derive(Parser)]
#[command(
    name = "physskin",
    version,
    about = "Generalisable physics-based animation through a learned neural skinning field"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Make shape datasets.
    Data {
        #[command(subcommand)]
        kind: DataKind,
    },
    /// Pre-train the shape encoder by occupancy reconstruction; writes `runs/<name>/encoder.bpk`.
    Pretrain {
        /// Pre-training config (see configs/pretrain_tiny.toml).
        #[arg(long)]
        config: PathBuf,
        /// Parent directory of the run (overrides run.out_dir; any path).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Compute backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
    },
    /// Train a skinning field from a TOML config; writes `runs/<name>/`.
    Train {
        /// Training config (see configs/skeleton.toml).
        #[arg(long)]
        config: PathBuf,
        /// Parent directory of the run (overrides run.out_dir; any path).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Compute backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
        /// Continue the run from its newest checkpoint (after a crash or a time limit).
        #[arg(long, conflicts_with = "restart")]
        resume: bool,
        /// Discard the run's checkpoints and metrics and start again at step 0.
        #[arg(long)]
        restart: bool,
    },
    /// Evaluate an exported model on meshes never seen in training (PAPER.md §5 metrics).
    Eval {
        /// Exported model (.psk), or a run directory holding model.psk.
        #[arg(long)]
        checkpoint: PathBuf,
        /// A folder of .obj/.ply/.stl meshes, or a manifest.tsv.
        #[arg(long)]
        data: PathBuf,
        /// Only this split of a manifest (e.g. test).
        #[arg(long)]
        split: Option<String>,
        /// Evaluation points per shape (half surface, half interior).
        #[arg(long, default_value_t = 20000)]
        points: usize,
        /// Seed of the points and transforms.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Evaluate at most this many shapes (0 = all).
        #[arg(long, default_value_t = 0)]
        max_shapes: usize,
        /// Write the report as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write each shape's learned W (N × m, before normalisation) and points as .npy.
        #[arg(long)]
        dump_weights: Option<PathBuf>,
        /// Skip the modal measure (the subspace's free-body frequencies against FEM's).
        #[arg(long)]
        no_modal: bool,
        /// Modal measure: polynomial degree of the baked (hybrid) basis.
        #[arg(long, default_value_t = physskin_runtime::DEFAULT_POLYNOMIAL_DEGREE)]
        modal_degree: usize,
        /// Modal measure: cubature points of the bake.
        #[arg(long, default_value_t = 1000)]
        modal_cubature: usize,
        /// Modal measure: at most this many filled FEM cells per shape (its cost).
        #[arg(long, default_value_t = 8000)]
        modal_fem_cells: usize,
        /// Modal measure: Poisson's ratio of both bodies (E and ρ cancel in the ratios).
        #[arg(long, default_value_t = 0.3)]
        modal_poisson: f64,
        /// Compute backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
    },
    /// Export a run's newest checkpoint for the runtime.
    Export {
        /// Run directory (`runs/<name>`).
        run: PathBuf,
        /// Output file (e.g. `runs/<name>/model.psk`).
        #[arg(long)]
        out: PathBuf,
        /// Export the best checkpoint by validation (checkpoints/best), not the newest.
        #[arg(long)]
        best: bool,
    },
    /// Train the full model and each ablation of a config, evaluate them all and print the
    /// paper's ablation table (PAPER.md §5) with the paper's numbers beside ours.
    Ablate {
        /// Training config of the full model (see configs/ablate_tiny.toml).
        #[arg(long)]
        config: PathBuf,
        /// Parent directory of the runs (overrides run.out_dir; any path).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Variants to run (default: all): full, no_normalization, no_oni, no_config,
        /// no_orth, no_smooth.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Shapes to evaluate on: a folder or manifest (default: the config's data
        /// manifest, split test).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Split of a manifest given by --data.
        #[arg(long)]
        split: Option<String>,
        /// Evaluation points per shape.
        #[arg(long, default_value_t = 20000)]
        points: usize,
        /// Compute backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
    },
    /// Simulate a scene; writes one OBJ per frame and frames.csv.
    Simulate {
        /// Scene file (see configs/scenes/).
        scene: PathBuf,
        /// Override the number of frames.
        #[arg(long)]
        frames: Option<usize>,
        /// Override the output directory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the first object's shape with this OBJ file.
        #[arg(long)]
        object: Option<PathBuf>,
        /// Use this exported model for every object.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Inference backend.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
    },
    /// Benchmarks (medians of repeated runs, printed as a Markdown table).
    Bench {
        #[command(subcommand)]
        kind: BenchKind,
    },
    /// What accuracy costs in time: the subspace at each knob setting and coarse FEM against
    /// fine full-space FEM; writes report.md, rows.json and pareto.png.
    Accuracy {
        /// Study config (see configs/accuracy.toml); defaults apply without one.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Study this scene file instead of the config's scenes: any scene with one
        /// deformable object (its model is measured unless --config or --model name others).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Replace the scene's object with this mesh, point cloud or splat file.
        #[arg(long, requires = "scene")]
        object: Option<PathBuf>,
        /// The small variant (a few minutes; the test suite runs it).
        #[arg(long)]
        quick: bool,
        /// Measure this exported model instead of the config's list.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Output directory. Default: `runs/accuracy`, `runs/accuracy/<scene>` with --scene, and a
        /// `quick` folder below either with --quick (the committed reports stay as they are).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write report.md and pareto.png again from this rows.json (no simulation).
        #[arg(long)]
        from_rows: Option<PathBuf>,
        /// Inference backend for the bake.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
    },
    /// Run the whole chain: shapes → training → export → an unseen shape dropped on a floor.
    Demo {
        /// Working directory for the demo's data, run and frames.
        #[arg(long, default_value = "runs/demo")]
        out: PathBuf,
        /// Compute backend for training and inference.
        #[arg(long, value_enum, default_value = "flex")]
        backend: Backend,
        /// Skip data, pre-training and training: simulate with this exported model (the
        /// shipped one is runs/pretrained/model.psk).
        #[arg(long)]
        pretrained: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum BenchKind {
    /// Encoder forward, decoder forward and forward + backward per preset and backend.
    Model {
        /// Presets to time.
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
        /// box-drop: cubature points.
        #[arg(long, default_value_t = 1000)]
        cubature: usize,
        /// Also write the rows as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SimScene {
    Table,
    BoxDrop,
}

#[derive(Subcommand)]
enum DataKind {
    /// Random shapes of 13 families as OBJ files plus manifest.tsv (with train/val/test splits).
    Procedural {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Number of shapes.
        #[arg(long, default_value_t = 20)]
        count: usize,
        /// Random seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Sample every shape of a manifest once into a versioned cache (skips up-to-date files).
    Prepare {
        /// A manifest.tsv with `file` (relative to it) and `split` columns.
        #[arg(long)]
        manifest: PathBuf,
        /// Output directory for `<shape>.samples` and index.tsv.
        #[arg(long)]
        out: PathBuf,
        /// Area-weighted surface samples per shape.
        #[arg(long, default_value_t = 4096)]
        surface_points: usize,
        /// Interior grid cells along the longest side.
        #[arg(long, default_value_t = 32)]
        interior_resolution: usize,
        /// Labelled occupancy queries per shape (for encoder pre-training).
        #[arg(long, default_value_t = 4096)]
        occupancy_points: usize,
    },
    /// Describe a shape file: counts, components, watertightness, bounds, volume, inside test.
    Inspect {
        /// Any supported file (.obj, .ply, .stl, .xyz).
        file: PathBuf,
    },
    /// Writes the hard-case corpus (scenes, meshes, splats, manifest.tsv) that the stability
    /// suite runs; simulate any of them with `physskin simulate DIR/<case>.toml`.
    Hardcases {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Writes a 3D Gaussian Splatting PLY of flat Gaussians on a mesh's surface (a splat
    /// object to simulate without a capture rig).
    Splats {
        /// Mesh to cover (any supported format).
        #[arg(long, conflicts_with = "procedural")]
        mesh: Option<PathBuf>,
        /// Or a procedural family: box, sphere, capsule, torus, plate, blob, …
        #[arg(long)]
        procedural: Option<String>,
        /// Sizes of the procedural shape, m (as in a scene's `procedural.dims`).
        #[arg(long, value_delimiter = ',', default_value = "0.3,0.3,0.3")]
        dims: Vec<f64>,
        /// Number of Gaussians.
        #[arg(long, default_value_t = 3000)]
        count: usize,
        /// Output .ply.
        #[arg(long)]
        out: PathBuf,
        /// Random seed for the surface samples.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// `config`, `m-config` or `sum`, as in `train.combine`.
fn parse_combine(s: &str) -> Result<physskin_train::CombineMode, String> {
    use physskin_train::CombineMode as C;
    [C::ConFIG, C::MConFIG, C::Sum]
        .into_iter()
        .find(|c| c.name() == s)
        .ok_or_else(|| format!("{s:?} is not one of config, m-config, sum"))
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Data { kind: DataKind::Procedural { out, count, seed } } => {
            let paths = physskin_geom::write_procedural_corpus(&out, count, seed)?;
            println!("wrote {} shapes and manifest.tsv to {}", paths.len(), out.display());
        }
        Command::Data {
            kind:
                DataKind::Prepare {
                    manifest,
                    out,
                    surface_points,
                    interior_resolution,
                    occupancy_points,
                },
        } => prepare(&manifest, &out, surface_points, interior_resolution, occupancy_points)?,
        Command::Data { kind: DataKind::Inspect { file } } => {
            print!("{}", physskin_geom::inspect(&file)?)
        }
        Command::Data { kind: DataKind::Hardcases { out } } => {
            let cases = physskin_runtime::write_hard_cases(&out)?;
            for c in &cases {
                println!(
                    "{:<18} {:<10} {}",
                    c.name,
                    match c.expectation {
                        physskin_runtime::Expectation::Stable => "stable",
                        physskin_runtime::Expectation::Refused(_) => "refused",
                    },
                    c.description
                );
            }
            println!(
                "wrote {} cases and manifest.tsv to {} (scenes use {}; pass --model to simulate another)",
                cases.len(),
                out.display(),
                std::path::absolute(physskin_runtime::MODEL_PLACEHOLDER)?.display()
            );
        }
        Command::Data { kind: DataKind::Splats { mesh, procedural, dims, count, out, seed } } => {
            let mesh = match (mesh, procedural) {
                (Some(m), _) => physskin_geom::read_mesh(&m)?,
                (None, Some(kind)) => {
                    let all = physskin_geom::ProceduralKind::ALL;
                    let k = all.iter().find(|k| k.name() == kind).with_context(|| {
                        let names: Vec<&str> = all.iter().map(|k| k.name()).collect();
                        format!("--procedural {kind:?} is not one of {names:?}")
                    })?;
                    anyhow::ensure!(
                        dims.len() == 3 && dims.iter().all(|d| d.is_finite() && *d >= 0.0),
                        "--dims {dims:?}: three sizes in metres"
                    );
                    physskin_geom::ProceduralShape::new(*k, [dims[0], dims[1], dims[2]]).mesh()
                }
                (None, None) => anyhow::bail!("give --mesh FILE or --procedural KIND"),
            };
            anyhow::ensure!(count >= 4, "--count {count}: at least 4 Gaussians");
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
            let s = physskin_geom::sample_surface(&mesh, count, &mut rng);
            let area: f64 = mesh
                .faces
                .iter()
                .map(|f| {
                    let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
                    0.5 * (b - a).cross(&(c - a)).norm()
                })
                .sum();
            let radius = (area / count as f64).sqrt() * 0.6;
            let splats = physskin_geom::GaussianSplats::from_surface(&s.points, &s.normals, radius);
            splats.write(&out)?;
            println!("wrote {count} Gaussians (radius {radius:.4}) to {}", out.display());
        }
        Command::Pretrain { config, out, backend } => {
            let mut cfg = physskin_train::PretrainConfig::from_file(&config)?;
            if let Some(out) = out {
                cfg.run.out_dir = out;
            }
            let device = backend::device(backend)?;
            let summary = physskin_train::pretrain(
                &cfg,
                &device,
                &mut print_pretrain(cfg.pretrain.log_every),
            )?;
            print_pretrain_summary(&summary);
        }
        Command::Train { config, out, backend, resume, restart } => {
            let mut cfg = TrainConfig::from_file(&config)?;
            if let Some(out) = out {
                cfg.run.out_dir = out;
            }
            let device = backend::device(backend)?;
            let start = match (resume, restart) {
                (true, _) => physskin_train::Start::Resume,
                (_, true) => physskin_train::Start::Restart,
                _ => physskin_train::Start::New,
            };
            if resume {
                match physskin_train::latest_checkpoint(&cfg.run_dir()) {
                    Ok((step, dir)) => println!("resuming from step {step} ({})", dir.display()),
                    Err(_) => println!(
                        "no checkpoint yet in {}; starting at step 0",
                        cfg.run_dir().display()
                    ),
                }
            }
            let summary =
                physskin_train::train(&cfg, &device, start, &mut print_step(cfg.train.log_every))?;
            print_train_summary(&summary);
        }
        Command::Eval {
            checkpoint,
            data,
            split,
            points,
            seed,
            max_shapes,
            json,
            dump_weights,
            no_modal,
            modal_degree,
            modal_cubature,
            modal_fem_cells,
            modal_poisson,
            backend,
        } => {
            let device = backend::device(backend)?;
            let defaults = eval::ModalOptions::default();
            anyhow::ensure!(modal_degree <= 4, "--modal-degree {modal_degree} must lie in 0..=4");
            anyhow::ensure!(modal_cubature >= 4, "--modal-cubature must be at least 4");
            anyhow::ensure!(modal_fem_cells >= 8, "--modal-fem-cells must be at least 8");
            let material =
                physskin_sim::Material { poisson_ratio: modal_poisson, ..defaults.material };
            material.check().map_err(|e| anyhow::anyhow!("--modal-poisson: {e}"))?;
            let modal = eval::ModalOptions {
                enabled: !no_modal,
                material,
                bake: physskin_runtime::BakeSettings {
                    polynomial_degree: modal_degree,
                    cubature_points: modal_cubature,
                    ..defaults.bake
                },
                fem_cells: modal_fem_cells,
                ..defaults
            };
            let opts = eval::EvalOptions {
                checkpoint,
                data,
                split,
                points,
                seed,
                json,
                dump_weights,
                max_shapes,
                modal,
            };
            eval::eval(&opts, &device)?;
        }
        Command::Ablate { config, out, only, data, split, points, backend } => {
            let device = backend::device(backend)?;
            ablate::ablate(
                &ablate::AblateOptions { config, out, only, data, split, points },
                &device,
            )?;
        }
        Command::Export { run, out, best } => {
            let device = burn::prelude::Device::flex();
            let header = if best {
                physskin_train::export_best(&run, &out, &device)?
            } else {
                physskin_train::export_run(&run, &out, &device)?
            };
            println!(
                "exported {} (step {}, m = {}) to {}",
                run.display(),
                header.provenance.step,
                header.model.handles(),
                out.display()
            );
        }
        Command::Simulate { scene, frames, out, object, model, backend } => {
            let overrides = SceneOverrides { frames, out, object, model };
            let scene = Scene::from_file_with(&scene, &overrides)?;
            let device = backend::device(backend)?;
            let summary = physskin_runtime::simulate(&scene, &device, &mut print_frame())
                .with_context(|| format!("simulating {}", scene.path.display()))?;
            print_sim_summary(&summary);
            if let Some(f) = &scene.floor
                && summary.initial_min_height < f.height
            {
                eprintln!(
                    "warning: an object started {:.3} m below the floor (height {}); place it with \
                         `anchor = \"bottom_center\"` and `position` in the scene",
                    f.height - summary.initial_min_height,
                    f.height
                );
            }
        }
        Command::Demo { out, backend, pretrained } => {
            demo::run(&out, backend, pretrained.as_deref())?
        }
        Command::Accuracy { config, scene, object, quick, model, out, from_rows, backend } => {
            let out = out.unwrap_or_else(|| {
                let mut dir = PathBuf::from("runs/accuracy");
                if let Some(stem) = scene.as_deref().and_then(Path::file_stem) {
                    dir.push(stem);
                }
                if quick {
                    dir.push("quick");
                }
                dir
            });
            let mut cfg = match &config {
                Some(p) => accuracy::AccuracyConfig::from_file(p)?,
                None => accuracy::AccuracyConfig::default(),
            };
            if let Some(rows) = from_rows {
                accuracy::rewrite(&cfg, &rows, &out)?;
                println!(
                    "wrote {} and {}",
                    out.join("report.md").display(),
                    out.join("pareto.png").display()
                );
                return Ok(());
            }
            // "pretrained/model.psk": the run folder names the model better than the file.
            let label_of = |m: &Path| {
                let name =
                    |p: Option<&std::ffi::OsStr>| p.map(|s| s.to_string_lossy().into_owned());
                match (name(m.parent().and_then(Path::file_name)), name(m.file_name())) {
                    (Some(dir), Some(file)) => format!("{dir}/{file}"),
                    (_, file) => file.unwrap_or_else(|| "model".into()),
                }
            };
            if let Some(m) = model {
                cfg.models = vec![accuracy::ModelEntry { label: label_of(&m), path: m }];
            } else if cfg.models.is_empty() {
                // No model named: a user's scene measures its own, else the demo's.
                let m = match &scene {
                    Some(s) => Scene::from_file(s)?.objects[0].model.clone(),
                    None => PathBuf::from(accuracy::DEFAULT_MODEL),
                };
                cfg.models = vec![accuracy::ModelEntry { label: label_of(&m), path: m }];
            }
            if quick {
                // The small variant keeps the config's models and (briefly) its per-object
                // baseline.
                let per_object =
                    cfg.per_object.map(|p| accuracy::PerObject { steps: p.steps.min(20), ..p });
                cfg = accuracy::AccuracyConfig {
                    per_object,
                    truth_tolerance: cfg.truth_tolerance,
                    scene_truth_cells: cfg.scene_truth_cells,
                    ..accuracy::AccuracyConfig::quick(cfg.models)
                };
            }
            if let Some(s) = scene {
                cfg.scenes = vec![accuracy::SceneEntry::File(s)];
            }
            cfg.object = object;
            let device = backend::device(backend)?;
            let t0 = std::time::Instant::now();
            accuracy::run(&cfg, &out, &device, &mut |line| println!("{line}"))?;
            println!(
                "wrote {} and {} in {:.0} s",
                out.join("report.md").display(),
                out.join("rows.json").display(),
                t0.elapsed().as_secs_f64()
            );
        }
        Command::Bench { kind: BenchKind::Model { presets, backends, points, runs } } => {
            anyhow::ensure!(runs >= 1, "--runs must be at least 1");
            bench::model(&presets, &backends, &points, runs)?
        }
        Command::Bench { kind: BenchKind::Bake { model, vertices, cubature, backend, runs } } => {
            bench::bake_bench(&bench::BakeBenchOptions {
                model,
                vertices,
                cubature,
                backend,
                runs,
            })?
        }
        Command::Bench {
            kind: BenchKind::TrainStep { presets, backends, transforms, points, runs, combine },
        } => bench::train_step(&bench::TrainStepOptions {
            presets,
            backends,
            transforms,
            points,
            runs,
            combine,
        })?,
        Command::Bench {
            kind: BenchKind::Kernels { handles, cubature, vertices, runs, json, baseline },
        } => {
            let opts = bench::KernelOptions { handles, cubature, vertices, runs, json, baseline };
            bench::kernels(&opts)?;
        }
        Command::Bench {
            kind: BenchKind::Sim { scene, steps, lattice, handles, cubature, json },
        } => match scene {
            SimScene::Table => bench::sim(&bench::SimBenchOptions { steps, json })?,
            SimScene::BoxDrop => {
                let opts =
                    bench::BoxDropOptions { frames: steps, lattice, handles, cubature, json };
                bench::box_drop(&opts)?;
            }
        },
    }
    Ok(())
}

fn prepare(
    manifest: &std::path::Path,
    out: &std::path::Path,
    surface_points: usize,
    interior_resolution: usize,
    occupancy_points: usize,
) -> Result<()> {
    anyhow::ensure!(
        surface_points > 0 && interior_resolution >= 4,
        "--surface-points must be ≥ 1 and --interior-resolution ≥ 4"
    );
    let config = physskin_geom::PrepareConfig {
        sampling: physskin_geom::SamplingConfig {
            surface_points,
            interior_resolution,
            ..Default::default()
        },
        occupancy_points,
        ..Default::default()
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} shapes · {elapsed} elapsed · eta {eta} · {msg}",
        )
        .expect("valid template"),
    );
    let start = std::time::Instant::now();
    let entries = physskin_geom::prepare_corpus(manifest, out, &config, &|done, total, name| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(name.to_string());
    })?;
    bar.finish_and_clear();
    let count = |s: &str| entries.iter().filter(|e| e.status == s).count();
    let failed: Vec<_> = entries.iter().filter(|e| e.output.is_none()).collect();
    let mut times: Vec<f64> =
        entries.iter().filter(|e| e.status == "prepared").map(|e| e.ms).collect();
    times.sort_by(f64::total_cmp);
    println!(
        "{} prepared, {} up to date, {} failed in {:.1} s (median {:.0} ms per prepared shape); index: {}",
        count("prepared"),
        count("up to date"),
        failed.len(),
        start.elapsed().as_secs_f64(),
        times.get(times.len() / 2).copied().unwrap_or(0.0),
        out.join("index.tsv").display()
    );
    for e in &failed {
        eprintln!("failed: {}", e.status);
    }
    let dropped: usize = entries.iter().map(|e| e.degenerate_faces).sum();
    if dropped > 0 {
        eprintln!(
            "warning: {dropped} degenerate (zero-area) faces were dropped; see the last column of index.tsv"
        );
    }
    Ok(())
}

/// A progress printer for pre-training.
pub(crate) fn print_pretrain(every: usize) -> impl FnMut(&physskin_train::PretrainLog) {
    let start = std::time::Instant::now();
    move |s| {
        if s.steps_done % every == 0 || s.steps_done == s.total_steps || s.validation_iou.is_some()
        {
            let elapsed = start.elapsed().as_secs_f64();
            let eta = elapsed / s.steps_done as f64 * (s.total_steps - s.steps_done) as f64;
            let iou = s.validation_iou.map_or(String::new(), |v| {
                format!(" | val IoU: volume {:.3}, all {:.3}", v.volume, v.all)
            });
            println!(
                "pretrain {:>5}/{} | BCE {:.4} | acc {:.3}{iou} | {:.0} ms/step | eta {:.0} s",
                s.steps_done, s.total_steps, s.bce, s.accuracy, s.step_ms, eta
            );
        }
    }
}

pub(crate) fn print_pretrain_summary(s: &physskin_train::PretrainSummary) {
    println!(
        "pre-trained {} steps in {:.0} s; validation IoU over {} shapes: volume {:.3} (uniform \
         queries), all queries {:.3}, near-surface {:.3}; training shapes: volume {:.3}, all \
         {:.3}; encoder {}",
        s.steps_done,
        s.seconds,
        s.per_shape.len(),
        s.validation_iou.volume,
        s.validation_iou.all,
        s.validation_iou.near_surface,
        s.train_iou.volume,
        s.train_iou.all,
        s.encoder.display()
    );
}

/// Training progress: an indicatif bar (ETA, current losses) on a terminal, and one line
/// every `every` steps plus one per validation pass, printed above the bar (or plainly
/// when the output is not a terminal, where indicatif draws nothing).
pub(crate) fn print_step(every: usize) -> impl FnMut(&StepLog) {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} steps [{elapsed_precise} < {eta_precise}] {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    let mut first = None;
    let say = move |bar: &indicatif::ProgressBar, line: String| {
        if bar.is_hidden() { println!("{line}") } else { bar.println(line) }
    };
    move |s: &StepLog| {
        // A resumed run starts counting where its checkpoint left off.
        let first = *first.get_or_insert(s.steps_done - 1);
        if bar.length() != Some(s.total_steps as u64) {
            bar.set_length(s.total_steps as u64);
            bar.reset_eta();
        }
        bar.set_position(s.steps_done as u64);
        let losses = format!(
            "elastic {:.3e} | orth {:.3e} | smooth {:.3e} | min cos {:+.3}",
            s.elastic,
            s.orthogonality,
            s.smoothness,
            s.conflict.min_cosine()
        );
        bar.set_message(losses.clone());
        if s.steps_done.is_multiple_of(every)
            || s.steps_done == s.total_steps
            || s.steps_done == first + 1
        {
            let elapsed = start.elapsed().as_secs_f64();
            let per_step = elapsed / (s.steps_done - first) as f64;
            let eta = per_step * (s.total_steps - s.steps_done) as f64;
            say(
                &bar,
                format!(
                    "step {:>5}/{} | {losses} | lr {:.2e} | {:.0} ms/step | eta {:.0} s",
                    s.steps_done, s.total_steps, s.lr, s.step_ms, eta
                ),
            );
        }
        if let Some(v) = &s.validation {
            say(
                &bar,
                format!(
                    "validation at step {}: loss {:.4e} | Ω_orth [×1e-2] {:.4} | κ_log {:.4} | H_spec {:.4} ({} shapes)",
                    s.steps_done,
                    v.mean_loss,
                    100.0 * v.mean_omega,
                    v.mean_kappa_log,
                    v.mean_h_spec,
                    v.per_shape.len()
                ),
            );
        }
        if s.steps_done == s.total_steps {
            bar.finish_and_clear();
        }
    }
}

pub(crate) fn print_train_summary(s: &physskin_train::TrainSummary) {
    println!(
        "trained {} steps ({} ms/step median){}; checkpoint {}",
        s.steps_done,
        s.median_step_ms.round(),
        if s.stopped_by_time_limit { ", stopped by train.time_limit_s" } else { "" },
        s.last_checkpoint.display()
    );
    if let Some((b, dir)) = &s.best {
        println!(
            "best checkpoint: step {} ({} {:.4e}), {}",
            b.steps_done,
            b.metric,
            b.value,
            dir.display()
        );
    }
    for (name, m) in &s.validation {
        println!(
            "validation {name}: Ω_orth {:.4} κ_log {:.4} H_spec {:.4} (N = {})",
            m.omega, m.kappa_log, m.h_spec, m.points
        );
    }
}

/// A progress bar over the scene's frames (ETA, Newton iterations, lowest point); steps
/// that did not converge are printed above it.
pub(crate) fn print_frame() -> impl FnMut(&physskin_runtime::FrameLog) {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} frames [{elapsed_precise} < {eta_precise}] {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    move |f| {
        bar.set_length(f.frames as u64);
        bar.set_position(f.frame as u64);
        bar.set_message(format!(
            "{} | {} it | lowest {:+.4} m | {:.1} ms",
            f.object, f.iterations, f.min_height, f.step_ms
        ));
        if matches!(f.status, physskin_sim::StepStatus::RolledBack(_)) {
            bar.println(format!("frame {} {}: {:?}", f.frame, f.object, f.status));
        }
        if f.frame == f.frames {
            bar.finish();
        }
    }
}

pub(crate) fn print_sim_summary(s: &physskin_runtime::SimulationSummary) {
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    for (name, ms) in &s.bake_ms {
        println!("baked {name} in {:.0} ms", ms);
    }
    println!(
        "simulated {} frames ({:.1} ms/step median, {} rolled back, {} contact queries); lowest point {:+.4} m (start {:+.4} m); {} frame files + frames.csv in {}",
        s.frames,
        s.median_step_ms,
        s.rolled_back,
        s.contact_queries,
        s.min_height,
        s.initial_min_height,
        s.frame_files,
        s.out_dir.display()
    );
    if s.max_pin_error > 0.0 {
        println!(
            "pinned points stayed within {:.2e} m of their targets ({:.3} % of the size)",
            s.max_pin_error,
            100.0 * s.max_pin_error / s.size.max(1e-12)
        );
    }
    for f in &s.animation_files {
        println!("wrote {}", f.display());
    }
}
