//! One sampled sequence: what the MAPS batch builder augments before stacking.

use maps_env::ObsKind;

/// `length` consecutive steps of one stream of one task, with the same step conventions as
/// [`crate::SequenceBatch`] (DreamerV2's: `action[t]` led to `obs[t]`, `reward[t]` was received
/// on arriving there, both 0 when `is_first[t]`).
///
/// `aux` holds the environment's per-step auxiliary record (see `maps_env::Env::aux`), `aux_len`
/// bytes a step, or nothing when the replay stores none (`aux_len == 0`).
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    pub length: usize,
    pub obs_kind: ObsKind,
    pub obs_shape: [usize; 3],
    /// `[length, obs_len]` u8.
    pub obs: Vec<u8>,
    /// `[length]` discrete action indices.
    pub action: Vec<u32>,
    /// `[length]` raw rewards.
    pub reward: Vec<f32>,
    pub is_first: Vec<bool>,
    pub is_last: Vec<bool>,
    pub is_terminal: Vec<bool>,
    /// The task the sequence was sampled from (index into the replay's task list).
    pub task: u16,
    /// Bytes of auxiliary data per step (0 = none).
    pub aux_len: usize,
    /// `[length, aux_len]` u8.
    pub aux: Vec<u8>,
}

impl Sequence {
    /// An all-zero sequence of the given shape (a reusable buffer for sampling into).
    pub fn zeros(length: usize, obs_kind: ObsKind, obs_shape: [usize; 3], aux_len: usize) -> Self {
        let obs_len: usize = obs_shape.iter().product();
        Sequence {
            length,
            obs_kind,
            obs_shape,
            obs: vec![0; length * obs_len],
            action: vec![0; length],
            reward: vec![0.0; length],
            is_first: vec![false; length],
            is_last: vec![false; length],
            is_terminal: vec![false; length],
            task: 0,
            aux_len,
            aux: vec![0; length * aux_len],
        }
    }

    /// Resizes every array for `length` steps of this shape, keeping the allocations.
    pub fn resize(
        &mut self,
        length: usize,
        obs_kind: ObsKind,
        obs_shape: [usize; 3],
        aux_len: usize,
    ) {
        let obs_len: usize = obs_shape.iter().product();
        self.length = length;
        self.obs_kind = obs_kind;
        self.obs_shape = obs_shape;
        self.aux_len = aux_len;
        self.obs.resize(length * obs_len, 0);
        self.action.resize(length, 0);
        self.reward.resize(length, 0.0);
        self.is_first.resize(length, false);
        self.is_last.resize(length, false);
        self.is_terminal.resize(length, false);
        self.aux.resize(length * aux_len, 0);
    }

    /// Number of bytes in one observation.
    pub fn obs_len(&self) -> usize {
        self.obs_shape.iter().product()
    }

    /// The observation of step `t`.
    pub fn obs_at(&self, t: usize) -> &[u8] {
        let n = self.obs_len();
        &self.obs[t * n..(t + 1) * n]
    }

    /// The observation of step `t`, mutably.
    pub fn obs_at_mut(&mut self, t: usize) -> &mut [u8] {
        let n = self.obs_len();
        &mut self.obs[t * n..(t + 1) * n]
    }

    /// The auxiliary record of step `t`, if the replay stores them.
    pub fn aux_at(&self, t: usize) -> Option<&[u8]> {
        (self.aux_len > 0).then(|| &self.aux[t * self.aux_len..(t + 1) * self.aux_len])
    }
}
