//! `physskin accuracy`: what accuracy costs in time. Each scene (any scene file with one
//! deformable object: the built-in ones under `configs/scenes/accuracy/`, or a user's own
//! with `--scene`) is simulated by the learned subspace and by the full-space FEM reference
//! (`physskin-fem`) at coarse and fine tet resolutions; the finest FEM, extrapolated, is
//! the ground truth, checked for convergence between its two resolutions. The subspace runs once per basis
//! (every model m, with each polynomial degree of the hybrid basis, and the
//! polynomial-only and per-object bases), once per way pins enter (clamps in the basis or
//! penalty springs), and one solver knob at a time from the baseline (cubature points,
//! Newton iterations and tolerance, fast vs full Newton, time step, the clamp's ramp).
//! Error = relative L2 of the surface displacement at matched times, over the object's own
//! surface vertices (FEM positions interpolated in their tets); cost = median ms per step.
//!
//! Writes `report.md` (tables and what each knob buys), `rows.json` and `pareto.png`
//! (error vs ms/step, one panel per scene, each method's Pareto front) to the output
//! directory.

use std::path::{Path, PathBuf};

mod config;
mod plot;
mod report;
mod request;
mod rows;
mod runs;
mod scene;

use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::prelude::Device;
use physskin_runtime::Scene;
use physskin_sim::{NewtonMode, RampShape};

pub use config::{AccuracyConfig, DEFAULT_MODEL, ModelEntry, PerObject, SceneEntry};
pub use request::{StudyRequest, model_label};
pub use rows::Row;
use rows::Sink;
use runs::{
    Reference, Run, extrapolated, fem_run, fem_static, per_object_model, subspace_run,
    truth_partner,
};
use scene::{PIN_STIFFNESS, StudyScene};

/// Interior grid cells along the longest side at bake time: fine enough that even the thin
/// beam has more interior samples than the largest cubature count (else the count is
/// capped and the cubature rows would all measure the same bake).
const INTERIOR_RESOLUTION: usize = 64;

/// The solver and bake settings of one subspace row.
#[derive(Debug, Clone, PartialEq)]
struct Knobs {
    cubature: usize,
    moments: usize,
    newton: usize,
    dt: f64,
    mode: &'static str,
    tolerance: f64,
    degree: usize,
    /// Spectral columns (`bake.spectral_columns`).
    spectral: usize,
    /// False for the polynomial-only basis.
    learned: bool,
    pins: String,
    ramp: f64,
    ramp_shape: String,
}

impl Knobs {
    /// `study`'s scene with `model` at these settings: the study's knobs replace the
    /// scene's `[solver]` and `[bake]` values they name, and every pin enters as `self.pins`.
    /// The study's scene at these knobs, with `model` keeping its first `handles` learned
    /// columns (a nested model's prefix; `None`: all). Every run takes its scene from here,
    /// so none can drop a basis's handles.
    fn scene_for(&self, study: &StudyScene, model: &Path, handles: Option<usize>) -> Scene {
        let mut scene = study.scene.clone();
        scene.output.formats.clear();
        let s = &mut scene.solver;
        s.dt = self.dt;
        s.max_newton_iterations = self.newton;
        s.tolerance = self.tolerance;
        s.mode = match (self.mode, s.mode) {
            // Fast Newton keeps the scene's refresh interval where the scene runs fast.
            ("fast", NewtonMode::Fast { refresh_every }) => NewtonMode::Fast { refresh_every },
            ("fast", NewtonMode::Full) => NewtonMode::Fast { refresh_every: 0 },
            _ => NewtonMode::Full,
        };
        let b = &mut scene.bake;
        b.cubature_points = self.cubature;
        b.cubature_moments = self.moments;
        b.interior_resolution = INTERIOR_RESOLUTION;
        b.polynomial_degree = self.degree;
        b.spectral_columns = self.spectral;
        b.learned_columns = self.learned;
        b.clamp_ramp.length = self.ramp;
        b.clamp_ramp.shape =
            if self.ramp_shape == "linear" { RampShape::Linear } else { RampShape::Smooth };
        scene.objects[0].model = model.to_path_buf();
        scene.objects[0].handles = handles;
        for p in &mut scene.pins {
            match self.pins.as_str() {
                "clamp" => {
                    p.kind = "clamp".into();
                    p.stiffness = None;
                }
                "spring" => {
                    p.stiffness = Some(if p.is_spring() {
                        p.stiffness.unwrap_or(PIN_STIFFNESS)
                    } else {
                        PIN_STIFFNESS
                    });
                    p.kind = "spring".into();
                }
                _ => {}
            }
        }
        scene
    }
}

/// A basis of the grid: how the row is labelled, which model it bakes with, and whether its
/// learned columns are kept.
struct Basis {
    method: &'static str,
    label: String,
    model: PathBuf,
    /// The learned columns kept (a nested model's prefix); `None`: all.
    handles: Option<usize>,
    learned: bool,
    /// The degrees this basis is measured at.
    degrees: Vec<usize>,
}

/// Runs the study; `progress` gets one line per row.
pub fn run(
    config: &AccuracyConfig,
    out: &Path,
    device: &Device,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Row>> {
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    // The rows' scenes are built in code; their model paths must not depend on a folder.
    let mut config = config.clone();
    for m in &mut config.models {
        m.path = std::path::absolute(&m.path)?;
    }
    let Some(first) = config.models.first().cloned() else {
        bail!("models is empty: list at least one exported model");
    };
    if !first.path.is_file() {
        bail!(
            "{}: the baseline model is missing; run `physskin demo` (or export a model) first",
            first.path.display()
        );
    }
    config.models.retain(|m| {
        let ok = m.path.is_file();
        if !ok {
            progress(&format!(
                "skipping {} ({} is missing; see configs/handles/ for how to make it)",
                m.label,
                m.path.display()
            ));
        }
        ok
    });
    // A kept prefix the model does not allow is refused before anything runs.
    for m in config.models.iter().filter(|m| m.handles.is_some()) {
        let model = physskin_runtime::LoadedModel::load(&m.path, device)?;
        let k = m.handles.unwrap_or_default();
        physskin_runtime::check_handles(&model, k)
            .map_err(|why| anyhow::anyhow!("models: {:?} has handles = {k}: {why}", m.label))?;
    }
    let config = &config;
    // Every scene is read and checked before anything runs, so a bad one costs no time.
    let studies: Vec<StudyScene> = config
        .scenes
        .iter()
        .map(|p| StudyScene::load(p, config.object.as_deref()))
        .collect::<Result<_>>()?;
    let mut names: Vec<&str> = studies.iter().map(|s| s.name.as_str()).collect();
    names.sort_unstable();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        bail!("scenes: two scene files are named {:?}; rows are labelled by file name", w[0]);
    }
    // First each scene's baseline and truth (which every row needs), then the estimate of
    // the rest, then the rest.
    progress(&format!(
        "{} scene(s), {} model(s): each scene's baseline and FEM truth first, then an estimate \
         of the rest",
        studies.len(),
        config.models.len(),
    ));
    let mut started = Vec::new();
    for study in &studies {
        let mut rows = Vec::new();
        let mut sink = Sink { rows: &mut rows, progress, scene: &study.name };
        let start = start_scene(config, study, device, &mut sink)?;
        started.push((start, rows));
    }
    let plans: Vec<Plan> =
        studies.iter().zip(&started).map(|(st, (s, _))| plan(config, st, s)).collect();
    let total: f64 = plans.iter().map(|p| p.seconds).sum();
    for (study, p) in studies.iter().zip(&plans) {
        progress(&format!(
            "{}: {} subspace runs and {} FEM runs to go, about {:.1} min (from its baseline run, \
             {:.1} s, and its truth, {:.1} s){}",
            study.name,
            p.subspace,
            p.fem,
            p.seconds / 60.0,
            p.baseline_s,
            p.truth_s,
            if config.per_object.is_some() { ", plus the per-object training" } else { "" }
        ));
    }
    progress(&format!("estimated {:.1} min for the rest of the study", total / 60.0));
    let mut all = Vec::new();
    for (study, (start, mut rows)) in studies.iter().zip(started) {
        let mut sink = Sink { rows: &mut rows, progress, scene: &study.name };
        finish_scene(config, study, start, out, device, &mut sink)?;
        all.extend(rows);
    }
    let rows = all;
    let json = out.join("rows.json");
    std::fs::write(&json, serde_json::to_string_pretty(&rows)?)
        .with_context(|| format!("{}", json.display()))?;
    let report_path = out.join("report.md");
    std::fs::write(&report_path, report::markdown(config, &rows))
        .with_context(|| format!("{}", report_path.display()))?;
    if let Err(e) = plot::write(&rows, &out.join("pareto.png")) {
        // The tables are the result; a plot that cannot be drawn must not lose them.
        progress(&format!("pareto.png not drawn: {e:#}"));
    }
    Ok(rows)
}

/// Writes `report.md` and `pareto.png` to `out` from a `rows.json` of an earlier run
/// (`config` gives the report's header: truth, samples, duration).
pub fn rewrite(config: &AccuracyConfig, rows: &Path, out: &Path) -> Result<()> {
    let text = std::fs::read_to_string(rows)
        .with_context(|| format!("{}: cannot read the rows of a run", rows.display()))?;
    let rows: Vec<Row> = serde_json::from_str(&text)
        .with_context(|| format!("{}: not the rows.json of `physskin accuracy`", rows.display()))?;
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    let report = out.join("report.md");
    std::fs::write(&report, report::markdown(config, &rows))
        .with_context(|| format!("{}", report.display()))?;
    plot::write(&rows, &out.join("pareto.png"))
}

/// What every row of a scene is measured against: the baseline subspace run, the built
/// scene's reference, the truth, and what the two cost.
struct Started {
    knobs: Knobs,
    base_run: Run,
    reference: Reference,
    truth: Run,
    baseline_s: f64,
    truth_s: f64,
}

/// The remaining runs of a scene and their estimated time.
struct Plan {
    subspace: usize,
    fem: usize,
    seconds: f64,
    baseline_s: f64,
    truth_s: f64,
}

/// The baseline knobs of `study`.
fn baseline_knobs(config: &AccuracyConfig, study: &StudyScene) -> Knobs {
    let b = &config.baseline;
    Knobs {
        cubature: b.cubature,
        moments: b.cubature_moments,
        newton: b.newton_iterations,
        dt: b.dt,
        mode: "full",
        tolerance: b.tolerance,
        degree: b.polynomial_degree,
        spectral: b.spectral_columns,
        learned: true,
        pins: if study.pinned() { b.pins.clone() } else { String::new() },
        ramp: b.clamp_ramp,
        ramp_shape: b.clamp_ramp_shape.clone(),
    }
}

/// The baseline subspace run (which gives the shape, material and bounds the FEM uses) and
/// the truth, with their rows.
fn start_scene(
    config: &AccuracyConfig,
    study: &StudyScene,
    device: &Device,
    sink: &mut Sink<'_>,
) -> Result<Started> {
    let knobs = baseline_knobs(config, study);
    let first = &config.models[0];
    let t0 = Instant::now();
    let (base_run, reference) = subspace_run(
        &knobs.scene_for(study, &first.path, first.handles),
        device,
        config.duration,
        config.samples,
    )?;
    let baseline_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let (n, dt_truth) = (config.truth_cells_of(&study.name), config.truth_dt);
    let fine = fem_run(&reference, study, n, true, dt_truth, config.duration, config.samples)?;
    let fem = ("", 0, 0, "");
    let truth = match truth_partner(n) {
        Some(c) => {
            let coarse =
                fem_run(&reference, study, c, true, dt_truth, config.duration, config.samples)?;
            let truth = extrapolated(&fine, &coarse, n as f64 / c as f64);
            let setting = format!("{n} and {c} cells extrapolated, dt 1/{:.0}", 1.0 / dt_truth);
            sink.push(&truth, "fem (truth)", "baseline", setting, fem, &truth);
            sink.check_convergence(config, &coarse, &fine);
            let setting = format!("{n} cells, dt 1/{:.0}", 1.0 / dt_truth);
            sink.push(&truth, "fem", "cells", setting, fem, &fine);
            truth
        }
        None => {
            let setting = format!("{n} cells, dt 1/{:.0}", 1.0 / dt_truth);
            sink.push(&fine, "fem (truth)", "baseline", setting, fem, &fine);
            fine
        }
    };
    let truth_s = t0.elapsed().as_secs_f64();
    Ok(Started { knobs, base_run, reference, truth, baseline_s, truth_s })
}

/// The runs `finish_scene` will make, and their time estimated from the baseline's and
/// the truth's: a subspace run scales with its steps, a FEM run with its cells and steps.
fn plan(config: &AccuracyConfig, study: &StudyScene, s: &Started) -> Plan {
    let b = &config.baseline;
    let bases = config.models.len() + usize::from(config.per_object.is_some());
    let pin_kinds = if study.pinned() { config.pins.len() } else { 1 };
    let grid = (bases * config.polynomial_degree.len() + config.polynomial_only.len()) * pin_kinds;
    // Each run costs about the baseline's time per simulated step.
    let mut runs: Vec<f64> = vec![1.0; grid.saturating_sub(1)];
    runs.extend(sweeps(config, study, &s.knobs).iter().map(|(_, _, k)| b.dt / k.dt));
    let clamped = is_clamped(study, &s.reference);
    if clamped {
        // The static rows: 4 s of damped motion per basis.
        runs.extend(std::iter::repeat_n(4.0 / config.duration, grid));
    }
    let cells = config.truth_cells_of(&study.name);
    let n = cells as f64;
    // The truth is two runs (n and ⅔ n cells): about 1 + (⅔)³ of the finer one's time.
    let fine_s = s.truth_s / if truth_partner(cells).is_some() { 1.3 } else { 1.0 };
    let mut fem_s: f64 = config
        .fem_cells
        .iter()
        .map(|&c| fine_s * (c as f64 / n).powi(3) * config.truth_dt / b.dt)
        .sum();
    let mut fem = config.fem_cells.len();
    if clamped {
        fem += config.fem_cells.len() + 2;
        fem_s += fine_s * 0.1;
    }
    Plan {
        subspace: runs.len(),
        fem,
        seconds: s.baseline_s * runs.iter().sum::<f64>() + fem_s,
        baseline_s: s.baseline_s,
        truth_s: s.truth_s,
    }
}

/// The one-knob-at-a-time rows from `knobs` (the baseline): (knob, label, setting).
fn sweeps(
    config: &AccuracyConfig,
    study: &StudyScene,
    knobs: &Knobs,
) -> Vec<(&'static str, String, Knobs)> {
    let b = &config.baseline;
    let mut sweeps: Vec<(&str, String, Knobs)> = Vec::new();
    for &c in config.cubature.iter().filter(|&&c| c != b.cubature) {
        sweeps.push((
            "cubature",
            format!("{c} cubature points"),
            Knobs { cubature: c, ..knobs.clone() },
        ));
    }
    for &d in config.cubature_moments.iter().filter(|&&d| d != b.cubature_moments) {
        let label = if d == 0 {
            "nearest-sample cubature weights".to_string()
        } else {
            format!("cubature moments to degree {d}")
        };
        sweeps.push(("moments", label, Knobs { moments: d, ..knobs.clone() }));
    }
    for &n in config.newton_iterations.iter().filter(|&&n| n != b.newton_iterations) {
        sweeps.push((
            "newton",
            format!("{n} Newton iterations"),
            Knobs { newton: n, ..knobs.clone() },
        ));
    }
    for &t in config.tolerance.iter().filter(|&&t| t != b.tolerance) {
        let label = format!("Newton tolerance {t:.0e}");
        sweeps.push(("tolerance", label, Knobs { tolerance: t, ..knobs.clone() }));
    }
    for &n in config.spectral_columns.iter().filter(|&&n| n != b.spectral_columns) {
        sweeps.push((
            "spectral",
            format!("{n} spectral columns"),
            Knobs { spectral: n, ..knobs.clone() },
        ));
    }
    sweeps.push(("mode", "fast Newton".to_string(), Knobs { mode: "fast", ..knobs.clone() }));
    for &dt in config.dt.iter().filter(|&&d| (d - b.dt).abs() > 1e-12) {
        sweeps.push(("dt", format!("dt 1/{:.0} s", 1.0 / dt), Knobs { dt, ..knobs.clone() }));
    }
    if study.pinned() && knobs.pins == "clamp" {
        for shape in &config.clamp_ramp_shape {
            for &ramp in &config.clamp_ramp {
                let k = Knobs { ramp, ramp_shape: shape.clone(), ..knobs.clone() };
                if k != *knobs {
                    sweeps.push(("ramp", format!("{shape} ramp {ramp} × size"), k));
                }
            }
        }
    }
    sweeps
}

/// Whether `study` has a static equilibrium to compare: pinned, no floor, every pin still.
fn is_clamped(study: &StudyScene, reference: &Reference) -> bool {
    study.floor.is_none() && study.pinned() && reference.pins.iter().all(|(m, _)| m.is_static())
}

/// "m16/model.psk, degree 3, clamp pins": a subspace row's basis in words.
fn describe(label: &str, k: &Knobs) -> String {
    let pins = if k.pins.is_empty() { String::new() } else { format!(", {} pins", k.pins) };
    format!("{label}, degree {}{pins}", k.degree)
}

/// Every row of one scene after its start: coarse FEM, the baseline, the basis grid, one
/// knob at a time, and the static sag of a clamped scene.
fn finish_scene(
    config: &AccuracyConfig,
    study: &StudyScene,
    start: Started,
    out: &Path,
    device: &Device,
    sink: &mut Sink<'_>,
) -> Result<()> {
    let Started { knobs, base_run, reference, truth, .. } = start;
    fem_rows(config, study, &reference, &truth, sink);
    let first = &config.models[0];
    let setting = format!(
        "{}, {} cub, {} it, full",
        describe(&first.label, &knobs),
        config.baseline.cubature,
        config.baseline.newton_iterations
    );
    sink.push(
        &truth,
        "subspace",
        "baseline",
        setting,
        (&first.label, knobs.degree, knobs.spectral, &knobs.pins),
        &base_run,
    );

    let bases = bases(config, study, &reference, &knobs, &truth, out, device, sink)?;
    let grid = basis_grid(config, study, &bases, &knobs);
    for (basis, k) in &grid {
        let baseline_run =
            basis.model == first.path && basis.handles == first.handles && basis.learned;
        let r = if baseline_run && *k == knobs {
            None
        } else {
            let scene = k.scene_for(study, &basis.model, basis.handles);
            Some(subspace_run(&scene, device, config.duration, config.samples)?.0)
        };
        let run = r.as_ref().unwrap_or(&base_run);
        let t = (basis.label.as_str(), k.degree, k.spectral, k.pins.as_str());
        sink.push(&truth, basis.method, "basis", describe(&basis.label, k), t, run);
    }

    // One knob at a time from the baseline.
    for (knob, label, k) in sweeps(config, study, &knobs) {
        let (r, _) = subspace_run(
            &k.scene_for(study, &first.path, first.handles),
            device,
            config.duration,
            config.samples,
        )?;
        sink.push(
            &truth,
            "subspace",
            knob,
            label,
            (&first.label, k.degree, k.spectral, &k.pins),
            &r,
        );
    }

    // The static sag of the clamped scenes: FEM's equilibrium against the subspace's,
    // reached by 4 s of strongly damped motion (α = 20/s; spring pins keep their usual
    // stiffness, which scales with 1/dt², so a large dt would loosen them).
    if is_clamped(study, &reference) {
        static_rows(config, study, &reference, &grid, device, sink)?;
    }
    Ok(())
}

/// The coarse FEM rows, one per resolution (a resolution that cannot be built is a failed
/// row with its reason).
fn fem_rows(
    config: &AccuracyConfig,
    study: &StudyScene,
    reference: &Reference,
    truth: &Run,
    sink: &mut Sink<'_>,
) {
    let dt = config.baseline.dt;
    for &cells in &config.fem_cells {
        let setting = format!("{cells} cells, dt 1/{:.0}", 1.0 / dt);
        match fem_run(reference, study, cells, false, dt, config.duration, config.samples) {
            Ok(r) => sink.push(truth, "fem", "cells", setting, ("", 0, 0, ""), &r),
            Err(e) => sink.push_failed("cells", setting, &e),
        }
    }
}

/// The bases the grid measures: every model, the polynomial-only basis and (on a mesh, when
/// configured) one trained for this object alone, whose baseline row is pushed here.
#[allow(clippy::too_many_arguments)] // the scene's start, split into what each part reads
fn bases(
    config: &AccuracyConfig,
    study: &StudyScene,
    reference: &Reference,
    knobs: &Knobs,
    truth: &Run,
    out: &Path,
    device: &Device,
    sink: &mut Sink<'_>,
) -> Result<Vec<Basis>> {
    let first = &config.models[0];
    let mut bases: Vec<Basis> = config
        .models
        .iter()
        .map(|m| Basis {
            method: "subspace",
            label: m.label.clone(),
            model: m.path.clone(),
            handles: m.handles,
            learned: true,
            degrees: config.polynomial_degree.clone(),
        })
        .collect();
    bases.push(Basis {
        method: "polynomial",
        label: "polynomial only".into(),
        model: first.path.clone(),
        handles: first.handles,
        learned: false,
        degrees: config.polynomial_only.clone(),
    });
    let per_object = config.per_object.as_ref().filter(|_| {
        let mesh = !reference.mesh.faces.is_empty();
        if !mesh {
            (sink.progress)(&format!(
                "{}: no per-object baseline (it trains on a mesh; this object is a point cloud \
                 or splats)",
                study.name
            ));
        }
        mesh
    });
    if let Some(po) = per_object {
        let dir = out.join("per_object").join(&study.name);
        let model = per_object_model(po, &reference.mesh, &dir, device)?;
        let label = format!("per-object, m = {}, {} steps", po.handles, po.steps);
        let (r, _) = subspace_run(
            &knobs.scene_for(study, &model, None),
            device,
            config.duration,
            config.samples,
        )?;
        let t = (label.as_str(), knobs.degree, knobs.spectral, knobs.pins.as_str());
        sink.push(truth, "per-object", "baseline", describe(&label, knobs), t, &r);
        bases.push(Basis {
            method: "per-object",
            label,
            model,
            handles: None,
            learned: true,
            degrees: config.polynomial_degree.clone(),
        });
    }
    Ok(bases)
}

/// Every basis at each of its degrees, with each kind of pin (a free scene: none).
fn basis_grid<'b>(
    config: &AccuracyConfig,
    study: &StudyScene,
    bases: &'b [Basis],
    knobs: &Knobs,
) -> Vec<(&'b Basis, Knobs)> {
    let pin_kinds: Vec<String> =
        if study.pinned() { config.pins.clone() } else { vec![String::new()] };
    let mut grid = Vec::new();
    for basis in bases {
        for &degree in &basis.degrees {
            for pins in &pin_kinds {
                let k =
                    Knobs { degree, learned: basis.learned, pins: pins.clone(), ..knobs.clone() };
                grid.push((basis, k));
            }
        }
    }
    grid
}

/// The clamped scenes' static sag: FEM at each resolution and every basis of the grid.
fn static_rows(
    config: &AccuracyConfig,
    study: &StudyScene,
    reference: &Reference,
    grid: &[(&Basis, Knobs)],
    device: &Device,
    sink: &mut Sink<'_>,
) -> Result<()> {
    let n = config.truth_cells_of(&study.name);
    let fine = fem_static(reference, study, n, true)?;
    let setting = |c: usize| format!("static, {c} cells");
    let fem = ("", 0, 0, "");
    let truth = match truth_partner(n) {
        Some(c) => {
            let coarse = fem_static(reference, study, c, true)?;
            let truth = extrapolated(&fine, &coarse, n as f64 / c as f64);
            let label = format!("static, {n} and {c} cells extrapolated");
            sink.push(&truth, "fem (truth)", "static", label, fem, &truth);
            sink.check_convergence(config, &coarse, &fine);
            sink.push(&truth, "fem", "static", setting(n), fem, &fine);
            truth
        }
        None => {
            sink.push(&fine, "fem (truth)", "static", setting(n), fem, &fine);
            fine
        }
    };
    for &cells in &config.fem_cells {
        match fem_static(reference, study, cells, false) {
            Ok(r) => sink.push(&truth, "fem", "static", setting(cells), fem, &r),
            Err(e) => sink.push_failed("static", setting(cells), &e),
        }
    }
    for (basis, k) in grid {
        let mut scene = k.scene_for(study, &basis.model, basis.handles);
        scene.damping =
            Some(physskin_runtime::DampingScene { mass: 20.0, stiffness: 0.0, object: None });
        let (r, _) = subspace_run(&scene, device, 4.0, 1)?;
        let pins = if k.pins.is_empty() { String::new() } else { format!(", {} pins", k.pins) };
        let label = format!("static, {}, degree {}{pins}", basis.label, k.degree);
        sink.push(
            &truth,
            basis.method,
            "static",
            label,
            (&basis.label, k.degree, k.spectral, &k.pins),
            &r,
        );
    }
    Ok(())
}
