//! The MAPS batch builder (thesis Algorithm 4.1, lines 9–13): one sequence at a time, sample
//! a task and a sequence, draw one augmentation, apply it, stack.

use std::collections::BTreeMap;

use maps_replay::{Replay, Rng, Sequence, SequenceBatch};

use crate::augmentation::TaskInfo;
use crate::error::AugmentError;
use crate::seqform::{apply_to_sequence, SequenceWorkspace};
use crate::set::AugmentationSet;

/// The metric name under which the identity is counted.
pub const IDENTITY: &str = "identity";

/// How many sequences of a batch each augmentation (or the identity) was applied to.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AugmentCounts {
    pub counts: BTreeMap<&'static str, usize>,
}

impl AugmentCounts {
    /// `(metric name, count)` pairs, e.g. `("maps/aug/hflip", 3)`, for the metrics log.
    pub fn metrics(&self) -> Vec<(String, usize)> {
        self.counts
            .iter()
            .map(|(k, v)| (format!("maps/aug/{k}"), *v))
            .collect()
    }

    /// Adds another batch's counts.
    pub fn add(&mut self, other: &AugmentCounts) {
        for (k, v) in &other.counts {
            *self.counts.entry(k).or_default() += v;
        }
    }
}

/// Builds MAPS training batches from a replay of one or more tasks.
///
/// Batch `k` uses the generator `Rng::derive(seed, "maps-batch", k)`, so a run's batches are
/// the same given the seed and the replay's contents.
#[derive(Debug)]
pub struct MapsBatchBuilder {
    tasks: Vec<TaskInfo>,
    sets: Vec<AugmentationSet>,
    seed: u64,
    built: u64,
    seq: Sequence,
    ws: SequenceWorkspace,
}

impl MapsBatchBuilder {
    /// A builder for the replay's tasks (`tasks[i]` describes replay task `i`) with one
    /// augmentation set per task (sets differ when tasks differ: MicroGrid and MacroGrid fit
    /// different augmentations).
    ///
    /// # Panics
    /// When `tasks` and `sets` differ in length.
    pub fn new(tasks: Vec<TaskInfo>, sets: Vec<AugmentationSet>, seed: u64) -> Self {
        assert_eq!(tasks.len(), sets.len(), "one augmentation set per task");
        let first = tasks.first().map_or([0; 3], |t| t.obs_shape);
        MapsBatchBuilder {
            seq: Sequence::zeros(
                0,
                tasks
                    .first()
                    .map_or(maps_env::ObsKind::Rgb, |t| t.target.kind),
                first,
                0,
            ),
            tasks,
            sets,
            seed,
            built: 0,
            ws: SequenceWorkspace::default(),
        }
    }

    /// Batches built so far.
    pub fn built(&self) -> u64 {
        self.built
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
        let mut rng = Rng::derive(self.seed, "maps-batch", self.built);
        self.built += 1;
        let space = replay.observation_space();
        let mut out = SequenceBatch::empty(space.kind, space.shape, length);
        out.reserve(batch);
        let mut counts = AugmentCounts::default();
        for _ in 0..batch {
            let task = replay.sample_task(length, &mut rng)?;
            replay.sample_sequence(task, length, &mut rng, &mut self.seq)?;
            let set = &self.sets[task as usize];
            let aug = set.draw(&mut rng);
            let aug_seed = rng.next_u64();
            let name = match aug {
                Some(aug) => {
                    apply_to_sequence(
                        aug,
                        &mut self.seq,
                        &self.tasks[task as usize],
                        aug_seed,
                        &mut self.ws,
                    )?;
                    aug.id.name()
                }
                None => IDENTITY,
            };
            *counts.counts.entry(name).or_default() += 1;
            out.push(&self.seq);
        }
        Ok((out, counts))
    }
}
