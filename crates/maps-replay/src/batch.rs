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

    /// Sequence `i` alone, as a batch of one.
    ///
    /// # Panics
    /// When the batch has no sequence `i`.
    pub fn sequence(&self, i: usize) -> SequenceBatch {
        assert!(i < self.batch, "sequence {i} of a batch of {}", self.batch);
        let steps = i * self.length..(i + 1) * self.length;
        let n = self.obs_len();
        SequenceBatch {
            batch: 1,
            length: self.length,
            obs_kind: self.obs_kind,
            obs_shape: self.obs_shape,
            obs: self.obs[steps.start * n..steps.end * n].to_vec(),
            action: self.action[steps.clone()].to_vec(),
            reward: self.reward[steps.clone()].to_vec(),
            is_first: self.is_first[steps.clone()].to_vec(),
            is_last: self.is_last[steps.clone()].to_vec(),
            is_terminal: self.is_terminal[steps].to_vec(),
            task: vec![self.task[i]],
        }
    }
}

impl SequenceBatch {
    /// A batch of no sequences of `length` steps, to [`push`](Self::push) sequences onto.
    pub fn empty(obs_kind: ObsKind, obs_shape: [usize; 3], length: usize) -> Self {
        SequenceBatch {
            batch: 0,
            length,
            obs_kind,
            obs_shape,
            obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            is_first: Vec::new(),
            is_last: Vec::new(),
            is_terminal: Vec::new(),
            task: Vec::new(),
        }
    }

    /// Reserves room for `more` further sequences.
    pub fn reserve(&mut self, more: usize) {
        let steps = more * self.length;
        self.obs.reserve_exact(steps * self.obs_len());
        self.action.reserve_exact(steps);
        self.reward.reserve_exact(steps);
        self.is_first.reserve_exact(steps);
        self.is_last.reserve_exact(steps);
        self.is_terminal.reserve_exact(steps);
        self.task.reserve_exact(more);
    }

    /// Appends `more` zeroed sequences (to be filled in place).
    pub fn grow(&mut self, more: usize) {
        self.batch += more;
        let steps = self.batch * self.length;
        self.obs.resize(steps * self.obs_len(), 0);
        self.action.resize(steps, 0);
        self.reward.resize(steps, 0.0);
        self.is_first.resize(steps, false);
        self.is_last.resize(steps, false);
        self.is_terminal.resize(steps, false);
        self.task.resize(self.batch, 0);
    }

    /// Appends one sequence (its aux data, if any, is not part of a batch).
    ///
    /// Panics when the sequence's length or observation shape differs from the batch's.
    pub fn push(&mut self, seq: &crate::Sequence) {
        assert_eq!(
            seq.length, self.length,
            "sequence length differs from the batch's"
        );
        assert_eq!(
            seq.obs_shape, self.obs_shape,
            "observation shape differs from the batch's"
        );
        assert_eq!(
            seq.obs_kind, self.obs_kind,
            "observation kind differs from the batch's"
        );
        self.batch += 1;
        self.obs.extend_from_slice(&seq.obs);
        self.action.extend_from_slice(&seq.action);
        self.reward.extend_from_slice(&seq.reward);
        self.is_first.extend_from_slice(&seq.is_first);
        self.is_last.extend_from_slice(&seq.is_last);
        self.is_terminal.extend_from_slice(&seq.is_terminal);
        self.task.push(seq.task);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two sequences of two steps of two-byte observations: the second alone is its slice of
    /// every array.
    #[test]
    fn a_sequence_alone_is_its_slice_of_the_batch() {
        let mut batch = SequenceBatch::empty(ObsKind::Symbolic, [1, 2, 1], 2);
        batch.grow(2);
        batch.obs = (0..8).collect();
        batch.action = vec![0, 1, 2, 3];
        batch.reward = vec![0.0, 0.5, 1.0, 1.5];
        batch.is_first = vec![true, false, true, false];
        batch.is_terminal = vec![false, false, false, true];
        batch.task = vec![4, 7];
        let second = batch.sequence(1);
        assert_eq!((second.batch, second.length), (1, 2));
        assert_eq!(second.obs, [4, 5, 6, 7]);
        assert_eq!(second.action, [2, 3]);
        assert_eq!(second.reward, [1.0, 1.5]);
        assert_eq!(second.is_first, [true, false]);
        assert_eq!(second.is_terminal, [false, true]);
        assert_eq!(second.is_last, [false, false]);
        assert_eq!(second.task, [7]);
        assert_eq!(batch.sequence(0).obs, [0, 1, 2, 3]);
    }
}
