//! The bake contract: what the runtime hands to the simulator for one object, in world
//! units (metres). Plain data, so `sim` never sees the network and the network never sees
//! the solver.

/// One cubature point: where the elastic energy and the mass are sampled (PAPER.md §1, §6).
#[derive(Debug, Clone, PartialEq)]
pub struct CubaturePoint {
    /// Rest position X_p, metres.
    pub rest: [f64; 3],
    /// Volume v_p the point stands for, m³.
    pub volume: f64,
    /// W(X_p) for the K columns (m learned + the rigid one), dimensionless.
    pub weights: Vec<f64>,
    /// ∇_X W_i(X_p) for each column, 1/m.
    pub weight_gradients: Vec<[f64; 3]>,
}

/// The surface that is deformed and written out: rest vertices, faces and W per vertex.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SurfaceBinding {
    /// Rest vertex positions, metres.
    pub rest: Vec<[f64; 3]>,
    /// Triangles into `rest`.
    pub faces: Vec<[u32; 3]>,
    /// W at each vertex, row-major `[vertex][column]`, K columns.
    pub weights: Vec<f64>,
}

/// A shape with its skinning field sampled everywhere the simulator needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedObject {
    /// K = m learned columns + 1 rigid column.
    pub columns: usize,
    /// Cubature points for elastic energy, mass and gravity.
    pub cubature: Vec<CubaturePoint>,
    /// The render/output surface.
    pub surface: SurfaceBinding,
    /// Surface vertices (indices into `surface.rest`) used as contact points.
    pub contact_vertices: Vec<u32>,
}

impl BakedObject {
    /// Checks shapes and finiteness; returns what is wrong, for the caller to wrap with
    /// the object's name.
    pub fn check(&self) -> Result<(), String> {
        let k = self.columns;
        if k == 0 {
            return Err("the skinning field has no columns".into());
        }
        if self.cubature.is_empty() {
            return Err("no cubature points".into());
        }
        for (i, c) in self.cubature.iter().enumerate() {
            if c.weights.len() != k || c.weight_gradients.len() != k {
                return Err(format!(
                    "cubature point {i} has {} weights, expected {k}",
                    c.weights.len()
                ));
            }
            let finite = c.rest.iter().all(|x| x.is_finite())
                && c.weights.iter().all(|x| x.is_finite())
                && c.weight_gradients.iter().flatten().all(|x| x.is_finite());
            if !finite || !(c.volume > 0.0) {
                return Err(format!(
                    "cubature point {i} has a non-finite value or non-positive volume"
                ));
            }
        }
        let n = self.surface.rest.len();
        if self.surface.weights.len() != n * k {
            return Err(format!(
                "surface has {} weights for {n} vertices × {k} columns",
                self.surface.weights.len()
            ));
        }
        if !self.surface.weights.iter().all(|w| w.is_finite()) {
            return Err("surface weights contain NaN or infinity".into());
        }
        if self.contact_vertices.iter().any(|&v| v as usize >= n) {
            return Err("a contact vertex is out of range".into());
        }
        Ok(())
    }

    /// Total volume, m³.
    pub fn volume(&self) -> f64 {
        self.cubature.iter().map(|c| c.volume).sum()
    }
}
