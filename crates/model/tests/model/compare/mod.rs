//! Tensor comparisons shared by the model's test modules.

use candle_core::{DType, Tensor};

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

/// max |a − b| in f32; the shapes must agree.
pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims(), "shapes differ");
    let a = a.to_dtype(DType::F32).unwrap();
    max_abs(&(a - b.to_dtype(DType::F32).unwrap()).unwrap())
}

/// max |a − b| / max |b|, the error relative to the reference's scale.
pub fn rel_err(a: &Tensor, b: &Tensor) -> f32 {
    let scale = max_abs(b);
    assert!(scale > 0.0, "reference is all zeros");
    max_abs_diff(a, b) / scale
}
