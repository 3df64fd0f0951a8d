//! GRPO: group-relative reinforcement fine-tuning of the SFT planner with the in-process PDMS
//! reward (paper Sec. 3.4.2, eq. grpo-advantage and grpo-objective; App. A.3.3).
//!
//! What it is, per scene (one item of the loop):
//! 1. **Group sampling**: G completions of the planning prompt from the current policy
//!    (temperature 1.1, top-p 1, at most 512 new tokens), row r drawing from its own stream
//!    seeded by `(seed, step, scene, r)` (`focusdrive_model::qwen3vl::row_seed`), the G rows
//!    decoded as one batch over the prompt prefilled once — so a resumed run samples the same.
//! 2. **Reward** ([`Reward`], TRL's `reward_funcs`; the paper's is [`PdmReward`]): each
//!    completion's waypoints parsed (a short answer padded by repeating its last waypoint, at
//!    least one needed) and scored by `focusdrive-pdm` on the scene prepared once (unscaled PDMS
//!    v1, or EPDMS); a parse or scoring failure gets reward 0. The reward's identity is part of
//!    the run's (`settings.reward`).
//! 3. **Advantages**: `A_i = (r_i − mean r) / (std r + 1e-4)` with the unbiased standard deviation
//!    (`torch.std`, what TRL's GRPO trainer uses); a group with `std r < 0.05` is left out of the
//!    update (its item returns no loss; see [`crate::fit`](mod@crate::fit) for a step whose groups are all out).
//! 4. **Loss**: `(1/G) Σ_i (1/|Y_i|) Σ_t [−A_i·log π_θ(y_it) + β·k3_it]`,
//!    `k3 = exp(Δ) − Δ − 1`, `Δ = log π_ref − log π_θ`, β = 0.04, over every generated token
//!    (focus references, plan, waypoints and the closing `<|im_end|>`), nothing after it;
//!    advantages and samples fixed; no ratio clipping (on-policy: one update per sample). The
//!    log-probabilities of both policies are those of the temperature-scaled logits, as TRL
//!    computes them (`logits / temperature`); the gradient equals TRL's
//!    `exp(logp − logp.detach())·A` form, whose value is `−A + β·k3` instead.
//!
//! Logged per step (`log.jsonl`). Pooled over the rows of the step's groups
//! ([`Logged::Pooled`]: sums over sums, so a group of fewer rows or tokens weighs less): the
//! sampled mean `reward`, `parse_rate`, `focus_rate` (rows with at least one focus span),
//! `completion_tokens` (per row), `entropy` — the sampled tokens' mean entropy (nats, per
//! token of every row) of the policy distribution each was drawn from at the sampling
//! temperature ([`sampling_entropies`]) — and `parsed_reward`, the mean reward of the parsed
//! rows (null only when no row of the step parsed). Averaged over the step's groups: each
//! group's `reward_std`, `skipped` (the share of groups left out) and `kl` (the group's mean
//! k3 per token, 0 for a skipped group).
//!
//! Data parallel (the paper: one completion per GPU): every rank works on the same scene
//! ([`crate::Sharding::Shared`]) and samples, scores and trains on its share of the G rows
//! ([`rank_rows`]) in its [`Task::micro_batch`]; the rewards are gathered
//! for the advantages, and the ranks' loss parts and gradients sum to the group's — the step of
//! one process, up to float rounding.
//!
//! The reference policy is the SFT model loaded frozen (no gradients, no optimiser state).
//! Optimiser (the command's defaults): AdamW lr 1e-5, no weight decay, clip 1.0, 4000 steps,
//! no warm-up, linear decay (the Trainer's and TRL's default scheduler; the paper names none).
//! What it is not: PPO (no value model, no clipping) or a multi-update-per-sample trainer.

use super::data::PlanSet;
use super::encode::plan_prompt;
use super::eval::{poses, scorers};
use super::predict::{DecodeSettings, ParseOutcome, PlanPrediction};
use super::task::PlanEvalSet;
use crate::dist::{all_gather_json, Collective};
use crate::error::{Result, TrainError};
use crate::fit::{Contribution, Evaluated, Item, Logged, MicroBatch, Sharding, StepContext, Task};
use crate::identity::files_identity;
use crate::param::{model_groups, ParamGroup};
use candle_core::Tensor;
use focusdrive_model::model::ImageInput;
use focusdrive_model::padt::{
    completion_logprobs, generate_mixed_batch, FocusPrompt, LogprobOptions,
};
use focusdrive_model::qwen3vl::generate::log_softmax;
use focusdrive_model::qwen3vl::{row_seed, Prompts, SamplingOptions};
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::score::{ScoreOptions, Scorer};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// A GRPO reward (TRL's `reward_funcs`): the reward of each completion of a group. Another
/// reward plugs in by implementing it and passing it to [`GrpoTask::new`].
pub trait Reward: Send + Sync {
    /// What the run's identity records as `settings.reward` (a resume must match it).
    fn identity(&self) -> Value;
    /// The rewards of `completions`, the group's completions read back in row order, of scene
    /// `scene` of the training split `set`: one per completion.
    fn rewards(
        &self,
        set: &PlanSet,
        scene: usize,
        completions: &[&PlanPrediction],
    ) -> Result<Vec<f64>>;
}

/// The paper's reward: a completion's trajectory scored by `focusdrive-pdm` on its scene,
/// prepared once — unscaled PDMS of NAVSIM v1.1 ([`PdmReward::pdms`], the paper's) or EPDMS of
/// NAVSIM v2 ([`PdmReward::epdms`]; human filter on, no previous frame, so EC is absent). A
/// completion without a trajectory, a scoring failure or a non-finite score gets 0.
pub struct PdmReward {
    version: Version,
    scorers: Vec<Scorer>,
}

impl PdmReward {
    /// PDMS on the scenes of `set` (each prepared here, once).
    pub fn pdms(set: &PlanSet) -> Result<Self> {
        Self::new(Version::V1, set)
    }

    /// EPDMS on the scenes of `set` (each prepared here, once).
    pub fn epdms(set: &PlanSet) -> Result<Self> {
        Self::new(Version::V2, set)
    }

    fn new(version: Version, set: &PlanSet) -> Result<Self> {
        Ok(Self {
            version,
            scorers: scorers(set, set.len())?,
        })
    }
}

impl Reward for PdmReward {
    fn identity(&self) -> Value {
        json!(match self.version {
            Version::V1 => "pdms",
            Version::V2 => "epdms",
        })
    }

    fn rewards(
        &self,
        set: &PlanSet,
        scene: usize,
        completions: &[&PlanPrediction],
    ) -> Result<Vec<f64>> {
        let scorer = self.scorers.get(scene).ok_or_else(|| TrainError::Item {
            task: "grpo",
            index: scene.to_string(),
            message: format!(
                "the reward was prepared on {} scenes, the split {} has {}",
                self.scorers.len(),
                set.dir().display(),
                set.len()
            ),
        })?;
        let trajectories: Vec<Option<Vec<focusdrive_pdm::geometry::Se2>>> = completions
            .iter()
            .map(|p| p.parsed.as_ref().map(|c| poses(&c.waypoints)))
            .collect();
        let scored: Vec<&[focusdrive_pdm::geometry::Se2]> = trajectories
            .iter()
            .flatten()
            .map(|t| t.as_slice())
            .collect();
        let mut results = scorer
            .score_many(&scored, ScoreOptions::new(self.version))
            .into_iter();
        Ok(trajectories
            .iter()
            .map(|t| match t {
                None => 0.0,
                Some(_) => match results.next() {
                    Some(Ok(r)) if r.score.is_finite() => r.score,
                    Some(Ok(_)) | Some(Err(_)) | None => 0.0,
                },
            })
            .collect())
    }
}

/// The largest [`GrpoSettings::group`]: completions sampled, scored and held per scene at once
/// (the paper's G is 16).
pub const MAX_GROUP: usize = 256;

/// GRPO's settings (part of a run's identity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrpoSettings {
    /// Completions per scene G (paper: 16).
    pub group: usize,
    /// Sampling temperature (paper: 1.1).
    pub temperature: f64,
    /// Nucleus mass (paper: 1, no truncation).
    pub top_p: f64,
    /// Generated-token limit (paper: 512).
    pub max_new_tokens: usize,
    /// KL coefficient β (paper: 0.04).
    pub beta: f64,
    /// Learning rate (paper: 1e-5).
    pub lr: f64,
    /// AdamW weight decay (paper: none).
    pub weight_decay: f64,
    /// Groups whose reward std is below this are left out of the update (paper: 0.05).
    pub min_reward_std: f64,
    /// The advantage's stabiliser δ (paper: 1e-4).
    pub advantage_eps: f64,
}

impl Default for GrpoSettings {
    fn default() -> Self {
        Self {
            group: 16,
            temperature: 1.1,
            top_p: 1.0,
            max_new_tokens: 512,
            beta: 0.04,
            lr: 1e-5,
            weight_decay: 0.0,
            min_reward_std: 0.05,
            advantage_eps: 1e-4,
        }
    }
}

impl GrpoSettings {
    /// Checks every setting, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, value: String, expected: &'static str| {
            Err(TrainError::InvalidSetting {
                field,
                value,
                expected,
            })
        };
        if self.group < 2 {
            return bad(
                "group",
                self.group.to_string(),
                "at least 2 (a group needs a spread of rewards)",
            );
        }
        if self.group > MAX_GROUP {
            return Err(TrainError::TooLarge {
                field: "group",
                value: self.group.to_string(),
                max: MAX_GROUP as u64,
            });
        }
        DecodeSettings {
            max_new_tokens: self.max_new_tokens,
            ..DecodeSettings::default()
        }
        .validate()?;
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return bad(
                "temperature",
                self.temperature.to_string(),
                "a finite number > 0 (GRPO samples)",
            );
        }
        if !(self.top_p > 0.0 && self.top_p <= 1.0) {
            return bad("top_p", self.top_p.to_string(), "in (0, 1]");
        }
        for (field, v) in [
            ("beta", self.beta),
            ("lr", self.lr),
            ("weight_decay", self.weight_decay),
            ("min_reward_std", self.min_reward_std),
            ("advantage_eps", self.advantage_eps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v.to_string(), "a finite number ≥ 0");
            }
        }
        Ok(())
    }
}

/// A generated row up to and including its first stop token (TRL's completion mask: the tokens
/// after the end of a completion are not part of it).
pub fn up_to_stop<'a>(ids: &'a [u32], stops: &[u32]) -> &'a [u32] {
    match ids.iter().position(|id| stops.contains(id)) {
        Some(i) => &ids[..=i],
        None => ids,
    }
}

/// One sampled completion.
#[derive(Debug, Clone)]
pub struct Completion {
    /// Generated ids (local references), the stop token included when hit.
    pub ids: Vec<u32>,
    /// The completion read back.
    pub prediction: PlanPrediction,
    /// Its reward.
    pub reward: f64,
    /// The sum over its tokens of the entropy (nats) of the distribution each was sampled from
    /// ([`sampling_entropies`]).
    pub entropy: f64,
}

/// The entropy (nats) of each row of `logits` `(T, W)` after dividing by `temperature`:
/// `H_t = −Σ_w p_tw log p_tw`, `p_t = softmax(logits_t / T)` — at the sampling temperature,
/// the entropy of the distribution a GRPO token is drawn from (top-p 1: no truncation). In f32
/// whatever the logits' dtype, summed in f64.
pub fn sampling_entropies(logits: &Tensor, temperature: f64) -> Result<Vec<f64>> {
    let scaled = (logits.to_dtype(candle_core::DType::F32)? / temperature)?;
    let logp = log_softmax(&scaled)?;
    // p log p → 0 where p underflows to 0 (log p = −inf would give NaN).
    let plogp = (logp.exp()? * logp.clamp(f32::MIN, f32::MAX)?)?;
    let rows: Vec<Vec<f32>> = plogp.to_vec2()?;
    Ok(rows
        .iter()
        .map(|r| -r.iter().map(|&x| f64::from(x)).sum::<f64>())
        .collect())
}

/// The summed sampling entropy of the first `tokens` generated tokens of `out` under `model`
/// at `temperature`: the logits over text ∪ the image's own references recomputed from the
/// hidden states that produced them, in blocks of 64 tokens (a block's logits at a time).
fn generation_entropy(
    model: &FocusDriveModel,
    out: &focusdrive_model::padt::MixedGeneration,
    tokens: usize,
    temperature: f64,
) -> Result<f64> {
    let vlm = model.network.vlm();
    let mut sum = 0.0;
    for start in (0..tokens).step_by(64) {
        let h = out.hidden.narrow(0, start, 64.min(tokens - start))?;
        let logits = if out.prototypes.dim(0)? == 0 {
            vlm.logits(&h)?
        } else {
            vlm.logits_with_extra(&h, &out.prototypes)?
        };
        sum += sampling_entropies(&logits, temperature)?
            .iter()
            .sum::<f64>();
    }
    Ok(sum)
}

/// The group statistics of rewards: mean, unbiased std and the advantages.
pub fn advantages(rewards: &[f64], eps: f64) -> (f64, f64, Vec<f64>) {
    let g = rewards.len() as f64;
    let mean = rewards.iter().sum::<f64>() / g;
    let var = rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (g - 1.0);
    let std = var.sqrt();
    let adv = rewards.iter().map(|r| (r - mean) / (std + eps)).collect();
    (mean, std, adv)
}

/// Per-token log-probabilities `(|Y_i|,)` of each of `completions` after the one `prompt` under
/// `model`, over text ∪ the image's own references, from the temperature-scaled logits (one
/// batched teacher-forced forward, the prompt prefilled once). `with_grad` keeps the graph (the
/// policy); the frozen reference passes `false`.
pub fn group_logprobs(
    model: &FocusDriveModel,
    prompt: &[u32],
    image: &ImageInput,
    completions: &[Vec<u32>],
    temperature: f64,
    with_grad: bool,
) -> Result<Vec<Tensor>> {
    let prompts = Prompts::Shared {
        prompt: FocusPrompt {
            ids: prompt,
            pixel_values: &image.pixel_values,
            grid: image.grid,
        },
        rows: completions.len(),
    };
    let opts = LogprobOptions {
        temperature,
        with_grad,
    };
    let out = completion_logprobs(&model.network, &prompts, completions, &opts)?;
    let rows = out
        .lengths
        .iter()
        .enumerate()
        .map(|(b, &n)| out.logprobs.get(b)?.narrow(0, 0, n))
        .collect::<candle_core::Result<Vec<Tensor>>>()?;
    Ok(rows)
}

/// The GRPO loss (module doc, step 4) of rows of a group of `group` completions holding
/// `group_tokens` tokens in all, and their part of the group's mean k3 per token: `policy` and
/// `reference` are per-token log-probability tensors `(|Y_i|,)`, `advantages` fixed. Given every
/// row of the group this is the group's loss and mean k3; given a rank's share of the rows
/// (a group spread over ranks), the parts sum over the ranks to them.
pub fn group_loss(
    policy: &[Tensor],
    reference: &[Tensor],
    advantages: &[f64],
    beta: f64,
    group: usize,
    group_tokens: usize,
) -> Result<(Tensor, f64)> {
    let mut per_seq = Vec::with_capacity(policy.len());
    let mut kl_sum = 0.0;
    for ((lp, lr), a) in policy.iter().zip(reference).zip(advantages) {
        let n = lp.dim(0)?;
        let delta = (lr.detach() - lp)?;
        let k3 = ((delta.exp()? - &delta)? - 1.0)?;
        kl_sum += f64::from(k3.sum_all()?.to_scalar::<f32>()?);
        let per_token = ((lp * -*a)? + (k3 * beta)?)?;
        per_seq.push((per_token.sum_all()? / n as f64)?);
    }
    let loss = (Tensor::stack(&per_seq, 0)?.sum_all()? / group as f64)?;
    Ok((loss, kl_sum / group_tokens.max(1) as f64))
}

/// The rows of a group of `group` completions that rank `rank` of `world` samples and scores:
/// a contiguous share, sizes differing by at most one (the paper: one completion per GPU).
pub fn rank_rows(group: usize, world: usize, rank: usize) -> std::ops::Range<usize> {
    group * rank / world..group * (rank + 1) / world
}

/// What the ranks sharing a group tell each other of a sampled row.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct RowSummary {
    /// The reward's IEEE bits (exact, NaN-safe).
    reward: u64,
    /// Generated tokens.
    tokens: usize,
    /// Whether it parsed.
    parsed: bool,
    /// Whether it has a focus.
    focus: bool,
    /// Its summed sampling entropy's IEEE bits.
    entropy: u64,
}

impl RowSummary {
    fn of(completion: &Completion) -> Self {
        Self {
            reward: completion.reward.to_bits(),
            entropy: completion.entropy.to_bits(),
            tokens: completion.ids.len(),
            parsed: !matches!(
                completion.prediction.outcome,
                ParseOutcome::Unparseable { .. }
            ),
            focus: completion.prediction.has_focus(),
        }
    }
}

/// What a GRPO run evaluates: greedy PDMS on a fixed set of training scenes (before vs after is
/// the paper's "it should rise"), and the held-out split.
#[derive(Debug, Clone)]
pub struct GrpoEval {
    /// How many of the first training scenes to decode greedily.
    pub train_scenes: usize,
    /// The held-out split, if any.
    pub test: Option<PlanEvalSet>,
}

/// The GRPO task over a planning split.
pub struct GrpoTask {
    settings: GrpoSettings,
    reward: Box<dyn Reward>,
    reference: FocusDriveModel,
    train: PlanSet,
    eval: GrpoEval,
}

impl std::fmt::Debug for GrpoTask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GrpoTask")
            .field("settings", &self.settings)
            .field("reward", &self.reward.identity())
            .field("reference", &self.reference.dir())
            .field("scenes", &self.train.len())
            .finish()
    }
}

/// A GRPO evaluation: the greedy rows on training scenes and, when given, on the test split.
#[derive(Debug, Clone)]
pub struct GrpoReport {
    /// Greedy decoding of the first training scenes.
    pub train: super::eval::PlanEval,
    /// Greedy decoding of the held-out split.
    pub test: Option<super::eval::PlanEval>,
}

impl GrpoTask {
    /// The paper's GRPO run: 4000 steps of one scene (G completions), no warm-up, linear decay,
    /// clip 1.
    pub fn preset() -> crate::RunConfig {
        crate::RunConfig {
            epochs: None,
            steps: Some(4000),
            warmup: crate::Warmup::Steps(0),
            decay: crate::Decay::Linear,
            ..crate::RunConfig::default()
        }
    }

    /// The task: `reference` is the frozen SFT policy (the policy being trained starts from the
    /// same directory), `reward` scores the completions of `train`'s scenes (e.g.
    /// [`PdmReward::pdms`] of `train`).
    pub fn new(
        policy: &FocusDriveModel,
        reference: FocusDriveModel,
        settings: GrpoSettings,
        reward: impl Reward + 'static,
        train: PlanSet,
        eval: GrpoEval,
    ) -> Result<Self> {
        settings.validate()?;
        if !reference.is_frozen() {
            return Err(TrainError::InvalidSetting {
                field: "reference",
                value: reference.dir().display().to_string(),
                expected: "a frozen model (FocusDriveModel::load_frozen)",
            });
        }
        if reference.variant() != policy.variant() {
            return Err(TrainError::InvalidSetting {
                field: "reference",
                value: reference.variant().to_string(),
                expected: "the policy's variant",
            });
        }
        Ok(Self {
            settings,
            reward: Box::new(reward),
            reference,
            train,
            eval,
        })
    }

    /// Samples rows `rows` of the group of scene `i` at step `step` of a run seeded `seed`
    /// (`0..G` for the whole group), with rewards; a row samples the same whichever rows are
    /// drawn with it, up to float rounding (it draws from its own stream).
    pub fn sample_group(
        &self,
        model: &FocusDriveModel,
        i: usize,
        step: u64,
        seed: u64,
        rows: std::ops::Range<usize>,
    ) -> Result<(Vec<u32>, ImageInput, Vec<Completion>)> {
        let s = &self.settings;
        let image = self.train.image(model, i)?;
        let prompt = model
            .codec
            .prompt_ids(&plan_prompt(self.train.sample(i), model.variant())?, &image)?;
        let stops = model.codec.stop_ids();
        let params = SamplingOptions {
            temperature: s.temperature,
            top_p: s.top_p,
            top_k: None,
            seed,
            max_new_tokens: s.max_new_tokens,
            stop_tokens: stops.clone(),
        };
        let seeds: Vec<u64> = rows
            .clone()
            .map(|row| row_seed(seed, step, i as u64, row as u64))
            .collect();
        if seeds.is_empty() {
            return Ok((prompt, image, Vec::new()));
        }
        let prompts = Prompts::Shared {
            prompt: FocusPrompt {
                ids: &prompt,
                pixel_values: &image.pixel_values,
                grid: image.grid,
            },
            rows: seeds.len(),
        };
        let mut completions = Vec::with_capacity(seeds.len());
        for out in generate_mixed_batch(&model.network, &prompts, &params, &seeds)? {
            let generated: Vec<u32> = out.tokens.iter().map(|t| t.id).collect();
            let ids = up_to_stop(&generated, &stops).to_vec();
            let text: Vec<u32> = ids
                .iter()
                .copied()
                .filter(|id| !stops.contains(id))
                .collect();
            let completion = model.codec.decode(&text, &image)?;
            let prediction = PlanPrediction::from_completion(
                &self.train.sample(i).token,
                completion,
                ids.len(),
                image.num_cells(),
            );
            let entropy = generation_entropy(model, &out, ids.len(), s.temperature)?;
            completions.push(Completion {
                ids,
                prediction,
                reward: 0.0,
                entropy,
            });
        }
        let predictions: Vec<&PlanPrediction> = completions.iter().map(|c| &c.prediction).collect();
        let rewards = self.reward.rewards(&self.train, i, &predictions)?;
        if rewards.len() != completions.len() {
            return Err(TrainError::Item {
                task: "grpo",
                index: i.to_string(),
                message: format!(
                    "the reward gave {} values for {} completions",
                    rewards.len(),
                    completions.len()
                ),
            });
        }
        for (completion, reward) in completions.iter_mut().zip(rewards) {
            completion.reward = reward;
        }
        Ok((prompt, image, completions))
    }

    /// Rank `comm.rank()`'s part of the group of `item`: it samples and scores its rows
    /// ([`rank_rows`]), the rewards are gathered for the advantages, and it computes its rows'
    /// part of the loss; over the ranks, the parts' losses and logged values sum to the group's.
    fn group_part(
        &self,
        model: &FocusDriveModel,
        item: Item,
        comm: &dyn Collective,
    ) -> Result<Contribution> {
        let s = &self.settings;
        let rows = rank_rows(s.group, comm.world_size(), comm.rank());
        let (prompt, image, completions) =
            self.sample_group(model, item.index, item.step, item.seed, rows.clone())?;
        let mine: Vec<RowSummary> = completions.iter().map(RowSummary::of).collect();
        // Every row of the group, in row order (the ranks' shares in rank order).
        let group: Vec<RowSummary> = all_gather_json(comm, "grpo group", &mine)?
            .into_iter()
            .flatten()
            .collect();
        let rewards: Vec<f64> = group.iter().map(|r| f64::from_bits(r.reward)).collect();
        let (_, std, adv) = advantages(&rewards, s.advantage_eps);
        let g = group.len() as f64;
        let count = |f: fn(&RowSummary) -> bool| group.iter().filter(|r| f(r)).count() as f64;
        let group_tokens: usize = group.iter().map(|r| r.tokens).sum();
        let sum = |f: fn(&RowSummary) -> f64| group.iter().map(f).sum::<f64>();
        let parsed_sum = sum(|r| {
            if r.parsed {
                f64::from_bits(r.reward)
            } else {
                0.0
            }
        });
        // The group's statistics are the same on every rank: rank 0 alone logs them, so that
        // their sum over the ranks is the group's.
        let share = if comm.rank() == 0 { 1.0 } else { 0.0 };
        let skipped = std.is_nan() || std < s.min_reward_std;
        // Means over rows or tokens pooled over the step's groups (sums over sums); the
        // group's own statistics averaged over the groups.
        let pooled = |num: f64, den: f64| Logged::Pooled {
            num: num * share,
            den: den * share,
        };
        let mean = |v: f64| Logged::Mean(v * share);
        let mut logged: Vec<(&'static str, Logged)> = vec![
            ("reward", pooled(sum(|r| f64::from_bits(r.reward)), g)),
            ("reward_std", mean(std)),
            ("parse_rate", pooled(count(|r| r.parsed), g)),
            ("focus_rate", pooled(count(|r| r.focus), g)),
            ("completion_tokens", pooled(group_tokens as f64, g)),
            ("skipped", mean(if skipped { 1.0 } else { 0.0 })),
            (
                "entropy",
                pooled(sum(|r| f64::from_bits(r.entropy)), group_tokens as f64),
            ),
            ("parsed_reward", pooled(parsed_sum, count(|r| r.parsed))),
        ];
        if skipped {
            return Ok(Contribution { loss: None, logged });
        }
        let ids: Vec<Vec<u32>> = completions.into_iter().map(|c| c.ids).collect();
        if ids.is_empty() {
            // More ranks than completions: this rank has no row of the group.
            logged.push(("kl", Logged::Mean(0.0)));
            return Ok(Contribution { loss: None, logged });
        }
        let policy = group_logprobs(model, &prompt, &image, &ids, s.temperature, true)?;
        let reference =
            group_logprobs(&self.reference, &prompt, &image, &ids, s.temperature, false)?;
        let (loss, kl) = group_loss(
            &policy,
            &reference,
            &adv[rows],
            s.beta,
            group.len(),
            group_tokens,
        )?;
        logged.push(("kl", Logged::Mean(kl)));
        Ok(Contribution {
            loss: Some(loss),
            logged,
        })
    }
}

/// The settings' part of a GRPO run's identity: the settings with the reward's identity after
/// their fields as `reward`, where it was when it was one of them, so that runs of the PDMS /
/// EPDMS reward keep their `run.json`.
fn settings_identity(settings: &GrpoSettings, reward: &dyn Reward) -> Value {
    let mut value = json!(settings);
    value["reward"] = reward.identity();
    value
}

impl Task for GrpoTask {
    type Report = GrpoReport;

    fn name(&self) -> &'static str {
        "grpo"
    }

    fn len(&self) -> usize {
        self.train.len()
    }

    fn param_groups(&self, model: &FocusDriveModel) -> Vec<ParamGroup> {
        model_groups(model, self.settings.lr, self.settings.weight_decay)
    }

    /// Every rank works on the same scenes.
    fn sharding(&self) -> Sharding {
        Sharding::Shared
    }

    /// The group of each scene spread over the ranks (the paper: one completion per GPU): each
    /// rank samples, scores and trains on its rows ([`rank_rows`]); the scenes one by one.
    fn micro_batch(&self, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch> {
        // Ranks sharing a group exchange data inside it: their items run in order.
        let ctx = StepContext {
            parallel: ctx.parallel && ctx.comm.world_size() == 1,
            ..*ctx
        };
        ctx.one_by_one(items, |item| self.group_part(ctx.model, item, ctx.comm))
    }

    fn evaluate(
        &self,
        model: &FocusDriveModel,
        limit: Option<usize>,
    ) -> Result<Option<Evaluated<GrpoReport>>> {
        let decode = DecodeSettings {
            max_new_tokens: self.settings.max_new_tokens,
            ..DecodeSettings::default()
        };
        let label = model.variant().label();
        let n = self.eval.train_scenes.min(self.train.len());
        let train =
            super::eval::evaluate_plans(model, &self.train, label, decode, Some(n), false, &|| {})?;
        let mut metrics = vec![
            (
                "train_pdms".to_string(),
                train.methods[0].pdms.mean_of("pdms"),
            ),
            ("train_parse_rate".to_string(), train.rates.parse_rate()),
        ];
        let test = match &self.eval.test {
            Some(t) => {
                let r = super::eval::evaluate_plans(
                    model,
                    &t.set,
                    label,
                    t.decode,
                    limit,
                    false,
                    &|| {},
                )?;
                metrics.push(("pdms".to_string(), r.methods[0].pdms.mean_of("pdms")));
                metrics.push(("epdms".to_string(), r.methods[0].epdms.mean_of("epdms")));
                Some(r)
            }
            None => None,
        };
        Ok(Some(Evaluated {
            metrics,
            report: GrpoReport { train, test },
        }))
    }

    fn identity(&self) -> Result<Value> {
        Ok(json!({
            "settings": settings_identity(&self.settings, self.reward.as_ref()),
            "reference": crate::identity::dir_identity(self.reference.dir())?,
            "train": {
                "split": self.train.dir().file_name().map(|n| n.to_string_lossy().to_string()),
                "files": files_identity(self.train.dir(), &self.train.files())?,
            },
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_group_is_shared_out_in_contiguous_rows_differing_by_at_most_one() {
        let shares = |g, w| (0..w).map(|r| rank_rows(g, w, r)).collect::<Vec<_>>();
        assert_eq!(shares(16, 16)[5], 5..6);
        assert_eq!(shares(4, 1), vec![0..4]);
        assert_eq!(shares(4, 3), vec![0..1, 1..2, 2..4]);
        // More ranks than rows: some ranks have none.
        assert_eq!(shares(2, 4), vec![0..0, 0..1, 1..1, 1..2]);
    }

    /// The settings' identity, byte for byte as `run.json` recorded it when the reward was the
    /// settings' last field (`"reward": "pdms"` / `"epdms"`), for the paper's settings. (The
    /// crate's serde_json keeps insertion order, as the CLI's: `focusdrive-unified-features`.)
    #[test]
    fn the_pdm_rewards_keep_the_settings_identity_of_earlier_runs() {
        let text = |version| {
            let reward = PdmReward {
                version,
                scorers: Vec::new(),
            };
            serde_json::to_string(&settings_identity(&GrpoSettings::default(), &reward)).unwrap()
        };
        let earlier = |reward: &str| {
            format!(
                "{{\"group\":16,\"temperature\":1.1,\"top_p\":1.0,\"max_new_tokens\":512,\
                 \"beta\":0.04,\"lr\":0.00001,\"weight_decay\":0.0,\"min_reward_std\":0.05,\
                 \"advantage_eps\":0.0001,\"reward\":\"{reward}\"}}"
            )
        };
        assert_eq!(text(Version::V1), earlier("pdms"));
        assert_eq!(text(Version::V2), earlier("epdms"));
    }

    /// Entropies of constructed distributions: uniform over 4 is ln 4 at any temperature; the
    /// logits (0, ln 3) give p = (¼, ¾) at T = 1, and (0, 2 ln 3) the same at T = 2; a token
    /// whose probability underflows to 0, or whose logit is −inf, adds nothing (no NaN).
    #[test]
    fn sampling_entropy_of_constructed_distributions() {
        let ln3 = 3f32.ln();
        let logits = Tensor::new(
            &[
                [0f32, 0.0, 0.0, 0.0],
                [0.0, ln3, -1e4, f32::NEG_INFINITY],
                [0.0, 2.0 * ln3, -1e4, -1e4],
            ],
            &candle_core::Device::Cpu,
        )
        .unwrap();
        let quarter = -(0.25f64 * 0.25f64.ln() + 0.75 * 0.75f64.ln());
        let at1 = sampling_entropies(&logits, 1.0).unwrap();
        assert!((at1[0] - 4f64.ln()).abs() < 1e-6, "{at1:?}");
        assert!((at1[1] - quarter).abs() < 1e-6, "{at1:?}");
        let at2 = sampling_entropies(&logits, 2.0).unwrap();
        assert!((at2[0] - 4f64.ln()).abs() < 1e-6, "{at2:?}");
        assert!((at2[2] - quarter).abs() < 1e-6, "{at2:?}");
    }

    #[test]
    fn advantages_use_the_unbiased_std() {
        let (mean, std, adv) = advantages(&[1.0, 0.0, 0.5, 0.5], 1e-4);
        assert_eq!(mean, 0.5);
        // torch.tensor([1, 0, .5, .5]).std() = sqrt(0.5 / 3)
        assert!((std - (0.5f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((adv[0] - 0.5 / (std + 1e-4)).abs() < 1e-15);
        let (_, std, _) = advantages(&[0.7; 4], 1e-4);
        assert_eq!(std, 0.0);
    }
}
