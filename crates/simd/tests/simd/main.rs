//! `wide_fn!` gives the same bits at every width: kernel bodies in the shape of FocusDrive's
//! (a polynomial `exp`, eight interleaved partial sums in f32 and f64, a row normalisation, a
//! NaN-skipping maximum, divisions and square roots), each compiled four ways — through
//! `wide_fn!` (the widest level this CPU has), for AVX-512F, for AVX2 + FMA, and plain
//! (the x86-64 baseline, SSE2) — and run on the same inputs, the outputs compared bit for bit
//! with the baseline's. A level the CPU lacks is skipped and named on stderr (on a CPU with
//! AVX-512 all four run). What it is not: a check of the kernels in `focusdrive-model` and
//! `focusdrive-metrics` themselves (`scripts/isa-check.sh` runs a training at two levels).

/// Defines `mod $m` with `wide` (through `wide_fn!`), `baseline` and, on x86-64, `avx2` and
/// `avx512` (unsafe, `#[target_feature]`), all with the one body.
macro_rules! four_ways {
    ($m:ident, fn($($arg:ident: $ty:ty),*) -> $ret:ty $body:block) => {
        mod $m {
            focusdrive_simd::wide_fn! {
                pub fn wide($($arg: $ty),*) -> $ret $body
            }
            pub fn baseline($($arg: $ty),*) -> $ret $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            pub unsafe fn avx2($($arg: $ty),*) -> $ret $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            pub unsafe fn avx512($($arg: $ty),*) -> $ret $body
        }
    };
}

/// Cephes-style `eˣ` (the model's `exp_f32`'s shape: clamp, round-to-integer trick, degree-5
/// polynomial, exponent bits), inlined into every copy.
#[inline(always)]
fn exp_poly(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-87.0, 88.0);
    let t = xc * std::f32::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    let r = (xc - n * 0.693_359_4) - n * -2.121_944_4e-4;
    let mut p = 1.987_569_1e-4;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let y = p * r * r + r + 1.0;
    let k = (t.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let scale = f32::from_bits((k.wrapping_add(127) as u32) << 23);
    if x < -87.0 {
        0.0
    } else {
        y * scale
    }
}

/// `Σ f(v)` over eight interleaved partial sums, then the remainder (the kernels' reduction).
#[inline(always)]
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut lanes = [0f32; 8];
    let chunks = x.chunks_exact(8);
    let rest: f32 = chunks.remainder().iter().map(|&v| f(v)).sum();
    for c in chunks {
        for (s, &v) in lanes.iter_mut().zip(c) {
            *s += f(v);
        }
    }
    lanes.iter().sum::<f32>() + rest
}

/// Softmax of `x · scale` written to `o`; returns `ln Σ e^{x·scale − max}` (f64 lanes).
#[inline(always)]
fn softmax_body(o: &mut [f32], x: &[f32], scale: f32) -> f32 {
    let mut lanes = [f32::NEG_INFINITY; 8];
    let chunks = x.chunks_exact(8);
    let mut max = chunks
        .remainder()
        .iter()
        .fold(f32::NEG_INFINITY, |m, &v| m.max(v * scale));
    for c in chunks {
        for (l, &v) in lanes.iter_mut().zip(c) {
            *l = l.max(v * scale);
        }
    }
    for l in lanes {
        max = max.max(l);
    }
    for (o, &v) in o.iter_mut().zip(x) {
        *o = exp_poly(v * scale - max);
    }
    let mut sum = [0f64; 8];
    let chunks = o.chunks_exact(8);
    let rest: f64 = chunks.remainder().iter().map(|&v| f64::from(v)).sum();
    for c in chunks {
        for (s, &v) in sum.iter_mut().zip(c) {
            *s += f64::from(v);
        }
    }
    let total: f64 = sum.iter().sum::<f64>() + rest;
    let inv = (1.0 / total) as f32;
    for o in o.iter_mut() {
        *o *= inv;
    }
    total.sqrt() as f32
}

four_ways!(softmax, fn(o: &mut [f32], x: &[f32], scale: f32) -> f32 {
    crate::softmax_body(o, x, scale)
});

four_ways!(layer_norm, fn(o: &mut [f32], x: &[f32], w: &[f32], b: &[f32], eps: f32) -> () {
    let inv_n = 1.0 / x.len() as f32;
    let mean = crate::lane_sum(x, |v| v) * inv_n;
    for (o, &v) in o.iter_mut().zip(x) {
        *o = v - mean;
    }
    let den = (crate::lane_sum(o, |v| v * v) * inv_n + eps).sqrt();
    for ((o, &w), &b) in o.iter_mut().zip(w).zip(b) {
        *o = *o / den * w + b;
    }
});

four_ways!(gelu_silu, fn(o: &mut [f32], x: &[f32]) -> () {
    for (o, &v) in o.iter_mut().zip(x) {
        let u = 0.797_884_6 * (v + 0.044715 * v * v * v);
        let t = 1.0 - 2.0 / (crate::exp_poly(2.0 * u) + 1.0);
        *o = 0.5 * v * (1.0 + t);
    }
    for (o, &v) in o.iter_mut().zip(x) {
        *o += v / (1.0 + crate::exp_poly(-v));
    }
});

/// Deterministic pseudo-random floats in `[-span, span)` (a 64-bit LCG's high bits).
fn floats(n: usize, seed: u64, span: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * span
        })
        .collect()
}

/// Inputs: lengths around the 4-, 8- and 16-lane widths and a row of the model's size, with
/// values from small to overflowing `exp`, and a few special values mixed in.
fn inputs() -> Vec<Vec<f32>> {
    let mut rows = Vec::new();
    for (i, &n) in [1usize, 3, 7, 8, 9, 15, 16, 17, 31, 64, 100, 1536]
        .iter()
        .enumerate()
    {
        for (j, &span) in [1e-3f32, 1.0, 30.0, 200.0].iter().enumerate() {
            rows.push(floats(n, (i * 4 + j) as u64, span));
        }
    }
    let mut special = floats(40, 99, 5.0);
    special[3] = -0.0;
    special[11] = 1e-40; // subnormal
    special[17] = f32::MAX;
    special[23] = -f32::INFINITY;
    rows.push(special.clone());
    special[29] = f32::NAN;
    rows.push(special);
    rows
}

/// Which copies this CPU can run, besides `wide` and `baseline`: (avx2, avx512).
fn levels() -> (bool, bool) {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
        let avx512 = is_x86_feature_detected!("avx512f");
        for (name, has) in [("AVX2 + FMA", avx2), ("AVX-512F", avx512)] {
            if !has {
                eprintln!("this CPU has no {name}: that copy is not compared");
            }
        }
        (avx2, avx512)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        eprintln!("not x86-64: only the wide_fn! copy (the baseline body) is compared");
        (false, false)
    }
}

fn bits(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn softmax_is_bit_identical_at_every_width() {
    let (avx2, avx512) = levels();
    for x in inputs() {
        let run = |f: &dyn Fn(&mut [f32]) -> f32| {
            let mut o = vec![0f32; x.len()];
            let r = f(&mut o);
            (bits(&o), r.to_bits())
        };
        let want = run(&|o| softmax::baseline(o, &x, 0.125));
        assert_eq!(
            run(&|o| softmax::wide(o, &x, 0.125)),
            want,
            "wide_fn!, n = {}",
            x.len()
        );
        #[cfg(target_arch = "x86_64")]
        {
            if avx2 {
                // SAFETY: AVX2 and FMA are present (checked in `levels`).
                let got = run(&|o| unsafe { softmax::avx2(o, &x, 0.125) });
                assert_eq!(got, want, "AVX2, n = {}", x.len());
            }
            if avx512 {
                // SAFETY: AVX-512F is present (checked in `levels`).
                let got = run(&|o| unsafe { softmax::avx512(o, &x, 0.125) });
                assert_eq!(got, want, "AVX-512, n = {}", x.len());
            }
        }
    }
}

#[test]
fn layer_norm_is_bit_identical_at_every_width() {
    let (avx2, avx512) = levels();
    for x in inputs() {
        let w = floats(x.len(), 7, 2.0);
        let b = floats(x.len(), 8, 0.5);
        let run = |f: &dyn Fn(&mut [f32])| {
            let mut o = vec![0f32; x.len()];
            f(&mut o);
            bits(&o)
        };
        let want = run(&|o| layer_norm::baseline(o, &x, &w, &b, 1e-6));
        assert_eq!(
            run(&|o| layer_norm::wide(o, &x, &w, &b, 1e-6)),
            want,
            "wide_fn!, n = {}",
            x.len()
        );
        #[cfg(target_arch = "x86_64")]
        {
            if avx2 {
                // SAFETY: AVX2 and FMA are present (checked in `levels`).
                let got = run(&|o| unsafe { layer_norm::avx2(o, &x, &w, &b, 1e-6) });
                assert_eq!(got, want, "AVX2, n = {}", x.len());
            }
            if avx512 {
                // SAFETY: AVX-512F is present (checked in `levels`).
                let got = run(&|o| unsafe { layer_norm::avx512(o, &x, &w, &b, 1e-6) });
                assert_eq!(got, want, "AVX-512, n = {}", x.len());
            }
        }
    }
}

#[test]
fn gelu_and_silu_are_bit_identical_at_every_width() {
    let (avx2, avx512) = levels();
    for x in inputs() {
        let run = |f: &dyn Fn(&mut [f32])| {
            let mut o = vec![0f32; x.len()];
            f(&mut o);
            bits(&o)
        };
        let want = run(&|o| gelu_silu::baseline(o, &x));
        assert_eq!(
            run(&|o| gelu_silu::wide(o, &x)),
            want,
            "wide_fn!, n = {}",
            x.len()
        );
        #[cfg(target_arch = "x86_64")]
        {
            if avx2 {
                // SAFETY: AVX2 and FMA are present (checked in `levels`).
                let got = run(&|o| unsafe { gelu_silu::avx2(o, &x) });
                assert_eq!(got, want, "AVX2, n = {}", x.len());
            }
            if avx512 {
                // SAFETY: AVX-512F is present (checked in `levels`).
                let got = run(&|o| unsafe { gelu_silu::avx512(o, &x) });
                assert_eq!(got, want, "AVX-512, n = {}", x.len());
            }
        }
    }
}
