//! Device names as commands and environment variables give them: `cpu` or `cuda:N`.
//!
//! What it is: the one parser of those names, for the CLI's `--device`, the golden tests'
//! `FOCUSDRIVE_TEST_DEVICE` and the benchmarks' `FOCUSDRIVE_BENCH_DEVICE`. A CUDA device needs
//! a build with the `cuda` feature and a driver; without either, opening it fails with
//! [`ModelError::DeviceUnavailable`].

use crate::error::{ModelError, Result};
use candle_core::Device;

/// The device `text` names: `cpu`, or `cuda:N` opened.
pub fn parse_device(text: &str) -> Result<Device> {
    if text == "cpu" {
        return Ok(Device::Cpu);
    }
    match text.strip_prefix("cuda:").map(str::parse::<usize>) {
        Some(Ok(ordinal)) => Device::new_cuda(ordinal)
            .map_err(|source| ModelError::DeviceUnavailable { ordinal, source }),
        _ => Err(ModelError::DeviceName { text: text.into() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_or_are_refused() {
        assert!(parse_device("cpu").unwrap().is_cpu());
        for bad in ["", "gpu", "cuda", "cuda:", "cuda:x", "cuda:-1", "CPU"] {
            assert!(
                matches!(parse_device(bad), Err(ModelError::DeviceName { .. })),
                "{bad}"
            );
        }
        // Without the `cuda` feature (the test build) no CUDA device opens.
        if !cfg!(feature = "cuda") {
            assert!(matches!(
                parse_device("cuda:0"),
                Err(ModelError::DeviceUnavailable { ordinal: 0, .. })
            ));
        }
    }
}
