//! Files from someone else (issue 8): a scene or a training config cannot make physskin
//! write outside the folder the user chose. Relative inputs are taken from the file's
//! folder; outputs named in a file must stay below it; `..`, absolute outputs and names
//! that would become paths are refused with the key named.

use std::path::{Path, PathBuf};

use physskin_runtime::Scene;
use physskin_tests::temp_dir;
use physskin_train::{PretrainConfig, TrainConfig};

const OBJECT: &str = "[[objects]]\nname = \"torus\"\nprocedural = { kind = \"torus\", dims = [0.3, 0.1, 0.0] }\nmodel = \"../models/m.psk\"\n";

fn scene(dir: &Path, text: &str) -> Result<Scene, String> {
    let path = dir.join("scenes").join("s.toml");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, text).unwrap();
    Scene::from_file(&path).map_err(|e| e.to_string())
}

#[test]
fn scenes_take_inputs_from_their_folder_and_write_only_below_it() {
    let dir = temp_dir("untrusted-scene");
    let s = scene(&dir, OBJECT).unwrap();
    assert_eq!(s.objects[0].model, dir.join("models/m.psk"));
    assert_eq!(s.output.dir, PathBuf::from("runs/s"), "default: runs/<scene name>");
    let s = scene(&dir, &format!("[output]\ndir = \"out/frames\"\n{OBJECT}")).unwrap();
    assert_eq!(s.output.dir, dir.join("scenes/out/frames"));

    for (text, needles) in [
        (
            format!("[output]\ndir = \"../../escape\"\n{OBJECT}"),
            vec!["output.dir", "`..`", "--out"],
        ),
        (format!("[output]\ndir = \"/tmp/escape\"\n{OBJECT}"), vec!["output.dir", "absolute"]),
        (OBJECT.replace("name = \"torus\"", "name = \"../../evil\""), vec!["objects[0].name"]),
        (OBJECT.replace("name = \"torus\"", "name = \"..\""), vec!["objects[0].name"]),
    ] {
        let e = scene(&dir, &text).unwrap_err();
        assert!(e.contains("s.toml"), "{e}");
        for n in needles {
            assert!(e.contains(n), "missing {n:?} in: {e}");
        }
    }
    // What the user passes on the command line is theirs to choose.
    let mut s = scene(&dir, OBJECT).unwrap();
    s.output.dir = PathBuf::from("/tmp/anywhere");
}

#[test]
fn configs_take_inputs_from_their_folder_and_write_only_below_it() {
    let dir = temp_dir("untrusted-config");
    // A pre-training run the training config can point at.
    let pre_dir = dir.join("runs").join("enc");
    std::fs::create_dir_all(&pre_dir).unwrap();
    let pre =
        PretrainConfig::from_toml("[model]\npreset = \"tiny\"\n", Path::new("p.toml")).unwrap();
    std::fs::write(pre_dir.join("config.toml"), toml::to_string(&pre).unwrap()).unwrap();

    let cfg_dir = dir.join("configs");
    std::fs::create_dir_all(&cfg_dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = cfg_dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let base = "[model]\nencoder_run = \"../runs/enc\"\n[data]\ndir = \"../shapes\"\n";
    let c = TrainConfig::from_file(&write("ok.toml", base)).unwrap();
    assert_eq!(c.model.encoder_run.as_deref(), Some(dir.join("runs/enc").as_path()));
    assert_eq!(c.data.dir, dir.join("shapes"));
    assert_eq!(c.run.out_dir, PathBuf::from("runs"), "default: runs in the working directory");
    let c =
        TrainConfig::from_file(&write("below.toml", &format!("[run]\nout_dir = \"mine\"\n{base}")))
            .unwrap();
    assert_eq!(c.run.out_dir, cfg_dir.join("mine"));
    // The resolved copy a run writes reads back to the same config.
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("config.toml"), c.to_toml().unwrap()).unwrap();
    assert_eq!(TrainConfig::from_run(&run).unwrap(), c);

    for (file, text, needles) in [
        ("up.toml", format!("[run]\nout_dir = \"../..\"\n{base}"), vec!["run.out_dir", "`..`"]),
        ("abs.toml", format!("[run]\nout_dir = \"/tmp\"\n{base}"), vec!["run.out_dir", "absolute"]),
        ("name.toml", format!("[run]\nname = \"..\"\n{base}"), vec!["run.name"]),
        ("pre.toml", "[run]\nout_dir = \"/etc\"\n".to_string(), vec!["run.out_dir", "absolute"]),
    ] {
        let p = write(file, &text);
        let e = if file == "pre.toml" {
            PretrainConfig::from_file(&p).unwrap_err().to_string()
        } else {
            TrainConfig::from_file(&p).unwrap_err().to_string()
        };
        assert!(e.contains(file), "{e}");
        for n in needles {
            assert!(e.contains(n), "missing {n:?} in: {e}");
        }
    }
}
