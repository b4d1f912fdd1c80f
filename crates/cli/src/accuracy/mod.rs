//! `physskin accuracy`: what accuracy costs in time. Each scene is simulated by the learned
//! subspace (one row per knob setting: model/handles, cubature points, Newton iterations,
//! fast vs full Newton, time step) and by the full-space FEM reference (`physskin-fem`) at
//! coarse and fine tet resolutions; the finest FEM is the ground truth. Error = relative L2
//! of the surface displacement at matched times, over the object's own surface vertices
//! (FEM positions interpolated in their tets); cost = median ms per step.
//!
//! Writes `report.md` (tables and what each knob buys), `rows.json` and `pareto.png`
//! (error vs ms/step, log axes, one series per method) to the output directory.

use std::path::{Path, PathBuf};

mod config;
mod plot;
mod runs;
mod studies;

use anyhow::{Context, Result, bail};
use burn::prelude::Device;
use physskin_runtime::Scene;
use serde::Serialize;

pub use config::{AccuracyConfig, ModelEntry, PerObject};
use runs::{Run, error, fem_run, fem_static, per_object_model, subspace_run};
use studies::studies;

/// Interior grid cells along the longest side at bake time: fine enough that even the thin
/// beam has more interior samples than the largest cubature count (else the count is
/// capped and the cubature rows would all measure the same bake).
const INTERIOR_RESOLUTION: usize = 64;

/// One measured row (the `rows.json` schema).
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Scene name.
    pub scene: String,
    /// "subspace", "fem" or "fem (truth)".
    pub method: String,
    /// Which knob this row varies ("baseline" for the reference setting).
    pub knob: String,
    /// The setting, as text.
    pub setting: String,
    /// Relative L2 surface-displacement error against the ground truth.
    pub error: f64,
    /// Median ms per step.
    pub ms_per_step: f64,
    /// Degrees of freedom.
    pub dofs: usize,
    /// Steps the subspace solver rolled back (left at the last good state).
    pub rolled_back: usize,
    /// (E_end − E_0) / |E_0| of kinetic + elastic + gravitational (+ penalty) energy, with
    /// the potential measured from y = 0: negative is dissipation (implicit Euler damps).
    pub energy_drift: f64,
}

/// The solver and bake settings of one subspace row.
#[derive(Debug, Clone, Copy)]
struct Knobs {
    cubature: usize,
    newton: usize,
    dt: f64,
    mode: &'static str,
    tolerance: f64,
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
        if !config.scenes.iter().any(|s| s == study.name) {
            continue;
        }
        let scene_path = PathBuf::from(format!("accuracy/{}.toml", study.name));
        let base = |model: &Path, k: Knobs| -> Result<Scene> {
            let text = format!(
                "[output]\nformats = []\n[solver]\ndt = {}\nnewton_iterations = {}\ntolerance = {:e}\nmode = \"{}\"\n[bake]\ncubature_points = {}\ninterior_resolution = {INTERIOR_RESOLUTION}\n{}",
                k.dt,
                k.newton,
                k.tolerance,
                k.mode,
                k.cubature,
                study.toml(model)
            );
            Ok(Scene::from_toml(&text, &scene_path)?)
        };
        let b = config.baseline;
        let knobs = Knobs {
            cubature: b.cubature,
            newton: b.newton_iterations,
            dt: b.dt,
            mode: "full",
            tolerance: b.tolerance,
        };
        // The baseline subspace run gives the shape, material and bounds the FEM uses.
        let first = &config.models[0];
        let (base_run, reference) =
            subspace_run(&base(&first.path, knobs)?, device, config.duration, config.samples)?;
        let truth = fem_run(
            &reference,
            &study,
            config.truth_cells,
            config.truth_dt,
            config.duration,
            config.samples,
        )?;
        let push_against = |truth: &Run,
                            rows: &mut Vec<Row>,
                            method: &str,
                            knob: &str,
                            setting: String,
                            run: &Run,
                            progress: &mut dyn FnMut(&str)| {
            let row = Row {
                scene: study.name.into(),
                method: method.into(),
                knob: knob.into(),
                setting,
                error: error(run, truth),
                ms_per_step: run.ms_per_step,
                dofs: run.dofs,
                rolled_back: run.rolled_back,
                energy_drift: run.energy_drift,
            };
            progress(&format!(
                "{:<11} {:<12} {:<9} {:<28} error {:>7.2} %  {:>9.2} ms/step  {} rolled back",
                row.scene,
                row.method,
                row.knob,
                row.setting,
                100.0 * row.error,
                row.ms_per_step,
                row.rolled_back
            ));
            rows.push(row);
        };
        let push = |rows: &mut Vec<Row>,
                    method: &str,
                    knob: &str,
                    setting: String,
                    run: &Run,
                    progress: &mut dyn FnMut(&str)| {
            push_against(&truth, rows, method, knob, setting, run, progress)
        };
        push(
            &mut rows,
            "fem (truth)",
            "baseline",
            format!("{} cells, dt 1/{:.0}", config.truth_cells, 1.0 / config.truth_dt),
            &truth,
            progress,
        );
        for &cells in &config.fem_cells {
            let r = fem_run(&reference, &study, cells, b.dt, config.duration, config.samples)?;
            push(
                &mut rows,
                "fem",
                "cells",
                format!("{cells} cells, dt 1/{:.0}", 1.0 / b.dt),
                &r,
                progress,
            );
        }
        push(
            &mut rows,
            "subspace",
            "baseline",
            format!("{}, {} cub, {} it, full", first.label, b.cubature, b.newton_iterations),
            &base_run,
            progress,
        );
        for m in config.models.iter().skip(1) {
            let (r, ..) =
                subspace_run(&base(&m.path, knobs)?, device, config.duration, config.samples)?;
            push(&mut rows, "subspace", "model", m.label.clone(), &r, progress);
        }
        if let Some(po) = &config.per_object {
            let model = per_object_model(
                po,
                &reference.mesh,
                &out.join("per_object").join(study.name),
                device,
            )?;
            let (r, _) =
                subspace_run(&base(&model, knobs)?, device, config.duration, config.samples)?;
            let label = format!("trained on this shape, m = {}, {} steps", po.handles, po.steps);
            push(&mut rows, "per-object", "baseline", label, &r, progress);
        }
        // One knob at a time from the baseline: (knob, label, setting).
        let mut sweeps: Vec<(&str, String, Knobs)> = Vec::new();
        for &c in config.cubature.iter().filter(|&&c| c != b.cubature) {
            sweeps.push((
                "cubature",
                format!("{c} cubature points"),
                Knobs { cubature: c, ..knobs },
            ));
        }
        for &n in config.newton_iterations.iter().filter(|&&n| n != b.newton_iterations) {
            sweeps.push(("newton", format!("{n} Newton iterations"), Knobs { newton: n, ..knobs }));
        }
        for &t in config.tolerance.iter().filter(|&&t| t != b.tolerance) {
            let label = format!("Newton tolerance {t:.0e}");
            sweeps.push(("tolerance", label, Knobs { tolerance: t, ..knobs }));
        }
        sweeps.push(("mode", "fast Newton".to_string(), Knobs { mode: "fast", ..knobs }));
        for &dt in config.dt.iter().filter(|&&d| (d - b.dt).abs() > 1e-12) {
            sweeps.push(("dt", format!("dt 1/{:.0} s", 1.0 / dt), Knobs { dt, ..knobs }));
        }
        for (knob, label, k) in sweeps {
            let scene = base(&first.path, k)?;
            let (r, _) = subspace_run(&scene, device, config.duration, config.samples)?;
            push(&mut rows, "subspace", knob, label, &r, progress);
        }
        // The static sag of the clamped scenes: FEM's equilibrium against the subspace's,
        // reached by 4 s of strongly damped motion (α = 20/s; pins keep their usual
        // stiffness, which scales with 1/dt², so a large dt would loosen them).
        let clamped = study.floor.is_none()
            && !study.pins.is_empty()
            && reference.pins.iter().all(|(m, _)| m.is_static());
        if clamped {
            let truth = fem_static(&reference, &study, config.truth_cells)?;
            let setting = |c: usize| format!("static, {c} cells");
            push_against(
                &truth,
                &mut rows,
                "fem (truth)",
                "static",
                setting(config.truth_cells),
                &truth,
                progress,
            );
            for &cells in &config.fem_cells {
                let r = fem_static(&reference, &study, cells)?;
                push_against(&truth, &mut rows, "fem", "static", setting(cells), &r, progress);
            }
            for m in &config.models {
                let mut scene = base(&m.path, knobs)?;
                scene.damping = Some(physskin_runtime::DampingScene {
                    mass: 20.0,
                    stiffness: 0.0,
                    object: None,
                });
                let (r, _) = subspace_run(&scene, device, 4.0, 1)?;
                let label = format!("static, {}", m.label);
                push_against(&truth, &mut rows, "subspace", "static", label, &r, progress);
            }
        }
    }
    let json = out.join("rows.json");
    std::fs::write(&json, serde_json::to_string_pretty(&rows)?)
        .with_context(|| format!("{}", json.display()))?;
    let report = out.join("report.md");
    std::fs::write(&report, markdown(config, &rows))
        .with_context(|| format!("{}", report.display()))?;
    plot::write(&rows, &out.join("pareto.png"))?;
    Ok(rows)
}

fn markdown(config: &AccuracyConfig, rows: &[Row]) -> String {
    let mut s = format!(
        "# Accuracy against full-space FEM\n\nGround truth: FEM at {} cells across the thinnest side, dt = 1/{:.0} s. Error: relative L2 of the surface displacement at {} matched times over {} s. Cost: median ms per step on this machine (`physskin accuracy`). Static rows (the clamped scenes' equilibrium under gravity, against FEM's static solve at the truth resolution): the subspace settles by 4 s of damped motion, and ms is the FEM's whole solve or the subspace's median step.\n",
        config.truth_cells,
        1.0 / config.truth_dt,
        config.samples,
        config.duration
    );
    let mut scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    for scene in scenes {
        s.push_str(&format!(
            "\n## {scene}\n\nWhat each knob buys (error, ms/step), from the baseline:\n\n"
        ));
        let here: Vec<&Row> = rows.iter().filter(|r| r.scene == scene).collect();
        let base = here.iter().copied().find(|r| r.method == "subspace" && r.knob == "baseline");
        for (knob, what) in [
            ("model", "handles / model"),
            ("cubature", "cubature points"),
            ("newton", "Newton iterations"),
            ("mode", "fast instead of full Newton"),
            ("dt", "time step"),
            ("cells", "full-space FEM resolution"),
            ("static", "static sag (equilibrium, against FEM's)"),
        ] {
            let start = if knob == "cells" || knob == "static" { None } else { base };
            let line: Vec<String> = start
                .into_iter()
                .chain(here.iter().copied().filter(|r| r.knob == knob))
                .map(|r| {
                    format!("{}: {:.1} %, {:.1} ms", r.setting, 100.0 * r.error, r.ms_per_step)
                })
                .collect();
            if line.len() > 1 {
                s.push_str(&format!("- {what}: {}\n", line.join(" → ")));
            }
        }
        s.push_str("\n| method | knob | setting | error | ms/step | energy drift | DOFs | rolled back |\n|---|---|---|---:|---:|---:|---:|---:|\n");
        for r in rows.iter().filter(|r| r.scene == scene) {
            s.push_str(&format!(
                "| {} | {} | {} | {:.2} % | {:.2} | {:+.2} % | {} | {} |\n",
                r.method,
                r.knob,
                r.setting,
                100.0 * r.error,
                r.ms_per_step,
                100.0 * r.energy_drift,
                r.dofs,
                r.rolled_back
            ));
        }
    }
    s
}
