//! Observation and action spaces.

use crate::observation::{ObsKind, Observation};

/// A box of u8 values `0..=high` with a fixed shape and layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObservationSpace {
    pub kind: ObsKind,
    pub shape: [usize; 3],
    /// Largest value any element may take (255 for images; MiniGrid's symbolic space says 255 too).
    pub high: u8,
}

impl ObservationSpace {
    /// Number of bytes in one observation.
    pub fn len(&self) -> usize {
        self.shape[0] * self.shape[1] * self.shape[2]
    }

    /// True when the space holds no bytes at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when `obs` has this space's kind and shape and every value is within `0..=high`.
    pub fn contains(&self, obs: &Observation) -> bool {
        obs.kind == self.kind
            && obs.shape == self.shape
            && obs.data.len() == self.len()
            && obs.data.iter().all(|&v| v <= self.high)
    }
}

/// A discrete action space `0..n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActionSpace {
    pub n: usize,
}

impl ActionSpace {
    pub fn contains(&self, action: usize) -> bool {
        action < self.n
    }
}
