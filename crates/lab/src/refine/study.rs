//! `physskin refine-study`: what test-time refinement buys per second. For every shape,
//! the generalising model after 0 s (one pass) and after each budget of `refine`, and the
//! per-object Simplicits baseline trained from scratch on the shape for the same budgets
//! (its own recipe, `configs/simplicits.toml`), each evaluated as `physskin eval` does
//! (20,000 points, the modal measure against FEM, whose reference is computed once per
//! shape). Writes `report.md`, `rows.json` and
//! `curves.png` (each metric against wall time, one line per start).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use burn::prelude::*;
use serde::Serialize;

use super::{RefineOptions, refine};
use physskin_geom::TriMesh;
use physskin_runtime::LoadedModel;

use crate::eval::{EvalOptions, FemReference, ModalOptions, eval, evaluate_against};
use crate::{Progress, Silent};

/// What the study runs.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// The generalising model.
    pub model: PathBuf,
    /// The shapes (each a mesh file).
    pub shapes: Vec<PathBuf>,
    /// Wall-time budgets, seconds (each > 0), for both starts.
    pub budgets: Vec<f64>,
    /// The per-object baseline's training config (its `data.shape` and time limit are
    /// replaced per shape and budget).
    pub scratch: PathBuf,
    /// Refinement's learning rate.
    pub lr: f64,
    /// Refine with L_modal ([`super::RefineOptions::modal`]).
    pub modal: bool,
    /// L_modal's spectral fields ([`super::RefineOptions::modal_spectral`]).
    pub modal_spectral: usize,
    /// Report, rows, plot and every run go here.
    pub out: PathBuf,
}

/// One evaluated model.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct StudyRow {
    /// Shape file stem.
    pub shape: String,
    /// "generalising + refine" or "per-object from scratch".
    pub start: String,
    /// The budget asked for, seconds (0: the generalising model's one pass).
    pub budget_s: f64,
    /// Optimiser steps taken in it.
    pub steps: usize,
    /// Wall time of the training run, load to export, seconds.
    pub wall_s: f64,
    /// Ω_orth × 1e-2.
    pub omega_orth_e2: f64,
    /// κ_log.
    pub kappa_log: f64,
    /// H_spec.
    pub h_spec: f64,
    /// The modal measure's f1 ratio (subspace / FEM) with the runtime's default basis (the
    /// learned columns + degree-2 monomials + the spectral columns; without them before
    /// they became the default); NaN (null in rows.json) where FEM failed.
    #[serde(deserialize_with = "null_as_nan")]
    pub modal_ratio_f1: f64,
    /// The same with the learned columns alone (no monomials, no spectral columns): what
    /// the fields themselves ring like.
    #[serde(deserialize_with = "null_as_nan")]
    pub modal_ratio_f1_learned: f64,
}

/// JSON has no NaN: serde_json writes it as null, and this reads null back as NaN.
fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The starts' labels, in plot order.
pub const GENERALISING: &str = "generalising + refine";
/// The generalising start refined with L_modal (`--modal`).
pub const GENERALISING_MODAL: &str = "generalising + refine with L_modal";
/// The per-object baseline's label.
pub const SCRATCH: &str = "per-object from scratch";

/// Runs the study; returns its rows.
pub fn study(
    opts: &StudyOptions,
    device: &Device,
    progress: &dyn Progress,
) -> Result<Vec<StudyRow>> {
    anyhow::ensure!(!opts.shapes.is_empty(), "no shapes to refine on");
    for b in &opts.budgets {
        anyhow::ensure!(
            b.is_finite() && *b > 0.0,
            "--budgets: {b} is not a positive number of seconds"
        );
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let mut rows = Vec::new();
    for path in &opts.shapes {
        let shape = StudyShape::new(path)?;
        let start = if opts.modal { GENERALISING_MODAL } else { GENERALISING };
        let one_pass = Trained { start, budget_s: 0.0, steps: 0, wall_s: 0.0 };
        rows.push(evaluate(&opts.model, &shape, one_pass, device)?);
        for &budget in &opts.budgets {
            let r = RefineOptions {
                model: opts.model.clone(),
                shape: path.clone(),
                seconds: budget,
                out: opts.out.join("runs"),
                name: Some(format!("{}_refine_{budget}s", shape.stem)),
                lr: opts.lr,
                modal: opts.modal,
                modal_spectral: opts.modal_spectral,
            };
            let done = refine(&r, device, &Silent)?;
            let (steps, wall_s) = (done.train.steps_done, done.total_s);
            let refined = Trained { start, budget_s: budget, steps, wall_s };
            rows.push(evaluate(&done.model, &shape, refined, device)?);
            let (model, steps, wall_s) = scratch(opts, path, &shape.stem, budget, device)?;
            let trained = Trained { start: SCRATCH, budget_s: budget, steps, wall_s };
            rows.push(evaluate(&model, &shape, trained, device)?);
            progress.trained(&done.train);
        }
    }
    std::fs::write(opts.out.join("rows.json"), serde_json::to_string_pretty(&rows)?)?;
    write_report(opts, &rows)?;
    Ok(rows)
}

/// Writes `report.md` and `curves.png` of `rows` into `opts.out`.
pub fn write_report(opts: &StudyOptions, rows: &[StudyRow]) -> Result<()> {
    std::fs::write(opts.out.join("report.md"), report(opts, rows))?;
    super::plot::write(rows, &opts.out.join("curves.png"))
}

/// The rows of an earlier study in `out` (its `rows.json`), to redraw its report.
pub fn read_rows(out: &Path) -> Result<Vec<StudyRow>> {
    let path = out.join("rows.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {} (run the study first)", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{} is not a study's rows.json", path.display()))
}

/// The per-object baseline trained from scratch on `shape` for `budget` seconds.
fn scratch(
    opts: &StudyOptions,
    shape: &Path,
    stem: &str,
    budget: f64,
    device: &Device,
) -> Result<(PathBuf, usize, f64)> {
    let start = Instant::now();
    let mut cfg = physskin_train::TrainConfig::from_file(&opts.scratch)?;
    cfg.data.shape = std::path::absolute(shape)?;
    cfg.train.time_limit_s = budget;
    cfg.run.name = format!("{stem}_scratch_{budget}s");
    cfg.run.out_dir = opts.out.join("runs");
    let summary = physskin_train::train(&cfg, device, physskin_train::Start::Restart, &mut |_| {})?;
    let model = cfg.run_dir().join("model.psk");
    physskin_train::export_run(&cfg.run_dir(), &model, device)?;
    Ok((model, summary.steps_done, start.elapsed().as_secs_f64()))
}

/// One shape of the study, with its FEM reference computed once for every model and basis
/// measured on it (`None` where FEM gives none; `eval` reports such a shape's modal
/// measure as failed too).
struct StudyShape {
    path: PathBuf,
    stem: String,
    mesh: TriMesh,
    reference: Option<FemReference>,
}

impl StudyShape {
    fn new(path: &Path) -> Result<StudyShape> {
        let mesh = physskin_geom::read_mesh(path)?;
        let reference = FemReference::of(&mesh, &ModalOptions::default()).ok();
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Ok(StudyShape { path: path.to_path_buf(), stem, mesh, reference })
    }
}

/// How a measured model came about.
struct Trained<'a> {
    start: &'a str,
    budget_s: f64,
    steps: usize,
    wall_s: f64,
}

/// The row of `model` on `shape`: `eval`'s metrics, and the modal f1 ratio with the
/// runtime's basis and with the learned columns alone, against the shape's reference.
fn evaluate(
    model: &Path,
    shape: &StudyShape,
    trained: Trained,
    device: &Device,
) -> Result<StudyRow> {
    let options = EvalOptions {
        checkpoint: model.to_path_buf(),
        data: shape.path.clone(),
        split: None,
        points: 20_000,
        seed: 0,
        json: None,
        dump_weights: None,
        max_shapes: 0,
        modal: ModalOptions { enabled: false, ..ModalOptions::default() },
        handles: None,
    };
    let report = eval(&options, device)?;
    anyhow::ensure!(
        report.mean.shapes == 1,
        "{}: the evaluation failed: {:?}",
        shape.path.display(),
        report.failed
    );
    let m = report.mean;
    let loaded = LoadedModel::load(model, device)?;
    let ratio_f1 = |degree: usize, spectral: usize| {
        let Some(reference) = &shape.reference else { return f64::NAN };
        let mut modal = ModalOptions::default();
        modal.bake.polynomial_degree = degree;
        modal.bake.spectral_columns = spectral;
        evaluate_against(&loaded, &shape.mesh, &shape.path, &modal, reference)
            .map_or(f64::NAN, |e| e.ratio_f1)
    };
    Ok(StudyRow {
        shape: shape.stem.clone(),
        start: trained.start.into(),
        budget_s: trained.budget_s,
        steps: trained.steps,
        wall_s: trained.wall_s,
        omega_orth_e2: m.scores.omega_orth_e2,
        kappa_log: m.scores.kappa_log,
        h_spec: m.scores.h_spec,
        modal_ratio_f1: ratio_f1(
            physskin_runtime::DEFAULT_POLYNOMIAL_DEGREE,
            physskin_runtime::DEFAULT_SPECTRAL_COLUMNS,
        ),
        modal_ratio_f1_learned: ratio_f1(0, 0),
    })
}

/// The Markdown table: every row, then the means per start and budget.
fn report(opts: &StudyOptions, rows: &[StudyRow]) -> String {
    let mut s = format!(
        "# Test-time refinement against per-object training\n\nModel `{}`, per-object recipe `{}`, refine lr {:e}{}; {} shapes; budgets {:?} s. \
         Metrics at 20,000 points (PAPER.md §5); modal f1 ratio against FEM (1000 cubature points) with the runtime's basis (degree-{} monomials, {} spectral columns) and with the learned columns alone.\n\n",
        opts.model.display(),
        opts.scratch.display(),
        opts.lr,
        if opts.modal { " with L_modal (`--modal`)" } else { "" },
        {
            let mut names: Vec<&str> = rows.iter().map(|r| r.shape.as_str()).collect();
            names.dedup();
            names.len()
        },
        opts.budgets,
        physskin_runtime::DEFAULT_POLYNOMIAL_DEGREE,
        physskin_runtime::DEFAULT_SPECTRAL_COLUMNS,
    );
    s.push_str("| shape | start | budget s | steps | wall s | Ω_orth [×1e-2] | κ_log | H_spec | modal f1 | modal f1, learned alone |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.1} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} |\n",
            r.shape,
            r.start,
            r.budget_s,
            r.steps,
            r.wall_s,
            r.omega_orth_e2,
            r.kappa_log,
            r.h_spec,
            r.modal_ratio_f1,
            r.modal_ratio_f1_learned
        ));
    }
    s.push_str("\n## Means over the shapes\n\n| start | budget s | Ω_orth [×1e-2] | κ_log | H_spec | modal f1 (shapes with FEM) | modal f1, learned alone |\n|---|---|---|---|---|---|---|\n");
    for (start, budget) in means_keys(rows) {
        let here: Vec<&StudyRow> =
            rows.iter().filter(|r| r.start == start && r.budget_s == budget).collect();
        let mean = |f: fn(&StudyRow) -> f64| {
            let v: Vec<f64> = here.iter().map(|r| f(r)).filter(|v| v.is_finite()).collect();
            (v.iter().sum::<f64>() / v.len().max(1) as f64, v.len())
        };
        let (f1, n) = mean(|r| r.modal_ratio_f1);
        s.push_str(&format!(
            "| {start} | {budget} | {:.4} | {:.4} | {:.4} | {f1:.3} ({n}) | {:.3} |\n",
            mean(|r| r.omega_orth_e2).0,
            mean(|r| r.kappa_log).0,
            mean(|r| r.h_spec).0,
            mean(|r| r.modal_ratio_f1_learned).0
        ));
    }
    s
}

/// The (start, budget) pairs of `rows`, in first-seen order.
pub(super) fn means_keys(rows: &[StudyRow]) -> Vec<(String, f64)> {
    let mut keys: Vec<(String, f64)> = Vec::new();
    for r in rows {
        if !keys.iter().any(|(s, b)| *s == r.start && *b == r.budget_s) {
            keys.push((r.start.clone(), r.budget_s));
        }
    }
    keys
}
