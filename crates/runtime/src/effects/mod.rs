//! The scene's effects, one file each: its `[effects.*]` table as written, its checks and
//! the simulator effect it becomes. A table that is absent is an effect that is never
//! built. [`EffectsFile`] is `[effects]` as read; [`EffectsFile::check`] checks every
//! table with messages that name the key path.

mod contact;
mod damping;
mod floor;
mod force;
mod gravity;
mod law;
mod motion;
mod obstacle;
mod pin;
mod region;

pub use contact::ContactScene;
pub use damping::DampingScene;
pub use floor::FloorScene;
pub use force::ForceScene;
pub use gravity::GravityScene;
pub(crate) use motion::motion;
pub use motion::{KeyframeScene, euler_degrees_to_rotation_vector};
pub(crate) use obstacle::ObstacleFile;
pub use obstacle::ObstacleScene;
pub use pin::PinScene;
pub use region::{BoxRegion, SphereRegion};

use physskin_sim::{Body, Effect, Obstacle, Obstacles, Pin};
use serde::Deserialize;

use crate::{PreparedObject, RuntimeError, Scene};

/// `[effects]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct EffectsFile {
    pub gravity: Option<GravityScene>,
    pub floor: Option<FloorScene>,
    pub pins: Vec<PinScene>,
    pub obstacles: Vec<ObstacleFile>,
    pub contact: Option<ContactScene>,
    pub damping: Option<DampingScene>,
    pub forces: Vec<ForceScene>,
}

impl EffectsFile {
    /// Checks every effect table; `objects` are the scene's object names. Messages name
    /// the key path.
    pub(crate) fn check(&self, objects: &[String]) -> Result<(), String> {
        if let Some(g) = &self.gravity {
            g.check()?;
        }
        if let Some(fl) = &self.floor {
            fl.check()?;
        }
        for (i, p) in self.pins.iter().enumerate() {
            p.check(i, objects)?;
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            o.check(i)?;
        }
        if let Some(c) = &self.contact {
            c.check(objects.len())?;
        }
        if let Some(d) = &self.damping {
            d.check(objects)?;
        }
        for (i, fo) in self.forces.iter().enumerate() {
            fo.check(i, objects)?;
        }
        Ok(())
    }
}

/// Builds the scene's obstacles (shared by every body).
pub(crate) fn build_obstacles(scene: &Scene) -> Result<Vec<Obstacle>, RuntimeError> {
    let list = scene.obstacles.iter().enumerate();
    list.map(|(i, o)| o.build(i, &scene.path)).collect()
}

/// Attaches the listed effects to each body, in a fixed order (gravity, floor, springs,
/// obstacles, damping, forces; contact last); returns the spring pins for later checks.
pub(crate) fn attach_effects(
    scene: &Scene,
    bodies: &mut [Body],
    objects: &[PreparedObject],
    obstacles: &[Obstacle],
) -> Result<Vec<(usize, Pin)>, RuntimeError> {
    let index_of = |name: &Option<String>| -> Option<usize> {
        name.as_ref().and_then(|n| objects.iter().position(|o| &o.name == n))
    };
    let mut pins = Vec::new();
    for (i, body) in bodies.iter_mut().enumerate() {
        let mut effects: Vec<Box<dyn Effect>> = Vec::new();
        if let Some(g) = &scene.gravity {
            effects.push(Box::new(g.effect()));
        }
        if let Some(f) = &scene.floor {
            effects.push(Box::new(f.effect()));
        }
        for (k, p) in scene.pins.iter().enumerate() {
            // Clamps are in the basis already; springs are effects.
            if !p.is_spring() || p.body(scene) != i {
                continue;
            }
            let spring = p.spring(k, &body.space, objects[i].bounds);
            let err = |message| RuntimeError::Scene { path: scene.path.clone(), message };
            if let Some(pin) = spring.map_err(err)? {
                pins.push((i, pin.clone()));
                effects.push(Box::new(pin));
            }
        }
        if !obstacles.is_empty() {
            effects.push(Box::new(Obstacles::new(obstacles.to_vec())));
        }
        if let Some(d) = &scene.damping
            && index_of(&d.object).is_none_or(|j| j == i)
        {
            effects.push(Box::new(d.effect(body)));
        }
        for f in &scene.forces {
            if index_of(&f.object).is_some_and(|j| j != i) {
                continue;
            }
            effects.push(Box::new(f.effect(&body.space)));
        }
        body.effects = effects;
        if let Some(c) = &scene.contact {
            c.enable(body);
        }
    }
    Ok(pins)
}
