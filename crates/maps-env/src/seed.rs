//! The project's one seed and hash module: SplitMix64's mix, FNV-1a, the rule that derives
//! every generator from (run seed, purpose, index), the list of purposes, and the small
//! seedable generator that replay sampling, augmentations, the loops and the checks draw from.
//! (maps-eval keeps a generator of its own: it depends on no other maps crate.)
//!
//! SplitMix64 (Steele, Lea and Flood 2014): one 64-bit state, a Weyl increment and a strong
//! output mix. It passes BigCrush, costs a few cycles a draw, and — the property this project
//! needs most — any `(seed, purpose, index)` triple maps to an independent-looking stream, so
//! every consumer derives its own generator instead of sharing one.

/// The Weyl increment of SplitMix64 (the golden ratio in 64-bit fixed point).
pub const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function: a bijective 64-bit mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a (64-bit) of bytes: purpose names, and the observation fingerprints that check a
/// replayed episode came back to its saved state.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// FNV-1a of a purpose string, so derived seeds can be named rather than numbered.
pub fn hash_str(s: &str) -> u64 {
    fnv1a(s.as_bytes())
}

/// The purposes of the run-level random streams, each derived with [`derive_seed`] from the
/// run seed and an index. (An augmentation draws its per-step values from its own per-sequence
/// seed, with purposes local to it.)
pub mod purpose {
    /// Seeds of a run's training environments (`-K` appended for the run's task K > 0).
    pub const MAKE_TRAIN_ENV: &str = "make-train-env";
    /// Seeds of a run's evaluation environment (`-K` for task K > 0).
    pub const MAKE_EVAL_ENV: &str = "make-eval-env";
    /// Episode `e` of training environment `W`: `train-env-W` (`train-env-K-W` for task K > 0).
    pub const TRAIN_ENV: &str = "train-env";
    /// Evaluation episode `i` (`eval-env-K` for task K > 0).
    pub const EVAL_ENV: &str = "eval-env";
    /// The random policy's actions at step `s` of the prefill.
    pub const PREFILL_ACTION: &str = "prefill-action";
    /// Replay batch `k` of DreamerV2 training.
    pub const REPLAY_SAMPLE: &str = "replay-sample";
    /// The replay sequences of the open-loop image at step `k` (TensorBoard's
    /// `train/openl_image`).
    pub const OPEN_LOOP_SAMPLE: &str = "open-loop-sample";
    /// MAPS batch `k`; sequence `b` of a batch draws from (batch seed, [`SEQUENCE`], b).
    pub const MAPS_BATCH: &str = "maps-batch";
    /// One sequence of a MAPS batch.
    pub const SEQUENCE: &str = "sequence";
    /// Reptile's (task, augmentation) pair of outer step `o`.
    pub const REPTILE_TASK: &str = "reptile-task";
    /// `maps eval`'s environment and its episodes.
    pub const CLI_EVAL_ENV: &str = "make-cli-eval-env";
    pub const CLI_EVAL: &str = "cli-eval";
    /// `maps reconstruct`'s environment, its episodes and their random actions.
    pub const RECONSTRUCT_ENV: &str = "reconstruct-env";
    pub const RECONSTRUCT_EPISODE: &str = "reconstruct-episode";
    pub const RECONSTRUCT_ACTION: &str = "reconstruct-action";
    /// The gallery's actions.
    pub const GALLERY_ACTIONS: &str = "gallery-actions";

    /// The purpose `purpose` for the run's task `task`: `purpose` itself for the first task
    /// (as before runs had several), `purpose-K` for task K > 0.
    pub fn for_task(purpose: &str, task: usize) -> String {
        match task {
            0 => purpose.to_string(),
            k => format!("{purpose}-{k}"),
        }
    }
}

/// A seed derived from a parent seed, a purpose and an index: the project-wide rule
/// "every generator derives from (run seed, purpose, index)".
pub fn derive_seed(seed: u64, purpose: &str, index: u64) -> u64 {
    mix64(mix64(seed ^ hash_str(purpose)).wrapping_add(mix64(index.wrapping_add(GOLDEN))))
}

/// A SplitMix64 generator.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Rng { state: mix64(seed) }
    }

    /// The generator for `(seed, purpose, index)`; see [`derive_seed`].
    pub fn derive(seed: u64, purpose: &str, index: u64) -> Self {
        Rng::new(derive_seed(seed, purpose, index))
    }

    /// 64 uniformly random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix64(self.state)
    }

    /// A uniform integer in `0..n` without modulo bias (Lemire's multiply-and-reject).
    ///
    /// Panics when `n == 0`.
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "Rng::below(0) has no value to return");
        let mut m = u128::from(self.next_u64()) * u128::from(n);
        if (m as u64) < n {
            let threshold = n.wrapping_neg() % n;
            while (m as u64) < threshold {
                m = u128::from(self.next_u64()) * u128::from(n);
            }
        }
        (m >> 64) as u64
    }

    /// A uniform index in `0..n` (see [`Rng::below`]).
    #[inline]
    pub fn index(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }

    /// A uniform float in `[0, 1)` with 53 random bits.
    #[inline]
    pub fn unit_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform float in `[lo, hi)`.
    #[inline]
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit_f64()
    }

    /// True with probability `p` (`p <= 0` never, `p >= 1` always).
    #[inline]
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit_f64() < p
    }

    /// A uniformly random permutation of `0..n` (Fisher–Yates).
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..n).collect();
        self.shuffle(&mut p);
        p
    }

    /// A uniformly random permutation of `0..n` other than the identity (for `n >= 2`; for
    /// `n < 2` only the identity exists and is returned).
    pub fn non_identity_permutation(&mut self, n: usize) -> Vec<usize> {
        loop {
            let p = self.permutation(n);
            if n < 2 || p.iter().enumerate().any(|(i, &v)| i != v) {
                return p;
            }
        }
    }

    /// Shuffles `items` in place (Fisher–Yates).
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.index(i + 1);
            items.swap(i, j);
        }
    }

    /// An index drawn with probability proportional to `weights` (non-negative, not all zero).
    ///
    /// Panics when every weight is zero or one is negative or not finite.
    pub fn weighted(&mut self, weights: &[f64]) -> usize {
        assert!(
            weights.iter().all(|w| w.is_finite() && *w >= 0.0),
            "weights must be finite and non-negative: {weights:?}"
        );
        let total: f64 = weights.iter().sum();
        assert!(total > 0.0, "at least one weight must be positive");
        let mut u = self.unit_f64() * total;
        for (i, &w) in weights.iter().enumerate() {
            if u < w {
                return i;
            }
            u -= w;
        }
        // Rounding can leave u a hair above the last positive weight.
        weights.iter().rposition(|&w| w > 0.0).unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_purpose_names_its_task_after_the_first() {
        assert_eq!(purpose::for_task(purpose::EVAL_ENV, 0), "eval-env");
        assert_eq!(purpose::for_task(purpose::EVAL_ENV, 2), "eval-env-2");
    }

    #[test]
    fn same_seed_same_stream() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<u64> = (0..5).map(|_| a.next_u64()).collect();
        let ys: Vec<u64> = (0..5).map(|_| b.next_u64()).collect();
        assert_eq!(xs, ys);
        assert_ne!(Rng::new(8).next_u64(), xs[0]);
    }

    #[test]
    fn derived_streams_differ_by_purpose_and_index() {
        let a = Rng::derive(1, "replay", 0).next_u64();
        assert_ne!(a, Rng::derive(1, "replay", 1).next_u64());
        assert_ne!(a, Rng::derive(1, "augment", 0).next_u64());
        assert_ne!(a, Rng::derive(2, "replay", 0).next_u64());
        assert_eq!(a, Rng::derive(1, "replay", 0).next_u64());
    }

    #[test]
    fn below_is_in_range_and_roughly_uniform() {
        let mut r = Rng::new(3);
        let mut counts = [0usize; 6];
        for _ in 0..60_000 {
            counts[r.index(6)] += 1;
        }
        for c in counts {
            assert!((9_000..11_000).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn unit_f64_in_range() {
        let mut r = Rng::new(4);
        for _ in 0..10_000 {
            let u = r.unit_f64();
            assert!((0.0..1.0).contains(&u));
        }
    }

    #[test]
    fn permutations_are_permutations() {
        let mut r = Rng::new(5);
        for n in 0..8 {
            let mut p = r.non_identity_permutation(n);
            if n >= 2 {
                assert!(p.iter().enumerate().any(|(i, &v)| i != v));
            }
            p.sort_unstable();
            assert_eq!(p, (0..n).collect::<Vec<_>>());
        }
    }

    #[test]
    fn weighted_respects_zero_weights() {
        let mut r = Rng::new(6);
        let mut counts = [0usize; 3];
        for _ in 0..30_000 {
            counts[r.weighted(&[1.0, 0.0, 3.0])] += 1;
        }
        assert_eq!(counts[1], 0);
        assert!((6_500..8_500).contains(&counts[0]), "{counts:?}");
    }
}
