//! The stability suite: every case of the hard-case corpus (`physskin data hardcases`)
//! either simulates with finite state, total energy bounded by its initial energy (1 %
//! slack, when nothing in the scene supplies energy) and nothing below the floor by more
//! than 1 % of its size, with no step rolled back; or is refused before simulating with an
//! error naming the file. Each case runs 600 frames (about 45 s for all of them on 2 cores,
//! so the whole set runs in CI).

use physskin_lab::{Expectation, write_hard_cases};
use physskin_runtime::{Scene, SceneOverrides, simulate};
use physskin_tests::{quick_model, temp_dir, test_device};

fn run_suite(tag: &str, frames: Option<usize>) {
    let dir = temp_dir(tag);
    let device = test_device();
    let model = quick_model(&dir.join("model"), &device);
    let cases = write_hard_cases(&dir.join("cases")).unwrap();
    assert!(cases.len() >= 20);
    let mut failures = Vec::new();
    for case in &cases {
        let overrides = SceneOverrides {
            frames,
            out: Some(dir.join("out").join(case.name)),
            model: Some(model.clone()),
            ..SceneOverrides::default()
        };
        let scene = Scene::from_file_with(&case.scene, &overrides).unwrap();
        let result = simulate(&scene, &device, &mut |_| {});
        let verdict = match (&case.expectation, result) {
            (Expectation::Refused(needle), Err(e)) => {
                let msg = e.to_string();
                (!msg.contains(needle)).then(|| format!("refused without naming {needle}: {msg}"))
            }
            (Expectation::Refused(_), Ok(_)) => Some("simulated, should be refused".into()),
            (Expectation::Stable, Err(e)) => Some(format!("refused: {e}")),
            (Expectation::Stable, Ok(r)) => {
                let mut why = Vec::new();
                if r.rolled_back > 0 {
                    why.push(format!("{} steps rolled back", r.rolled_back));
                }
                if !(r.min_height.is_finite() && r.max_energy.is_finite()) {
                    why.push("non-finite state".into());
                }
                if let Some(f) = &scene.floor
                    && r.min_height < f.height - 0.01 * r.size
                {
                    why.push(format!(
                        "{:.2} % below the floor",
                        100.0 * (f.height - r.min_height) / r.size
                    ));
                }
                let slack = 0.01 * r.initial_energy.abs().max(1e-12);
                if !r.energy_supplied && r.max_energy > r.initial_energy + slack {
                    why.push(format!(
                        "energy grew {:.4e} → {:.4e} J",
                        r.initial_energy, r.max_energy
                    ));
                }
                (!why.is_empty()).then(|| why.join("; "))
            }
        };
        if let Some(v) = verdict {
            failures.push(format!("{}: {v}", case.name));
        }
    }
    assert!(failures.is_empty(), "hard cases failed:\n{}", failures.join("\n"));
}

#[test]
fn hard_cases_stay_stable_for_600_frames_or_are_refused() {
    run_suite("hard", Some(600));
}
