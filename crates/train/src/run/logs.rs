//! What a run reports per step: `metrics.csv`, `validation.csv`, TensorBoard events,
//! `skipped_steps.log`, and the [`StepLog`] the caller's progress callback sees.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::run_dir::write_replacing;
use crate::error::io_err;
use crate::validation::Validation;
use crate::{ConflictReport, EventLog, LossTerm, TrainError};

/// One optimiser step, as reported to the caller's progress callback.
#[derive(Debug, Clone)]
pub struct StepLog {
    /// Steps done after this one.
    pub steps_done: usize,
    /// Planned steps.
    pub total_steps: usize,
    /// Shape trained on.
    pub shape: String,
    /// Learning rate used.
    pub lr: f64,
    /// LE → NH blend t.
    pub blend: f64,
    /// Elastic loss (NaN when not computed this step by M-ConFIG).
    pub elastic: f64,
    /// Orthogonality loss (NaN when off, or not computed this step by M-ConFIG).
    pub orthogonality: f64,
    /// Smoothness loss (NaN when off, or not computed this step by M-ConFIG).
    pub smoothness: f64,
    /// Modal loss (NaN when off, or not computed this step by M-ConFIG).
    pub modal: f64,
    /// Gradient norms and conflict.
    pub conflict: ConflictReport,
    /// Wall time of the step, ms.
    pub step_ms: f64,
    /// The validation pass after this step (at checkpoints and every `validate_every`).
    pub validation: Option<Validation>,
}

const METRICS_HEADER: &str = "step,shape,lr,blend,elastic,orthogonality,smoothness,grad_norm_elastic,grad_norm_orthogonality,grad_norm_smoothness,cos_elastic_orthogonality,cos_elastic_smoothness,cos_orthogonality_smoothness,update_norm,modal,grad_norm_modal,cos_elastic_modal,step_ms";
const VALIDATION_HEADER: &str =
    "steps_done,shape,points,omega,kappa_log,h_spec,validation_loss,modal_log";

/// The numeric columns of a `metrics.csv` row after `blend`, before `step_ms`.
pub(super) type MetricsRow = [f64; 13];

/// One trained step, as `metrics.csv` and TensorBoard record it.
pub(super) struct StepRecord<'a> {
    /// The step's index (steps done before it).
    pub step: usize,
    /// The shape trained on.
    pub shape: &'a str,
    /// Learning rate.
    pub lr: f64,
    /// LE → NH blend.
    pub blend: f64,
    /// Losses, gradient norms, cosines and the update norm ([`metrics_row`]).
    pub row: MetricsRow,
    /// Wall time, ms.
    pub step_ms: f64,
}

/// The per-step files of a run, opened for appending where a resume left them.
pub(super) struct RunLogs {
    metrics: File,
    metrics_path: PathBuf,
    validation: File,
    validation_path: PathBuf,
    skipped_path: PathBuf,
    events: Option<EventLog>,
}

impl RunLogs {
    /// Opens the logs of the run in `run_dir` at `steps_done` (rows of later steps, from
    /// before a crash, are dropped); TensorBoard events only with `tensorboard`.
    pub(super) fn open(
        run_dir: &Path,
        tensorboard: bool,
        steps_done: usize,
    ) -> Result<Self, TrainError> {
        let metrics_path = run_dir.join("metrics.csv");
        let metrics = open_csv(&metrics_path, METRICS_HEADER, |step| step < steps_done)?;
        let validation_path = run_dir.join("validation.csv");
        let validation = open_csv(&validation_path, VALIDATION_HEADER, |done| done <= steps_done)?;
        let events = if tensorboard {
            Some(EventLog::create(
                &run_dir.join("tensorboard"),
                (steps_done > 0).then_some(steps_done),
            )?)
        } else {
            None
        };
        Ok(RunLogs {
            metrics,
            metrics_path,
            validation,
            validation_path,
            skipped_path: run_dir.join("skipped_steps.log"),
            events,
        })
    }

    /// Appends a step's `metrics.csv` row and its TensorBoard scalars (at `step + 1`).
    pub(super) fn step(&mut self, r: &StepRecord) -> Result<(), TrainError> {
        let (step, lr, blend, step_ms) = (r.step, r.lr, r.blend, r.step_ms);
        writeln!(
            self.metrics,
            "{step},{},{lr:.6e},{blend:.4},{},{step_ms:.1}",
            r.shape,
            r.row.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",")
        )
        .map_err(io_err(&self.metrics_path))?;
        if let Some(ev) = self.events.as_mut() {
            let steps_done = step + 1;
            let names = METRICS_HEADER.split(',').skip(4);
            for (name, v) in names.zip(r.row) {
                if v.is_finite() {
                    ev.scalar(&tensorboard_tag(name), v, steps_done)?;
                }
            }
            ev.scalar("train/lr", lr, steps_done)?;
            ev.scalar("train/blend", blend, steps_done)?;
            ev.scalar("train/step_ms", step_ms, steps_done)?;
        }
        Ok(())
    }

    /// Appends a validation pass's `validation.csv` rows and its TensorBoard means.
    pub(super) fn validation(
        &mut self,
        steps_done: usize,
        v: &Validation,
    ) -> Result<(), TrainError> {
        for ((name, m, loss), modal) in v.per_shape.iter().zip(&v.modal_log) {
            writeln!(
                self.validation,
                "{steps_done},{name},{},{:.6},{:.6},{:.6},{loss:e},{modal:.6}",
                m.points, m.omega, m.kappa_log, m.h_spec
            )
            .map_err(io_err(&self.validation_path))?;
        }
        if let Some(ev) = self.events.as_mut() {
            for (tag, value) in [
                ("validation/loss", v.mean_loss),
                ("validation/omega_orth_e2", 100.0 * v.mean_omega),
                ("validation/kappa_log", v.mean_kappa_log),
                ("validation/h_spec", v.mean_h_spec),
                ("validation/modal_log", v.mean_modal_log),
            ] {
                if value.is_finite() {
                    ev.scalar(tag, value, steps_done)?;
                }
            }
        }
        Ok(())
    }

    /// Records a skipped step: on stderr and appended to `skipped_steps.log`.
    pub(super) fn skipped(&self, line: &str) -> Result<(), TrainError> {
        eprintln!("{line}");
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.skipped_path)
            .and_then(|mut f| writeln!(f, "{line}"))
            .map_err(io_err(&self.skipped_path))
    }

    /// Writes the buffered TensorBoard events to their file.
    pub(super) fn flush_events(&mut self) -> Result<(), TrainError> {
        match self.events.as_mut() {
            Some(ev) => ev.flush(),
            None => Ok(()),
        }
    }
}

/// The numeric `metrics.csv` columns of a step: its three loss `values` (NaN where not
/// computed), the gradient norm of each loss and the cosine of each pair from `conflict`
/// (NaN for a loss not in `terms`, the active losses in the combiner's order), and the
/// update norm.
pub(super) fn metrics_row(
    values: &[f64; LossTerm::COUNT],
    terms: &[LossTerm],
    conflict: &ConflictReport,
) -> MetricsRow {
    let index = |want: LossTerm| terms.iter().position(|&x| x == want);
    let norm = |want| index(want).and_then(|i| conflict.norms.get(i).copied()).unwrap_or(f64::NAN);
    let pair = |a, b| match (index(a), index(b)) {
        (Some(i), Some(j)) => conflict.cosine(i, j),
        _ => f64::NAN,
    };
    use LossTerm::{Elastic as E, Modal as L, Orthogonality as O, Smoothness as S};
    [
        values[0],
        values[1],
        values[2],
        norm(E),
        norm(O),
        norm(S),
        pair(E, O),
        pair(E, S),
        pair(O, S),
        conflict.update_norm,
        values[L as usize],
        norm(L),
        pair(E, L),
    ]
}

/// The TensorBoard tag of a metrics.csv column: `loss/…`, `grad_norm/…`, `conflict/…`.
fn tensorboard_tag(column: &str) -> String {
    if let Some(rest) = column.strip_prefix("grad_norm_") {
        format!("grad_norm/{rest}")
    } else if let Some(rest) = column.strip_prefix("cos_") {
        format!("conflict/cos_{rest}")
    } else if column == "update_norm" {
        "train/update_norm".into()
    } else {
        format!("loss/{column}")
    }
}

/// Opens a per-step CSV (`metrics.csv`, `validation.csv`) for appending after a resume:
/// rows whose first field fails `keep` (later steps, or a half-written last row from a
/// crash) are dropped, so the file matches the checkpoint. A file of an older schema, whose
/// columns the header all has (before the modal loss's columns, say), keeps its rows by
/// column name, with the new columns NaN; one with a column the header lacks is moved aside
/// to `<file>.old`, so a resume never loses a log.
fn open_csv(path: &Path, header: &str, keep: impl Fn(usize) -> bool) -> Result<File, TrainError> {
    let mut text = format!("{header}\n");
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let names: Vec<&str> = header.split(',').collect();
    if let Some(first) = old.lines().next() {
        let old_names: Vec<&str> = first.split(',').collect();
        let same_key = old_names.first() == names.first();
        let from: Option<Vec<Option<usize>>> = (same_key
            && old_names.iter().all(|n| names.contains(n)))
        .then(|| names.iter().map(|n| old_names.iter().position(|o| o == n)).collect());
        match from {
            Some(from) => {
                for line in old.lines().skip(1) {
                    let fields: Vec<&str> = line.split(',').collect();
                    let step = fields[0].parse::<usize>().ok();
                    if fields.len() == old_names.len() && step.is_some_and(&keep) {
                        let row: Vec<&str> =
                            from.iter().map(|i| i.map_or("NaN", |i| fields[i])).collect();
                        text.push_str(&row.join(","));
                        text.push('\n');
                    }
                }
            }
            None => {
                let aside = path.with_extension("csv.old");
                std::fs::rename(path, &aside).map_err(io_err(path))?;
                eprintln!(
                    "{} has columns this version does not write; kept as {}",
                    path.display(),
                    aside.display()
                );
            }
        }
    }
    write_replacing(path, text.as_bytes())?;
    std::fs::OpenOptions::new().append(true).open(path).map_err(io_err(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A log written before the modal columns existed keeps its rows on resume, by column
    /// name, with the new columns NaN; rows past the resume point are dropped; a log with a
    /// column this version lacks is moved aside, not overwritten.
    #[test]
    fn an_older_log_keeps_its_rows() {
        let dir = std::env::temp_dir().join(format!("physskin-open-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("validation.csv");
        std::fs::write(&path, "steps_done,shape,omega\n4,a,0.5\n8,a,0.25\n").unwrap();
        drop(open_csv(&path, "steps_done,shape,omega,modal_log", |s| s <= 4).unwrap());
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "steps_done,shape,omega,modal_log\n4,a,0.5,NaN\n");
        std::fs::write(&path, "steps_done,shape,gone\n4,a,1\n").unwrap();
        drop(open_csv(&path, "steps_done,shape,omega", |_| true).unwrap());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "steps_done,shape,omega\n");
        let aside = dir.join("validation.csv.old");
        assert_eq!(std::fs::read_to_string(aside).unwrap(), "steps_done,shape,gone\n4,a,1\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
