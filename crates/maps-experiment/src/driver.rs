//! The driver: steps the training environments, hands every step to the replay, and keeps
//! what a checkpoint needs to put the environments back where they were.
//!
//! Every episode is reset with its own seed, derived from (run seed, "train-env-W", episode)
//! ("train-env-K-W" for the environments of the run's task K > 0),
//! and the driver remembers the actions of each running episode. Resuming resets each
//! environment with the episode's seed and replays those actions, which brings a deterministic
//! environment (MiniGrid, ALE with a seeded reset) to exactly the state it had; the last
//! observation's hash confirms it.
//!
//! The environments are an [`EnvPool`]: one call steps all of them (concurrently where the
//! pool can), a second resets those whose episodes ended. The replay receives the records in
//! environment order, each episode's end followed by the next episode's first step, whatever
//! the pool does in between.

use maps_env::seed::{derive_seed, fnv1a, purpose};
use maps_env::{Action, Observation, Step};
use maps_replay::{StepRecord, StreamKey};
use serde::{Deserialize, Serialize};

use crate::error::ExperimentError;
use crate::pool::{EnvPool, PoolError};

/// A finished training episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeEnd {
    pub worker: usize,
    pub ret: f64,
    pub length: u64,
}

/// One environment's running episode, as a checkpoint stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlotState {
    /// Episodes this environment finished before the running one.
    pub episode: u64,
    /// Actions of the running episode, as hex u16s (4 digits each).
    pub actions: String,
    pub ret: f64,
    pub length: u64,
    /// FNV-1a hash of the current observation's bytes.
    pub obs_hash: u64,
    /// Whether the current observation is the first of its episode.
    pub is_first: bool,
}

/// Where the driver's environments are, for a checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriverState {
    pub slots: Vec<SlotState>,
}

#[derive(Debug, Default)]
struct Slot {
    episode: u64,
    actions: Vec<u16>,
    ret: f64,
    length: u64,
}

/// Which stream of a run a driver feeds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriverSpec<'a> {
    /// The task id, for messages.
    pub task: &'a str,
    /// The task's index in the run's task list (the replay's task index).
    pub task_index: u16,
    /// The run seed, from which every episode's seed derives.
    pub seed: u64,
    /// Hand each step's [`EnvPool::aux`] record to the replay (needed by sequence-form
    /// augmentations; skipped otherwise, as it costs an encoding per step).
    pub aux: bool,
}

/// Steps the `pool.len()` environments of one task side by side.
pub struct Driver {
    pool: Box<dyn EnvPool>,
    task: String,
    task_index: u16,
    seed: u64,
    aux: bool,
    slots: Vec<Slot>,
    obs: Vec<Observation>,
    is_first: Vec<bool>,
}

impl std::fmt::Debug for Driver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Driver")
            .field("task", &self.task)
            .field("envs", &self.pool.len())
            .finish()
    }
}

/// The seed of episode `episode` of training environment `worker` of the run's task
/// `task_index` (the first task's purpose names have no task index, as before multi-task runs).
pub fn episode_seed(seed: u64, task_index: u16, worker: usize, episode: u64) -> u64 {
    let purpose = purpose::for_task(purpose::TRAIN_ENV, usize::from(task_index));
    derive_seed(seed, &format!("{purpose}-{worker}"), episode)
}

type Sink<'a> = dyn FnMut(StreamKey, &StepRecord<'_>) -> Result<(), ExperimentError> + 'a;

impl Driver {
    /// Starts the first episode of every environment, handing each reset step to `sink`.
    pub fn start(
        mut pool: Box<dyn EnvPool>,
        spec: DriverSpec<'_>,
        sink: &mut Sink<'_>,
    ) -> Result<Self, ExperimentError> {
        let DriverSpec {
            task,
            task_index,
            seed,
            aux,
        } = spec;
        let n = pool.len();
        let resets: Vec<_> = (0..n)
            .map(|w| (w, episode_seed(seed, task_index, w, 0)))
            .collect();
        let obs = reset(pool.as_mut(), &resets, task)?;
        for (w, o) in obs.iter().enumerate() {
            let a = aux.then(|| pool.aux(w)).flatten();
            sink(
                key(task_index, w),
                &StepRecord::first(&o.data, a.as_deref()),
            )?;
        }
        Ok(Driver {
            pool,
            task: task.to_string(),
            task_index,
            seed,
            aux,
            slots: (0..n).map(|_| Slot::default()).collect(),
            obs,
            is_first: vec![true; n],
        })
    }

    /// Puts the environments back where a checkpoint left them, replaying each running
    /// episode's actions (all environments at once, step by step). An environment that does
    /// not come back to the same observation (not deterministic) starts a new episode
    /// instead; the returned lines say which.
    pub fn resume(
        mut pool: Box<dyn EnvPool>,
        spec: DriverSpec<'_>,
        state: &DriverState,
        sink: &mut Sink<'_>,
    ) -> Result<(Self, Vec<String>), ExperimentError> {
        let DriverSpec {
            task,
            task_index,
            seed,
            aux,
        } = spec;
        let n = pool.len();
        let actions = saved_actions(state, n)?;
        let (mut obs, ended_early) = replay(pool.as_mut(), spec, state, &actions)?;

        let mut warnings = Vec::new();
        let mut slots = Vec::with_capacity(n);
        let mut is_first = Vec::with_capacity(n);
        let mut restarts = Vec::new();
        for (w, (saved, actions)) in state.slots.iter().zip(actions).enumerate() {
            if !ended_early[w] && fnv1a(&obs[w].data) == saved.obs_hash {
                slots.push(Slot {
                    episode: saved.episode,
                    actions,
                    ret: saved.ret,
                    length: saved.length,
                });
                is_first.push(saved.is_first);
            } else {
                warnings.push(format!(
                    "environment {w} did not replay to its saved state (not deterministic?); it starts a new episode"
                ));
                let episode = saved.episode + 1;
                restarts.push((w, episode_seed(seed, task_index, w, episode)));
                slots.push(Slot {
                    episode,
                    ..Slot::default()
                });
                is_first.push(true);
            }
        }
        let fresh = reset(pool.as_mut(), &restarts, task)?;
        for (&(w, _), o) in restarts.iter().zip(fresh) {
            let a = aux.then(|| pool.aux(w)).flatten();
            sink(
                key(task_index, w),
                &StepRecord::first(&o.data, a.as_deref()),
            )?;
            obs[w] = o;
        }
        let driver = Driver {
            pool,
            task: task.to_string(),
            task_index,
            seed,
            aux,
            slots,
            obs,
            is_first,
        };
        Ok((driver, warnings))
    }

    /// The environments' current observations.
    pub fn obs(&self) -> &[Observation] {
        &self.obs
    }

    /// Whether each current observation starts an episode.
    pub fn is_first(&self) -> &[bool] {
        &self.is_first
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.pool.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pool.is_empty()
    }

    /// The action space size (the same for every environment of the task).
    pub fn num_actions(&self) -> usize {
        self.pool.action_space().n
    }

    /// The task id.
    pub fn task(&self) -> &str {
        &self.task
    }

    /// The environments.
    pub fn pool(&self) -> &dyn EnvPool {
        self.pool.as_ref()
    }

    /// Applies one action per environment, handing each step (and each reset that follows an
    /// episode's end) to `sink`. Returns the episodes that ended.
    pub fn step(
        &mut self,
        actions: &[Action],
        sink: &mut Sink<'_>,
    ) -> Result<Vec<EpisodeEnd>, ExperimentError> {
        let n = self.pool.len();
        if actions.len() != n {
            return Err(ExperimentError::AgentContract {
                got: actions.len(),
                expected: n,
            });
        }
        let all: Vec<(usize, Action)> = actions.iter().copied().enumerate().collect();
        let steps = step(self.pool.as_mut(), &all, &self.task)?;
        // The records of the states the steps reached, before resets replace them.
        let step_aux: Vec<Option<Vec<u8>>> = (0..n)
            .map(|w| self.aux.then(|| self.pool.aux(w)).flatten())
            .collect();

        // Episodes that ended start again at once, each with its own seed.
        let mut resets = Vec::new();
        for (w, s) in steps.iter().enumerate() {
            if s.done() {
                let seed = episode_seed(self.seed, self.task_index, w, self.slots[w].episode + 1);
                resets.push((w, seed));
            }
        }
        let mut fresh = reset(self.pool.as_mut(), &resets, &self.task)?.into_iter();

        let mut ended = Vec::new();
        for (w, ((s, &a), aux)) in steps.into_iter().zip(actions).zip(step_aux).enumerate() {
            let key = key(self.task_index, w);
            sink(key, &StepRecord::from_step(a, &s, aux.as_deref()))?;
            let slot = &mut self.slots[w];
            slot.ret += s.reward;
            slot.length += 1;
            slot.actions.push(a as u16);
            if s.done() {
                ended.push(EpisodeEnd {
                    worker: w,
                    ret: slot.ret,
                    length: slot.length,
                });
                let episode = slot.episode + 1;
                *slot = Slot {
                    episode,
                    ..Slot::default()
                };
                let o = fresh
                    .next()
                    .expect("reset() checked: one observation per reset");
                let aux = self.aux.then(|| self.pool.aux(w)).flatten();
                sink(key, &StepRecord::first(&o.data, aux.as_deref()))?;
                self.obs[w] = o;
                self.is_first[w] = true;
            } else {
                self.obs[w] = s.obs;
                self.is_first[w] = false;
            }
        }
        Ok(ended)
    }

    /// What a checkpoint stores to resume the running episodes.
    pub fn state(&self) -> DriverState {
        DriverState {
            slots: self
                .slots
                .iter()
                .zip(&self.obs)
                .zip(&self.is_first)
                .map(|((s, o), &first)| SlotState {
                    episode: s.episode,
                    actions: encode_actions(&s.actions),
                    ret: s.ret,
                    length: s.length,
                    obs_hash: fnv1a(&o.data),
                    is_first: first,
                })
                .collect(),
        }
    }
}

fn key(task_index: u16, worker: usize) -> StreamKey {
    StreamKey {
        task: task_index,
        worker: worker as u32,
    }
}

/// The running episodes' actions of a checkpoint's `n` environments, decoded.
fn saved_actions(state: &DriverState, n: usize) -> Result<Vec<Vec<u16>>, ExperimentError> {
    if state.slots.len() != n {
        return Err(ExperimentError::BadCheckpoint {
            path: "checkpoint/state.json".into(),
            reason: format!(
                "it has {} environments, the configuration {n}",
                state.slots.len(),
            ),
            hint: "train.envs must not change between a run and its resume".into(),
        });
    }
    state
        .slots
        .iter()
        .enumerate()
        .map(|(w, saved)| {
            decode_actions(&saved.actions).ok_or_else(|| ExperimentError::BadCheckpoint {
                path: "checkpoint/state.json".into(),
                reason: format!("the actions of environment {w} are not hex"),
                hint: "the checkpoint is damaged; delete checkpoint/ to restart the run".into(),
            })
        })
        .collect()
}

/// Replays the running episodes: resets every environment with its episode's seed, then
/// applies the saved `actions`, round by round, to the environments that have actions left.
/// Returns the observations reached and, per environment, whether its episode ended before
/// its last saved action (it did not replay).
fn replay(
    pool: &mut dyn EnvPool,
    spec: DriverSpec<'_>,
    state: &DriverState,
    actions: &[Vec<u16>],
) -> Result<(Vec<Observation>, Vec<bool>), ExperimentError> {
    let n = pool.len();
    let (task, task_index, seed) = (spec.task, spec.task_index, spec.seed);
    let resets: Vec<_> = (0..n)
        .map(|w| (w, episode_seed(seed, task_index, w, state.slots[w].episode)))
        .collect();
    let mut obs = reset(pool, &resets, task)?;
    let mut ended_early = vec![false; n];
    let longest = actions.iter().map(Vec::len).max().unwrap_or(0);
    for i in 0..longest {
        let round: Vec<(usize, Action)> = (0..n)
            .filter(|&w| !ended_early[w] && i < actions[w].len())
            .map(|w| (w, actions[w][i] as Action))
            .collect();
        let steps = step(pool, &round, task)?;
        for (&(w, _), s) in round.iter().zip(steps) {
            // An episode that ends before its last saved action did not replay.
            ended_early[w] = s.done() && i + 1 < actions[w].len();
            obs[w] = s.obs;
        }
    }
    Ok((obs, ended_early))
}

/// [`EnvPool::reset`], its failure (or a wrong number of observations) as a run error.
fn reset(
    pool: &mut dyn EnvPool,
    which: &[(usize, u64)],
    task: &str,
) -> Result<Vec<Observation>, ExperimentError> {
    let obs = pool.reset(which).map_err(|e| env_error(task, e))?;
    if obs.len() != which.len() {
        let e = PoolError::Count {
            got: obs.len(),
            expected: which.len(),
        };
        return Err(env_error(task, e));
    }
    Ok(obs)
}

/// [`EnvPool::step`], its failure (or a wrong number of steps) as a run error.
fn step(
    pool: &mut dyn EnvPool,
    actions: &[(usize, Action)],
    task: &str,
) -> Result<Vec<Step>, ExperimentError> {
    let steps = pool.step(actions).map_err(|e| env_error(task, e))?;
    if steps.len() != actions.len() {
        let e = PoolError::Count {
            got: steps.len(),
            expected: actions.len(),
        };
        return Err(env_error(task, e));
    }
    Ok(steps)
}

fn env_error(task: &str, source: PoolError) -> ExperimentError {
    ExperimentError::Env {
        task: task.to_string(),
        source,
    }
}

fn encode_actions(actions: &[u16]) -> String {
    actions.iter().map(|a| format!("{a:04x}")).collect()
}

fn decode_actions(s: &str) -> Option<Vec<u16>> {
    if !s.len().is_multiple_of(4) || !s.is_ascii() {
        return None;
    }
    (0..s.len())
        .step_by(4)
        .map(|i| u16::from_str_radix(&s[i..i + 4], 16).ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_round_trip() {
        let a = vec![0, 6, 17, 65535];
        assert_eq!(decode_actions(&encode_actions(&a)), Some(a));
        assert_eq!(decode_actions("12x4"), None);
    }
}
