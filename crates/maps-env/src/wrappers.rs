//! Environment wrappers: behaviour layered over any [`Env`].

use crate::env::{Action, Env, EnvError, Step};
use crate::observation::Observation;
use crate::space::{ActionSpace, ObservationSpace};

/// Checks actions before they reach the environment and refuses to step before the first
/// reset, like Gymnasium's `OrderEnforcing` plus an action-space check.
pub struct Checked<E> {
    inner: E,
    has_reset: bool,
}

impl<E: Env> Checked<E> {
    pub fn new(inner: E) -> Self {
        Checked {
            inner,
            has_reset: false,
        }
    }
}

impl<E: Env> Env for Checked<E> {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> ObservationSpace {
        self.inner.observation_space()
    }
    fn action_space(&self) -> ActionSpace {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        let obs = self.inner.reset(seed)?;
        self.has_reset = true;
        Ok(obs)
    }
    fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        if !self.has_reset {
            return Err(EnvError::NotReset);
        }
        let n = self.inner.action_space().n;
        if action >= n {
            return Err(EnvError::InvalidAction { action, n });
        }
        self.inner.step(action)
    }
    fn render(&mut self) -> Option<Observation> {
        self.inner.render()
    }
    fn render_text(&self) -> Option<String> {
        self.inner.render_text()
    }
    fn aux(&self) -> Option<Vec<u8>> {
        self.inner.aux()
    }
}
