//! `[[effects.pins]]`: its table, check, and what it becomes in the simulator: a clamp
//! built into the basis ([`ClampSpec`]) or a spring effect ([`Pin`]).

use physskin_geom::Vec3;
use physskin_sim::{ClampSpec, Pin, PinRegion, Subspace};
use serde::Deserialize;

use super::law::{check_object, finite, positive};
use super::motion::{KeyframeScene, check_keyframes, motion};
use super::region::{BoxRegion, SphereRegion};
use crate::Scene;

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

    /// Checks entry `i`; `objects` are the scene's object names.
    pub(crate) fn check(&self, i: usize, objects: &[String]) -> Result<(), String> {
        let key = format!("effects.pins[{i}]");
        check_object(&key, &self.object, objects)?;
        self.check_region(&key)?;
        self.check_kind(&key)?;
        if !finite(&self.velocity) || !finite(&self.angular_velocity) {
            return Err(format!("{key}.velocity / angular_velocity must be finite"));
        }
        check_keyframes(&key, &self.keyframes)
    }

    /// Exactly one region, and a sound one.
    fn check_region(&self, key: &str) -> Result<(), String> {
        let regions = [
            self.box_.is_some(),
            self.box_fraction.is_some(),
            self.sphere.is_some(),
            self.vertices.is_some(),
        ];
        if regions.iter().filter(|r| **r).count() != 1 {
            return Err(format!(
                "{key} needs exactly one region: `box`, `box_fraction`, `sphere` or `vertices`"
            ));
        }
        for (name, b) in [("box", &self.box_), ("box_fraction", &self.box_fraction)] {
            if let Some(b) = b
                && !b.is_valid()
            {
                return Err(format!(
                    "{key}.{name}: min {:?} must be ≤ max {:?} and finite",
                    b.min, b.max
                ));
            }
        }
        if let Some(s) = &self.sphere
            && (!finite(&s.center) || !positive(s.radius))
        {
            return Err(format!("{key}.sphere: radius = {} must be positive", s.radius));
        }
        Ok(())
    }

    /// A known kind, with a stiffness only on a spring.
    fn check_kind(&self, key: &str) -> Result<(), String> {
        match (self.kind.as_str(), self.stiffness) {
            ("clamp", Some(k)) => Err(format!(
                "{key}.stiffness = {k} applies to a spring only: a clamp (the default kind) \
                 holds its region exactly. Remove `stiffness`, or set kind = \"spring\" \
                 for a soft attachment"
            )),
            ("clamp", None) | ("spring", None) => Ok(()),
            ("spring", Some(k)) if !positive(k) => {
                Err(format!("{key}.stiffness = {k} must be a positive number"))
            }
            ("spring", Some(_)) => Ok(()),
            (other, _) => Err(format!("{key}.kind = {other:?} must be \"clamp\" or \"spring\"")),
        }
    }

    /// The body index this pin applies to: its `object`, else the first object.
    pub(crate) fn body(&self, scene: &Scene) -> usize {
        let named = self.object.as_ref();
        named.and_then(|n| scene.objects.iter().position(|o| &o.name == n)).unwrap_or(0)
    }

    /// The region at rest, in world coordinates (`box_fraction` of the object's bounds).
    pub(crate) fn region(&self, bounds: (Vec3, Vec3)) -> Option<PinRegion> {
        Some(match (&self.box_, &self.box_fraction, &self.sphere, &self.vertices) {
            (Some(b), ..) => PinRegion::Box(b.min, b.max),
            (_, Some(f), ..) => {
                let b = f.of_bounds(bounds);
                PinRegion::Box(b.min, b.max)
            }
            (_, _, Some(s), _) => PinRegion::Sphere(s.center, s.radius),
            (_, _, _, Some(v)) => PinRegion::Vertices(v.clone()),
            _ => return None,
        })
    }

    /// The clamp of scene entry `k` on an object with these world bounds (`None` without a
    /// region).
    pub(crate) fn clamp_spec(&self, k: usize, bounds: (Vec3, Vec3)) -> Option<ClampSpec> {
        Some(ClampSpec {
            name: format!("effects.pins[{k}]"),
            region: self.region(bounds)?,
            motion: motion(self.velocity, self.angular_velocity, &self.keyframes),
        })
    }

    /// The spring of scene entry `k` on the body with subspace `space` and these world
    /// bounds; `Ok(None)` without a region.
    pub(crate) fn spring(
        &self,
        k: usize,
        space: &Subspace,
        bounds: (Vec3, Vec3),
    ) -> Result<Option<Pin>, String> {
        let Some(region) = self.region(bounds) else { return Ok(None) };
        let m = motion(self.velocity, self.angular_velocity, &self.keyframes);
        let stiffness = self.stiffness.unwrap_or(Self::DEFAULT_SPRING_STIFFNESS);
        Pin::new(format!("effects.pins[{k}]"), space, &region, m, stiffness).map(Some)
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
