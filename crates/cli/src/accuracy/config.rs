//! `configs/accuracy.toml`: models, scenes, knob sweeps, FEM resolutions and the
//! per-object baseline, read with defaults and unknown keys refused.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

/// `configs/accuracy.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccuracyConfig {
    /// Exported models to compare (one per handle count m), from the config's folder.
    pub models: Vec<ModelEntry>,
    /// Scenes to run, of "cantilever", "bent_rod", "blob", "twist", "drop" (all by default).
    pub scenes: Vec<String>,
    /// Simulated seconds per dynamic scene.
    pub duration: f64,
    /// Matched times at which the surfaces are compared, per scene.
    pub samples: usize,
    /// Cubature counts swept (others at `baseline`).
    pub cubature: Vec<usize>,
    /// Newton iteration caps swept.
    pub newton_iterations: Vec<usize>,
    /// Newton tolerances swept (fractions of the body size).
    pub tolerance: Vec<f64>,
    /// Time steps swept, s.
    pub dt: Vec<f64>,
    /// FEM resolutions (cells across the shape's thinnest side) for the coarse-FEM rows.
    pub fem_cells: Vec<usize>,
    /// The ground truth's resolution and time step.
    pub truth_cells: usize,
    /// Ground-truth time step, s.
    pub truth_dt: f64,
    /// The baseline setting each sweep varies one knob of.
    pub baseline: Baseline,
    /// A per-object baseline (Simplicits-style: a decoder trained on this shape alone), if
    /// given.
    pub per_object: Option<PerObject>,
}

/// `[per_object]`: train a decoder on each scene's shape alone and measure it too.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerObject {
    /// The pre-training run whose frozen encoder the decoder uses, from the config's folder.
    pub encoder_run: PathBuf,
    /// Optimiser steps per shape.
    #[serde(default = "default_per_object_steps")]
    pub steps: usize,
    /// Handles m.
    #[serde(default = "default_per_object_handles")]
    pub handles: usize,
}

fn default_per_object_steps() -> usize {
    300
}

fn default_per_object_handles() -> usize {
    8
}

/// One model to measure.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEntry {
    /// Row label (e.g. "m = 8").
    pub label: String,
    /// Exported model file.
    pub path: PathBuf,
}

/// The setting the sweeps start from.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Baseline {
    /// Cubature points.
    pub cubature: usize,
    /// Newton iterations.
    pub newton_iterations: usize,
    /// Time step, s.
    pub dt: f64,
    /// Newton tolerance (fraction of the body size).
    pub tolerance: f64,
}

impl Default for Baseline {
    fn default() -> Self {
        Baseline { cubature: 1000, newton_iterations: 8, dt: 1.0 / 60.0, tolerance: 1e-4 }
    }
}

impl Default for AccuracyConfig {
    fn default() -> Self {
        AccuracyConfig {
            models: vec![ModelEntry { label: "demo".into(), path: "runs/demo/model.psk".into() }],
            scenes: SCENES.iter().map(|s| s.to_string()).collect(),
            duration: 1.0,
            samples: 10,
            cubature: vec![250, 500, 1000, 2000, 4000],
            newton_iterations: vec![1, 2, 4, 10],
            tolerance: vec![1e-3, 1e-5, 1e-6],
            dt: vec![1.0 / 120.0, 1.0 / 60.0, 1.0 / 30.0, 1.0 / 15.0],
            fem_cells: vec![2, 4],
            truth_cells: 6,
            truth_dt: 1.0 / 120.0,
            baseline: Baseline::default(),
            per_object: None,
        }
    }
}

impl AccuracyConfig {
    /// Reads a config file (model paths from its folder) and checks every value.
    pub fn from_file(path: &Path) -> Result<AccuracyConfig> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the accuracy config", path.display()))?;
        let mut c: AccuracyConfig =
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        for m in &mut c.models {
            m.path = physskin_geom::io::paths::resolve_input(path, &m.path);
        }
        if let Some(p) = &mut c.per_object {
            p.encoder_run = physskin_geom::io::paths::resolve_input(path, &p.encoder_run);
        }
        c.check().with_context(|| format!("{}", path.display()))?;
        Ok(c)
    }

    /// The `--quick` variant: a few minutes on 2 cores (the test suite runs it).
    pub fn quick(models: Vec<ModelEntry>) -> AccuracyConfig {
        AccuracyConfig {
            models,
            scenes: ["cantilever", "twist", "drop"].map(String::from).to_vec(),
            duration: 0.4,
            samples: 4,
            cubature: vec![100, 400],
            newton_iterations: vec![1, 8],
            tolerance: vec![1e-5],
            dt: vec![1.0 / 60.0],
            fem_cells: vec![1, 2],
            truth_cells: 4,
            truth_dt: 1.0 / 120.0,
            baseline: Baseline {
                cubature: 400,
                newton_iterations: 8,
                dt: 1.0 / 60.0,
                tolerance: 1e-4,
            },
            per_object: None,
        }
    }

    fn check(&self) -> Result<()> {
        if let Some(bad) = self.scenes.iter().find(|s| !SCENES.contains(&s.as_str())) {
            bail!("scenes: {bad:?} is not one of {SCENES:?}");
        }
        if self.models.is_empty() {
            bail!("models is empty: list at least one exported model");
        }
        if let Some(p) = &self.per_object
            && (p.steps == 0 || p.handles == 0)
        {
            bail!("per_object.steps and per_object.handles must be at least 1");
        }
        if !(self.duration > 0.0 && self.duration <= 60.0) || self.samples == 0 {
            bail!("duration must lie in (0, 60] s and samples ≥ 1");
        }
        let all_dt = self.dt.iter().chain([&self.truth_dt, &self.baseline.dt]);
        if let Some(dt) = all_dt.into_iter().find(|d| !(**d > 0.0 && **d <= 1.0)) {
            bail!("dt = {dt} must lie in (0, 1] s");
        }
        if self.cubature.iter().chain([&self.baseline.cubature]).any(|&c| c < 4) {
            bail!("cubature counts must be at least 4");
        }
        if self.newton_iterations.iter().chain([&self.baseline.newton_iterations]).any(|&n| n == 0)
        {
            bail!("newton_iterations must be at least 1");
        }
        let all_tol = self.tolerance.iter().chain([&self.baseline.tolerance]);
        if let Some(t) = all_tol.into_iter().find(|t| !(**t > 0.0 && **t < 1.0)) {
            bail!("tolerance = {t} must lie in (0, 1) (a fraction of the body size)");
        }
        if self.fem_cells.iter().chain([&self.truth_cells]).any(|&c| !(1..=32).contains(&c)) {
            bail!("fem_cells and truth_cells must lie in 1..=32");
        }
        Ok(())
    }
}

/// The study's scenes.
pub const SCENES: [&str; 5] = ["cantilever", "bent_rod", "blob", "twist", "drop"];
