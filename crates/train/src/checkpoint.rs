//! Training checkpoints. What to keep ([`CheckpointPolicy`]) is separate from how a
//! checkpoint is written ([`CheckpointWriter`]) and read back ([`read_checkpoint`]): each
//! one is a directory `checkpoints/step_NNNNNNNN/` with `model.bpk` (burnpack),
//! `optimizer.bin`, `combiner.bin` (M-ConFIG's per-loss moments; empty for ConFIG) and
//! `state.toml` (format version, where the data stream stands, the CRC-32 of each binary
//! file). `checkpoints/best/` is a copy of the best one by validation metric, with
//! `best.toml`. It is written under a temporary name, synced and
//! renamed into place, and old ones are renamed away before they are deleted, so a crash at
//! any moment leaves only complete checkpoints under real names.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::error::io_err;

/// The checkpoint layout this build writes and reads.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 3;

/// `state.toml` is a few lines; anything far larger is not one of ours.
const MAX_STATE_BYTES: u64 = 1 << 20;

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

/// Where the training data stream stands, so a resumed run draws exactly what the
/// uninterrupted run would have drawn.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct StreamState {
    /// Position of the ChaCha8 sampler (its word position; TOML has no u128, so decimal).
    pub rng_word_pos: String,
    /// The current epoch's shape order.
    pub order: Vec<usize>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    format: u32,
    steps_done: usize,
    model_crc32: u32,
    optimizer_crc32: u32,
    combiner_crc32: u32,
    stream: StreamState,
}

/// A checkpoint read back and verified.
pub(crate) struct Checkpoint {
    pub steps_done: usize,
    pub model: Vec<u8>,
    pub optimizer: Vec<u8>,
    pub combiner: Vec<u8>,
    /// The sampler's word position, parsed from [`StreamState::rng_word_pos`].
    pub rng_word_pos: u128,
    /// The epoch's shape order.
    pub order: Vec<usize>,
}

/// Writes checkpoint directories atomically under `<run>/checkpoints/`.
pub(crate) struct CheckpointWriter {
    dir: PathBuf,
}

impl CheckpointWriter {
    pub(crate) fn new(run_dir: &Path) -> Result<Self, TrainError> {
        let dir = run_dir.join("checkpoints");
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        // A crash inside `write_best` between its two renames leaves the previous best as
        // `.best.old` and no `best/`: put it back. (Both present: the new one is complete.)
        let (best, old) = (dir.join("best"), dir.join(".best.old"));
        if old.exists() {
            if best.exists() {
                std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
            } else {
                std::fs::rename(&old, &best).map_err(io_err(&best))?;
            }
        }
        Ok(CheckpointWriter { dir })
    }

    /// Writes one checkpoint after `steps_done` steps and prunes to `policy.keep_last`.
    pub(crate) fn write(
        &self,
        steps_done: usize,
        files: &CheckpointFiles,
        stream: &StreamState,
        policy: &CheckpointPolicy,
    ) -> Result<PathBuf, TrainError> {
        let CheckpointFiles { model, optimizer, combiner } = files;
        let name = format!("step_{steps_done:08}");
        let tmp = self.dir.join(format!(".{name}.tmp"));
        let dest = self.dir.join(&name);
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        let state = StateFile {
            format: CHECKPOINT_FORMAT_VERSION,
            steps_done,
            model_crc32: crc32fast::hash(model),
            optimizer_crc32: crc32fast::hash(optimizer),
            combiner_crc32: crc32fast::hash(combiner),
            stream: stream.clone(),
        };
        let state = toml::to_string(&state).map_err(|e| TrainError::Checkpoint {
            path: tmp.clone(),
            message: format!("cannot serialise state.toml: {e}"),
        })?;
        for (file, bytes) in [
            ("model.bpk", model.as_slice()),
            ("optimizer.bin", optimizer),
            ("combiner.bin", combiner),
            ("state.toml", state.as_bytes()),
        ] {
            let p = tmp.join(file);
            write_synced(&p, bytes)?;
        }
        if dest.exists() {
            discard(&self.dir, &dest)?;
        }
        std::fs::rename(&tmp, &dest).map_err(io_err(&dest))?;
        let mut all = list(&self.dir)?;
        while all.len() > policy.keep_last.max(1) {
            let (_, old) = all.remove(0);
            discard(&self.dir, &old)?;
        }
        Ok(dest)
    }

    /// Makes `checkpoint` the run's `checkpoints/best/` (a copy, so pruning never removes
    /// it), with `best.toml` naming the metric, its value and the step.
    pub(crate) fn write_best(
        &self,
        checkpoint: &Path,
        best: &BestRecord,
    ) -> Result<PathBuf, TrainError> {
        let tmp = self.dir.join(".best.tmp");
        let dest = self.dir.join("best");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        for file in ["model.bpk", "optimizer.bin", "combiner.bin", "state.toml"] {
            let bytes =
                std::fs::read(checkpoint.join(file)).map_err(io_err(&checkpoint.join(file)))?;
            write_synced(&tmp.join(file), &bytes)?;
        }
        let text = toml::to_string(best).map_err(|e| TrainError::Checkpoint {
            path: tmp.clone(),
            message: format!("cannot serialise best.toml: {e}"),
        })?;
        write_synced(&tmp.join("best.toml"), text.as_bytes())?;
        // Never a moment without a complete best: the old one is moved aside, the new one
        // renamed in, then the old one deleted (`new` repairs a crash in between).
        let old = self.dir.join(".best.old");
        let _ = std::fs::remove_dir_all(&old);
        if dest.exists() {
            std::fs::rename(&dest, &old).map_err(io_err(&old))?;
        }
        std::fs::rename(&tmp, &dest).map_err(io_err(&dest))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(dest)
    }
}

/// The three binary files of a checkpoint.
pub(crate) struct CheckpointFiles {
    pub model: Vec<u8>,
    pub optimizer: Vec<u8>,
    pub combiner: Vec<u8>,
}

/// `checkpoints/best/best.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BestRecord {
    /// The metric's name (`train.best_metric`).
    pub metric: String,
    /// Its value (lower is better).
    pub value: f64,
    /// The step of the checkpoint copied.
    pub steps_done: usize,
}

/// The run's best checkpoint so far, if any: its record and directory.
pub fn best_checkpoint(run_dir: &Path) -> Option<(BestRecord, PathBuf)> {
    let dir = run_dir.join("checkpoints").join("best");
    let text = std::fs::read_to_string(dir.join("best.toml")).ok()?;
    toml::from_str(&text).ok().map(|b| (b, dir))
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let mut f = std::fs::File::create(path).map_err(io_err(path))?;
    f.write_all(bytes).map_err(io_err(path))?;
    f.sync_all().map_err(io_err(path))
}

/// Renames a checkpoint to a hidden name first, so a crash mid-delete never leaves a
/// partial checkpoint under a real name.
fn discard(dir: &Path, checkpoint: &Path) -> Result<(), TrainError> {
    let name = checkpoint.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let trash = dir.join(format!(".{name}.old"));
    let _ = std::fs::remove_dir_all(&trash);
    std::fs::rename(checkpoint, &trash).map_err(io_err(checkpoint))?;
    std::fs::remove_dir_all(&trash).map_err(io_err(&trash))
}

/// Completed checkpoints of a `checkpoints/` directory, oldest first.
fn list(dir: &Path) -> Result<Vec<(usize, PathBuf)>, TrainError> {
    let mut out: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let step = name.strip_prefix("step_")?.parse().ok()?;
            let p = e.path();
            ["model.bpk", "optimizer.bin", "state.toml"]
                .iter()
                .all(|f| p.join(f).is_file())
                .then_some((step, p))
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

/// Verifies a checkpoint directory (format version, step, checksums) and returns its step
/// count; the error names the damaged file.
pub fn verify_checkpoint(dir: &Path) -> Result<usize, TrainError> {
    read_checkpoint(dir).map(|c| c.steps_done)
}

/// Reads a checkpoint directory and verifies its format version, step and checksums.
pub(crate) fn read_checkpoint(dir: &Path) -> Result<Checkpoint, TrainError> {
    let bad = |path: &Path, message: String| TrainError::Checkpoint { path: path.into(), message };
    let state_path = dir.join("state.toml");
    let len = std::fs::metadata(&state_path).map_err(io_err(&state_path))?.len();
    if len > MAX_STATE_BYTES {
        return Err(bad(&state_path, format!("{len} bytes; a state.toml is a few hundred")));
    }
    let text = std::fs::read_to_string(&state_path).map_err(io_err(&state_path))?;
    // Read the version alone first, so a file from another version gets that message and
    // not a key-by-key complaint.
    #[derive(Deserialize)]
    struct Version {
        format: Option<u32>,
    }
    let version: Version = toml::from_str(&text)
        .map_err(|e| bad(&state_path, format!("not a checkpoint state file: {e}")))?;
    match version.format {
        Some(CHECKPOINT_FORMAT_VERSION) => {}
        found => {
            return Err(bad(
                &state_path,
                format!(
                    "checkpoint format version {}, this build reads version {CHECKPOINT_FORMAT_VERSION}; resume it with the physskin version that wrote it, or start a new run",
                    found.map_or("(missing)".into(), |v| v.to_string())
                ),
            ));
        }
    }
    let state: StateFile = toml::from_str(&text)
        .map_err(|e| bad(&state_path, format!("not a checkpoint state file: {e}")))?;
    let dir_step = dir
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix("step_"))
        .and_then(|n| n.parse::<usize>().ok());
    if dir_step.is_some_and(|s| s != state.steps_done) {
        return Err(bad(
            &state_path,
            format!(
                "steps_done = {} but the directory is named for step {}",
                state.steps_done,
                dir_step.unwrap_or_default()
            ),
        ));
    }
    let rng_word_pos = state.stream.rng_word_pos.parse::<u128>().map_err(|_| {
        bad(
            &state_path,
            format!("stream.rng_word_pos = {:?} is not a number", state.stream.rng_word_pos),
        )
    })?;
    let read_checked = |file: &str, crc: u32| -> Result<Vec<u8>, TrainError> {
        let p = dir.join(file);
        let bytes = std::fs::read(&p).map_err(io_err(&p))?;
        let computed = crc32fast::hash(&bytes);
        if computed != crc {
            return Err(bad(
                &p,
                format!(
                    "checksum mismatch (state.toml says {crc:08x}, the file's is {computed:08x}): the file is truncated or corrupted; delete this checkpoint directory to fall back to the previous one"
                ),
            ));
        }
        Ok(bytes)
    };
    Ok(Checkpoint {
        steps_done: state.steps_done,
        model: read_checked("model.bpk", state.model_crc32)?,
        optimizer: read_checked("optimizer.bin", state.optimizer_crc32)?,
        combiner: read_checked("combiner.bin", state.combiner_crc32)?,
        rng_word_pos,
        order: state.stream.order,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(model: &[u8]) -> CheckpointFiles {
        CheckpointFiles {
            model: model.to_vec(),
            optimizer: b"optim".to_vec(),
            combiner: vec![7; 5],
        }
    }

    fn stream() -> StreamState {
        StreamState { rng_word_pos: "12345678901234567890".into(), order: vec![2, 0, 1] }
    }

    #[test]
    fn writes_atomically_prunes_and_reads_back() {
        let run = physskin_testkit::temp_dir("ckpt");
        let w = CheckpointWriter::new(&run).unwrap();
        let policy = CheckpointPolicy { every: 1, keep_last: 2 };
        for s in 1..=4 {
            w.write(s, &files(b"model"), &stream(), &policy).unwrap();
        }
        // A crash mid-write or mid-delete leaves only hidden directories, which are ignored.
        std::fs::create_dir_all(run.join("checkpoints/.step_00000005.tmp")).unwrap();
        std::fs::create_dir_all(run.join("checkpoints/.step_00000001.old")).unwrap();
        let (step, path) = latest_checkpoint(&run).unwrap();
        assert_eq!(step, 4);
        assert_eq!(list(&run.join("checkpoints")).unwrap().len(), 2);
        let c = read_checkpoint(&path).unwrap();
        let written = stream();
        assert_eq!(
            (c.steps_done, c.model.as_slice(), &c.order),
            (4, &b"model"[..], &written.order)
        );
        assert_eq!(c.rng_word_pos.to_string(), written.rng_word_pos);
        assert_eq!(c.combiner, vec![7; 5]);
        let best = BestRecord { metric: "omega_orth".into(), value: 0.5, steps_done: 4 };
        w.write_best(&path, &best).unwrap();
        let (b, dir) = best_checkpoint(&run).unwrap();
        assert_eq!(b, best);
        assert_eq!(read_checkpoint(&dir).unwrap().steps_done, 4);
        // Pruning never touches the best copy, and `list` does not count it.
        w.write(5, &files(b"model"), &stream(), &policy).unwrap();
        assert_eq!(list(&run.join("checkpoints")).unwrap().len(), 2);
        assert!(best_checkpoint(&run).is_some());
        assert!(latest_checkpoint(&run.join("nope")).is_err());
    }

    #[test]
    fn damaged_or_foreign_checkpoints_are_refused_by_name() {
        let run = physskin_testkit::temp_dir("ckpt-bad");
        let w = CheckpointWriter::new(&run).unwrap();
        let policy = CheckpointPolicy { every: 1, keep_last: 1 };
        let dir = w.write(3, &files(b"model-bytes"), &stream(), &policy).unwrap();
        let state = std::fs::read_to_string(dir.join("state.toml")).unwrap();
        let expect = |needles: &[&str]| {
            let e = read_checkpoint(&dir).err().expect("refused").to_string();
            for n in needles {
                assert!(e.contains(n), "missing {n:?} in: {e}");
            }
        };
        std::fs::write(dir.join("model.bpk"), b"model-by").unwrap();
        expect(&["model.bpk", "checksum mismatch", "truncated"]);
        std::fs::write(dir.join("model.bpk"), b"model-bytes").unwrap();
        std::fs::write(dir.join("state.toml"), state.replace("format = 3", "format = 1")).unwrap();
        expect(&["state.toml", "format version 1", "reads version 3"]);
        std::fs::write(dir.join("state.toml"), &state).unwrap();
        std::fs::write(dir.join("combiner.bin"), [7u8; 4]).unwrap();
        expect(&["combiner.bin", "checksum mismatch"]);
        std::fs::write(dir.join("combiner.bin"), [7u8; 5]).unwrap();
        std::fs::write(dir.join("state.toml"), state.replace("steps_done = 3", "steps_done = 9"))
            .unwrap();
        expect(&["steps_done = 9", "step 3"]);
        std::fs::write(dir.join("state.toml"), "garbage = [").unwrap();
        expect(&["state.toml", "not a checkpoint state file"]);
        std::fs::write(dir.join("state.toml"), state).unwrap();
        assert!(read_checkpoint(&dir).is_ok());
    }
}
