//! `focusdrive world …`: the embedded synthetic driving world.
//!
//! * `world generate --scenes N --seed S --out DIR` writes a navtrain / navtest-like
//!   planning split in the layout of `focusdrive-data` (`DIR/navtrain`, `DIR/navtest`: samples,
//!   PDM scenes, images) plus a W3DA-layout gaze split (`DIR/w3da/SYNTH/{training,test}`).
//!   Scene `i` has seed `S + i`; every `test_every`-th scene goes to navtest, whose samples
//!   carry no focus or warm-up labels (the paper annotates navtrain only).
//! * `world show --data DIR --token T --out scene.png` draws the camera image with the patch
//!   grid and the focus box next to a bird's-eye plot of the map, agents and the human and
//!   PDM-Closed trajectories.

use crate::output::{progress, write_atomic};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use focusdrive_data::layout::{read_split, samples_to_jsonl, SAMPLES_FILE, SCENES_FILE};
use focusdrive_data::w3da::{frame_paths, W3daRecord, QUESTION_TEMPLATE};
use focusdrive_data::PlanningSample;
use focusdrive_format::PatchGrid;
use focusdrive_pdm::scene::{scenes_to_jsonl, Scene};
use focusdrive_world::plot::{bird_eye, overlay_focus, overlay_grid, side_by_side};
use focusdrive_world::scene::{generate_scene, SceneOptions};
use rayon::prelude::*;
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Synthetic-world subcommands.
#[derive(Debug, Subcommand)]
pub enum WorldCommand {
    /// Generate a planning split and a W3DA-layout gaze split.
    Generate(GenerateArgs),
    /// Draw one scene: camera image with focus and patch grid, and a bird's-eye plot.
    Show(ShowArgs),
}

/// Arguments of `world generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Number of scenes.
    #[arg(long, default_value_t = 100)]
    pub(crate) scenes: u64,
    /// Seed of the first scene (scene i uses seed + i).
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Output folder.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Image width, px.
    #[arg(long, default_value_t = 512)]
    pub(crate) width: u32,
    /// Image height, px.
    #[arg(long, default_value_t = 288)]
    pub(crate) height: u32,
    /// Every n-th scene goes to navtest (0: none).
    #[arg(long, default_value_t = 5)]
    pub(crate) test_every: u64,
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
    /// Output PNG.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

/// Runs a world subcommand.
pub fn run(cmd: WorldCommand) -> Result<()> {
    match cmd {
        WorldCommand::Generate(a) => generate(a),
        WorldCommand::Show(a) => show(a),
    }
}

fn png(img: &image::DynamicImage) -> Result<Vec<u8>> {
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png)
        .context("encoding PNG")?;
    Ok(buf.into_inner())
}

struct Encoded {
    sample: PlanningSample,
    pdm: Scene,
    image_png: Vec<u8>,
    gaze_png: Vec<u8>,
    description: String,
    answer: String,
}

pub(crate) fn generate(a: GenerateArgs) -> Result<()> {
    if a.scenes == 0 {
        bail!("--scenes must be at least 1");
    }
    // A camera image smaller than one merged patch block (32 px) has no patch cell
    // for a focus to point at.
    let block = focusdrive_format::grid::FACTOR;
    if a.width < block || a.height < block {
        bail!(
            "--width {} --height {}: the camera image must be at least {block} px on each side (one merged patch block)",
            a.width,
            a.height
        );
    }
    PatchGrid::for_image(a.width, a.height)
        .with_context(|| format!("--width {} --height {}", a.width, a.height))?;
    let opts = SceneOptions {
        width: a.width,
        height: a.height,
    };
    let bar = progress(a.scenes, "scenes");
    let mut splits: [(Vec<PlanningSample>, Vec<Scene>); 2] =
        [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
    let split_names = ["navtrain", "navtest"];
    let gaze_names = ["training", "test"];
    let mut gaze_count = [0u64; 2];
    let chunk = 64u64;
    let mut start = 0u64;
    while start < a.scenes {
        let end = (start + chunk).min(a.scenes);
        let encoded: Vec<Result<(u64, Encoded)>> = (start..end)
            .into_par_iter()
            .map(|i| {
                let seed = a.seed.checked_add(i).context("seed overflow")?;
                let ws = generate_scene(seed, opts);
                Ok((
                    i,
                    Encoded {
                        image_png: png(&image::DynamicImage::ImageRgb8(ws.image))?,
                        gaze_png: png(&image::DynamicImage::ImageLuma8(ws.gaze))?,
                        sample: ws.sample,
                        pdm: ws.pdm,
                        description: ws.description,
                        answer: ws.answer,
                    },
                ))
            })
            .collect();
        for item in encoded {
            let (i, mut e) = item?;
            let k = usize::from(a.test_every > 0 && i % a.test_every == a.test_every - 1);
            let split_dir = a.out.join(split_names[k]);
            write_atomic(&split_dir.join(&e.sample.image), &e.image_png)?;
            let n = gaze_count[k];
            gaze_count[k] += 1;
            let (vid, frame) = (format!("{:04}", n / 100 + 1), format!("{:06}", n % 100 + 1));
            let (raw, gaze, json) = frame_paths("SYNTH", gaze_names[k], &vid, &frame, "png");
            let root = a.out.join("w3da");
            write_atomic(&root.join(&raw), &e.image_png)?;
            write_atomic(&root.join(&gaze), &e.gaze_png)?;
            let record = W3daRecord {
                raw_frames: raw,
                gazemap_frames: gaze,
                questions: format!("{} {QUESTION_TEMPLATE}", e.description),
                answers: e.answer,
                token: Some(e.sample.token.clone()),
                boxes: e.sample.focus.iter().map(|f| f.object.image_box).collect(),
            };
            write_atomic(
                &root.join(&json),
                serde_json::to_string_pretty(&record)
                    .context("serialising W3DA record")?
                    .as_bytes(),
            )?;
            if k == 1 {
                // The paper provides no focus annotations for navtest.
                e.sample.focus = None;
                e.sample.objects.clear();
            }
            splits[k].0.push(e.sample);
            splits[k].1.push(e.pdm);
            bar.inc(1);
        }
        start = end;
    }
    bar.finish_and_clear();
    for (k, (samples, scenes)) in splits.iter().enumerate() {
        if samples.is_empty() {
            continue;
        }
        let dir = a.out.join(split_names[k]);
        write_atomic(&dir.join(SCENES_FILE), scenes_to_jsonl(scenes).as_bytes())?;
        write_atomic(
            &dir.join(SAMPLES_FILE),
            samples_to_jsonl(samples).as_bytes(),
        )?;
        let focused = samples.iter().filter(|s| s.focus.is_some()).count();
        println!(
            "{}: {} scenes ({} with a focus label) in {}",
            split_names[k],
            samples.len(),
            focused,
            dir.display()
        );
    }
    println!(
        "w3da: {} training and {} test frames in {}",
        gaze_count[0],
        gaze_count[1],
        a.out.join("w3da/SYNTH").display()
    );
    Ok(())
}

/// The split folders under `data`: itself if it holds samples, else its sub-folders that do.
fn split_dirs(data: &Path) -> Result<Vec<PathBuf>> {
    if data.join(SAMPLES_FILE).is_file() {
        return Ok(vec![data.to_path_buf()]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(data)
        .with_context(|| format!("reading {}", data.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(SAMPLES_FILE).is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        bail!(
            "{}: no {SAMPLES_FILE} in it or in its sub-folders",
            data.display()
        );
    }
    Ok(dirs)
}

fn show(a: ShowArgs) -> Result<()> {
    for dir in split_dirs(&a.data)? {
        let split = read_split(&dir).with_context(|| format!("reading split {}", dir.display()))?;
        let Some(i) = split.position(&a.token) else {
            continue;
        };
        let sample = &split.samples[i];
        let path = split.image_path(sample);
        let mut img = image::open(&path)
            .with_context(|| format!("reading image {}", path.display()))?
            .to_rgb8();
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
        let bev = bird_eye(&split.scenes[i], img.height().max(400));
        let out = side_by_side(&img, &bev);
        write_atomic(&a.out, &png(&image::DynamicImage::ImageRgb8(out))?)?;
        println!("wrote {}", a.out.display());
        return Ok(());
    }
    bail!("token `{}` not found under {}", a.token, a.data.display())
}
