//! The CPU collective: a star over TCP with rank 0 as the hub.
//!
//! What it is: rank 0 listens on `MASTER_ADDR:MASTER_PORT`, every other rank connects (retrying
//! until the timeout, so start order does not matter) and introduces itself (magic, rank, world
//! size); an all-reduce sends every rank's values to rank 0, which adds them in rank order and
//! sends the sum back. Every message carries its collective and sequence number, so ranks that
//! drift apart fail with [`DistError::Mismatch`] instead of mixing data; every read and write
//! has the group's timeout ([`DistError::Timeout`]); a rank that exits closes its connections,
//! which its peers see at once ([`DistError::PeerLeft`]) — so a failing rank stops the others
//! instead of leaving them waiting.
//! What it is not: fast for large models (every byte passes through rank 0): the GPU path uses
//! NCCL and keeps this group only as its control channel.

use super::{Collective, DistError, LaunchEnv};
use candle_core::{DType, Tensor};
use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream, ToSocketAddrs};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const MAGIC: &[u8; 4] = b"FDDP";
const VERSION: u32 = 1;
/// How long rank 0 waits for a new connection's introduction.
const HELLO_TIMEOUT: Duration = Duration::from_secs(10);

/// The collectives, as they are named in errors and tagged on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    AllReduce = 1,
    Broadcast = 2,
    AllGather = 3,
}

impl Op {
    fn name(self) -> &'static str {
        match self {
            Op::AllReduce => "all-reduce",
            Op::Broadcast => "broadcast",
            Op::AllGather => "all-gather",
        }
    }
    fn from_code(code: u8) -> Option<Op> {
        [Op::AllReduce, Op::Broadcast, Op::AllGather]
            .into_iter()
            .find(|op| *op as u8 == code)
    }
}

/// The TCP group of one rank (module doc).
#[derive(Debug)]
pub struct TcpGroup {
    rank: usize,
    world_size: usize,
    timeout: Duration,
    inner: Mutex<Links>,
}

/// The connections (rank 0: one per other rank, in rank order; others: rank 0's) and the
/// number of collectives done so far.
#[derive(Debug)]
struct Links {
    peers: Vec<(usize, TcpStream)>,
    seq: u64,
}

impl TcpGroup {
    /// Joins the group of `env`: rank 0 waits up to `timeout` for every other rank; the others
    /// connect within `timeout`.
    pub fn join(env: &LaunchEnv, timeout: Duration) -> Result<Self, DistError> {
        let addr = env.master();
        let connect_err = |action, source| DistError::Connect {
            rank: env.rank,
            action,
            addr: addr.clone(),
            source,
        };
        let deadline = Instant::now() + timeout;
        let peers = if env.rank == 0 {
            let listener = TcpListener::bind(&addr).map_err(|e| connect_err("listen on", e))?;
            accept_all(&listener, env, deadline, timeout)?
        } else {
            let stream = connect(&addr, deadline).map_err(|e| connect_err("connect to", e))?;
            let mut hello = MAGIC.to_vec();
            for v in [VERSION, env.rank as u32, env.world_size as u32] {
                hello.extend_from_slice(&v.to_le_bytes());
            }
            let mut stream = stream;
            configure(&stream, timeout).map_err(|e| connect_err("connect to", e))?;
            stream
                .write_all(&hello)
                .map_err(|e| wire_error(e, env.rank, "join", 0, timeout))?;
            let mut reply = [0u8; 4];
            stream
                .read_exact(&mut reply)
                .map_err(|e| wire_error(e, env.rank, "join", 0, timeout))?;
            if &reply != MAGIC {
                return Err(DistError::Mismatch {
                    rank: env.rank,
                    op: "join",
                    peer: 0,
                    detail: "answered with something other than a FocusDrive group".into(),
                });
            }
            vec![(0, stream)]
        };
        Ok(Self {
            rank: env.rank,
            world_size: env.world_size,
            timeout,
            inner: Mutex::new(Links { peers, seq: 0 }),
        })
    }

    /// Runs one collective: rank 0 receives every other rank's payload (in rank order) and
    /// answers each with `answer(all payloads)`; the others send theirs and return the answer.
    fn exchange(
        &self,
        op: Op,
        payload: Vec<u8>,
        answer: impl FnOnce(Vec<Vec<u8>>) -> Result<Vec<u8>, DistError>,
    ) -> Result<Vec<u8>, DistError> {
        let mut links = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        links.seq += 1;
        let seq = links.seq;
        let (rank, timeout) = (self.rank, self.timeout);
        if rank == 0 {
            let mut all = vec![payload];
            for (peer, stream) in &mut links.peers {
                all.push(receive(stream, op, seq, rank, *peer, timeout)?);
            }
            let reply = answer(all)?;
            for (peer, stream) in &mut links.peers {
                send(stream, op, seq, &reply, rank, *peer, timeout)?;
            }
            Ok(reply)
        } else {
            let (peer, stream) = &mut links.peers[0];
            send(stream, op, seq, &payload, rank, *peer, timeout)?;
            receive(stream, op, seq, rank, *peer, timeout)
        }
    }

    fn mismatch(&self, op: Op, peer: usize, detail: String) -> DistError {
        DistError::Mismatch {
            rank: self.rank,
            op: op.name(),
            peer,
            detail,
        }
    }
}

impl Collective for TcpGroup {
    fn rank(&self) -> usize {
        self.rank
    }

    fn world_size(&self) -> usize {
        self.world_size
    }

    fn all_reduce_sum(&self, values: &Tensor) -> Result<Tensor, DistError> {
        let mine = flat_f32(values)?;
        let n = mine.len();
        let reply = self.exchange(Op::AllReduce, to_bytes(&mine), |all| {
            let mut sum = mine.clone();
            for (peer, bytes) in all.iter().enumerate().skip(1) {
                let theirs = self.floats(Op::AllReduce, peer, bytes, n)?;
                for (s, v) in sum.iter_mut().zip(theirs) {
                    *s += v;
                }
            }
            Ok(to_bytes(&sum))
        })?;
        let sum = self.floats(Op::AllReduce, 0, &reply, n)?;
        Ok(Tensor::from_vec(sum, n, values.device())?)
    }

    fn broadcast(&self, values: &Tensor) -> Result<Tensor, DistError> {
        let mine = flat_f32(values)?;
        let n = mine.len();
        let reply = self.exchange(Op::Broadcast, to_bytes(&mine), |all| Ok(all[0].clone()))?;
        let root = self.floats(Op::Broadcast, 0, &reply, n)?;
        Ok(Tensor::from_vec(root, n, values.device())?)
    }

    fn all_gather_bytes(&self, bytes: &[u8]) -> Result<Vec<Vec<u8>>, DistError> {
        let reply = self.exchange(Op::AllGather, bytes.to_vec(), |all| {
            let mut out = Vec::new();
            for part in &all {
                out.extend_from_slice(&(part.len() as u64).to_le_bytes());
                out.extend_from_slice(part);
            }
            Ok(out)
        })?;
        let mut parts = Vec::with_capacity(self.world_size);
        let mut rest = &reply[..];
        while rest.len() >= 8 {
            let len = u64::from_le_bytes(rest[..8].try_into().unwrap_or_default()) as usize;
            if rest.len() < 8 + len {
                break;
            }
            parts.push(rest[8..8 + len].to_vec());
            rest = &rest[8 + len..];
        }
        if parts.len() != self.world_size || !rest.is_empty() {
            return Err(self.mismatch(
                Op::AllGather,
                0,
                format!("sent a malformed gather of {} bytes", reply.len()),
            ));
        }
        Ok(parts)
    }
}

impl TcpGroup {
    /// `bytes` as `n` little-endian f32, or the mismatch naming `peer`.
    fn floats(&self, op: Op, peer: usize, bytes: &[u8], n: usize) -> Result<Vec<f32>, DistError> {
        if bytes.len() != 4 * n {
            return Err(self.mismatch(
                op,
                peer,
                format!(
                    "has {} values where rank {} has {n}",
                    bytes.len() / 4,
                    self.rank
                ),
            ));
        }
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

/// The values of `values` as one flat f32 list, the form every collective sends.
fn flat_f32(values: &Tensor) -> Result<Vec<f32>, DistError> {
    Ok(values
        .to_dtype(DType::F32)?
        .flatten_all()?
        .to_vec1::<f32>()?)
}

fn to_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn configure(stream: &TcpStream, timeout: Duration) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))
}

/// Connects to `addr`, retrying (rank 0 may not listen yet) until `deadline`.
fn connect(addr: &str, deadline: Instant) -> std::io::Result<TcpStream> {
    loop {
        let attempt = addr.to_socket_addrs().and_then(|mut addrs| {
            let a = addrs
                .next()
                .ok_or_else(|| std::io::Error::new(ErrorKind::NotFound, "no address"))?;
            let left = deadline.saturating_duration_since(Instant::now());
            TcpStream::connect_timeout(&a, left.max(Duration::from_millis(1)))
        });
        match attempt {
            Ok(stream) => return Ok(stream),
            Err(e) if Instant::now() >= deadline => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// Rank 0's side of the join: every other rank once, before `deadline`.
fn accept_all(
    listener: &TcpListener,
    env: &LaunchEnv,
    deadline: Instant,
    timeout: Duration,
) -> Result<Vec<(usize, TcpStream)>, DistError> {
    let mut slots: Vec<Option<TcpStream>> = (0..env.world_size).map(|_| None).collect();
    let io = |e| DistError::Connect {
        rank: 0,
        action: "listen on",
        addr: env.master(),
        source: e,
    };
    listener.set_nonblocking(true).map_err(io)?;
    while slots.iter().skip(1).any(Option::is_none) {
        let mut stream = match listener.accept() {
            Ok((stream, _)) => stream,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if Instant::now() >= deadline {
                    let peer = slots.iter().skip(1).position(Option::is_none).unwrap_or(0) + 1;
                    return Err(DistError::Timeout {
                        rank: 0,
                        op: "join",
                        peer,
                        waited: timeout,
                    });
                }
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            Err(e) => return Err(io(e)),
        };
        stream.set_nonblocking(false).map_err(io)?;
        // A connection that is not a rank must not hold up the join for the whole timeout.
        configure(&stream, timeout.min(HELLO_TIMEOUT)).map_err(io)?;
        let mut hello = [0u8; 16];
        if stream.read_exact(&mut hello).is_err() || &hello[..4] != MAGIC {
            tracing::warn!("a connection that is not a FocusDrive rank was refused");
            continue;
        }
        configure(&stream, timeout).map_err(io)?;
        let field =
            |i: usize| u32::from_le_bytes(hello[4 * i..4 * i + 4].try_into().unwrap_or_default());
        let (version, rank, world) = (field(1), field(2) as usize, field(3) as usize);
        let refuse = |detail: String| DistError::Mismatch {
            rank: 0,
            op: "join",
            peer: rank,
            detail,
        };
        if version != VERSION {
            return Err(refuse(format!(
                "speaks protocol {version}, rank 0 speaks {VERSION}"
            )));
        }
        if world != env.world_size {
            return Err(refuse(format!(
                "has WORLD_SIZE={world}, rank 0 has {}",
                env.world_size
            )));
        }
        if rank == 0 || rank >= world || slots[rank].is_some() {
            return Err(refuse(format!(
                "claims RANK={rank}, which is 0, out of range or taken"
            )));
        }
        stream
            .write_all(MAGIC)
            .map_err(|e| wire_error(e, 0, "join", rank, timeout))?;
        slots[rank] = Some(stream);
    }
    Ok(slots
        .into_iter()
        .enumerate()
        .skip(1)
        .filter_map(|(rank, s)| s.map(|s| (rank, s)))
        .collect())
}

fn wire_error(
    e: std::io::Error,
    rank: usize,
    op: &'static str,
    peer: usize,
    timeout: Duration,
) -> DistError {
    match e.kind() {
        ErrorKind::WouldBlock | ErrorKind::TimedOut => DistError::Timeout {
            rank,
            op,
            peer,
            waited: timeout,
        },
        ErrorKind::UnexpectedEof
        | ErrorKind::ConnectionReset
        | ErrorKind::ConnectionAborted
        | ErrorKind::BrokenPipe => DistError::PeerLeft { rank, op, peer },
        _ => DistError::Io {
            rank,
            op,
            peer,
            source: e,
        },
    }
}

/// Header: the collective's code, its sequence number and the payload length.
const HEADER: usize = 1 + 8 + 8;

fn send(
    stream: &mut TcpStream,
    op: Op,
    seq: u64,
    payload: &[u8],
    rank: usize,
    peer: usize,
    timeout: Duration,
) -> Result<(), DistError> {
    let mut header = [0u8; HEADER];
    header[0] = op as u8;
    header[1..9].copy_from_slice(&seq.to_le_bytes());
    header[9..].copy_from_slice(&(payload.len() as u64).to_le_bytes());
    stream
        .write_all(&header)
        .and_then(|()| stream.write_all(payload))
        .and_then(|()| stream.flush())
        .map_err(|e| wire_error(e, rank, op.name(), peer, timeout))
}

fn receive(
    stream: &mut TcpStream,
    op: Op,
    seq: u64,
    rank: usize,
    peer: usize,
    timeout: Duration,
) -> Result<Vec<u8>, DistError> {
    let wire = |e| wire_error(e, rank, op.name(), peer, timeout);
    let mut header = [0u8; HEADER];
    stream.read_exact(&mut header).map_err(wire)?;
    let their_seq = u64::from_le_bytes(header[1..9].try_into().unwrap_or_default());
    let len = u64::from_le_bytes(header[9..].try_into().unwrap_or_default());
    if header[0] != op as u8 || their_seq != seq {
        let theirs = Op::from_code(header[0]).map_or("an unknown collective", Op::name);
        return Err(DistError::Mismatch {
            rank,
            op: op.name(),
            peer,
            detail: format!(
                "is in {theirs} #{their_seq}, rank {rank} in {} #{seq}",
                op.name()
            ),
        });
    }
    let mut payload = vec![0u8; len as usize];
    stream.read_exact(&mut payload).map_err(wire)?;
    Ok(payload)
}
