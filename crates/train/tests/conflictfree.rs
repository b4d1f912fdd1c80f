//! ConFIG and M-ConFIG against the reference implementation: `fixtures/conflictfree_reference.json`
//! was written by `fixtures/make_conflictfree.py` with the `conflictfree` package (PyPI,
//! tum-pbs/ConFIG) in float32, so agreement is to float32 round-off.

use physskin_train::{PseudoMomentum, config_direction};
use serde_json::Value;

fn reference() -> Value {
    serde_json::from_str(include_str!("fixtures/conflictfree_reference.json")).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
}

fn assert_close(got: &[f32], want: &[f32], what: &str) {
    let scale = want.iter().map(|x| x.abs()).fold(0.0f32, f32::max).max(1e-6);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= 2e-5 * scale, "{what}[{i}]: {g} vs reference {w}");
    }
    assert_eq!(got.len(), want.len(), "{what}: length");
}

#[test]
fn config_update_matches_the_reference() {
    let r = reference();
    let sets = r["config"].as_array().unwrap();
    assert!(sets.len() >= 6);
    for (n, set) in sets.iter().enumerate() {
        let grads: Vec<Vec<f32>> = set["grads"].as_array().unwrap().iter().map(floats).collect();
        let views: Vec<&[f32]> = grads.iter().map(|g| g.as_slice()).collect();
        let got = config_direction(&views);
        assert_close(&got, &floats(&set["update"]), &format!("set {n} ({} losses)", grads.len()));
        if let Some(double) = set.get("update_double") {
            // The reference's closed form for two losses gives the same update.
            assert_close(&got, &floats(double), &format!("set {n}, closed form"));
        }
    }
}

#[test]
fn m_config_matches_the_reference_step_by_step() {
    let r = reference();
    let m = &r["m_config"];
    let (b1, b2) = (m["beta_1"].as_f64().unwrap(), m["beta_2"].as_f64().unwrap());
    let mut state = PseudoMomentum::new(3, b1, b2);
    for (t, step) in m["steps"].as_array().unwrap().iter().enumerate() {
        let index = step["index"].as_u64().unwrap() as usize;
        let got = state.update(index, &floats(&step["grad"]));
        assert_close(&got, &floats(&step["update"]), &format!("step {t} (loss {index})"));
        // The state round-trips exactly through its checkpoint bytes.
        let again = PseudoMomentum::from_bytes(&state.to_bytes(), 3).unwrap();
        assert_eq!(again, state);
    }
    assert!(PseudoMomentum::from_bytes(&state.to_bytes(), 2).unwrap_err().contains("3 losses"));
    assert!(PseudoMomentum::from_bytes(&state.to_bytes()[..40], 3).is_err());
}
