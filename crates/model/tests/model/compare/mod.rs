//! Tensor comparisons shared by the model's test modules.

use candle_core::{DType, Device, Tensor};

/// max |t| (f32).
pub fn max_abs(t: &Tensor) -> f32 {
    t.to_dtype(DType::F32)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Σ |t| (f32), e.g. the size of a gradient.
pub fn abs_sum(t: &Tensor) -> f32 {
    t.to_dtype(DType::F32)
        .unwrap()
        .abs()
        .unwrap()
        .sum_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// max |a − b| in f32 (on the CPU, wherever each lives); the shapes must agree.
pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims(), "shapes differ");
    let cpu = |t: &Tensor| {
        t.to_device(&Device::Cpu)
            .unwrap()
            .to_dtype(DType::F32)
            .unwrap()
    };
    max_abs(&(cpu(a) - cpu(b)).unwrap())
}

/// max |a − b| / max |b|, the error relative to the reference's scale.
pub fn rel_err(a: &Tensor, b: &Tensor) -> f32 {
    let scale = max_abs(b);
    assert!(scale > 0.0, "reference is all zeros");
    max_abs_diff(a, b) / scale
}
