//! `physskin accuracy --quick` (issue 7) on a model trained for a few steps: every scene and
//! knob gets a row, the FEM reference converges as its mesh is refined, and the subspace is
//! cheaper per step than the reference it is measured against.

use std::process::Command;

#[derive(serde::Deserialize, Debug)]
struct Row {
    scene: String,
    method: String,
    knob: String,
    setting: String,
    error: f64,
    ms_per_step: f64,
}

#[test]
fn quick_accuracy_report_has_every_row_and_the_reference_converges() {
    let dir = std::env::temp_dir().join(format!("physskin-cli-accuracy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let model = physskin_tests::quick_model(&dir, &burn::prelude::Device::flex());
    let out = dir.join("report");
    let run = Command::new(env!("CARGO_BIN_EXE_physskin"))
        .args(["accuracy", "--quick", "--model"])
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let rows: Vec<Row> =
        serde_json::from_str(&std::fs::read_to_string(out.join("rows.json")).unwrap()).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for scene in ["cantilever", "bent_rod", "drop"] {
        assert!(report.contains(&format!("## {scene}")));
        let of = |method: &str, knob: &str| -> Vec<&Row> {
            rows.iter()
                .filter(|r| r.scene == scene && r.method == method && r.knob == knob)
                .collect()
        };
        let truth = of("fem (truth)", "baseline");
        assert_eq!(truth.len(), 1);
        assert_eq!(truth[0].error, 0.0);
        // Refining the reference mesh (1 → 2 cells across) brings it closer to the truth.
        let fem = of("fem", "cells");
        assert_eq!(fem.len(), 2, "{fem:?}");
        assert!(fem[0].error > fem[1].error && fem[1].error > 0.0, "{scene}: {fem:?}");
        for knob in ["baseline", "cubature", "newton", "mode"] {
            let sub = of("subspace", knob);
            assert!(!sub.is_empty(), "{scene}: no {knob} row");
            for r in sub {
                assert!(r.error.is_finite() && r.error < 2.0, "{r:?}");
                assert!(r.ms_per_step > 0.0 && r.ms_per_step.is_finite(), "{r:?}");
            }
        }
        let base = of("subspace", "baseline")[0];
        assert!(base.ms_per_step < truth[0].ms_per_step, "{scene}: {base:?} vs {:?}", truth[0]);
        let _ = &base.setting;
    }
}
