//! Training checkpoints. What to keep ([`CheckpointPolicy`]) is separate from how a
//! checkpoint is written ([`CheckpointWriter`]): each one is a directory
//! `checkpoints/step_NNNNNNNN/` with `model.bpk` (burnpack), `optimizer.bin` and
//! `state.toml`, written under a temporary name and renamed into place, so a crash never
//! leaves a half-written checkpoint under a real name.

use std::path::{Path, PathBuf};

use crate::TrainError;
use crate::error::io_err;

/// When to write checkpoints and how many to keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckpointPolicy {
    /// Write after every this many steps.
    pub every: usize,
    /// Keep the newest this many.
    pub keep_last: usize,
}

impl CheckpointPolicy {
    /// Whether a checkpoint is due after `step` steps have been taken, of `total`.
    pub fn due(&self, steps_done: usize, total: usize) -> bool {
        steps_done == total || steps_done.is_multiple_of(self.every.max(1))
    }
}

/// Writes checkpoint directories atomically under `<run>/checkpoints/`.
pub(crate) struct CheckpointWriter {
    dir: PathBuf,
}

impl CheckpointWriter {
    pub(crate) fn new(run_dir: &Path) -> Result<Self, TrainError> {
        let dir = run_dir.join("checkpoints");
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        Ok(CheckpointWriter { dir })
    }

    /// Writes one checkpoint after `steps_done` steps and prunes to `policy.keep_last`.
    pub(crate) fn write(
        &self,
        steps_done: usize,
        model: &[u8],
        optimizer: &[u8],
        policy: &CheckpointPolicy,
    ) -> Result<PathBuf, TrainError> {
        let name = format!("step_{steps_done:08}");
        let tmp = self.dir.join(format!(".{name}.tmp"));
        let dest = self.dir.join(&name);
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        for (file, bytes) in [
            ("model.bpk", model),
            ("optimizer.bin", optimizer),
            ("state.toml", format!("format = 1\nsteps_done = {steps_done}\n").as_bytes()),
        ] {
            let p = tmp.join(file);
            std::fs::write(&p, bytes).map_err(io_err(&p))?;
        }
        if dest.exists() {
            std::fs::remove_dir_all(&dest).map_err(io_err(&dest))?;
        }
        std::fs::rename(&tmp, &dest).map_err(io_err(&dest))?;
        let mut all = list(&self.dir)?;
        while all.len() > policy.keep_last.max(1) {
            let (_, old) = all.remove(0);
            std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
        }
        Ok(dest)
    }
}

/// Completed checkpoints of a `checkpoints/` directory, oldest first.
fn list(dir: &Path) -> Result<Vec<(usize, PathBuf)>, TrainError> {
    let mut out: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let step = name.strip_prefix("step_")?.parse().ok()?;
            e.path().join("model.bpk").is_file().then(|| (step, e.path()))
        })
        .collect();
    out.sort();
    Ok(out)
}

/// The newest complete checkpoint of a run directory and its step count.
pub fn latest_checkpoint(run_dir: &Path) -> Result<(usize, PathBuf), TrainError> {
    let dir = run_dir.join("checkpoints");
    if !dir.is_dir() {
        return Err(TrainError::Checkpoint {
            path: run_dir.to_path_buf(),
            message:
                "no checkpoints/ directory: is this a run directory written by `physskin train`?"
                    .into(),
        });
    }
    list(&dir)?.pop().ok_or_else(|| TrainError::Checkpoint {
        path: dir,
        message: "no complete checkpoint yet (the run stopped before its first checkpoint)".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_atomically_and_prunes() {
        let run = std::env::temp_dir().join(format!("physskin-ckpt-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        let w = CheckpointWriter::new(&run).unwrap();
        let policy = CheckpointPolicy { every: 1, keep_last: 2 };
        for s in 1..=4 {
            w.write(s, b"m", b"o", &policy).unwrap();
        }
        // A crash mid-write leaves only a hidden temp dir, which is ignored.
        std::fs::create_dir_all(run.join("checkpoints/.step_00000005.tmp")).unwrap();
        let (step, path) = latest_checkpoint(&run).unwrap();
        assert_eq!(step, 4);
        assert!(path.join("state.toml").is_file());
        assert_eq!(list(&run.join("checkpoints")).unwrap().len(), 2);
        assert!(latest_checkpoint(&run.join("nope")).is_err());
    }
}
