//! Random-input fuzzing of one environment: many random calls, including the ones a careless
//! caller makes (out-of-range actions, steps past an episode's end, resets in the middle of
//! an episode, resets with new seeds), each checked against the [`Env`] contract.
//!
//! The conformance check ([`crate::conformance`]) runs a few whole episodes of valid actions
//! and compares environments; the fuzz runs as many steps as it is given, with the calls
//! drawn at random, and checks on every call:
//!
//! - a step before the first reset is refused with [`EnvError::NotReset`];
//! - every observation has the observation space's kind and shape and lies within its bounds;
//! - every reward is finite;
//! - an out-of-range action (`n`, `n + k`, `usize::MAX`) is refused with exactly
//!   [`EnvError::InvalidAction`] and leaves no trace: a twin built with the same seed, which
//!   receives every call except the refused ones, gives the same observations, rewards and
//!   flags throughout;
//! - episodes end (terminated or truncated) within `limit` steps, and a step past the end is
//!   either carried out (MiniGrid's behaviour) or refused with [`EnvError::NotReset`]
//!   (Gymnasium's `OrderEnforcing` after the end);
//! - the auxiliary record ([`Env::aux`]) keeps one length.
//!
//! A panic anywhere is a failure of the caller's test. An environment that fails
//! ([`EnvError::Failed`]) fails the fuzz with its error.

use maps_error::{Diagnostic, ExitClass};

use crate::env::{Action, Env, EnvError, Step};
use crate::observation::Observation;
use crate::seed::Rng;

/// What one fuzz run did, for the caller's assertions and logs.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FuzzReport {
    /// Valid steps carried out (including steps past an episode's end).
    pub steps: u64,
    /// Out-of-range actions sent (all refused).
    pub invalid_actions: u64,
    /// Resets: after an episode's end, in the middle of one, with and without a seed.
    pub resets: u64,
    /// Episodes that ended with `terminated`.
    pub terminated: u64,
    /// Episodes that ended with `truncated` (and not `terminated`).
    pub truncated: u64,
    /// Steps past an episode's end that the environment refused with `NotReset`.
    pub refused_after_end: u64,
    /// The episode lengths at which episodes were truncated, sorted, without repeats (one
    /// value for an environment with a fixed time limit).
    pub truncation_lengths: Vec<u64>,
}

impl FuzzReport {
    /// Every step call: carried out, refused as out of range, refused past an episode's end.
    pub fn step_calls(&self) -> u64 {
        self.steps + self.invalid_actions + self.refused_after_end
    }

    /// Adds another run's counts (the truncation lengths are merged).
    pub fn add(&mut self, other: &FuzzReport) {
        self.steps += other.steps;
        self.invalid_actions += other.invalid_actions;
        self.resets += other.resets;
        self.terminated += other.terminated;
        self.truncated += other.truncated;
        self.refused_after_end += other.refused_after_end;
        for &l in &other.truncation_lengths {
            self.truncated_at(l);
        }
    }

    /// Records a truncation at episode length `l`.
    fn truncated_at(&mut self, l: u64) {
        if let Err(at) = self.truncation_lengths.binary_search(&l) {
            self.truncation_lengths.insert(at, l);
        }
    }
}

/// A broken promise found by [`fuzz`]; `call` is the index of the call that broke it.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum FuzzError {
    #[error("{id}: call {call}: a step before the first reset was not refused with NotReset (got {got})")]
    StepBeforeReset { id: String, call: u64, got: String },
    #[error("{id}: call {call}: {what} observation (kind {kind:?}, shape {shape:?}) is outside the observation space (kind {space_kind:?}, shape {space_shape:?}, high {high})")]
    ObsOutsideSpace {
        id: String,
        call: u64,
        what: &'static str,
        kind: crate::ObsKind,
        shape: [usize; 3],
        space_kind: crate::ObsKind,
        space_shape: [usize; 3],
        high: u8,
    },
    #[error("{id}: call {call}: reward {reward} is not finite")]
    NonFiniteReward { id: String, call: u64, reward: f64 },
    #[error("{id}: call {call}: out-of-range action {action} of {n} was not refused with InvalidAction (got {got})")]
    InvalidActionAccepted {
        id: String,
        call: u64,
        action: Action,
        n: usize,
        got: String,
    },
    #[error("{id}: call {call}: a valid step was refused: {error}")]
    StepRefused {
        id: String,
        call: u64,
        error: Box<EnvError>,
    },
    #[error("{id}: call {call}: {what} failed: {error}")]
    Failed {
        id: String,
        call: u64,
        what: &'static str,
        error: Box<EnvError>,
    },
    #[error("{id}: call {call}: the twin that never saw the refused calls diverged ({what})")]
    Diverged { id: String, call: u64, what: String },
    #[error("{id}: call {call}: the episode did not end within {limit} steps")]
    NeverEnds { id: String, call: u64, limit: u64 },
    #[error(
        "{id}: call {call}: the auxiliary record changed length from {before} to {after} bytes"
    )]
    AuxLength {
        id: String,
        call: u64,
        before: usize,
        after: usize,
    },
    #[error("{id}: the action space is empty")]
    NoActions { id: String },
}

/// A broken promise is a failure (exit code 1); an environment that failed keeps its hint.
impl Diagnostic for FuzzError {
    fn hint(&self) -> Option<String> {
        match self {
            FuzzError::StepRefused { error, .. } | FuzzError::Failed { error, .. } => error.hint(),
            _ => None,
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
    }
}

/// How often each kind of call is made, in calls per 10 000.
const OUT_OF_RANGE: u64 = 500;
/// A reset in the middle of an episode: rare, so that even the 2 560-step episodes of
/// DoorKey-16x16 often reach their time limit.
const MID_RESET: u64 = 5;
/// After an episode's end: another step instead of a reset.
const STEP_PAST_END: u64 = 1_000;

/// Fuzzes environments built by `make(seed)` with `steps` random step calls (valid actions,
/// out-of-range actions, steps past an episode's end) and the resets between them, drawn
/// from `seed`; episodes must end within `limit` steps. Two environments are built: the one
/// fuzzed and its twin (see the module docs).
pub fn fuzz(
    make: &dyn Fn(u64) -> Box<dyn Env>,
    seed: u64,
    steps: u64,
    limit: u64,
) -> Result<FuzzReport, FuzzError> {
    let mut env = make(seed);
    let mut twin = make(seed);
    let id = env.id().to_string();
    let space = env.observation_space();
    let n = env.action_space().n;
    if n == 0 {
        return Err(FuzzError::NoActions { id });
    }
    let mut rng = Rng::new(seed ^ 0x5EED_F022);
    let mut report = FuzzReport::default();
    let mut call = 0u64;
    let in_space = |what, obs: &Observation, call| {
        if space.contains(obs) {
            Ok(())
        } else {
            Err(FuzzError::ObsOutsideSpace {
                id: id.clone(),
                call,
                what,
                kind: obs.kind,
                shape: obs.shape,
                space_kind: space.kind,
                space_shape: space.shape,
                high: space.high,
            })
        }
    };
    let failed = |what, call, error: EnvError| FuzzError::Failed {
        id: id.clone(),
        call,
        what,
        error: Box::new(error),
    };

    // Gymnasium's OrderEnforcing: no step before the first reset (the twin gets none).
    match env.step(0) {
        Err(EnvError::NotReset) => {}
        Err(error @ EnvError::Failed { .. }) => {
            return Err(failed("step before reset", call, error))
        }
        other => {
            return Err(FuzzError::StepBeforeReset {
                id,
                call,
                got: format!("{other:?}"),
            })
        }
    }

    let mut aux_len: Option<usize> = None;
    let mut episode_len = 0u64;
    let mut ended = true; // no episode is running before the first reset
    let mut tried_past_end = false;
    while report.step_calls() < steps {
        call += 1;
        let roll = rng.below(10_000);
        let reset = if ended {
            // The first episode end is always followed by a step (which may be refused);
            // later ones at the STEP_PAST_END rate.
            report.resets == 0 || (tried_past_end && rng.below(10_000) >= STEP_PAST_END)
        } else {
            roll < MID_RESET
        };
        if reset {
            let seed = match rng.below(3) {
                0 => Some(rng.next_u64()),
                _ => None,
            };
            let obs = env.reset(seed).map_err(|e| failed("reset", call, e))?;
            let twin_obs = twin
                .reset(seed)
                .map_err(|e| failed("the twin's reset", call, e))?;
            in_space("reset", &obs, call)?;
            if obs != twin_obs {
                return Err(FuzzError::Diverged {
                    id,
                    call,
                    what: format!("reset({seed:?})"),
                });
            }
            report.resets += 1;
            episode_len = 0;
            ended = false;
        } else if roll < MID_RESET + OUT_OF_RANGE {
            let action = match rng.below(3) {
                0 => n,
                1 => n + 1 + rng.below(1 << 20) as usize,
                _ => usize::MAX,
            };
            match env.step(action) {
                Err(EnvError::InvalidAction { action: a, n: m }) if a == action && m == n => {}
                Err(error @ EnvError::Failed { .. }) => return Err(failed("step", call, error)),
                other => {
                    return Err(FuzzError::InvalidActionAccepted {
                        id,
                        call,
                        action,
                        n,
                        got: format!("{:?}", other.map(|s| s.obs.shape)),
                    })
                }
            }
            report.invalid_actions += 1;
        } else {
            let action = rng.below(n as u64) as usize;
            tried_past_end |= ended && report.resets > 0;
            let (got, twin_got) = (env.step(action), twin.step(action));
            if got != twin_got {
                return Err(FuzzError::Diverged {
                    id,
                    call,
                    what: format!("step({action})"),
                });
            }
            let step: Step = match got {
                Ok(step) => step,
                // Stepping past an episode's end may be refused.
                Err(EnvError::NotReset) if ended => {
                    report.refused_after_end += 1;
                    continue;
                }
                Err(error @ EnvError::Failed { .. }) => return Err(failed("step", call, error)),
                Err(error) => {
                    let error = Box::new(error);
                    return Err(FuzzError::StepRefused { id, call, error });
                }
            };
            in_space("step", &step.obs, call)?;
            if !step.reward.is_finite() {
                return Err(FuzzError::NonFiniteReward {
                    id,
                    call,
                    reward: step.reward,
                });
            }
            report.steps += 1;
            if !ended {
                episode_len += 1;
                if step.terminated {
                    report.terminated += 1;
                } else if step.truncated {
                    report.truncated += 1;
                    report.truncated_at(episode_len);
                }
                ended = step.done();
                if !ended && episode_len >= limit {
                    return Err(FuzzError::NeverEnds { id, call, limit });
                }
            }
        }
        if let Some(aux) = env.aux() {
            match aux_len {
                Some(before) if before != aux.len() => {
                    return Err(FuzzError::AuxLength {
                        id,
                        call,
                        before,
                        after: aux.len(),
                    })
                }
                _ => aux_len = Some(aux.len()),
            }
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::space::{ActionSpace, ObservationSpace};
    use crate::ObsKind;

    /// A counter that breaks one promise, chosen by `flaw`.
    struct Flawed {
        flaw: u8,
        t: u8,
        started: bool,
    }

    impl Env for Flawed {
        fn id(&self) -> &str {
            "flawed"
        }
        fn observation_space(&self) -> ObservationSpace {
            ObservationSpace {
                kind: ObsKind::Symbolic,
                shape: [1, 1, 1],
                high: 9,
            }
        }
        fn action_space(&self) -> ActionSpace {
            ActionSpace { n: 2 }
        }
        fn reset(&mut self, _seed: Option<u64>) -> Result<Observation, EnvError> {
            self.t = 0;
            self.started = true;
            Ok(Observation::new(ObsKind::Symbolic, [1, 1, 1], vec![0]))
        }
        fn step(&mut self, action: Action) -> Result<Step, EnvError> {
            if !self.started {
                return Err(EnvError::NotReset);
            }
            // Flaw 1: accepts out-of-range actions. Flaw 2: they count as steps.
            if action >= 2 && self.flaw != 1 {
                if self.flaw == 2 {
                    self.t += 1;
                }
                return Err(EnvError::InvalidAction { action, n: 2 });
            }
            self.t += 1;
            // Flaw 3: observations above `high`. Flaw 4: never ends.
            let v = if self.flaw == 3 { 10 } else { self.t.min(9) };
            Ok(Step {
                obs: Observation::new(ObsKind::Symbolic, [1, 1, 1], vec![v]),
                reward: 1.0,
                terminated: false,
                truncated: self.flaw != 4 && self.t >= 5,
            })
        }
    }

    fn run(flaw: u8) -> Result<FuzzReport, FuzzError> {
        fuzz(
            &|_| {
                Box::new(Flawed {
                    flaw,
                    t: 0,
                    started: false,
                })
            },
            1,
            5_000,
            100,
        )
    }

    #[test]
    fn a_sound_environment_passes_and_every_kind_of_call_is_made() {
        let r = run(0).unwrap();
        assert_eq!(r.step_calls(), 5_000);
        assert!(
            r.invalid_actions > 150 && r.resets > 500 && r.truncated > 500,
            "{r:?}"
        );
        assert_eq!(r.truncation_lengths, [5]);
    }

    #[test]
    fn each_flaw_is_found() {
        assert!(matches!(
            run(1),
            Err(FuzzError::InvalidActionAccepted { .. })
        ));
        assert!(matches!(run(2), Err(FuzzError::Diverged { .. })));
        assert!(matches!(
            run(3),
            Err(FuzzError::ObsOutsideSpace { what: "step", .. })
        ));
        assert!(matches!(
            run(4),
            Err(FuzzError::NeverEnds { limit: 100, .. })
        ));
    }
}
