//! `report.md`: per scene, what each knob buys, the basis × pins table (dynamic and static
//! error with the cost of a step), and every row.

use super::{AccuracyConfig, Row};

/// The whole report.
pub(super) fn markdown(config: &AccuracyConfig, rows: &[Row]) -> String {
    let mut s = format!(
        "# Accuracy against full-space FEM\n\nGround truth: FEM at {} cells across the thinnest \
         side (unless a scene's truth line says otherwise) and at ⅔ of that, extrapolated to h → 0 vertex by vertex (linear tets are stiff in \
         bending and converge as h²; the raw finest FEM is a `cells` row), dt = 1/{:.0} s, its \
         mesh conforming to the pin boxes (the pinned nodes cover the pins' regions exactly). \
         Error: relative L2 of the surface displacement at {} matched \
         times over {} s. Cost: median ms per step on this machine (`physskin accuracy`). \
         Static rows (the clamped scenes' equilibrium under gravity, against FEM's static solve \
         at the truth resolution): the subspace settles by 4 s of damped motion, and ms is the \
         FEM's whole solve or the subspace's median step. Bases: \"m = …\" are learned models \
         (+ the hybrid basis's monomials up to `degree`), \"polynomial only\" has no learned \
         column, \"per-object\" is a decoder trained on that shape alone. Pins: `clamp` holds \
         the region exactly in the basis, `spring` is the penalty. The truth is checked: it \
         converged when its two resolutions' surface displacements differ by at most {:.0} % \
         (relative L2), and each scene says whether it did.\n",
        config.truth_cells,
        1.0 / config.truth_dt,
        config.samples,
        config.duration,
        100.0 * config.truth_tolerance
    );
    let mut scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    for scene in scenes {
        let here: Vec<&Row> = rows.iter().filter(|r| r.scene == scene).collect();
        s.push_str(&format!("\n## {scene}\n\n"));
        s.push_str(&truth_lines(&here));
        s.push_str(&basis_table(&here));
        s.push_str("\nWhat each knob buys (error, ms/step), from the baseline:\n\n");
        let base = here.iter().copied().find(|r| r.method == "subspace" && r.knob == "baseline");
        for (knob, what) in [
            ("cubature", "cubature points"),
            ("moments", "the cubature's weights"),
            ("newton", "Newton iterations"),
            ("tolerance", "Newton tolerance"),
            ("mode", "fast instead of full Newton"),
            ("dt", "time step"),
            ("ramp", "the clamp's ramp"),
            ("spectral", "spectral columns"),
            ("cells", "full-space FEM resolution"),
        ] {
            let start = if knob == "cells" { None } else { base };
            let line: Vec<String> = start
                .into_iter()
                .chain(here.iter().copied().filter(|r| r.knob == knob))
                .map(|r| match &r.failed {
                    Some(_) => format!("{}: not built", r.setting),
                    None => {
                        format!("{}: {:.1} %, {:.2} ms", r.setting, 100.0 * r.error, r.ms_per_step)
                    }
                })
                .collect();
            if line.len() > 1 {
                s.push_str(&format!("- {what}: {}\n", line.join(" → ")));
            }
        }
        let fem_static: Vec<String> = here
            .iter()
            .filter(|r| r.knob == "static" && r.method.starts_with("fem"))
            .map(|r| match &r.failed {
                Some(_) => format!("{}: not built", r.setting),
                None => format!("{}: {:.1} %", r.setting, 100.0 * r.error),
            })
            .collect();
        if !fem_static.is_empty() {
            s.push_str(&format!("- FEM's static sag by resolution: {}\n", fem_static.join(" → ")));
        }
        s.push_str(
            "\n| method | knob | setting | error | ms/step | energy drift | DOFs | rolled back |\n\
             |---|---|---|---:|---:|---:|---:|---:|\n",
        );
        for r in &here {
            if let Some(why) = &r.failed {
                s.push_str(&format!(
                    "| {} | {} | {} | not built: {} | | | | |\n",
                    r.method,
                    r.knob,
                    r.setting,
                    why.replace('|', "/")
                ));
                continue;
            }
            s.push_str(&format!(
                "| {} | {} | {} | {:.2} % | {:.2} | {} | {} | {} |\n",
                r.method,
                r.knob,
                r.setting,
                100.0 * r.error,
                r.ms_per_step,
                r.energy_drift.map_or("n/a".into(), |d| format!("{:+.2} %", 100.0 * d)),
                r.dofs,
                r.rolled_back
            ));
        }
    }
    s
}

/// The truth's resolution and its convergence check, dynamic and static.
fn truth_lines(rows: &[&Row]) -> String {
    let mut s = String::new();
    for r in rows.iter().filter(|r| r.method == "fem (truth)") {
        let what = if r.knob == "static" { "Static truth" } else { "Truth" };
        let mesh = r.fem.map_or(String::new(), |f| {
            format!(" (finer mesh: {:.1} mm cells, {} tets)", 1e3 * f.cell, f.tets)
        });
        s.push_str(&format!("- {what}: {}{mesh}", r.setting));
        match r.convergence {
            Some(c) => {
                let verdict = if c.converged {
                    "converged".to_string()
                } else {
                    "**did not converge**: read this scene's errors as bounded by the truth's own \
                     uncertainty, or raise its `scene_truth_cells`"
                        .to_string()
                };
                s.push_str(&format!(
                    "; its two resolutions differ by {:.1} % (tolerance {:.0} %): {verdict}",
                    100.0 * c.change,
                    100.0 * c.tolerance
                ));
                if c.unconverged_steps > 0 {
                    s.push_str(&format!(
                        "; Newton ended above its tolerance in {} steps",
                        c.unconverged_steps
                    ));
                }
            }
            None => s.push_str("; no convergence check (a single resolution)"),
        }
        s.push_str(".\n");
    }
    if !s.is_empty() {
        s.push('\n');
    }
    s
}

/// Rows: each basis; columns: each (pins, degree) measured; cells: dynamic error, static
/// error where the scene is clamped, and ms per step.
fn basis_table(rows: &[&Row]) -> String {
    let grid: Vec<&Row> = rows.iter().copied().filter(|r| r.knob == "basis").collect();
    if grid.is_empty() {
        return String::new();
    }
    let mut columns: Vec<(String, usize)> = Vec::new();
    let mut bases: Vec<&str> = Vec::new();
    for r in &grid {
        let c = (r.pins.clone(), r.degree);
        if !columns.contains(&c) {
            columns.push(c);
        }
        if !bases.contains(&r.basis.as_str()) {
            bases.push(&r.basis);
        }
    }
    columns.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let has_static = rows.iter().any(|r| r.knob == "static");
    let what = if has_static { "dynamic / static error (ms/step)" } else { "error (ms/step)" };
    let mut s = format!("Basis × pins, {what}:\n\n| basis |");
    for (pins, degree) in &columns {
        let pins = if pins.is_empty() { String::new() } else { format!("{pins}, ") };
        s.push_str(&format!(" {pins}degree {degree} |"));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(columns.len()));
    s.push('\n');
    for basis in bases {
        s.push_str(&format!("| {basis} |"));
        for (pins, degree) in &columns {
            let find = |knob: &str| {
                rows.iter().copied().find(|r| {
                    r.knob == knob && r.basis == basis && &r.pins == pins && r.degree == *degree
                })
            };
            match find("basis") {
                Some(r) => {
                    let stat = find("static")
                        .map(|st| format!(" / {:.1} %", 100.0 * st.error))
                        .unwrap_or_default();
                    s.push_str(&format!(
                        " {:.1} %{stat} ({:.2}) |",
                        100.0 * r.error,
                        r.ms_per_step
                    ));
                }
                None => s.push_str(" |"),
            }
        }
        s.push('\n');
    }
    s
}
