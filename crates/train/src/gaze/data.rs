//! Gaze examples from a W3DA-layout root: frames, scene descriptions, boxes and ground-truth maps.
//!
//! What it is: App. A.2.1's inputs. Every `<root>/<dataset>/<split>` is read with the W3DA
//! loader's rules (`focusdrive_data::w3da::read_w3da`); a frame is resized to the model's
//! frame size (1024×576 in the paper) with Pillow's bilinear filter, the scenario
//! description is the question cut before its question template, the explanation is the
//! answer, boxes are scaled with the frame, and the ground-truth map is read as the metrics
//! read it (gray, Pillow-bilinear to 256×256, ÷ max level).
//! What it is not: the prompt or token layout ([`super::example`]).

use crate::error::TrainError;
use crate::frame::{read_rgb, resize_rgb};
use focusdrive_data::w3da::{describe_dropped, read_w3da, scene_before, DroppedFrame, W3daFrame};
use focusdrive_imageio::{check_image, ReadLimits};
use focusdrive_metrics::read_map;
use image::RgbImage;
use std::path::{Path, PathBuf};

/// Where the gaze frames come from and how they are cut.
#[derive(Debug, Clone, PartialEq)]
pub struct GazeSource {
    /// W3DA root (holds `<dataset>/<split>/…`).
    pub root: PathBuf,
    /// Split folder name: `training`, `validation` or `test`.
    pub split: String,
    /// Sub-datasets to read; empty = every folder of the root that has the split.
    pub datasets: Vec<String>,
    /// The question is cut before this text to give the scene description.
    pub template_start: String,
}

/// One listed frame: its dataset, its key (relative path of the map without extension) and
/// the loader's record.
#[derive(Debug, Clone, PartialEq)]
pub struct GazeFrame {
    /// Sub-dataset folder, e.g. `DReyeVE`.
    pub dataset: String,
    /// `<dataset>/<split>/<vid>/gazemap_frames/<frame>`: the pairing key of `eval gaze`.
    pub key: String,
    /// The loader's frame.
    pub frame: W3daFrame,
}

/// A frame ready for the model.
#[derive(Debug, Clone)]
pub struct GazeExample {
    /// The listed frame.
    pub frame: GazeFrame,
    /// The frame resized to the model's frame size.
    pub image: RgbImage,
    /// Scenario description (no question template).
    pub scene: String,
    /// Attention explanation (the W3DA answer).
    pub explanation: String,
    /// Focus boxes in resized-frame pixels `[u0, v0, u1, v1]`, primary first.
    pub boxes: Vec<[f64; 4]>,
    /// Ground truth `(H_g, W_g)` row-major in [0, 1].
    pub gaze: Vec<f32>,
    /// Ground-truth size `(W_g, H_g)`.
    pub gaze_size: (usize, usize),
}

/// The frames of a source and those the W3DA loader drops.
#[derive(Debug, Clone, Default)]
pub struct FrameScan {
    /// The frames, datasets in name order, frames in loader order.
    pub frames: Vec<GazeFrame>,
    /// The frames of `raw_frames/` the loader leaves out (module doc of `focusdrive_data::w3da`).
    pub dropped: Vec<DroppedFrame>,
}

impl FrameScan {
    /// `N frames dropped by the W3DA loader's rules (…reasons…)`, or `None` when none was.
    pub fn dropped_note(&self) -> Option<String> {
        (!self.dropped.is_empty()).then(|| {
            format!(
                "{} of {} frames left out by the W3DA loader's rules ({})",
                self.dropped.len(),
                self.dropped.len() + self.frames.len(),
                describe_dropped(&self.dropped)
            )
        })
    }
}

/// Lists the frames of `source`, datasets in name order, frames in loader order; frames the
/// loader drops are logged as a warning ([`scan_frames`] returns them).
pub fn list_frames(source: &GazeSource) -> Result<Vec<GazeFrame>, TrainError> {
    let scan = scan_frames(source)?;
    if let Some(note) = scan.dropped_note() {
        tracing::warn!("{}: {note}", source.root.join(&source.split).display());
    }
    Ok(scan.frames)
}

/// Every file a run on `frames` reads — each frame's record, image and gaze map — what its
/// identity hashes.
pub fn frame_files(frames: &[GazeFrame]) -> Vec<PathBuf> {
    frames
        .iter()
        .flat_map(|f| {
            [
                f.frame.json.clone(),
                f.frame.image.clone(),
                f.frame.gaze_map.clone(),
            ]
        })
        .collect()
}

/// The frames of `source` and the ones the loader drops (at least one frame must remain);
/// every kept frame's image and ground-truth map is checked before any work
/// ([`check_image`]: a PNG or JPEG, complete, within the read limits).
pub fn scan_frames(source: &GazeSource) -> Result<FrameScan, TrainError> {
    let datasets = if source.datasets.is_empty() {
        let mut names: Vec<String> = std::fs::read_dir(&source.root)
            .map_err(|e| TrainError::io(&source.root, e))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().join(&source.split).is_dir())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .filter(|n| !n.starts_with('.'))
            .collect();
        names.sort();
        names
    } else {
        source.datasets.clone()
    };
    let mut out = FrameScan::default();
    for dataset in datasets {
        let dir = source.root.join(&dataset).join(&source.split);
        if !dir.is_dir() {
            return Err(TrainError::Layout {
                path: dir,
                message: format!("no `{}` split for dataset `{dataset}`", source.split),
            });
        }
        let split = read_w3da(&source.root, &dataset, &source.split)?;
        out.dropped.extend(split.dropped);
        for frame in split.frames {
            let key = Path::new(&frame.record.gazemap_frames)
                .with_extension("")
                .to_string_lossy()
                .replace('\\', "/");
            out.frames.push(GazeFrame {
                dataset: dataset.clone(),
                key,
                frame,
            });
        }
    }
    let cut = |f: &GazeFrame| f.frame.record.questions.contains(&source.template_start);
    if !source.template_start.is_empty() && !out.frames.is_empty() && !out.frames.iter().any(cut) {
        return Err(TrainError::Layout {
            path: source.root.clone(),
            message: format!(
                "the template start `{}` occurs in none of the {} questions of split `{}`, so every \
                 scene description would be the whole question; pass the opening words of the \
                 question template (--template-start)",
                source.template_start,
                out.frames.len(),
                source.split
            ),
        });
    }
    if out.frames.is_empty() {
        let dropped = out
            .dropped_note()
            .map_or(String::new(), |note| format!("; {note}"));
        return Err(TrainError::Layout {
            path: source.root.clone(),
            message: format!(
                "no W3DA frames in split `{}` (expected <dataset>/{}/<video>/raw_frames/…){dropped}",
                source.split, source.split
            ),
        });
    }
    for f in &out.frames {
        check_image(&f.frame.image, None, &ReadLimits::default())?;
        check_image(&f.frame.gaze_map, None, &ReadLimits::default())?;
    }
    Ok(out)
}

/// Loads one frame: image resized to `frame_size` (as it is when `None`), texts, scaled boxes
/// and the ground-truth map at `gaze_size` `(W_g, H_g)`.
pub fn load_example(
    frame: &GazeFrame,
    source: &GazeSource,
    frame_size: Option<(u32, u32)>,
    gaze_size: (usize, usize),
) -> Result<GazeExample, TrainError> {
    let f = &frame.frame;
    let img = read_rgb(&f.image)?;
    let frame_size = frame_size.unwrap_or(img.dimensions());
    let (sx, sy) = (
        frame_size.0 as f64 / img.width() as f64,
        frame_size.1 as f64 / img.height() as f64,
    );
    let image = resize_rgb(&img, frame_size);
    let (map, _) = read_map(&f.gaze_map, Some(gaze_size))?;
    let boxes = f
        .record
        .boxes
        .iter()
        .map(|b| [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy])
        .collect();
    Ok(GazeExample {
        frame: frame.clone(),
        image,
        scene: scene_before(&f.record.questions, &source.template_start).to_string(),
        explanation: f.record.answers.trim().to_string(),
        boxes,
        gaze: map.values().to_vec(),
        gaze_size,
    })
}
