//! NumPy's legacy random stream: MT19937 seeded as `np.random.seed(n)`, and the
//! bounded integers of `np.random.randint(0, n)`.
//!
//! AUC-Borji draws its negatives with `np.random.randint` from NumPy's global legacy
//! `RandomState`. Reproducing that stream exactly means a run seeded here with `s`
//! gives, bit for bit, what the reference gives after `np.random.seed(s)`.
//!
//! Reference: Matsumoto & Nishimura's MT19937 (`init_genrand`, `genrand_int32`), and
//! NumPy's `random_bounded_uint64_fill` with `use_masked=True` (the legacy path): a
//! 32-bit draw masked to the smallest all-ones mask covering `n − 1`, rejected when
//! above `n − 1`. This is not a general-purpose RNG API; it serves the metrics only.

use focusdrive_simd::wide_fn;

const N: usize = 624;
const M: usize = 397;
const MATRIX_A: u32 = 0x9908_b0df;
const UPPER_MASK: u32 = 0x8000_0000;
const LOWER_MASK: u32 = 0x7fff_ffff;

/// The MT19937 generator in the state `np.random.seed(seed)` leaves it in.
#[derive(Clone)]
pub struct NumpyLegacyRng {
    state: Box<[u32; N]>,
    /// The tempered outputs of the current block, consumed in order.
    block: Box<[u32; N]>,
    next: usize,
    /// Bounded draws handed out by [`Self::draw_blocks`].
    scratch: Box<[u32; N]>,
}

impl std::fmt::Debug for NumpyLegacyRng {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NumpyLegacyRng")
            .field("next", &self.next)
            .finish_non_exhaustive()
    }
}

impl NumpyLegacyRng {
    /// The most values one [`Self::draw_blocks`] call-back receives (one generator
    /// block).
    pub const BLOCK: usize = N;

    /// The generator after `np.random.seed(seed)` (NumPy's `init_genrand`).
    pub fn new(seed: u32) -> Self {
        let mut state = Box::new([0u32; N]);
        state[0] = seed;
        for i in 1..N {
            let prev = state[i - 1];
            state[i] = 1_812_433_253u32
                .wrapping_mul(prev ^ (prev >> 30))
                .wrapping_add(i as u32);
        }
        Self {
            state,
            block: Box::new([0u32; N]),
            next: N,
            scratch: Box::new([0u32; N]),
        }
    }

    /// Regenerates the whole state (the "twist") and tempers it into `block`.
    fn refill(&mut self) {
        twist_and_temper(&mut self.state, &mut self.block);
        self.next = 0;
    }

    /// The next 32-bit output (`genrand_int32`).
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if self.next == N {
            self.refill();
        }
        let v = self.block[self.next];
        self.next += 1;
        v
    }

    /// `count` draws of `np.random.randint(0, n)`, in order, handed to `f` a block
    /// (at most 624 values) at a time. The same stream as [`Self::below`]; when `n` is
    /// a power of two no rejection is possible, so whole generator blocks are masked
    /// at once.
    pub fn draw_blocks(&mut self, n: u64, count: usize, mut f: impl FnMut(&[u32])) {
        let mut left = count;
        if n.is_power_of_two() && n <= 1 << 32 {
            let mask = (n - 1) as u32;
            while left > 0 {
                if self.next == N {
                    self.refill();
                }
                let take = left.min(N - self.next);
                let src = &self.block[self.next..self.next + take];
                for (out, &v) in self.scratch.iter_mut().zip(src) {
                    *out = v & mask;
                }
                self.next += take;
                left -= take;
                f(&self.scratch[..take]);
            }
        } else {
            while left > 0 {
                let take = left.min(N);
                for i in 0..take {
                    let v = self.below(n) as u32;
                    self.scratch[i] = v;
                }
                left -= take;
                f(&self.scratch[..take]);
            }
        }
    }

    /// One draw of `np.random.randint(0, n)` for `1 ≤ n ≤ 2³²` (legacy masked
    /// rejection sampling, as NumPy does for ranges that fit in 32 bits).
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        debug_assert!((1..=1u64 << 32).contains(&n), "randint range {n}");
        let max = n - 1;
        if max == 0 {
            return 0;
        }
        if max == u32::MAX as u64 {
            return self.next_u32() as u64;
        }
        let mask = u32::MAX >> (max as u32).leading_zeros();
        loop {
            let v = self.next_u32() & mask;
            if v as u64 <= max {
                return v as u64;
            }
        }
    }
}

wide_fn! {
    /// The twist of the whole state, and its tempered outputs into `block`.
    fn twist_and_temper(mt: &mut [u32; N], block: &mut [u32; N]) {
        #[inline(always)]
        fn mix(cur: u32, next: u32, far: u32) -> u32 {
            let y = (cur & UPPER_MASK) | (next & LOWER_MASK);
            far ^ (y >> 1) ^ ((y & 1).wrapping_neg() & MATRIX_A)
        }
        // Plain loops vectorise: the first reads words not yet rewritten (i + 1,
        // i + M), the second words rewritten N − M = 227 steps before (i + M − N).
        for i in 0..N - M {
            mt[i] = mix(mt[i], mt[i + 1], mt[i + M]);
        }
        for i in N - M..N - 1 {
            mt[i] = mix(mt[i], mt[i + 1], mt[i + M - N]);
        }
        mt[N - 1] = mix(mt[N - 1], mt[0], mt[M - 1]);
        for (out, &y) in block.iter_mut().zip(mt.iter()) {
            let mut y = y;
            y ^= y >> 11;
            y ^= (y << 7) & 0x9d2c_5680;
            y ^= (y << 15) & 0xefc6_0000;
            y ^= y >> 18;
            *out = y;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_mt19937_output() {
        // The first outputs of init_genrand(5489), the seed of the MT19937 reference
        // implementation (mt19937ar.c), as listed in C++'s std::mt19937 specification:
        // the 10000th output is 4123659995.
        let mut rng = NumpyLegacyRng::new(5489);
        assert_eq!(rng.next_u32(), 3_499_211_612);
        for _ in 1..9999 {
            rng.next_u32();
        }
        assert_eq!(rng.next_u32(), 4_123_659_995);
    }

    #[test]
    fn block_draws_are_the_single_draw_stream() {
        for n in [65_536u64, 1000, 1 << 31] {
            let (mut a, mut b) = (NumpyLegacyRng::new(9), NumpyLegacyRng::new(9));
            let mut bulk = Vec::new();
            a.draw_blocks(n, 2000, |block| {
                bulk.extend(block.iter().map(|&k| k as u64))
            });
            let single: Vec<u64> = (0..2000).map(|_| b.below(n)).collect();
            assert_eq!(bulk, single, "n = {n}");
        }
    }

    #[test]
    fn bounded_draws_stay_in_range() {
        let mut rng = NumpyLegacyRng::new(1);
        for n in [1u64, 2, 3, 255, 256, 1000, 65_536, 1 << 32] {
            for _ in 0..200 {
                assert!(rng.below(n) < n);
            }
        }
    }
}
