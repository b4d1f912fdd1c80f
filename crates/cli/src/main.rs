//! `physskin`: procedural data, training, export, simulation and the end-to-end demo.
//!
//! The binary only parses flags, builds the device and prints: each subcommand's flags and
//! call live in `commands/`, the printers in `progress.rs`, and the work in the libraries
//! (`physskin-lab` for the tools, the pipeline crates for the rest).

mod args;
mod commands;
mod progress;
mod ranks;

use clap::{Parser, Subcommand};

use commands::{
    ablate::AblateArgs,
    accuracy::AccuracyArgs,
    bench::BenchKind,
    data::DataKind,
    demo::DemoArgs,
    eval::EvalArgs,
    export::ExportArgs,
    pretrain::PretrainArgs,
    refine::{RefineArgs, RefineStudyArgs},
    simulate::SimulateArgs,
    train::TrainArgs,
};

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
    Pretrain(PretrainArgs),
    /// Train a skinning field from a TOML config; writes `runs/<name>/`.
    Train(TrainArgs),
    /// Evaluate an exported model on meshes never seen in training (PAPER.md §5 metrics).
    Eval(EvalArgs),
    /// Export a run's newest checkpoint for the runtime.
    Export(ExportArgs),
    /// Fine-tune a generalising model on one new shape for a time budget (test-time
    /// refinement); exports a model for that shape.
    Refine(RefineArgs),
    /// Test-time refinement against per-object training from scratch, per wall-time budget:
    /// writes report.md, rows.json and curves.png.
    RefineStudy(RefineStudyArgs),
    /// Train the full model and each ablation of a config, evaluate them all and print the
    /// paper's ablation table (PAPER.md §5) with the paper's numbers beside ours.
    Ablate(AblateArgs),
    /// Simulate a scene; writes one OBJ per frame and frames.csv.
    Simulate(SimulateArgs),
    /// Benchmarks (medians of repeated runs, printed as a Markdown table).
    Bench {
        #[command(subcommand)]
        kind: BenchKind,
    },
    /// What accuracy costs in time: the subspace at each knob setting and coarse FEM against
    /// fine full-space FEM; writes report.md, rows.json and pareto.png.
    Accuracy(AccuracyArgs),
    /// Run the whole chain: shapes → training → export → an unseen shape dropped on a floor.
    Demo(DemoArgs),
}

fn main() {
    let result = match Cli::parse().command {
        Command::Data { kind } => commands::data::run(kind),
        Command::Pretrain(args) => commands::pretrain::run(args),
        Command::Train(args) => commands::train::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Export(args) => commands::export::run(args),
        Command::Refine(args) => commands::refine::run(args),
        Command::RefineStudy(args) => commands::refine::run_study(args),
        Command::Ablate(args) => commands::ablate::run(args),
        Command::Simulate(args) => commands::simulate::run(args),
        Command::Bench { kind } => commands::bench::run(kind),
        Command::Accuracy(args) => commands::accuracy::run(args),
        Command::Demo(args) => commands::demo::run(args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
