//! The patched candle-core (`patches/candle-core`, PATCH.md), each change against an independent
//! computation: the backward pass, which stores the first contribution to a gradient as it is
//! instead of adding it to zeros (gradients through a shared input, a transposed view, a broadcast
//! and both sides of a subtraction equal the analytic ones exactly, and are contiguous, as
//! upstream's are); the blockwise sum over leading or middle dimensions (the same terms in the
//! same order as a plain loop, so equal bit for bit); the matmul that does not zero-fill its
//! output and that sums k in the same blocks on every CPU; the row-wise strided copy of
//! transposed tensors; a matmul's backward that computes no gradient for a constant operand and
//! runs its two products in parallel on a pool (the same bits); bf16 products computed without
//! widening whole operands, each element the sum rounded once; float-only unary ops refusing
//! integer tensors with an error.

use candle_core::{DType, Device, Tensor, Var};

/// Deterministic values in steps of 1/64 between −15.6 and 15.7 (a linear congruential stream).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 40) % 2001) as f32 / 64.0 - 15.6
        })
        .collect()
}

#[test]
fn gradients_through_shared_strided_broadcast_and_subtracted_inputs_are_exact() {
    let dev = Device::Cpu;
    let xs = [[1f32, 2., 3.], [4., 5., 6.]];
    let ws = [[1f32, -2.], [3., 0.5], [-1., 2.]];
    let cs = [[0.5f32, 1.], [2., -3.], [4., 0.25]];
    let x = Var::new(&xs, &dev).unwrap();
    let w = Var::new(&ws, &dev).unwrap();
    let b = Var::new(&[10f32, 20., 30.], &dev).unwrap();
    let c = Var::new(&cs, &dev).unwrap();
    // L = Σ x·w + Σ x² − Σ xᵀ ⊙ c + Σ (x + b broadcast over rows)
    let loss = (x.matmul(&w).unwrap().sum_all().unwrap() + x.sqr().unwrap().sum_all().unwrap()
        - (x.t().unwrap() * c.as_tensor()).unwrap().sum_all().unwrap()
        + x.broadcast_add(&b).unwrap().sum_all().unwrap())
    .unwrap();
    let grads = loss.backward().unwrap();
    let grad = |v: &Var| {
        let g = grads.get(v).expect("a gradient");
        assert!(g.is_contiguous(), "a stored gradient is contiguous");
        g.to_vec2::<f32>().unwrap()
    };
    let b_grad = grads.get(&b).unwrap().to_vec1::<f32>().unwrap();
    // ∂L/∂x_ij = Σ_k w_jk + 2 x_ij − c_ji + 1; ∂L/∂w_jk = Σ_i x_ij; ∂L/∂b_j = rows; ∂L/∂c_ji = −x_ij.
    let want_x: Vec<Vec<f32>> = (0..2)
        .map(|i| {
            (0..3)
                .map(|j| ws[j][0] + ws[j][1] + 2. * xs[i][j] - cs[j][i] + 1.)
                .collect()
        })
        .collect();
    let want_w: Vec<Vec<f32>> = (0..3).map(|j| vec![xs[0][j] + xs[1][j]; 2]).collect();
    let want_c: Vec<Vec<f32>> = (0..3)
        .map(|j| (0..2).map(|i| -xs[i][j]).collect())
        .collect();
    assert_eq!(grad(&x), want_x);
    assert_eq!(grad(&w), want_w);
    assert_eq!(grad(&c), want_c);
    assert_eq!(b_grad, vec![2f32; 3]);
}

#[test]
fn a_gradient_shared_by_two_inputs_is_not_changed_by_later_contributions() {
    // y = a + b hands both inputs the same incoming gradient; a then receives a second
    // contribution (from a²), which must not leak into b's.
    let dev = Device::Cpu;
    let a = Var::new(&[1f32, 2., 3.], &dev).unwrap();
    let b = Var::new(&[5f32, 6., 7.], &dev).unwrap();
    let y = (a.as_tensor() + b.as_tensor()).unwrap();
    let loss = (y.sum_all().unwrap() + a.sqr().unwrap().sum_all().unwrap()).unwrap();
    let grads = loss.backward().unwrap();
    assert_eq!(
        grads.get(&a).unwrap().to_vec1::<f32>().unwrap(),
        vec![3f32, 5., 7.]
    );
    assert_eq!(
        grads.get(&b).unwrap().to_vec1::<f32>().unwrap(),
        vec![1f32; 3]
    );
}

/// `n` integers in −16..=16 (so that the small sums of products below are exact in any order).
fn integers(n: usize, seed: u64) -> Vec<f32> {
    values(n, seed).into_iter().map(f32::round).collect()
}

/// `L = Σ (x·w)·c` for a constant `x` (3 × 4), variables `w` (4 × 2) and `c` (2 × 3): the
/// gradients of the variables and whether `x` got a gradient stored.
fn matmul_chain_grads() -> (Vec<Vec<f32>>, Vec<Vec<f32>>, bool) {
    let dev = Device::Cpu;
    let x = Tensor::from_vec(integers(12, 1), (3, 4), &dev).unwrap();
    let w = Var::from_tensor(&Tensor::from_vec(integers(8, 2), (4, 2), &dev).unwrap()).unwrap();
    let c = Var::from_tensor(&Tensor::from_vec(integers(6, 3), (2, 3), &dev).unwrap()).unwrap();
    let loss = x.matmul(&w).unwrap().matmul(&c).unwrap().sum_all().unwrap();
    let grads = loss.backward().unwrap();
    let g = |v: &Var| grads.get(v).unwrap().to_vec2::<f32>().unwrap();
    (g(&w), g(&c), grads.get(&x).is_some())
}

#[test]
fn a_matmul_backward_skips_constant_operands_and_gives_the_same_bits_on_the_pool() {
    let (xs, ws, cs) = (integers(12, 1), integers(8, 2), integers(6, 3));
    // ∂L/∂w_jk = Σ_i x_ij · Σ_l c_kl; ∂L/∂c_kl = Σ_i (x·w)_ik.
    let col_x: Vec<f32> = (0..4)
        .map(|j| (0..3).map(|i| xs[i * 4 + j]).sum())
        .collect();
    let row_c: Vec<f32> = (0..2)
        .map(|k| (0..3).map(|l| cs[k * 3 + l]).sum())
        .collect();
    let want_w: Vec<Vec<f32>> = (0..4)
        .map(|j| (0..2).map(|k| col_x[j] * row_c[k]).collect())
        .collect();
    let want_c: Vec<Vec<f32>> = (0..2)
        .map(|k| {
            let s: f32 = (0..3)
                .map(|i| (0..4).map(|j| xs[i * 4 + j] * ws[j * 2 + k]).sum::<f32>())
                .sum();
            vec![s; 3]
        })
        .collect();
    let here = matmul_chain_grads();
    assert_eq!(here.0, want_w);
    assert_eq!(here.1, want_c);
    assert!(
        !here.2,
        "the constant input got a gradient computed and stored"
    );
    // On a thread of a pool of two the two products of each backward run in parallel.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let on_pool = pool.install(matmul_chain_grads);
    assert_eq!(on_pool, here);
}

#[test]
fn a_sum_over_leading_or_middle_dimensions_equals_the_plain_loop_bit_for_bit() {
    let dev = Device::Cpu;
    let (a, b, c) = (7, 5, 9);
    let xs = values(a * b * c, 1);
    let x = Tensor::from_vec(xs.clone(), (a, b, c), &dev).unwrap();
    let at = |i: usize, j: usize, k: usize| xs[(i * b + j) * c + k];
    // Summed in increasing source order, as candle's reference loop adds them.
    let mut over_0 = vec![0f32; b * c];
    let mut over_1 = vec![0f32; a * c];
    let mut over_01 = vec![0f32; c];
    for i in 0..a {
        for j in 0..b {
            for k in 0..c {
                over_0[j * c + k] += at(i, j, k);
                over_1[i * c + k] += at(i, j, k);
                over_01[k] += at(i, j, k);
            }
        }
    }
    let flat = |t: Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(flat(x.sum_keepdim(0).unwrap()), over_0);
    assert_eq!(flat(x.sum(1).unwrap()), over_1);
    assert_eq!(flat(x.sum_keepdim((0, 1)).unwrap()), over_01);
    // A reduced last dimension still takes upstream's paths.
    let mut over_02 = vec![0f32; b];
    for i in 0..a {
        for (j, sum) in over_02.iter_mut().enumerate() {
            for k in 0..c {
                *sum += at(i, j, k);
            }
        }
    }
    assert_eq!(flat(x.sum((0, 2)).unwrap()), over_02);
}

#[test]
fn matmuls_write_every_element_of_their_uninitialised_output() {
    let dev = Device::Cpu;
    // Integer-valued inputs: every product and sum is exact, whatever gemm's order.
    let ints =
        |n: usize, seed: u64| -> Vec<f32> { values(n, seed).iter().map(|v| v.round()).collect() };
    for &(batch, m, k, n) in &[(1, 1, 1, 1), (1, 13, 7, 29), (3, 17, 33, 5), (2, 64, 1, 3)] {
        let lhs = ints(batch * m * k, 2);
        let rhs = ints(batch * k * n, 3);
        let got = Tensor::from_vec(lhs.clone(), (batch, m, k), &dev)
            .unwrap()
            .matmul(&Tensor::from_vec(rhs.clone(), (batch, k, n), &dev).unwrap())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let mut want = vec![0f32; batch * m * n];
        for s in 0..batch {
            for i in 0..m {
                for j in 0..n {
                    want[(s * m + i) * n + j] = (0..k)
                        .map(|l| lhs[(s * m + i) * k + l] * rhs[(s * k + l) * n + j])
                        .sum();
                }
            }
        }
        assert_eq!(got, want, "({batch}, {m}, {k}) x ({batch}, {k}, {n})");
    }
    // A batch-invariant right-hand side (the rows of every batch stacked into one gemm).
    let lhs = Tensor::from_vec(ints(2 * 3 * 4, 4), (2, 3, 4), &dev).unwrap();
    let rhs = Tensor::from_vec(ints(4 * 5, 5), (4, 5), &dev).unwrap();
    let got = lhs.broadcast_matmul(&rhs).unwrap();
    let rows = lhs.reshape((6, 4)).unwrap().matmul(&rhs).unwrap();
    assert_eq!(
        got.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        rows.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    );
}

/// `ceil(k / ceil(k / 512))`: the k-block size of the patched CPU matmul.
fn k_block(k: usize) -> usize {
    k.div_ceil(k.div_ceil(512))
}

#[test]
fn matmuls_sum_k_in_the_same_blocks_on_every_cpu() {
    // Without the patch gemm sizes its k blocks from the L1 cache (1024 on a 48 KiB 12-way L1d,
    // 512 on a 32 KiB 8-way one, for its AVX2 kernels), so these products depended on the CPU.
    // The patched matmul is the products of k blocks of at most 512 (each one gemm call that
    // keeps its k whole), added into the output one after the other; the expectation builds
    // exactly that from separate matmuls of contiguous blocks and candle's addition. Shapes
    // above 64 rows and columns take gemm's blocked path; one has a transposed (n, k) weight.
    let dev = Device::Cpu;
    for &(batch, m, k, n, transposed) in &[
        (1, 96, 1536, 80, false),
        (1, 70, 1100, 65, true),
        (2, 72, 700, 90, false),
    ] {
        let lhs = Tensor::from_vec(values(batch * m * k, 6), (batch, m, k), &dev).unwrap();
        let rhs = if transposed {
            Tensor::from_vec(values(batch * n * k, 7), (batch, n, k), &dev)
                .unwrap()
                .transpose(1, 2)
                .unwrap()
        } else {
            Tensor::from_vec(values(batch * k * n, 7), (batch, k, n), &dev).unwrap()
        };
        let got = lhs.matmul(&rhs).unwrap();
        let kc = k_block(k);
        let mut want: Option<Tensor> = None;
        for k0 in (0..k).step_by(kc) {
            let kb = kc.min(k - k0);
            let part = lhs
                .narrow(2, k0, kb)
                .unwrap()
                .contiguous()
                .unwrap()
                .matmul(&rhs.narrow(1, k0, kb).unwrap().contiguous().unwrap())
                .unwrap();
            want = Some(match want {
                None => part,
                Some(sum) => (sum + part).unwrap(),
            });
        }
        let bits = |t: &Tensor| -> Vec<u32> {
            let v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            v.iter().map(|x| x.to_bits()).collect()
        };
        assert_eq!(
            bits(&got),
            bits(&want.unwrap()),
            "({batch}, {m}, {k}) x ({batch}, {k}, {n}), transposed {transposed}, blocks of {kc}"
        );
    }
}

/// `t` as stored: as it is, or (`transposed`) with its last two dimensions laid out column-major
/// (a transposed copy viewed back, so the values are the same and the strides swapped).
fn stored(t: Tensor, transposed: bool) -> Tensor {
    if transposed {
        t.t().unwrap().contiguous().unwrap().t().unwrap()
    } else {
        t
    }
}

/// `a · b` with a CPU path switched on (`switch(true)`) and then off, the path left on after;
/// each result with the name of the path it ran on (`on` where the CPU has it, else `off`).
fn on_both_paths(
    a: &Tensor,
    b: &Tensor,
    switch: fn(bool),
    (has, on, off): (bool, &str, &str),
) -> [(String, Vec<f32>); 2] {
    [true, false].map(|enabled| {
        switch(enabled);
        let got = flat(&a.matmul(b).unwrap());
        switch(true);
        let path = if enabled && has { on } else { off };
        (path.to_string(), got)
    })
}

/// An f32 product's element in the order `f32_matmul.rs` documents (gemm's AVX2 microkernel's):
/// k in ⌈k / 512⌉ blocks of ⌈k / ⌈k / 512⌉⌉, each summed from +0 with one fused multiply-add per
/// term in order, the blocks added in order.
fn fma_order_sum(a: &[f32], b: &[f32]) -> f32 {
    let kc = k_block(a.len());
    let mut total: Option<f32> = None;
    for k0 in (0..a.len()).step_by(kc) {
        let end = (k0 + kc).min(a.len());
        let acc = (k0..end).fold(0f32, |acc, t| a[t].mul_add(b[t], acc));
        total = Some(total.map_or(acc, |s| s + acc));
    }
    total.unwrap_or(0.0)
}

#[test]
fn f32_products_give_the_bits_of_gemms_avx2_order_with_and_without_the_avx512_path() {
    // Where the CPU has AVX-512 F, f32 products with k > 2, at least 12 rows and 12 columns and
    // more than 256 elements run on the patch's AVX-512 tiles (`a · b` or `(bᵀ · aᵀ)ᵀ`, 16- or
    // 32-column tiles: all occur below); the others, and every product with the path turned off,
    // run on gemm's AVX2 kernels. Both must give the documented order's bits. Column 0 of the
    // right operand tells the order apart from exact or pairwise sums (2²⁴, 1, 1, −2²⁴ and zeros
    // against a row of ones: 0 in order, 2 exactly), and the spread values' products are not
    // exact in f32, so a multiply-then-add differs from the fused order.
    let dev = Device::Cpu;
    let has = std::arch::is_x86_feature_detected!("avx512f");
    // (batch, m, k, n, left operand stored transposed, right operand stored transposed)
    for &(batch, m, k, n, a_t, b_t) in &[
        (1, 300, 512, 16, false, true), // a step's logits, W · hᵀ: a · b, 16-column tiles
        (2, 100, 513, 33, true, false), // a · b, 32-column tiles; blocks 257 + 256; 8⅓ groups
        (1, 12, 3, 300, false, false),  // k = 3: a · b, one group of rows
        (1, 300, 600, 300, true, true), // a · b, two passes of columns (256 + 44), both strided
        (1, 14, 64, 300, false, false), // (bᵀ · aᵀ)ᵀ, 16-column tiles
        (1, 40, 1025, 70, false, true), // (bᵀ · aᵀ)ᵀ, 32-column tiles; blocks of 342, 342, 341
        (1, 12, 50, 24, false, true),   // the smallest: 12 rows, 288 elements, (bᵀ · aᵀ)ᵀ
        (1, 11, 64, 200, false, false), // 11 rows: gemm
    ] {
        let spread = |len: usize, seed: u64| -> Vec<f32> {
            values(len, seed)
                .iter()
                .enumerate()
                .map(|(i, v)| v * 2f32.powi((i % 7) as i32 - 3) * (1.0 + 1e-3 * (i % 11) as f32))
                .collect()
        };
        let mut a32 = spread(batch * m * k, 41);
        a32[..k].iter_mut().for_each(|x| *x = 1.0);
        let mut b32 = spread(batch * k * n, 42);
        for t in 0..k {
            b32[t * n] = [2f32.powi(24), 1.0, 1.0, -(2f32.powi(24))]
                .get(t)
                .copied()
                .unwrap_or(0.0);
        }
        let a = stored(
            Tensor::from_vec(a32.clone(), (batch, m, k), &dev).unwrap(),
            a_t,
        );
        let b = stored(
            Tensor::from_vec(b32.clone(), (batch, k, n), &dev).unwrap(),
            b_t,
        );
        let want: Vec<f32> = (0..batch * m * n)
            .map(|e| {
                let (s, i, j) = (e / (m * n), e / n % m, e % n);
                let row = &a32[(s * m + i) * k..][..k];
                let col: Vec<f32> = (0..k).map(|t| b32[(s * k + t) * n + j]).collect();
                fma_order_sum(row, &col)
            })
            .collect();
        let unfused: Vec<f32> = (0..m * n)
            .map(|e| {
                (0..k)
                    .map(|t| a32[e / n * k + t] * b32[t * n + e % n])
                    .sum()
            })
            .collect();
        assert_ne!(
            bits(&want[..m * n]),
            bits(&unfused),
            "({m}, {k}, {n}): the fused order differs from multiply-then-add"
        );
        if k >= 4 {
            assert_eq!(
                want[0], 0.0,
                "({m}, {k}, {n}): element 0 is 0 in order, 2 exactly"
            );
        }
        let paths = (has, "the AVX-512 path", "gemm");
        let switch = candle_core::cpu_backend::use_avx512_f32_products;
        for (path, got) in on_both_paths(&a, &b, switch, paths) {
            assert_eq!(
                bits(&got),
                bits(&want),
                "({batch}, {m}, {k}, {n}) transposed ({a_t}, {b_t}) on {path}"
            );
        }
    }
}

/// Every element of `t`, widened to f32, in row-major order.
fn flat(t: &Tensor) -> Vec<f32> {
    t.to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

/// The bits of each value.
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Each value rounded to bf16 (candle's conversion), widened back.
fn rounded_to_bf16(v: &[f32]) -> Vec<f32> {
    flat(
        &Tensor::new(v, &Device::Cpu)
            .unwrap()
            .to_dtype(DType::BF16)
            .unwrap(),
    )
}

/// `a (b, m, k) · b (b, k, n)` summed in f64 over the operands' values (a second path).
fn product_f64(a: &[f32], b: &[f32], (batch, m, n, k): (usize, usize, usize, usize)) -> Vec<f64> {
    let mut out = Vec::with_capacity(batch * m * n);
    for s in 0..batch {
        for i in 0..m {
            for j in 0..n {
                let sum: f64 = (0..k)
                    .map(|t| f64::from(a[(s * m + i) * k + t]) * f64::from(b[(s * k + t) * n + j]))
                    .sum();
                out.push(sum);
            }
        }
    }
    out
}

#[test]
fn bf16_products_are_the_f32_sum_of_their_values_rounded_once_on_every_path() {
    // Upstream widened both operands whole; the patch computes a product with ≤ 16 rows (or
    // columns) against a weight stored along k as dot products, one with ≤ 16 rows against a
    // weight stored along n as running sums over k, and any other in panels of the right
    // operand through the f32 gemm (read along k or along n). Every element must be the exact sum rounded to bf16,
    // give or take the f32 sum's own rounding: within one bf16 step of the f64 sum.
    let dev = Device::Cpu;
    // (batch, m, k, n, right operand stored (n, k) and transposed)
    for &(batch, m, k, n, transposed) in &[
        (1, 1, 2048, 300, true), // a decoding step's linear layer: dots over the weight's rows
        (1, 3, 700, 1100, false), // the weight stored transposed: running sums over k
        (1, 16, 70, 257, true),  // the most rows the dot path takes
        (1, 300, 600, 3, false), // W · hᵀ: dots over the left operand's rows
        (3, 1, 64, 40, true),    // q · Kᵀ over a cache, per batch
        (1, 17, 90, 70, true),   // one row too many: one panel through gemm
        (2, 40, 50, 100_000, false), // several panels of the right operand
    ] {
        let a32: Vec<f32> = values(batch * m * k, 11).iter().map(|v| v / 16.0).collect();
        let b32: Vec<f32> = values(batch * k * n, 12).iter().map(|v| v / 16.0).collect();
        let a = Tensor::from_vec(a32, (batch, m, k), &dev)
            .unwrap()
            .to_dtype(DType::BF16)
            .unwrap();
        let b_kn = Tensor::from_vec(b32, (batch, k, n), &dev)
            .unwrap()
            .to_dtype(DType::BF16)
            .unwrap();
        let b = if transposed {
            b_kn.transpose(1, 2)
                .unwrap()
                .contiguous()
                .unwrap()
                .transpose(1, 2)
                .unwrap()
        } else {
            b_kn.clone()
        };
        assert_eq!(flat(&b), flat(&b_kn));
        let got = a.matmul(&b).unwrap();
        assert_eq!(got.dtype(), DType::BF16);
        let want = product_f64(&flat(&a), &flat(&b_kn), (batch, m, n, k));
        let got = flat(&got);
        let scale: f64 = want.iter().map(|w| w.abs()).fold(0.0, f64::max);
        for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
            // Half a bf16 step of the value (2⁻⁸ relative) for the rounding, a margin for
            // the f32 sum's rounding against the f64 one.
            let tol = w.abs() * 2f64.powi(-8) * 1.01 + scale * 1e-6;
            assert!(
                (f64::from(g) - w).abs() <= tol,
                "({batch}, {m}, {k}) x ({batch}, {k}, {n}), transposed {transposed}: element {i} is {g}, the sum {w}"
            );
        }
        // The same bits with two threads (the dot products and gemm split their work).
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let on_pool = pool.install(|| flat(&a.matmul(&b).unwrap()));
        assert_eq!(
            bits(&on_pool),
            bits(&got),
            "({batch}, {m}, {k}, {n}) on two threads"
        );
    }
}

#[test]
fn a_bf16_decoding_product_sums_its_terms_in_the_documented_order() {
    // The dot-product path (`bf16_matmul.rs`): lane l adds the products of the indices ≡ l
    // (mod 32) in order, multiply then add; then the lanes pairwise (+16, +8, +4, +2, +1); then
    // one rounding to bf16. Row 0 of the weight tells orders apart: ±2²⁴ at indices 0 and 32
    // swallow every 1 added between them in one running sum (2²⁴ + 1 rounds to 2²⁴), so a serial
    // sum gives 42, sixteen lanes 72 and the documented order the exact 73; rows 1 and 2 are
    // spread values.
    let dev = Device::Cpu;
    let k = 75; // two full rounds of 32 lanes and a tail of 11
    let to_bf16 = |v: Vec<f32>, shape: (usize, usize)| {
        Tensor::from_vec(v, shape, &dev)
            .unwrap()
            .to_dtype(DType::BF16)
            .unwrap()
    };
    let mut cancelling = vec![1f32; k];
    cancelling[0] = 2f32.powi(24);
    cancelling[32] = -(2f32.powi(24));
    let spread = |seed: u64| -> Vec<f32> {
        values(k, seed)
            .iter()
            .enumerate()
            .map(|(i, v)| v * 2f32.powi((i % 8) as i32 - 4))
            .collect()
    };
    let x = to_bf16(vec![1f32; k], (1, k));
    // A weight (n, k) stored row-major and used transposed, as `x · Wᵀ`.
    let w = to_bf16([cancelling, spread(22), spread(23)].concat(), (3, k));
    let got = x.matmul(&w.t().unwrap()).unwrap();
    let (xs, ws) = (flat(&x), flat(&w));
    let want: Vec<f32> = (0..3)
        .map(|j| {
            let mut lanes = [0f32; 32];
            for (i, &xi) in xs.iter().enumerate() {
                lanes[i % 32] += xi * ws[j * k + i];
            }
            let mut width = 16;
            while width > 0 {
                for l in 0..width {
                    lanes[l] += lanes[l + width];
                }
                width /= 2;
            }
            lanes[0]
        })
        .collect();
    let want = rounded_to_bf16(&want);
    assert_eq!(want[0], 73.0);
    assert_eq!(bits(&flat(&got)), bits(&want));
    // One column alone takes the decoding step's kernel, which widens in registers.
    let one = x.matmul(&w.narrow(0, 0, 1).unwrap().t().unwrap()).unwrap();
    assert_eq!(bits(&flat(&one)), bits(&want[..1]));
}

/// A panel product's element in the order `bf16_matmul/pairs.rs` documents: k in ⌈k / 512⌉
/// blocks of an even length (the last shorter), each summed from zero adding index 2p + 1 and then
/// 2p of every pair, the blocks added in order; subnormal inputs as zero; one rounding to bf16.
fn pair_order_sum(a: &[f32], b: &[f32]) -> f32 {
    let k = a.len();
    let daz = |x: f32| if x.abs() < f32::MIN_POSITIVE { 0.0 } else { x };
    let count = k.div_ceil(512).max(1);
    let len = k.div_ceil(count).next_multiple_of(2);
    let mut total: Option<f32> = None;
    for k0 in (0..k).step_by(len) {
        let end = (k0 + len).min(k);
        let mut acc = 0f32;
        for p in (k0..end).step_by(2) {
            if p + 1 < end {
                acc += daz(a[p + 1]) * daz(b[p + 1]);
            }
            acc += daz(a[p]) * daz(b[p]);
        }
        total = Some(total.map_or(acc, |t| t + acc));
    }
    total.unwrap_or(0.0)
}

#[test]
fn a_bf16_panel_product_sums_its_pairs_in_the_documented_order_with_and_without_bf16_instructions()
{
    // Products with more than 16 rows and columns run on `vdpbf16ps` where the CPU has AVX-512
    // BF16 (as `a · b` or as `(bᵀ · aᵀ)ᵀ`, whichever moves fewer elements: both occur below) and
    // through the widened f32 gemm elsewhere; both must give the documented order's bits.
    // Column 0 of the right operand tells orders apart: 2²⁴, 1, 1, −2²⁴ against a row of ones
    // gives 1 pair by pair (1 + 2²⁴ rounds to 2²⁴, − 2²⁴, + 1), 0 serially and 2 exactly. One
    // subnormal input in each operand must count as zero.
    let dev = Device::Cpu;
    let has = std::arch::is_x86_feature_detected!("avx512bf16");
    // (m, k, n, left operand stored transposed, right operand stored transposed)
    for &(m, k, n, a_t, b_t) in &[
        (17, 3, 17, false, false), // the smallest shapes the pair path takes; odd k
        (40, 1025, 70, false, true), // three blocks of 342, 342, 341
        (100, 513, 33, true, false), // two blocks of 258 and 255, both operands strided
        (30, 600, 300, true, true), // two blocks, several tiles of columns
        (200, 65, 40, false, true), // the right operand packed from its columns along k
    ] {
        let spread = |len: usize, seed: u64| -> Vec<f32> {
            values(len, seed)
                .iter()
                .enumerate()
                .map(|(i, v)| v * 2f32.powi((i % 7) as i32 - 3))
                .collect()
        };
        let mut a32 = spread(m * k, 31);
        a32[..k].iter_mut().for_each(|x| *x = 1.0);
        a32[k + 1] = 1e-39; // subnormal
        let mut b32 = spread(k * n, 32);
        for (t, x) in [2f32.powi(24), 1.0, 1.0, -(2f32.powi(24))]
            .iter()
            .enumerate()
            .take(k)
        {
            b32[t * n] = *x;
        }
        b32[n + 1] = -1e-39;
        let bf16 = |v: Vec<f32>, shape: (usize, usize)| {
            Tensor::from_vec(v, shape, &dev)
                .unwrap()
                .to_dtype(DType::BF16)
                .unwrap()
        };
        let a = stored(bf16(a32, (m, k)), a_t);
        let b = stored(bf16(b32, (k, n)), b_t);
        let (af, bf) = (flat(&a), flat(&b));
        let want: Vec<f32> = (0..m * n)
            .map(|e| {
                let (i, j) = (e / n, e % n);
                let col: Vec<f32> = (0..k).map(|t| bf[t * n + j]).collect();
                pair_order_sum(&af[i * k..(i + 1) * k], &col)
            })
            .collect();
        if k >= 4 {
            let serial: f32 = (0..k).map(|t| af[t] * bf[t * n]).sum();
            assert_ne!(
                want[0].to_bits(),
                serial.to_bits(),
                "({m}, {k}, {n}): element 0 tells orders apart"
            );
        }
        let want = rounded_to_bf16(&want);
        let paths = (has, "vdpbf16ps", "the portable path");
        let switch = candle_core::cpu_backend::use_bf16_instructions;
        for (path, got) in on_both_paths(&a, &b, switch, paths) {
            assert_eq!(
                bits(&got),
                bits(&want),
                "({m}, {k}, {n}) transposed ({a_t}, {b_t}) on {path}"
            );
        }
    }
}

/// `t` converted to `dtype`, flattened, each element as `bits` reads it.
fn converted_bits<T: candle_core::WithDType, B>(
    t: &Tensor,
    dtype: DType,
    bits: impl Fn(&T) -> B,
) -> Vec<B> {
    let c = t.to_dtype(dtype).unwrap().flatten_all().unwrap();
    c.to_vec1::<T>().unwrap().iter().map(bits).collect()
}

#[test]
fn bf16_conversions_give_the_bits_of_half_for_every_bf16_and_for_edge_and_random_f32s() {
    // The patch converts contiguous tensors without `half`'s branches, in parallel chunks; a
    // strided tensor keeps the element-by-element map. Both must give `half`'s bits: every one of
    // the 65 536 bf16 (NaNs made quiet) widened, and f32 edge cases (NaNs, infinities, zeros,
    // ties either way, subnormals, the largest finite that rounds to infinity) and random bit
    // patterns rounded.
    use half::bf16;
    let dev = Device::Cpu;
    let every: Vec<bf16> = (0..=u16::MAX).map(bf16::from_bits).collect();
    let bf = Tensor::new(every.as_slice(), &dev).unwrap();
    let want: Vec<u32> = every.iter().map(|x| x.to_f32().to_bits()).collect();
    let widened = |t: &Tensor| converted_bits(t, DType::F32, |x: &f32| x.to_bits());
    assert_eq!(widened(&bf), want, "contiguous");
    // (256, 256) transposed: element (i, j) is every[j * 256 + i].
    let strided = bf.reshape((256, 256)).unwrap().t().unwrap();
    let want_t: Vec<u32> = (0..65536)
        .map(|e| want[(e % 256) * 256 + e / 256])
        .collect();
    assert_eq!(widened(&strided), want_t, "strided");

    let mut bits: Vec<u32> = vec![
        0x7fc0_0000,
        0x7f80_0001,
        0xffff_ffff,
        0x7f80_0000,
        0xff80_0000,
        0,
        0x8000_0000,
        0x3f80_8000,
        0x3f81_8000,
        0x3f80_8001,
        0x3f81_7fff,
        0x0000_0001,
        0x0000_8000,
        0x807f_ffff,
        0x7f7f_ffff,
        0x7f7f_8000,
        0x7f7f_7fff,
        0xff7f_ffff,
    ];
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    bits.extend((0..200_000).map(|_| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 16) as u32
    }));
    let values: Vec<f32> = bits.iter().map(|&b| f32::from_bits(b)).collect();
    let want: Vec<u16> = values
        .iter()
        .map(|&x| bf16::from_f32(x).to_bits())
        .collect();
    let f = Tensor::new(values.as_slice(), &dev).unwrap();
    let rounded = |t: &Tensor| converted_bits(t, DType::BF16, |x: &bf16| x.to_bits());
    assert_eq!(rounded(&f), want, "contiguous");
    let n = values.len() / 2;
    let pairs = f
        .narrow(0, 0, 2 * n)
        .unwrap()
        .reshape((n, 2))
        .unwrap()
        .t()
        .unwrap();
    let want_t: Vec<u16> = (0..2 * n).map(|e| want[(e % n) * 2 + e / n]).collect();
    assert_eq!(rounded(&pairs), want_t, "strided");
}

#[test]
fn transposed_tensors_made_contiguous_hold_every_element_in_place() {
    let dev = Device::Cpu;
    let (a, b, c) = (4, 6, 5);
    let xs = values(a * b * c, 6);
    let x = Tensor::from_vec(xs.clone(), (a, b, c), &dev).unwrap();
    // (a, b, c) → (c, b, a): every indexed dimension strided.
    let t = x.permute((2, 1, 0)).unwrap().contiguous().unwrap();
    let got = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    for k in 0..c {
        for j in 0..b {
            for i in 0..a {
                assert_eq!(got[(k * b + j) * a + i], xs[(i * b + j) * c + k]);
            }
        }
    }
    // A 2-D transpose with a trailing dimension of size 1 and an offset view.
    let y = Tensor::from_vec(xs.clone(), (a * b, c, 1), &dev).unwrap();
    let yt = y.narrow(0, 2, 7).unwrap().transpose(0, 1).unwrap();
    let got = yt
        .contiguous()
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    for k in 0..c {
        for r in 0..7 {
            assert_eq!(got[k * 7 + r], xs[(r + 2) * c + k]);
        }
    }
}

/// `e` without the backtrace wrapper that `RUST_BACKTRACE` adds.
fn without_backtrace(e: candle_core::Error) -> candle_core::Error {
    match e {
        candle_core::Error::WithBacktrace { inner, .. } => *inner,
        e => e,
    }
}

/// A float-only unary op on an integer tensor is refused with `UnsupportedDTypeForOp` (upstream
/// reached a `todo!` and panicked); integer-capable ops still run, and float tensors are unchanged.
#[test]
fn float_only_unary_ops_refuse_integer_tensors_instead_of_panicking() {
    let dev = &Device::Cpu;
    let ints = Tensor::new(&[1u32, 4, 9], dev).unwrap();
    for (name, result) in [
        ("exp", ints.exp()),
        ("sqrt", ints.sqrt()),
        ("neg", ints.neg()),
        ("sqr", ints.sqr()),
    ] {
        match result.map_err(without_backtrace) {
            Err(candle_core::Error::UnsupportedDTypeForOp(candle_core::DType::U32, op)) => {
                assert_eq!(op, name)
            }
            Err(other) => panic!("{name} on u32: another error: {other}"),
            Ok(t) => panic!("{name} on u32 gave {t}"),
        }
    }
    let i64s = Tensor::new(&[-2i64, 3], dev).unwrap();
    assert_eq!(i64s.abs().unwrap().to_vec1::<i64>().unwrap(), [2, 3]);
    let floats = Tensor::new(&[1f32, 4.0, 9.0], dev).unwrap();
    assert_eq!(
        floats.sqrt().unwrap().to_vec1::<f32>().unwrap(),
        [1.0, 2.0, 3.0]
    );
}
