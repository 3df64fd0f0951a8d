//! Writing a synthetic dataset: the planning splits and the W3DA gaze split of many scenes.
//!
//! What it is: [`WorldConfig`] (every setting of `focusdrive world generate`, with its defaults
//! here, once), its validation, and [`write_world`], which generates the scenes in parallel and
//! writes, under the output folder,
//! * `navtrain/` and `navtest/` in the planning layout of `focusdrive-data` (samples, PDM
//!   scenes, images; navtrain samples carry at most [`WorldConfig::max_foci`] ordered foci,
//!   navtest samples no focus or warm-up labels, as the paper annotates navtrain only), and
//! * `w3da/SYNTH/{training,test}/<vid>/…`, every frame with its gaze map and W3DA record.
//!
//! Scene `i` has seed `seed + i` and goes to navtest when `i % test_every == test_every − 1`.
//! A share [`WorldConfig::log_share`] of the scenes (chosen by a hash of the seed, so a seed is
//! a log whatever the first seed of the run) is written as a log of
//! [`WorldConfig::log_frames`] consecutive frames 0.5 s apart ([`crate::scene::generate_log`]),
//! all in the scene's split, so that the scorer measures extended comfort on them.
//!
//! Nothing is half-written: everything goes to a temporary sibling folder that is renamed into
//! place once complete (and removed on any error); an output folder that already holds files
//! is refused unless [`Existing::Replace`] is asked for, which swaps the old folder out only
//! after the new one is complete — a dataset is never a mix of two runs.
//! What it is not: the scene pipeline ([`crate::scene`]).

use crate::error::WorldError;
use crate::scene::{generate_log, SceneOptions, WorldScene, MAX_FOCI, MAX_LOG_FRAMES};
use focusdrive_data::layout::{samples_to_jsonl, SAMPLES_FILE, SCENES_FILE};
use focusdrive_data::w3da::{frame_paths, W3daRecord, QUESTION_TEMPLATE};
use focusdrive_format::PatchGrid;
use focusdrive_imageio::{encode, OutputFormat};
use rayon::prelude::*;
use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Largest image side we render, px (4096×4096 RGB is 48 MiB per frame).
pub(crate) const MAX_SIDE: u32 = 4096;
/// Most scenes per run (a million scenes of ~100 KB are ~100 GB).
pub const MAX_SCENES: u64 = 1_000_000;
/// W3DA frames per video folder.
pub(crate) const FRAMES_PER_VIDEO: u64 = 100;
/// The planning splits, in [`Split`] order.
pub const SPLIT_NAMES: [&str; 2] = ["navtrain", "navtest"];
/// The W3DA splits, in [`Split`] order.
pub(crate) const GAZE_SPLIT_NAMES: [&str; 2] = ["training", "test"];
/// The W3DA dataset name of the world.
pub(crate) const GAZE_DATASET: &str = "SYNTH";

/// Every setting of a synthetic dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Number of scenes (seeds), 1 ..= [`MAX_SCENES`].
    pub scenes: u64,
    /// Seed of the first scene (scene i uses seed + i).
    pub seed: u64,
    /// Image width, px (32 ..= [`MAX_SIDE`]).
    pub width: u32,
    /// Image height, px (32 ..= [`MAX_SIDE`]).
    pub height: u32,
    /// Every n-th scene goes to navtest (0: none).
    pub test_every: u64,
    /// Share of the scenes written as logs of consecutive frames, in [0, 1].
    pub log_share: f64,
    /// Frames per log, 2 ..= [`MAX_LOG_FRAMES`] (0.5 s apart).
    pub log_frames: usize,
    /// K: the most foci a navtrain sample keeps (its focus and `K − 1` extra foci, by
    /// decreasing risk), 1 ..= [`MAX_FOCI`]; the multi-focus variant's labels. Single-focus
    /// variants read only the first.
    pub max_foci: usize,
}

/// K of [`WorldConfig::max_foci`] by default.
pub(crate) const DEFAULT_MAX_FOCI: usize = 2;

impl Default for WorldConfig {
    /// 100 scenes from seed 0 at 512×288, every 5th in navtest, a quarter of them logs of 4
    /// frames (so ~175 frames, ~75 of them with a previous frame for extended comfort), at
    /// most [`DEFAULT_MAX_FOCI`] foci per sample.
    fn default() -> Self {
        Self {
            scenes: 100,
            seed: 0,
            width: crate::render::DEFAULT_WIDTH,
            height: crate::render::DEFAULT_HEIGHT,
            test_every: 5,
            log_share: 0.25,
            log_frames: 4,
            max_foci: DEFAULT_MAX_FOCI,
        }
    }
}

/// The two splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// navtrain / W3DA training: labelled.
    Train,
    /// navtest / W3DA test: no focus or warm-up labels.
    Test,
}

impl Split {
    /// Its position in [`SPLIT_NAMES`], [`GAZE_SPLIT_NAMES`] and [`WorldSummary::splits`].
    pub fn index(self) -> usize {
        match self {
            Split::Train => 0,
            Split::Test => 1,
        }
    }
}

impl WorldConfig {
    /// Checks every setting; nothing is allocated or written before this passes.
    pub fn validate(&self) -> Result<(), WorldError> {
        let bad = |field, value: String, problem: String| WorldError::Config {
            field,
            value,
            problem,
        };
        if !(1..=MAX_SCENES).contains(&self.scenes) {
            return Err(bad(
                "scenes",
                self.scenes.to_string(),
                format!("expected 1 ..= {MAX_SCENES}"),
            ));
        }
        if self.seed.checked_add(self.scenes - 1).is_none() {
            return Err(WorldError::SeedOverflow {
                seed: self.seed,
                scenes: self.scenes,
            });
        }
        // A camera image smaller than one merged patch block (32 px) has no patch cell for a
        // focus to point at.
        let block = focusdrive_format::grid::FACTOR;
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if !(block..=MAX_SIDE).contains(&v) {
                return Err(bad(
                    field,
                    v.to_string(),
                    format!("the camera image must be {block} ..= {MAX_SIDE} px on each side (at least one merged patch block)"),
                ));
            }
        }
        PatchGrid::for_image(self.width, self.height).map_err(|e| {
            bad(
                "width",
                format!("{}×{}", self.width, self.height),
                e.to_string(),
            )
        })?;
        if !(0.0..=1.0).contains(&self.log_share) {
            return Err(bad(
                "log_share",
                self.log_share.to_string(),
                "expected a share in [0, 1]".into(),
            ));
        }
        if !(2..=MAX_LOG_FRAMES).contains(&self.log_frames) {
            return Err(bad(
                "log_frames",
                self.log_frames.to_string(),
                format!("expected 2 ..= {MAX_LOG_FRAMES} frames per log (0.5 s apart, within the 10 s between two seeds' timestamps)"),
            ));
        }
        if !(1..=MAX_FOCI).contains(&self.max_foci) {
            return Err(bad(
                "max_foci",
                self.max_foci.to_string(),
                format!("expected 1 ..= {MAX_FOCI} foci per sample"),
            ));
        }
        Ok(())
    }

    /// The split of scene `i`.
    pub(crate) fn split_of(&self, i: u64) -> Split {
        if self.test_every > 0 && i % self.test_every == self.test_every - 1 {
            Split::Test
        } else {
            Split::Train
        }
    }

    /// Frames of the scene of `seed`: [`Self::log_frames`] when the seed is a log, else 1.
    pub(crate) fn frames_of(&self, seed: u64) -> usize {
        if is_log(seed, self.log_share) {
            self.log_frames
        } else {
            1
        }
    }
}

/// Whether the scene of `seed` is a log, for a share `share` of logs: a hash of the seed
/// (splitmix64's finaliser), uniform in [0, 1), below `share`.
pub fn is_log(seed: u64, share: f64) -> bool {
    let mut x = seed ^ 0x5851_F42D_4C95_7F2D;
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    ((x >> 11) as f64 / (1u64 << 53) as f64) < share
}

/// What to do when the output folder already holds files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existing {
    /// Refuse ([`WorldError::NotEmpty`]).
    Refuse,
    /// Replace it whole, once the new dataset is complete.
    Replace,
}

/// What one split received.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SplitSummary {
    /// Scenes (seeds).
    pub scenes: u64,
    /// Of which logs of consecutive frames.
    pub logs: u64,
    /// Frames (samples, PDM scenes, W3DA frames).
    pub frames: u64,
    /// Samples with a focus label.
    pub focused: u64,
}

/// What [`write_world`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorldSummary {
    /// The output folder.
    pub root: PathBuf,
    /// Per split, in [`Split`] order (navtrain, navtest).
    pub splits: [SplitSummary; 2],
}

impl WorldSummary {
    /// The planning folder of a split.
    pub fn split_dir(&self, split: Split) -> PathBuf {
        self.root.join(SPLIT_NAMES[split.index()])
    }

    /// The W3DA dataset folder.
    pub fn gaze_dir(&self) -> PathBuf {
        self.root.join("w3da").join(GAZE_DATASET)
    }
}

/// One scene to generate: its index, seed, split, frames and first W3DA frame number.
#[derive(Debug, Clone, Copy)]
struct Planned {
    seed: u64,
    split: Split,
    frames: usize,
    first_gaze_frame: u64,
}

/// A temporary folder removed on drop unless it was moved into place.
struct Staging {
    dir: PathBuf,
    done: bool,
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The lines of one frame, in the order they go to the split files.
struct FrameLines {
    token: String,
    seed: u64,
    frame: usize,
    sample: String,
    scene: String,
    focused: bool,
}

/// Checks that `out` may receive a dataset (absent, an empty folder, or — with
/// [`Existing::Replace`] — any folder); touches nothing.
pub fn check_output(out: &Path, existing: Existing) -> Result<(), WorldError> {
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        return Err(WorldError::NotAFolder {
            path: out.to_path_buf(),
        });
    }
    let mut names: Vec<String> = std::fs::read_dir(out)
        .map_err(|e| WorldError::io(out, e))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect();
    if names.is_empty() || existing == Existing::Replace {
        return Ok(());
    }
    names.sort();
    Err(WorldError::NotEmpty {
        path: out.to_path_buf(),
        first: names[0].clone(),
        entries: names.len(),
    })
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), WorldError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| WorldError::io(dir, e))?;
    }
    std::fs::write(path, bytes).map_err(|e| WorldError::io(path, e))
}

/// Writes every file of one scene's frames under `staging` except the split JSONL files,
/// whose lines it returns.
fn write_scene(
    cfg: &WorldConfig,
    staging: &Path,
    p: Planned,
) -> Result<Vec<FrameLines>, WorldError> {
    let opts = SceneOptions {
        width: cfg.width,
        height: cfg.height,
    };
    let k = p.split.index();
    let split_dir = staging.join(SPLIT_NAMES[k]);
    let gaze_root = staging.join("w3da");
    let mut lines = Vec::with_capacity(p.frames);
    for (f, scene) in generate_log(p.seed, p.frames, opts).into_iter().enumerate() {
        let WorldScene {
            image,
            gaze,
            mut sample,
            pdm,
            description,
            answer,
        } = scene;
        let image_path = split_dir.join(&sample.image);
        let image_png = encode(
            &image::DynamicImage::ImageRgb8(image),
            OutputFormat::Png,
            &image_path,
        )?;
        write_file(&image_path, &image_png)?;
        let n = p.first_gaze_frame + f as u64;
        let (vid, frame) = (
            format!("{:04}", n / FRAMES_PER_VIDEO + 1),
            format!("{:06}", n % FRAMES_PER_VIDEO + 1),
        );
        let (raw, gaze_rel, json) =
            frame_paths(GAZE_DATASET, GAZE_SPLIT_NAMES[k], &vid, &frame, "png");
        let gaze_path = gaze_root.join(&gaze_rel);
        let gaze_png = encode(
            &image::DynamicImage::ImageLuma8(gaze),
            OutputFormat::Png,
            &gaze_path,
        )?;
        write_file(&gaze_root.join(&raw), &image_png)?;
        write_file(&gaze_path, &gaze_png)?;
        let record = W3daRecord {
            raw_frames: raw,
            gazemap_frames: gaze_rel,
            questions: format!("{description} {QUESTION_TEMPLATE}"),
            answers: answer,
            token: Some(sample.token.clone()),
            boxes: sample.focus.iter().map(|f| f.object.image_box).collect(),
        };
        // Plain strings and numbers always serialise.
        let record_text = serde_json::to_string_pretty(&record).unwrap_or_default();
        write_file(&gaze_root.join(&json), record_text.as_bytes())?;
        if p.split == Split::Test {
            // The paper provides no focus annotations for navtest.
            sample.focus = None;
            sample.extra_foci.clear();
            sample.objects.clear();
        }
        sample.extra_foci.truncate(cfg.max_foci - 1);
        lines.push(FrameLines {
            token: sample.token.clone(),
            seed: p.seed,
            frame: f,
            focused: sample.focus.is_some(),
            sample: samples_to_jsonl(std::slice::from_ref(&sample)),
            scene: pdm.to_json_line() + "\n",
        });
    }
    Ok(lines)
}

/// The JSONL files of one split, opened when its first frame arrives.
struct SplitFiles {
    samples: std::io::BufWriter<std::fs::File>,
    scenes: std::io::BufWriter<std::fs::File>,
    dir: PathBuf,
}

impl SplitFiles {
    fn create(dir: PathBuf) -> Result<Self, WorldError> {
        std::fs::create_dir_all(&dir).map_err(|e| WorldError::io(&dir, e))?;
        let open = |name: &str| {
            let path = dir.join(name);
            std::fs::File::create(&path)
                .map(std::io::BufWriter::new)
                .map_err(|e| WorldError::io(path, e))
        };
        Ok(Self {
            samples: open(SAMPLES_FILE)?,
            scenes: open(SCENES_FILE)?,
            dir,
        })
    }

    fn append(&mut self, l: &FrameLines) -> Result<(), WorldError> {
        self.samples
            .write_all(l.sample.as_bytes())
            .map_err(|e| WorldError::io(self.dir.join(SAMPLES_FILE), e))?;
        self.scenes
            .write_all(l.scene.as_bytes())
            .map_err(|e| WorldError::io(self.dir.join(SCENES_FILE), e))
    }

    fn finish(mut self) -> Result<(), WorldError> {
        for (w, name) in [
            (&mut self.samples, SAMPLES_FILE),
            (&mut self.scenes, SCENES_FILE),
        ] {
            let path = self.dir.join(name);
            w.flush().map_err(|e| WorldError::io(&path, e))?;
            w.get_ref()
                .sync_all()
                .map_err(|e| WorldError::io(&path, e))?;
        }
        Ok(())
    }
}

/// Generates and writes the dataset of `cfg` into `out` (see the module doc); `scene_done` is
/// called once per scene with its number of frames as soon as its files are written (from
/// worker threads), for progress.
pub fn write_world(
    cfg: &WorldConfig,
    out: &Path,
    existing: Existing,
    scene_done: &(dyn Fn(usize) + Sync),
) -> Result<WorldSummary, WorldError> {
    cfg.validate()?;
    check_output(out, existing)?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "world".into());
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| WorldError::io(&parent, e))?;
    let mut staging = Staging {
        dir: parent.join(format!(".{name}.partial-{}", std::process::id())),
        done: false,
    };
    if staging.dir.exists() {
        std::fs::remove_dir_all(&staging.dir).map_err(|e| WorldError::io(&staging.dir, e))?;
    }
    std::fs::create_dir(&staging.dir).map_err(|e| WorldError::io(&staging.dir, e))?;

    let mut splits: [SplitSummary; 2] = Default::default();
    let mut files: [Option<SplitFiles>; 2] = [None, None];
    let mut tokens: HashSet<String> = HashSet::new();
    let mut gaze_frames = [0u64; 2];
    // Chunks keep memory bounded and the JSONL files in scene order.
    let chunk = 4 * rayon::current_num_threads().max(4) as u64;
    let mut start = 0u64;
    while start < cfg.scenes {
        let end = (start + chunk).min(cfg.scenes);
        let planned: Vec<Planned> = (start..end)
            .map(|i| {
                // Validated above: seed + scenes − 1 fits a u64.
                let seed = cfg.seed + i;
                let split = cfg.split_of(i);
                let frames = cfg.frames_of(seed);
                let first_gaze_frame = gaze_frames[split.index()];
                gaze_frames[split.index()] += frames as u64;
                Planned {
                    seed,
                    split,
                    frames,
                    first_gaze_frame,
                }
            })
            .collect();
        let written: Vec<Result<Vec<FrameLines>, WorldError>> = planned
            .par_iter()
            .map(|&p| {
                let lines = write_scene(cfg, &staging.dir, p);
                scene_done(p.frames);
                lines
            })
            .collect();
        for (p, lines) in planned.iter().zip(written) {
            let lines = lines?;
            let k = p.split.index();
            let split_files = match &mut files[k] {
                Some(f) => f,
                slot => slot.insert(SplitFiles::create(staging.dir.join(SPLIT_NAMES[k]))?),
            };
            let summary = &mut splits[k];
            summary.scenes += 1;
            summary.logs += u64::from(p.frames > 1);
            for l in &lines {
                if !tokens.insert(l.token.clone()) {
                    return Err(WorldError::DuplicateToken {
                        token: l.token.clone(),
                        seed: l.seed,
                        frame: l.frame,
                    });
                }
                split_files.append(l)?;
                summary.frames += 1;
                summary.focused += u64::from(l.focused);
            }
        }
        start = end;
    }
    for f in files.into_iter().flatten() {
        f.finish()?;
    }
    // Move into place: an absent or empty folder is replaced directly; a full one (Replace)
    // is moved aside first and removed once the new one is in place.
    let aside = parent.join(format!(".{name}.old-{}", std::process::id()));
    let moved_aside = if out.exists() {
        let empty = std::fs::read_dir(out)
            .map_err(|e| WorldError::io(out, e))?
            .next()
            .is_none();
        if empty {
            std::fs::remove_dir(out).map_err(|e| WorldError::io(out, e))?;
            false
        } else {
            std::fs::rename(out, &aside).map_err(|e| WorldError::io(out, e))?;
            true
        }
    } else {
        false
    };
    if let Err(e) = std::fs::rename(&staging.dir, out) {
        if moved_aside {
            let _ = std::fs::rename(&aside, out);
        }
        return Err(WorldError::io(out, e));
    }
    staging.done = true;
    if moved_aside {
        std::fs::remove_dir_all(&aside).map_err(|e| WorldError::io(&aside, e))?;
    }
    Ok(WorldSummary {
        root: out.to_path_buf(),
        splits,
    })
}
