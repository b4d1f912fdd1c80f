//! The modal measure of `physskin eval`: per shape, the lowest non-rigid free-body
//! frequencies of the baked subspace (Rayleigh–Ritz on its rest Hessian and reduced mass,
//! `physskin_sim::rayleigh_ritz`) against full-space FEM on the same shape
//! (`physskin_fem::FemBody::modes`), and their ratios. A ratio above 1 is a subspace too
//! stiff to bend as the shape does; a good basis gives ≈ 1 whatever its training losses.
//!
//! The FEM mesh has cells of ⅙ of the shape's thickness (its largest inscribed ball's
//! diameter, which sees a twisted or diagonal bar's thickness where its bounding box does
//! not) or 1/24 of the longest side, whichever is smaller, coarsened until at most
//! `fem_cells` cells are filled; a second mesh 1.5× coarser, and the two extrapolated to
//! h → 0 (`physskin_fem::extrapolate`: linear tets are stiff in bending and converge as h²;
//! the extrapolation of 6 and 4 cells across lands within 2 % of Euler–Bernoulli on a free
//! beam, where 6 cells alone are 4 % stiff), give the reference, except on a mode the
//! coarser mesh rings lower than the finer, where the finer is kept. Until Dec 24 the cells were
//! ¼ of the bounding box's thinnest side: 4 and 2.7 across a straight bar, whose
//! extrapolation overshot Euler–Bernoulli by 7.5 % (below it), and 2 and 1.3 across a
//! bar twisted a half turn, whose locked meshes agreed within 3 % and rang 34 % stiff.
//! Both bodies use the same stable Neo-Hookean material at rest
//! (`material`), so the ratios do not depend on E or ρ.
//! A shape of several disconnected parts has 6 rigid modes per part: that many are
//! skipped in both spectra. Where the two FEM meshes disagree by more than
//! [`MAX_FEM_CHANGE`] on a compared mode (a part held by a single edge or vertex at one
//! resolution, a wall one cell thick), the extrapolation means nothing (it can even go
//! negative), so the shape is reported as failed, not averaged.

/// The largest change of a compared FEM frequency between cell h and 1.5 h for which the
/// extrapolation to h → 0 is trusted (on the free beam of the tests it is about 5 %).
pub const MAX_FEM_CHANGE: f64 = 0.3;

use std::path::Path;

use anyhow::{Context, Result};
use physskin_fem::{FemBody, FemMaterial, TetMesh};
use physskin_geom::TriMesh;
use physskin_runtime::{BakeSettings, BakeShape, LoadedModel, bake, basis};
use physskin_sim::{Body, Material, Subspace, rayleigh_ritz};
use serde::Serialize;

/// How the modal measure is taken.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalOptions {
    /// Off: `eval` reports no frequencies (`--no-modal`).
    pub enabled: bool,
    /// Non-rigid modes compared.
    pub modes: usize,
    /// The material of both bodies (E and ρ cancel in the ratios; ν does not).
    pub material: Material,
    /// The bake: cubature points, interior resolution, the hybrid basis's degree.
    pub bake: BakeSettings,
    /// Most filled FEM cells (each 6 tets); bounds the reference's cost.
    pub fem_cells: usize,
    /// The FEM cell side, m, in place of the rule of the module docs (`--modal-fem-cell`):
    /// to check the reference's convergence on a shape whose thin parts the bounding box
    /// does not show.
    pub fem_cell: Option<f64>,
}

/// The modal measure's interior grid cells along a shape's longest side (twice the runtime
/// bake's default, so that the cubature is drawn from finer samples).
pub const MODAL_INTERIOR_RESOLUTION: usize = 48;

impl Default for ModalOptions {
    fn default() -> Self {
        ModalOptions {
            enabled: true,
            modes: 6,
            material: Material { youngs_modulus: 1e6, poisson_ratio: 0.3, density: 1000.0 },
            bake: BakeSettings {
                cubature_points: 1000,
                interior_resolution: MODAL_INTERIOR_RESOLUTION,
                ..BakeSettings::default()
            },
            fem_cells: 8000,
            fem_cell: None,
        }
    }
}

impl ModalOptions {
    /// The defaults with the settings `physskin eval` exposes as flags, each checked and
    /// refused by its flag's name.
    pub fn with_flags(
        enabled: bool,
        degree: usize,
        cubature: usize,
        fem_cells: usize,
        poisson: f64,
    ) -> anyhow::Result<ModalOptions> {
        let defaults = ModalOptions::default();
        anyhow::ensure!(degree <= 4, "--modal-degree {degree} must lie in 0..=4");
        anyhow::ensure!(cubature >= 4, "--modal-cubature must be at least 4");
        anyhow::ensure!(fem_cells >= 8, "--modal-fem-cells must be at least 8");
        let material = Material { poisson_ratio: poisson, ..defaults.material };
        material.check().map_err(|e| anyhow::anyhow!("--modal-poisson: {e}"))?;
        Ok(ModalOptions {
            enabled,
            material,
            bake: BakeSettings {
                polynomial_degree: degree,
                cubature_points: cubature,
                ..defaults.bake
            },
            fem_cells,
            ..defaults
        })
    }
}

/// One shape's frequencies.
#[derive(Debug, Clone, Serialize)]
pub struct ModalEval {
    /// The subspace's lowest non-rigid frequencies, Hz.
    pub subspace_hz: Vec<f64>,
    /// FEM's, extrapolated to h → 0 from two meshes (module docs), Hz: the reference.
    pub fem_hz: Vec<f64>,
    /// FEM's on the finer mesh alone, Hz.
    pub fem_fine_hz: Vec<f64>,
    /// subspace / FEM, mode by mode.
    pub ratios: Vec<f64>,
    /// The first ratio.
    pub ratio_f1: f64,
    /// The mean ratio over the compared modes.
    pub ratio_mean: f64,
    /// Rigid modes skipped in both (6 per connected part).
    pub rigid_modes: usize,
    /// Columns of the baked basis (learned + polynomial + rigid).
    pub basis_columns: usize,
    /// FEM cell side, m, and its degrees of freedom.
    pub fem_cell_m: f64,
    /// FEM degrees of freedom.
    pub fem_dofs: usize,
    /// FEM's f1 on the 1.5× coarser mesh, Hz, and the relative change from it to the fine
    /// one (how far from converged the meshes are).
    pub fem_f1_coarse_hz: f64,
    /// The relative change of f1 from the coarse mesh to the fine one.
    pub fem_convergence: f64,
    /// Wall time of the subspace's and of the FEM's eigen-solves (both meshes), ms.
    pub subspace_ms: f64,
    /// The FEM's eigen-solves, ms.
    pub fem_ms: f64,
}

/// The FEM cell for `mesh` (module docs).
fn fem_cell(mesh: &TriMesh, max_cells: usize) -> f64 {
    let (lo, hi) = mesh.bounds();
    let e = hi - lo;
    let mut cell = (e.max() / 24.0).min(thickness(mesh).unwrap_or(e.min()) / CELLS_ACROSS);
    // Grow the cell until the filled count (estimated from the shape's volume) fits.
    let volume = mesh.signed_volume().abs().max(1e-3 * e.x * e.y * e.z);
    while volume / cell.powi(3) > max_cells as f64 {
        cell *= 1.1;
    }
    cell
}

/// FEM cells across a shape's thickness on the finer mesh, so 4 on the coarser: the pair
/// whose extrapolation the tests check against Euler–Bernoulli.
const CELLS_ACROSS: f64 = 6.0;

/// The shape's thickness: its largest inscribed ball's diameter, from interior samples 64
/// to the longest side (`physskin_geom::inscribed_diameter`), never above the bounding box's
/// thinnest side. `None` where the mesh holds no samples.
fn thickness(mesh: &TriMesh) -> Option<f64> {
    let interior = physskin_geom::sample_interior(mesh, 64, Path::new("mesh")).ok()?;
    let (lo, hi) = mesh.bounds();
    physskin_geom::inscribed_diameter(mesh, &interior).map(|d| d.min((hi - lo).min()))
}

fn fem_modes(
    mesh: &TriMesh,
    cell: f64,
    material: &Material,
    count: usize,
) -> Result<physskin_fem::FemModes> {
    let tets = TetMesh::from_mesh_with_cell(mesh, cell)?;
    let body = FemBody::new(tets, FemMaterial::neohookean(material), material.density)?;
    Ok(body.modes(&vec![false; body.vertex_count()], count)?)
}

/// Full-space FEM's free-body modes of one shape at cells h and 1.5 h: the modal measure's
/// reference. It depends on the mesh and the material only, so a caller comparing several
/// bases of one shape computes it once ([`evaluate_against`]).
pub struct FemReference {
    cell: f64,
    fine: physskin_fem::FemModes,
    coarse: physskin_fem::FemModes,
    ms: f64,
}

impl FemReference {
    /// The reference of `mesh` with `opts`' material, modes and cell budget.
    pub fn of(mesh: &TriMesh, opts: &ModalOptions) -> Result<FemReference> {
        let t1 = std::time::Instant::now();
        let m = &opts.material;
        let cell = opts.fem_cell.unwrap_or_else(|| fem_cell(mesh, opts.fem_cells));
        let fine = fem_modes(mesh, cell, m, opts.modes).context("the FEM reference")?;
        let coarse =
            fem_modes(mesh, 1.5 * cell, m, opts.modes).context("the coarser FEM reference")?;
        let ms = t1.elapsed().as_secs_f64() * 1e3;
        anyhow::ensure!(
            coarse.parts == fine.parts,
            "the FEM meshes at {cell:.4} m and {:.4} m have {} and {} parts: refine (--modal-fem-cells)",
            1.5 * cell,
            fine.parts,
            coarse.parts
        );
        Ok(FemReference { cell, fine, coarse, ms })
    }
}

/// The reference frequencies: the two meshes extrapolated to h → 0, mode by mode, except
/// where the coarser mesh rings lower than the finer. Linear tets on one geometry converge
/// from above, so that means the two voxelisations differ in shape more than in resolution
/// (the staircases of a diagonal thin part) and the extrapolation would run away from both
/// (measured: a bar turned 45° about its axis, 2.78 and 2.50 Hz extrapolated to 3.01 against
/// Euler–Bernoulli's 2.54); the finer mesh's frequency, stiff from above, is kept there.
fn reference_hz(fine: &[f64], coarse: &[f64]) -> Vec<f64> {
    let extrapolated = physskin_fem::extrapolate(fine, coarse, 1.5);
    extrapolated
        .iter()
        .zip(fine.iter().zip(coarse))
        .map(|(x, (f, c))| if c < f { *f } else { *x })
        .collect()
}

/// The modal measure of one shape (module docs).
pub fn evaluate(
    model: &LoadedModel,
    mesh: &TriMesh,
    path: &Path,
    opts: &ModalOptions,
) -> Result<ModalEval> {
    let (subspace, columns, subspace_ms) = subspace_modes(model, mesh, path, opts)?;
    let reference = FemReference::of(mesh, opts)?;
    compare(&subspace, columns, subspace_ms, &reference, opts)
}

/// The rigid modes of `mesh` in the modal measure: 6 per connected part of the voxel mesh
/// the FEM reference would build, without its eigen-solve. What
/// [`subspace_frequencies`] skips; one count serves every basis of the shape.
pub fn rigid_modes(mesh: &TriMesh, opts: &ModalOptions) -> Result<usize> {
    let cell = opts.fem_cell.unwrap_or_else(|| fem_cell(mesh, opts.fem_cells));
    let tets = TetMesh::from_mesh_with_cell(mesh, cell)?;
    let m = &opts.material;
    Ok(6 * FemBody::new(tets, FemMaterial::neohookean(m), m.density)?.parts())
}

/// The baked subspace's lowest `opts.modes` frequencies on `mesh` after its `rigid` ones
/// ([`rigid_modes`]), Hz, without the FEM. A Ritz space's frequencies bound the shape's
/// from above (up to cubature error), so of two bases of one shape the lower set is the
/// better one: what `refine` keeps a refinement by.
pub fn subspace_frequencies(
    model: &LoadedModel,
    mesh: &TriMesh,
    path: &Path,
    opts: &ModalOptions,
    rigid: usize,
) -> Result<Vec<f64>> {
    let (subspace, _, _) = subspace_modes(model, mesh, path, opts)?;
    let hz = subspace.elastic(rigid, opts.modes);
    anyhow::ensure!(
        hz.len() == opts.modes,
        "the subspace has {} coordinates: too few for {} modes after {rigid} rigid ones",
        subspace.dofs,
        opts.modes
    );
    Ok(hz)
}

/// The modal measure of one shape against a reference computed before.
pub fn evaluate_against(
    model: &LoadedModel,
    mesh: &TriMesh,
    path: &Path,
    opts: &ModalOptions,
    reference: &FemReference,
) -> Result<ModalEval> {
    let (subspace, columns, subspace_ms) = subspace_modes(model, mesh, path, opts)?;
    compare(&subspace, columns, subspace_ms, reference, opts)
}

/// The baked subspace's Rayleigh–Ritz modes, its column count and what they cost, ms.
fn subspace_modes(
    model: &LoadedModel,
    mesh: &TriMesh,
    path: &Path,
    opts: &ModalOptions,
) -> Result<(physskin_sim::ModalReport, usize, f64)> {
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let t0 = std::time::Instant::now();
    let baked = bake(model, BakeShape::Mesh(mesh), &name, path, &opts.bake)?;
    let (object, _) = basis(&baked.object, &opts.bake, &[]).map_err(anyhow::Error::msg)?;
    let m = &opts.material;
    let body = Body::new(name, Subspace::new(&object, m.density), m.stable_neohookean());
    let subspace = rayleigh_ritz(&body).map_err(anyhow::Error::msg)?;
    Ok((subspace, object.columns, t0.elapsed().as_secs_f64() * 1e3))
}

/// The subspace's frequencies against the reference's extrapolation, refused where the
/// reference did not converge on a compared mode.
fn compare(
    subspace: &physskin_sim::ModalReport,
    basis_columns: usize,
    subspace_ms: f64,
    reference: &FemReference,
    opts: &ModalOptions,
) -> Result<ModalEval> {
    let FemReference { cell, fine, coarse, ms: fem_ms } = reference;
    let cell = *cell;
    let rigid = fine.rigid;
    let subspace_hz = subspace.elastic(rigid, opts.modes);
    let fem_hz = reference_hz(fine.elastic(), coarse.elastic());
    anyhow::ensure!(
        subspace_hz.len() == opts.modes && fem_hz.len() >= opts.modes,
        "the subspace has {} coordinates: too few for {} modes after {rigid} rigid ones",
        subspace.dofs,
        opts.modes
    );
    let (f_fine, f_coarse) = (fine.elastic(), coarse.elastic());
    let change =
        |k: usize| (f_coarse[k] - f_fine[k]).abs() / f_fine[k].abs().max(f64::MIN_POSITIVE);
    for k in 0..opts.modes {
        let change = change(k);
        anyhow::ensure!(
            change <= MAX_FEM_CHANGE && fem_hz[k] > 0.0 && fem_hz[k].is_finite(),
            "the FEM reference did not converge: mode {} is {:.4} Hz at {cell:.4} m cells and \
             {:.4} Hz at {:.4} m ({:.0} % apart, more than {:.0} %); raise --modal-fem-cells, \
             or look for parts joined only along an edge or at a point",
            k + 1,
            f_fine[k],
            f_coarse[k],
            1.5 * cell,
            100.0 * change,
            100.0 * MAX_FEM_CHANGE
        );
    }
    let ratios: Vec<f64> = subspace_hz.iter().zip(&fem_hz).map(|(s, f)| s / f).collect();
    Ok(ModalEval {
        ratio_f1: ratios[0],
        ratio_mean: ratios.iter().sum::<f64>() / ratios.len() as f64,
        subspace_hz,
        fem_convergence: change(0),
        fem_hz,
        fem_fine_hz: f_fine.to_vec(),
        ratios,
        rigid_modes: rigid,
        basis_columns,
        fem_cell_m: cell,
        fem_dofs: fine.dofs,
        fem_f1_coarse_hz: f_coarse[0],
        subspace_ms,
        fem_ms: *fem_ms,
    })
}

#[cfg(test)]
mod tests {
    use physskin_geom::{ProceduralKind, ProceduralShape, Vec3};

    use super::*;

    /// A free bar's first bending frequency, Euler–Bernoulli (β₁L = 4.7300) about its
    /// thin side, for `ModalOptions`' material.
    fn euler_bernoulli(length: f64, thin: f64, m: &Material) -> f64 {
        let c = (m.youngs_modulus / m.density * thin * thin / 12.0).sqrt();
        4.7300f64.powi(2) / (2.0 * std::f64::consts::PI * length * length) * c
    }

    #[test]
    fn the_reference_rings_a_free_bar_like_euler_bernoulli_however_it_lies() {
        let opts = ModalOptions::default();
        let want = euler_bernoulli(0.8, 0.05, &opts.material);
        let bar = ProceduralShape::new(ProceduralKind::Box, [0.8, 0.1, 0.05]).mesh();
        // Turned 45° about its long axis, its bounding box is 0.106 × 0.106 across: a cell
        // of ¼ of that (the rule of before) put 1.9 cells through its 0.05 m.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let turned = bar.map_vertices(|v| Vec3::new(v.x, h * (v.y - v.z), h * (v.y + v.z)));
        for (name, mesh) in [("bar", &bar), ("turned", &turned)] {
            let reference = FemReference::of(mesh, &opts).unwrap();
            let f1 = reference_hz(reference.fine.elastic(), reference.coarse.elastic())[0];
            eprintln!("{name}: FEM {f1:.3} Hz at {:.4} m cells; EB {want:.3} Hz", reference.cell);
            // Measured: 0.7 % below along the axes; 9 % above turned, where the voxel
            // staircases stiffen it (the rule of before failed it: 3.80 Hz and a broken
            // coarse mesh).
            let tolerance = if name == "bar" { 0.02 } else { 0.12 };
            assert!((f1 / want - 1.0).abs() < tolerance, "{name}: FEM {f1} Hz vs EB {want} Hz");
            assert!(reference.cell < 0.05 / 5.0, "{name}: {} m cells", reference.cell);
        }
    }
}
