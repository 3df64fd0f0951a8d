//! `focusdrive world …`: the embedded synthetic driving world.
//!
//! * `world generate --scenes N --seed S --out DIR` writes a dataset with
//!   `focusdrive_world::dataset::write_world` (planning splits `DIR/navtrain`, `DIR/navtest` and
//!   the W3DA-layout gaze split `DIR/w3da/SYNTH/{training,test}`; a share of the scenes as logs
//!   of consecutive frames 0.5 s apart); the flags are the fields of `WorldConfig`, whose
//!   defaults they show. An output folder holding files is refused unless `--force` replaces
//!   it (once the new dataset is complete).
//! * `world show --data DIR --token T --out scene.png|jpg` draws the camera image with the
//!   patch grid, the focus box and its cell next to a bird's-eye plot of the map, agents and
//!   the human and PDM-Closed trajectories, with a legend (`focusdrive_world::plot::scene_sheet`).

use crate::output::{check_image_output, check_not_input, check_output_dir, counted, Progress};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use focusdrive_data::layout::{read_split, SAMPLES_FILE};
use focusdrive_format::PatchGrid;
use focusdrive_imageio::{read_rgb, ReadLimits};
use focusdrive_train::runs::write_image;
use focusdrive_world::dataset::{
    check_output, write_world, Existing, Split, WorldConfig, WorldSummary, SPLIT_NAMES,
};
use focusdrive_world::plot::{overlay_focus, overlay_grid, scene_sheet};
use focusdrive_world::WorldError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Synthetic-world subcommands.
#[derive(Debug, Subcommand)]
pub enum WorldCommand {
    /// Generate a planning split and a W3DA-layout gaze split.
    Generate(GenerateArgs),
    /// Draw one scene: camera image with focus and patch grid, and a bird's-eye plot.
    Show(ShowArgs),
}

/// Arguments of `world generate` (the fields of `WorldConfig`).
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Number of scenes (seeds); a log scene contributes several frames.
    #[arg(long, default_value_t = WorldConfig::default().scenes)]
    scenes: u64,
    /// Seed of the first scene (scene i uses seed + i).
    #[arg(long, default_value_t = WorldConfig::default().seed)]
    seed: u64,
    /// Output folder (absent or empty, unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Image width, px.
    #[arg(long, default_value_t = WorldConfig::default().width)]
    width: u32,
    /// Image height, px.
    #[arg(long, default_value_t = WorldConfig::default().height)]
    height: u32,
    /// Every n-th scene goes to navtest (0: none).
    #[arg(long, default_value_t = WorldConfig::default().test_every)]
    test_every: u64,
    /// Share of the scenes written as logs of consecutive frames (0.5 s apart), in [0, 1].
    #[arg(long, default_value_t = WorldConfig::default().log_share)]
    log_share: f64,
    /// Frames per log.
    #[arg(long, default_value_t = WorldConfig::default().log_frames)]
    log_frames: usize,
    /// K: the most foci a navtrain sample keeps, by decreasing risk (the multi-focus
    /// variant's labels; single-focus variants read the first).
    #[arg(long, default_value_t = WorldConfig::default().max_foci)]
    max_foci: usize,
    /// Replace an output folder that already holds files (once the new dataset is complete).
    #[arg(long)]
    force: bool,
}

impl GenerateArgs {
    fn config(&self) -> WorldConfig {
        WorldConfig {
            scenes: self.scenes,
            seed: self.seed,
            width: self.width,
            height: self.height,
            test_every: self.test_every,
            log_share: self.log_share,
            log_frames: self.log_frames,
            max_foci: self.max_foci,
        }
    }
}

/// Arguments of `world show`.
#[derive(Debug, Args)]
pub struct ShowArgs {
    /// A generated folder (with navtrain/ and navtest/) or one split folder.
    #[arg(long)]
    data: PathBuf,
    /// Token to draw.
    #[arg(long)]
    token: String,
    /// Output picture (.png, .jpg or .jpeg).
    #[arg(long)]
    out: PathBuf,
}

/// Runs a world subcommand.
pub fn run(cmd: WorldCommand) -> Result<()> {
    match cmd {
        WorldCommand::Generate(a) => {
            let existing = if a.force {
                Existing::Replace
            } else {
                Existing::Refuse
            };
            generate(&a.config(), &a.out, existing).map(|_| ())
        }
        WorldCommand::Show(a) => show(a),
    }
}

/// A world error in the words of the command line: config fields as their flags.
fn explain(e: WorldError) -> anyhow::Error {
    match e {
        WorldError::Config {
            field,
            value,
            problem,
        } => anyhow::anyhow!("--{} {value}: {problem}", field.replace('_', "-")),
        WorldError::NotEmpty { .. } => {
            anyhow::Error::new(e).context("pass --force to replace it, or choose another --out")
        }
        other => anyhow::Error::new(other),
    }
}

/// Generates the dataset of `cfg` into `out` with progress, and prints what was written.
/// Every setting and the output folder are checked before anything is generated.
pub(crate) fn generate(cfg: &WorldConfig, out: &Path, existing: Existing) -> Result<WorldSummary> {
    cfg.validate().map_err(explain)?;
    check_output(out, existing).map_err(explain)?;
    check_output_dir(out, "--out")?;
    let progress = Progress::new(cfg.scenes, "scenes");
    let frames = AtomicU64::new(0);
    let written = write_world(cfg, out, existing, &|n| {
        let total = frames.fetch_add(n as u64, Ordering::Relaxed) + n as u64;
        progress.set_fields(counted(total, "frame", "frames"));
        progress.inc();
    });
    progress.finish();
    let summary = written.map_err(explain)?;
    for split in [Split::Train, Split::Test] {
        let s = &summary.splits[split.index()];
        if s.frames == 0 {
            continue;
        }
        println!(
            "{}: {} from {} ({} of {} frames), {} with a focus label, in {}",
            SPLIT_NAMES[split.index()],
            counted(s.frames, "sample", "samples"),
            counted(s.scenes, "scene", "scenes"),
            counted(s.logs, "log", "logs"),
            cfg.log_frames,
            s.focused,
            summary.split_dir(split).display()
        );
    }
    println!(
        "w3da: {} and {} in {}",
        counted(
            summary.splits[Split::Train.index()].frames,
            "training frame",
            "training frames"
        ),
        counted(
            summary.splits[Split::Test.index()].frames,
            "test frame",
            "test frames"
        ),
        summary.gaze_dir().display()
    );
    Ok(summary)
}

/// The split folders under `data`: itself if it holds samples, else its sub-folders that do.
fn split_dirs(data: &Path) -> Result<Vec<PathBuf>> {
    if data.join(SAMPLES_FILE).is_file() {
        return Ok(vec![data.to_path_buf()]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(data)
        .with_context(|| format!("--data {}: cannot read the folder", data.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(SAMPLES_FILE).is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        bail!(
            "--data {}: no {SAMPLES_FILE} in it or in its sub-folders",
            data.display()
        );
    }
    Ok(dirs)
}

fn show(a: ShowArgs) -> Result<()> {
    check_image_output(&a.out, "--out")?;
    check_not_input(
        &[("--out", Some(a.out.as_path()))],
        &[("--data", a.data.as_path())],
    )?;
    for dir in split_dirs(&a.data)? {
        let split = read_split(&dir).with_context(|| format!("reading split {}", dir.display()))?;
        let Some(i) = split.position(&a.token) else {
            continue;
        };
        let sample = &split.samples[i];
        let path = split.image_path(sample);
        let mut img = read_rgb(&path, &ReadLimits::default())?;
        // The focus box and location are in the declared image's pixels: a resized or
        // replaced image would put them (and the grid) in the wrong place.
        let declared = (sample.image_width, sample.image_height);
        if img.dimensions() != declared {
            bail!(
                "{}: the image is {}×{} px, but token `{}` in {} declares image_width × image_height = {}×{}; the focus box and patch grid would be drawn in the wrong place",
                path.display(),
                img.width(),
                img.height(),
                a.token,
                dir.join(SAMPLES_FILE).display(),
                declared.0,
                declared.1
            );
        }
        let grid = PatchGrid::for_image(img.width(), img.height())
            .with_context(|| format!("image {}", path.display()))?;
        overlay_grid(&mut img, &grid);
        if let Some(f) = &sample.focus {
            let [u, v] = f.object.location;
            let cell = grid.cell_of_normalised(u, v).with_context(|| {
                format!("{}: focus location of token {}", dir.display(), a.token)
            })?;
            overlay_focus(&mut img, f.object.image_box, &grid, cell);
            println!(
                "focus: {} ({:?}, rule {}), cell {cell} of {}x{}",
                f.object.description, f.object.category, f.rule, grid.rows, grid.cols
            );
        }
        let sheet = scene_sheet(&img, &split.scenes[i]);
        write_image(&a.out, &image::DynamicImage::ImageRgb8(sheet))?;
        println!("wrote {}", a.out.display());
        return Ok(());
    }
    bail!("token `{}` not found under {}", a.token, a.data.display())
}
