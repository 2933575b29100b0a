//! What one environment step hands to the replay.

use maps_env::{Action, Step};

/// One step to store, borrowed from the caller (the replay copies the bytes).
///
/// Conventions are DreamerV2's (see [`crate::SequenceBatch`]): the first step of an episode
/// carries the reset observation with `is_first`, action 0 and reward 0; later steps carry the
/// action that led to `obs` and the reward received on arriving there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRecord<'a> {
    pub obs: &'a [u8],
    pub action: u32,
    pub reward: f32,
    pub is_first: bool,
    /// The episode ended here, by termination or truncation.
    pub is_last: bool,
    /// The episode reached a terminal state here (never set for truncation).
    pub is_terminal: bool,
    /// The environment's auxiliary record for this step (`maps_env::Env::aux`).
    pub aux: Option<&'a [u8]>,
}

impl<'a> StepRecord<'a> {
    /// The first step of an episode: the observation `reset` returned.
    pub fn first(obs: &'a [u8], aux: Option<&'a [u8]>) -> Self {
        StepRecord {
            obs,
            action: 0,
            reward: 0.0,
            is_first: true,
            is_last: false,
            is_terminal: false,
            aux,
        }
    }

    /// A later step: `action` was taken and `step` came back.
    pub fn from_step(action: Action, step: &'a Step, aux: Option<&'a [u8]>) -> Self {
        StepRecord {
            obs: &step.obs.data,
            action: action as u32,
            reward: step.reward as f32,
            is_first: false,
            is_last: step.done(),
            is_terminal: step.terminated,
            aux,
        }
    }
}
