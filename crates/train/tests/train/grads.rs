//! Gradient accumulation and clipping.

use crate::common::{batch, Mlp};
use candle_core::{Device, Tensor, Var};
use focusdrive_train::{clip_grad_norm, Grads, Param, TrainError};

#[test]
fn two_half_micro_batches_equal_the_mean_loss_gradient() -> focusdrive_train::Result<()> {
    let mlp = Mlp::new()?;
    let (x1, y1) = batch(0)?;
    let (x2, y2) = batch(1)?;
    let mut acc = Grads::new();
    for (x, y) in [(&x1, &y1), (&x2, &y2)] {
        acc.add(&mlp.loss(x, y)?.backward()?, &mlp.params(), 0.5)?;
    }
    let x = Tensor::cat(&[&x1, &x2], 0)?;
    let y = Tensor::cat(&[&y1, &y2], 0)?;
    let mut full = Grads::new();
    full.add(&mlp.loss(&x, &y)?.backward()?, &mlp.params(), 1.0)?;
    assert_eq!(acc.len(), 4);
    for p in mlp.params() {
        let (a, f) = (acc.get(p).expect("grad"), full.get(p).expect("grad"));
        let d = (a - f)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
        let scale = f.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
        assert!(scale > 1e-3, "`{}` has a real gradient", p.name);
        assert!(d <= 1e-6, "`{}`: max |Δ| {d:e}", p.name);
    }
    Ok(())
}

#[test]
fn params_outside_the_graph_get_no_gradient() -> focusdrive_train::Result<()> {
    let dev = Device::Cpu;
    let used = Param::new("used", Var::new(&[1.0f32, 2.0], &dev)?);
    let unused = Param::new("unused", Var::new(&[3.0f32], &dev)?);
    let mut grads = Grads::new();
    let loss = used.var.as_tensor().sqr()?.sum_all()?;
    grads.add(&loss.backward()?, &[&used, &unused], 1.0)?;
    assert_eq!(grads.len(), 1);
    assert!(grads.get(&unused).is_none());
    assert_eq!(
        grads.get(&used).expect("grad").to_vec1::<f32>()?,
        [2.0, 4.0]
    );
    Ok(())
}

#[test]
fn clipping_scales_to_max_norm_and_leaves_small_gradients() -> focusdrive_train::Result<()> {
    let dev = Device::Cpu;
    let a = Param::new("a", Var::new(&[3.0f32], &dev)?);
    let b = Param::new("b", Var::new(&[0.0f32, 0.0], &dev)?);
    let mut grads = Grads::new();
    grads.accumulate(&a, Tensor::new(&[3.0f32], &dev)?)?;
    grads.accumulate(&b, Tensor::new(&[0.0f32, 4.0], &dev)?)?;
    assert_eq!(clip_grad_norm(&mut grads, 1.0)?, 5.0);
    let clipped = grads.get(&b).expect("grad").to_vec1::<f32>()?;
    assert!((clipped[1] - 0.8).abs() < 1e-6, "{clipped:?}");
    // Now below the limit: unchanged.
    assert!((clip_grad_norm(&mut grads, 10.0)? - 1.0).abs() < 1e-6);
    assert_eq!(grads.get(&b).expect("grad").to_vec1::<f32>()?, clipped);
    Ok(())
}

#[test]
fn non_finite_norm_and_bad_shapes_are_errors() -> focusdrive_train::Result<()> {
    let dev = Device::Cpu;
    let a = Param::new("a", Var::new(&[1.0f32, 2.0], &dev)?);
    let mut grads = Grads::new();
    let err = grads
        .accumulate(&a, Tensor::new(&[1.0f32], &dev)?)
        .unwrap_err();
    assert!(
        err.to_string().contains("`a`") && err.to_string().contains("[1]"),
        "{err}"
    );
    grads.accumulate(&a, Tensor::new(&[f32::NAN, 1.0], &dev)?)?;
    let err = clip_grad_norm(&mut grads, 1.0).unwrap_err();
    assert!(
        matches!(err, TrainError::NonFiniteNorm { norm } if norm.is_nan()),
        "{err}"
    );
    assert!(err.to_string().contains("NaN"), "{err}");
    Ok(())
}
