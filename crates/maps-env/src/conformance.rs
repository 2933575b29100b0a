//! One conformance check, run over every registered environment: the Gymnasium contract that
//! the replay, the agent and the augmentations rely on.

use maps_error::{Diagnostic, ExitClass};

use crate::env::{Env, EnvError};
use crate::observation::Observation;
use crate::seed::Rng;

/// A broken promise of the [`Env`] contract.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ConformanceError {
    #[error("{id}: {what} observation is outside the observation space (kind {kind:?}, shape {shape:?})")]
    ObsOutsideSpace {
        id: String,
        what: &'static str,
        kind: crate::ObsKind,
        shape: [usize; 3],
    },
    #[error("{id}: reward {reward} at step {step} is not finite")]
    NonFiniteReward {
        id: String,
        step: usize,
        reward: f64,
    },
    #[error(
        "{id}: two environments built with seed {seed} diverged at episode {episode}, step {step}"
    )]
    NotDeterministic {
        id: String,
        seed: u64,
        episode: usize,
        step: usize,
    },
    #[error("{id}: reset(Some({seed})) did not reproduce the first episode of an environment built with seed {seed}")]
    ReseedDiffers { id: String, seed: u64 },
    #[error("{id}: out-of-range action {action} was accepted (expected EnvError::InvalidAction)")]
    InvalidActionAccepted { id: String, action: usize },
    #[error("{id}: episode did not end within {limit} steps")]
    NeverEnds { id: String, limit: usize },
    #[error("{id}: the action space is empty")]
    NoActions { id: String },
    #[error(
        "{id}: a step before the first reset was not refused with EnvError::NotReset (got {got})"
    )]
    StepBeforeReset { id: String, got: String },
    #[error("{id}: {what} failed: {error}")]
    Env {
        id: String,
        what: &'static str,
        error: Box<EnvError>,
    },
}

/// A broken promise is a failure (exit code 1); an environment that failed keeps its hint.
impl Diagnostic for ConformanceError {
    fn hint(&self) -> Option<String> {
        match self {
            ConformanceError::Env { error, .. } => error.hint(),
            _ => None,
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
    }
}

fn env_failed(id: &str, what: &'static str, error: EnvError) -> ConformanceError {
    ConformanceError::Env {
        id: id.to_string(),
        what,
        error: Box::new(error),
    }
}

/// One random-action trajectory: every observation and (reward bits, terminated, truncated).
type Trajectory = Vec<(Observation, u64, bool, bool)>;

fn run_episodes(
    env: &mut dyn Env,
    seed: Option<u64>,
    episodes: usize,
    action_seed: u64,
    limit: usize,
) -> Result<Vec<Trajectory>, ConformanceError> {
    let id = env.id().to_string();
    let space = env.observation_space();
    let n = env.action_space().n;
    let mut rng = Rng::new(action_seed);
    let mut out = Vec::new();
    for episode in 0..episodes {
        let obs = env
            .reset(if episode == 0 { seed } else { None })
            .map_err(|e| env_failed(&id, "reset", e))?;
        if !space.contains(&obs) {
            return Err(ConformanceError::ObsOutsideSpace {
                id,
                what: "reset",
                kind: obs.kind,
                shape: obs.shape,
            });
        }
        let mut traj = vec![(obs, 0, false, false)];
        for step in 0.. {
            if step == limit {
                return Err(ConformanceError::NeverEnds { id, limit });
            }
            let action = rng.below(n as u64) as usize;
            let s = env.step(action).map_err(|e| env_failed(&id, "step", e))?;
            if !space.contains(&s.obs) {
                return Err(ConformanceError::ObsOutsideSpace {
                    id,
                    what: "step",
                    kind: s.obs.kind,
                    shape: s.obs.shape,
                });
            }
            if !s.reward.is_finite() {
                return Err(ConformanceError::NonFiniteReward {
                    id,
                    step,
                    reward: s.reward,
                });
            }
            let done = s.done();
            traj.push((s.obs, s.reward.to_bits(), s.terminated, s.truncated));
            if done {
                break;
            }
        }
        out.push(traj);
    }
    Ok(out)
}

fn first_divergence(a: &[Trajectory], b: &[Trajectory]) -> Option<(usize, usize)> {
    for (e, (ta, tb)) in a.iter().zip(b).enumerate() {
        for s in 0..ta.len().max(tb.len()) {
            if ta.get(s) != tb.get(s) {
                return Some((e, s));
            }
        }
    }
    None
}

/// Checks the contract on environments built by `make(seed)`:
/// a step before the first reset is refused with [`EnvError::NotReset`]; observations lie in
/// the observation space; rewards are finite; an out-of-range action is refused with
/// [`EnvError::InvalidAction`]; episodes end within `limit` steps; two environments built with
/// the same seed give the same episodes (including unseeded resets, which continue the
/// stream); and `reset(Some(seed))` on a used environment reproduces the first episode of a
/// fresh one. An environment that fails ([`EnvError::Failed`]) fails the check with its error.
pub fn check(
    make: &dyn Fn(u64) -> Box<dyn Env>,
    seed: u64,
    limit: usize,
) -> Result<(), ConformanceError> {
    let mut a = make(seed);
    let id = a.id().to_string();
    let n = a.action_space().n;
    if n == 0 {
        return Err(ConformanceError::NoActions { id });
    }
    match a.step(0) {
        Err(EnvError::NotReset) => {}
        other => {
            return Err(ConformanceError::StepBeforeReset {
                id,
                got: format!("{other:?}"),
            })
        }
    }
    let first = run_episodes(a.as_mut(), None, 3, 7, limit)?;
    let mut b = make(seed);
    let second = run_episodes(b.as_mut(), None, 3, 7, limit)?;
    if let Some((episode, step)) = first_divergence(&first, &second) {
        return Err(ConformanceError::NotDeterministic {
            id,
            seed,
            episode,
            step,
        });
    }
    // `a` has run three episodes; reseeding must bring back episode one exactly.
    let again = run_episodes(a.as_mut(), Some(seed), 1, 7, limit)?;
    if first_divergence(&first[..1], &again).is_some() {
        return Err(ConformanceError::ReseedDiffers { id, seed });
    }
    a.reset(None).map_err(|e| env_failed(&id, "reset", e))?;
    match a.step(n) {
        Err(EnvError::InvalidAction { action, n: m }) if action == n && m == n => Ok(()),
        _ => Err(ConformanceError::InvalidActionAccepted { id, action: n }),
    }
}
