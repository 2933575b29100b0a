//! Named clocks of the training loop (`should_train`, `should_eval`, ...), as dreamerv3's
//! `embodied.when.Every`.

use serde::{Deserialize, Serialize};

/// Fires every `every` counts of whatever the loop counts in: agent steps in training, updates
/// in pre-training (its log, save and evaluation clocks are fed the update count). Its state is
/// part of the checkpoint, so a resumed run fires exactly where an uninterrupted one would.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Every {
    every: u64,
    next: u64,
    catch_up: bool,
}

impl Every {
    /// A clock that fires first at count `first`, then every `every` counts; `every == 0`
    /// never fires.
    ///
    /// With `catch_up`, a call that finds the count past several firing points fires once and
    /// owes the rest to the following calls (the update ratio stays exact when several
    /// environments advance the step by more than one). Without it the missed points are
    /// skipped (an evaluation is not repeated back to back).
    pub fn new(every: u64, first: u64, catch_up: bool) -> Self {
        Every {
            every,
            next: first,
            catch_up,
        }
    }

    /// True when the clock fires at `step` (a step or an update count, as above).
    pub fn fire(&mut self, step: u64) -> bool {
        if self.every == 0 || step < self.next {
            return false;
        }
        self.next = if self.catch_up {
            self.next + self.every
        } else {
            (step / self.every + 1) * self.every
        };
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fired(clock: &mut Every, steps: impl Iterator<Item = u64>) -> Vec<u64> {
        steps.filter(|&s| clock.fire(s)).collect()
    }

    #[test]
    fn fires_on_schedule() {
        assert_eq!(
            fired(&mut Every::new(10, 0, false), 0..35),
            vec![0, 10, 20, 30]
        );
        assert_eq!(
            fired(&mut Every::new(10, 15, true), 0..40),
            vec![15, 25, 35]
        );
        assert!(fired(&mut Every::new(0, 0, false), 0..35).is_empty());
    }

    #[test]
    fn catch_up_keeps_the_rate_and_skip_does_not_repeat() {
        // Steps advance by 4 (four environments); a clock every 3 fires 4 times in 12 steps.
        let mut c = Every::new(3, 3, true);
        assert_eq!(fired(&mut c, (4..=16).step_by(4)).len(), 4);
        let mut c = Every::new(3, 0, false);
        assert_eq!(fired(&mut c, (0..=12).step_by(4)), vec![0, 4, 8, 12]);
    }
}
