//! A binary built without the `mpi` feature refuses data-parallel training with how to
//! get it, both when asked (`--distributed`) and when an MPI launcher started it as one of
//! several ranks (each would otherwise train, and write, the same run on its own).
#![cfg(not(feature = "mpi"))]

use std::process::Command;

fn train(extra: &[&str], env: &[(&str, &str)]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_physskin"))
        .args(["train", "--config", "configs/tiny.toml"])
        .args(extra)
        .envs(env.iter().copied())
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn distributed_without_the_feature_says_how_to_build_it() {
    let (ok, e) = train(&["--distributed"], &[]);
    assert!(!ok && e.contains("--distributed") && e.contains("--features mpi"), "{e}");
    assert!(e.contains("libopenmpi-dev"), "{e}");
}

#[test]
fn a_rank_of_an_mpi_job_without_the_feature_refuses_to_train_alone() {
    let (ok, e) = train(&[], &[("OMPI_COMM_WORLD_SIZE", "2")]);
    assert!(!ok && e.contains("one of 2 ranks") && e.contains("--features mpi"), "{e}");
}
