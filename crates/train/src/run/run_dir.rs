//! The run directory: how a run treats the checkpoints already there ([`Start`]), the
//! resolved config a resume must match, and atomic replacement of the files a run rewrites.

use std::path::{Path, PathBuf};

use crate::error::io_err;
use crate::{TrainConfig, TrainError, latest_checkpoint};

/// How a run treats a run directory that already has checkpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Start at step 0; refused if the run directory already holds checkpoints, so a
    /// finished or crashed run is never overwritten by accident.
    New,
    /// Continue from the newest checkpoint (or from step 0 if there is none yet). The config
    /// must match the run's `config.toml`, except `train.time_limit_s`.
    Resume,
    /// Delete the run's checkpoints and start at step 0.
    Restart,
}

/// What `--restart` deletes: everything a run writes but its `config.toml`.
const RUN_OUTPUTS: [&str; 5] =
    ["checkpoints", "metrics.csv", "validation.csv", "skipped_steps.log", "tensorboard"];

/// Checks the run directory against `start` and returns the checkpoint to resume from.
pub(super) fn prepare_run_dir(
    config: &TrainConfig,
    run_dir: &Path,
    start: Start,
) -> Result<Option<PathBuf>, TrainError> {
    let latest = latest_checkpoint(run_dir).ok();
    match (start, latest) {
        (Start::New, Some((step, _))) => Err(TrainError::Checkpoint {
            path: run_dir.to_path_buf(),
            message: format!(
                "this run already has a checkpoint at step {step}; pass --resume to continue it, --restart to discard it, or choose another run.name"
            ),
        }),
        (Start::Restart, _) => {
            remove_outputs(run_dir)?;
            Ok(None)
        }
        (Start::Resume, Some((_, dir))) => {
            check_same_config(config, run_dir)?;
            Ok(Some(dir))
        }
        (Start::New | Start::Resume, None) => Ok(None),
    }
}

/// Deletes the run's outputs ([`RUN_OUTPUTS`]); one that is not there is no error.
fn remove_outputs(run_dir: &Path) -> Result<(), TrainError> {
    for sub in RUN_OUTPUTS {
        let p = run_dir.join(sub);
        let gone = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        match gone {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(TrainError::Io { path: p, error: e });
            }
            _ => {}
        }
    }
    Ok(())
}

/// Refuses a resume whose config differs from the run's `config.toml`, naming the keys.
fn check_same_config(config: &TrainConfig, run_dir: &Path) -> Result<(), TrainError> {
    let stored_path = run_dir.join("config.toml");
    let stored = std::fs::read_to_string(&stored_path).map_err(io_err(&stored_path))?;
    let differences: Vec<String> = match config_differences(&stored, &config.to_toml()?, true) {
        Some(keys) => {
            keys.into_iter().map(|(key, was, now)| format!("{key}: was {was}, now {now}")).collect()
        }
        None => vec!["the run's config.toml is not readable TOML".into()],
    };
    if !differences.is_empty() {
        return Err(TrainError::Checkpoint {
            path: stored_path,
            message: format!(
                "the config differs from the one this run was started with ({}); resume with the original config or start a new run",
                differences.join(", ")
            ),
        });
    }
    Ok(())
}

/// (dotted key, value in `a`, value in `b`) for each key whose values differ between two
/// resolved configs; `train.time_limit_s` aside when `resuming` (extending a time-limited
/// run is what resuming is for). `None` if either is not TOML.
pub(crate) fn config_differences(
    a: &str,
    b: &str,
    resuming: bool,
) -> Option<Vec<(String, String, String)>> {
    type Difference = (String, String, String);
    fn walk(
        prefix: &str,
        a: Option<&toml::Value>,
        b: Option<&toml::Value>,
        resuming: bool,
        out: &mut Vec<Difference>,
    ) {
        match (a, b) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, x.get(k), y.get(k), resuming, out);
                }
            }
            (x, y) if x == y => {}
            (x, y) => {
                if !(resuming && prefix == "train.time_limit_s") {
                    let show =
                        |v: Option<&toml::Value>| v.map_or("(absent)".into(), |v| v.to_string());
                    out.push((prefix.to_string(), show(x), show(y)));
                }
            }
        }
    }
    let parse = |t: &str| t.parse::<toml::Table>().map(toml::Value::Table).ok();
    let (a, b) = (parse(a)?, parse(b)?);
    let mut out = Vec::new();
    walk("", Some(&a), Some(&b), resuming, &mut out);
    Some(out)
}

/// Writes a file under a temporary name and renames it into place.
pub(super) fn write_replacing(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}
