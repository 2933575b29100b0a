//! A bit-exact port of the random generator Gymnasium gives every environment:
//! numpy's `Generator(PCG64(SeedSequence(seed)))`, as `gymnasium.utils.seeding.np_random(seed)`
//! builds it.
//!
//! Only what MiniGrid uses is ported: seeding from an integer and `integers(low, high)` with
//! numpy's default int64 result. Matching numpy draw for draw is what makes the native DoorKey
//! generate the same layouts as Python for the same seed, so every detail below follows numpy
//! 2.x exactly, including the cached upper half of a 64-bit draw that later 32-bit draws use.

/// numpy's `SeedSequence` reduced to what seeding a PCG64 needs: the 4-word entropy pool
/// built from an integer seed (no spawn key), and `generate_state`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

const POOL_SIZE: usize = 4;
const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;

/// The running hash of `SeedSequence.mix_entropy`: the constant advances on every use.
#[inline]
fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

#[inline]
fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

impl SeedSequence {
    /// `SeedSequence(seed)` for a non-negative integer seed.
    pub fn new(seed: u64) -> Self {
        // numpy splits the integer into little-endian 32-bit words, with at least one word
        // (so 0 is `[0]`, and seeds below 2^32 are a single word).
        let lo = seed as u32;
        let hi = (seed >> 32) as u32;
        let words: &[u32] = if hi == 0 { &[lo] } else { &[lo, hi] };

        let mut hash_const = INIT_A;
        let mut pool = [0u32; POOL_SIZE];
        for (i, p) in pool.iter_mut().enumerate() {
            // Past the end of the entropy the hash keeps running on zeros.
            *p = hashmix(words.get(i).copied().unwrap_or(0), &mut hash_const);
        }
        // Mix every word into every other so that late words affect early ones. The entropy
        // never exceeds the pool here (two words at most), so numpy's final loop over the
        // remaining entropy words has nothing to do.
        for src in 0..POOL_SIZE {
            for dst in 0..POOL_SIZE {
                if src != dst {
                    let h = hashmix(pool[src], &mut hash_const);
                    pool[dst] = mix(pool[dst], h);
                }
            }
        }
        SeedSequence { pool }
    }

    /// The entropy pool (numpy's `SeedSequence.pool`).
    pub fn pool(&self) -> [u32; POOL_SIZE] {
        self.pool
    }

    /// `generate_state(N, np.uint64)`: `2N` 32-bit words cycled from the pool, hashed, and
    /// paired little-endian into 64-bit words.
    pub fn generate_state_u64<const N: usize>(&self) -> [u64; N] {
        let mut hash_const = INIT_B;
        let mut word = |i: usize| {
            let mut v = self.pool[i % POOL_SIZE] ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        };
        let mut out = [0u64; N];
        for (k, o) in out.iter_mut().enumerate() {
            let lo = word(2 * k) as u64;
            let hi = word(2 * k + 1) as u64;
            *o = lo | (hi << 32);
        }
        out
    }
}

/// PCG64's 128-bit LCG multiplier.
const PCG_MULT: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;

/// numpy's `Generator(PCG64(SeedSequence(seed)))`: PCG64 XSL-RR 128/64 plus the one-word
/// cache numpy keeps for 32-bit draws.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NpRandom {
    state: u128,
    inc: u128,
    /// numpy's `has_uint32`/`uinteger`: the upper half of the last 64-bit output, waiting to
    /// serve the next 32-bit draw. It survives across `integers` calls (and 64-bit draws do
    /// not clear it), exactly as numpy's bit generator state does.
    cached_u32: Option<u32>,
}

impl NpRandom {
    /// The generator Gymnasium's `np_random(seed)` returns.
    pub fn from_seed(seed: u64) -> Self {
        let [s0, s1, i0, i1] = SeedSequence::new(seed).generate_state_u64::<4>();
        let initstate = ((s0 as u128) << 64) | s1 as u128;
        let initseq = ((i0 as u128) << 64) | i1 as u128;
        // pcg_setseq_128_srandom_r: state = 0, inc = odd, step, add the seed, step.
        let mut rng = NpRandom {
            state: 0,
            inc: (initseq << 1) | 1,
            cached_u32: None,
        };
        rng.step();
        rng.state = rng.state.wrapping_add(initstate);
        rng.step();
        rng
    }

    /// The raw 128-bit LCG state and increment (numpy's `bit_generator.state['state']`).
    #[cfg(test)]
    pub(crate) fn pcg_state(&self) -> (u128, u128) {
        (self.state, self.inc)
    }

    #[inline]
    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// One 64-bit output (numpy's `random_raw()`): step, then XSL-RR of the new state.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let s = self.state;
        let xored = ((s >> 64) as u64) ^ (s as u64);
        xored.rotate_right((s >> 122) as u32)
    }

    /// One 32-bit output: the cached upper half if there is one, else the lower half of a
    /// fresh 64-bit output (caching its upper half).
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if let Some(v) = self.cached_u32.take() {
            return v;
        }
        let next = self.next_u64();
        self.cached_u32 = Some((next >> 32) as u32);
        next as u32
    }

    /// numpy's `Generator.integers(low, high)` with the default int64 dtype: a uniform
    /// integer in `[low, high)`. Panics when `low >= high`, as numpy raises.
    ///
    /// numpy draws nothing when the span is 1, uses Lemire's method on 32-bit draws when the
    /// span fits in 32 bits, and on 64-bit draws otherwise.
    #[inline]
    pub fn integers(&mut self, low: i64, high: i64) -> i64 {
        assert!(
            low < high,
            "integers: low ({low}) must be below high ({high})"
        );
        // numpy works with the inclusive range `high - 1 - low` as an unsigned 64-bit number.
        let rng = (high as u64).wrapping_sub(1).wrapping_sub(low as u64);
        let off = low as u64;
        let v = if rng == 0 {
            0
        } else if rng < 0xFFFF_FFFF {
            self.bounded_lemire_u32(rng as u32) as u64
        } else if rng == 0xFFFF_FFFF {
            self.next_u32() as u64
        } else if rng < u64::MAX {
            self.bounded_lemire_u64(rng)
        } else {
            self.next_u64()
        };
        off.wrapping_add(v) as i64
    }

    /// A uniform value in `[0, rng]` from 32-bit draws, with Lemire's rejection step.
    #[inline]
    fn bounded_lemire_u32(&mut self, rng: u32) -> u32 {
        let rng_excl = rng + 1;
        let mut m = self.next_u32() as u64 * rng_excl as u64;
        let mut leftover = m as u32;
        if leftover < rng_excl {
            let threshold = (u32::MAX - rng) % rng_excl;
            while leftover < threshold {
                m = self.next_u32() as u64 * rng_excl as u64;
                leftover = m as u32;
            }
        }
        (m >> 32) as u32
    }

    /// A uniform value in `[0, rng]` from 64-bit draws, with Lemire's rejection step.
    fn bounded_lemire_u64(&mut self, rng: u64) -> u64 {
        let rng_excl = rng + 1;
        let mut m = self.next_u64() as u128 * rng_excl as u128;
        let mut leftover = m as u64;
        if leftover < rng_excl {
            let threshold = (u64::MAX - rng) % rng_excl;
            while leftover < threshold {
                m = self.next_u64() as u128 * rng_excl as u128;
                leftover = m as u64;
            }
        }
        (m >> 64) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Pinned values printed by numpy 2.2.6; each test keeps the one-liner that produced them.

    #[test]
    fn seed_sequence_pool_and_state_match_numpy() {
        // python3 -c "import numpy as np; s=np.random.SeedSequence(42); print(s.pool, s.generate_state(4, np.uint64))"
        let s = SeedSequence::new(42);
        assert_eq!(s.pool(), [1662858758, 128880814, 1875164712, 753753205]);
        assert_eq!(
            s.generate_state_u64::<4>(),
            [
                11465652750463011511,
                15382171918060459190,
                9018504550953525431,
                3703499796004394495
            ]
        );
    }

    #[test]
    fn pcg64_seeding_matches_numpy() {
        // python3 -c "import numpy as np; g=np.random.Generator(np.random.PCG64(np.random.SeedSequence(42))); st=g.bit_generator.state['state']; print(hex(st['state']), hex(st['inc']), [hex(x) for x in g.bit_generator.random_raw(2)])"
        let mut g = NpRandom::from_seed(42);
        assert_eq!(
            g.pcg_state(),
            (
                0xcea44f6798798f2aacbc7c9d68860ac8,
                0xfa505436c9a8416e66caf2e28d25abff
            )
        );
        assert_eq!(g.next_u64(), 0xc621fbcd16d92688);
        assert_eq!(g.next_u64(), 0x705a5661a791ffc1);
    }

    #[test]
    fn small_ranges_use_cached_32_bit_halves() {
        // python3 -c "import numpy as np; g=np.random.Generator(np.random.PCG64(np.random.SeedSequence(42))); print(int(g.integers(0,10)), int(g.integers(0,2**40)), int(g.integers(0,10)))"
        // The third draw uses the upper half of the first 64-bit output: the 64-bit draw in
        // between leaves the cache alone.
        let mut g = NpRandom::from_seed(42);
        assert_eq!(g.integers(0, 10), 0);
        assert_eq!(g.integers(0, 1 << 40), 482551947687);
        assert_eq!(g.integers(0, 10), 7);
    }

    #[test]
    fn span_one_draws_nothing() {
        let mut g = NpRandom::from_seed(42);
        let before = g.clone();
        assert_eq!(g.integers(2, 3), 2);
        assert_eq!(g, before);
    }

    /// Three rounds of `RANGES` per seed.
    ///
    /// python3 -c "
    /// from gymnasium.utils import seeding
    /// ranges=[(0,4),(1,3),(2,14),(0,16),(1,14),(-5,7),(0,3),(0,7),(0,2**31+1),(0,2**32),(0,2**32+1),(-2**62,2**62),(0,1000003)]
    /// for seed in [0,1,42,2**32-1,2**32,123456789012345,2**64-1]:
    ///     g,_=seeding.np_random(seed)
    ///     print(seed, [int(g.integers(lo,hi)) for _ in range(3) for lo,hi in ranges])"
    #[rustfmt::skip]
    const NUMPY_SEQUENCES: [(u64, [i64; 39]); 7] = [
        (0, [3, 2, 8, 4, 5, -5, 0, 0, 376383645, 3492969080, 3920255354, 983541432339323199, 970745, 2, 2, 8, 8, 13, -2, 2, 4, 72124473, 3285177209, 754435146, 3349734316776996743, 729657, 0, 2, 2, 4, 7, 0, 1, 0, 1389828893, 1105094193, 1647882548, 4585952218204568205, 615386]),
        (1, [1, 2, 11, 15, 1, -4, 2, 6, 535214420, 1339305888, 1818173254, 3022522940248241810, 256992, 1, 2, 8, 1, 1, 5, 2, 5, 1155653965, 3511327048, 3386275497, -1815207308219872094, 329732, 0, 1, 13, 2, 5, -1, 2, 1, 1078591222, 1126627218, 3222791729, -2025371721129768030, 498246]),
        (42, [0, 2, 9, 7, 6, 5, 0, 4, 432652533, 404488629, 4190266094, 2408588625050411576, 717479, 3, 2, 3, 13, 6, 1, 1, 1, 1990212659, 3356806662, 3533734222, -521911896219017455, 643867, 1, 1, 3, 8, 12, -5, 2, 5, 1356488968, 709653493, 1522677439, 4341422996006738500, 758090]),
        (4294967295, [0, 1, 10, 3, 12, -2, 0, 4, 1518744817, 4015847211, 1271167210, 188762472296161265, 565277, 1, 1, 11, 12, 11, 1, 2, 5, 617824961, 198118997, 413413443, 4193124130069061773, 860454, 1, 1, 9, 3, 2, -1, 0, 4, 951718766, 110029062, 197159628, 2268653400900996840, 85965]),
        (4294967296, [2, 2, 13, 8, 4, 4, 0, 6, 1914009001, 251750195, 1015333255, 2654598977719837486, 253274, 0, 1, 10, 15, 9, 0, 0, 6, 112662089, 560513469, 3271486382, 4231421689362277204, 77155, 0, 1, 8, 11, 5, -1, 0, 4, 486647401, 3016065358, 1863706787, -3113203157841701672, 239960]),
        (123456789012345, [2, 2, 12, 0, 8, 4, 1, 3, 632389126, 2645092893, 233386820, -588183686837578494, 171540, 3, 2, 10, 15, 8, 1, 2, 3, 142715167, 1957639567, 2892569037, -1461773435326247551, 959970, 0, 1, 3, 6, 12, 0, 2, 4, 90715163, 2330529000, 1632264225, 3362314749122641104, 754057]),
        (18446744073709551615, [2, 2, 13, 13, 5, -5, 0, 6, 1298660238, 553901464, 1369400974, 825255193603488569, 38903, 0, 1, 12, 1, 7, -5, 2, 1, 2146236414, 2973058545, 3415952428, -1316380296156755550, 578196, 0, 1, 2, 10, 4, 1, 1, 4, 1239656111, 284417374, 2387459513, -1691730776149574777, 144657]),
    ];

    #[rustfmt::skip]
    const RANGES: [(i64, i64); 13] = [
        (0, 4), (1, 3), (2, 14), (0, 16), (1, 14), (-5, 7), (0, 3), (0, 7),
        (0, (1 << 31) + 1), (0, 1 << 32), (0, (1 << 32) + 1), (-(1 << 62), 1 << 62), (0, 1000003),
    ];

    #[test]
    fn integer_sequences_match_numpy() {
        for (seed, expected) in NUMPY_SEQUENCES {
            let mut g = NpRandom::from_seed(seed);
            let got: Vec<i64> = (0..3)
                .flat_map(|_| {
                    RANGES
                        .iter()
                        .map(|&(lo, hi)| g.integers(lo, hi))
                        .collect::<Vec<_>>()
                })
                .collect();
            assert_eq!(got, expected, "seed {seed}");
        }
    }
}
