//! `[[objects]]`: the table as written ([`ObjectFile`]), its checks, and the resolved
//! [`ObjectScene`].

use std::path::{Path, PathBuf};

use physskin_geom::ProceduralShape;
use physskin_geom::io::paths::is_plain_file_name;
use physskin_sim::Material;
use serde::Deserialize;

use super::path::NamedPath;
use crate::{BoxRegion, Placement};

/// Where an object's shape comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectSource {
    /// A shape file: mesh (OBJ, PLY, STL), point cloud (XYZ, PLY without faces) or 3DGS
    /// PLY; the reader decides by content.
    File(PathBuf),
    /// A procedural shape.
    Procedural(ProceduralShape),
}

/// `[[objects.regions]]`: other material constants inside a box (m, world at t = 0).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionScene {
    /// World box at t = 0, m.
    #[serde(rename = "box")]
    pub box_: Option<BoxRegion>,
    /// Box in fractions of the object's bounds (0..1 per axis).
    pub box_fraction: Option<BoxRegion>,
    /// Pa (default: the object's).
    pub youngs_modulus: Option<f64>,
    /// Default: the object's.
    pub poisson_ratio: Option<f64>,
    /// kg/m³ (default: the object's).
    pub density: Option<f64>,
}

impl RegionScene {
    /// The region's material: its own constants, the object's `base` where it gives none.
    pub(crate) fn material(&self, base: &Material) -> Material {
        Material {
            youngs_modulus: self.youngs_modulus.unwrap_or(base.youngs_modulus),
            poisson_ratio: self.poisson_ratio.unwrap_or(base.poisson_ratio),
            density: self.density.unwrap_or(base.density),
        }
    }
}

/// Which point of the shape `position` places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Anchor {
    /// The file's origin goes to `position` (the shape keeps its own placement).
    Origin,
    /// The centre of the bounding box's bottom face (along the up axis: the floor's axis,
    /// else y) goes to `position`, so any mesh starts where the scene expects it.
    BottomCenter,
}

/// One object of a scene, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectScene {
    /// Name in reports.
    pub name: String,
    /// Shape source.
    pub source: ObjectSource,
    /// Exported model file.
    pub model: PathBuf,
    /// What `placement.position` places.
    pub anchor: Anchor,
    /// Units (metres per file unit; output frames are written back in file units), where
    /// the anchor goes (m), orientation about the anchor (XYZ Euler, degrees), initial
    /// velocity (m/s) and angular velocity about the centre of mass (rad/s).
    pub placement: Placement,
    /// Material overrides by region, in order (later regions win).
    pub regions: Vec<RegionScene>,
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Poisson ratio.
    pub poisson_ratio: f64,
    /// Density, kg/m³.
    pub density: f64,
    /// Learned columns the bake keeps (a nested model's prefix); `None`: all of them.
    pub handles: Option<usize>,
    /// Whether `handles` came from `--handles` (for messages).
    pub handles_given: bool,
}

impl ObjectScene {
    /// The object's own material (before regions).
    pub fn material(&self) -> Material {
        Material {
            youngs_modulus: self.youngs_modulus,
            poisson_ratio: self.poisson_ratio,
            density: self.density,
        }
    }
}

/// `[[objects]]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct ObjectFile {
    pub name: Option<String>,
    #[serde(alias = "mesh")]
    pub source: Option<NamedPath>,
    pub procedural: Option<ProceduralShape>,
    pub model: Option<NamedPath>,
    units: f64,
    anchor: Anchor,
    position: [f64; 3],
    rotation: [f64; 3],
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
    youngs_modulus: f64,
    poisson_ratio: f64,
    density: f64,
    regions: Vec<RegionScene>,
    pub handles: Option<usize>,
    /// Set by `--handles` (for messages), never read from the file.
    #[serde(skip)]
    pub handles_given: bool,
}

impl Default for ObjectFile {
    fn default() -> Self {
        ObjectFile {
            name: None,
            source: None,
            procedural: None,
            model: None,
            units: 1.0,
            anchor: Anchor::Origin,
            position: [0.0; 3],
            rotation: [0.0; 3],
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            youngs_modulus: 1e5,
            poisson_ratio: 0.4,
            density: 1000.0,
            regions: Vec::new(),
            handles: None,
            handles_given: false,
        }
    }
}

impl ObjectFile {
    /// Checks object `i` and resolves it; input paths are taken from the scene file
    /// `scene`'s folder. Messages name the key.
    pub(crate) fn resolve(self, i: usize, scene: &Path) -> Result<ObjectScene, String> {
        let key = |k: &str| format!("objects[{i}].{k}");
        let source = match (&self.source, &self.procedural) {
            (Some(m), None) => ObjectSource::File(m.resolve(scene)),
            (None, Some(p)) => ObjectSource::Procedural(p.clone()),
            _ => {
                return Err(format!(
                    "objects[{i}] needs exactly one of `source` (a mesh, point cloud or 3DGS file) or `procedural`"
                ));
            }
        };
        let model = self.model.as_ref().map(|m| m.resolve(scene)).ok_or_else(|| {
            format!("{} is missing: the exported model file (`physskin export`)", key("model"))
        })?;
        if let Some(name) = self.name.as_deref().filter(|n| !is_plain_file_name(n)) {
            return Err(format!(
                "{} = {name:?} must be a plain name (it names output files): no `/`, `\\` or `..`",
                key("name")
            ));
        }
        let placement = self.placement();
        self.check_values(i, &placement)?;
        self.check_regions(i)?;
        if self.handles == Some(0) {
            let given = if self.handles_given { " (given by --handles)" } else { "" };
            return Err(format!(
                "{} = 0{given} must be at least 1 (leave it out for all the model's handles)",
                key("handles")
            ));
        }
        check_procedural(&source, &key("procedural.dims"))?;
        Ok(ObjectScene {
            name: self.name.unwrap_or_else(|| format!("object{i}")),
            source,
            model,
            anchor: self.anchor,
            placement,
            regions: self.regions,
            youngs_modulus: self.youngs_modulus,
            poisson_ratio: self.poisson_ratio,
            density: self.density,
            handles: self.handles,
            handles_given: self.handles_given,
        })
    }

    fn material(&self) -> Material {
        Material {
            youngs_modulus: self.youngs_modulus,
            poisson_ratio: self.poisson_ratio,
            density: self.density,
        }
    }

    fn placement(&self) -> Placement {
        Placement {
            units: self.units,
            position: self.position,
            rotation: self.rotation,
            velocity: self.velocity,
            angular_velocity: self.angular_velocity,
        }
    }

    /// The material, the units and the placement values.
    fn check_values(&self, i: usize, placement: &Placement) -> Result<(), String> {
        self.material().check().map_err(|m| format!("objects[{i}].{m}"))?;
        if !(self.units > 0.0 && self.units.is_finite()) {
            return Err(format!(
                "objects[{i}].units = {} must be a positive number of metres per file unit",
                self.units
            ));
        }
        if !placement.is_finite() {
            return Err(format!(
                "objects[{i}].position, rotation, velocity and angular_velocity must be finite"
            ));
        }
        Ok(())
    }

    /// Each region: one box, and a sound material.
    fn check_regions(&self, i: usize) -> Result<(), String> {
        let base = self.material();
        for (r, reg) in self.regions.iter().enumerate() {
            let rk = format!("objects[{i}].regions[{r}]");
            if reg.box_.is_some() == reg.box_fraction.is_some() {
                return Err(format!("{rk} needs exactly one of `box` or `box_fraction`"));
            }
            reg.material(&base).check().map_err(|m| format!("{rk}.{m}"))?;
        }
        Ok(())
    }
}

/// A procedural shape's sizes are positive metres.
fn check_procedural(source: &ObjectSource, key: &str) -> Result<(), String> {
    if let ObjectSource::Procedural(p) = source
        && (!p.dims.iter().all(|d| d.is_finite() && *d >= 0.0)
            || p.dims[0] <= 0.0
            || p.dims[1] <= 0.0)
    {
        return Err(format!("{key} = {:?} must be positive sizes in metres", p.dims));
    }
    Ok(())
}
