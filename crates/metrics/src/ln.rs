//! A branch-free float32 natural logarithm for KLdiv's per-pixel loop, where the
//! libm call kept the loop from vectorising.
//!
//! Cephes' `logf` (Moshier): `x = m · 2^e` with `m ∈ [√½, √2)`, a degree-9
//! polynomial in `m − 1`, and `e · ln 2` split in two parts. Its error is below
//! 2 float32 ulps (relative 1.2e-7) on the positive normal numbers, the only inputs
//! [`ln_normal`] takes; [`is_normal_positive`] tells the caller when to fall back
//! to [`f32::ln`].

/// Whether `x` is a positive, finite, normal float32 (the domain of [`ln_normal`]).
#[inline(always)]
pub fn is_normal_positive(x: f32) -> bool {
    (f32::MIN_POSITIVE..=f32::MAX).contains(&x)
}

/// `ln x` for a positive normal `x` (garbage otherwise; see [`is_normal_positive`]).
#[inline(always)]
pub fn ln_normal(x: f32) -> f32 {
    const SQRT_HALF: f32 = std::f32::consts::FRAC_1_SQRT_2;
    let bits = x.to_bits();
    // x = m · 2^e with m ∈ [0.5, 1).
    let e = ((bits >> 23) as i32 - 126) as f32;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
    let small = m < SQRT_HALF;
    // m ∈ [√½, √2) after moving one factor 2 from the exponent when m < √½.
    let e = if small { e - 1.0 } else { e };
    let m = if small { m + m - 1.0 } else { m - 1.0 };
    let z = m * m;
    let mut y = 7.037_683_6e-2;
    for c in [
        -1.151_461e-1,
        1.167_699_9e-1,
        -1.242_014_1e-1,
        1.424_932_3e-1,
        -1.666_805_8e-1,
        2.000_071_4e-1,
        -2.499_999_4e-1,
        3.333_333e-1,
    ] {
        y = y * m + c;
    }
    y = y * m * z;
    y += -2.121_944_4e-4 * e;
    y += -0.5 * z;
    m + y + 0.693_359_4 * e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm_to_two_ulps() {
        // A dense sweep over the arguments KLdiv sees (1e-7 … 1e7) and beyond.
        let mut x = f32::MIN_POSITIVE;
        while x < f32::MAX / 1.001 {
            assert!(is_normal_positive(x));
            let (got, want) = (ln_normal(x) as f64, (x as f64).ln());
            let ulp = (want.abs() as f32).max(f32::MIN_POSITIVE);
            let ulp = (f32::from_bits(ulp.to_bits() + 1) - ulp) as f64;
            assert!(
                (got - want).abs() <= 2.0 * ulp,
                "ln({x:e}) = {got}, want {want}"
            );
            x *= 1.000_37;
        }
        assert_eq!(ln_normal(1.0), 0.0);
        assert!(!is_normal_positive(0.0) && !is_normal_positive(f32::INFINITY));
        assert!(!is_normal_positive(-1.0) && !is_normal_positive(f32::NAN));
    }
}
