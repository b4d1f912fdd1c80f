//! Crash safety of `physskin train` (issue 8): a run killed with SIGKILL at 20 random
//! moments and continued each time with `--resume` finishes, and its loss curve and final
//! weights are bit-identical to an uninterrupted run with the same config and seed.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use physskin_testkit::temp_dir;
use rand::{Rng, SeedableRng};

const BIN: &str = env!("CARGO_BIN_EXE_physskin");

/// A pre-trained (two steps) tiny encoder and four procedural shapes.
fn encoder_and_shapes(dir: &Path) -> (PathBuf, PathBuf) {
    let shapes = dir.join("shapes");
    physskin_geom::write_procedural_corpus(&shapes, 4, 5).unwrap();
    let encoder = physskin_tests::quick_encoder(dir, &shapes, &physskin_testkit::test_device());
    (encoder, shapes)
}

fn train_config(dir: &Path, name: &str, encoder: &Path, shapes: &Path) -> PathBuf {
    let text = format!(
        "[run]\nname = {name:?}\nout_dir = \".\"\nseed = 3\n[data]\ndir = {:?}\n\
         validation_shapes = 1\ninterior_resolution = 12\nsurface_points = 600\n\
         [model]\nencoder_run = {:?}\n[model.decoder]\nhandles = 4\nwidth = 16\nheads = 2\n\
         handle_tokens = 4\nmlp = [32]\n[train]\nsteps = 150\npoints_per_step = 100\n\
         transforms_per_step = 16\ncheckpoint_every = 2\nkeep_checkpoints = 2\nlog_every = 1\n\
         validation_points = 200\n",
        shapes.display().to_string(),
        encoder.display().to_string()
    );
    // Next to the runs: the file's own folder is where its out_dir may point.
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn train(config: &Path, resume: bool) -> Command {
    let mut c = Command::new(BIN);
    c.args(["train", "--config"]).arg(config).stdout(Stdio::piped()).stderr(Stdio::piped());
    if resume {
        c.arg("--resume");
    }
    c
}

/// (step, shape, elastic, orthogonality) per row: everything that must not change.
fn loss_curve(run: &Path) -> Vec<String> {
    std::fs::read_to_string(run.join("metrics.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            [f[0], f[1], f[4], f[5]].join(",")
        })
        .collect()
}

fn final_weights(run: &Path) -> Vec<u32> {
    physskin_tests::checkpoint_weights(run, 150)
}

#[test]
fn sigkill_at_20_random_moments_then_resume_matches_an_uninterrupted_run() {
    let dir = temp_dir("cli-crash");
    let (encoder, shapes) = encoder_and_shapes(&dir);

    let reference = train_config(&dir, "reference", &encoder, &shapes);
    let t0 = Instant::now();
    let out = train(&reference, false).output().unwrap();
    let uninterrupted = t0.elapsed();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let crashy = train_config(&dir, "crashy", &encoder, &shapes);
    let run = dir.join("crashy");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let mut resumed_from = Vec::new();
    for kill in 0..20 {
        let base = physskin_train::latest_checkpoint(&run).map_or(0, |(s, _)| s);
        let mut child = train(&crashy, kill > 0).spawn().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let reader = std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        if rng.random_bool(0.2) {
            // During start-up: reading the config, loading shapes and the encoder.
            std::thread::sleep(std::time::Duration::from_millis(rng.random_range(0..300)));
        } else {
            // During training: a few steps past the checkpoint it resumed from, then a
            // random moment inside a step (the loss, the update or a checkpoint write).
            let target = base + rng.random_range(1..8);
            for line in rx.iter() {
                if let Some(rest) = line.strip_prefix("resuming from step ") {
                    resumed_from.push(rest.split_whitespace().next().unwrap().parse().unwrap());
                }
                let step = line.strip_prefix("step ").and_then(|r| r.split('/').next());
                if step.and_then(|s| s.trim().parse::<usize>().ok()).is_some_and(|s| s >= target) {
                    break;
                }
            }
            std::thread::sleep(std::time::Duration::from_micros(rng.random_range(0..15_000)));
        }
        child.kill().unwrap(); // SIGKILL on Unix
        let status = child.wait().unwrap();
        reader.join().unwrap();
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
        assert!(
            status.code().is_none(),
            "attempt {kill} ended by itself before the kill ({status}): {stderr}"
        );
        // Whatever moment the kill hit, the newest checkpoint is complete and verifies.
        if let Ok((step, ckpt)) = physskin_train::latest_checkpoint(&run) {
            assert_eq!(physskin_train::verify_checkpoint(&ckpt).unwrap(), step);
            assert!(step < 150, "the run finished before the 20th kill; give it more steps");
        }
    }
    assert!(
        resumed_from.windows(2).all(|w| w[0] <= w[1]) && resumed_from.last() > Some(&0),
        "resumed from {resumed_from:?}"
    );
    let out = train(&crashy, true).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let reference_run = dir.join("reference");
    assert_eq!(loss_curve(&run).len(), 150);
    assert_eq!(loss_curve(&run), loss_curve(&reference_run), "loss curves differ");
    assert!(final_weights(&run) == final_weights(&reference_run), "final weights differ");
    // The validation passes, the best checkpoint and (after TensorBoard's purge of the
    // steps each crash lost) the event curves are those of the uninterrupted run too.
    let read = |r: &std::path::Path| std::fs::read_to_string(r.join("validation.csv")).unwrap();
    assert_eq!(read(&run), read(&reference_run), "validation.csv differs");
    let best = |r: &std::path::Path| physskin_train::best_checkpoint(r).map(|b| b.0);
    assert!(best(&run).is_some() && best(&run) == best(&reference_run), "best checkpoints differ");
    let curve = |r: &std::path::Path| {
        physskin_train::read_scalars(&r.join("tensorboard")).unwrap()["loss/elastic"].clone()
    };
    assert_eq!(curve(&run), curve(&reference_run), "TensorBoard curves differ");
    eprintln!("uninterrupted {uninterrupted:?}; resumed from steps {resumed_from:?}");
}

#[test]
fn train_refuses_to_overwrite_a_run_and_a_changed_config_on_resume() {
    let dir = temp_dir("cli-refuse");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    let config = train_config(&dir, "run", &encoder, &shapes);
    let text = std::fs::read_to_string(&config).unwrap().replace("steps = 150", "steps = 4");
    std::fs::write(&config, &text).unwrap();
    assert!(train(&config, false).output().unwrap().status.success());

    let again = train(&config, false).output().unwrap();
    let e = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success() && e.contains("--resume") && e.contains("step 4"), "{e}");

    std::fs::write(&config, text.replace("seed = 3", "seed = 4")).unwrap();
    let changed = train(&config, true).output().unwrap();
    let e = String::from_utf8_lossy(&changed.stderr);
    assert!(!changed.status.success() && e.contains("run.seed: was 3, now 4"), "{e}");

    // Another architecture: named by key.
    std::fs::write(&config, text.replace("handles = 4", "handles = 6")).unwrap();
    let other = train(&config, true).output().unwrap();
    let e = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && e.contains("model.decoder.handles: was 4, now 6"), "{e}");

    // A damaged checkpoint: the file and the problem are named, nothing is overwritten.
    std::fs::write(&config, &text).unwrap();
    let (_, ckpt) = physskin_train::latest_checkpoint(&dir.join("run")).unwrap();
    let model = std::fs::read(ckpt.join("model.bpk")).unwrap();
    std::fs::write(ckpt.join("model.bpk"), &model[..model.len() / 2]).unwrap();
    let damaged = train(&config, true).output().unwrap();
    let e = String::from_utf8_lossy(&damaged.stderr);
    assert!(!damaged.status.success() && e.contains("model.bpk") && e.contains("truncated"), "{e}");
    let state = std::fs::read_to_string(ckpt.join("state.toml")).unwrap();
    std::fs::write(ckpt.join("model.bpk"), &model).unwrap();
    std::fs::write(
        ckpt.join("state.toml"),
        state.replace(
            &format!("format = {}", physskin_train::CHECKPOINT_FORMAT_VERSION),
            "format = 7",
        ),
    )
    .unwrap();
    let future = train(&config, true).output().unwrap();
    let e = String::from_utf8_lossy(&future.stderr);
    assert!(!future.status.success() && e.contains("format version 7"), "{e}");

    let restart = Command::new(BIN).args(["train", "--restart", "--config"]).arg(&config).output();
    assert!(restart.unwrap().status.success());
}
