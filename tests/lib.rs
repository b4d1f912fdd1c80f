//! Cross-crate tests live in `tests/tests/`; this library holds their shared helpers.

use burn::prelude::Device;

/// The device and scratch folders every test uses, from the one helper all crates share
/// (`PHYSSKIN_TEST_BACKEND`; wgpu with `--features physskin-testkit/wgpu`).
pub use physskin_testkit::{temp_dir, test_device};

/// A tiny model trained for a few steps on 3 procedural shapes and exported into `dir`
/// (`dir/model.psk`): enough for tests that exercise the runtime, not for realism.
pub fn quick_model(dir: &std::path::Path, device: &Device) -> std::path::PathBuf {
    quick_model_with(dir, 4, device)
}

/// [`quick_model`] with `handles` columns.
pub fn quick_model_with(
    dir: &std::path::Path,
    handles: usize,
    device: &Device,
) -> std::path::PathBuf {
    quick_model_trained(dir, handles, "", device)
}

/// [`quick_model_with`] with `train_keys` added to its `[train]` table (e.g.
/// `nested_handles = [2]`).
pub fn quick_model_trained(
    dir: &std::path::Path,
    handles: usize,
    train_keys: &str,
    device: &Device,
) -> std::path::PathBuf {
    use std::path::Path;
    let shapes = dir.join("shapes");
    physskin_geom::write_procedural_corpus(&shapes, 3, 5).unwrap();
    let encoder = quick_encoder(dir, &shapes, device);
    let cfg_text = format!(
        "[run]\nname = \"quick\"\nout_dir = \"{}\"\nseed = 1\n[data]\ndir = \"{}\"\n\
         validation_shapes = 1\ninterior_resolution = 12\nsurface_points = 600\n\
         [model]\nencoder_run = \"{}\"\n[model.decoder]\nhandles = {handles}\nwidth = 16\nheads = 2\n\
         handle_tokens = 4\nmlp = [32]\n[train]\nsteps = 4\npoints_per_step = 100\n\
         transforms_per_step = 16\ncheckpoint_every = 4\nlog_every = 100\nvalidation_points = 200\n\
         {train_keys}",
        dir.display(),
        shapes.display(),
        encoder.display()
    );
    let cfg = physskin_train::TrainConfig::from_toml(&cfg_text, Path::new("quick.toml")).unwrap();
    physskin_train::train(&cfg, device, physskin_train::Start::Restart, &mut |_| {}).unwrap();
    let model = dir.join("model.psk");
    physskin_train::export_run(&dir.join("quick"), &model, device).unwrap();
    model
}

/// A tiny encoder pre-trained for two steps on the meshes of `shapes` (with a
/// `manifest.tsv`), in `dir/encoder`; returns its run directory.
pub fn quick_encoder(
    dir: &std::path::Path,
    shapes: &std::path::Path,
    device: &Device,
) -> std::path::PathBuf {
    use std::path::Path;
    let prepared = dir.join("prepared");
    let prep = physskin_geom::PrepareConfig { occupancy_points: 200, ..Default::default() };
    physskin_geom::prepare_corpus(&shapes.join("manifest.tsv"), &prepared, &prep, &|_, _, _| {})
        .unwrap();
    let pre_text = format!(
        "[run]\nname = \"encoder\"\nout_dir = \"{}\"\n[data]\nprepared = \"{}\"\n\
         [model.encoder]\ninput_points = 200\nlatents = 8\nwidth = 16\nheads = 2\nlayers = 1\nlocality = [0.3, 0.0]\n\
         [pretrain]\nsteps = 2\nshapes_per_step = 2\nqueries_per_step = 64\nvalidate_every = 2\n\
         checkpoint_every = 2\n",
        dir.display(),
        prepared.display()
    );
    let pre_cfg =
        physskin_train::PretrainConfig::from_toml(&pre_text, Path::new("pre.toml")).unwrap();
    physskin_train::pretrain(&pre_cfg, device, &mut |_| {}).unwrap().run_dir
}

/// Every parameter value (as bits, in module order) of the checkpoint at `step` of the run
/// in `run`: what must match between two runs that should agree. The checkpoint files also
/// hold parameter ids, which differ between processes, so their bytes cannot be compared.
pub fn checkpoint_weights(run: &std::path::Path, step: usize) -> Vec<u32> {
    use burn::module::{Module, ModuleVisitor, Param};
    use burn::prelude::*;
    struct Values(Vec<u32>);
    impl ModuleVisitor for Values {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let v = param.val().into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
            self.0.extend(v.iter().map(|x| x.to_bits()));
        }
    }
    let (latest, dir) = physskin_train::latest_checkpoint(run).unwrap();
    assert_eq!(latest, step, "{}: newest checkpoint", run.display());
    let cfg = physskin_train::TrainConfig::from_run(run).unwrap();
    let device = test_device();
    let bytes = std::fs::read(dir.join("model.bpk")).unwrap();
    let record =
        burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)).unwrap();
    let decoder =
        physskin_model::SkinningDecoder::init(&cfg.model.decoder, cfg.model.encoder.width, &device)
            .load_record(record);
    let mut values = Values(Vec::new());
    decoder.visit(&mut values);
    values.0
}
