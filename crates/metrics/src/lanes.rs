//! Eight-lane accumulators, the building blocks of the fused passes over a map.
//!
//! A pass walks the map in chunks of [`LANES`] values and feeds value `i` of each
//! chunk to lane `i`; the remainder (maps whose size is not a multiple of eight)
//! goes to a separate tail. Fixed lane counts let the loops vectorise, and because
//! every quantity keeps its own lanes, fusing several quantities into one pass
//! leaves each result bit for bit what a pass of its own gives.

/// Lanes per chunk.
pub const LANES: usize = 8;

/// The slot of the tail values in an accumulator (after the [`LANES`] lanes).
pub const TAIL: usize = LANES;

/// Calls `f(slot, a[i], b[i])` for every `i`: slot `i mod 8` inside the full chunks,
/// [`TAIL`] for the remainder.
#[inline(always)]
pub fn zip_lanes(a: &[f32], b: &[f32], mut f: impl FnMut(usize, f32, f32)) {
    debug_assert_eq!(a.len(), b.len());
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (xa, xb) in ca.zip(cb) {
        for l in 0..LANES {
            f(l, xa[l], xb[l]);
        }
    }
    for (&x, &y) in ra.iter().zip(rb) {
        f(TAIL, x, y);
    }
}

/// A float64 sum in eight lanes and a tail: `Σ lanes + tail`, each left to right.
#[derive(Debug, Clone, Copy)]
pub struct Sum8([f64; LANES + 1]);

impl Default for Sum8 {
    fn default() -> Self {
        let mut slots = [0.0; LANES + 1];
        // `Iterator::sum` of floats starts from -0.0 (so an empty tail adds nothing).
        slots[TAIL] = -0.0;
        Self(slots)
    }
}

impl Sum8 {
    /// Adds `x` to `slot` (a lane or [`TAIL`]).
    #[inline(always)]
    pub fn add(&mut self, slot: usize, x: f64) {
        self.0[slot] += x;
    }

    /// The sum.
    pub fn total(&self) -> f64 {
        self.0[..LANES].iter().sum::<f64>() + self.0[TAIL]
    }
}

/// `Σ values` in float64, eight lanes.
pub fn sum(values: &[f32]) -> f64 {
    let mut acc = Sum8::default();
    zip_lanes(values, values, |l, v, _| acc.add(l, v as f64));
    acc.total()
}

/// Minimum and maximum in eight lanes and a tail of compare-and-select (what
/// `minps`/`maxps` do), NaNs tracked apart: NaN for both if any value is NaN
/// (torch/NumPy semantics).
#[derive(Debug, Clone, Copy)]
pub struct MinMax8 {
    lo: [f32; LANES + 1],
    hi: [f32; LANES + 1],
    nan: [bool; LANES + 1],
}

impl Default for MinMax8 {
    fn default() -> Self {
        Self {
            lo: [f32::INFINITY; LANES + 1],
            hi: [f32::NEG_INFINITY; LANES + 1],
            nan: [false; LANES + 1],
        }
    }
}

impl MinMax8 {
    /// Feeds `v` to `slot` (a lane or [`TAIL`]).
    #[inline(always)]
    pub fn add(&mut self, slot: usize, v: f32) {
        let (lo, hi) = (&mut self.lo[slot], &mut self.hi[slot]);
        *lo = if v < *lo { v } else { *lo };
        *hi = if v > *hi { v } else { *hi };
        self.nan[slot] |= v.is_nan();
    }

    /// `(min, max)`; `(NaN, NaN)` if a value was NaN or none was fed.
    pub fn finish(&self) -> (f32, f32) {
        let lo = self.lo.iter().fold(f32::INFINITY, |m, &v| m.min(v));
        let hi = self.hi.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        if self.nan.iter().any(|&n| n) || lo > hi {
            (f32::NAN, f32::NAN)
        } else {
            (lo, hi)
        }
    }
}
