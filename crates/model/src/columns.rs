//! How raw learned columns become the W a runtime uses, on the host in f64: the m × m map
//! the export's [`WeightConvention`] asks for, estimated from the raw columns at a shape's
//! normalisation set. The training side of the same convention is
//! [`crate::column_norms`] and [`crate::orthonormalizing_transform`] on tensors.

use crate::WeightConvention;

/// W = raw mapped column by column: what a bake applies to every row of the raw field.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnMap {
    /// Column j divided by `divisors[j]` (its norm; 1 for raw columns).
    Divide(Vec<f64>),
    /// W = raw · T, T upper-triangular, m × m row-major (orthonormalised columns).
    Mix(Vec<f64>),
}

impl ColumnMap {
    /// One row of W from one row of raw values.
    pub fn row(&self, raw: &[f64]) -> Vec<f64> {
        match self {
            ColumnMap::Divide(d) => raw.iter().zip(d).map(|(v, n)| v / n).collect(),
            ColumnMap::Mix(t) => mix(raw, t, |v| *v),
        }
    }

    /// One row of ∇W from the raw gradients, each divided by `scale` as well (frame units).
    pub fn gradient_row(&self, raw: &[[f64; 3]], scale: f64) -> Vec<[f64; 3]> {
        match self {
            ColumnMap::Divide(d) => {
                raw.iter().zip(d).map(|(g, n)| g.map(|v| v / n / scale)).collect()
            }
            ColumnMap::Mix(t) => {
                let axis = |a: usize| mix(raw, t, |g: &[f64; 3]| g[a]);
                let [x, y, z] = [axis(0), axis(1), axis(2)];
                (0..raw.len()).map(|c| [x[c] / scale, y[c] / scale, z[c] / scale]).collect()
            }
        }
    }
}

/// Row `raw` (values picked by `f`) times the m × m matrix `t`.
fn mix<T>(raw: &[T], t: &[f64], f: impl Fn(&T) -> f64) -> Vec<f64> {
    let m = raw.len();
    (0..m).map(|c| (0..=c).map(|j| f(&raw[j]) * t[j * m + c]).sum()).collect()
}

impl WeightConvention {
    /// How many normalisation points [`WeightConvention::column_map`] wants the raw columns
    /// at: the orthonormalisation's, when on, else the normalisation's.
    pub fn map_points(&self) -> usize {
        if self.orthonormalization_points > 0 {
            self.orthonormalization_points
        } else {
            self.normalization_points
        }
    }

    /// The map from raw columns to W, from the raw columns at the normalisation set
    /// (`rows`: [`WeightConvention::map_points`] rows × m, row-major): the upper-triangular
    /// orthonormalising map with the Gram scaled to `normalization_points` rows when
    /// orthonormalised, the division by ‖raw_j‖ + 1e-8 when normalised, none otherwise.
    /// Errs when the columns are linearly dependent on this shape.
    pub fn column_map(&self, rows: &[f64], m: usize) -> Result<ColumnMap, String> {
        let n = rows.len() / m.max(1);
        if self.orthonormalization_points > 0 {
            let scale = self.normalization_points as f64 / n.max(1) as f64;
            orthonormalizing_map(rows, m, scale).map(ColumnMap::Mix)
        } else if self.normalize_columns {
            let norm =
                |j: usize| (0..n).map(|r| rows[r * m + j] * rows[r * m + j]).sum::<f64>().sqrt();
            Ok(ColumnMap::Divide((0..m).map(|j| norm(j) + 1e-8).collect()))
        } else {
            Ok(ColumnMap::Divide(vec![1.0; m]))
        }
    }
}

/// The upper-triangular T (row-major, m × m) with Tᵀ (scale · rawᵀ raw) T = I: the inverse
/// transpose of the Gram's Cholesky factor, which is Gram–Schmidt in column order (each
/// prefix keeps its span). Errs naming the first column that the ones before it span to
/// within 1e-6 of its norm.
pub fn orthonormalizing_map(rows: &[f64], m: usize, scale: f64) -> Result<Vec<f64>, String> {
    let n = rows.len() / m.max(1);
    let mut gram = vec![0.0; m * m];
    for r in rows.chunks_exact(m).take(n) {
        for i in 0..m {
            for j in 0..=i {
                gram[i * m + j] += scale * r[i] * r[j];
            }
        }
    }
    // G = L Lᵀ, L lower-triangular.
    let mut l = vec![0.0; m * m];
    for i in 0..m {
        for j in 0..=i {
            let s = gram[i * m + j] - (0..j).map(|k| l[i * m + k] * l[j * m + k]).sum::<f64>();
            if i == j {
                if !(s > 1e-12 * gram[i * m + i]) || !s.is_finite() {
                    return Err(format!(
                        "learned column {i} is (numerically) a combination of the {i} before it on this shape, so they cannot be orthonormalised"
                    ));
                }
                l[i * m + i] = s.sqrt();
            } else {
                l[i * m + j] = s / l[j * m + j];
            }
        }
    }
    // T = L⁻ᵀ: solve Lᵀ T = I column by column (back substitution).
    let mut t = vec![0.0; m * m];
    for c in 0..m {
        for i in (0..=c).rev() {
            let e = if i == c { 1.0 } else { 0.0 };
            let s = e - (i + 1..=c).map(|k| l[k * m + i] * t[k * m + c]).sum::<f64>();
            t[i * m + c] = s / l[i * m + i];
        }
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn convention(ortho: usize) -> WeightConvention {
        WeightConvention {
            normalize_columns: true,
            normalization_points: 500,
            encoder_points: 512,
            fd_step: 3e-4,
            orthonormalization_points: ortho,
        }
    }

    /// rows · T has the Gram (scaled to 500 rows) I, T is upper-triangular, and T's leading
    /// k × k block is the map of the first k columns alone (prefixes keep their span).
    #[test]
    fn the_map_orthonormalises_and_keeps_every_prefix() {
        let (n, m) = (2000, 4);
        let rows: Vec<f64> =
            (0..n * m).map(|i| ((i * 7919 % 1013) as f64 / 506.5 - 1.0) + (i % m) as f64).collect();
        let conv = convention(n);
        let ColumnMap::Mix(t) = conv.column_map(&rows, m).unwrap() else { panic!("not mixed") };
        for i in 0..m {
            for j in 0..m {
                let g: f64 = (0..n)
                    .map(|r| {
                        let q =
                            |c: usize| (0..m).map(|k| rows[r * m + k] * t[k * m + c]).sum::<f64>();
                        q(i) * q(j)
                    })
                    .sum::<f64>()
                    * 500.0
                    / n as f64;
                assert!((g - f64::from(u8::from(i == j))).abs() < 1e-10, "G[{i}][{j}] = {g}");
                if i > j {
                    assert_eq!(t[i * m + j], 0.0);
                }
            }
        }
        let k = 2;
        let prefix: Vec<f64> = rows.chunks(m).flat_map(|r| r[..k].to_vec()).collect();
        let ColumnMap::Mix(tk) = conv.column_map(&prefix, k).unwrap() else { panic!() };
        for i in 0..k {
            for j in 0..k {
                assert!((tk[i * k + j] - t[i * m + j]).abs() < 1e-12);
            }
        }
    }

    /// Normalised-only columns get the diagonal of inverse norms; dependent columns are
    /// refused by index, not turned into infinities.
    #[test]
    fn normalised_maps_are_diagonal_and_dependent_columns_are_refused() {
        let rows = [3.0, 1.0, 4.0, 2.0]; // 2 rows × 2 columns
        let map = convention(0).column_map(&rows, 2).unwrap();
        assert_eq!(map, ColumnMap::Divide(vec![5.0 + 1e-8, 5f64.sqrt() + 1e-8]));
        assert_eq!(map.row(&[3.0, 1.0]), vec![3.0 / (5.0 + 1e-8), 1.0 / (5f64.sqrt() + 1e-8)]);
        let mixed = ColumnMap::Mix(vec![2.0, 1.0, 0.0, 3.0]);
        assert_eq!(mixed.row(&[1.0, 1.0]), vec![2.0, 4.0]);
        let g = mixed.gradient_row(&[[1.0, 0.0, 2.0], [1.0, 1.0, 0.0]], 2.0);
        assert_eq!(g, vec![[1.0, 0.0, 2.0], [2.0, 1.5, 1.0]]);
        let dependent = [1.0, 2.0, 2.0, 4.0, 3.0, 6.0];
        let e = convention(3).column_map(&dependent, 2).unwrap_err();
        assert!(e.contains("column 1"), "{e}");
    }
}
