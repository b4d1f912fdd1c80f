//! `physskin demo`: the whole chain on this machine in a few minutes.

use std::path::Path;

use anyhow::{Context, Result, ensure};
use physskin_runtime::Scene;
use physskin_train::TrainConfig;

use crate::backend::{self, Backend};

const TRAIN_CONFIG: &str = include_str!("../../../configs/demo.toml");
const SCENE: &str = include_str!("../../../configs/scenes/drop.toml");

/// Shapes → train → export → drop an unseen torus onto the floor; prints where the frames are.
pub fn run(out: &Path, backend: Backend) -> Result<()> {
    let device = backend::device(backend)?;
    let shapes = out.join("shapes");
    println!("[1/4] generating 15 procedural training shapes in {}", shapes.display());
    physskin_geom::write_procedural_corpus(&shapes, 15, 1)?;

    println!("[2/4] training the tiny skinning field (configs/demo.toml)");
    let mut cfg = TrainConfig::from_toml(TRAIN_CONFIG, Path::new("configs/demo.toml"))?;
    cfg.data.dir = shapes;
    cfg.run.out_dir = out.to_path_buf();
    let summary =
        physskin_train::train(&cfg, &device, &mut crate::print_step(cfg.train.log_every))?;
    crate::print_train_summary(&summary);

    let model = out.join("model.psk");
    println!("[3/4] exporting {} to {}", summary.run_dir.display(), model.display());
    physskin_train::export_run(&summary.run_dir, &model, &device)?;

    println!("[4/4] dropping an unseen torus (configs/scenes/drop.toml)");
    let mut scene = Scene::from_toml(SCENE, Path::new("configs/scenes/drop.toml"))?;
    scene.output.dir = out.join("frames");
    scene.objects.iter_mut().for_each(|o| o.model = model.clone());
    let result = physskin_runtime::simulate(&scene, &device, &mut crate::print_frame())
        .context("simulating the demo scene")?;
    crate::print_sim_summary(&result);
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
