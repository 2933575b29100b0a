//! The MAPS batch builder (thesis Algorithm 4.1, lines 9–13): one sequence at a time, sample
//! a task and a sequence, draw one augmentation, apply it, stack.

use std::collections::BTreeMap;

use maps_env::seed::{derive_seed, purpose};
use maps_replay::{Replay, Rng, Sequence, SequenceBatch};

use crate::augmentation::{Augmentation, TaskInfo};
use crate::error::AugmentError;
use crate::seqform::{apply_to_sequence, SequenceWorkspace};
use crate::set::AugmentationSet;

/// The label of clean sequences (no augmentation): a key of [`AugmentCounts`] and the `<id>` of
/// the `aug/identity/*` metrics.
pub const IDENTITY: &str = "identity";

/// How many sequences of a batch each augmentation (or the identity) was applied to, and which
/// one each row got.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AugmentCounts {
    pub counts: BTreeMap<&'static str, usize>,
    /// The augmentation of each batch row, in row order ([`IDENTITY`] for clean rows).
    pub labels: Vec<&'static str>,
}

impl AugmentCounts {
    /// Adds another batch's counts (and appends its rows' labels).
    pub fn add(&mut self, other: &AugmentCounts) {
        for (k, v) in &other.counts {
            *self.counts.entry(k).or_default() += v;
        }
        self.labels.extend_from_slice(&other.labels);
    }
}

/// What the sequences of one batch are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// MAPS (Algorithm 4.1): every sequence samples its task, then one augmentation of that
    /// task's set (the identity included).
    Mixed,
    /// One (task, augmentation) pair for the whole batch, a Reptile "task": sequences of replay
    /// task `task` only, each with augmentation `aug` of its set (`None`: the identity), its
    /// random parameters still drawn per sequence.
    Fixed { task: u16, aug: Option<usize> },
}

/// Builds MAPS training batches from a replay of one or more tasks.
///
/// Sequence `b` of batch `k` draws everything (task, window, augmentation, its seed) from
/// `Rng::derive(derive_seed(seed, "maps-batch", k), "sequence", b)`, so a run's batches are the
/// same given the seed and the replay's contents, however many threads build them.
#[derive(Debug)]
pub struct MapsBatchBuilder {
    tasks: Vec<TaskInfo>,
    sets: Vec<AugmentationSet>,
    seed: u64,
    built: u64,
    threads: usize,
    workers: Vec<Worker>,
}

/// One thread's buffers.
#[derive(Debug, Default)]
struct Worker {
    seq: Option<Sequence>,
    ws: SequenceWorkspace,
}

/// One thread's share of the batch arrays.
struct Slots<'a> {
    first: usize,
    obs: &'a mut [u8],
    action: &'a mut [u32],
    reward: &'a mut [f32],
    is_first: &'a mut [bool],
    is_last: &'a mut [bool],
    is_terminal: &'a mut [bool],
    task: &'a mut [u16],
}

impl MapsBatchBuilder {
    /// A builder for the replay's tasks (`tasks[i]` describes replay task `i`) with one
    /// augmentation set per task (sets differ when tasks differ: MicroGrid and MacroGrid fit
    /// different augmentations). Builds on one thread until [`Self::with_threads`].
    ///
    /// # Panics
    /// When `tasks` and `sets` differ in length.
    pub fn new(tasks: Vec<TaskInfo>, sets: Vec<AugmentationSet>, seed: u64) -> Self {
        assert_eq!(tasks.len(), sets.len(), "one augmentation set per task");
        MapsBatchBuilder {
            tasks,
            sets,
            seed,
            built: 0,
            threads: 1,
            workers: Vec::new(),
        }
    }

    /// Builds each batch on `threads` threads (the result does not depend on it).
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// Batches built so far.
    pub fn built(&self) -> u64 {
        self.built
    }

    /// Makes the next batch number `built`: it draws from (seed, "maps-batch", `built`). The
    /// loop sets it before every batch to the number of batches it has drawn (a count in its
    /// checkpoint; `maps_experiment`'s `Batches`), so batch `k` is the same whether the run was
    /// resumed or not.
    pub fn set_built(&mut self, built: u64) {
        self.built = built;
    }

    /// The augmentation set of replay task `task`.
    pub fn set(&self, task: u16) -> Option<&AugmentationSet> {
        self.sets.get(task as usize)
    }

    /// Number of tasks.
    pub fn tasks(&self) -> usize {
        self.tasks.len()
    }

    /// The generator of row `row` of batch `batch`: everything that row draws comes from it,
    /// in [`Self::build`] its task and window first, then its augmentation and that
    /// augmentation's seed ([`Self::augment_with`]).
    pub fn row_rng(&self, batch: u64, row: usize) -> Rng {
        Rng::derive(
            derive_seed(self.seed, purpose::MAPS_BATCH, batch),
            purpose::SEQUENCE,
            row as u64,
        )
    }

    /// The augmentation step of [`Self::build`] on a sequence of replay task `task` that the
    /// caller holds: draws one augmentation of the task's set (the identity included) from
    /// `rng`, then its seed, applies it to `seq` in place, and returns its label
    /// ([`IDENTITY`] for none). `build` calls it on each sequence it samples, with that row's
    /// [`Self::row_rng`] after the task and window draws; the Python package calls it on
    /// sequences given as numpy arrays, with a fresh `row_rng` (they were not sampled).
    pub fn augment_with(
        &self,
        task: u16,
        rng: &mut Rng,
        seq: &mut Sequence,
        ws: &mut SequenceWorkspace,
    ) -> Result<&'static str, AugmentError> {
        let (info, set) = self.task_and_set(task)?;
        apply_drawn(set.draw(rng), info, rng, seq, ws)
    }

    fn task_and_set(&self, task: u16) -> Result<(&TaskInfo, &AugmentationSet), AugmentError> {
        match (self.tasks.get(task as usize), self.sets.get(task as usize)) {
            (Some(info), Some(set)) => Ok((info, set)),
            _ => Err(AugmentError::BadPlan {
                reason: format!("task {task} is out of range for {} tasks", self.sets.len()),
            }),
        }
    }

    /// One batch of `batch` sequences of `length` steps, and how often each augmentation was
    /// used in it.
    ///
    /// # Shapes
    /// Returns `[batch, length, …]` arrays (see [`SequenceBatch`]).
    pub fn build(
        &mut self,
        replay: &Replay,
        batch: usize,
        length: usize,
    ) -> Result<(SequenceBatch, AugmentCounts), AugmentError> {
        self.build_planned(replay, batch, length, Plan::Mixed)
    }

    /// One batch drawn according to `plan` (see [`Plan`]); [`Self::build`] is `Plan::Mixed`.
    ///
    /// # Shapes
    /// Returns `[batch, length, …]` arrays (see [`SequenceBatch`]).
    pub fn build_planned(
        &mut self,
        replay: &Replay,
        batch: usize,
        length: usize,
        plan: Plan,
    ) -> Result<(SequenceBatch, AugmentCounts), AugmentError> {
        if let Plan::Fixed { task, aug } = plan {
            let (_, set) = self.task_and_set(task)?;
            if aug.is_some_and(|a| a >= set.entries.len()) {
                return Err(AugmentError::BadPlan {
                    reason: format!(
                        "augmentation {} is out of range for a set of {}",
                        aug.unwrap_or(0),
                        set.entries.len()
                    ),
                });
            }
        }
        let batch_seed = derive_seed(self.seed, purpose::MAPS_BATCH, self.built);
        self.built += 1;
        let space = replay.observation_space();
        let mut out = SequenceBatch::empty(space.kind, space.shape, length);
        out.grow(batch);
        let threads = self.threads.min(batch).max(1);
        self.workers
            .resize_with(threads.max(self.workers.len()), Worker::default);
        let per = batch.div_ceil(threads).max(1);
        let n = out.obs_len() * length;
        let mut parts = Vec::with_capacity(threads);
        {
            let mut obs = out.obs.chunks_mut(per * n);
            let mut action = out.action.chunks_mut(per * length);
            let mut reward = out.reward.chunks_mut(per * length);
            let mut is_first = out.is_first.chunks_mut(per * length);
            let mut is_last = out.is_last.chunks_mut(per * length);
            let mut is_terminal = out.is_terminal.chunks_mut(per * length);
            let mut task = out.task.chunks_mut(per);
            for i in 0..threads {
                match (
                    obs.next(),
                    action.next(),
                    reward.next(),
                    is_first.next(),
                    is_last.next(),
                    is_terminal.next(),
                    task.next(),
                ) {
                    (
                        Some(obs),
                        Some(action),
                        Some(reward),
                        Some(is_first),
                        Some(is_last),
                        Some(is_terminal),
                        Some(task),
                    ) => parts.push(Slots {
                        first: i * per,
                        obs,
                        action,
                        reward,
                        is_first,
                        is_last,
                        is_terminal,
                        task,
                    }),
                    _ => break,
                }
            }
        }
        let (tasks, sets) = (&self.tasks, &self.sets);
        let results: Vec<Result<AugmentCounts, AugmentError>> = if parts.len() == 1 {
            let slots = parts.pop().expect("one part");
            vec![fill(
                replay,
                tasks,
                sets,
                plan,
                batch_seed,
                length,
                slots,
                &mut self.workers[0],
            )]
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = parts
                    .into_iter()
                    .zip(self.workers.iter_mut())
                    .map(|(slots, worker)| {
                        s.spawn(move || {
                            fill(replay, tasks, sets, plan, batch_seed, length, slots, worker)
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("a batch-building thread panicked"))
                    .collect()
            })
        };
        let mut counts = AugmentCounts::default();
        for r in results {
            counts.add(&r?);
        }
        Ok((out, counts))
    }
}

/// Samples, augments and writes the sequences of one share of a batch.
#[allow(clippy::too_many_arguments)]
fn fill(
    replay: &Replay,
    tasks: &[TaskInfo],
    sets: &[AugmentationSet],
    plan: Plan,
    batch_seed: u64,
    length: usize,
    slots: Slots<'_>,
    worker: &mut Worker,
) -> Result<AugmentCounts, AugmentError> {
    let space = replay.observation_space();
    let seq = worker
        .seq
        .get_or_insert_with(|| Sequence::zeros(0, space.kind, space.shape, 0));
    let n = space.len() * length;
    let mut counts = AugmentCounts::default();
    for (j, task_slot) in slots.task.iter_mut().enumerate() {
        let mut rng = Rng::derive(batch_seed, purpose::SEQUENCE, (slots.first + j) as u64);
        let (task, aug) = match plan {
            Plan::Mixed => {
                let task = replay.sample_task(length, &mut rng)?;
                replay.sample_sequence(task, length, &mut rng, seq)?;
                (task, sets[task as usize].draw(&mut rng))
            }
            Plan::Fixed { task, aug } => {
                replay.sample_sequence(task, length, &mut rng, seq)?;
                (task, aug.map(|a| &sets[task as usize].entries[a].0))
            }
        };
        let name = apply_drawn(aug, &tasks[task as usize], &mut rng, seq, &mut worker.ws)?;
        *counts.counts.entry(name).or_default() += 1;
        counts.labels.push(name);
        let r = j * length..(j + 1) * length;
        slots.obs[j * n..(j + 1) * n].copy_from_slice(&seq.obs);
        slots.action[r.clone()].copy_from_slice(&seq.action);
        slots.reward[r.clone()].copy_from_slice(&seq.reward);
        slots.is_first[r.clone()].copy_from_slice(&seq.is_first);
        slots.is_last[r.clone()].copy_from_slice(&seq.is_last);
        slots.is_terminal[r].copy_from_slice(&seq.is_terminal);
        *task_slot = task;
    }
    Ok(counts)
}

/// Draws the seed of `aug` (already drawn, `None` for the identity) from `rng` and applies it
/// to `seq`: the last step of every row, in [`MapsBatchBuilder::build`] and
/// [`MapsBatchBuilder::augment_with`] alike.
fn apply_drawn(
    aug: Option<&Augmentation>,
    task: &TaskInfo,
    rng: &mut Rng,
    seq: &mut Sequence,
    ws: &mut SequenceWorkspace,
) -> Result<&'static str, AugmentError> {
    let aug_seed = rng.next_u64();
    match aug {
        Some(aug) => {
            apply_to_sequence(aug, seq, task, aug_seed, ws)?;
            Ok(aug.id.name())
        }
        None => Ok(IDENTITY),
    }
}
