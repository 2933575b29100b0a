//! The replay's contents on disk, so that a resumed run has the same replay as an
//! uninterrupted one.
//!
//! Every step added to the replay is also appended to an open chunk file (`replay/open.tmp`);
//! a checkpoint closes the chunk (fsync, rename to `chunk-FIRST-END.bin`, where FIRST and END
//! are the replay's add counts before and after it) and records the add count. Resuming
//! replays the chunks that still hold live steps into a fresh replay, in the original order.
//! Chunks whose steps the replay has evicted are deleted at each checkpoint, so the directory
//! holds about `replay_size` steps plus one checkpoint interval.
//!
//! # Chunk format (little endian)
//! header: `b"MAPSRPL1"`, obs kind (u8: 0 symbolic, 1 rgb, 2 gray), 3 zero bytes, shape
//! (3 × u32), aux_len (u32), first add index (u64); records: task (u16), worker (u32), action
//! (u32), reward (f32), flags (u8: 1 first, 2 last, 4 terminal), observation bytes, aux bytes;
//! trailer: record count (u64), CRC-32C of everything before the trailer (u32), `b"END1"`.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use maps_env::{ObsKind, ObservationSpace};
use maps_replay::{Replay, StepRecord, StreamKey};

use crate::crc32c::Crc32c;
use crate::error::{io_err, ExperimentError};

const MAGIC: &[u8; 8] = b"MAPSRPL1";
const END: &[u8; 4] = b"END1";
const HEADER_LEN: usize = 8 + 4 + 12 + 4 + 8;
const TRAILER_LEN: usize = 8 + 4 + 4;
const OPEN_NAME: &str = "open.tmp";

#[derive(Debug)]
struct OpenChunk {
    first: u64,
    count: u64,
    writer: BufWriter<File>,
    crc: Crc32c,
}

/// Appends replay steps to chunk files and reads them back.
#[derive(Debug)]
pub struct ReplayLog {
    dir: PathBuf,
    space: ObservationSpace,
    aux_len: usize,
    /// Add index of the next step (the replay's `added()`).
    next: u64,
    open: Option<OpenChunk>,
}

fn kind_code(kind: ObsKind) -> u8 {
    match kind {
        ObsKind::Symbolic => 0,
        ObsKind::Rgb => 1,
        ObsKind::Gray => 2,
    }
}

impl ReplayLog {
    /// The log in `dir` (created if missing) for steps of `space` with `aux_len` aux bytes.
    pub fn new(
        dir: &Path,
        space: ObservationSpace,
        aux_len: usize,
    ) -> Result<Self, ExperimentError> {
        fs::create_dir_all(dir).map_err(io_err("cannot create", dir))?;
        Ok(ReplayLog {
            dir: dir.to_path_buf(),
            space,
            aux_len,
            next: 0,
            open: None,
        })
    }

    /// Appends one step (the same one just added to the replay).
    pub fn append(&mut self, key: StreamKey, step: &StepRecord<'_>) -> Result<(), ExperimentError> {
        if self.open.is_none() {
            self.open = Some(self.start_chunk()?);
        }
        let open = self.open.as_mut().expect("opened above");
        let mut head = [0u8; 15];
        head[0..2].copy_from_slice(&key.task.to_le_bytes());
        head[2..6].copy_from_slice(&key.worker.to_le_bytes());
        head[6..10].copy_from_slice(&step.action.to_le_bytes());
        head[10..14].copy_from_slice(&step.reward.to_le_bytes());
        head[14] =
            u8::from(step.is_first) | u8::from(step.is_last) << 1 | u8::from(step.is_terminal) << 2;
        let aux = step.aux.unwrap_or(&[]);
        let path = self.dir.join(OPEN_NAME);
        for part in [&head[..], step.obs, aux] {
            open.writer
                .write_all(part)
                .map_err(io_err("cannot write", &path))?;
            open.crc.update(part);
        }
        open.count += 1;
        self.next += 1;
        Ok(())
    }

    fn start_chunk(&self) -> Result<OpenChunk, ExperimentError> {
        let path = self.dir.join(OPEN_NAME);
        let file = File::create(&path).map_err(io_err("cannot create", &path))?;
        let mut header = Vec::with_capacity(HEADER_LEN);
        header.extend_from_slice(MAGIC);
        header.extend_from_slice(&[kind_code(self.space.kind), 0, 0, 0]);
        for d in self.space.shape {
            header.extend_from_slice(&(d as u32).to_le_bytes());
        }
        header.extend_from_slice(&(self.aux_len as u32).to_le_bytes());
        header.extend_from_slice(&self.next.to_le_bytes());
        let mut writer = BufWriter::with_capacity(1 << 20, file);
        writer
            .write_all(&header)
            .map_err(io_err("cannot write", &path))?;
        let mut crc = Crc32c::new();
        crc.update(&header);
        Ok(OpenChunk {
            first: self.next,
            count: 0,
            writer,
            crc,
        })
    }

    /// Closes the open chunk durably under its final name. Returns the add count it ends at.
    pub fn commit(&mut self) -> Result<u64, ExperimentError> {
        let Some(mut open) = self.open.take() else {
            return Ok(self.next);
        };
        let tmp = self.dir.join(OPEN_NAME);
        let crc = open.crc.finish();
        let mut trailer = Vec::with_capacity(TRAILER_LEN);
        trailer.extend_from_slice(&open.count.to_le_bytes());
        trailer.extend_from_slice(&crc.to_le_bytes());
        trailer.extend_from_slice(END);
        open.writer
            .write_all(&trailer)
            .map_err(io_err("cannot write", &tmp))?;
        let file = open
            .writer
            .into_inner()
            .map_err(|e| io_err("cannot write", &tmp)(e.into_error()))?;
        file.sync_all().map_err(io_err("cannot sync", &tmp))?;
        let name = chunk_name(open.first, open.first + open.count);
        fs::rename(&tmp, self.dir.join(&name)).map_err(io_err("cannot rename", &tmp))?;
        sync_dir(&self.dir)?;
        Ok(self.next)
    }

    /// The chunk files that hold the live steps of a replay that has seen `added` steps and
    /// keeps `capacity` (what a checkpoint at `added` is rebuilt from).
    pub fn live(&self, added: u64, capacity: usize) -> Result<Vec<String>, ExperimentError> {
        let horizon = added.saturating_sub(capacity as u64);
        Ok(self
            .chunks()?
            .into_iter()
            .filter(|&(first, end, _)| end > horizon && first < added)
            .map(|(first, end, _)| chunk_name(first, end))
            .collect())
    }

    /// Deletes chunks whose every step the replay has evicted (`added` steps added, the
    /// replay keeping `capacity`).
    pub fn prune(&self, added: u64, capacity: usize) -> Result<(), ExperimentError> {
        let horizon = added.saturating_sub(capacity as u64);
        for (_, end, path) in self.chunks()? {
            if end <= horizon {
                fs::remove_file(&path).map_err(io_err("cannot remove", &path))?;
            }
        }
        Ok(())
    }

    /// Removes every chunk (a run starting from scratch).
    pub fn clear(&mut self) -> Result<(), ExperimentError> {
        self.open = None;
        self.next = 0;
        for (_, _, path) in self.chunks()? {
            fs::remove_file(&path).map_err(io_err("cannot remove", &path))?;
        }
        let tmp = self.dir.join(OPEN_NAME);
        if tmp.exists() {
            fs::remove_file(&tmp).map_err(io_err("cannot remove", &tmp))?;
        }
        Ok(())
    }

    /// Refills `replay` (empty) with the steps a checkpoint saw: `added` steps in all, of which
    /// the chunks hold at least the last `replay.config().capacity`. Chunks written after the
    /// checkpoint (a run killed between closing a chunk and writing its checkpoint) and a
    /// leftover open chunk are deleted.
    pub fn restore(&mut self, added: u64, replay: &mut Replay) -> Result<(), ExperimentError> {
        let tmp = self.dir.join(OPEN_NAME);
        if tmp.exists() {
            fs::remove_file(&tmp).map_err(io_err("cannot remove", &tmp))?;
        }
        let mut keep = Vec::new();
        for (first, end, path) in self.chunks()? {
            if first >= added {
                fs::remove_file(&path).map_err(io_err("cannot remove", &path))?;
            } else {
                keep.push((first, end, path));
            }
        }
        let horizon = added.saturating_sub(replay.config().capacity as u64);
        let needed: Vec<_> = keep
            .into_iter()
            .filter(|&(_, end, _)| end > horizon)
            .collect();
        let bad = |path: &Path, reason: String| {
            ExperimentError::BadCheckpoint {
            path: path.to_path_buf(),
            reason,
            hint: "the replay files do not match the checkpoint; delete the run directory to start over".into(),
        }
        };
        // The chunks must cover the live steps without gaps and end where the checkpoint did.
        let mut expect = needed.first().map_or(added, |c| c.0);
        if expect > horizon {
            return Err(bad(
                &self.dir,
                format!("steps {horizon}..{expect} of the replay are missing"),
            ));
        }
        for (first, end, path) in &needed {
            if *first != expect {
                return Err(bad(
                    path,
                    format!("expected a chunk starting at step {expect}"),
                ));
            }
            self.load_chunk(path, *first, *end, replay)?;
            expect = *end;
        }
        if expect != added {
            return Err(bad(
                &self.dir,
                format!("the replay files end at step {expect}, the checkpoint at {added}"),
            ));
        }
        self.next = added;
        Ok(())
    }

    fn load_chunk(
        &self,
        path: &Path,
        first: u64,
        end: u64,
        replay: &mut Replay,
    ) -> Result<(), ExperimentError> {
        let bytes = fs::read(path).map_err(io_err("cannot read", path))?;
        let bad = |reason: &str| ExperimentError::BadCheckpoint {
            path: path.to_path_buf(),
            reason: reason.to_string(),
            hint: "the replay file is damaged; delete the run directory to start over".into(),
        };
        if bytes.len() < HEADER_LEN + TRAILER_LEN || &bytes[..8] != MAGIC {
            return Err(bad("not a maps replay chunk"));
        }
        let body_end = bytes.len() - TRAILER_LEN;
        let trailer = &bytes[body_end..];
        if &trailer[12..16] != END {
            return Err(bad("the chunk is truncated"));
        }
        let count = u64::from_le_bytes(trailer[0..8].try_into().expect("8 bytes"));
        let crc = u32::from_le_bytes(trailer[8..12].try_into().expect("4 bytes"));
        let mut c = Crc32c::new();
        c.update(&bytes[..body_end]);
        if c.finish() != crc {
            return Err(bad("checksum mismatch"));
        }
        let u32_at =
            |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
        let shape = [u32_at(12), u32_at(16), u32_at(20)];
        let aux_len = u32_at(24);
        let stored_first = u64::from_le_bytes(bytes[28..36].try_into().expect("8 bytes"));
        if bytes[8] != kind_code(self.space.kind)
            || shape != self.space.shape
            || aux_len != self.aux_len
        {
            return Err(bad(&format!(
                "it holds observations of shape {shape:?} (kind code {}), this run's environment gives {:?} {:?}",
                bytes[8], self.space.kind, self.space.shape
            )));
        }
        if stored_first != first || first + count != end {
            return Err(bad("its name does not match its contents"));
        }
        let obs_len = self.space.len();
        let record = 15 + obs_len + aux_len;
        if (body_end - HEADER_LEN) as u64 != count * record as u64 {
            return Err(bad("its size does not match its record count"));
        }
        for r in bytes[HEADER_LEN..body_end].chunks_exact(record) {
            let key = StreamKey {
                task: u16::from_le_bytes([r[0], r[1]]),
                worker: u32::from_le_bytes(r[2..6].try_into().expect("4 bytes")),
            };
            let flags = r[14];
            let step = StepRecord {
                obs: &r[15..15 + obs_len],
                action: u32::from_le_bytes(r[6..10].try_into().expect("4 bytes")),
                reward: f32::from_le_bytes(r[10..14].try_into().expect("4 bytes")),
                is_first: flags & 1 != 0,
                is_last: flags & 2 != 0,
                is_terminal: flags & 4 != 0,
                aux: (aux_len > 0).then(|| &r[15 + obs_len..]),
            };
            replay.add(key, &step)?;
        }
        Ok(())
    }

    /// `(first, end, path)` of every closed chunk, in order.
    fn chunks(&self) -> Result<Vec<(u64, u64, PathBuf)>, ExperimentError> {
        let mut out = Vec::new();
        for entry in fs::read_dir(&self.dir).map_err(io_err("cannot list", &self.dir))? {
            let entry = entry.map_err(io_err("cannot list", &self.dir))?;
            let name = entry.file_name().to_string_lossy().to_string();
            if let Some((first, end)) = parse_chunk_name(&name) {
                out.push((first, end, entry.path()));
            }
        }
        out.sort();
        Ok(out)
    }
}

fn chunk_name(first: u64, end: u64) -> String {
    format!("chunk-{first:012}-{end:012}.bin")
}

fn parse_chunk_name(name: &str) -> Option<(u64, u64)> {
    let rest = name.strip_prefix("chunk-")?.strip_suffix(".bin")?;
    let (a, b) = rest.split_once('-')?;
    Some((a.parse().ok()?, b.parse().ok()?))
}

/// Makes a directory's entries (renames, new files) durable.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), ExperimentError> {
    // Directories cannot be opened for syncing on every platform; where they can, do it.
    if let Ok(d) = OpenOptions::new().read(true).open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_replay::{ReplayConfig, TaskSampling};

    fn replay(capacity: usize) -> Replay {
        let space = ObservationSpace {
            kind: ObsKind::Symbolic,
            shape: [1, 2, 1],
            high: 255,
        };
        Replay::new(
            ReplayConfig {
                capacity,
                ends_offset: 0,
                task_sampling: TaskSampling::Uniform,
            },
            space,
            0,
            vec!["t".into()],
        )
        .unwrap()
    }

    fn add(r: &mut Replay, log: &mut ReplayLog, worker: u32, i: u8) {
        let obs = [i, i.wrapping_mul(3)];
        let step = StepRecord {
            obs: &obs,
            action: u32::from(i % 7),
            reward: f32::from(i) * 0.5,
            is_first: i.is_multiple_of(5),
            is_last: i % 5 == 4,
            is_terminal: i % 10 == 4,
            aux: None,
        };
        r.add(StreamKey { task: 0, worker }, &step).unwrap();
        log.append(StreamKey { task: 0, worker }, &step).unwrap();
    }

    #[test]
    fn restores_the_same_replay_and_prunes_evicted_chunks() {
        let dir = std::env::temp_dir().join(format!("maps-replay-log-test-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let space = ObservationSpace {
            kind: ObsKind::Symbolic,
            shape: [1, 2, 1],
            high: 255,
        };
        let mut log = ReplayLog::new(&dir, space, 0).unwrap();
        let mut original = replay(8);
        for round in 0..4u8 {
            for i in 0..3u8 {
                add(&mut original, &mut log, u32::from(i % 2), round * 3 + i);
            }
            log.commit().unwrap();
            log.prune(original.added(), 8).unwrap();
        }
        // Steps after the last checkpoint are dropped on restore.
        add(&mut original.clone(), &mut log, 0, 99);
        let mut restored = replay(8);
        let mut log2 = ReplayLog::new(&dir, space, 0).unwrap();
        log2.restore(12, &mut restored).unwrap();
        assert_eq!(restored.len(), original.len());
        for seed in 0..5 {
            let mut a = maps_replay::Rng::new(seed);
            let mut b = maps_replay::Rng::new(seed);
            assert_eq!(
                original.sample_batch(3, 2, &mut a).unwrap(),
                restored.sample_batch(3, 2, &mut b).unwrap()
            );
        }
        // Only chunks with live steps remain: 12 added, 8 kept → chunks ending after 4.
        assert_eq!(log2.chunks().unwrap().len(), 3);
        // A damaged chunk is a clear error.
        let (_, _, path) = log2.chunks().unwrap().pop().unwrap();
        let mut bytes = fs::read(&path).unwrap();
        bytes[HEADER_LEN + 3] ^= 1;
        fs::write(&path, bytes).unwrap();
        let e = ReplayLog::new(&dir, space, 0)
            .unwrap()
            .restore(12, &mut replay(8))
            .unwrap_err();
        assert!(e.to_string().contains("checksum"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
