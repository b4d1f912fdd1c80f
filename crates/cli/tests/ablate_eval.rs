//! `physskin ablate` and `physskin eval` end to end on a tiny corpus: every variant trains,
//! exports its best checkpoint and is evaluated; the table names each row; the weights
//! `eval --dump-weights` writes give back the metrics its JSON reports.

use std::path::Path;
use std::process::Command;

use physskin_tests::temp_dir;

const BIN: &str = env!("CARGO_BIN_EXE_physskin");

/// A little-endian f32 `.npy` (format 1.0) as (shape, values).
fn read_npy(path: &Path) -> ([usize; 2], Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
    assert!(header.contains("'descr': '<f4'") && (10 + len).is_multiple_of(64), "{header}");
    let dims: Vec<usize> = header
        .split("'shape': (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .split(',')
        .filter_map(|d| d.trim().parse().ok())
        .collect();
    let values = bytes[10 + len..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect::<Vec<_>>();
    assert_eq!(values.len(), dims[0] * dims[1]);
    ([dims[0], dims[1]], values)
}

#[test]
fn ablate_trains_exports_and_evaluates_each_variant() {
    let dir = temp_dir("ablate");
    let shapes = dir.join("shapes");
    physskin_geom::write_procedural_corpus(&shapes, 4, 5).unwrap();
    let device = physskin_testkit::test_device();
    let encoder = physskin_tests::quick_encoder(&dir, &shapes, &device);
    let config = dir.join("ablate.toml");
    std::fs::write(
        &config,
        format!(
            "[run]\nname = \"abl\"\nout_dir = \".\"\nseed = 3\n[data]\ndir = {:?}\n\
             validation_shapes = 1\ninterior_resolution = 12\nsurface_points = 600\n\
             [model]\nencoder_run = {:?}\n[model.decoder]\nhandles = 4\nwidth = 16\nheads = 2\n\
             handle_tokens = 4\nmlp = [32]\n[train]\nsteps = 4\npoints_per_step = 100\n\
             transforms_per_step = 16\ncheckpoint_every = 2\nlog_every = 2\nvalidation_points = 200\n",
            shapes.display().to_string(),
            encoder.display().to_string()
        ),
    )
    .unwrap();

    // Without --data the default (the manifest's test split) needs data.manifest_split.
    let out = Command::new(BIN).args(["ablate", "--config"]).arg(&config).output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("manifest_split"), "{e}");
    let out = Command::new(BIN)
        .args(["ablate", "--only", "full,no_smooth,typo", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_normalization"));

    let out = Command::new(BIN)
        .args(["ablate", "--only", "full,no_orth", "--points", "300", "--data"])
        .arg(&shapes)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = std::fs::read_to_string(dir.join("abl_ablation.md")).unwrap();
    assert!(table.contains("| Full |") && table.contains("| w/o L_orth |"), "{table}");
    assert!(!table.contains("w/o ONI"), "only the chosen variants run: {table}");
    for variant in ["abl_full", "abl_no_orth"] {
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(variant).join("eval.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(report["shapes"].as_array().unwrap().len(), 4, "{variant}");
    }
    let cfg = std::fs::read_to_string(dir.join("abl_no_orth/config.toml")).unwrap();
    assert!(cfg.contains("orth_loss = false"), "{cfg}");

    // eval --dump-weights: the dumped W gives the metrics of the JSON.
    let model = dir.join("abl_full/model.psk");
    let dump = dir.join("dump");
    let json = dir.join("eval.json");
    let out = Command::new(BIN)
        .args(["eval", "--points", "400", "--checkpoint"])
        .arg(&model)
        .arg("--data")
        .arg(shapes.join("manifest.tsv"))
        .arg("--json")
        .arg(&json)
        .arg("--dump-weights")
        .arg(&dump)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for shape in report["shapes"].as_array().unwrap() {
        let name = shape["name"].as_str().unwrap();
        let ([n, m], w) = read_npy(&dump.join(format!("{name}_weights.npy")));
        let ([np, three], _) = read_npy(&dump.join(format!("{name}_points.npy")));
        assert_eq!((n, np, three, m), (400, 400, 3, 4));
        let w = nalgebra::DMatrix::from_row_iterator(n, m, w.into_iter().map(f64::from));
        let metrics = physskin_train::orthogonality_metrics(&w);
        let reported = shape["omega_orth_e2"].as_f64().unwrap();
        assert!((100.0 * metrics.omega - reported).abs() <= 1e-9 * reported.max(1.0), "{name}");
        assert_eq!(shape["points"].as_u64().unwrap(), 400);
    }
}
