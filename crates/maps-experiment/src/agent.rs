//! The interface between the training loop and an agent (DreamerV2 in `maps-agent`).

use std::path::Path;

use maps_env::{Action, Observation};
use maps_replay::SequenceBatch;

/// How an agent chooses actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ActMode {
    /// Sample from the policy (exploration while collecting training data).
    Train,
    /// Take the most likely action (evaluation episodes).
    Eval,
}

/// A learning agent as the training loop sees it.
pub trait Agent {
    /// One action per environment. The agent keeps one recurrent state per (mode, env index);
    /// `is_first[i]` resets env i's state (and previous action) before observing.
    fn act(&mut self, mode: ActMode, obs: &[Observation], is_first: &[bool]) -> Vec<Action>;
    /// One update of world model and actor-critic on a batch; returns scalar metrics.
    fn train(&mut self, batch: &SequenceBatch) -> Vec<(String, f64)>;
    /// Everything needed to resume exactly (weights, optimizer moments, counters, RNG states),
    /// as safetensors written atomically into `dir`.
    fn save(&self, dir: &Path) -> anyhow::Result<()>;
    fn load(&mut self, dir: &Path) -> anyhow::Result<()>;
}
