//! The environments of a run, stepped together: the [`EnvPool`] trait, the [`SerialPool`]
//! of in-process environments, and the [`EnvFactory`] that builds pools for the loop.
//!
//! Native environments step in microseconds, so a pool of them steps one after another. A
//! Gymnasium pool (maps-cli builds one over `maps_gym::VecEnv`) sends every action to its
//! worker processes before reading any reply, so the emulators run in parallel. The loop only
//! sees this trait, so both are driven by the same code, including resume.

use maps_env::{Action, ActionSpace, Env, EnvError, Observation, ObservationSpace, Step};
use maps_error::{Diagnostic, DynError, ExitClass};

/// `len()` environments of one task, addressed by index.
///
/// Every call names the environments it concerns, `(index, …)` with distinct indices below
/// `len()`, so that a pool can serve them all at once and the caller can reset just the
/// environments whose episodes ended. There is no auto-reset: an environment whose episode
/// ended must be reset before its next step. Failures (a worker process that died) are errors
/// ([`PoolError`]), never panics.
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
    fn reset(&mut self, which: &[(usize, u64)]) -> Result<Vec<Observation>, PoolError>;

    /// Applies action `a` to environment `i` for each `(i, a)`; returns the steps in the same
    /// order.
    fn step(&mut self, actions: &[(usize, Action)]) -> Result<Vec<Step>, PoolError>;

    /// The auxiliary record of environment `i`'s current state ([`Env::aux`]: a grid world's
    /// [`maps_env::grid_aux::GridAux`]), which the replay stores beside the observation so
    /// that sequence-form augmentations can redraw it. `None` for environments without one.
    fn aux(&self, _i: usize) -> Option<Vec<u8>> {
        None
    }
}

/// Why a pool call, or building a pool, failed.
#[derive(Debug, thiserror::Error)]
pub enum PoolError {
    /// An environment refused the call or broke (a worker process that died:
    /// [`EnvError::Failed`], with its cause, stderr tail and hint).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// A call named an environment the pool does not have.
    #[error("environment index {index} is out of range for a pool of {len}")]
    Index { index: usize, len: usize },
    /// A pool answered with another number of results than the call had entries.
    #[error("the pool returned {got} results for {expected} environments")]
    Count { got: usize, expected: usize },
    /// A pool of no environments.
    #[error("a pool needs at least one environment")]
    Empty,
    /// Environments whose spaces differ.
    #[error("`{a}` and `{b}` have different spaces and cannot share a pool")]
    Spaces { a: String, b: String },
}

/// A pool that fails is a failure of the run (exit code 1); an environment's error keeps its
/// hint.
impl Diagnostic for PoolError {
    fn hint(&self) -> Option<String> {
        match self {
            PoolError::Env(e) => e.hint(),
            PoolError::Spaces { .. } => {
                Some("the environments of one pool must be of one task".into())
            }
            PoolError::Index { .. } | PoolError::Count { .. } | PoolError::Empty => None,
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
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
    pub fn new(envs: Vec<Box<dyn Env>>) -> Result<Self, PoolError> {
        let Some(first) = envs.first() else {
            return Err(PoolError::Empty);
        };
        for e in &envs[1..] {
            if e.observation_space() != first.observation_space()
                || e.action_space() != first.action_space()
            {
                return Err(PoolError::Spaces {
                    a: e.id().to_string(),
                    b: first.id().to_string(),
                });
            }
        }
        Ok(SerialPool { envs })
    }

    fn env(&mut self, index: usize) -> Result<&mut Box<dyn Env>, PoolError> {
        let len = self.envs.len();
        self.envs
            .get_mut(index)
            .ok_or(PoolError::Index { index, len })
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

    fn reset(&mut self, which: &[(usize, u64)]) -> Result<Vec<Observation>, PoolError> {
        which
            .iter()
            .map(|&(i, seed)| Ok(self.env(i)?.reset(Some(seed))?))
            .collect()
    }

    fn step(&mut self, actions: &[(usize, Action)]) -> Result<Vec<Step>, PoolError> {
        actions
            .iter()
            .map(|&(i, a)| Ok(self.env(i)?.step(a)?))
            .collect()
    }

    fn aux(&self, i: usize) -> Option<Vec<u8>> {
        self.envs.get(i).and_then(|e| e.aux())
    }
}

/// Builds the pools a run needs: one of `train.envs` environments for training, one of a
/// single environment for evaluation.
///
/// Any environment constructor `Fn(task, seed) -> Result<Box<dyn Env>, E>` with a library
/// error `E` is a factory (e.g. [`maps_env::registry::make`]); its pools are [`SerialPool`]s.
/// A caller with a faster way to step several environments of a task (worker processes
/// stepped concurrently) implements this trait itself.
///
/// The error is the factory's own, kept whole behind [`DynError`]: its class says how the run
/// reports it (an unknown id or a missing package is the user's to fix, exit code 2; a worker
/// that died while starting a failure, exit code 1), its hint what to do.
pub trait EnvFactory {
    /// `seeds.len()` environments of `task`, environment `i` built with `seeds[i]`.
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, DynError>;
}

impl<F, E> EnvFactory for F
where
    F: Fn(&str, u64) -> Result<Box<dyn Env>, E>,
    E: Diagnostic + Send + Sync + 'static,
{
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, DynError> {
        let envs = seeds
            .iter()
            .map(|&seed| self(task, seed))
            .collect::<Result<Vec<_>, E>>()
            .map_err(DynError::new)?;
        Ok(Box::new(SerialPool::new(envs).map_err(DynError::new)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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

    fn make(_task: &str, seed: u64) -> Result<Box<dyn Env>, EnvError> {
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
        assert!(matches!(
            pool.step(&[(0, 5)]),
            Err(PoolError::Env(EnvError::InvalidAction { action: 5, n: 2 }))
        ));
        assert!(matches!(
            pool.step(&[(3, 0)]),
            Err(PoolError::Index { index: 3, len: 3 })
        ));
        assert!(pool.reset(&[(3, 0)]).is_err());
        let e = make.make_pool("counter", &[]).err().unwrap();
        assert!(matches!(e.downcast_ref(), Some(PoolError::Empty)), "{e}");
        assert_eq!(e.exit_class(), ExitClass::Failure);
    }
}
