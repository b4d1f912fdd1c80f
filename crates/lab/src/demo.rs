//! `physskin demo`: the whole chain on this machine in a few minutes.

use std::path::Path;

use anyhow::{Context, Result, ensure};
use physskin_runtime::{Scene, SceneOverrides};
use physskin_train::{PretrainConfig, TrainConfig};

use crate::Progress;

const PRETRAIN_CONFIG: &str = include_str!("../../../configs/demo_pretrain.toml");
const TRAIN_CONFIG: &str = include_str!("../../../configs/demo.toml");
const SCENE: &str = include_str!("../../../configs/scenes/drop.toml");

/// Sets `table.key = value` in a TOML document (the demo points its configs at its own
/// output directory).
fn with(text: &str, table: &str, key: &str, value: &Path) -> Result<String> {
    let mut doc: toml::Table = toml::from_str(text)?;
    let t = doc.entry(table).or_insert_with(|| toml::Value::Table(Default::default()));
    t.as_table_mut()
        .context("config table")?
        .insert(key.into(), toml::Value::String(value.display().to_string()));
    Ok(toml::to_string(&doc)?)
}

/// Shapes → prepared samples → pre-trained encoder → trained decoder → export → drop an
/// unseen torus onto the floor; prints where the frames are.
pub fn run(
    out: &Path,
    device: &burn::prelude::Device,
    pretrained: Option<&Path>,
    progress: &dyn Progress,
) -> Result<()> {
    // The configs' relative paths would be taken from configs/; the demo's own are absolute.
    let out = &std::path::absolute(out)?;
    let model = match pretrained {
        Some(model) => {
            println!(
                "[1-5/6] using the pre-trained model {} (no data, no training)",
                model.display()
            );
            physskin_runtime::LoadedModel::load(model, device)?;
            model.to_path_buf()
        }
        None => train_demo_model(out, device, progress)?,
    };
    drop_torus(out, &model, device, progress)
}

/// Steps 1–5: data, pre-training, training and export; returns the exported model.
fn train_demo_model(
    out: &Path,
    device: &burn::prelude::Device,
    progress: &dyn Progress,
) -> Result<std::path::PathBuf> {
    let shapes = out.join("shapes");
    println!("[1/6] generating 26 procedural shapes (13 families) in {}", shapes.display());
    physskin_geom::write_procedural_corpus(&shapes, 26, 1)?;

    let prepared = out.join("prepared");
    println!("[2/6] sampling them once into {}", prepared.display());
    let entries = physskin_geom::prepare_corpus(
        &shapes.join("manifest.tsv"),
        &prepared,
        &Default::default(),
        &|_, _, _| {},
    )?;
    ensure!(
        entries.iter().all(|e| e.output.is_some()),
        "some shapes failed to prepare: see {}",
        prepared.join("index.tsv").display()
    );

    println!("[3/6] pre-training the encoder by occupancy (configs/demo_pretrain.toml)");
    let text = with(&with(PRETRAIN_CONFIG, "data", "prepared", &prepared)?, "run", "out_dir", out)?;
    let pcfg = PretrainConfig::from_toml(&text, Path::new("configs/demo_pretrain.toml"))?;
    let pre =
        physskin_train::pretrain(&pcfg, device, &mut progress.pretrain(pcfg.pretrain.log_every))?;
    progress.pretrained(&pre);

    println!("[4/6] training the skinning decoder (configs/demo.toml)");
    let text = with(
        &with(&with(TRAIN_CONFIG, "data", "dir", &shapes)?, "run", "out_dir", out)?,
        "model",
        "encoder_run",
        &pre.run_dir,
    )?;
    let cfg = TrainConfig::from_toml(&text, Path::new("configs/demo.toml"))?;
    let summary = physskin_train::train(
        &cfg,
        device,
        physskin_train::Start::Restart,
        &mut progress.train(cfg.train.log_every),
    )?;
    progress.trained(&summary);

    let model = out.join("model.psk");
    println!("[5/6] exporting {} to {}", summary.run_dir.display(), model.display());
    physskin_train::export_run(&summary.run_dir, &model, device)?;
    Ok(model)
}

/// Step 6: the unseen torus dropped with `model`.
fn drop_torus(
    out: &Path,
    model: &Path,
    device: &burn::prelude::Device,
    progress: &dyn Progress,
) -> Result<()> {
    println!("[6/6] dropping an unseen torus (configs/scenes/drop.toml)");
    let overrides = SceneOverrides {
        out: Some(out.join("frames")),
        model: Some(model.to_path_buf()),
        ..SceneOverrides::default()
    };
    let scene = Scene::from_toml_with(SCENE, Path::new("configs/scenes/drop.toml"), &overrides)?;
    let result = physskin_runtime::simulate(&scene, device, &mut progress.frames())
        .context("simulating the demo scene")?;
    progress.simulated(&result);
    let floor = scene.floor.as_ref().map_or(0.0, |f| f.height);
    ensure!(
        result.rolled_back == 0,
        "{} steps were rolled back (see frames.csv)",
        result.rolled_back
    );
    println!(
        "done: the torus fell from {:+.3} m to a lowest point of {:+.4} m (floor {floor:+.3} m, {:.2} % of its size below it).\nframes: {}/torus_0000.obj … torus_{:04}.obj (open them in Blender as an OBJ sequence)",
        result.initial_min_height,
        result.min_height,
        100.0 * ((floor - result.min_height).max(0.0)) / result.size,
        result.out_dir.display(),
        result.frames
    );
    Ok(())
}
