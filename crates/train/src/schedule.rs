//! The learning-rate schedule: linear warm-up, then a half cosine down to 0.
//!
//! What it is: transformers' `get_cosine_schedule_with_warmup` with its default
//! `num_cycles = 0.5`, as the factor `LambdaLR` multiplies every group's peak lr by. What it
//! is not: a stateful scheduler — the factor is a pure function of the optimiser step.

use serde::{Deserialize, Serialize};

/// Cosine decay with linear warm-up (`get_cosine_schedule_with_warmup`, `num_cycles` 0.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CosineSchedule {
    /// Steps of linear warm-up from 0.
    pub warmup_steps: u64,
    /// Total optimiser steps of the run; the factor reaches 0 there.
    pub total_steps: u64,
}

impl CosineSchedule {
    /// The lr factor before optimiser step `step` (0-based, as `LambdaLR`'s `last_epoch`):
    /// `step / max(1, warmup)` during warm-up, else
    /// `max(0, 0.5·(1 + cos(π·2·0.5·progress)))` with
    /// `progress = (step − warmup) / max(1, total − warmup)`.
    pub fn factor(&self, step: u64) -> f64 {
        if step < self.warmup_steps {
            return step as f64 / self.warmup_steps.max(1) as f64;
        }
        let span = self.total_steps.saturating_sub(self.warmup_steps).max(1);
        // Past `total_steps` the progress exceeds 1 and the cosine rises again, as upstream.
        let progress = (step - self.warmup_steps) as f64 / span as f64;
        // Same operation order as upstream: `math.pi * float(num_cycles) * 2.0 * progress`.
        let num_cycles = 0.5;
        let factor = 0.5 * (1.0 + (std::f64::consts::PI * num_cycles * 2.0 * progress).cos());
        factor.max(0.0)
    }
}
