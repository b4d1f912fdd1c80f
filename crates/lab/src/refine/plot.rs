//! `curves.png` of the refinement study: log10 Ω_orth, κ_log, H_spec and the modal f1 ratio
//! with the runtime's basis and with the learned columns alone (means over the shapes)
//! against the budget in seconds, one line per start.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use super::study::{GENERALISING, GENERALISING_MODAL, SCRATCH, StudyRow, means_keys};

/// One panel: its title and the value it plots.
type Metric = (&'static str, fn(&StudyRow) -> f64);

/// One start's line: its label, colour and (budget, mean) points.
type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// Writes the four panels.
pub fn write(rows: &[StudyRow], path: &Path) -> Result<()> {
    crate::plot_style::register()?;
    let metrics: [Metric; 5] = [
        ("log10 Ω_orth [×1e-2] (lower is better)", |r| r.omega_orth_e2.log10()),
        ("κ_log (1 = orthonormal)", |r| r.kappa_log),
        ("H_spec (1 = balanced)", |r| r.h_spec),
        ("modal f1 / FEM, runtime basis (1 = exact)", |r| r.modal_ratio_f1),
        ("modal f1 / FEM, learned columns alone", |r| r.modal_ratio_f1_learned),
    ];
    let starts = [
        (GENERALISING, RGBColor(30, 90, 200)),
        (GENERALISING_MODAL, RGBColor(20, 150, 90)),
        (SCRATCH, RGBColor(140, 60, 170)),
    ];
    let root = BitMapBackend::new(path, (1800, 920)).into_drawing_area();
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        root.fill(&WHITE)?;
        let x1 = rows.iter().map(|r| r.budget_s).fold(1.0f64, f64::max) * 1.05;
        for (panel, (title, value)) in root.split_evenly((2, 3)).iter().zip(metrics) {
            let series: Vec<Series> = starts
                .iter()
                .map(|&(start, colour)| {
                    let points = means_keys(rows)
                        .into_iter()
                        .filter(|(s, _)| s == start)
                        .filter_map(|(_, b)| {
                            let v: Vec<f64> = rows
                                .iter()
                                .filter(|r| r.start == start && r.budget_s == b)
                                .map(value)
                                .filter(|v| v.is_finite())
                                .collect();
                            (!v.is_empty()).then(|| (b, v.iter().sum::<f64>() / v.len() as f64))
                        })
                        .collect();
                    (start, colour, points)
                })
                .collect();
            let ys = series.iter().flat_map(|s| s.2.iter().map(|p| p.1));
            let (y0, y1) =
                ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
            let (y0, y1) = if y0.is_finite() { (y0, y1) } else { (0.0, 1.0) };
            let pad = ((y1 - y0) * 0.1).max(1e-4 * y1.abs().max(1e-3));
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 20))
                .margin(14)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..x1, (y0 - pad)..(y1 + pad))?;
            chart
                .configure_mesh()
                .x_desc("wall-time budget, s")
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            for (start, colour, points) in series {
                if !points.is_empty() {
                    crate::plot_style::family(
                        &mut chart,
                        start,
                        colour,
                        points.clone(),
                        &points,
                        4,
                    )?;
                }
            }
            crate::plot_style::legend(&mut chart)?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow!("{e}")).with_context(|| format!("drawing {}", path.display()))
}
