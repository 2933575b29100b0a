//! The driver: steps the training environments, hands every step to the replay, and keeps
//! what a checkpoint needs to put the environments back where they were.
//!
//! Every episode is reset with its own seed, derived from (run seed, "train-env-W", episode),
//! and the driver remembers the actions of each running episode. Resuming resets each
//! environment with the episode's seed and replays those actions, which brings a deterministic
//! environment (MiniGrid, ALE with a seeded reset) to exactly the state it had; the last
//! observation's hash confirms it.

use maps_env::{Action, Env, Observation};
use maps_replay::rng::derive_seed;
use maps_replay::{StepRecord, StreamKey};
use serde::{Deserialize, Serialize};

use crate::error::ExperimentError;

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

/// Steps `envs.len()` environments of one task side by side.
pub struct Driver {
    envs: Vec<Box<dyn Env>>,
    task: String,
    task_index: u16,
    seed: u64,
    slots: Vec<Slot>,
    obs: Vec<Observation>,
    is_first: Vec<bool>,
}

impl std::fmt::Debug for Driver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Driver")
            .field("task", &self.task)
            .field("envs", &self.envs.len())
            .finish()
    }
}

/// The seed of episode `episode` of training environment `worker`.
pub fn episode_seed(seed: u64, worker: usize, episode: u64) -> u64 {
    derive_seed(seed, &format!("train-env-{worker}"), episode)
}

/// FNV-1a over bytes.
pub fn hash_bytes(data: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &b in data {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

type Sink<'a> = dyn FnMut(StreamKey, &StepRecord<'_>) -> Result<(), ExperimentError> + 'a;

impl Driver {
    /// Starts the first episode of every environment, handing each reset step to `sink`.
    pub fn start(
        mut envs: Vec<Box<dyn Env>>,
        task: &str,
        task_index: u16,
        seed: u64,
        sink: &mut Sink<'_>,
    ) -> Result<Self, ExperimentError> {
        let mut obs = Vec::with_capacity(envs.len());
        for (w, env) in envs.iter_mut().enumerate() {
            let o = env.reset(Some(episode_seed(seed, w, 0)));
            sink(
                StreamKey {
                    task: task_index,
                    worker: w as u32,
                },
                &StepRecord::first(&o.data, None),
            )?;
            obs.push(o);
        }
        let n = envs.len();
        Ok(Driver {
            envs,
            task: task.to_string(),
            task_index,
            seed,
            slots: (0..n).map(|_| Slot::default()).collect(),
            obs,
            is_first: vec![true; n],
        })
    }

    /// Puts the environments back where a checkpoint left them, replaying each running
    /// episode's actions. An environment that does not come back to the same observation
    /// (not deterministic) starts a new episode instead; the returned lines say which.
    pub fn resume(
        mut envs: Vec<Box<dyn Env>>,
        task: &str,
        task_index: u16,
        seed: u64,
        state: &DriverState,
        sink: &mut Sink<'_>,
    ) -> Result<(Self, Vec<String>), ExperimentError> {
        if state.slots.len() != envs.len() {
            return Err(ExperimentError::BadCheckpoint {
                path: "checkpoint/state.json".into(),
                reason: format!(
                    "it has {} environments, the configuration {}",
                    state.slots.len(),
                    envs.len()
                ),
                hint: "train.envs must not change between a run and its resume".into(),
            });
        }
        let mut warnings = Vec::new();
        let (mut slots, mut obs, mut is_first) = (Vec::new(), Vec::new(), Vec::new());
        for (w, (env, saved)) in envs.iter_mut().zip(&state.slots).enumerate() {
            let actions =
                decode_actions(&saved.actions).ok_or_else(|| ExperimentError::BadCheckpoint {
                    path: "checkpoint/state.json".into(),
                    reason: format!("the actions of environment {w} are not hex"),
                    hint: "the checkpoint is damaged; delete checkpoint/ to restart the run".into(),
                })?;
            let mut o = env.reset(Some(episode_seed(seed, w, saved.episode)));
            let mut ended_early = false;
            for (i, &a) in actions.iter().enumerate() {
                let s = env
                    .step(a as Action)
                    .map_err(|source| ExperimentError::Env {
                        task: task.to_string(),
                        source,
                    })?;
                let done = s.done();
                o = s.obs;
                if done && i + 1 < actions.len() {
                    ended_early = true;
                    break;
                }
            }
            if !ended_early && hash_bytes(&o.data) == saved.obs_hash {
                slots.push(Slot {
                    episode: saved.episode,
                    actions,
                    ret: saved.ret,
                    length: saved.length,
                });
                obs.push(o);
                is_first.push(saved.is_first);
            } else {
                warnings.push(format!(
                    "environment {w} did not replay to its saved state (not deterministic?); it starts a new episode"
                ));
                let episode = saved.episode + 1;
                let o = env.reset(Some(episode_seed(seed, w, episode)));
                sink(
                    StreamKey {
                        task: task_index,
                        worker: w as u32,
                    },
                    &StepRecord::first(&o.data, None),
                )?;
                slots.push(Slot {
                    episode,
                    ..Slot::default()
                });
                obs.push(o);
                is_first.push(true);
            }
        }
        let driver = Driver {
            envs,
            task: task.to_string(),
            task_index,
            seed,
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
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The action space size (the same for every environment of the task).
    pub fn num_actions(&self) -> usize {
        self.envs[0].action_space().n
    }

    /// Applies one action per environment, handing each step (and each reset that follows an
    /// episode's end) to `sink`. Returns the episodes that ended.
    pub fn step(
        &mut self,
        actions: &[Action],
        sink: &mut Sink<'_>,
    ) -> Result<Vec<EpisodeEnd>, ExperimentError> {
        if actions.len() != self.envs.len() {
            return Err(ExperimentError::AgentContract {
                got: actions.len(),
                expected: self.envs.len(),
            });
        }
        let mut ended = Vec::new();
        for (w, &a) in actions.iter().enumerate() {
            let key = StreamKey {
                task: self.task_index,
                worker: w as u32,
            };
            let s = self.envs[w]
                .step(a)
                .map_err(|source| ExperimentError::Env {
                    task: self.task.clone(),
                    source,
                })?;
            sink(key, &StepRecord::from_step(a, &s, None))?;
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
                let o = self.envs[w].reset(Some(episode_seed(self.seed, w, episode)));
                sink(key, &StepRecord::first(&o.data, None))?;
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
                    obs_hash: hash_bytes(&o.data),
                    is_first: first,
                })
                .collect(),
        }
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
