//! `[effects.*]` as written in a scene file and their validation. A table that is absent
//! is an effect that is never built.

use std::path::PathBuf;

use serde::Deserialize;

/// `[effects]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct EffectsFile {
    pub gravity: Option<GravityScene>,
    pub floor: Option<FloorScene>,
    pub pins: Vec<PinScene>,
    pub obstacles: Vec<ObstacleScene>,
    pub contact: Option<ContactScene>,
    pub damping: Option<DampingScene>,
    pub forces: Vec<ForceScene>,
}

/// `[effects.gravity]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GravityScene {
    /// m/s².
    pub acceleration: [f64; 3],
}

impl Default for GravityScene {
    fn default() -> Self {
        GravityScene { acceleration: [0.0, -9.81, 0.0] }
    }
}

/// `[effects.floor]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorScene {
    /// Height along `axis`, m.
    pub height: f64,
    /// "x", "y" or "z".
    pub axis: String,
    /// Dimensionless penalty stiffness (see `physskin_sim::ContactLaw`).
    pub stiffness: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Slip speed below which friction is smoothed, m/s.
    pub friction_velocity: f64,
    /// Deepest impact penetration aimed for, fraction of the object size (the penalty
    /// stiffens for fast impacts; see `physskin_sim::ContactLaw`).
    pub penetration: f64,
}

impl Default for FloorScene {
    fn default() -> Self {
        FloorScene {
            height: 0.0,
            axis: "y".into(),
            stiffness: 3e3,
            friction: 0.5,
            friction_velocity: 1e-3,
            penetration: 2.5e-3,
        }
    }
}

impl FloorScene {
    /// The axis as an index.
    pub fn axis_index(&self) -> usize {
        match self.axis.as_str() {
            "x" => 0,
            "z" => 2,
            _ => 1,
        }
    }
}

/// A keyframe as written: time (s), translation (m), rotation (XYZ Euler, degrees).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeScene {
    /// s.
    pub time: f64,
    /// m.
    pub translation: [f64; 3],
    /// XYZ Euler angles, degrees.
    pub rotation: [f64; 3],
}

impl Default for KeyframeScene {
    fn default() -> Self {
        KeyframeScene { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] }
    }
}

/// An axis-aligned box, m (or fractions of the object's bounds).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxRegion {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// A ball, m.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereRegion {
    /// Centre.
    pub center: [f64; 3],
    /// Radius.
    pub radius: f64,
}

/// `[[effects.pins]]`: exactly one of `box`, `box_fraction`, `sphere`, `vertices`; motion
/// by `velocity` / `angular_velocity` or `keyframes` (static when neither). A `clamp` (the
/// default) holds its region exactly through the basis; a `spring` is a soft attachment
/// whose `stiffness` says how soft.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PinScene {
    /// Object name (default: the first object).
    pub object: Option<String>,
    /// World box at t = 0, m.
    #[serde(rename = "box")]
    pub box_: Option<BoxRegion>,
    /// Box in fractions of the object's bounding box (0..1 per axis), so a scene works
    /// for any `--object`.
    pub box_fraction: Option<BoxRegion>,
    /// World ball at t = 0, m.
    pub sphere: Option<SphereRegion>,
    /// Surface vertex indices of the source (a vertex group).
    pub vertices: Option<Vec<u32>>,
    /// `"clamp"` (exact, in the basis) or `"spring"` (a penalty per held point).
    pub kind: String,
    /// A spring's dimensionless stiffness (a held point sags g·dt²/stiffness); 1e4 when not
    /// given. Refused on a clamp, which has no stiffness.
    pub stiffness: Option<f64>,
    /// m/s.
    pub velocity: [f64; 3],
    /// rad/s about the pinned region's centre of mass.
    pub angular_velocity: [f64; 3],
    /// Keyframed pose (overrides velocities).
    pub keyframes: Vec<KeyframeScene>,
}

impl PinScene {
    /// A spring's stiffness when the scene gives none.
    pub const DEFAULT_SPRING_STIFFNESS: f64 = 1e4;

    /// Whether this pin is a soft attachment (a spring), not a clamp.
    pub fn is_spring(&self) -> bool {
        self.kind == "spring"
    }
}

impl Default for PinScene {
    fn default() -> Self {
        PinScene {
            object: None,
            box_: None,
            box_fraction: None,
            sphere: None,
            vertices: None,
            kind: "clamp".into(),
            stiffness: None,
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            keyframes: Vec::new(),
        }
    }
}

/// `[[effects.obstacles]]`: a primitive (`box`, `sphere`, `capsule`, `cylinder`) or a
/// closed mesh file, static or kinematic.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObstacleScene {
    /// Name in reports.
    pub name: Option<String>,
    /// "box", "sphere", "capsule", "cylinder" or "mesh".
    pub shape: String,
    /// Box half extents, m.
    pub half_extents: [f64; 3],
    /// Sphere / capsule / cylinder radius, m.
    pub radius: f64,
    /// Capsule / cylinder half height along its y axis, m.
    pub half_height: f64,
    /// Mesh file (shape = "mesh").
    pub mesh: Option<PathBuf>,
    /// Metres per mesh file unit.
    pub units: f64,
    /// Centre at t = 0, m.
    pub position: [f64; 3],
    /// XYZ Euler angles at t = 0, degrees.
    pub rotation: [f64; 3],
    /// Kinematic linear velocity, m/s.
    pub velocity: [f64; 3],
    /// Kinematic angular velocity about `position`, rad/s.
    pub angular_velocity: [f64; 3],
    /// Keyframed motion (overrides velocities).
    pub keyframes: Vec<KeyframeScene>,
    /// Dimensionless penalty stiffness.
    pub stiffness: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Slip speed below which friction is smoothed, m/s.
    pub friction_velocity: f64,
    /// Deepest impact penetration aimed for, fraction of the object size (the penalty
    /// stiffens for fast impacts; see `physskin_sim::ContactLaw`).
    pub penetration: f64,
}

impl Default for ObstacleScene {
    fn default() -> Self {
        ObstacleScene {
            name: None,
            shape: "box".into(),
            half_extents: [0.1; 3],
            radius: 0.1,
            half_height: 0.1,
            mesh: None,
            units: 1.0,
            position: [0.0; 3],
            rotation: [0.0; 3],
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            keyframes: Vec::new(),
            stiffness: 3e3,
            friction: 0.3,
            friction_velocity: 1e-3,
            penetration: 2.5e-3,
        }
    }
}

/// `[effects.contact]`: object–object contact between every pair of objects.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactScene {
    /// Dimensionless penalty stiffness.
    pub stiffness: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Slip speed below which friction is smoothed, m/s.
    pub friction_velocity: f64,
    /// Deepest impact penetration aimed for, fraction of the object size.
    pub penetration: f64,
    /// Contact radius of a surface sample, in multiples of the sample spacing.
    pub radius_scale: f64,
}

impl Default for ContactScene {
    fn default() -> Self {
        ContactScene {
            stiffness: 3e3,
            friction: 0.3,
            friction_velocity: 1e-3,
            penetration: 2.5e-3,
            radius_scale: 0.6,
        }
    }
}

/// `[effects.damping]`: Rayleigh damping α M + β K₀.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DampingScene {
    /// α, 1/s.
    pub mass: f64,
    /// β, s.
    pub stiffness: f64,
    /// Only this object (default: all).
    pub object: Option<String>,
}

impl Default for DampingScene {
    fn default() -> Self {
        DampingScene { mass: 0.0, stiffness: 0.01, object: None }
    }
}

/// `[[effects.forces]]`: `kind` = "constant" (force, N, spread by mass), "point" (force,
/// N, at the surface point nearest `at`, m) or "wind" (velocity, m/s; drag, N·s/m per m²).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceScene {
    /// "constant", "point" or "wind".
    pub kind: String,
    /// N.
    pub force: [f64; 3],
    /// World point at t = 0, m.
    pub at: [f64; 3],
    /// Wind velocity, m/s.
    pub velocity: [f64; 3],
    /// Wind drag, N·s/m per m² of surface.
    pub drag: f64,
    /// Only this object (default: all).
    pub object: Option<String>,
}

impl Default for ForceScene {
    fn default() -> Self {
        ForceScene {
            kind: "constant".into(),
            force: [0.0; 3],
            at: [0.0; 3],
            velocity: [0.0; 3],
            drag: 1.0,
            object: None,
        }
    }
}

/// Checks every effect table; `objects` are the scene's object names. Messages name the
/// key path.
pub(crate) fn check_effects(f: &EffectsFile, objects: &[String]) -> Result<(), String> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let positive = |v: f64| v > 0.0 && v.is_finite();
    let law = |key: &str, stiffness: f64, friction: f64, fv: f64, pen: f64| -> Result<(), String> {
        if !(pen > 0.0 && pen < 1.0) {
            return Err(format!(
                "{key}.penetration = {pen} must lie in (0, 1) (a fraction of the size)"
            ));
        }
        if !positive(stiffness) {
            return Err(format!("{key}.stiffness = {stiffness} must be a positive number"));
        }
        if !(friction >= 0.0 && friction.is_finite()) {
            return Err(format!("{key}.friction = {friction} must be ≥ 0"));
        }
        if !positive(fv) {
            return Err(format!("{key}.friction_velocity = {fv} must be a positive speed in m/s"));
        }
        Ok(())
    };
    let object = |key: &str, o: &Option<String>| -> Result<(), String> {
        match o {
            Some(name) if !objects.contains(name) => Err(format!(
                "{key}.object = {name:?} is not an object of the scene (objects: {objects:?})"
            )),
            _ => Ok(()),
        }
    };
    let keyframes = |key: &str, k: &[KeyframeScene]| -> Result<(), String> {
        for (i, kf) in k.iter().enumerate() {
            if !finite(&[kf.time]) || !finite(&kf.translation) || !finite(&kf.rotation) {
                return Err(format!("{key}.keyframes[{i}] has a non-finite value"));
            }
            if i > 0 && kf.time <= k[i - 1].time {
                return Err(format!(
                    "{key}.keyframes[{i}].time = {} must be later than the previous one ({})",
                    kf.time,
                    k[i - 1].time
                ));
            }
        }
        Ok(())
    };
    if let Some(g) = &f.gravity
        && !finite(&g.acceleration)
    {
        return Err(format!("effects.gravity.acceleration = {:?} must be finite", g.acceleration));
    }
    if let Some(fl) = &f.floor {
        if !["x", "y", "z"].contains(&fl.axis.as_str()) {
            return Err(format!(
                "effects.floor.axis = {:?} must be \"x\", \"y\" or \"z\"",
                fl.axis
            ));
        }
        if !fl.height.is_finite() {
            return Err(format!("effects.floor.height = {} must be finite", fl.height));
        }
        law("effects.floor", fl.stiffness, fl.friction, fl.friction_velocity, fl.penetration)?;
    }
    for (i, p) in f.pins.iter().enumerate() {
        let key = format!("effects.pins[{i}]");
        object(&key, &p.object)?;
        let regions =
            [p.box_.is_some(), p.box_fraction.is_some(), p.sphere.is_some(), p.vertices.is_some()];
        if regions.iter().filter(|r| **r).count() != 1 {
            return Err(format!(
                "{key} needs exactly one region: `box`, `box_fraction`, `sphere` or `vertices`"
            ));
        }
        for (name, b) in [("box", &p.box_), ("box_fraction", &p.box_fraction)] {
            if let Some(b) = b
                && (!finite(&b.min) || !finite(&b.max) || (0..3).any(|d| b.min[d] > b.max[d]))
            {
                return Err(format!(
                    "{key}.{name}: min {:?} must be ≤ max {:?} and finite",
                    b.min, b.max
                ));
            }
        }
        if let Some(s) = &p.sphere
            && (!finite(&s.center) || !positive(s.radius))
        {
            return Err(format!("{key}.sphere: radius = {} must be positive", s.radius));
        }
        match (p.kind.as_str(), p.stiffness) {
            ("clamp", Some(k)) => {
                return Err(format!(
                    "{key}.stiffness = {k} applies to a spring only: a clamp (the default kind) \
                     holds its region exactly. Remove `stiffness`, or set kind = \"spring\" \
                     for a soft attachment"
                ));
            }
            ("clamp", None) | ("spring", None) => {}
            ("spring", Some(k)) if !positive(k) => {
                return Err(format!("{key}.stiffness = {k} must be a positive number"));
            }
            ("spring", Some(_)) => {}
            (other, _) => {
                return Err(format!("{key}.kind = {other:?} must be \"clamp\" or \"spring\""));
            }
        }
        if !finite(&p.velocity) || !finite(&p.angular_velocity) {
            return Err(format!("{key}.velocity / angular_velocity must be finite"));
        }
        keyframes(&key, &p.keyframes)?;
    }
    for (i, o) in f.obstacles.iter().enumerate() {
        let key = format!("effects.obstacles[{i}]");
        match o.shape.as_str() {
            "box" if !o.half_extents.iter().all(|v| positive(*v)) => {
                return Err(format!("{key}.half_extents = {:?} must be positive", o.half_extents));
            }
            "sphere" if !positive(o.radius) => {
                return Err(format!("{key}.radius = {} must be positive", o.radius));
            }
            "capsule" | "cylinder" if !positive(o.radius) || !positive(o.half_height) => {
                return Err(format!(
                    "{key}: radius = {} and half_height = {} must be positive",
                    o.radius, o.half_height
                ));
            }
            "mesh" if o.mesh.is_none() => {
                return Err(format!("{key}.shape = \"mesh\" needs `mesh = \"file.obj\"`"));
            }
            "mesh" if !positive(o.units) => {
                return Err(format!("{key}.units = {} must be positive", o.units));
            }
            "box" | "sphere" | "capsule" | "cylinder" | "mesh" => {}
            other => {
                return Err(format!(
                    "{key}.shape = {other:?} must be \"box\", \"sphere\", \"capsule\", \"cylinder\" or \"mesh\""
                ));
            }
        }
        if !finite(&o.position)
            || !finite(&o.rotation)
            || !finite(&o.velocity)
            || !finite(&o.angular_velocity)
        {
            return Err(format!("{key}: position, rotation and velocities must be finite"));
        }
        keyframes(&key, &o.keyframes)?;
        law(&key, o.stiffness, o.friction, o.friction_velocity, o.penetration)?;
    }
    if let Some(c) = &f.contact {
        law("effects.contact", c.stiffness, c.friction, c.friction_velocity, c.penetration)?;
        if !positive(c.radius_scale) {
            return Err(format!(
                "effects.contact.radius_scale = {} must be positive",
                c.radius_scale
            ));
        }
        if objects.len() < 2 {
            return Err("effects.contact needs at least two [[objects]] (contact is between objects; use [effects.floor] or [[effects.obstacles]] for one)".into());
        }
    }
    if let Some(d) = &f.damping {
        object("effects.damping", &d.object)?;
        if !(d.mass >= 0.0 && d.mass.is_finite() && d.stiffness >= 0.0 && d.stiffness.is_finite()) {
            return Err(format!(
                "effects.damping: mass = {} and stiffness = {} must be ≥ 0",
                d.mass, d.stiffness
            ));
        }
    }
    for (i, fo) in f.forces.iter().enumerate() {
        let key = format!("effects.forces[{i}]");
        object(&key, &fo.object)?;
        if !["constant", "point", "wind"].contains(&fo.kind.as_str()) {
            return Err(format!(
                "{key}.kind = {:?} must be \"constant\", \"point\" or \"wind\"",
                fo.kind
            ));
        }
        let drag_ok = fo.drag >= 0.0 && fo.drag.is_finite();
        if !(finite(&fo.force) && finite(&fo.at) && finite(&fo.velocity) && drag_ok) {
            return Err(format!("{key}: force, at, velocity must be finite and drag ≥ 0"));
        }
    }
    Ok(())
}

/// XYZ Euler angles in degrees → a rotation vector (axis × angle, radians).
pub fn euler_degrees_to_rotation_vector(e: [f64; 3]) -> [f64; 3] {
    let r = e.map(f64::to_radians);
    let q = physskin_sim::nalgebra::UnitQuaternion::from_euler_angles(r[0], r[1], r[2]);
    let v = q.scaled_axis();
    [v.x, v.y, v.z]
}
