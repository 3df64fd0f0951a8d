//! The one place the tests find golden cases.
//!
//! Cases are folders laid out as `tools/golden/qwen3vl.py` writes them (`model/`, `images/`,
//! `reference.safetensors`, `cases.json`). The committed tiny case under
//! `tests/fixtures/qwen3vl-tiny` always runs; more cases may live in
//! `../shared/golden/qwen3vl/<case>/` and run when that folder exists (skipped with a message
//! otherwise).

use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One golden case folder with its tensors and metadata.
pub struct Case {
    pub dir: PathBuf,
    pub tensors: HashMap<String, Tensor>,
    pub meta: serde_json::Value,
}

impl Case {
    fn load(dir: PathBuf) -> Case {
        let tensors =
            candle_core::safetensors::load(dir.join("reference.safetensors"), &Device::Cpu)
                .unwrap_or_else(|e| panic!("{}: reference.safetensors: {e}", dir.display()));
        let text = std::fs::read_to_string(dir.join("cases.json"))
            .unwrap_or_else(|e| panic!("{}: cases.json: {e}", dir.display()));
        let meta = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("{}: cases.json: {e}", dir.display()));
        Case { dir, tensors, meta }
    }

    pub fn model_dir(&self) -> PathBuf {
        self.dir.join("model")
    }

    pub fn tensor(&self, name: &str) -> &Tensor {
        self.tensors
            .get(name)
            .unwrap_or_else(|| panic!("{}: no tensor `{name}`", self.dir.display()))
    }
}

/// The device the golden Qwen3-VL tests run the model on: `FOCUSDRIVE_TEST_DEVICE` — `cpu`
/// (the default) or `cuda:N` (a build with the `cuda` feature; `scripts/gpu-check.sh`).
pub fn device() -> Device {
    let name = std::env::var("FOCUSDRIVE_TEST_DEVICE").unwrap_or_else(|_| "cpu".into());
    focusdrive_model::parse_device(&name)
        .unwrap_or_else(|e| panic!("FOCUSDRIVE_TEST_DEVICE={name}: {e}"))
}

/// The tolerance of a comparison with transformers' outputs: `cpu` on the CPU; on a GPU at
/// least 1e-3 (f32 matrix products in cuBLAS sum in another order, and may use TF32).
pub fn tolerance(cpu: f32) -> f32 {
    if device().is_cpu() {
        cpu
    } else {
        cpu.max(1e-3)
    }
}

/// The committed tiny case.
pub fn tiny() -> Case {
    Case::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/qwen3vl-tiny"))
}

/// Every case: the committed tiny one plus those under `../shared/golden/qwen3vl/`.
pub fn all_cases() -> Vec<Case> {
    let mut cases = vec![tiny()];
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/golden/qwen3vl");
    match std::fs::read_dir(&shared) {
        Ok(entries) => {
            let mut dirs: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("reference.safetensors").exists())
                .collect();
            dirs.sort();
            cases.extend(dirs.into_iter().map(Case::load));
        }
        Err(_) => eprintln!(
            "skipping shared Qwen3-VL golden cases: {} is absent (only the committed tiny case runs)",
            shared.display()
        ),
    }
    cases
}
