//! The interface between the loops and an agent (DreamerV2 in `maps-agent`).

use std::path::Path;

use maps_env::{Action, Observation};
use maps_error::DynError;
use maps_replay::SequenceBatch;
use serde::{Deserialize, Serialize};

use crate::reconstruction::Reconstruction;

/// How an agent chooses actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ActMode {
    /// Sample from the policy (exploration while collecting training data).
    Train,
    /// Take the most likely action (evaluation episodes).
    Eval,
}

/// What one update trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum UpdateKind {
    /// The world model, then the actor and critic in imagination (DreamerV2's update).
    Full,
    /// The world model only (MAPS pre-training, thesis Algorithm 4.1).
    WorldModel,
}

/// What one update reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateReport {
    /// Scalars, averaged over the updates between two metric lines as `train/<name>`.
    pub scalars: Vec<(String, f64)>,
    /// World-model loss terms of each batch row, `(name, one value per sequence)`, so that a
    /// MAPS run can report them per augmentation.
    pub per_sequence: Vec<(String, Vec<f64>)>,
}

/// A learning agent as the loops see it.
///
/// What can fail (saving, loading, Reptile's interpolation) fails with the agent's own typed
/// error behind [`DynError`] (maps-agent's `CheckpointError` or `AgentError`): the loops stay
/// free of the agent's types, and the error keeps its message, hint, exit class and causes
/// (the binary finds the concrete type with [`DynError::downcast_ref`]).
pub trait Agent {
    /// One action per environment. The agent keeps one recurrent state per (mode, env index);
    /// `is_first[i]` resets env i's state (and previous action) before observing.
    fn act(&mut self, mode: ActMode, obs: &[Observation], is_first: &[bool]) -> Vec<Action>;
    /// One update on a batch.
    fn update(&mut self, batch: &SequenceBatch, kind: UpdateKind) -> UpdateReport;
    /// Everything needed to resume exactly (weights, optimizer moments, counters, RNG states),
    /// as files written atomically into `dir`.
    fn save(&self, dir: &Path) -> Result<(), DynError>;
    /// Restores what [`Agent::save`] wrote into `dir`.
    fn load(&mut self, dir: &Path) -> Result<(), DynError>;
    /// Reptile: remembers the parameters an update of `kind` trains (θ), replacing any earlier
    /// snapshot.
    fn snapshot(&mut self, kind: UpdateKind);
    /// Reptile's outer step: with θ the snapshot and θ' the parameters now,
    /// `θ ← θ + ε (θ' − θ)`; the snapshot is then dropped. An error when there is none.
    fn interpolate(&mut self, epsilon: f64) -> Result<(), DynError>;
    /// What the world model makes of each sequence of `batch`, in order: its posterior
    /// reconstruction and its open-loop prediction from the first `context` steps
    /// ([`Reconstruction`]). It changes nothing that the agent's acting or training reads, so a
    /// run that asks is the run that does not. `None` (the default) for an agent without a
    /// world model to ask, such as the loops' fakes: the loop then draws nothing.
    fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Option<Vec<Reconstruction>> {
        let _ = (batch, context);
        None
    }
}
