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
    /// ∇_X W at each vertex, `[vertex][column]`, 1/m; empty unless the output needs each
    /// vertex's deformation gradient (Gaussian splats deform their covariances by it).
    pub weight_gradients: Vec<[f64; 3]>,
}

impl SurfaceBinding {
    /// A_v = W(X_v) ⊗ [I₃; 0] + ∇W(X_v) ⊗ [X_v; 1] per vertex (4K × 3, column-major, the
    /// layout of the simulator's per-point maps), so F_v = I + Zmat A_v; empty when the bake
    /// kept no vertex gradients.
    pub fn jacobians(&self, k: usize) -> Vec<f64> {
        let n4 = 4 * k;
        if self.weight_gradients.is_empty() {
            return Vec::new();
        }
        let mut out = vec![0.0; self.rest.len() * n4 * 3];
        for (v, x) in self.rest.iter().enumerate() {
            let a = &mut out[v * n4 * 3..(v + 1) * n4 * 3];
            let xh = [x[0], x[1], x[2], 1.0];
            for i in 0..k {
                let g = self.weight_gradients[v * k + i];
                let w = self.weights[v * k + i];
                for c in 0..4 {
                    for s in 0..3 {
                        a[s * n4 + 4 * i + c] = xh[c] * g[s] + if c == s { w } else { 0.0 };
                    }
                }
            }
        }
        out
    }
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
        let g = &self.surface.weight_gradients;
        if !g.is_empty() && g.len() != n * k {
            return Err(format!(
                "surface has {} weight gradients for {n} vertices × {k} columns",
                g.len()
            ));
        }
        if !g.iter().flatten().all(|x| x.is_finite()) {
            return Err("surface weight gradients contain NaN or infinity".into());
        }
        if self.contact_vertices.iter().any(|&v| v as usize >= n) {
            return Err("a contact vertex is out of range".into());
        }
        Ok(())
    }

    /// The bake with every point's columns replaced: `f(rest, W, ∇W)` gives the new
    /// `columns` values and gradients of a point. Surface vertices pass an empty ∇W when the
    /// bake kept none (and their returned gradients are dropped).
    pub fn map_columns(
        &self,
        columns: usize,
        f: impl Fn(&[f64; 3], &[f64], &[[f64; 3]]) -> (Vec<f64>, Vec<[f64; 3]>),
    ) -> BakedObject {
        self.map_columns_indexed(columns, |_, x, w, g| f(x, w, g))
    }

    /// [`BakedObject::map_columns`] with each point's index first: the cubature points are
    /// 0..P, the surface vertices P + v (so values computed beforehand can be looked up).
    pub fn map_columns_indexed(
        &self,
        columns: usize,
        f: impl Fn(usize, &[f64; 3], &[f64], &[[f64; 3]]) -> (Vec<f64>, Vec<[f64; 3]>),
    ) -> BakedObject {
        let k = self.columns;
        let np = self.cubature.len();
        let cubature = self
            .cubature
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let (weights, weight_gradients) = f(i, &c.rest, &c.weights, &c.weight_gradients);
                CubaturePoint { rest: c.rest, volume: c.volume, weights, weight_gradients }
            })
            .collect();
        let kept = !self.surface.weight_gradients.is_empty();
        let mut surface = SurfaceBinding {
            rest: self.surface.rest.clone(),
            faces: self.surface.faces.clone(),
            weights: Vec::with_capacity(self.surface.rest.len() * columns),
            weight_gradients: Vec::new(),
        };
        for (v, x) in self.surface.rest.iter().enumerate() {
            let g: &[[f64; 3]] =
                if kept { &self.surface.weight_gradients[v * k..(v + 1) * k] } else { &[] };
            let (w, gw) = f(np + v, x, &self.surface.weights[v * k..(v + 1) * k], g);
            surface.weights.extend(w);
            if kept {
                surface.weight_gradients.extend(gw);
            }
        }
        BakedObject { columns, cubature, surface, contact_vertices: self.contact_vertices.clone() }
    }

    /// Axis-aligned bounds `(min, max)` of the cubature points and the surface, m.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for x in self.cubature.iter().map(|c| &c.rest).chain(&self.surface.rest) {
            for d in 0..3 {
                lo[d] = lo[d].min(x[d]);
                hi[d] = hi[d].max(x[d]);
            }
        }
        (lo, hi)
    }

    /// Total volume, m³.
    pub fn volume(&self) -> f64 {
        self.cubature.iter().map(|c| c.volume).sum()
    }
}
