//! The Gymnasium-shaped environment interface.

use maps_error::{Diagnostic, ExitClass};

use crate::observation::Observation;
use crate::space::{ActionSpace, ObservationSpace};

/// A discrete action index, `0..action_space().n`.
pub type Action = usize;

/// What one call of [`Env::step`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: Observation,
    pub reward: f64,
    /// The episode reached a terminal state of the task (only this zeroes the discount target).
    pub terminated: bool,
    /// The episode was cut short by a time limit; the state is not terminal.
    pub truncated: bool,
}

impl Step {
    /// True when the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Errors an environment reports to its caller.
///
/// [`EnvError::InvalidAction`] and [`EnvError::NotReset`] are the caller's mistakes and leave
/// the environment as it was; [`EnvError::Failed`] means the environment itself broke (its
/// worker process died, the simulator raised an exception) and cannot be used again.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum EnvError {
    #[error("action {action} is out of range for this environment's {n} actions")]
    InvalidAction { action: Action, n: usize },
    #[error("step called before reset")]
    NotReset,
    /// The environment failed: what happened, the end of its worker process's stderr when it
    /// runs in one (what a dying process printed last is usually the reason), and what to do
    /// (the hint, [`Diagnostic::hint`]).
    #[error("{cause}{}", stderr_block(.stderr_tail.as_deref()))]
    Failed {
        /// The id of the environment that failed.
        id: String,
        /// What happened, e.g. "the Python worker of `gym:ALE/Pong-v5` (pid 4242) died
        /// (signal: 9 (SIGKILL))".
        cause: String,
        /// The last lines its worker process wrote to stderr; `None` for an environment that
        /// has no worker process.
        stderr_tail: Option<String>,
        hint: String,
    },
}

impl EnvError {
    /// True when the environment broke ([`EnvError::Failed`]) rather than refused a call.
    #[cfg(test)]
    pub(crate) fn is_failure(&self) -> bool {
        matches!(self, EnvError::Failed { .. })
    }
}

/// Every environment error is a failure of the run (exit code 1): a refused call is a bug of
/// the caller, a broken environment ends the run, and the same command resumes it.
impl Diagnostic for EnvError {
    fn hint(&self) -> Option<String> {
        Some(match self {
            EnvError::InvalidAction { n, .. } => {
                format!("valid actions are 0..={}", n.saturating_sub(1))
            }
            EnvError::NotReset => "call reset() once before stepping".into(),
            EnvError::Failed { hint, .. } => hint.clone(),
        })
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
    }
}

/// How a worker process's stderr tail is shown in messages ([`EnvError::Failed`], the
/// Gymnasium bridge's errors): nothing for `None`, else on new lines under a heading, each
/// line marked with `|` so that it stands apart from the message around it.
pub fn stderr_block(tail: Option<&str>) -> String {
    match tail.map(str::trim_end) {
        None => String::new(),
        Some("") => "\nits stderr was empty".into(),
        Some(text) => {
            let mut out = String::from("\nthe end of its stderr:");
            for line in text.lines() {
                out.push_str("\n  | ");
                out.push_str(line);
            }
            out
        }
    }
}

/// An environment with Gymnasium's semantics: `reset` then `step` until `terminated` or
/// `truncated`, then `reset` again.
///
/// An environment is seeded when it is built; `reset(None)` continues its random stream, and
/// `reset(Some(seed))` reseeds it exactly as Gymnasium's `reset(seed=seed)` does.
pub trait Env: Send {
    /// The registered id this environment was made from.
    fn id(&self) -> &str;
    fn observation_space(&self) -> ObservationSpace;
    fn action_space(&self) -> ActionSpace;
    /// Starts a new episode and returns its first observation. Fails only when the
    /// environment broke ([`EnvError::Failed`]).
    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError>;
    /// Applies one action: an action outside the action space is refused with
    /// [`EnvError::InvalidAction`] and changes nothing, and a step before the first reset with
    /// [`EnvError::NotReset`].
    fn step(&mut self, action: Action) -> Result<Step, EnvError>;
    /// An RGB picture of the current state for people (PNG output, galleries), if the
    /// environment can draw itself.
    fn render(&mut self) -> Option<Observation> {
        None
    }
    /// A text picture of the current state (Gymnasium's `ansi` render mode), if any.
    fn render_text(&self) -> Option<String> {
        None
    }
    /// A small per-step record of the world state that the observation does not show, stored
    /// by the replay next to each observation so that augmentations can redraw it later (for
    /// grid worlds a [`crate::grid_aux::GridAux`]: the grid, the agent's pose and what it
    /// carries, ~200 bytes). Its length must be the same on every step of an environment.
    /// `None` (the default) for environments that have none, e.g. Atari.
    fn aux(&self) -> Option<Vec<u8>> {
        None
    }
}

impl Env for Box<dyn Env> {
    fn id(&self) -> &str {
        (**self).id()
    }
    fn observation_space(&self) -> ObservationSpace {
        (**self).observation_space()
    }
    fn action_space(&self) -> ActionSpace {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        (**self).step(action)
    }
    fn render(&mut self) -> Option<Observation> {
        (**self).render()
    }
    fn render_text(&self) -> Option<String> {
        (**self).render_text()
    }
    fn aux(&self) -> Option<Vec<u8>> {
        (**self).aux()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_prints_its_cause_and_stderr_tail_and_gives_its_hint_apart() {
        let e = EnvError::Failed {
            id: "gym:ALE/Pong-v5".into(),
            cause: "the worker died (signal: 9)".into(),
            stderr_tail: Some("A.L.E: Arcade Learning Environment\nlast words\n".into()),
            hint: "run it in Python".into(),
        };
        assert_eq!(
            e.to_string(),
            "the worker died (signal: 9)\nthe end of its stderr:\n  | A.L.E: Arcade Learning \
             Environment\n  | last words"
        );
        assert_eq!(e.hint().as_deref(), Some("run it in Python"));
        assert_eq!(e.exit_class(), ExitClass::Failure);
        assert!(e.is_failure() && !EnvError::NotReset.is_failure());
        let quiet = EnvError::Failed {
            id: "x".into(),
            cause: "gone".into(),
            stderr_tail: Some(String::new()),
            hint: "h".into(),
        };
        assert_eq!(quiet.to_string(), "gone\nits stderr was empty");
    }
}
