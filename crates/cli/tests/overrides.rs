//! Command-line overrides are scene values like any other: applied before the scene is
//! checked, so they satisfy required keys and are refused by the same checks (issue 20's
//! four user bugs, run as a user runs them).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use physskin_testkit::temp_dir;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn physskin(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_physskin")).args(args).current_dir(cwd).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The shipped model (committed), as an absolute path.
fn model() -> String {
    repo().join("runs/pretrained/model.psk").display().to_string()
}

/// `--frames 30` on a scene whose previews go to frame 90 runs: the override is the
/// scene's frame count before its preview frames are checked.
#[test]
fn fewer_frames_than_the_scenes_previews_run() {
    let out = temp_dir("cli-frames30");
    let run = physskin(
        &[
            "simulate",
            "configs/scenes/collide.toml",
            "--frames",
            "30",
            "--model",
            &model(),
            "--out",
            &out.display().to_string(),
        ],
        &repo(),
    );
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(out.join("torus_0030.obj").is_file());
    assert!(!out.join("torus_0031.obj").exists());
}

/// `--model` satisfies a scene that names no model.
#[test]
fn the_model_flag_stands_in_for_a_missing_model_key() {
    let dir = temp_dir("cli-nomodel");
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        "[output]\nframes = 3\nformats = [\"obj\"]\n\n[[objects]]\nname = \"cube\"\n\
         procedural = { kind = \"box\", dims = [0.2, 0.2, 0.2] }\nposition = [0.0, 0.3, 0.0]\n\n\
         [effects.gravity]\n\n[effects.floor]\n",
    )
    .unwrap();
    let scene = scene.display().to_string();
    let without = physskin(&["simulate", &scene], &dir);
    assert!(!without.status.success());
    assert!(stderr(&without).contains("objects[0].model"), "{}", stderr(&without));
    let with = physskin(&["simulate", &scene, "--model", &model(), "--out", "frames"], &dir);
    assert!(with.status.success(), "{}", stderr(&with));
    assert!(dir.join("frames/cube_0003.obj").is_file());
}

/// `--frames 0` is refused like `output.frames = 0`, naming the key, once.
#[test]
fn zero_frames_are_refused_by_name() {
    let run = physskin(
        &["simulate", "configs/scenes/drop.toml", "--frames", "0", "--model", &model()],
        &repo(),
    );
    assert!(!run.status.success());
    let e = stderr(&run);
    assert!(e.contains("frames"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    assert!(!said_twice(e.lines().next().unwrap_or_default()), "{e}");
}

/// Whether a message ends by repeating what it said before (`A: A`), as a twice-wrapped
/// error does.
fn said_twice(message: &str) -> bool {
    let parts: Vec<&str> = message.split(": ").collect();
    (1..parts.len()).any(|i| parts[..i].join(": ").ends_with(&parts[i..].join(": ")))
}

#[test]
fn a_message_said_twice_is_caught() {
    assert!(said_twice("error: frame 40 of 'torus': frame 40 of 'torus'"));
    assert!(!said_twice("error: output.frames = 0: at least 1"));
}

/// A quick study writes below the full one (here from committed rows, no simulation), so
/// the committed report and plot are never overwritten.
#[test]
fn a_quick_study_writes_to_its_own_folder() {
    let dir = temp_dir("cli-quickout");
    let rows = repo().join("runs/accuracy/rows.json").display().to_string();
    let run = physskin(&["accuracy", "--quick", "--from-rows", &rows], &dir);
    let font = Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").is_file();
    assert!(run.status.success() || !font, "{}", stderr(&run));
    assert!(dir.join("runs/accuracy/quick/report.md").is_file(), "{}", stderr(&run));
    assert!(!dir.join("runs/accuracy/report.md").exists());
}

/// A missing file is named once with its cause, not twice (an IO error that was both the
/// message and its source).
#[test]
fn a_missing_file_is_reported_once() {
    let dir = temp_dir("cli-missing");
    for args in
        [&["data", "inspect", "no_such_mesh.obj"][..], &["simulate", "no_such_scene.toml"][..]]
    {
        let run = physskin(args, &dir);
        assert!(!run.status.success());
        let e = stderr(&run);
        assert!(e.contains("no_such_") && e.contains("No such file"), "{e}");
        assert!(!said_twice(e.trim_end()), "{e}");
        assert_eq!(e.matches("No such file").count(), 1, "{e}");
    }
}

/// `--handles` on the shipped model (m = 8, not nested): fewer than 8 is refused because
/// the model is not nested, more than 8 because it has 8, and 0 by the scene's own check;
/// each message names the object and the key.
#[test]
fn handles_are_refused_by_object_and_key_unless_the_model_allows_them() {
    let out = temp_dir("cli-handles");
    for (k, needles) in [
        ("4", ["objects[0] (torus).handles = 4 (given by --handles)", "not nested"]),
        ("40", ["objects[0] (torus).handles = 40 (given by --handles)", "the model has 8 handles"]),
        ("0", ["objects[0].handles = 0 (given by --handles)", "at least 1"]),
    ] {
        let run = physskin(
            &[
                "simulate",
                "configs/scenes/drop.toml",
                "--model",
                &model(),
                "--out",
                &out.display().to_string(),
                "--handles",
                k,
            ],
            &repo(),
        );
        let e = stderr(&run);
        assert!(!run.status.success(), "--handles {k} ran");
        for n in needles {
            assert!(e.contains(n), "--handles {k}: missing {n:?} in {e}");
        }
    }
}

/// `bench sim --scene handles` bakes real models: the committed nested model at each of its
/// prefixes and its m_max, beside the flat shipped one, each row's K = m + 1 at degree 0;
/// a flat model as `--nested`, or none, is refused naming the flag.
#[test]
fn the_handle_bench_bakes_each_prefix_and_refuses_a_flat_model() {
    let nested = repo().join("runs/pretrained/nested16/model.psk").display().to_string();
    let run = physskin(
        &[
            "bench",
            "sim",
            "--scene",
            "handles",
            "--nested",
            &nested,
            "--separate",
            &model(),
            "--degrees",
            "0",
            "--steps",
            "2",
        ],
        &repo(),
    );
    assert!(run.status.success(), "{}", stderr(&run));
    let table = String::from_utf8_lossy(&run.stdout).into_owned();
    let rows: Vec<Vec<String>> = table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| m "))
        .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    // Prefixes 4 and 8 and m_max 16 of the nested model, the shipped m = 8: two modes each.
    assert_eq!(rows.len(), 8, "{table}");
    for r in &rows {
        let (m, k): (usize, usize) = (r[1].parse().unwrap(), r[4].parse().unwrap());
        assert_eq!(k, m + 1, "K of {r:?}");
    }
    assert_eq!(rows.iter().filter(|r| r[2].starts_with("separate") && r[1] == "8").count(), 2);
    let flat = physskin(
        &["bench", "sim", "--scene", "handles", "--nested", &model(), "--steps", "1"],
        &repo(),
    );
    assert!(!flat.status.success());
    assert!(stderr(&flat).contains("not a nested model"), "{}", stderr(&flat));
    let none = physskin(&["bench", "sim", "--scene", "handles"], &repo());
    assert!(!none.status.success());
    assert!(stderr(&none).contains("--nested"), "{}", stderr(&none));
}
