//! `physskin ablate`: the full model and each ablation of PAPER.md §5 trained from one
//! config (same data, seed and steps), each exported (best checkpoint) and evaluated with
//! `physskin eval`'s protocol on shapes none of them trained on; the table in the paper's
//! format with the paper's RigNet numbers beside ours. Runs are resumed, so an interrupted
//! ablation continues and a finished variant is not trained again.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::prelude::*;
use physskin_train::{CombineMode, Start, TrainConfig};

use crate::eval::{EvalOptions, EvalReport, ModalOptions, eval};

/// What to run.
#[derive(Debug, Clone)]
pub struct AblateOptions {
    /// Training config of the full model.
    pub config: PathBuf,
    /// Parent folder of the runs (overrides run.out_dir).
    pub out: Option<PathBuf>,
    /// Variants to run (empty: all).
    pub only: Vec<String>,
    /// Shapes to evaluate on (default: the config's manifest, split test).
    pub data: Option<PathBuf>,
    /// Split of `data`'s manifest.
    pub split: Option<String>,
    /// Evaluation points per shape.
    pub points: usize,
}

/// The variants: name, the paper's row label, its RigNet numbers (Ω ×1e-2, κ_log, H_spec;
/// PAPER.md §5) and the switch.
type Switch = fn(&mut TrainConfig);
const VARIANTS: [(&str, &str, [f64; 3], Switch); 6] = [
    ("full", "Full", [0.0033, 1.0453, 0.9999], |_| {}),
    ("no_normalization", "w/o normalisation", [6.5533, 8.5492, 0.8113], |c| {
        c.loss.normalize_columns = false
    }),
    ("no_oni", "w/o ONI", [0.0081, 1.0844, 0.9997], |c| c.model.decoder.oni = false),
    ("no_config", "w/o ConFIG", [8.9247, 11.8595, 0.7594], |c| c.train.combine = CombineMode::Sum),
    ("no_orth", "w/o L_orth", [100.0, 29.18, f64::NAN], |c| c.loss.orth_loss = false),
    ("no_smooth", "w/o L_smooth", [0.0050, 1.0567, 0.9998], |c| c.loss.smooth_loss = false),
];

/// Trains, exports and evaluates every selected variant; prints and writes the table.
pub fn ablate(opts: &AblateOptions, device: &Device, progress: &dyn crate::Progress) -> Result<()> {
    let mut base = TrainConfig::from_file(&opts.config)?;
    if let Some(out) = &opts.out {
        base.run.out_dir = out.clone();
    }
    for name in &opts.only {
        anyhow::ensure!(
            VARIANTS.iter().any(|v| v.0 == name),
            "--only {name:?}: known variants are {}",
            VARIANTS.map(|v| v.0).join(", ")
        );
    }
    let (data, split) = match (&opts.data, &opts.split) {
        (Some(d), s) => (d.clone(), s.clone()),
        (None, _) => {
            let manifest = base.data.dir.join("manifest.tsv");
            anyhow::ensure!(
                manifest.is_file(),
                "no --data given and {} does not exist; pass --data with shapes none of the runs trained on",
                manifest.display()
            );
            anyhow::ensure!(
                base.data.manifest_split,
                "no --data given: the default (the manifest's test split) is unseen only with data.manifest_split = true in {}",
                opts.config.display()
            );
            (manifest, Some("test".to_string()))
        }
    };
    let mut rows: Vec<(&str, &str, [f64; 3], EvalReport, f64)> = Vec::new();
    for (name, label, paper, switch) in VARIANTS {
        if !opts.only.is_empty() && !opts.only.iter().any(|o| o == name) {
            continue;
        }
        let mut cfg = base.clone();
        cfg.run.name = format!("{}_{name}", base.run.name);
        switch(&mut cfg);
        println!("== {label}: training {} ==", cfg.run_dir().display());
        let summary = physskin_train::train(
            &cfg,
            device,
            Start::Resume,
            &mut progress.train(cfg.train.log_every),
        )?;
        let model = cfg.run_dir().join("model.psk");
        let exported = match physskin_train::export_best(&cfg.run_dir(), &model, &Device::flex()) {
            Ok(h) => h,
            Err(_) => physskin_train::export_run(&cfg.run_dir(), &model, &Device::flex())?,
        };
        println!("exported step {} to {}", exported.provenance.step, model.display());
        let report = eval(
            &EvalOptions {
                checkpoint: model,
                data: data.clone(),
                split: split.clone(),
                points: opts.points,
                seed: 0,
                json: Some(cfg.run_dir().join("eval.json")),
                dump_weights: None,
                // The table is the paper's metrics; `physskin eval` adds the modal measure.
                modal: ModalOptions { enabled: false, ..ModalOptions::default() },
                max_shapes: 0,
                handles: None,
            },
            device,
        )?;
        rows.push((name, label, paper, report, summary.median_step_ms));
    }
    let mut md = format!(
        "Ablations of `{}` ({} steps each, seed {}), evaluated on {}{} at {} points per shape; \
         ours: mean over the shapes; paper: RigNet test set (PAPER.md §5).\n\n\
         | variant | Ω_orth [×1e-2] | κ_log | H_spec | paper Ω_orth [×1e-2] | paper κ_log | paper H_spec | shapes | ms/step |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        opts.config.display(),
        base.train.steps,
        base.run.seed,
        data.display(),
        split.as_ref().map_or(String::new(), |s| format!(" (split {s})")),
        opts.points
    );
    for (_, label, paper, report, ms) in &rows {
        let m = &report.mean.scores;
        writeln!(
            md,
            "| {label} | {:.4} | {:.4} | {:.4} | {} | {} | {} | {} | {:.0} |",
            m.omega_orth_e2,
            m.kappa_log,
            m.h_spec,
            paper[0],
            paper[1],
            if paper[2].is_nan() { "NaN".into() } else { paper[2].to_string() },
            report.mean.shapes,
            ms
        )?;
    }
    println!("\n{md}");
    let path = base.run.out_dir.join(format!("{}_ablation.md", base.run.name));
    std::fs::write(&path, &md).with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}
