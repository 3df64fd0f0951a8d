//! What the training-step examples share: per-step wall time, CPU time (all the process's threads,
//! user + system) and minor page faults (fresh pages the kernel zero-fills: memory the allocator
//! handed back and takes again), both from `getrusage`, summarised as medians; and the parsing
//! of the flag values they share.

use std::time::Instant;

/// The process's CPU time so far (user + system, every thread, ms) and minor page faults; `NaN`
/// off Unix.
fn usage() -> (f64, f64) {
    #[cfg(unix)]
    {
        // SAFETY: `getrusage` writes the struct it is given and nothing else.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
            return (f64::NAN, f64::NAN);
        }
        let ms = |t: libc::timeval| t.tv_sec as f64 * 1e3 + t.tv_usec as f64 * 1e-3;
        (ms(u.ru_utime) + ms(u.ru_stime), u.ru_minflt as f64)
    }
    #[cfg(not(unix))]
    (f64::NAN, f64::NAN)
}

/// Wall and CPU time (ms) and minor page faults of each timed step.
#[derive(Debug, Default)]
pub struct Steps {
    pub wall: Vec<f64>,
    pub cpu: Vec<f64>,
    pub faults: Vec<f64>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

impl Steps {
    /// Runs `step` `n` times, timing each; what a step returns (its gradients) is dropped after
    /// its timing.
    pub fn time<T, E>(n: usize, mut step: impl FnMut() -> Result<T, E>) -> Result<Self, E> {
        let mut out = Self::default();
        for _ in 0..n {
            let (before, t) = (usage(), Instant::now());
            let kept = step()?;
            out.wall.push(t.elapsed().as_secs_f64() * 1e3);
            let after = usage();
            out.cpu.push(after.0 - before.0);
            out.faults.push(after.1 - before.1);
            drop(kept);
        }
        Ok(out)
    }

    /// Median wall time, ms.
    pub fn wall_median(&self) -> f64 {
        median(&self.wall)
    }

    /// Median CPU time, ms.
    pub fn cpu_median(&self) -> f64 {
        median(&self.cpu)
    }

    /// `median W ms wall (min, max), C ms CPU per step, F page faults per step over N steps (T
    /// threads)`.
    pub fn summary(&self) -> String {
        let lo = self.wall.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.wall.iter().copied().fold(0.0, f64::max);
        format!(
            "median {:.1} ms wall (min {lo:.1}, max {hi:.1}), {:.1} ms CPU per step, {} page \
             faults per step over {} steps ({} threads)",
            self.wall_median(),
            self.cpu_median(),
            median(&self.faults),
            self.wall.len(),
            candle_core::utils::get_num_threads(),
        )
    }
}

/// `value` of `flag` as a count of at least `min`.
pub fn count(flag: &str, value: &str, min: usize) -> Result<usize, String> {
    value
        .parse::<usize>()
        .ok()
        .filter(|&n| n >= min)
        .ok_or_else(|| format!("{flag}: expected an integer ≥ {min}, got `{value}`"))
}

/// `value` of `--seed`.
pub fn seed(value: &str) -> Result<u64, String> {
    value
        .parse()
        .map_err(|_| format!("--seed: expected an unsigned integer, got `{value}`"))
}
