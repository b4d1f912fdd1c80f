//! `physskin accuracy`: what accuracy costs in time. Each scene is simulated by the learned
//! subspace and by the full-space FEM reference (`physskin-fem`) at coarse and fine tet
//! resolutions; the finest FEM is the ground truth. The subspace runs once per basis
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
mod runs;
mod studies;

use anyhow::{Context, Result, bail};
use burn::prelude::Device;
use physskin_runtime::Scene;
use serde::Serialize;

pub use config::{AccuracyConfig, ModelEntry, PerObject};
use runs::{
    Reference, Run, error, extrapolated, fem_run, fem_static, per_object_model, subspace_run,
    truth_partner,
};
use studies::{Study, studies};

/// Interior grid cells along the longest side at bake time: fine enough that even the thin
/// beam has more interior samples than the largest cubature count (else the count is
/// capped and the cubature rows would all measure the same bake).
const INTERIOR_RESOLUTION: usize = 64;

/// One measured row (the `rows.json` schema).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Row {
    /// Scene name.
    pub scene: String,
    /// "subspace" (learned columns, + polynomials), "polynomial" (polynomials only),
    /// "per-object", "fem" or "fem (truth)".
    pub method: String,
    /// Which knob this row varies ("baseline" for the reference setting, "basis" for the
    /// basis × pins grid, "static" for the clamped scenes' equilibrium).
    pub knob: String,
    /// The setting, as text.
    pub setting: String,
    /// The basis: the model's label, "polynomial" or "per-object" ("" for FEM rows).
    pub basis: String,
    /// Polynomial degree of the hybrid basis (0 = none; FEM rows 0).
    pub degree: usize,
    /// How the pins entered: "clamp", "spring", or "" (no pins, or FEM).
    pub pins: String,
    /// Relative L2 surface-displacement error against the ground truth.
    pub error: f64,
    /// Median ms per step.
    pub ms_per_step: f64,
    /// Degrees of freedom (free ones: clamp handles excluded).
    pub dofs: usize,
    /// Steps the subspace solver rolled back (left at the last good state).
    pub rolled_back: usize,
    /// (E_end − E_0) / |E_0| of kinetic + elastic + gravitational (+ penalty) energy, with
    /// the potential measured from y = 0: negative is dissipation (implicit Euler damps).
    /// `None` (null) where the body starts with no energy (the twist) or for a static row.
    #[serde(default)]
    pub energy_drift: Option<f64>,
}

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
    /// False for the polynomial-only basis.
    learned: bool,
    pins: String,
    ramp: f64,
    ramp_shape: String,
}

impl Knobs {
    /// The scene TOML of `study` with `model` at these settings.
    fn scene(&self, study: &Study, model: &Path) -> Result<Scene> {
        let text = format!(
            "[output]\nformats = []\n[solver]\ndt = {}\nnewton_iterations = {}\ntolerance = {:e}\n\
             mode = \"{}\"\n[bake]\ncubature_points = {}\ncubature_moments = {}\n\
             interior_resolution = {INTERIOR_RESOLUTION}\n\
             polynomial_degree = {}\nbasis = \"{}\"\nclamp_ramp = {:?}\nclamp_ramp_shape = \"{}\"\n{}",
            self.dt,
            self.newton,
            self.tolerance,
            self.mode,
            self.cubature,
            self.moments,
            self.degree,
            if self.learned { "learned" } else { "polynomial" },
            self.ramp,
            self.ramp_shape,
            study.toml(model, &self.pins)
        );
        let path = PathBuf::from(format!("accuracy/{}.toml", study.name));
        Ok(Scene::from_toml(&text, &path)?)
    }
}

/// A basis of the grid: how the row is labelled, which model it bakes with, and whether its
/// learned columns are kept.
struct Basis {
    method: &'static str,
    label: String,
    model: PathBuf,
    learned: bool,
    /// The degrees this basis is measured at.
    degrees: Vec<usize>,
}

/// Where the rows of one scene go, against which truth.
struct Sink<'a> {
    rows: &'a mut Vec<Row>,
    progress: &'a mut dyn FnMut(&str),
    scene: &'static str,
}

impl Sink<'_> {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        truth: &Run,
        method: &str,
        knob: &str,
        setting: String,
        (basis, degree, pins): (&str, usize, &str),
        run: &Run,
    ) {
        let row = Row {
            scene: self.scene.into(),
            method: method.into(),
            knob: knob.into(),
            setting,
            basis: basis.into(),
            degree,
            pins: pins.into(),
            error: error(run, truth),
            ms_per_step: run.ms_per_step,
            dofs: run.dofs,
            rolled_back: run.rolled_back,
            energy_drift: run.energy_drift,
        };
        (self.progress)(&format!(
            "{:<11} {:<12} {:<9} {:<44} error {:>7.2} %  {:>9.2} ms/step  {} rolled back",
            row.scene,
            row.method,
            row.knob,
            row.setting,
            100.0 * row.error,
            row.ms_per_step,
            row.rolled_back
        ));
        self.rows.push(row);
    }
}

/// Runs the study; `progress` gets one line per row.
pub fn run(
    config: &AccuracyConfig,
    out: &Path,
    device: &Device,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Row>> {
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    // The scenes are built in code; their model paths must not depend on a folder.
    let mut config = config.clone();
    for m in &mut config.models {
        m.path = std::path::absolute(&m.path)?;
    }
    if !config.models[0].path.is_file() {
        bail!(
            "{}: the baseline model is missing; run `physskin demo` (or export a model) first",
            config.models[0].path.display()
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
    let config = &config;
    let mut rows = Vec::new();
    for study in studies() {
        if config.scenes.iter().any(|s| s == study.name) {
            let mut sink = Sink { rows: &mut rows, progress, scene: study.name };
            run_scene(config, &study, out, device, &mut sink)?;
        }
    }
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

/// Every row of one scene.
fn run_scene(
    config: &AccuracyConfig,
    study: &Study,
    out: &Path,
    device: &Device,
    sink: &mut Sink<'_>,
) -> Result<()> {
    let b = &config.baseline;
    let pinned = !study.pins.is_empty();
    let knobs = Knobs {
        cubature: b.cubature,
        moments: b.cubature_moments,
        newton: b.newton_iterations,
        dt: b.dt,
        mode: "full",
        tolerance: b.tolerance,
        degree: b.polynomial_degree,
        learned: true,
        pins: if pinned { b.pins.clone() } else { String::new() },
        ramp: b.clamp_ramp,
        ramp_shape: b.clamp_ramp_shape.clone(),
    };
    let first = &config.models[0];
    let tag = |k: &Knobs, basis: &str| (basis.to_string(), k.degree, k.pins.clone());
    // The baseline subspace run gives the shape, material and bounds the FEM uses.
    let (base_run, reference) =
        subspace_run(&knobs.scene(study, &first.path)?, device, config.duration, config.samples)?;
    let (n, dt_truth) = (config.truth_cells, config.truth_dt);
    let fine = fem_run(&reference, study, n, dt_truth, config.duration, config.samples)?;
    let fem = ("", 0, "");
    let truth = match truth_partner(n) {
        Some(c) => {
            let coarse = fem_run(&reference, study, c, dt_truth, config.duration, config.samples)?;
            let truth = extrapolated(&fine, &coarse, n as f64 / c as f64);
            let setting = format!("{n} and {c} cells extrapolated, dt 1/{:.0}", 1.0 / dt_truth);
            sink.push(&truth, "fem (truth)", "baseline", setting, fem, &truth);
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
    for &cells in &config.fem_cells {
        let r = fem_run(&reference, study, cells, b.dt, config.duration, config.samples)?;
        let setting = format!("{cells} cells, dt 1/{:.0}", 1.0 / b.dt);
        sink.push(&truth, "fem", "cells", setting, fem, &r);
    }
    let describe = |label: &str, k: &Knobs| {
        let pins = if k.pins.is_empty() { String::new() } else { format!(", {} pins", k.pins) };
        format!("{label}, degree {}{pins}", k.degree)
    };
    let t = tag(&knobs, &first.label);
    let setting = format!(
        "{}, {} cub, {} it, full",
        describe(&first.label, &knobs),
        b.cubature,
        b.newton_iterations
    );
    sink.push(&truth, "subspace", "baseline", setting, (&t.0, t.1, &t.2), &base_run);

    // The basis grid: every basis at each degree, with each kind of pin.
    let mut bases: Vec<Basis> = config
        .models
        .iter()
        .map(|m| Basis {
            method: "subspace",
            label: m.label.clone(),
            model: m.path.clone(),
            learned: true,
            degrees: config.polynomial_degree.clone(),
        })
        .collect();
    bases.push(Basis {
        method: "polynomial",
        label: "polynomial only".into(),
        model: first.path.clone(),
        learned: false,
        degrees: config.polynomial_only.clone(),
    });
    if let Some(po) = &config.per_object {
        let model = per_object_model(
            po,
            &reference.mesh,
            &out.join("per_object").join(study.name),
            device,
        )?;
        let label = format!("per-object, m = {}, {} steps", po.handles, po.steps);
        let (r, _) =
            subspace_run(&knobs.scene(study, &model)?, device, config.duration, config.samples)?;
        let t = tag(&knobs, &label);
        sink.push(
            &truth,
            "per-object",
            "baseline",
            describe(&label, &knobs),
            (&t.0, t.1, &t.2),
            &r,
        );
        bases.push(Basis {
            method: "per-object",
            label,
            model,
            learned: true,
            degrees: config.polynomial_degree.clone(),
        });
    }
    let pin_kinds: Vec<String> = if pinned { config.pins.clone() } else { vec![String::new()] };
    let mut grid: Vec<(&Basis, Knobs)> = Vec::new();
    for basis in &bases {
        for &degree in &basis.degrees {
            for pins in &pin_kinds {
                let k =
                    Knobs { degree, learned: basis.learned, pins: pins.clone(), ..knobs.clone() };
                grid.push((basis, k));
            }
        }
    }
    for (basis, k) in &grid {
        let r = if basis.model == first.path && basis.learned && *k == knobs {
            None
        } else {
            Some(
                subspace_run(
                    &k.scene(study, &basis.model)?,
                    device,
                    config.duration,
                    config.samples,
                )?
                .0,
            )
        };
        let t = tag(k, &basis.label);
        let run = r.as_ref().unwrap_or(&base_run);
        sink.push(&truth, basis.method, "basis", describe(&basis.label, k), (&t.0, t.1, &t.2), run);
    }

    // One knob at a time from the baseline: (knob, label, setting).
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
    sweeps.push(("mode", "fast Newton".to_string(), Knobs { mode: "fast", ..knobs.clone() }));
    for &dt in config.dt.iter().filter(|&&d| (d - b.dt).abs() > 1e-12) {
        sweeps.push(("dt", format!("dt 1/{:.0} s", 1.0 / dt), Knobs { dt, ..knobs.clone() }));
    }
    if pinned && knobs.pins == "clamp" {
        for shape in &config.clamp_ramp_shape {
            for &ramp in &config.clamp_ramp {
                let k = Knobs { ramp, ramp_shape: shape.clone(), ..knobs.clone() };
                if k != knobs {
                    sweeps.push(("ramp", format!("{shape} ramp {ramp} × size"), k));
                }
            }
        }
    }
    for (knob, label, k) in sweeps {
        let (r, _) =
            subspace_run(&k.scene(study, &first.path)?, device, config.duration, config.samples)?;
        let t = tag(&k, &first.label);
        sink.push(&truth, "subspace", knob, label, (&t.0, t.1, &t.2), &r);
    }

    // The static sag of the clamped scenes: FEM's equilibrium against the subspace's,
    // reached by 4 s of strongly damped motion (α = 20/s; spring pins keep their usual
    // stiffness, which scales with 1/dt², so a large dt would loosen them).
    let clamped =
        study.floor.is_none() && pinned && reference.pins.iter().all(|(m, _)| m.is_static());
    if clamped {
        static_rows(config, study, &reference, &grid, device, sink)?;
    }
    Ok(())
}

/// The clamped scenes' static sag: FEM at each resolution and every basis of the grid.
fn static_rows(
    config: &AccuracyConfig,
    study: &Study,
    reference: &Reference,
    grid: &[(&Basis, Knobs)],
    device: &Device,
    sink: &mut Sink<'_>,
) -> Result<()> {
    let n = config.truth_cells;
    let fine = fem_static(reference, study, n)?;
    let setting = |c: usize| format!("static, {c} cells");
    let fem = ("", 0, "");
    let truth = match truth_partner(n) {
        Some(c) => {
            let coarse = fem_static(reference, study, c)?;
            let truth = extrapolated(&fine, &coarse, n as f64 / c as f64);
            let label = format!("static, {n} and {c} cells extrapolated");
            sink.push(&truth, "fem (truth)", "static", label, fem, &truth);
            sink.push(&truth, "fem", "static", setting(n), fem, &fine);
            truth
        }
        None => {
            sink.push(&fine, "fem (truth)", "static", setting(n), fem, &fine);
            fine
        }
    };
    for &cells in &config.fem_cells {
        let r = fem_static(reference, study, cells)?;
        sink.push(&truth, "fem", "static", setting(cells), fem, &r);
    }
    for (basis, k) in grid {
        let mut scene = k.scene(study, &basis.model)?;
        scene.damping =
            Some(physskin_runtime::DampingScene { mass: 20.0, stiffness: 0.0, object: None });
        let (r, _) = subspace_run(&scene, device, 4.0, 1)?;
        let pins = if k.pins.is_empty() { String::new() } else { format!(", {} pins", k.pins) };
        let label = format!("static, {}, degree {}{pins}", basis.label, k.degree);
        sink.push(&truth, basis.method, "static", label, (&basis.label, k.degree, &k.pins), &r);
    }
    Ok(())
}
