//! Data parallel training over the TCP group, ranks as threads on loopback: two ranks of batch
//! 1 take the steps of one process of batch 2, each rank trains on its own shard, a failing or
//! silent rank stops the others with an error naming it, a 2-rank run resumes on 2 ranks bit for
//! bit, and a resume on another number of ranks is refused.

use crate::common::{max_abs_diff, GazeWith, ItemHook};
use crate::gaze::{book, description, load, run_config, settings, setup, source, Setup};
use candle_core::{Device, Tensor};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::dist::{Collective, DistError, LaunchEnv, TcpGroup};
use focusdrive_train::gaze::{EvalReport, GazeTask};
use focusdrive_train::{
    fit, fit_distributed, Contribution, FitSummary, Item, RunConfig, TrainError,
};
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub(crate) const TIMEOUT: Duration = Duration::from_secs(60);

/// A free loopback port (bound, read, released).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn env(rank: usize, world_size: usize, port: u16) -> LaunchEnv {
    LaunchEnv {
        rank,
        world_size,
        local_rank: rank,
        master_addr: "127.0.0.1".into(),
        master_port: port,
    }
}

/// Runs `work(rank, group)` on `world` threads joined in one TCP group; the results in rank
/// order.
pub(crate) fn on_ranks<R: Send>(
    world: usize,
    timeout: Duration,
    work: impl Fn(usize, TcpGroup) -> R + Sync,
) -> Vec<R> {
    let port = free_port();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..world)
            .map(|rank| {
                let work = &work;
                scope.spawn(move || {
                    let group = TcpGroup::join(&env(rank, world, port), timeout).unwrap();
                    work(rank, group)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

/// Records which items each step gave the gaze task, and fails at one step on request.
struct Watch {
    seen: Mutex<Vec<(u64, usize)>>,
    fail_at_step: Option<u64>,
}

impl ItemHook for Watch {
    fn contribution(
        &self,
        inner: &GazeTask,
        model: &FocusDriveModel,
        item: Item,
    ) -> Result<Contribution, TrainError> {
        self.seen.lock().unwrap().push((item.step, item.index));
        if self.fail_at_step == Some(item.step) {
            return Err(TrainError::Item {
                task: "gaze",
                index: item.index.to_string(),
                message: "injected failure".into(),
            });
        }
        inner.contribution(model, item)
    }
}

type Watched = GazeWith<Watch>;

fn watched(s: &Setup, model: &FocusDriveModel, fail_at_step: Option<u64>) -> Watched {
    GazeWith {
        inner: GazeTask::new(model, settings(), source(&s.root, "training"), None).unwrap(),
        hook: Watch {
            seen: Mutex::new(Vec::new()),
            fail_at_step,
        },
    }
}

fn batch(batch_size: usize, steps: u64) -> RunConfig {
    RunConfig {
        batch_size,
        ..run_config(steps)
    }
}

/// One rank's run: its summary (or error) and the items its task saw.
type RankRun = (
    Result<FitSummary<EvalReport>, TrainError>,
    Vec<(u64, usize)>,
);

fn train_on_ranks(
    s: &Setup,
    out: &Path,
    world: usize,
    run: &RunConfig,
    fail: Option<(usize, u64)>,
) -> Vec<RankRun> {
    on_ranks(world, TIMEOUT, |rank, group| {
        let model = load(&s.model_dir, Some(description()), rank as u64);
        let task = watched(s, &model, fail.filter(|f| f.0 == rank).map(|f| f.1));
        let result = fit_distributed(&model, &task, run, &book(out), &group, |_| {});
        drop(group);
        (result, task.hook.seen.into_inner().unwrap())
    })
}

fn weights(dir: &Path) -> std::collections::HashMap<String, Tensor> {
    candle_core::safetensors::load(dir.join("model/model.safetensors"), &Device::Cpu).unwrap()
}

/// Two ranks of batch 1 against one process of batch 2, 4 steps on 4 frames (two epochs): the
/// same items per step, the same losses and weights within 1e-6 (measured: bit-identical, since
/// the sums run in the same order), and each rank's shard is its half of every step's window.
/// The ranks start from different random heads (seeds 0 and 1): rank 0's are broadcast.
#[test]
fn two_ranks_of_batch_one_take_the_steps_of_one_process_of_batch_two() {
    let s = setup(4);
    let dir = s.base.parent().unwrap().to_path_buf();
    let model = load(&s.model_dir, Some(description()), 0);
    let solo_task = watched(&s, &model, None);
    // A micro-batch's items run in parallel threads, so the hook would record them in the order
    // they finish; on one thread they run, and are recorded, in window order.
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let solo = one_thread
        .install(|| {
            fit(
                &model,
                &solo_task,
                &batch(2, 4),
                &book(&dir.join("solo")),
                |_| {},
            )
        })
        .unwrap();
    let solo_seen = solo_task.hook.seen.into_inner().unwrap();

    let ranks = train_on_ranks(&s, &dir.join("dp"), 2, &batch(1, 4), None);
    let (rank0, seen0) = &ranks[0];
    let (rank1, seen1) = &ranks[1];
    let (rank0, rank1) = (rank0.as_ref().unwrap(), rank1.as_ref().unwrap());
    assert_eq!((rank0.steps, rank1.steps), (4, 4));
    // Rank r takes position r of each step's window of the shared order.
    for step in 0..4u64 {
        let solo_items: Vec<usize> = solo_seen
            .iter()
            .filter(|e| e.0 == step)
            .map(|e| e.1)
            .collect();
        let of = |seen: &[(u64, usize)]| -> Vec<usize> {
            seen.iter().filter(|e| e.0 == step).map(|e| e.1).collect()
        };
        assert_eq!(solo_items.len(), 2, "step {step}");
        assert_eq!(
            of(seen0),
            vec![solo_items[0]],
            "rank 0's shard at step {step}"
        );
        assert_eq!(
            of(seen1),
            vec![solo_items[1]],
            "rank 1's shard at step {step}"
        );
    }
    // The same steps: losses and log values summed over ranks, every rank's log the same.
    for ((a, b), c) in solo.history.iter().zip(&rank0.history).zip(&rank1.history) {
        assert!(
            (a.loss - b.loss).abs() < 1e-6,
            "loss {} vs {}",
            a.loss,
            b.loss
        );
        assert!(
            (a.grad_norm - b.grad_norm).abs() < 1e-6,
            "grad norm {} vs {}",
            a.grad_norm,
            b.grad_norm
        );
        assert_eq!(
            b.loss.to_bits(),
            c.loss.to_bits(),
            "ranks log the same loss"
        );
        assert_eq!(
            a.extra.keys().collect::<Vec<_>>(),
            b.extra.keys().collect::<Vec<_>>()
        );
        for (k, v) in &a.extra {
            assert!((v - b.extra[k]).abs() < 1e-6, "{k}: {v} vs {}", b.extra[k]);
        }
    }
    let (w_solo, w_dp) = (weights(&dir.join("solo")), weights(&dir.join("dp")));
    assert_eq!(w_solo.len(), w_dp.len());
    for (name, a) in &w_solo {
        let diff = max_abs_diff(a, &w_dp[name]);
        assert!(diff < 1e-6, "{name}: max |Δ| = {diff}");
    }
    // Rank 0 alone wrote the run: its log has the 4 steps once.
    let log = std::fs::read_to_string(dir.join("dp/log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 4);
}

/// Rank 1 fails in its second step: it stops with its own error, and rank 0 — waiting for it
/// in the step's collective — stops at once with an error naming rank 1, long before the
/// timeout.
#[test]
fn a_failing_rank_stops_the_others_with_an_error_naming_it() {
    let s = setup(4);
    let out = s.base.parent().unwrap().join("dp");
    let started = Instant::now();
    let ranks = train_on_ranks(&s, &out, 2, &batch(1, 4), Some((1, 1)));
    assert!(
        started.elapsed() < TIMEOUT / 2,
        "took {:?}",
        started.elapsed()
    );
    match &ranks[1].0 {
        Err(TrainError::Item { message, .. }) => assert_eq!(message, "injected failure"),
        other => panic!("rank 1: {other:?}"),
    }
    match &ranks[0].0 {
        Err(TrainError::Dist(DistError::PeerLeft {
            rank: 0, peer: 1, ..
        })) => {}
        other => panic!("rank 0: {other:?}"),
    }
}

/// A 2-rank run interrupted after its checkpoint at step 3 resumes on 2 ranks and ends bit for
/// bit where the uninterrupted 2-rank run ends.
#[test]
fn a_two_rank_run_resumes_on_two_ranks_where_it_left_off() {
    let s = setup(4);
    let dir = s.base.parent().unwrap().to_path_buf();
    let (straight, resumed) = (dir.join("straight"), dir.join("resumed"));
    for out in [&straight, &resumed] {
        let ranks = train_on_ranks(&s, out, 2, &batch(1, 6), None);
        assert!(ranks.iter().all(|r| r.0.is_ok()));
    }
    std::fs::remove_dir_all(resumed.join("checkpoint-6")).unwrap();
    std::fs::remove_dir_all(resumed.join("model")).unwrap();
    let ranks = train_on_ranks(&s, &resumed, 2, &batch(1, 6), None);
    for (rank, (result, seen)) in ranks.iter().enumerate() {
        let summary = result.as_ref().unwrap();
        assert_eq!(summary.resumed_from, 3, "rank {rank}");
        assert!(
            seen.iter().all(|(step, _)| *step >= 3),
            "rank {rank} redid a step: {seen:?}"
        );
    }
    let bytes = |out: &Path| std::fs::read(out.join("model/model.safetensors")).unwrap();
    assert!(
        bytes(&straight) == bytes(&resumed),
        "the resumed weights differ"
    );
    assert_eq!(
        std::fs::read_to_string(straight.join("log.jsonl")).unwrap(),
        std::fs::read_to_string(resumed.join("log.jsonl")).unwrap()
    );
}

/// A run folder of a 2-rank run does not resume in one process: the refusal names the world
/// size.
#[test]
fn a_resume_on_another_number_of_ranks_is_refused() {
    let s = setup(4);
    let out = s.base.parent().unwrap().join("dp");
    let ranks = train_on_ranks(&s, &out, 2, &batch(1, 2), None);
    assert!(ranks.iter().all(|r| r.0.is_ok()));
    let model = load(&s.model_dir, Some(description()), 0);
    let task = watched(&s, &model, None);
    match fit(&model, &task, &batch(1, 2), &book(&out), |_| {}) {
        Err(TrainError::OtherRun { diff, .. }) => {
            assert_eq!(diff.field, "world_size");
            assert_eq!((diff.old.as_str(), diff.new.as_str()), ("2", "absent"));
        }
        other => panic!("{other:?}"),
    }
}

/// The group's primitives on three ranks: sums in rank order, rank 0's broadcast, every rank's
/// bytes; a rank with another length is named.
#[test]
fn the_tcp_group_sums_broadcasts_and_gathers_across_three_ranks() {
    let results = on_ranks(3, TIMEOUT, |rank, group| {
        let dev = Device::Cpu;
        let mine = Tensor::new(&[rank as f32, 10.0 * rank as f32 + 0.5], &dev).unwrap();
        let sum = group
            .all_reduce_sum(&mine)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let root = group.broadcast(&mine).unwrap().to_vec1::<f32>().unwrap();
        let gathered = group.all_gather_bytes(&vec![rank as u8; rank + 1]).unwrap();
        let odd = Tensor::zeros(2 + usize::from(rank == 2), candle_core::DType::F32, &dev).unwrap();
        let mismatch = group.all_reduce_sum(&odd).err();
        (sum, root, gathered, mismatch)
    });
    for (rank, (sum, root, gathered, _)) in results.iter().enumerate() {
        assert_eq!(sum, &vec![3.0, 31.5], "rank {rank}");
        assert_eq!(root, &vec![0.0, 0.5], "rank {rank}");
        assert_eq!(
            gathered,
            &vec![vec![0u8], vec![1, 1], vec![2, 2, 2]],
            "rank {rank}"
        );
    }
    match &results[0].3 {
        Some(DistError::Mismatch {
            rank: 0,
            peer: 2,
            detail,
            ..
        }) => {
            assert!(detail.contains("3 values"), "{detail}")
        }
        other => panic!("rank 0: {other:?}"),
    }
}

/// A rank that never joins, and a rank that joins but never takes part: rank 0 gives up after
/// the timeout, naming the rank.
#[test]
fn a_silent_rank_times_out_naming_it() {
    let short = Duration::from_secs(2);
    let port = free_port();
    match TcpGroup::join(&env(0, 2, port), short) {
        Err(DistError::Timeout {
            op: "join",
            peer: 1,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    let results = on_ranks(2, short, |rank, group| {
        if rank == 1 {
            std::thread::sleep(short * 3);
            return None;
        }
        let t = Tensor::new(&[1f32], &Device::Cpu).unwrap();
        group.all_reduce_sum(&t).err()
    });
    match &results[0] {
        Some(DistError::Timeout {
            op: "all-reduce",
            peer: 1,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}
