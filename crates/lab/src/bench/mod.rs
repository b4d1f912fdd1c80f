//! `physskin bench …`: the network's cost (`model`) and the simulator's (`sim`), each as
//! one table of medians over repeated runs on this machine.

mod bake;
mod box_drop;
mod handles;
mod kernels;
mod model;
mod sim;
mod train_step;

pub use bake::{BakeBenchOptions, bake_bench};
pub use box_drop::{BoxDropOptions, box_drop};
pub use handles::{HandleBenchOptions, handles_bench};
pub use kernels::{KernelOptions, kernels};

pub use model::model;
pub use sim::{SimBenchOptions, sim};
pub use train_step::{TrainStepOptions, train_step};

/// Writes benchmark rows as pretty JSON to `path` and says so.
pub(crate) fn write_json<T: serde::Serialize>(
    path: &std::path::Path,
    rows: &[T],
) -> anyhow::Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(rows)?)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

/// (median, min, max) of a sample.
pub(crate) fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

#[cfg(test)]
mod tests {
    /// The kernel bench runs on a small synthetic bake and times every kernel it lists.
    #[test]
    fn the_kernel_bench_times_every_kernel_on_a_small_bake() {
        let opts = super::KernelOptions {
            handles: 4,
            cubature: 60,
            vertices: 400,
            runs: 1,
            json: None,
            baseline: None,
        };
        let rows = super::kernels(&opts).unwrap();
        assert_eq!(rows.len(), 8);
        assert!(rows.iter().all(|r| r.median_ms.is_finite() && r.median_ms >= 0.0));
        assert!(rows.iter().all(|r| r.handles == 4 && r.cubature == 60));
    }

    #[test]
    fn stats_are_median_min_max() {
        assert_eq!(super::stats(vec![3.0, 1.0, 2.0]), (2.0, 1.0, 3.0));
    }
}
