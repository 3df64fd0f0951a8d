//! Tests of the gaze adapter and loss: golden cases from PyTorch (`tools/golden/gaze_adapter.py`,
//! committed under `tests/fixtures/gaze-adapter`), gradients, z-score, interpolation, errors.

use crate::compare;

use candle_core::{DType, Device, IndexOp, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use compare::{abs_sum, rel_err};
use focusdrive_model::gaze::{
    bilinear_matrix, gaze_loss, heatmap_u8, resize_bilinear, sigmoid, zscore, GazeAdapter,
    GazeAdapterConfig, KL_WEIGHT,
};
use std::collections::HashMap;
use std::path::Path;

struct Golden {
    tensors: HashMap<String, Tensor>,
    meta: serde_json::Value,
}

fn golden() -> Golden {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gaze-adapter");
    let tensors = candle_core::safetensors::load(dir.join("reference.safetensors"), &Device::Cpu)
        .expect("reference.safetensors loads");
    let text = std::fs::read_to_string(dir.join("cases.json")).expect("cases.json reads");
    let meta = serde_json::from_str(&text).expect("cases.json parses");
    Golden { tensors, meta }
}

impl Golden {
    fn get(&self, name: &str) -> &Tensor {
        self.tensors
            .get(name)
            .unwrap_or_else(|| panic!("fixture has no tensor `{name}`"))
    }
}

fn usizes(v: &serde_json::Value) -> Vec<usize> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_u64().expect("integer") as usize)
        .collect()
}

fn trainable(cfg: &GazeAdapterConfig) -> (VarMap, GazeAdapter) {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let adapter = GazeAdapter::new(cfg, vb.pp("gaze_adapter")).expect("adapter builds");
    (varmap, adapter)
}

#[test]
fn adapter_logits_loss_and_gradients_match_pytorch() {
    let g = golden();
    for (name, case) in g.meta["adapters"].as_object().expect("adapters") {
        let grid = usizes(&case["grid"]);
        let out = usizes(&case["out_size"]);
        let cfg = GazeAdapterConfig {
            channels: case["channels"].as_u64().unwrap() as usize,
            out_size: [out[0], out[1]],
        };
        let (varmap, adapter) = trainable(&cfg);
        let vars: Vec<(String, Var)> = {
            let data = varmap.data().lock().unwrap();
            let mut v: Vec<_> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        assert_eq!(
            vars.len(),
            10,
            "{name}: five convolutions, weight and bias each"
        );
        for (key, var) in &vars {
            let short = key
                .strip_prefix("gaze_adapter.")
                .expect("rooted at gaze_adapter");
            var.set(g.get(&format!("{name}.weights.{short}"))).unwrap();
        }
        let z = Var::from_tensor(g.get(&format!("{name}.z"))).unwrap();
        let logits = adapter.forward(z.as_tensor(), (grid[0], grid[1])).unwrap();
        assert_eq!(
            logits.dims(),
            &[case["batch"].as_u64().unwrap() as usize, out[0], out[1]]
        );

        // Logits at the sampled rows and columns.
        let idx = |key: &str| {
            let v: Vec<u32> = usizes(&case[key]).iter().map(|&i| i as u32).collect();
            Tensor::new(v, &Device::Cpu).unwrap()
        };
        let sub = logits
            .index_select(&idx("rows"), 1)
            .unwrap()
            .index_select(&idx("cols"), 2)
            .unwrap();
        let e_logits = rel_err(&sub, g.get(&format!("{name}.logits")));

        // Loss against the 8-bit target / 255.
        let target = (g
            .get(&format!("{name}.target_u8"))
            .to_dtype(DType::F32)
            .unwrap()
            / 255.0)
            .unwrap();
        let loss = gaze_loss(&logits, &target).unwrap();
        let bce = loss.bce.to_scalar::<f32>().unwrap() as f64;
        let kl = loss.kl.to_scalar::<f32>().unwrap() as f64;
        let (bce_ref, kl_ref) = (case["bce"].as_f64().unwrap(), case["kl"].as_f64().unwrap());
        let e_bce = ((bce - bce_ref) / bce_ref).abs();
        let e_kl = ((kl - kl_ref) / kl_ref).abs();

        // Gradients of bce + 0.5·kl w.r.t. z and every parameter.
        let grads = loss.total(KL_WEIGHT).unwrap().backward().unwrap();
        let e_gz = rel_err(
            grads.get(z.as_tensor()).expect("z has a gradient"),
            g.get(&format!("{name}.grad.z")),
        );
        let mut e_gw = 0f32;
        for (key, var) in &vars {
            let short = key.strip_prefix("gaze_adapter.").unwrap();
            let grad = grads
                .get(var.as_tensor())
                .expect("parameter has a gradient");
            e_gw = e_gw.max(rel_err(grad, g.get(&format!("{name}.grad.{short}"))));
        }
        eprintln!(
            "{name}: rel err logits {e_logits:.2e}, bce {e_bce:.2e}, kl {e_kl:.2e}, \
             grad z {e_gz:.2e}, grad params {e_gw:.2e}"
        );
        assert!(e_logits < 1e-5, "{name}: logits rel err {e_logits}");
        assert!(
            e_bce < 1e-5 && e_kl < 1e-5,
            "{name}: bce {bce} vs {bce_ref}, kl {kl} vs {kl_ref}"
        );
        assert!(e_gz < 3e-5, "{name}: grad z rel err {e_gz}");
        assert!(e_gw < 3e-5, "{name}: grad params rel err {e_gw}");
    }
}

#[test]
fn bilinear_matrix_matches_pytorch_interpolate() {
    let g = golden();
    for pair in g.meta["interp"].as_array().unwrap() {
        let p = usizes(pair);
        let (n_in, n_out) = (p[0], p[1]);
        let a =
            Tensor::from_vec(bilinear_matrix(n_in, n_out), (n_out, n_in), &Device::Cpu).unwrap();
        let reference = g.get(&format!("interp.{n_in}_{n_out}"));
        let diff = (a - reference).unwrap().abs().unwrap().max_all().unwrap();
        let diff = diff.to_scalar::<f32>().unwrap();
        assert!(diff < 1e-6, "{n_in} → {n_out}: max |Δ| {diff}");
    }
}

#[test]
fn bilinear_matrix_rows_sum_to_one_and_equal_sizes_give_identity() {
    for (n_in, n_out) in [
        (1, 1),
        (1, 5),
        (5, 1),
        (18, 36),
        (144, 256),
        (576, 256),
        (7, 3),
    ] {
        let a = bilinear_matrix(n_in, n_out);
        assert_eq!(a.len(), n_in * n_out);
        for (i, row) in a.chunks_exact(n_in).enumerate() {
            let s: f32 = row.iter().sum();
            assert!(
                (s - 1.0).abs() < 1e-6,
                "{n_in} → {n_out}: row {i} sums to {s}"
            );
            assert!(
                row.iter().all(|&w| w >= 0.0),
                "{n_in} → {n_out}: row {i} {row:?}"
            );
        }
    }
    for n in [1, 2, 7, 32] {
        let a = bilinear_matrix(n, n);
        for i in 0..n {
            for j in 0..n {
                assert_eq!(
                    a[i * n + j],
                    if i == j { 1.0 } else { 0.0 },
                    "n = {n} ({i}, {j})"
                );
            }
        }
    }
}

#[test]
fn resize_doubles_a_ramp_like_pytorch_bilinear() {
    // Upscaling 0, 1, 2 by 2 (align_corners=False): source coordinate (i + ½)/2 − ½, clamped
    // at 0 → samples 0, 0.25, 0.75, 1.25, 1.75, 2 (torch gives the same on this input).
    let x = Tensor::new(&[0f32, 1.0, 2.0], &Device::Cpu)
        .unwrap()
        .reshape((1, 1, 1, 3))
        .unwrap();
    let y = resize_bilinear(&x, (2, 6)).unwrap();
    let row: Vec<f32> = y.i((0, 0, 1)).unwrap().to_vec1().unwrap();
    assert_eq!(row, vec![0.0, 0.25, 0.75, 1.25, 1.75, 2.0]);
    let col: Vec<f32> = y.i((0, 0, .., 4)).unwrap().to_vec1().unwrap();
    assert_eq!(col, vec![1.75, 1.75]);
}

#[test]
fn every_adapter_parameter_receives_a_nonzero_gradient() {
    let cfg = GazeAdapterConfig::default();
    let (varmap, adapter) = trainable(&cfg);
    let z = Tensor::randn(0f32, 1.0, (2, 18 * 32), &Device::Cpu).unwrap();
    let logits = adapter.forward(&z, (18, 32)).unwrap();
    assert_eq!(logits.dims(), &[2, 256, 256]);
    let target = Tensor::rand(0f32, 1.0, (2, 256, 256), &Device::Cpu).unwrap();
    let loss = gaze_loss(&logits, &target)
        .unwrap()
        .total(KL_WEIGHT)
        .unwrap();
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    assert_eq!(data.len(), 10);
    for (name, var) in data.iter() {
        let grad = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{name}: no gradient"));
        let norm = abs_sum(grad);
        assert!(norm.is_finite() && norm > 0.0, "{name}: |grad| sum {norm}");
    }
}

fn stats(x: &Tensor) -> (f64, f64) {
    let v: Vec<f32> = x.flatten_all().unwrap().to_vec1().unwrap();
    let n = v.len() as f64;
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn zscore_gives_mean_zero_and_unit_unbiased_std() {
    let z = Tensor::randn(0f32, 1.0, (3, 576), &Device::Cpu)
        .unwrap()
        .affine(40.0, 7.0)
        .unwrap();
    let zt = zscore(&z).unwrap();
    for b in 0..3 {
        let (_, s_in) = stats(&z.i(b).unwrap());
        let (mean, std) = stats(&zt.i(b).unwrap());
        assert!(mean.abs() < 1e-6, "row {b}: mean {mean}");
        // The ε shrinks the std by s / (s + 1e-6): a relative effect of 1e-6 / s.
        let expected = s_in / (s_in + 1e-6);
        assert!(
            (std - expected).abs() < 1e-5,
            "row {b}: std {std}, expected {expected}"
        );
    }
}

#[test]
fn zscore_of_a_constant_row_is_zero_not_nan() {
    let z = Tensor::full(3.5f32, (2, 10), &Device::Cpu).unwrap();
    let v: Vec<f32> = zscore(&z)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert!(v.iter().all(|&x| x == 0.0), "{v:?}");
}

/// Regression: a fresh PaDT projector gives P ≡ 0, so z ≡ 0 at the first step; torch's
/// backward is NaN there, ours must let training start (the limit of the s branch is 0).
#[test]
fn zscore_backward_of_a_constant_row_is_finite() {
    let z = Var::zeros((1, 6), DType::F32, &Device::Cpu).unwrap();
    let w = Tensor::new(&[[1f32, -2.0, 0.5, 3.0, 0.0, -1.0]], &Device::Cpu).unwrap();
    let loss = (zscore(z.as_tensor()).unwrap() * &w)
        .unwrap()
        .sum_all()
        .unwrap();
    let g: Vec<f32> = loss
        .backward()
        .unwrap()
        .get(z.as_tensor())
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    // d/dz of Σ w·(z − μ)/(s + ε) at s = 0 is (w − mean(w)) / ε.
    let mean = w.mean_all().unwrap().to_scalar::<f32>().unwrap();
    let want: Vec<f32> = w
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
        .iter()
        .map(|x| (x - mean) / 1e-6)
        .collect();
    for (a, b) in g.iter().zip(&want) {
        assert!(
            a.is_finite() && (a - b).abs() <= 1e-3 * b.abs().max(1.0),
            "{g:?} vs {want:?}"
        );
    }
}

#[test]
fn zscore_of_one_score_is_an_error() {
    let z = Tensor::zeros((2, 1), DType::F32, &Device::Cpu).unwrap();
    let msg = zscore(&z).unwrap_err().to_string();
    assert!(
        msg.contains("[2, 1]") && msg.contains("at least 2"),
        "{msg}"
    );
}

#[test]
fn shape_errors_name_the_values_seen() {
    let cfg = GazeAdapterConfig {
        channels: 2,
        out_size: [16, 16],
    };
    let (_, adapter) = trainable(&cfg);
    let z = Tensor::zeros((1, 575), DType::F32, &Device::Cpu).unwrap();
    let msg = adapter.forward(&z, (18, 32)).unwrap_err().to_string();
    assert!(
        msg.contains("575") && msg.contains("576") && msg.contains("18 × 32"),
        "{msg}"
    );
    let z3 = Tensor::zeros((1, 2, 576), DType::F32, &Device::Cpu).unwrap();
    let msg = adapter.forward(&z3, (18, 32)).unwrap_err().to_string();
    assert!(msg.contains("[1, 2, 576]"), "{msg}");

    let a = Tensor::zeros((1, 4, 4), DType::F32, &Device::Cpu).unwrap();
    let b = Tensor::zeros((1, 4, 5), DType::F32, &Device::Cpu).unwrap();
    let msg = gaze_loss(&a, &b).unwrap_err().to_string();
    assert!(
        msg.contains("[1, 4, 4]") && msg.contains("[1, 4, 5]"),
        "{msg}"
    );
    let raw = Tensor::full(255f32, (1, 4, 4), &Device::Cpu).unwrap();
    let msg = gaze_loss(&a, &raw).unwrap_err().to_string();
    assert!(msg.contains("255") && msg.contains("[0, 1]"), "{msg}");
    let msg = heatmap_u8(&a).unwrap_err().to_string();
    assert!(msg.contains("[1, 4, 4]") && msg.contains("(H, W)"), "{msg}");

    let bad = GazeAdapterConfig {
        channels: 0,
        out_size: [256, 256],
    };
    let vb = VarBuilder::from_varmap(&VarMap::new(), DType::F32, &Device::Cpu);
    let msg = GazeAdapter::new(&bad, vb).unwrap_err().to_string();
    assert!(msg.contains("channels = 0"), "{msg}");
}

#[test]
fn loss_matches_hand_values_on_a_tiny_map() {
    // One 1×2 map, logits (0, ln 3) → σ = (1/2, 3/4); target (1, 0).
    // BCE = (−ln ½ − ln ¼) / 2 = 1.5·ln 2. KL: Q = (1, 0), P = (0.4, 0.6) → ln(1/0.4) = ln 2.5
    // (the ε terms move it by ~1e-7).
    let logits = Tensor::new(&[[[0f32, 3f32.ln()]]], &Device::Cpu).unwrap();
    let target = Tensor::new(&[[[1f32, 0.0]]], &Device::Cpu).unwrap();
    let loss = gaze_loss(&logits, &target).unwrap();
    let bce = loss.bce.to_scalar::<f32>().unwrap();
    let kl = loss.kl.to_scalar::<f32>().unwrap();
    assert!((bce - 1.5 * 2f32.ln()).abs() < 1e-6, "bce {bce}");
    assert!((kl - 2.5f32.ln()).abs() < 1e-5, "kl {kl}");
}

#[test]
fn loss_and_map_stay_finite_at_extreme_logits() {
    let x = Var::new(&[[[-200f32, -30.0, 0.0, 30.0, 200.0]]], &Device::Cpu).unwrap();
    let target = Tensor::new(&[[[0f32, 0.2, 0.5, 1.0, 1.0]]], &Device::Cpu).unwrap();
    let loss = gaze_loss(x.as_tensor(), &target).unwrap();
    let total = loss.total(KL_WEIGHT).unwrap();
    assert!(total.to_scalar::<f32>().unwrap().is_finite());
    let grad: Vec<f32> = total
        .backward()
        .unwrap()
        .get(x.as_tensor())
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert!(grad.iter().all(|g| g.is_finite()), "{grad:?}");
    // d BCE / dx at x = 0 with G = 0.5 is (σ(0) − 0.5)/5 = 0 from the BCE; the KL adds its part.
    let p: Vec<f32> = sigmoid(x.as_tensor())
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert_eq!(p[0], 0.0);
    assert_eq!(p[2], 0.5);
    assert_eq!(p[4], 1.0);
}

#[test]
fn heatmap_levels_are_rounded_probabilities() {
    // σ(0) = 0.5 → 127.5 → 128; σ(ln ⅓) = 0.25 → 63.75 → 64; σ(±50) → 255 / 0.
    let logits = Tensor::new(&[[0f32, (1f32 / 3.0).ln()], [50.0, -50.0]], &Device::Cpu).unwrap();
    assert_eq!(heatmap_u8(&logits).unwrap(), vec![128, 64, 255, 0]);
}

#[test]
fn config_round_trips_and_rejects_unknown_fields() {
    let cfg = GazeAdapterConfig::default();
    assert_eq!(cfg.channels, 32);
    assert_eq!(cfg.out_size, [256, 256]);
    let json = serde_json::to_string(&cfg).unwrap();
    assert_eq!(
        serde_json::from_str::<GazeAdapterConfig>(&json).unwrap(),
        cfg
    );
    let partial: GazeAdapterConfig = serde_json::from_str(r#"{"channels": 8}"#).unwrap();
    assert_eq!(partial.out_size, [256, 256]);
    let err = serde_json::from_str::<GazeAdapterConfig>(r#"{"chanels": 8}"#).unwrap_err();
    assert!(err.to_string().contains("chanels"), "{err}");
}
