//! `pareto.png`: error against ms per step on log axes, one panel per scene, for the dynamic
//! rows (the static sag rows and the truth itself are in the report). Each method is one
//! colour: its rows as dots and its Pareto front (the rows no other row of the method beats
//! in both error and cost) joined by a line, named in the legend. Drawn with
//! `plotters`; the labels use a TrueType font read from the system (`crate::plot_style`).

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use super::Row;

/// Panel size, pixels.
const PANEL: (u32, u32) = (640, 460);

/// The families the legend names: (label, colour, which rows).
type Family = (&'static str, RGBColor, fn(&Row) -> bool);

fn families() -> Vec<Family> {
    vec![
        ("full-space FEM", RGBColor(200, 40, 40), |r| r.method == "fem"),
        ("learned, spring pins", RGBColor(150, 150, 150), |r| {
            r.method == "subspace" && r.pins == "spring"
        }),
        ("learned", RGBColor(30, 90, 200), |r| {
            r.method == "subspace" && r.pins != "spring" && r.degree == 0 && r.spectral == 0
        }),
        ("learned + spectral", RGBColor(110, 60, 220), |r| {
            r.method == "subspace" && r.pins != "spring" && r.degree == 0 && r.spectral > 0
        }),
        ("learned + degree 1", RGBColor(20, 160, 160), |r| {
            r.method == "subspace" && r.pins != "spring" && r.degree == 1
        }),
        ("learned + degree ≥ 2", RGBColor(20, 140, 40), |r| {
            r.method == "subspace" && r.pins != "spring" && r.degree >= 2 && r.spectral == 0
        }),
        ("learned + degree ≥ 2 + spectral", RGBColor(120, 170, 30), |r| {
            r.method == "subspace" && r.pins != "spring" && r.degree >= 2 && r.spectral > 0
        }),
        ("polynomial only", RGBColor(230, 140, 20), |r| {
            r.method == "polynomial" && r.pins != "spring"
        }),
        ("per-object", RGBColor(140, 60, 170), |r| r.method == "per-object" && r.pins != "spring"),
    ]
}

/// The rows no other row beats in both cost and error, by increasing cost.
fn pareto(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in points {
        if front.last().is_none_or(|l| p.1 < l.1) {
            front.push(p);
        }
    }
    front
}

/// Writes the plot of `rows`; rows with zero error (the truth) sit on the bottom edge.
pub fn write(rows: &[Row], path: &Path) -> Result<()> {
    crate::plot_style::register()?;
    let mut scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    let cols = scenes.len().clamp(1, 2);
    let panel_rows = scenes.len().div_ceil(cols).max(1);
    let size = (PANEL.0 * cols as u32, PANEL.1 * panel_rows as u32);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        root.fill(&WHITE)?;
        let panels = root.split_evenly((panel_rows, cols));
        for (panel, scene) in panels.iter().zip(&scenes) {
            let here: Vec<&Row> = rows
                .iter()
                .filter(|r| r.scene == *scene && r.knob != "static" && r.method != "fem (truth)")
                .filter(|r| r.failed.is_none() && r.ms_per_step > 0.0 && r.error.is_finite())
                .collect();
            let floor: f64 = 1e-3;
            let (mut x0, mut x1, mut y1) = (f64::INFINITY, 0.0f64, floor);
            for r in &here {
                x0 = x0.min(r.ms_per_step);
                x1 = x1.max(r.ms_per_step);
                y1 = y1.max(r.error);
            }
            if here.is_empty() {
                (x0, x1) = (0.1, 10.0);
            }
            let x_range = (x0 / 1.5)..(x1 * 1.5);
            let y_range = floor..(y1 * 1.5).max(2.0 * floor);
            let mut chart = ChartBuilder::on(panel)
                .caption(*scene, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(62)
                .build_cartesian_2d(x_range.log_scale(), y_range.log_scale())?;
            chart
                .configure_mesh()
                .x_desc("ms per step (log)")
                .y_desc("error against the FEM truth (log)")
                .x_label_formatter(&|v| format!("{v}"))
                .y_label_formatter(&|v| {
                    let pct = 100.0 * v;
                    if pct >= 1.0 { format!("{pct:.0} %") } else { format!("{pct:.1} %") }
                })
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            for (label, colour, member) in families() {
                let points: Vec<(f64, f64)> = here
                    .iter()
                    .filter(|r| member(r))
                    .map(|r| (r.ms_per_step, r.error.max(floor)))
                    .collect();
                if points.is_empty() {
                    continue;
                }
                let front = pareto(points.clone());
                crate::plot_style::family(&mut chart, label, colour, front, &points, 3)?;
            }
            crate::plot_style::legend(&mut chart)?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow!("{e}")).with_context(|| format!("drawing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_keeps_only_unbeaten_rows() {
        let f = pareto(vec![(1.0, 0.5), (2.0, 0.6), (3.0, 0.2), (0.5, 0.9), (4.0, 0.2)]);
        assert_eq!(f, vec![(0.5, 0.9), (1.0, 0.5), (3.0, 0.2)]);
    }
}
