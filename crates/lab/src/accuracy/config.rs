//! `configs/accuracy.toml`: models, scenes, knob sweeps, FEM resolutions and the
//! per-object baseline, read with defaults and unknown keys refused.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

pub use super::scene::{BUILT_IN, SceneEntry};

/// `configs/accuracy.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccuracyConfig {
    /// Exported models to compare (one per handle count m), from the config's folder; none
    /// given: a `--scene`'s own model, else [`DEFAULT_MODEL`].
    pub models: Vec<ModelEntry>,
    /// Scenes to run: built-in names ("cantilever", "bent_rod", "blob", "twist", "drop":
    /// the files under `configs/scenes/accuracy/`, all five by default) or scene files, from
    /// the config's folder: any scene with one deformable object.
    #[serde(deserialize_with = "scene_entries")]
    pub scenes: Vec<SceneEntry>,
    /// `--object`: replaces the source of every scene's object.
    #[serde(skip)]
    pub object: Option<PathBuf>,
    /// Simulated seconds per dynamic scene.
    pub duration: f64,
    /// Matched times at which the surfaces are compared, per scene.
    pub samples: usize,
    /// Cubature counts swept (others at `baseline`).
    pub cubature: Vec<usize>,
    /// Degrees of the moments the cubature weights match, swept (0 = nearest-sample).
    pub cubature_moments: Vec<usize>,
    /// Newton iteration caps swept.
    pub newton_iterations: Vec<usize>,
    /// Newton tolerances swept (fractions of the body size).
    pub tolerance: Vec<f64>,
    /// Time steps swept, s.
    pub dt: Vec<f64>,
    /// Polynomial degrees of the hybrid basis, each measured with every model.
    pub polynomial_degree: Vec<usize>,
    /// Degrees of the polynomial-only basis (no learned columns), the honest baseline.
    pub polynomial_only: Vec<usize>,
    /// Spectral column counts swept (the shape's Laplacian eigenfunctions, others at
    /// `baseline`).
    pub spectral_columns: Vec<usize>,
    /// How pins enter, each measured with every basis: "clamp" (in the basis) and/or
    /// "spring" (the penalty).
    pub pins: Vec<String>,
    /// Clamp ramp lengths swept (fractions of the object's size), with each shape of
    /// `clamp_ramp_shape`.
    pub clamp_ramp: Vec<f64>,
    /// Clamp ramp shapes swept: "linear", "smooth".
    pub clamp_ramp_shape: Vec<String>,
    /// FEM resolutions (cells across the shape's thinnest side) for the coarse-FEM rows.
    pub fem_cells: Vec<usize>,
    /// The ground truth's resolution and time step.
    pub truth_cells: usize,
    /// Per scene (by name: a built-in one or a scene file's stem), a truth resolution other
    /// than `truth_cells`: a shape whose FEM converges slowly (the blob) gets a finer one
    /// without making every scene pay for it.
    pub scene_truth_cells: std::collections::BTreeMap<String, usize>,
    /// Ground-truth time step, s.
    pub truth_dt: f64,
    /// The truth converged when its two resolutions' surface displacements differ by at
    /// most this (relative L2); else the report says it did not.
    pub truth_tolerance: f64,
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
    /// Keep only the first this many learned columns (a nested model's prefix, the scene
    /// object's `handles`); absent: all of them.
    #[serde(default)]
    pub handles: Option<usize>,
}

/// The setting the sweeps start from.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Baseline {
    /// Cubature points.
    pub cubature: usize,
    /// Degree of the moments the cubature weights match (0 = nearest-sample weights).
    pub cubature_moments: usize,
    /// Newton iterations.
    pub newton_iterations: usize,
    /// Time step, s.
    pub dt: f64,
    /// Newton tolerance (fraction of the body size).
    pub tolerance: f64,
    /// Polynomial degree of the hybrid basis.
    pub polynomial_degree: usize,
    /// Spectral columns beside it.
    pub spectral_columns: usize,
    /// "clamp" or "spring".
    pub pins: String,
    /// Clamp ramp length, a fraction of the object's size.
    pub clamp_ramp: f64,
    /// Clamp ramp shape, "linear" or "smooth".
    pub clamp_ramp_shape: String,
}

impl Default for Baseline {
    fn default() -> Self {
        let bake = physskin_runtime::BakeSettings::default();
        Baseline {
            cubature: 1000,
            cubature_moments: bake.cubature_moments,
            newton_iterations: 8,
            dt: 1.0 / 60.0,
            tolerance: 1e-4,
            polynomial_degree: bake.polynomial_degree,
            spectral_columns: bake.spectral_columns,
            pins: "clamp".into(),
            clamp_ramp: bake.clamp_ramp.length,
            clamp_ramp_shape: "smooth".into(),
        }
    }
}

impl Default for AccuracyConfig {
    fn default() -> Self {
        AccuracyConfig {
            models: Vec::new(),
            scenes: BUILT_IN.iter().map(|b| SceneEntry::BuiltIn(b)).collect(),
            object: None,
            duration: 1.0,
            samples: 10,
            cubature: vec![250, 500, 1000, 2000, 4000],
            cubature_moments: vec![0, 2, 4],
            newton_iterations: vec![1, 2, 4, 10],
            tolerance: vec![1e-3, 1e-5, 1e-6],
            dt: vec![1.0 / 120.0, 1.0 / 60.0, 1.0 / 30.0, 1.0 / 15.0],
            polynomial_degree: vec![0, 1, 2],
            polynomial_only: vec![1, 2, 3],
            spectral_columns: vec![0, 8],
            pins: vec!["clamp".into(), "spring".into()],
            clamp_ramp: vec![0.25, 0.5, 1.0, 2.0],
            clamp_ramp_shape: vec!["linear".into(), "smooth".into()],
            fem_cells: vec![2, 4],
            truth_cells: 6,
            scene_truth_cells: Default::default(),
            truth_dt: 1.0 / 120.0,
            truth_tolerance: DEFAULT_TRUTH_TOLERANCE,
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
        for s in &mut c.scenes {
            if let SceneEntry::File(p) = s {
                *p = physskin_geom::io::paths::resolve_input(path, p);
            }
        }
        if let Some(p) = &mut c.per_object {
            p.encoder_run = physskin_geom::io::paths::resolve_input(path, &p.encoder_run);
        }
        c.check().with_context(|| format!("{}", path.display()))?;
        Ok(c)
    }

    /// The `--quick` variant: a few minutes on 2 cores (the test suite runs it), on three of
    /// the built-in scenes.
    pub fn quick(models: Vec<ModelEntry>) -> AccuracyConfig {
        AccuracyConfig {
            models,
            scenes: ["cantilever", "twist", "drop"].map(SceneEntry::BuiltIn).to_vec(),
            object: None,
            duration: 0.4,
            samples: 4,
            cubature: vec![100, 400],
            cubature_moments: vec![0],
            newton_iterations: vec![1, 8],
            tolerance: vec![1e-5],
            dt: vec![1.0 / 60.0],
            polynomial_degree: vec![0, 2],
            polynomial_only: vec![2],
            spectral_columns: vec![0],
            pins: vec!["clamp".into(), "spring".into()],
            clamp_ramp: vec![0.5],
            clamp_ramp_shape: vec!["linear".into()],
            fem_cells: vec![1, 2],
            truth_cells: 4,
            scene_truth_cells: Default::default(),
            truth_dt: 1.0 / 120.0,
            truth_tolerance: DEFAULT_TRUTH_TOLERANCE,
            baseline: Baseline { cubature: 400, ..Baseline::default() },
            per_object: None,
        }
    }

    /// The truth's resolution for the scene named `scene`.
    pub fn truth_cells_of(&self, scene: &str) -> usize {
        self.scene_truth_cells.get(scene).copied().unwrap_or(self.truth_cells)
    }

    fn check(&self) -> Result<()> {
        if self.scenes.is_empty() {
            bail!(
                "scenes is empty: list scene files (configs/scenes/accuracy/ has the built-in ones)"
            );
        }
        for s in &self.scenes {
            if let SceneEntry::File(p) = s
                && !p.is_file()
            {
                bail!(
                    "scenes: {} is not a scene file (paths are taken from the config's folder) nor \
                     a built-in scene, one of {BUILT_IN:?}",
                    p.display()
                );
            }
        }
        if let Some(m) = self.models.iter().find(|m| m.handles == Some(0)) {
            bail!(
                "models: {:?} has handles = 0; keep at least 1 column, or leave handles out",
                m.label
            );
        }
        if !(self.truth_tolerance > 0.0 && self.truth_tolerance < 1.0) {
            bail!("truth_tolerance = {} must lie in (0, 1)", self.truth_tolerance);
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
        let truths = self.scene_truth_cells.values().chain([&self.truth_cells]);
        if self.fem_cells.iter().chain(truths).any(|&c| !(1..=32).contains(&c)) {
            bail!("fem_cells, truth_cells and scene_truth_cells must lie in 1..=32");
        }
        let moments = self.cubature_moments.iter().chain([&self.baseline.cubature_moments]);
        if let Some(d) = moments.into_iter().find(|&&d| d > 4) {
            bail!("cubature_moments {d} must lie in 0..=4");
        }
        let degrees = self.polynomial_degree.iter().chain(&self.polynomial_only);
        if let Some(d) = degrees.chain([&self.baseline.polynomial_degree]).find(|&&d| d > 4) {
            bail!("polynomial degree {d} must lie in 0..=4");
        }
        let spectral = self.spectral_columns.iter().chain([&self.baseline.spectral_columns]);
        let most = physskin_runtime::MAX_SPECTRAL_COLUMNS;
        if let Some(n) = spectral.into_iter().find(|&&n| n > most) {
            bail!("spectral_columns {n} must lie in 0..={most}");
        }
        if self.polynomial_only.contains(&0) {
            bail!("polynomial_only: degree 0 leaves only the rigid column; use 1 or more");
        }
        let kinds = self.pins.iter().chain([&self.baseline.pins]);
        if let Some(k) = kinds.into_iter().find(|k| k.as_str() != "clamp" && k.as_str() != "spring")
        {
            bail!("pins: {k:?} must be \"clamp\" or \"spring\"");
        }
        if self.pins.is_empty() {
            bail!("pins is empty: list \"clamp\", \"spring\" or both");
        }
        let ramps = self.clamp_ramp.iter().chain([&self.baseline.clamp_ramp]);
        if let Some(r) = ramps.into_iter().find(|r| !(**r > 0.0 && **r <= 100.0)) {
            bail!("clamp_ramp = {r} must lie in (0, 100] (a fraction of the object's size)");
        }
        let shapes = self.clamp_ramp_shape.iter().chain([&self.baseline.clamp_ramp_shape]);
        if let Some(s) =
            shapes.into_iter().find(|s| s.as_str() != "linear" && s.as_str() != "smooth")
        {
            bail!("clamp_ramp_shape: {s:?} must be \"linear\" or \"smooth\"");
        }
        Ok(())
    }
}

/// The model measured when neither the config nor the command line names one (and no
/// `--scene` brings its own): the demo's.
pub const DEFAULT_MODEL: &str = "runs/demo/model.psk";

/// The default `truth_tolerance`: the modal measure's bound on its FEM reference's change
/// between the same two resolutions (`physskin eval`).
pub const DEFAULT_TRUTH_TOLERANCE: f64 = 0.3;

/// `scenes` as written: built-in names or paths (made relative to the config's folder by
/// [`AccuracyConfig::from_file`]).
fn scene_entries<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<SceneEntry>, D::Error> {
    let texts: Vec<String> = Vec::deserialize(d)?;
    Ok(texts.iter().map(|t| SceneEntry::parse(t, Path::new(""))).collect())
}
