//! Data parallel training: the collective operations the loop needs, behind one small trait.
//!
//! What it is: [`Collective`] — a sum over ranks of a flat f32 tensor (the gradient all-reduce),
//! rank 0's tensor on every rank (the initial weights) and every rank's bytes (the step's log
//! values and which parameters received a gradient) — with three implementations: [`Solo`] (one
//! process, no communication), [`TcpGroup`] (CPU: a star over TCP, rank 0 the hub; used by the
//! tests, by CPU runs under `focusdrive launch`, and as the control channel that hands NCCL its
//! unique id) and, with the `cuda` feature, `NcclGroup` (cudarc's NCCL on device memory). The
//! launch environment is torchrun's: `RANK`, `WORLD_SIZE`, `LOCAL_RANK`, `MASTER_ADDR`,
//! `MASTER_PORT` ([`LaunchEnv`]).
//! The reference is PyTorch DDP as the paper's runs used it (App. A.3.3): every rank runs the
//! same model on its shard of the step's items, the gradients are summed in buckets after
//! backward (mean over the global batch), so every rank applies the same update.
//! What it is not: model or pipeline parallelism, or a multi-machine launcher (the environment
//! can name another host's rank 0; `focusdrive launch` starts the ranks of one machine).

mod tcp;

#[cfg(feature = "cuda")]
mod nccl;

#[cfg(feature = "cuda")]
pub use nccl::NcclGroup;
pub use tcp::TcpGroup;

use candle_core::{Device, Tensor};
use serde::{de::DeserializeOwned, Serialize};
use std::time::Duration;

/// Errors of the collectives and of the launch environment.
#[derive(Debug, thiserror::Error)]
pub enum DistError {
    /// A launch variable that is missing or malformed.
    #[error("environment variable {var}={value:?}: expected {expected}")]
    Env {
        /// The variable.
        var: &'static str,
        /// What it held (`unset` when missing).
        value: String,
        /// What would have worked.
        expected: &'static str,
    },
    /// Rank 0 could not listen, or a rank could not reach it in time.
    #[error("rank {rank}: cannot {action} {addr}: {source}")]
    Connect {
        /// The rank that failed.
        rank: usize,
        /// `listen on` or `connect to`.
        action: &'static str,
        /// `MASTER_ADDR:MASTER_PORT`.
        addr: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A peer did not answer within the timeout.
    #[error("rank {rank}: {op}: no answer from rank {peer} within {}s (a rank stopped or is stuck)", waited.as_secs_f64())]
    Timeout {
        /// This rank.
        rank: usize,
        /// The collective.
        op: &'static str,
        /// The rank waited for.
        peer: usize,
        /// The timeout.
        waited: Duration,
    },
    /// A peer closed its connection: it failed or stopped (its own error says why).
    #[error(
        "rank {rank}: {op}: rank {peer} left the group (it failed or stopped; see its output)"
    )]
    PeerLeft {
        /// This rank.
        rank: usize,
        /// The collective.
        op: &'static str,
        /// The rank that left.
        peer: usize,
    },
    /// Ranks that disagree on what they are doing (another collective, another length).
    #[error("rank {rank}: {op}: rank {peer} {detail}")]
    Mismatch {
        /// This rank.
        rank: usize,
        /// The collective.
        op: &'static str,
        /// The disagreeing rank.
        peer: usize,
        /// What differs.
        detail: String,
    },
    /// Reading or writing a connection failed otherwise.
    #[error("rank {rank}: {op}: connection to rank {peer}: {source}")]
    Io {
        /// This rank.
        rank: usize,
        /// The collective.
        op: &'static str,
        /// The peer.
        peer: usize,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// NCCL reported an error.
    #[error("rank {rank}: NCCL {op}: {message}")]
    Nccl {
        /// This rank.
        rank: usize,
        /// The NCCL call.
        op: &'static str,
        /// NCCL's error.
        message: String,
    },
}

/// The collective operations of data parallel training (module doc). Every rank calls the same
/// operations in the same order; an operation returns once every rank has contributed, or an
/// error naming the rank that failed, left or timed out.
pub trait Collective: Send + Sync {
    /// This process's rank, `0..world_size`.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn world_size(&self) -> usize;
    /// The elementwise sum over ranks of a 1-D f32 tensor of the same length on every rank
    /// (added in rank order), on the input's device.
    fn all_reduce_sum(&self, values: &Tensor) -> Result<Tensor, DistError>;
    /// Rank 0's 1-D f32 tensor on every rank (the others pass one of the same length).
    fn broadcast(&self, values: &Tensor) -> Result<Tensor, DistError>;
    /// Every rank's bytes, in rank order.
    fn all_gather_bytes(&self, bytes: &[u8]) -> Result<Vec<Vec<u8>>, DistError>;
}

/// One process: every collective is the identity.
#[derive(Debug, Clone, Copy, Default)]
pub struct Solo;

impl Collective for Solo {
    fn rank(&self) -> usize {
        0
    }
    fn world_size(&self) -> usize {
        1
    }
    fn all_reduce_sum(&self, values: &Tensor) -> Result<Tensor, DistError> {
        Ok(values.clone())
    }
    fn broadcast(&self, values: &Tensor) -> Result<Tensor, DistError> {
        Ok(values.clone())
    }
    fn all_gather_bytes(&self, bytes: &[u8]) -> Result<Vec<Vec<u8>>, DistError> {
        Ok(vec![bytes.to_vec()])
    }
}

/// The default wait for a peer in a collective: long enough for rank 0's periodic evaluation
/// and checkpoint writes, short enough that a stuck rank does not hold a GPU job for hours.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(30 * 60);

/// torchrun's launch environment of one rank.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LaunchEnv {
    /// `RANK`.
    pub rank: usize,
    /// `WORLD_SIZE`.
    pub world_size: usize,
    /// `LOCAL_RANK`: the rank's index on its machine (its GPU).
    pub local_rank: usize,
    /// `MASTER_ADDR`.
    pub master_addr: String,
    /// `MASTER_PORT`.
    pub master_port: u16,
}

impl LaunchEnv {
    /// Reads the environment through `var`: `None` when `WORLD_SIZE` is unset (and `RANK` too:
    /// a rank alone is refused) or 1 (one process); otherwise every variable must be present
    /// and valid (`LOCAL_RANK` defaults to `RANK`).
    pub fn read(var: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, DistError> {
        fn number<T: std::str::FromStr>(
            var: &impl Fn(&str) -> Option<String>,
            name: &'static str,
            expected: &'static str,
        ) -> Result<Option<T>, DistError> {
            match var(name) {
                None => Ok(None),
                Some(text) => text.trim().parse().map(Some).map_err(|_| DistError::Env {
                    var: name,
                    value: text,
                    expected,
                }),
            }
        }
        let world_size: usize = match number(&var, "WORLD_SIZE", "a number of ranks ≥ 1")? {
            None => match var("RANK") {
                // A rank without a world size is half a launch environment, not none.
                Some(rank) => {
                    return Err(DistError::Env {
                        var: "RANK",
                        value: rank,
                        expected: "set only with WORLD_SIZE (a launch sets both)",
                    })
                }
                None => return Ok(None),
            },
            Some(1) => return Ok(None),
            Some(0) => {
                return Err(DistError::Env {
                    var: "WORLD_SIZE",
                    value: "0".into(),
                    expected: "a number of ranks ≥ 1",
                })
            }
            Some(n) => n,
        };
        let missing = |name: &'static str, expected: &'static str| DistError::Env {
            var: name,
            value: "unset".into(),
            expected,
        };
        const RANK: &str = "a rank below WORLD_SIZE";
        let rank: usize = number(&var, "RANK", RANK)?.ok_or_else(|| missing("RANK", RANK))?;
        if rank >= world_size {
            return Err(DistError::Env {
                var: "RANK",
                value: rank.to_string(),
                expected: RANK,
            });
        }
        let local_rank = number(&var, "LOCAL_RANK", "a GPU index on this machine")?.unwrap_or(rank);
        let master_addr = var("MASTER_ADDR")
            .filter(|a| !a.trim().is_empty())
            .ok_or_else(|| missing("MASTER_ADDR", "rank 0's host name or address"))?;
        const PORT: &str = "rank 0's TCP port, 1 to 65535";
        let master_port: u16 = number(&var, "MASTER_PORT", PORT)?
            .filter(|&p| p != 0)
            .ok_or_else(|| missing("MASTER_PORT", PORT))?;
        Ok(Some(Self {
            rank,
            world_size,
            local_rank,
            master_addr,
            master_port,
        }))
    }

    /// The process's own environment ([`LaunchEnv::read`]).
    pub fn from_env() -> Result<Option<Self>, DistError> {
        Self::read(|name| std::env::var(name).ok())
    }

    /// `MASTER_ADDR:MASTER_PORT`.
    pub fn master(&self) -> String {
        format!("{}:{}", self.master_addr, self.master_port)
    }
}

/// The collective of a process: [`Solo`] without a launch environment; otherwise the group of
/// `env`'s ranks — NCCL for a CUDA device (with the `cuda` feature), TCP on the CPU.
pub fn join(
    env: Option<&LaunchEnv>,
    device: &Device,
    timeout: Duration,
) -> Result<Box<dyn Collective>, DistError> {
    let Some(env) = env else {
        return Ok(Box::new(Solo));
    };
    let control = TcpGroup::join(env, timeout)?;
    match device {
        Device::Cpu => Ok(Box::new(control)),
        #[cfg(feature = "cuda")]
        Device::Cuda(cuda) => Ok(Box::new(NcclGroup::new(control, cuda)?)),
        _ => Err(DistError::Env {
            var: "WORLD_SIZE",
            value: env.world_size.to_string(),
            expected: "1 on this device (data parallel runs on the CPU, or on CUDA with the `cuda` feature)",
        }),
    }
}

/// Every rank's `value` in rank order, exchanged as JSON (small records: step sums, a GRPO
/// group's rewards, run identities); a peer's bytes that do not read back as a `T` are a
/// [`DistError::Mismatch`] naming `op` and the peer.
pub fn all_gather_json<T: Serialize + DeserializeOwned>(
    comm: &dyn Collective,
    op: &'static str,
    value: &T,
) -> Result<Vec<T>, DistError> {
    let rank = comm.rank();
    let mine = serde_json::to_vec(value).map_err(|e| DistError::Mismatch {
        rank,
        op,
        peer: rank,
        detail: format!("cannot be sent as JSON: {e}"),
    })?;
    comm.all_gather_bytes(&mine)?
        .iter()
        .enumerate()
        .map(|(peer, bytes)| {
            serde_json::from_slice(bytes).map_err(|e| DistError::Mismatch {
                rank,
                op,
                peer,
                detail: format!("sent data that do not parse: {e}"),
            })
        })
        .collect()
}

/// Elements per all-reduce bucket (PyTorch DDP's 25 MB of f32).
pub const BUCKET_ELEMENTS: usize = 25 * 1024 * 1024 / 4;

/// Sums `tensors` (any shapes, f32) over ranks in buckets of at most [`BUCKET_ELEMENTS`]
/// (one bucket per tensor when a tensor is larger): each bucket is flattened into one tensor,
/// reduced by one collective and split back.
pub fn all_reduce_buckets(
    comm: &dyn Collective,
    tensors: &[Tensor],
) -> Result<Vec<Tensor>, DistError> {
    bucketed(tensors, |flat| comm.all_reduce_sum(flat))
}

/// Rank 0's `tensors` on every rank, in buckets as [`all_reduce_buckets`].
pub fn broadcast_buckets(
    comm: &dyn Collective,
    tensors: &[Tensor],
) -> Result<Vec<Tensor>, DistError> {
    bucketed(tensors, |flat| comm.broadcast(flat))
}

fn bucketed(
    tensors: &[Tensor],
    mut op: impl FnMut(&Tensor) -> Result<Tensor, DistError>,
) -> Result<Vec<Tensor>, DistError> {
    let mut out = Vec::with_capacity(tensors.len());
    let mut start = 0;
    while start < tensors.len() {
        let mut end = start + 1;
        let mut elements = tensors[start].elem_count();
        while end < tensors.len() && elements + tensors[end].elem_count() <= BUCKET_ELEMENTS {
            elements += tensors[end].elem_count();
            end += 1;
        }
        let flat = tensors[start..end]
            .iter()
            .map(|t| t.flatten_all())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let reduced = op(&Tensor::cat(&flat, 0)?)?;
        let mut offset = 0;
        for t in &tensors[start..end] {
            let n = t.elem_count();
            out.push(reduced.narrow(0, offset, n)?.reshape(t.shape())?);
            offset += n;
        }
        start = end;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> Result<Option<LaunchEnv>, DistError> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        LaunchEnv::read(|name| map.get(name).cloned())
    }

    #[test]
    fn one_process_without_world_size_or_with_one() {
        assert_eq!(env(&[]).unwrap(), None);
        assert_eq!(env(&[("WORLD_SIZE", "1"), ("RANK", "0")]).unwrap(), None);
    }

    #[test]
    fn a_full_environment_is_read() {
        let e = env(&[
            ("WORLD_SIZE", "4"),
            ("RANK", "3"),
            ("LOCAL_RANK", "1"),
            ("MASTER_ADDR", "10.0.0.2"),
            ("MASTER_PORT", "29500"),
        ])
        .unwrap()
        .unwrap();
        assert_eq!((e.rank, e.world_size, e.local_rank), (3, 4, 1));
        assert_eq!(e.master(), "10.0.0.2:29500");
    }

    #[test]
    fn bad_variables_are_named() {
        let cases: &[(&[(&str, &str)], &str)] = &[
            (&[("WORLD_SIZE", "two")], "WORLD_SIZE"),
            (&[("WORLD_SIZE", "0")], "WORLD_SIZE"),
            (&[("WORLD_SIZE", "2")], "RANK"),
            (&[("WORLD_SIZE", "2"), ("RANK", "2")], "RANK"),
            (&[("WORLD_SIZE", "2"), ("RANK", "1")], "MASTER_ADDR"),
            (
                &[("WORLD_SIZE", "2"), ("RANK", "1"), ("MASTER_ADDR", "h")],
                "MASTER_PORT",
            ),
            (
                &[
                    ("WORLD_SIZE", "2"),
                    ("RANK", "1"),
                    ("MASTER_ADDR", "h"),
                    ("MASTER_PORT", "70000"),
                ],
                "MASTER_PORT",
            ),
        ];
        for (pairs, named) in cases {
            match env(pairs) {
                Err(DistError::Env { var, .. }) => assert_eq!(var, *named, "{pairs:?}"),
                other => panic!("{pairs:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn buckets_split_back_into_the_shapes_they_came_from() {
        let dev = Device::Cpu;
        let a = Tensor::arange(0f32, 6.0, &dev)
            .unwrap()
            .reshape((2, 3))
            .unwrap();
        let b = Tensor::new(&[7f32], &dev).unwrap();
        let out = all_reduce_buckets(&Solo, &[a.clone(), b.clone()]).unwrap();
        assert_eq!(
            out[0].to_vec2::<f32>().unwrap(),
            a.to_vec2::<f32>().unwrap()
        );
        assert_eq!(out[1].to_vec1::<f32>().unwrap(), vec![7.0]);
    }
}
