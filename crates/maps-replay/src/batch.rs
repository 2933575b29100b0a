//! The batch of sequences that the world model trains on.

use maps_env::ObsKind;

/// `batch × length` steps, every array flattened batch-major then time
/// (element `(b, t)` of a per-step array is at `b * length + t`).
///
/// Step conventions (DreamerV2's): step `t` holds observation `obs[t]`, the action that led to
/// it (`action[t]`, meaningless and 0 when `is_first[t]`), the reward received on arriving at it
/// (`reward[t]`, 0 when `is_first[t]`), and whether it is terminal (`is_terminal[t]`, only true
/// for termination, never for truncation). Sequences may cross episode boundaries: `is_first`
/// marks where a new episode starts inside a sequence, and the model resets its state there.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceBatch {
    pub batch: usize,
    pub length: usize,
    pub obs_kind: ObsKind,
    /// Shape of one observation (see [`ObsKind`] for the layout).
    pub obs_shape: [usize; 3],
    /// `[batch, length, obs_len]` u8.
    pub obs: Vec<u8>,
    /// `[batch, length]` discrete action indices.
    pub action: Vec<u32>,
    /// `[batch, length]` raw (unclipped) rewards.
    pub reward: Vec<f32>,
    pub is_first: Vec<bool>,
    pub is_last: Vec<bool>,
    pub is_terminal: Vec<bool>,
    /// `[batch]` the task each sequence was sampled from (index into the replay's task list).
    pub task: Vec<u16>,
}

impl SequenceBatch {
    /// Number of bytes in one observation.
    pub fn obs_len(&self) -> usize {
        self.obs_shape.iter().product()
    }

    /// Number of steps in the batch (`batch * length`).
    pub fn steps(&self) -> usize {
        self.batch * self.length
    }
}
