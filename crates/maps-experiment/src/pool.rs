//! The environments of a run, stepped together: the [`EnvPool`] trait, the [`SerialPool`]
//! of in-process environments, and the [`EnvFactory`] that builds pools for the loop.
//!
//! Native environments step in microseconds, so a pool of them steps one after another. A
//! Gymnasium pool (maps-cli builds one over `maps_gym::VecEnv`) sends every action to its
//! worker processes before reading any reply, so the emulators run in parallel. The loop only
//! sees this trait, so both are driven by the same code, including resume.

use maps_env::{Action, ActionSpace, Env, Observation, ObservationSpace, Step};

/// `len()` environments of one task, addressed by index.
///
/// Every call names the environments it concerns, `(index, …)` with distinct indices below
/// `len()`, so that a pool can serve them all at once and the caller can reset just the
/// environments whose episodes ended. There is no auto-reset: an environment whose episode
/// ended must be reset before its next step. Failures (a worker process that died) are errors,
/// never panics.
pub trait EnvPool {
    /// The task id of the environments, for messages.
    fn id(&self) -> &str;

    /// Number of environments.
    fn len(&self) -> usize;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The observation space every environment shares.
    fn observation_space(&self) -> ObservationSpace;

    /// The action space every environment shares.
    fn action_space(&self) -> ActionSpace;

    /// Starts a new episode in environment `i`, reseeded with `seed`, for each `(i, seed)`;
    /// returns the first observations in the same order.
    fn reset(&mut self, which: &[(usize, u64)]) -> anyhow::Result<Vec<Observation>>;

    /// Applies action `a` to environment `i` for each `(i, a)`; returns the steps in the same
    /// order.
    fn step(&mut self, actions: &[(usize, Action)]) -> anyhow::Result<Vec<Step>>;

    /// The auxiliary record of environment `i`'s current state ([`Env::aux`]: a grid world's
    /// [`maps_env::grid_aux::GridAux`]), which the replay stores beside the observation so
    /// that sequence-form augmentations can redraw it. `None` for environments without one.
    fn aux(&self, _i: usize) -> Option<Vec<u8>> {
        None
    }
}

/// In-process environments, stepped one after another in the caller's thread.
pub struct SerialPool {
    envs: Vec<Box<dyn Env>>,
}

impl std::fmt::Debug for SerialPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ids: Vec<&str> = self.envs.iter().map(|e| e.id()).collect();
        f.debug_struct("SerialPool").field("envs", &ids).finish()
    }
}

impl SerialPool {
    /// A pool of `envs`, which must be at least one and share their spaces.
    pub fn new(envs: Vec<Box<dyn Env>>) -> anyhow::Result<Self> {
        let Some(first) = envs.first() else {
            anyhow::bail!("a pool needs at least one environment");
        };
        for e in &envs[1..] {
            anyhow::ensure!(
                e.observation_space() == first.observation_space()
                    && e.action_space() == first.action_space(),
                "`{}` and `{}` have different spaces and cannot share a pool",
                e.id(),
                first.id()
            );
        }
        Ok(SerialPool { envs })
    }

    fn env(&mut self, i: usize) -> anyhow::Result<&mut Box<dyn Env>> {
        let n = self.envs.len();
        self.envs
            .get_mut(i)
            .ok_or_else(|| anyhow::anyhow!("environment index {i} is out of range for {n}"))
    }
}

impl EnvPool for SerialPool {
    fn id(&self) -> &str {
        self.envs[0].id()
    }

    fn len(&self) -> usize {
        self.envs.len()
    }

    fn observation_space(&self) -> ObservationSpace {
        self.envs[0].observation_space()
    }

    fn action_space(&self) -> ActionSpace {
        self.envs[0].action_space()
    }

    fn reset(&mut self, which: &[(usize, u64)]) -> anyhow::Result<Vec<Observation>> {
        which
            .iter()
            .map(|&(i, seed)| Ok(self.env(i)?.reset(Some(seed))?))
            .collect()
    }

    fn step(&mut self, actions: &[(usize, Action)]) -> anyhow::Result<Vec<Step>> {
        actions
            .iter()
            .map(|&(i, a)| Ok(self.env(i)?.step(a)?))
            .collect()
    }

    fn aux(&self, i: usize) -> Option<Vec<u8>> {
        self.envs.get(i).and_then(|e| e.aux())
    }
}

/// Why an [`EnvFactory`] could not build a pool, and so how the run reports it.
#[derive(Debug, thiserror::Error)]
pub enum MakePoolError {
    /// Something the user must fix before the task can be made: an unknown id, a missing
    /// Python package or ROM, a bad setting. The run reports it as a usage error (exit code 2)
    /// with the hint.
    #[error("{message}\nhint: {hint}")]
    Setup { message: String, hint: String },
    /// The environments could not start: a worker process that could not start or died, a
    /// pool that refused them. The run fails (exit code 1) with the whole cause chain.
    #[error(transparent)]
    Failed(#[from] anyhow::Error),
}

/// Builds the pools a run needs: one of `train.envs` environments for training, one of a
/// single environment for evaluation.
///
/// Any environment constructor `Fn(task, seed) -> anyhow::Result<Box<dyn Env>>` is a
/// factory; its pools are [`SerialPool`]s and its errors [`MakePoolError::Failed`]. A caller
/// with a faster way to step several environments of a task (worker processes stepped
/// concurrently), or that knows which of its errors are the user's to fix, implements this
/// trait itself.
pub trait EnvFactory {
    /// `seeds.len()` environments of `task`, environment `i` built with `seeds[i]`.
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, MakePoolError>;
}

impl<F> EnvFactory for F
where
    F: Fn(&str, u64) -> anyhow::Result<Box<dyn Env>>,
{
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, MakePoolError> {
        let envs = seeds
            .iter()
            .map(|&seed| self(task, seed))
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Box::new(SerialPool::new(envs)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_env::EnvError;
    use maps_env::ObsKind;

    /// Counts its steps; the observation is the count, the seed of the last reset its base.
    struct Counter {
        base: u8,
        t: u8,
    }

    impl Env for Counter {
        fn id(&self) -> &str {
            "counter"
        }
        fn observation_space(&self) -> ObservationSpace {
            ObservationSpace {
                kind: ObsKind::Symbolic,
                shape: [1, 1, 1],
                high: 255,
            }
        }
        fn action_space(&self) -> ActionSpace {
            ActionSpace { n: 2 }
        }
        fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
            self.base = seed.unwrap_or(0) as u8;
            self.t = 0;
            Ok(Observation::new(
                ObsKind::Symbolic,
                [1, 1, 1],
                vec![self.base],
            ))
        }
        fn step(&mut self, action: Action) -> Result<Step, EnvError> {
            if action >= 2 {
                return Err(EnvError::InvalidAction { action, n: 2 });
            }
            self.t += 1;
            Ok(Step {
                obs: Observation::new(ObsKind::Symbolic, [1, 1, 1], vec![self.base + self.t]),
                reward: action as f64,
                terminated: false,
                truncated: self.t >= 3,
            })
        }
    }

    fn make(_task: &str, seed: u64) -> anyhow::Result<Box<dyn Env>> {
        Ok(Box::new(Counter {
            base: seed as u8,
            t: 0,
        }))
    }

    #[test]
    fn a_constructor_builds_serial_pools_that_address_environments_by_index() {
        let mut pool = make.make_pool("counter", &[0, 0, 0]).unwrap();
        assert_eq!(
            (pool.id(), pool.len(), pool.action_space().n),
            ("counter", 3, 2)
        );
        let first = pool.reset(&[(2, 20), (0, 10)]).unwrap();
        assert_eq!((first[0].data[0], first[1].data[0]), (20, 10));
        let steps = pool.step(&[(0, 1), (2, 0)]).unwrap();
        assert_eq!((steps[0].obs.data[0], steps[0].reward), (11, 1.0));
        assert_eq!((steps[1].obs.data[0], steps[1].reward), (21, 0.0));
        // Failures are errors: a bad action, an index out of range.
        assert!(pool.step(&[(0, 5)]).is_err());
        assert!(pool.step(&[(3, 0)]).is_err());
        assert!(pool.reset(&[(3, 0)]).is_err());
        assert!(make.make_pool("counter", &[]).is_err());
    }
}
