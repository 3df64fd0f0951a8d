//! Device names as commands and environment variables give them: `cpu` or `cuda:N`.
//!
//! What it is: the one parser of those names, for the CLI's `--device`, the golden tests'
//! `FOCUSDRIVE_TEST_DEVICE` and the benchmarks' `FOCUSDRIVE_BENCH_DEVICE`. A CUDA device needs
//! a build with the `cuda` feature and a driver; without either, opening it fails with
//! [`DeviceError::Unavailable`].

use candle_core::Device;

/// A device name that does not parse, or a device that cannot be opened.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// Neither `cpu` nor `cuda:N`.
    #[error("expected `cpu` or `cuda:N`, got `{text}`")]
    Name {
        /// The name given.
        text: String,
    },
    /// `cuda:N` named a device this build or machine cannot open.
    #[error("CUDA device {ordinal} is not available: {source}")]
    Unavailable {
        /// N.
        ordinal: usize,
        /// candle's error (no CUDA support in this build, no driver, no such device).
        source: candle_core::Error,
    },
}

/// The device `text` names: `cpu`, or `cuda:N` opened.
pub fn parse_device(text: &str) -> Result<Device, DeviceError> {
    if text == "cpu" {
        return Ok(Device::Cpu);
    }
    match text.strip_prefix("cuda:").map(str::parse::<usize>) {
        Some(Ok(ordinal)) => {
            Device::new_cuda(ordinal).map_err(|source| DeviceError::Unavailable { ordinal, source })
        }
        _ => Err(DeviceError::Name { text: text.into() }),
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
                matches!(parse_device(bad), Err(DeviceError::Name { .. })),
                "{bad}"
            );
        }
        // Without the `cuda` feature (the test build) no CUDA device opens.
        if !cfg!(feature = "cuda") {
            assert!(matches!(
                parse_device("cuda:0"),
                Err(DeviceError::Unavailable { ordinal: 0, .. })
            ));
        }
    }
}
