//! `focusdrive launch --gpus N -- <command>`: one process per rank on this machine, torchrun's
//! way.
//!
//! Each rank gets `RANK`, `WORLD_SIZE`, `LOCAL_RANK`, `MASTER_ADDR` and `MASTER_PORT` (a free
//! loopback port unless given) and `CUDA_VISIBLE_DEVICES` narrowed to its own GPU (the
//! `LOCAL_RANK`-th of the visible ones), so every rank's command says `--device cuda:0`. The
//! training commands read that environment and train data parallel (`focusdrive_train::dist`);
//! ranks above 0 stay quiet but for errors. When a rank exits with an error the others are
//! killed at once — a rank waiting in NCCL for a dead peer would otherwise wait forever — and
//! the launch fails naming it; it succeeds when every rank does. Killed is each rank's own
//! process: a rank command that is a shell script should `exec` its program. On Linux a rank
//! also gets SIGTERM when the launcher itself dies (Ctrl-C, a scheduler's kill), so no rank
//! outlives its launch.

use anyhow::{bail, Context, Result};
use clap::Args;
use std::process::{Child, Command, ExitStatus};
use std::time::Duration;

/// `focusdrive launch`.
#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// Ranks to start (one per GPU).
    #[arg(long, value_parser = super::args::at_least_one)]
    gpus: usize,
    /// Rank 0's address, as the ranks reach it.
    #[arg(long, default_value = "127.0.0.1")]
    master_addr: String,
    /// Rank 0's port (default: a free port of this machine).
    #[arg(long)]
    master_port: Option<u16>,
    /// The command every rank runs, after `--`.
    #[arg(last = true, required = true, num_args = 1..)]
    command: Vec<String>,
}

/// Starts the ranks and waits for them (module doc).
pub fn run(a: LaunchArgs) -> Result<()> {
    let port = match a.master_port {
        Some(0) => bail!("--master-port: expected a port from 1 to 65535, got 0"),
        Some(p) => p,
        None => std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .context("finding a free port for MASTER_PORT")?
            .port(),
    };
    let visible: Option<Vec<String>> = std::env::var("CUDA_VISIBLE_DEVICES")
        .ok()
        .map(|v| v.split(',').map(str::trim).map(String::from).collect());
    if let Some(v) = &visible {
        if v.len() < a.gpus {
            bail!(
                "--gpus {}: CUDA_VISIBLE_DEVICES={} lists only {} devices",
                a.gpus,
                v.join(","),
                v.len()
            );
        }
    }
    let (program, args) = a.command.split_first().context("no command after --")?;
    let mut ranks: Vec<(usize, Child)> = Vec::with_capacity(a.gpus);
    for rank in 0..a.gpus {
        let gpu = visible
            .as_ref()
            .map_or_else(|| rank.to_string(), |v| v[rank].clone());
        let mut command = Command::new(program);
        stop_with_launcher(&mut command);
        let child = command
            .args(args)
            .env("RANK", rank.to_string())
            .env("LOCAL_RANK", rank.to_string())
            .env("WORLD_SIZE", a.gpus.to_string())
            .env("MASTER_ADDR", &a.master_addr)
            .env("MASTER_PORT", port.to_string())
            .env("CUDA_VISIBLE_DEVICES", gpu)
            .spawn();
        match child {
            Ok(child) => ranks.push((rank, child)),
            Err(e) => {
                stop(&mut ranks);
                return Err(e).with_context(|| format!("starting rank {rank}: `{program}`"));
            }
        }
    }
    tracing::info!(ranks = a.gpus, port, "launched");
    let mut done = vec![false; ranks.len()];
    loop {
        let mut failed = None;
        for (i, (rank, child)) in ranks.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Some(status) = child.try_wait().context("waiting for a rank")? {
                done[i] = true;
                if !status.success() {
                    failed = Some((*rank, status));
                    break;
                }
            }
        }
        if let Some((rank, status)) = failed {
            stop(&mut ranks);
            bail!(
                "rank {rank} of {} {}; the other ranks were stopped",
                a.gpus,
                describe(status)
            );
        }
        if done.iter().all(|&d| d) {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Has the kernel send the rank SIGTERM when the launcher dies.
#[cfg(target_os = "linux")]
fn stop_with_launcher(command: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe and touches only the new process.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Elsewhere a rank outlives a launcher that is killed.
#[cfg(not(target_os = "linux"))]
fn stop_with_launcher(_: &mut Command) {}

/// Kills the ranks still running and reaps them.
fn stop(ranks: &mut [(usize, Child)]) {
    for (_, child) in ranks.iter_mut() {
        if matches!(child.try_wait(), Ok(None)) {
            let _ = child.kill();
        }
        let _ = child.wait();
    }
}

fn describe(status: ExitStatus) -> String {
    match status.code() {
        Some(code) => format!("exited with status {code}"),
        None => format!("was stopped ({status})"),
    }
}
