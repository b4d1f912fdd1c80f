//! The study's scenes: each object and the effects both simulators apply, with the scene
//! TOML generated from them.

use std::path::Path;

use physskin_fem::FemFloor;

/// A scene of the study: its object, and the effects both simulators apply (the scene
/// TOML is generated from them, so the FEM and the subspace see the same numbers).
pub(super) struct Study {
    pub(super) name: &'static str,
    /// The object's name, its `procedural` shape and its other keys (material, placement).
    pub(super) body: &'static str,
    pub(super) shape: &'static str,
    pub(super) properties: &'static str,
    pub(super) gravity: bool,
    /// In `[[effects.pins]]` order; their motions come from the built scene.
    pub(super) pins: Vec<StudyPin>,
    pub(super) floor: Option<FemFloor>,
}

/// A pinned box, in fractions of the object's bounds, and its keyframes (TOML) if it moves.
pub(super) struct StudyPin {
    pub(super) lo: [f64; 3],
    pub(super) hi: [f64; 3],
    pub(super) keyframes: &'static str,
}

/// The spring pins' penalty stiffness in the subspace (clamps and the FEM pins are exact).
const PIN_STIFFNESS: f64 = 1e5;

impl Study {
    /// The scene TOML below `[output]`, `[solver]` and `[bake]`, its pins of `pins` kind
    /// ("clamp" or "spring").
    pub(super) fn toml(&self, model: &Path, pins: &str) -> String {
        let object = self.body;
        let mut t = format!(
            "[[objects]]\nname = \"{object}\"\nprocedural = {}\nmodel = {:?}\nanchor = \"bottom_center\"\n{}\n",
            self.shape,
            model.display().to_string(),
            self.properties
        );
        for p in &self.pins {
            t.push_str(&format!(
                "[[effects.pins]]\nobject = \"{object}\"\nbox_fraction = {{ min = {:?}, max = {:?} }}\n",
                p.lo, p.hi
            ));
            if pins == "spring" {
                t.push_str(&format!("kind = \"spring\"\nstiffness = {PIN_STIFFNESS:e}\n"));
            }
            if !p.keyframes.is_empty() {
                t.push_str(&format!("keyframes = {}\n", p.keyframes));
            }
        }
        if self.gravity {
            t.push_str("[effects.gravity]\n");
        }
        if let Some(f) = self.floor {
            t.push_str(&format!(
                "[effects.floor]\nheight = {:?}\nstiffness = {:?}\nfriction = 0.0\n",
                f.height, f.stiffness
            ));
        }
        t
    }
}

pub(super) fn studies() -> Vec<Study> {
    let beam =
        "youngs_modulus = 1e7\npoisson_ratio = 0.3\ndensity = 1000.0\nposition = [0.0, 0.5, 0.0]";
    let soft =
        "youngs_modulus = 1e6\npoisson_ratio = 0.3\ndensity = 1000.0\nposition = [0.0, 0.5, 0.0]";
    // The bent rod lies along x (its arc in the x-y plane), so the clamp on the left 8 %
    // holds an end. Standing along y, the left 8 % of its bounds was a thin lens on the
    // outside of the arc's middle: a boundary condition no FEM resolution converged on
    // (2 / 4 / 6 cells: 20 / 53 / 24 % from the extrapolated truth).
    let rod = "youngs_modulus = 1e7\npoisson_ratio = 0.3\ndensity = 1000.0\nposition = [0.0, 0.5, 0.0]\nrotation = [0.0, 0.0, 90.0]";
    let clamp = |x: f64| StudyPin { lo: [0.0; 3], hi: [x, 1.0, 1.0], keyframes: "" };
    let turn =
        "[{ time = 0.0, rotation = [0.0, 0.0, 0.0] }, { time = 1.0, rotation = [90.0, 0.0, 0.0] }]";
    vec![
        Study {
            name: "cantilever",
            body: "beam",
            shape: "{ kind = \"box\", dims = [0.8, 0.1, 0.1] }",
            properties: beam,
            gravity: true,
            pins: vec![clamp(0.08)],
            floor: None,
        },
        Study {
            name: "bent_rod",
            body: "rod",
            shape: "{ kind = \"bent_rod\", dims = [0.05, 0.8, 0.0], params = [1.2] }",
            properties: rod,
            gravity: true,
            pins: vec![clamp(0.08)],
            floor: None,
        },
        Study {
            name: "blob",
            body: "blob",
            shape: "{ kind = \"blob\", dims = [0.6, 0.4, 0.4], seed = 3 }",
            properties: soft,
            gravity: true,
            pins: vec![clamp(0.15)],
            floor: None,
        },
        Study {
            name: "twist",
            body: "bar",
            shape: "{ kind = \"box\", dims = [0.6, 0.08, 0.08] }",
            properties: soft,
            gravity: false,
            pins: vec![
                clamp(0.08),
                StudyPin { lo: [0.92, 0.0, 0.0], hi: [1.0; 3], keyframes: turn },
            ],
            floor: None,
        },
        Study {
            name: "drop",
            body: "torus",
            shape: "{ kind = \"torus\", dims = [0.28, 0.11, 0.0] }",
            properties: "youngs_modulus = 2e5\npoisson_ratio = 0.4\ndensity = 500.0\nposition = [0.0, 0.15, 0.0]\nrotation = [20.0, 0.0, 10.0]",
            gravity: true,
            pins: vec![],
            floor: Some(FemFloor { height: 0.0, stiffness: 3000.0 }),
        },
    ]
}
