//! The sequence replay: a FIFO store of steps from one or more tasks, sampled as fixed-length
//! sequences.
//!
//! # Layout
//! Steps live in `capacity` slots, written in insertion order and overwritten oldest first, so
//! eviction is FIFO over everything stored. Observations (and auxiliary records) are kept as
//! raw u8 in blocks of [`BLOCK_STEPS`] slots that are allocated on first use, so a replay that
//! is not yet full costs only what it holds, and a full one costs its observations' bytes plus
//! about 15 bytes of bookkeeping per step.
//!
//! Each `(task, worker)` pair is a *stream*: the steps one environment instance produced, in
//! order. A sequence is `length` consecutive steps of one stream; it may run across episode
//! boundaries, which `is_first` marks. Keeping streams apart lets several environments of one
//! task add steps interleaved without their steps mixing inside a sequence.

use std::collections::VecDeque;

use maps_env::{ObsKind, ObservationSpace};
use maps_error::{Diagnostic, ExitClass};

use crate::batch::SequenceBatch;
use crate::rng::Rng;
use crate::sequence::Sequence;
use crate::step::StepRecord;

/// Slots per storage block. Large enough that per-block overhead is nil, small enough that a
/// partly filled replay wastes at most one block (12.6 MB for 64×64×3 frames).
pub const BLOCK_STEPS: usize = 1024;

const FIRST: u8 = 1;
const LAST: u8 = 2;
const TERMINAL: u8 = 4;

/// How [`Replay::sample_batch`] picks the task of each sequence.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TaskSampling {
    /// Every task that holds a full sequence is equally likely (MAPS multi-task pre-training:
    /// each task is seen equally often whatever its share of the buffer).
    #[default]
    Uniform,
    /// Every stored sequence start is equally likely, whichever task it belongs to.
    Proportional,
}

/// Replay settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReplayConfig {
    /// Steps kept, over all tasks and workers together; the oldest step is evicted first.
    pub capacity: usize,
    /// DreamerV2's "prioritise ends" offset, 0 for off. A sampled window that would run past
    /// the end of its episode by at most this many steps is moved back so that it ends on
    /// that episode's last step; the end of every episode is then drawn `ends_offset + 1`
    /// times as often, as DreamerV2's `upper += minlen` does (`ends_offset = length - 1`
    /// moves every crossing window back, which is DreamerV2 with `minlen = length`).
    pub ends_offset: usize,
    /// How batches choose tasks.
    pub task_sampling: TaskSampling,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        // DreamerV2's capacity; the thesis used 2e5 on Atari.
        ReplayConfig {
            capacity: 2_000_000,
            ends_offset: 0,
            task_sampling: TaskSampling::Uniform,
        }
    }
}

/// Which stream a step belongs to: the task and the environment instance that produced it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StreamKey {
    /// Index into the replay's task list.
    pub task: u16,
    /// Which environment instance of that task (0 when there is one).
    pub worker: u32,
}

impl StreamKey {
    /// The only stream of `task` when one environment collects it.
    pub fn task(task: u16) -> Self {
        StreamKey { task, worker: 0 }
    }
}

/// Errors the replay reports.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReplayError {
    #[error("replay capacity must be between 1 and {max} steps, got {capacity}", max = u32::MAX)]
    BadCapacity { capacity: usize },
    #[error("a replay needs at least one task")]
    NoTasks,
    #[error("observation has {got} bytes but this replay stores {expected}-byte observations of shape {shape:?}")]
    ObsLen {
        got: usize,
        expected: usize,
        shape: [usize; 3],
    },
    #[error("step carries {got} auxiliary bytes but this replay stores {expected} per step")]
    AuxLen { got: usize, expected: usize },
    #[error("task index {task} is out of range for this replay's {n} tasks")]
    UnknownTask { task: u16, n: usize },
    #[error("no stream of {task} holds {length} consecutive steps yet (longest: {longest})")]
    NotEnoughData {
        task: String,
        length: usize,
        longest: usize,
    },
    #[error("sequence length must be at least 1")]
    ZeroLength,
}

/// A replay error is a failure of the run that built or fed the replay (exit code 1).
impl Diagnostic for ReplayError {
    fn hint(&self) -> Option<String> {
        match self {
            ReplayError::BadCapacity { .. } => {
                Some("set train.replay_size to a positive number of steps".into())
            }
            ReplayError::NoTasks => Some("pass the task ids the replay will hold".into()),
            ReplayError::ObsLen { .. } => {
                Some("one replay holds one observation space; use one replay per space".into())
            }
            ReplayError::AuxLen { .. } => Some(
                "build the replay with aux_len = the length of env.aux() (0 for environments \
                 without one)"
                    .into(),
            ),
            ReplayError::NotEnoughData { length, .. } => Some(format!(
                "prefill the replay with at least {length} steps per task, or sample shorter \
                 sequences"
            )),
            ReplayError::UnknownTask { .. } | ReplayError::ZeroLength => None,
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
    }
}

/// One stream's slots, oldest first.
#[derive(Clone, Debug)]
struct Stream {
    key: StreamKey,
    slots: VecDeque<u32>,
}

/// A FIFO replay of u8 steps for one observation space, sampled as fixed-length sequences.
#[derive(Clone, Debug)]
pub struct Replay {
    config: ReplayConfig,
    space: ObservationSpace,
    obs_len: usize,
    aux_len: usize,
    tasks: Vec<String>,
    obs_blocks: Vec<Box<[u8]>>,
    aux_blocks: Vec<Box<[u8]>>,
    // Per-slot bookkeeping, grown block by block.
    action: Vec<u16>,
    reward: Vec<f32>,
    flags: Vec<u8>,
    stream_of: Vec<u16>,
    /// Slots in use.
    len: usize,
    /// The slot the next step overwrites once the replay is full (the oldest).
    next: usize,
    streams: Vec<Stream>,
    added: u64,
}

impl Replay {
    /// An empty replay for observations of `space` from the given tasks, storing `aux_len`
    /// bytes of auxiliary data per step (0 for none).
    pub fn new(
        config: ReplayConfig,
        space: ObservationSpace,
        aux_len: usize,
        tasks: Vec<String>,
    ) -> Result<Self, ReplayError> {
        if config.capacity == 0 || config.capacity > u32::MAX as usize {
            return Err(ReplayError::BadCapacity {
                capacity: config.capacity,
            });
        }
        if tasks.is_empty() {
            return Err(ReplayError::NoTasks);
        }
        Ok(Replay {
            config,
            space,
            obs_len: space.len(),
            aux_len,
            tasks,
            obs_blocks: Vec::new(),
            aux_blocks: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            flags: Vec::new(),
            stream_of: Vec::new(),
            len: 0,
            next: 0,
            streams: Vec::new(),
            added: 0,
        })
    }

    pub fn config(&self) -> &ReplayConfig {
        &self.config
    }

    /// The observation space every stored step has.
    pub fn observation_space(&self) -> ObservationSpace {
        self.space
    }

    /// Auxiliary bytes stored per step (0 for none).
    pub fn aux_len(&self) -> usize {
        self.aux_len
    }

    /// The task ids, in index order.
    pub fn tasks(&self) -> &[String] {
        &self.tasks
    }

    /// Steps stored now.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Steps ever added (stored or since evicted).
    pub fn added(&self) -> u64 {
        self.added
    }

    /// Steps of `task` stored now.
    pub fn task_len(&self, task: u16) -> usize {
        self.streams
            .iter()
            .filter(|s| s.key.task == task)
            .map(|s| s.slots.len())
            .sum()
    }

    /// Bytes this replay has allocated: observation and aux blocks plus bookkeeping.
    pub fn memory_bytes(&self) -> usize {
        let blocks: usize = self
            .obs_blocks
            .iter()
            .chain(&self.aux_blocks)
            .map(|b| b.len())
            .sum();
        let meta = self.action.capacity() * 2
            + self.reward.capacity() * 4
            + self.flags.capacity()
            + self.stream_of.capacity() * 2;
        let streams: usize = self.streams.iter().map(|s| s.slots.capacity() * 4).sum();
        blocks + meta + streams + std::mem::size_of::<Self>()
    }

    /// Stores one step at the end of its stream, evicting the oldest step when full.
    pub fn add(&mut self, key: StreamKey, step: &StepRecord<'_>) -> Result<(), ReplayError> {
        if step.obs.len() != self.obs_len {
            return Err(ReplayError::ObsLen {
                got: step.obs.len(),
                expected: self.obs_len,
                shape: self.space.shape,
            });
        }
        let aux_got = step.aux.map_or(0, <[u8]>::len);
        if aux_got != self.aux_len {
            return Err(ReplayError::AuxLen {
                got: aux_got,
                expected: self.aux_len,
            });
        }
        if key.task as usize >= self.tasks.len() {
            return Err(ReplayError::UnknownTask {
                task: key.task,
                n: self.tasks.len(),
            });
        }
        let stream = match self.streams.iter().position(|s| s.key == key) {
            Some(i) => i,
            None => {
                self.streams.push(Stream {
                    key,
                    slots: VecDeque::new(),
                });
                self.streams.len() - 1
            }
        };

        let slot = if self.len < self.config.capacity {
            self.grow_to(self.len + 1);
            self.len += 1;
            self.len - 1
        } else {
            let slot = self.next;
            let owner = self.stream_of[slot] as usize;
            let evicted = self.streams[owner].slots.pop_front();
            debug_assert_eq!(evicted, Some(slot as u32), "FIFO order broken");
            self.next = (slot + 1) % self.config.capacity;
            slot
        };

        let (b, o) = (slot / BLOCK_STEPS, slot % BLOCK_STEPS);
        self.obs_blocks[b][o * self.obs_len..(o + 1) * self.obs_len].copy_from_slice(step.obs);
        if let Some(aux) = step.aux.filter(|a| !a.is_empty()) {
            self.aux_blocks[b][o * self.aux_len..(o + 1) * self.aux_len].copy_from_slice(aux);
        }
        // Discrete action sets are small (MiniGrid 7, ALE 18); u16 halves the bookkeeping.
        debug_assert!(
            step.action <= u32::from(u16::MAX),
            "action {} does not fit u16",
            step.action
        );
        self.action[slot] = step.action as u16;
        self.reward[slot] = step.reward;
        self.flags[slot] = (u8::from(step.is_first) * FIRST)
            | (u8::from(step.is_last) * LAST)
            | (u8::from(step.is_terminal) * TERMINAL);
        self.stream_of[slot] = stream as u16;
        self.streams[stream].slots.push_back(slot as u32);
        self.added += 1;
        Ok(())
    }

    /// Makes room for `slots` slots, a block at a time.
    fn grow_to(&mut self, slots: usize) {
        while self.obs_blocks.len() * BLOCK_STEPS < slots {
            let start = self.obs_blocks.len() * BLOCK_STEPS;
            let n = BLOCK_STEPS.min(self.config.capacity - start);
            self.obs_blocks
                .push(vec![0u8; n * self.obs_len].into_boxed_slice());
            if self.aux_len > 0 {
                self.aux_blocks
                    .push(vec![0u8; n * self.aux_len].into_boxed_slice());
            }
            let total = start + n;
            self.flags.reserve_exact(total - self.flags.len());
            self.flags.resize(total, 0);
            self.action.reserve_exact(total - self.action.len());
            self.action.resize(total, 0);
            self.reward.reserve_exact(total - self.reward.len());
            self.reward.resize(total, 0.0);
            self.stream_of.reserve_exact(total - self.stream_of.len());
            self.stream_of.resize(total, 0);
        }
    }

    /// Sequence starts available in `stream` for `length`-step sequences.
    fn starts(&self, stream: &Stream, length: usize) -> u64 {
        (stream.slots.len() + 1).saturating_sub(length) as u64
    }

    /// Picks a task for one sequence of `length` steps, as [`ReplayConfig::task_sampling`] says.
    pub fn sample_task(&self, length: usize, rng: &mut Rng) -> Result<u16, ReplayError> {
        let mut per_task = vec![0u64; self.tasks.len()];
        for s in &self.streams {
            per_task[s.key.task as usize] += self.starts(s, length);
        }
        let weights: Vec<f64> = match self.config.task_sampling {
            TaskSampling::Uniform => per_task
                .iter()
                .map(|&n| f64::from(u8::from(n > 0)))
                .collect(),
            TaskSampling::Proportional => per_task.iter().map(|&n| n as f64).collect(),
        };
        if weights.iter().all(|&w| w == 0.0) {
            return Err(self.not_enough(None, length));
        }
        Ok(rng.weighted(&weights) as u16)
    }

    fn not_enough(&self, task: Option<u16>, length: usize) -> ReplayError {
        let longest = self
            .streams
            .iter()
            .filter(|s| task.is_none_or(|t| s.key.task == t))
            .map(|s| s.slots.len())
            .max()
            .unwrap_or(0);
        let task = match task {
            Some(t) => format!("task {t} ({})", self.tasks[t as usize]),
            None => "any task".to_string(),
        };
        ReplayError::NotEnoughData {
            task,
            length,
            longest,
        }
    }

    /// Draws one `length`-step sequence of `task`, uniformly over its stored sequence starts
    /// (then moved to an episode end as [`ReplayConfig::ends_offset`] says), into `out`.
    ///
    /// # Shapes
    /// `out` is resized to `length` steps of this replay's observation and aux shapes.
    pub fn sample_sequence(
        &self,
        task: u16,
        length: usize,
        rng: &mut Rng,
        out: &mut Sequence,
    ) -> Result<(), ReplayError> {
        let (stream, start) = self.draw_window(task, length, rng)?;
        out.resize(length, self.space.kind, self.space.shape, self.aux_len);
        out.task = task;
        self.gather(
            stream,
            start,
            Gather {
                obs: &mut out.obs,
                aux: &mut out.aux,
                action: &mut out.action,
                reward: &mut out.reward,
                is_first: &mut out.is_first,
                is_last: &mut out.is_last,
                is_terminal: &mut out.is_terminal,
            },
        );
        Ok(())
    }

    /// Draws `batch` sequences of `length` steps, each from a task chosen by
    /// [`ReplayConfig::task_sampling`]: plain DreamerV2 training data.
    ///
    /// # Shapes
    /// Returns `[batch, length, …]` arrays (see [`SequenceBatch`]).
    pub fn sample_batch(
        &self,
        batch: usize,
        length: usize,
        rng: &mut Rng,
    ) -> Result<SequenceBatch, ReplayError> {
        let mut out = SequenceBatch::empty(self.space.kind, self.space.shape, length);
        out.reserve(batch);
        let n = self.obs_len;
        for _ in 0..batch {
            let task = self.sample_task(length, rng)?;
            let (stream, start) = self.draw_window(task, length, rng)?;
            let b = out.batch;
            out.grow(1);
            out.task[b] = task;
            let r = b * length..(b + 1) * length;
            let mut no_aux = Vec::new();
            self.gather(
                stream,
                start,
                Gather {
                    obs: &mut out.obs[b * length * n..(b + 1) * length * n],
                    aux: &mut no_aux,
                    action: &mut out.action[r.clone()],
                    reward: &mut out.reward[r.clone()],
                    is_first: &mut out.is_first[r.clone()],
                    is_last: &mut out.is_last[r.clone()],
                    is_terminal: &mut out.is_terminal[r],
                },
            );
        }
        Ok(out)
    }

    /// Chooses the stream and start position of one window.
    fn draw_window(
        &self,
        task: u16,
        length: usize,
        rng: &mut Rng,
    ) -> Result<(usize, usize), ReplayError> {
        if length == 0 {
            return Err(ReplayError::ZeroLength);
        }
        if task as usize >= self.tasks.len() {
            return Err(ReplayError::UnknownTask {
                task,
                n: self.tasks.len(),
            });
        }
        let total: u64 = self
            .streams
            .iter()
            .filter(|s| s.key.task == task)
            .map(|s| self.starts(s, length))
            .sum();
        if total == 0 {
            return Err(self.not_enough(Some(task), length));
        }
        let mut u = rng.below(total);
        for (i, s) in self.streams.iter().enumerate() {
            if s.key.task != task {
                continue;
            }
            let n = self.starts(s, length);
            if u < n {
                let start = self.move_to_end(s, u as usize, length);
                return Ok((i, start));
            }
            u -= n;
        }
        unreachable!("u < total by construction")
    }

    /// Applies the prioritise-ends offset to a window starting at `start`.
    fn move_to_end(&self, s: &Stream, start: usize, length: usize) -> usize {
        let offset = self.config.ends_offset.min(length.saturating_sub(1));
        if offset == 0 {
            return start;
        }
        // The window crosses an episode end by k = start + length - 1 - e steps when the
        // first `is_last` at or after `start` is at e < start + length - 1.
        let last = start + length - 1;
        for e in start..last {
            if self.flags[s.slots[e] as usize] & LAST != 0 {
                let k = last - e;
                return if k <= offset && e + 1 >= length {
                    e + 1 - length
                } else {
                    start
                };
            }
        }
        start
    }

    /// Copies `out.action.len()` steps of stream `stream` from `start` into `out`.
    fn gather(&self, stream: usize, start: usize, out: Gather<'_>) {
        let n = self.obs_len;
        let a = self.aux_len;
        let slots = &self.streams[stream].slots;
        for t in 0..out.action.len() {
            let slot = slots[start + t] as usize;
            let (b, o) = (slot / BLOCK_STEPS, slot % BLOCK_STEPS);
            out.obs[t * n..(t + 1) * n].copy_from_slice(&self.obs_blocks[b][o * n..(o + 1) * n]);
            if a > 0 && !out.aux.is_empty() {
                out.aux[t * a..(t + 1) * a]
                    .copy_from_slice(&self.aux_blocks[b][o * a..(o + 1) * a]);
            }
            let f = self.flags[slot];
            out.action[t] = u32::from(self.action[slot]);
            out.reward[t] = self.reward[slot];
            out.is_first[t] = f & FIRST != 0;
            out.is_last[t] = f & LAST != 0;
            out.is_terminal[t] = f & TERMINAL != 0;
        }
    }

    /// The observation kind every stored step has.
    pub fn obs_kind(&self) -> ObsKind {
        self.space.kind
    }
}

/// Where [`Replay::gather`] writes one window.
struct Gather<'a> {
    obs: &'a mut [u8],
    aux: &'a mut [u8],
    action: &'a mut [u32],
    reward: &'a mut [f32],
    is_first: &'a mut [bool],
    is_last: &'a mut [bool],
    is_terminal: &'a mut [bool],
}
