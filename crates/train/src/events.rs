//! TensorBoard event files for training runs. Records are written with tensorboard-rs's
//! `RecordWriter` (length, masked CRC-32C, payload) and its `scalar` summaries, but through a
//! file we open, write and flush ourselves: tensorboard-rs's own `SummaryWriter` writes on a
//! thread that panics on any I/O error and names files by the second, so two runs started in
//! one second by one process would overwrite each other. [`read_scalars`] reads the format
//! back (the tests use it; TensorBoard reads the same files).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use protobuf::Message;
use tensorboard_proto::event::{Event, SessionLog, SessionLog_SessionStatus};
use tensorboard_rs::masked_crc32c::masked_crc32c;
use tensorboard_rs::record_writer::RecordWriter;

use crate::TrainError;
use crate::error::io_err;

/// One event file in a log directory, open for appending scalars.
pub struct EventLog {
    path: PathBuf,
    writer: RecordWriter<BufWriter<File>>,
}

static FILE_COUNTER: AtomicU32 = AtomicU32::new(0);

fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

impl EventLog {
    /// Creates `dir` and a new `events.out.tfevents.*` file in it (TensorBoard shows every
    /// file of a directory as one run, so a resumed run continues the same curves). A run
    /// resumed after `resumed_at` steps writes a session START there, which makes
    /// TensorBoard drop the earlier files' events from that step on (the steps a crash
    /// lost and the resumed run repeats).
    pub fn create(dir: &Path, resumed_at: Option<usize>) -> Result<EventLog, TrainError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let n = FILE_COUNTER.fetch_add(1, Ordering::Relaxed);
        let name =
            format!("events.out.tfevents.{:010}.physskin.{}.{n}", now() as u64, std::process::id());
        let path = dir.join(name);
        let file = File::create(&path).map_err(io_err(&path))?;
        let mut log = EventLog { path, writer: RecordWriter::new(BufWriter::new(file)) };
        let mut first = Event::new();
        first.set_wall_time(now());
        first.set_file_version("brain.Event:2".into());
        log.write(&first)?;
        if let Some(step) = resumed_at {
            let mut start = Event::new();
            start.set_wall_time(now());
            start.set_step(step as i64 + 1);
            let mut session = SessionLog::new();
            session.set_status(SessionLog_SessionStatus::START);
            start.set_session_log(session);
            log.write(&start)?;
        }
        log.flush()?;
        Ok(log)
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds scalar `tag` = `value` at `step` (non-finite values are written as they are;
    /// TensorBoard shows them as gaps).
    pub fn scalar(&mut self, tag: &str, value: f64, step: usize) -> Result<(), TrainError> {
        let mut e = Event::new();
        e.set_wall_time(now());
        e.set_step(step as i64);
        e.set_summary(tensorboard_rs::summary::scalar(tag, value as f32));
        self.write(&e)
    }

    /// Pushes buffered records to the file.
    pub fn flush(&mut self) -> Result<(), TrainError> {
        self.writer.flush().map_err(io_err(&self.path))
    }

    fn write(&mut self, e: &Event) -> Result<(), TrainError> {
        let bytes = e.write_to_bytes().map_err(|err| TrainError::Io {
            path: self.path.clone(),
            error: std::io::Error::other(err.to_string()),
        })?;
        self.writer.write(&bytes).map_err(io_err(&self.path))
    }
}

/// Every scalar in the event files of `dir`, as tag → [(step, value)] in file and record
/// order, with TensorBoard's purge: a session START at step s drops the events read so
/// far at steps ≥ s. Checks both CRCs of every record; a torn last record (a crash
/// mid-write) ends that file's reading, as TensorBoard does.
pub fn read_scalars(dir: &Path) -> Result<BTreeMap<String, Vec<(i64, f32)>>, TrainError> {
    let bad = |path: &Path, message: String| TrainError::Data { path: path.into(), message };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().contains("tfevents")))
        .collect();
    files.sort();
    let mut out: BTreeMap<String, Vec<(i64, f32)>> = BTreeMap::new();
    for path in files {
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let mut at = 0;
        while at + 12 <= bytes.len() {
            let len_bytes = &bytes[at..at + 8];
            let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
            let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4 bytes"));
            if crc != masked_crc32c(len_bytes) {
                return Err(bad(&path, format!("bad length CRC at byte {at}")));
            }
            let Some(end) = (at + 12).checked_add(len).filter(|e| e + 4 <= bytes.len()) else {
                break;
            };
            let data = &bytes[at + 12..end];
            let crc = u32::from_le_bytes(bytes[end..end + 4].try_into().expect("4 bytes"));
            if crc != masked_crc32c(data) {
                return Err(bad(&path, format!("bad data CRC at byte {at}")));
            }
            let event = Event::parse_from_bytes(data)
                .map_err(|e| bad(&path, format!("record at byte {at} is not an Event: {e}")))?;
            if event.has_session_log()
                && event.get_session_log().get_status() == SessionLog_SessionStatus::START
            {
                let from = event.get_step();
                out.values_mut().for_each(|v| v.retain(|(s, _)| *s < from));
            }
            for v in event.get_summary().get_value() {
                out.entry(v.get_tag().to_string())
                    .or_default()
                    .push((event.get_step(), v.get_simple_value()));
            }
            at = end + 4;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalars_read_back_with_their_steps() {
        let dir = physskin_testkit::temp_dir("events");
        let mut a = EventLog::create(&dir, None).unwrap();
        let mut b = EventLog::create(&dir, None).unwrap(); // same second, same process: a new file
        assert_ne!(a.path(), b.path());
        for step in 0..5 {
            a.scalar("loss/elastic", step as f64 * 0.5, step).unwrap();
        }
        b.scalar("lr", 1e-4, 7).unwrap();
        a.flush().unwrap();
        b.flush().unwrap();
        let s = read_scalars(&dir).unwrap();
        assert_eq!(s["loss/elastic"], (0..5).map(|i| (i, i as f32 * 0.5)).collect::<Vec<_>>());
        assert_eq!(s["lr"], vec![(7, 1e-4)]);
        // A run resumed after 2 steps: steps 3.. of the first file are superseded.
        let mut c = EventLog::create(&dir, Some(2)).unwrap();
        c.scalar("loss/elastic", 9.0, 3).unwrap();
        c.flush().unwrap();
        let s = read_scalars(&dir).unwrap();
        assert_eq!(s["loss/elastic"], vec![(0, 0.0), (1, 0.5), (2, 1.0), (3, 9.0)]);
        std::fs::remove_file(c.path()).unwrap();
        // A flipped byte is caught by the CRC.
        let path = a.path().to_path_buf();
        drop(a);
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 6;
        bytes[last] ^= 0x40;
        std::fs::write(&path, bytes).unwrap();
        assert!(read_scalars(&dir).unwrap_err().to_string().contains("CRC"));
    }
}
