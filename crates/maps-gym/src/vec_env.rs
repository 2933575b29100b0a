//! Several Gymnasium environments stepped concurrently, one worker process each.

use maps_env::{Action, ActionSpace, Env, Observation, ObservationSpace, Step};

use crate::config::AtariConfig;
use crate::error::GymError;
use crate::gym_env::{GymEnv, Starting, Transport};

/// One environment's result of [`VecEnv::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct VecStep {
    /// The transition, with the episode's last observation when it ended.
    pub step: Step,
    /// When the step ended the episode: the first observation of the next one, which the
    /// worker started at once (seeded by continuing its stream). The next action for this
    /// environment applies to that new episode.
    pub reset_obs: Option<Observation>,
}

/// `n` environments in `n` worker processes.
///
/// A step sends every action first and then reads every reply, so the workers emulate in
/// parallel without a thread on this side; throughput grows with cores until the emulators
/// saturate them.
///
/// Auto-reset: a step that ends an episode (terminated or truncated) is reported with its own
/// final observation, and in the same round trip the worker resets that environment and sends
/// the next episode's first observation as [`VecStep::reset_obs`]. No step is lost or
/// invented; the caller marks `reset_obs` as `is_first`.
pub struct VecEnv {
    envs: Vec<GymEnv>,
}

/// The seed of environment `index` of a vector built with `seed` (SplitMix64 of both), so
/// that environments differ and the whole vector is reproducible.
pub fn env_seed(seed: u64, index: usize) -> u64 {
    use maps_env::seed::{mix64, GOLDEN};
    mix64(seed ^ (index as u64 + 1).wrapping_mul(GOLDEN))
}

impl VecEnv {
    /// `n` copies of `task`, environment `i` seeded with [`env_seed`]`(seed, i)`. The workers
    /// start in parallel.
    pub fn new(task: &str, config: &AtariConfig, n: usize, seed: u64) -> Result<VecEnv, GymError> {
        let tasks = vec![task.to_string(); n];
        VecEnv::with_tasks(&tasks, config, seed)
    }

    /// One environment per entry of `tasks` (a multi-task set such as
    /// [`crate::task_group`]`("atari-similar-multi")`), seeded like [`VecEnv::new`]. All tasks
    /// must share observation and action spaces (set `full_action_space` for games whose
    /// minimal sets differ).
    pub fn with_tasks(
        tasks: &[String],
        config: &AtariConfig,
        seed: u64,
    ) -> Result<VecEnv, GymError> {
        VecEnv::with_transport(tasks, config, seed, Transport::default())
    }

    /// [`VecEnv::with_tasks`] with a chosen frame transport.
    pub fn with_transport(
        tasks: &[String],
        config: &AtariConfig,
        seed: u64,
        transport: Transport,
    ) -> Result<VecEnv, GymError> {
        let seeds: Vec<u64> = (0..tasks.len()).map(|i| env_seed(seed, i)).collect();
        VecEnv::with_seeds(tasks, config, &seeds, transport)
    }

    /// One environment per entry of `tasks`, environment `i` seeded with `seeds[i]` (for a
    /// caller that derives its own seeds). The workers start in parallel.
    pub fn with_seeds(
        tasks: &[String],
        config: &AtariConfig,
        seeds: &[u64],
        transport: Transport,
    ) -> Result<VecEnv, GymError> {
        if seeds.len() != tasks.len() {
            return Err(GymError::VecMismatch {
                detail: format!("{} seeds for {} tasks", seeds.len(), tasks.len()),
            });
        }
        let starting = tasks
            .iter()
            .zip(seeds)
            .map(|(t, &s)| Starting::new(t, config, s, transport))
            .collect::<Result<Vec<_>, _>>()?;
        let envs = starting
            .into_iter()
            .map(Starting::finish)
            .collect::<Result<Vec<_>, _>>()?;
        VecEnv::from_envs(envs)
    }

    /// Wraps environments built elsewhere, checking that they share spaces.
    pub fn from_envs(envs: Vec<GymEnv>) -> Result<VecEnv, GymError> {
        let Some(first) = envs.first() else {
            return Err(GymError::VecMismatch {
                detail: "a vector needs at least one environment".into(),
            });
        };
        for e in &envs[1..] {
            if e.observation_space() != first.observation_space()
                || e.action_space() != first.action_space()
            {
                return Err(GymError::VecMismatch {
                    detail: format!(
                        "{} has {:?} and {} actions, but {} has {:?} and {} actions",
                        e.id(),
                        e.observation_space(),
                        e.action_space().n,
                        first.id(),
                        first.observation_space(),
                        first.action_space().n
                    ),
                });
            }
        }
        Ok(VecEnv { envs })
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    pub fn observation_space(&self) -> ObservationSpace {
        self.envs[0].observation_space()
    }

    pub fn action_space(&self) -> ActionSpace {
        self.envs[0].action_space()
    }

    /// The environments, for their ids, lives and handshakes.
    pub fn envs(&self) -> &[GymEnv] {
        &self.envs
    }

    /// Resets every environment; with `Some(seed)` environment `i` is reseeded with
    /// [`env_seed`]`(seed, i)`, with `None` each continues its stream (the first time: its
    /// build seed).
    pub fn reset(&mut self, seed: Option<u64>) -> Result<Vec<Observation>, GymError> {
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.send_reset(seed.map(|s| env_seed(s, i)))?;
        }
        let replies: Vec<_> = self.envs.iter_mut().map(GymEnv::recv_reset).collect();
        replies.into_iter().collect()
    }

    /// Steps every environment with its action, concurrently; see the type's auto-reset rule.
    pub fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, GymError> {
        if actions.len() != self.envs.len() {
            return Err(GymError::VecMismatch {
                detail: format!(
                    "{} actions for {} environments",
                    actions.len(),
                    self.envs.len()
                ),
            });
        }
        // Validate everything before sending anything, so that a refusal leaves no reply unread.
        for (env, &a) in self.envs.iter().zip(actions) {
            env.check_step(a)?;
        }
        for (env, &a) in self.envs.iter_mut().zip(actions) {
            env.send_step(a, true)?;
        }
        // Every reply is read even after a failure, so that the other workers stay in step.
        let replies: Vec<_> = self.envs.iter_mut().map(GymEnv::recv_step).collect();
        replies
            .into_iter()
            .map(|r| r.map(|(step, reset_obs)| VecStep { step, reset_obs }))
            .collect()
    }

    /// Resets the environments `i` of `resets`, each with its seed (`None` continues its
    /// stream), concurrently; returns their first observations in the same order. The others
    /// are left as they are.
    pub fn reset_some(
        &mut self,
        resets: &[(usize, Option<u64>)],
    ) -> Result<Vec<Observation>, GymError> {
        self.check_indices(resets.iter().map(|&(i, _)| i))?;
        let sent: Vec<_> = resets
            .iter()
            .map(|&(i, seed)| self.envs[i].send_reset(seed))
            .collect();
        // A reply is read from every worker that was sent a request, failures or not, so
        // that the others stay in step.
        let replies: Vec<_> = resets
            .iter()
            .zip(sent)
            .map(|(&(i, _), sent)| sent.and_then(|()| self.envs[i].recv_reset()))
            .collect();
        replies.into_iter().collect()
    }

    /// Steps the environments `i` of `actions` with their actions, concurrently, **without**
    /// auto-reset (Gymnasium's disabled autoreset mode): an environment whose episode ends
    /// must be reset with [`VecEnv::reset_some`] before its next step. For a caller that
    /// seeds every episode itself, such as the training loop (its resume replays an episode
    /// from its seed).
    pub fn step_some(&mut self, actions: &[(usize, Action)]) -> Result<Vec<Step>, GymError> {
        self.check_indices(actions.iter().map(|&(i, _)| i))?;
        for &(i, a) in actions {
            self.envs[i].check_step(a)?;
        }
        let sent: Vec<_> = actions
            .iter()
            .map(|&(i, a)| self.envs[i].send_step(a, false))
            .collect();
        let replies: Vec<_> = actions
            .iter()
            .zip(sent)
            .map(|(&(i, _), sent)| sent.and_then(|()| self.envs[i].recv_step().map(|r| r.0)))
            .collect();
        replies.into_iter().collect()
    }

    /// Indices in range and each at most once (one request in flight per worker).
    fn check_indices(&self, indices: impl Iterator<Item = usize>) -> Result<(), GymError> {
        let mut seen = vec![false; self.envs.len()];
        for i in indices {
            match seen.get_mut(i) {
                None => {
                    return Err(GymError::VecMismatch {
                        detail: format!(
                            "environment index {i} is out of range for {} environments",
                            self.envs.len()
                        ),
                    })
                }
                Some(true) => {
                    return Err(GymError::VecMismatch {
                        detail: format!("environment index {i} is named twice"),
                    })
                }
                Some(s) => *s = true,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_seeds_differ_by_index_and_seed() {
        let a: Vec<u64> = (0..4).map(|i| env_seed(0, i)).collect();
        let mut sorted = a.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 4);
        assert_ne!(env_seed(1, 0), env_seed(0, 0));
        assert_eq!(env_seed(7, 3), env_seed(7, 3));
    }
}
