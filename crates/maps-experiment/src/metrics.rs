//! The run's record: `metrics.jsonl` (the source of truth), `episodes.csv`, TensorBoard events
//! (the scalars, and images such as the open-loop predictions) and `log.txt`, each appended to
//! as the run goes.
//!
//! A checkpoint stores how long each file was when it was written ([`FileOffsets`]); a resumed
//! run cuts the files back to those lengths, so nothing written after the checkpoint appears
//! twice.

use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{io_err, ExperimentError};
use crate::tensorboard::EventWriter;
use crate::time::{now_rfc3339, unix_seconds};

/// Header line of `episodes.csv`.
pub const EPISODES_HEADER: &str = "step,mode,return,length,task";

/// Lengths of the record files at a checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileOffsets {
    pub metrics: u64,
    pub episodes: u64,
    /// File name of the TensorBoard event file inside the run directory.
    pub events_file: String,
    pub events: u64,
}

/// A file that grows by whole lines.
#[derive(Debug)]
struct LineFile {
    path: PathBuf,
    file: File,
    len: u64,
}

impl LineFile {
    /// Opens (creating) `path`, cut back to `len` bytes when given, else kept whole.
    fn open(path: PathBuf, len: Option<u64>) -> Result<Self, ExperimentError> {
        let mut file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_err("cannot open", &path))?;
        let current = file.metadata().map_err(io_err("cannot read", &path))?.len();
        let len = match len {
            Some(len) if len > current => {
                return Err(ExperimentError::BadCheckpoint {
                    path: path.clone(),
                    reason: format!(
                        "the checkpoint expects {len} bytes but the file has {current}"
                    ),
                    hint: "the run directory was edited or damaged; start a new run directory"
                        .into(),
                })
            }
            Some(len) => {
                file.set_len(len)
                    .map_err(io_err("cannot truncate", &path))?;
                len
            }
            None => current,
        };
        file.seek(SeekFrom::Start(len))
            .map_err(io_err("cannot seek", &path))?;
        Ok(LineFile { path, file, len })
    }

    fn line(&mut self, text: &str) -> Result<(), ExperimentError> {
        let mut bytes = Vec::with_capacity(text.len() + 1);
        bytes.extend_from_slice(text.as_bytes());
        bytes.push(b'\n');
        self.file
            .write_all(&bytes)
            .map_err(io_err("cannot write", &self.path))?;
        self.len += bytes.len() as u64;
        Ok(())
    }

    fn sync(&mut self) -> Result<(), ExperimentError> {
        self.file
            .sync_data()
            .map_err(io_err("cannot sync", &self.path))
    }
}

/// Writes every record file of one run directory.
#[derive(Debug)]
pub struct Recorder {
    metrics: LineFile,
    episodes: LineFile,
    events: EventWriter,
    events_file: String,
    log: LineFile,
}

impl Recorder {
    /// Opens the record files of the run directory `dir`. With `offsets` (from a checkpoint)
    /// the files are cut back to those lengths; without, the files start empty.
    pub fn open(dir: &Path, offsets: Option<&FileOffsets>) -> Result<Self, ExperimentError> {
        let metrics = LineFile::open(
            dir.join("metrics.jsonl"),
            Some(offsets.map_or(0, |o| o.metrics)),
        )?;
        let mut episodes = LineFile::open(
            dir.join("episodes.csv"),
            Some(offsets.map_or(0, |o| o.episodes)),
        )?;
        if episodes.len == 0 {
            episodes.line(EPISODES_HEADER)?;
        }
        let (events, events_file) = match offsets {
            Some(o) if !o.events_file.is_empty() => {
                let path = dir.join(&o.events_file);
                let events =
                    EventWriter::reopen(&path, o.events).map_err(io_err("cannot reopen", &path))?;
                (events, o.events_file.clone())
            }
            _ => {
                // A fresh start: drop the event files of an attempt that never checkpointed.
                remove_event_files(dir)?;
                let name = format!("events.out.tfevents.{}.maps", unix_seconds() as u64);
                let path = dir.join(&name);
                (
                    EventWriter::create(&path, unix_seconds())
                        .map_err(io_err("cannot create", &path))?,
                    name,
                )
            }
        };
        let log = LineFile::open(dir.join("log.txt"), None)?;
        Ok(Recorder {
            metrics,
            episodes,
            events,
            events_file,
            log,
        })
    }

    /// Appends one line to `metrics.jsonl` and one event to the TensorBoard file.
    pub fn metrics(&mut self, step: u64, scalars: &[(String, f64)]) -> Result<(), ExperimentError> {
        let time = unix_seconds();
        let mut sorted: Vec<&(String, f64)> = scalars.iter().collect();
        sorted.sort_by(|a, b| a.0.cmp(&b.0));
        let mut line = format!("{{\"step\":{step},\"time\":{time:.3}");
        for (key, value) in sorted {
            let value =
                serde_json::Number::from_f64(*value).map_or("null".to_string(), |n| n.to_string());
            line.push_str(&format!(
                ",{}:{value}",
                serde_json::Value::String(key.clone())
            ));
        }
        line.push('}');
        self.metrics.line(&line)?;
        let path = self.events.path().to_path_buf();
        self.events
            .scalars(step, time, scalars)
            .map_err(io_err("cannot write", path))
    }

    /// Appends an image event to the TensorBoard file (images go there alone: metrics.jsonl
    /// holds numbers).
    pub fn image(
        &mut self,
        step: u64,
        tag: &str,
        picture: &maps_env::Observation,
    ) -> Result<(), ExperimentError> {
        let path = self.events.path().to_path_buf();
        self.events
            .image(step, unix_seconds(), tag, picture)
            .map_err(io_err("cannot write", path))
    }

    /// Appends one episode to `episodes.csv`.
    pub fn episode(
        &mut self,
        step: u64,
        mode: &str,
        ret: f64,
        length: u64,
        task: &str,
    ) -> Result<(), ExperimentError> {
        self.episodes
            .line(&format!("{step},{mode},{ret},{length},{}", csv_field(task)))
    }

    /// Appends a timestamped line to `log.txt` (and to the `tracing` log).
    pub fn log(&mut self, message: &str) -> Result<(), ExperimentError> {
        tracing::info!("{message}");
        self.log.line(&format!("{} {message}", now_rfc3339()))
    }

    /// Makes everything written so far durable and returns the files' lengths.
    pub fn sync(&mut self) -> Result<FileOffsets, ExperimentError> {
        self.metrics.sync()?;
        self.episodes.sync()?;
        self.log.sync()?;
        let path = self.events.path().to_path_buf();
        self.events
            .flush(true)
            .map_err(io_err("cannot sync", path))?;
        Ok(FileOffsets {
            metrics: self.metrics.len,
            episodes: self.episodes.len,
            events_file: self.events_file.clone(),
            events: self.events.len(),
        })
    }
}

fn remove_event_files(dir: &Path) -> Result<(), ExperimentError> {
    for entry in std::fs::read_dir(dir).map_err(io_err("cannot list", dir))? {
        let entry = entry.map_err(io_err("cannot list", dir))?;
        if entry
            .file_name()
            .to_string_lossy()
            .starts_with("events.out.tfevents.")
        {
            std::fs::remove_file(entry.path()).map_err(io_err("cannot remove", entry.path()))?;
        }
    }
    Ok(())
}

/// Quotes a CSV field when it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_cuts_back() {
        let dir = std::env::temp_dir().join(format!("maps-recorder-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut r = Recorder::open(&dir, None).unwrap();
        r.metrics(10, &[("b".into(), 2.0), ("a".into(), 0.5)])
            .unwrap();
        r.episode(10, "train", 0.25, 7, "microgrid").unwrap();
        let offsets = r.sync().unwrap();
        r.metrics(20, &[("a".into(), 1.0)]).unwrap();
        r.episode(20, "eval", 1.0, 3, "gym:a,b").unwrap();
        drop(r);

        let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        let first: serde_json::Value =
            serde_json::from_str(metrics.lines().next().unwrap()).unwrap();
        assert_eq!(first["step"], 10);
        assert_eq!(first["a"], 0.5);
        assert_eq!(first["b"], 2.0);
        let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
        assert_eq!(
            episodes,
            "step,mode,return,length,task\n10,train,0.25,7,microgrid\n20,eval,1,3,\"gym:a,b\"\n"
        );

        let mut r = Recorder::open(&dir, Some(&offsets)).unwrap();
        r.metrics(30, &[("a".into(), 3.0)]).unwrap();
        drop(r);
        let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        let steps: Vec<u64> = metrics
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(steps, vec![10, 30]);
        let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
        assert_eq!(episodes.lines().count(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
