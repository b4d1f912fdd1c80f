//! `physskin train` under `mpirun -np 2` (issue 23; the `mpi` feature, Open MPI): the two
//! ranks train exactly what one process trains with the same global batch, a perturbed
//! rank is caught by the parameter checksum, a SIGKILLed rank stops the job and `--resume`
//! continues it, and ranks that disagree on the config or cannot read the data are named.
#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use physskin_testkit::temp_dir;

const BIN: &str = env!("CARGO_BIN_EXE_physskin");

/// A pre-trained (two steps) tiny encoder and six procedural shapes under `dir`.
fn encoder_and_shapes(dir: &Path) -> (PathBuf, PathBuf) {
    let shapes = dir.join("shapes");
    physskin_geom::write_procedural_corpus(&shapes, 6, 5).unwrap();
    let encoder = physskin_tests::quick_encoder(dir, &shapes, &physskin_testkit::test_device());
    (encoder, shapes)
}

/// A config in `dir` for run `name`: a checkpoint every 4 steps; `train.shapes_per_step`
/// unset (one micro-batch per rank) unless `extra` sets it.
fn config(
    dir: &Path,
    name: &str,
    data: &str,
    encoder: &Path,
    steps: usize,
    extra: &str,
) -> PathBuf {
    let text = format!(
        "[run]\nname = {name:?}\nout_dir = \".\"\nseed = 3\n[data]\ndir = {data:?}\n\
         validation_shapes = 1\ninterior_resolution = 12\nsurface_points = 600\n\
         [model]\nencoder_run = {:?}\n[model.decoder]\nhandles = 4\nwidth = 16\nheads = 2\n\
         handle_tokens = 4\nmlp = [32]\n[train]\nsteps = {steps}\n\
         points_per_step = 100\ntransforms_per_step = 16\ncheckpoint_every = 4\n\
         keep_checkpoints = 3\nlog_every = 1\nvalidation_points = 200\n{extra}",
        encoder.display().to_string()
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `mpirun` for this machine's CI (root, 2 cores), one thread per rank so that both ranks
/// and the one-process reference compute alike.
fn mpirun() -> Command {
    let mut c = Command::new("mpirun");
    c.args(["--allow-run-as-root", "--oversubscribe", "-x", "RAYON_NUM_THREADS=1"]);
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// `physskin train --config <config>` as `-np 2` ranks, with `mpirun` options `options`
/// and `physskin train` flags `extra`.
fn train_2_ranks(config: &Path, options: &[&str], extra: &[&str]) -> Command {
    let mut c = mpirun();
    c.args(options).args(["-np", "2", BIN, "train", "--config"]).arg(config).args(extra);
    c
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// `metrics.csv` without its last column (wall time): step, shapes, lr, blend, losses,
/// gradient norms, cosines and the update norm.
fn metrics(run: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

/// Checks that two weight vectors agree within float round-off (1e-6 relative).
fn assert_weights_agree(a: &[u32], b: &[u32]) {
    assert_eq!(a.len(), b.len());
    let differing_bits = a.iter().zip(b).filter(|(x, y)| x != y).count();
    eprintln!("{differing_bits} of {} parameters differ in their bits", a.len());
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        let (x, y) = (f32::from_bits(x), f32::from_bits(y));
        assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "parameter {i}: {x} vs {y}");
    }
}

/// The one-process run with the same global batch (two micro-batches a step).
fn reference(dir: &Path, encoder: &Path, shapes: &Path, steps: usize) -> PathBuf {
    let two = "shapes_per_step = 2\n";
    let cfg = config(dir, "reference", &shapes.display().to_string(), encoder, steps, two);
    let out = Command::new(BIN)
        .args(["train", "--config"])
        .arg(&cfg)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    dir.join("reference")
}

#[test]
fn two_ranks_train_what_one_process_trains_with_the_same_global_batch() {
    let dir = temp_dir("mpi-parity");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    let reference = reference(&dir, &encoder, &shapes, 20);
    let two = "shapes_per_step = 2\n";
    let cfg = config(&dir, "ranks", &shapes.display().to_string(), &encoder, 20, two);
    let out = train_2_ranks(&cfg, &[], &[]).output().unwrap();
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("data parallel over 2 ranks"), "{log}");
    // One summary: only rank 0 prints and writes.
    assert_eq!(log.matches("trained 20 steps").count(), 1, "{log}");
    let ranks = dir.join("ranks");
    assert_eq!(metrics(&ranks), metrics(&reference), "metrics.csv differs");
    assert_eq!(metrics(&ranks).len(), 21);
    assert_weights_agree(
        &physskin_tests::checkpoint_weights(&ranks, 20),
        &physskin_tests::checkpoint_weights(&reference, 20),
    );
    let validation = |r: &Path| std::fs::read_to_string(r.join("validation.csv")).unwrap();
    assert_eq!(validation(&ranks), validation(&reference));
    // Each step took two distinct shapes, one per rank.
    for row in metrics(&ranks).iter().skip(1) {
        let shapes: Vec<&str> = row.split(',').nth(1).unwrap().split('+').collect();
        assert!(shapes.len() == 2 && shapes[0] != shapes[1], "{row}");
    }
}

#[test]
fn the_checksum_stops_a_run_whose_rank_was_perturbed_before_its_next_checkpoint() {
    let dir = temp_dir("mpi-checksum");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    let cfg = config(&dir, "perturbed", &shapes.display().to_string(), &encoder, 12, "");
    // Three losses a step: the 16th gradient sum is step 5's first. Its update differs on
    // rank 1 only, and the check before step 8's checkpoint sees it.
    let fault = ["-x", "PHYSSKIN_MPI_FAULT=perturb:1:16"];
    let out = train_2_ranks(&cfg, &fault, &[]).output().unwrap();
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(log.contains("parameters diverged by step 8") && log.contains("rank 1 has"), "{log}");
    let run = dir.join("perturbed");
    let (step, ckpt) = physskin_train::latest_checkpoint(&run).unwrap();
    assert_eq!(step, 4, "the checkpoint of step 8 must not be written");
    assert_eq!(physskin_train::verify_checkpoint(&ckpt).unwrap(), 4);
}

/// The pid of rank `rank` of a job whose command line names `config`.
fn rank_pid(config: &Path, rank: usize) -> Option<u32> {
    let want = format!("OMPI_COMM_WORLD_RANK={rank}");
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
        let environ = std::fs::read(e.path().join("environ")).ok()?;
        let names_config = String::from_utf8_lossy(&cmdline).contains(&*config.to_string_lossy());
        let is_rank = environ.split(|&b| b == 0).any(|v| v == want.as_bytes());
        (names_config && is_rank && !String::from_utf8_lossy(&cmdline).starts_with("mpirun"))
            .then_some(pid)
    })
}

/// With `train.shapes_per_step` unset, two ranks train two micro-batches a step, as the
/// reference's explicit 2 does.
#[test]
fn a_sigkilled_rank_stops_the_job_and_resume_continues_it_bit_for_bit() {
    let dir = temp_dir("mpi-kill");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    let reference = reference(&dir, &encoder, &shapes, 24);
    let cfg = config(&dir, "killed", &shapes.display().to_string(), &encoder, 24, "");
    let mut job = train_2_ranks(&cfg, &[], &[]).spawn().unwrap();
    let run = dir.join("killed");
    // Past the checkpoint of step 8, mid-run.
    let start = Instant::now();
    while physskin_train::latest_checkpoint(&run).map_or(0, |(s, _)| s) < 8 {
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint at step 8");
        assert!(job.try_wait().unwrap().is_none(), "the job ended before the kill");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = rank_pid(&cfg, 1).expect("rank 1's process");
    Command::new("kill").args(["-9", &pid.to_string()]).status().unwrap();
    let status = job.wait().unwrap();
    assert!(!status.success(), "the job must fail when a rank dies");
    let (step, ckpt) = physskin_train::latest_checkpoint(&run).unwrap();
    assert!(step < 24, "the job finished before the kill");
    assert_eq!(physskin_train::verify_checkpoint(&ckpt).unwrap(), step);

    let out = train_2_ranks(&cfg, &[], &["--resume"]).output().unwrap();
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains(&format!("resuming from step {step}")), "{log}");
    assert_eq!(metrics(&run), metrics(&reference), "the resumed run's metrics differ");
    assert_weights_agree(
        &physskin_tests::checkpoint_weights(&run, 24),
        &physskin_tests::checkpoint_weights(&reference, 24),
    );
}

#[test]
fn an_uneven_share_is_refused_by_name() {
    let dir = temp_dir("mpi-uneven");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    let three = "shapes_per_step = 3\n";
    let cfg = config(&dir, "uneven", &shapes.display().to_string(), &encoder, 4, three);
    let out = train_2_ranks(&cfg, &[], &[]).output().unwrap();
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(log.contains("train.shapes_per_step = 3: must be a multiple of the 2 ranks"), "{log}");
    assert!(physskin_train::latest_checkpoint(&dir.join("uneven")).is_err());
}

#[test]
fn ranks_with_different_configs_are_named_with_the_key_and_nothing_is_written() {
    let dir = temp_dir("mpi-config");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    let data = shapes.display().to_string();
    let a = config(&dir, "same", &data, &encoder, 4, "");
    let b_dir = dir.join("other");
    std::fs::create_dir_all(&b_dir).unwrap();
    let b = config(&b_dir, "same", &data, &encoder, 4, "lr = 0.125\n");
    // Rank 1 reads its own config, written in another folder (so its out_dir differs too).
    let out = mpirun()
        .args(["-np", "1", BIN, "train", "--config"])
        .arg(&a)
        .args([":", "-np", "1", BIN, "train", "--config"])
        .arg(&b)
        .output()
        .unwrap();
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(log.contains("rank 1 has train.lr = 0.125, rank 0 has 0.0005"), "{log}");
    assert!(log.contains("run.out_dir"), "{log}");
    assert_eq!(log.matches("the ranks' configs differ").count(), 1, "printed once: {log}");
    assert!(!dir.join("same").exists() && !b_dir.join("same").exists(), "a run was written");
}

#[test]
fn a_rank_that_cannot_read_the_data_is_named_and_every_rank_fails() {
    let dir = temp_dir("mpi-data");
    let (encoder, shapes) = encoder_and_shapes(&dir);
    // Two working folders with the same config; its relative data path is there on
    // "node" A only, as when one node of a cluster lacks the data.
    let (a, b) = (dir.join("node_a"), dir.join("node_b"));
    for node in [&a, &b] {
        std::fs::create_dir_all(node).unwrap();
        config(node, "run", "shapes", &encoder, 4, "");
    }
    copy_dir(&shapes, &a.join("shapes"));
    let out = mpirun()
        .args(["-np", "1", "-wdir"])
        .arg(&a)
        .args([BIN, "train", "--config", "run.toml", ":", "-np", "1", "-wdir"])
        .arg(&b)
        .args([BIN, "train", "--config", "run.toml"])
        .output()
        .unwrap();
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(log.contains("loading the data and the encoder failed on 1 of 2 ranks"), "{log}");
    assert!(log.contains("rank 1: ") && log.contains("shapes"), "{log}");
    assert!(physskin_train::latest_checkpoint(&a.join("run")).is_err(), "a checkpoint was written");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}
