//! The GPU collective: NCCL through cudarc, on the tensors' device memory.
//!
//! What it is: rank 0 creates NCCL's unique id and hands it to the others over the TCP group
//! (which stays the channel for the small byte gathers); every rank opens its communicator on
//! its CUDA device's stream. The all-reduce and broadcast run as candle custom ops whose CUDA
//! forward calls `ncclAllReduce` / `ncclBroadcast` into a fresh buffer, the pattern of candle's
//! own multi-process example. The reference is PyTorch DDP's NCCL process group.
//! What it is not: checked here — it compiles and links on CPU-only machines
//! (`scripts/cuda-toolchain.sh`); running it needs GPUs (`scripts/gpu-check.sh`). A rank that
//! dies inside an NCCL call leaves its peers waiting in NCCL: `focusdrive launch` stops every
//! rank when one exits with an error, as torchrun does.

use super::{Collective, DistError, TcpGroup};
use candle_core::backend::BackendStorage;
use candle_core::cuda_backend::cudarc::nccl::{Comm, Id, ReduceOp};
use candle_core::{CpuStorage, CudaDevice, CudaStorage, CustomOp1, DType, Layout, Shape, Tensor};

/// The NCCL group of one rank (module doc).
pub struct NcclGroup {
    control: TcpGroup,
    comm: Comm,
}

// SAFETY: the communicator is used from one thread at a time (the training loop's); NCCL
// communicators may be used from any thread as long as calls are not concurrent, which the
// loop's sequential collectives guarantee.
unsafe impl Send for NcclGroup {}
unsafe impl Sync for NcclGroup {}

impl std::fmt::Debug for NcclGroup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "NcclGroup(rank {} of {})",
            self.control.rank(),
            self.control.world_size()
        )
    }
}

impl NcclGroup {
    /// Opens the communicator of `control`'s rank on `device`.
    pub fn new(control: TcpGroup, device: &CudaDevice) -> Result<Self, DistError> {
        let rank = control.rank();
        let nccl =
            |op, e: candle_core::cuda_backend::cudarc::nccl::result::NcclError| DistError::Nccl {
                rank,
                op,
                message: format!("{:?}", e.0),
            };
        let id = if rank == 0 {
            Id::new().map_err(|e| nccl("ncclGetUniqueId", e))?
        } else {
            Id::uninit([0; 128])
        };
        let mine: Vec<u8> = id.internal().iter().map(|&c| c as u8).collect();
        let all = control.all_gather_bytes(&mine)?;
        let mut internal = [0 as std::ffi::c_char; 128];
        for (slot, &byte) in internal.iter_mut().zip(&all[0]) {
            *slot = byte as std::ffi::c_char;
        }
        let comm = Comm::from_rank(
            device.cuda_stream(),
            rank,
            control.world_size(),
            Id::uninit(internal),
        )
        .map_err(|e| nccl("ncclCommInitRank", e))?;
        Ok(Self { control, comm })
    }

    fn run(&self, values: &Tensor, op: NcclOp) -> Result<Tensor, DistError> {
        let values = values.to_dtype(DType::F32)?.flatten_all()?.contiguous()?;
        Ok(values.apply_op1_no_bwd(&Launch {
            comm: &self.comm,
            op,
        })?)
    }
}

impl Collective for NcclGroup {
    fn rank(&self) -> usize {
        self.control.rank()
    }
    fn world_size(&self) -> usize {
        self.control.world_size()
    }
    fn all_reduce_sum(&self, values: &Tensor) -> Result<Tensor, DistError> {
        if values.device().is_cpu() {
            return self.control.all_reduce_sum(values);
        }
        self.run(values, NcclOp::AllReduce)
    }
    fn broadcast(&self, values: &Tensor) -> Result<Tensor, DistError> {
        if values.device().is_cpu() {
            return self.control.broadcast(values);
        }
        self.run(values, NcclOp::Broadcast)
    }
    fn all_gather_bytes(&self, bytes: &[u8]) -> Result<Vec<Vec<u8>>, DistError> {
        self.control.all_gather_bytes(bytes)
    }
}

#[derive(Debug, Clone, Copy)]
enum NcclOp {
    AllReduce,
    Broadcast,
}

/// One NCCL collective as a custom op on a contiguous f32 tensor.
struct Launch<'a> {
    comm: &'a Comm,
    op: NcclOp,
}

impl CustomOp1 for Launch<'_> {
    fn name(&self) -> &'static str {
        match self.op {
            NcclOp::AllReduce => "nccl-all-reduce",
            NcclOp::Broadcast => "nccl-broadcast",
        }
    }

    fn cpu_fwd(&self, _: &CpuStorage, _: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        candle_core::bail!(
            "{}: the tensor is on the CPU, not on a CUDA device",
            self.name()
        )
    }

    fn cuda_fwd(
        &self,
        storage: &CudaStorage,
        layout: &Layout,
    ) -> candle_core::Result<(CudaStorage, Shape)> {
        let n = layout.shape().elem_count();
        let device = storage.device().clone();
        let whole = storage.as_cuda_slice::<f32>()?;
        let Some((start, end)) = layout.contiguous_offsets() else {
            candle_core::bail!("{}: the tensor must be contiguous", self.name())
        };
        let src = whole.slice(start..end);
        // SAFETY: NCCL writes all `n` elements before the buffer is read.
        let mut dst = unsafe { device.alloc::<f32>(n) }?;
        match self.op {
            NcclOp::AllReduce => self.comm.all_reduce(&src, &mut dst, &ReduceOp::Sum),
            NcclOp::Broadcast => self.comm.broadcast(Some(&src), &mut dst, 0),
        }
        .map_err(|e| candle_core::Error::Msg(format!("{}: {:?}", self.name(), e.0)))?;
        Ok((
            CudaStorage::wrap_cuda_slice(dst, device),
            layout.shape().clone(),
        ))
    }
}
