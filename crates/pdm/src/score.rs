//! Scoring a proposal end to end: reference, simulation, metrics, EP normalisation against
//! PDM-Closed, the v2 human-agent filter and the PDMS / EPDMS aggregation.
//!
//! What it is: NAVSIM's `pdm_score` (v1.1 and main) plus the per-token part of
//! `run_pdm_score_one_stage.compute_final_scores`. The per-scene parts (PDM-Closed and the logged
//! human, simulated and scored) are computed once per scene and version and cached in
//! [`Scorer`], so scoring one more proposal costs one simulation and one metric pass.
//! What it is not: the two-stage (navhard) aggregation.
//! Reference: `../shared/spec/navsim-pdm.md` §1, §2.6, §2.11, §3.
//!
//! Quirks reproduced: v2 EP is `clip(raw / D, 0, 1)` of the agent's **unmasked** raw progress with
//! `D = max(raw·multipliers)` over {PDM-Closed, agent} (a failing PDM-Closed drops out; D ≤ 5 m gives
//! EP = 1); v1 EP is masked (0 where NC·DAC = 0); the human filter sets an agent sub-score to 1
//! wherever the logged human scores exactly 0 (0.5 does not trigger), and — after navsim #151 —
//! EPDMS uses the filtered values, while [`ScoreOptions::pre_151`] reproduces the earlier code,
//! whose final score used the unfiltered arrays.
//!
//! Deviation: an *original* scene without a logged human (`human: null`) is scored without the
//! filter; upstream would fail on it (it transforms a missing trajectory).

use crate::geometry::Se2;
use crate::interpolate::{agent_reference, pdm_closed_reference, N_STATES};
use crate::metrics::{evaluate, EvalOptions, RawMetrics, Version};
use crate::prepare::PreparedScene;
use crate::sampling::{Sampling, SamplingError};
use crate::savgol::SavgolError;
use crate::scene::{SceneType, FRAMES_V1};
use crate::simulate::{simulate, State};
use serde::Serialize;
use std::sync::OnceLock;

/// Minimum normaliser (m) below which every proposal gets EP = 1 (v2) or 1/0 (v1).
pub(crate) const PROGRESS_DISTANCE_THRESHOLD: f64 = 5.0;

/// How to score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreOptions {
    /// PDMS (v1.1) or EPDMS (v2).
    pub version: Version,
    /// v2: aggregate EPDMS from the unfiltered sub-scores, as NAVSIM did before issue #151 was
    /// fixed (the published pre-fix tables). The reported sub-scores are filtered either way.
    pub pre_151: bool,
    /// The submitted trajectories' time sampling (NAVSIM's default: 8 poses at 0.5 s).
    pub sampling: Sampling,
}

impl ScoreOptions {
    /// Default options for `version` (post-#151 aggregation, NAVSIM's sampling).
    pub fn new(version: Version) -> Self {
        Self {
            version,
            pre_151: false,
            sampling: Sampling::NAVSIM,
        }
    }

    /// The same options for trajectories sampled as `sampling`.
    pub fn with_sampling(self, sampling: Sampling) -> Self {
        Self { sampling, ..self }
    }
}

/// Errors while scoring.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreError {
    /// v1 needs 51 observation frames.
    #[error("scene `{token}`: PDMS (v1) needs {need} observation frames, the scene has {have}")]
    NotEnoughFrames {
        /// Scene token.
        token: String,
        /// Frames present.
        have: usize,
        /// Frames needed.
        need: usize,
    },
    /// A trajectory that does not fit its sampling (or has no poses).
    #[error("scene `{token}`: {source}")]
    Sampling {
        /// Scene token.
        token: String,
        /// What does not fit.
        source: SamplingError,
    },
    /// The comfort filters rejected the series.
    #[error("scene `{token}`: {source}")]
    Comfort {
        /// Scene token.
        token: String,
        /// Filter error.
        source: SavgolError,
    },
}

/// The sub-scores of one proposal. Unused ones are 1 (`tlc`, `lk` in v1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SubScores {
    /// No at-fault collisions {0, 0.5, 1}.
    pub nc: f64,
    /// Drivable-area compliance {0, 1}.
    pub dac: f64,
    /// Driving-direction compliance {0, 0.5, 1}.
    pub ddc: f64,
    /// Traffic-light compliance {0, 1} (v2).
    pub tlc: f64,
    /// Ego progress [0, 1].
    pub ep: f64,
    /// Time-to-collision within bound {0, 1}.
    pub ttc: f64,
    /// Lane keeping {0, 1} (v2).
    pub lk: f64,
    /// Comfort C (v1) or history comfort HC (v2) {0, 1}.
    pub comfort: f64,
}

impl SubScores {
    /// A sub-score by its NAVSIM column name (`hc` and `comfort` both name the comfort
    /// term); `None` for any other name.
    pub fn get(&self, column: &str) -> Option<f64> {
        Some(match column {
            "nc" => self.nc,
            "dac" => self.dac,
            "ddc" => self.ddc,
            "tlc" => self.tlc,
            "ep" => self.ep,
            "ttc" => self.ttc,
            "lk" => self.lk,
            "hc" | "comfort" => self.comfort,
            _ => return None,
        })
    }

    /// The multiplier product (v1: NC·DAC; v2: NC·DAC·DDC·TLC).
    pub(crate) fn multiplier(&self, version: Version) -> f64 {
        match version {
            Version::V1 => self.nc * self.dac,
            Version::V2 => self.nc * self.dac * self.ddc * self.tlc,
        }
    }

    /// The aggregate: v1 `NC·DAC·(5 EP + 5 TTC + 2 C)/12`; v2
    /// `NC·DAC·DDC·TLC·(5 EP + 5 TTC + 2 LK + 2 HC [+ 2 EC])/(14 | 16)`.
    pub fn aggregate(&self, version: Version, ec: Option<f64>) -> f64 {
        match version {
            Version::V1 => {
                let w =
                    (5.0 * self.ep + 5.0 * self.ttc + 2.0 * self.comfort + 0.0 * self.ddc) / 12.0;
                self.multiplier(version) * w
            }
            Version::V2 => {
                let mut sum = 5.0 * self.ep + 5.0 * self.ttc + 2.0 * self.lk + 2.0 * self.comfort;
                let mut total = 14.0;
                if let Some(ec) = ec {
                    sum += 2.0 * ec;
                    total += 2.0;
                }
                self.multiplier(version) * (sum / total)
            }
        }
    }

    fn map(&mut self, mut f: impl FnMut(&mut f64, &'static str)) {
        f(&mut self.nc, "nc");
        f(&mut self.dac, "dac");
        f(&mut self.ddc, "ddc");
        f(&mut self.tlc, "tlc");
        f(&mut self.ep, "ep");
        f(&mut self.ttc, "ttc");
        f(&mut self.lk, "lk");
        f(&mut self.comfort, "hc");
    }
}

/// PDM-Closed and human results of one scene for one version.
#[derive(Debug, Clone)]
struct SceneBaseline {
    pdm_raw: RawMetrics,
    pdm_multiplier: f64,
    human: Option<SubScores>,
}

/// The result of scoring one proposal on one scene.
#[derive(Debug, Clone)]
pub struct ScoreResult {
    /// Scene token.
    pub token: String,
    /// Version scored.
    pub version: Version,
    /// Reported sub-scores (after the human filter in v2).
    pub scores: SubScores,
    /// Sub-scores before the human filter.
    pub unfiltered: SubScores,
    /// The logged human's sub-scores (v2, original scenes with a human).
    pub human: Option<SubScores>,
    /// Names of the sub-scores the filter changed.
    pub filter_changed: Vec<&'static str>,
    /// Extended comfort against the previous frame, if paired.
    pub ec: Option<f64>,
    /// v2, dataset scoring: the frame has a previous frame in its log, but that frame failed
    /// (no trajectory or a scoring error), so `ec` is `None` here; under
    /// [`crate::dataset::FailedRows::Zero`] the pair scores EC 0 (see
    /// [`crate::dataset::counted_value`]).
    pub previous_failed: bool,
    /// PDMS (v1) or EPDMS (v2) under the options used.
    pub score: f64,
    /// Raw progress of the agent (m).
    pub agent_raw_progress: f64,
    /// Raw progress of PDM-Closed (m).
    pub pdm_raw_progress: f64,
    /// The 41 interpolated reference poses (global, rear axle).
    pub reference: [Se2; N_STATES],
    /// The 41 simulated states (see [`crate::simulate`]).
    pub states: [State; N_STATES],
    pre_151: bool,
}

impl ScoreResult {
    /// Sets the extended comfort (None: no previous frame) and recomputes the aggregate.
    pub(crate) fn set_extended_comfort(&mut self, ec: Option<f64>) {
        self.ec = ec;
        self.score = self.score_with_extended_comfort(ec);
    }

    /// The aggregate this result would have with extended comfort `ec` (None: without EC).
    pub fn score_with_extended_comfort(&self, ec: Option<f64>) -> f64 {
        let base = if self.pre_151 {
            &self.unfiltered
        } else {
            &self.scores
        };
        base.aggregate(self.version, ec)
    }

    /// Reports the sub-scores before the human filter, and the aggregate of them, as NAVSIM's
    /// scorer does with `human_penalty_filter: false` (v1 never filters; this is then a no-op).
    /// [`ScoreResult::human`] stays available for inspection.
    pub fn disable_human_filter(&mut self) {
        self.scores = self.unfiltered;
        self.filter_changed.clear();
        self.set_extended_comfort(self.ec);
    }
}

/// A scorer for one prepared scene: caches the PDM-Closed and human baselines per version.
#[derive(Debug)]
pub struct Scorer {
    scene: PreparedScene,
    v1: OnceLock<Result<SceneBaseline, ScoreError>>,
    v2: OnceLock<Result<SceneBaseline, ScoreError>>,
}

impl Scorer {
    /// Wraps a prepared scene.
    pub fn new(scene: PreparedScene) -> Self {
        Self {
            scene,
            v1: OnceLock::new(),
            v2: OnceLock::new(),
        }
    }

    /// The prepared scene.
    pub fn scene(&self) -> &PreparedScene {
        &self.scene
    }

    fn check(&self, version: Version) -> Result<(), ScoreError> {
        let have = self.scene.frames.len();
        if version == Version::V1 && have < FRAMES_V1 {
            return Err(ScoreError::NotEnoughFrames {
                token: self.scene.scene.token.clone(),
                have,
                need: FRAMES_V1,
            });
        }
        Ok(())
    }

    fn raw(
        &self,
        states: &[State; N_STATES],
        version: Version,
        with_history: bool,
    ) -> Result<RawMetrics, ScoreError> {
        evaluate(
            &self.scene,
            states,
            EvalOptions {
                version,
                with_history,
            },
        )
        .map_err(|source| ScoreError::Comfort {
            token: self.scene.scene.token.clone(),
            source,
        })
    }

    fn baseline(&self, version: Version) -> Result<&SceneBaseline, ScoreError> {
        let cell = match version {
            Version::V1 => &self.v1,
            Version::V2 => &self.v2,
        };
        cell.get_or_init(|| {
            self.check(version)?;
            let sc = &self.scene.scene;
            let pdm_states = simulate(&sc.ego, &pdm_closed_reference(sc));
            let pdm_raw = self.raw(&pdm_states, version, true)?;
            let pdm_multiplier = multiplier(&pdm_raw, version);
            let human = match (&sc.human, version, sc.scene_type) {
                (Some(h), Version::V2, SceneType::Original) => {
                    // NAVSIM's human trajectory: 8 poses at 0.5 s.
                    let reference = agent_reference(sc, h, Sampling::NAVSIM.interval_s());
                    let states = simulate(&sc.ego, &reference);
                    // Scored alone and without history: its EP is always 1 and its HC 1.
                    let r = self.raw(&states, version, false)?;
                    Some(SubScores {
                        nc: r.nc,
                        dac: r.dac,
                        ddc: r.ddc,
                        tlc: r.tlc,
                        ep: 1.0,
                        ttc: r.ttc,
                        lk: r.lk,
                        comfort: r.comfort,
                    })
                }
                _ => None,
            };
            Ok(SceneBaseline {
                pdm_raw,
                pdm_multiplier,
                human,
            })
        })
        .as_ref()
        .map_err(Clone::clone)
    }

    /// Scores one submitted trajectory: ego-frame rear-axle poses sampled as
    /// `opts.sampling` says (NAVSIM's default: 8 poses at 0.5 s), resampled to the scorer's
    /// 0.1 s grid as NAVSIM does. A trajectory that does not fit its sampling is refused.
    pub fn score(&self, poses: &[Se2], opts: ScoreOptions) -> Result<ScoreResult, ScoreError> {
        let sc = &self.scene.scene;
        opts.sampling
            .check(poses.len())
            .map_err(|source| ScoreError::Sampling {
                token: sc.token.clone(),
                source,
            })?;
        let version = opts.version;
        let base = self.baseline(version)?;
        let reference = agent_reference(sc, poses, opts.sampling.interval_s());
        let states = simulate(&sc.ego, &reference);
        let raw = self.raw(&states, version, true)?;
        let mult = multiplier(&raw, version);
        let pdm_masked = base.pdm_raw.raw_progress * base.pdm_multiplier;
        let agent_masked = raw.raw_progress * mult;
        let d = pdm_masked.max(agent_masked);
        let ep = match version {
            Version::V1 => {
                if d > PROGRESS_DISTANCE_THRESHOLD {
                    agent_masked / d
                } else if mult == 0.0 {
                    0.0
                } else {
                    1.0
                }
            }
            Version::V2 => {
                if d > PROGRESS_DISTANCE_THRESHOLD {
                    (raw.raw_progress / d).clamp(0.0, 1.0)
                } else {
                    1.0
                }
            }
        };
        let unfiltered = SubScores {
            nc: raw.nc,
            dac: raw.dac,
            ddc: raw.ddc,
            tlc: raw.tlc,
            ep,
            ttc: raw.ttc,
            lk: raw.lk,
            comfort: raw.comfort,
        };
        let mut scores = unfiltered;
        let mut filter_changed = Vec::new();
        if let Some(h) = &base.human {
            let mut hv = *h;
            let mut vals = Vec::new();
            hv.map(|v, name| vals.push((*v, name)));
            let mut i = 0;
            scores.map(|v, name| {
                if vals[i].0 == 0.0 {
                    if *v != 1.0 {
                        filter_changed.push(name);
                    }
                    *v = 1.0;
                }
                i += 1;
            });
        }
        let score = if opts.pre_151 { &unfiltered } else { &scores }.aggregate(version, None);
        Ok(ScoreResult {
            token: sc.token.clone(),
            version,
            scores,
            unfiltered,
            human: base.human,
            filter_changed,
            ec: None,
            previous_failed: false,
            score,
            agent_raw_progress: raw.raw_progress,
            pdm_raw_progress: base.pdm_raw.raw_progress,
            reference,
            states,
            pre_151: opts.pre_151,
        })
    }

    /// Scores many proposals on this scene in parallel (e.g. the GRPO group of one prompt).
    pub fn score_many(
        &self,
        proposals: &[&[Se2]],
        opts: ScoreOptions,
    ) -> Vec<Result<ScoreResult, ScoreError>> {
        use rayon::prelude::*;
        // Build the per-scene baseline once before fanning out.
        if let Err(e) = self.baseline(opts.version) {
            return proposals.iter().map(|_| Err(e.clone())).collect();
        }
        proposals.par_iter().map(|p| self.score(p, opts)).collect()
    }

    /// The PDM-Closed proposal's raw metrics for `version` (debugging and tests).
    pub fn pdm_closed_metrics(&self, version: Version) -> Result<RawMetrics, ScoreError> {
        Ok(self.baseline(version)?.pdm_raw)
    }
}

fn multiplier(r: &RawMetrics, version: Version) -> f64 {
    match version {
        Version::V1 => r.nc * r.dac,
        Version::V2 => r.nc * r.dac * r.ddc * r.tlc,
    }
}
