//! The Gymnasium-shaped environment interface.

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
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum EnvError {
    #[error("action {action} is out of range for this environment's {n} actions\nhint: valid actions are 0..={max}", max = .n.saturating_sub(1))]
    InvalidAction { action: Action, n: usize },
    #[error("step called before reset\nhint: call reset() once before stepping")]
    NotReset,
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
    /// Starts a new episode and returns its first observation.
    fn reset(&mut self, seed: Option<u64>) -> Observation;
    /// Applies one action.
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
    fn reset(&mut self, seed: Option<u64>) -> Observation {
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
