//! A planning split as the planning tasks read it: samples, PDM scenes and front images.
//!
//! What it is: `focusdrive_data::read_split` (samples paired with their PDM scenes by token,
//! every image's header checked up front) plus the two things every planning task needs from it — a sample's image as
//! the model processes it (read, resized to the model's frame when it has one, processed) and
//! the list of files that make the split's identity.
//! What it is not: the on-disk layout itself (`focusdrive_data::layout`).

use crate::error::{Result, TrainError};
use crate::frame::{fit_frame, read_rgb};
use focusdrive_data::layout::{SAMPLES_FILE, SCENES_FILE};
use focusdrive_data::{read_split, PlanningSample, Split};
use focusdrive_imageio::{check_image, check_size, ReadLimits};
use focusdrive_model::model::ImageInput;
use focusdrive_model::FocusDriveModel;
use std::path::{Path, PathBuf};

/// One planning split folder, read and checked.
#[derive(Debug, Clone)]
pub struct PlanSet {
    /// Samples and PDM scenes, in file order.
    pub split: Split,
}

impl PlanSet {
    /// Reads `<root>/<split>` (`navtrain`, `navtest`, …) and checks every sample's image
    /// before any work ([`check_image`]: a PNG or JPEG, complete, within the read limits and of
    /// the sample's `image_width × image_height`).
    pub fn read(root: &Path, split: &str) -> Result<Self> {
        let dir = root.join(split);
        if !dir.is_dir() {
            return Err(TrainError::Layout {
                path: dir,
                message: format!(
                    "no split folder `{split}` (expected {SAMPLES_FILE}, {SCENES_FILE} and images/)"
                ),
            });
        }
        let split = read_split(&dir)?;
        if split.samples.is_empty() {
            return Err(TrainError::Layout {
                path: dir.join(SAMPLES_FILE),
                message: "holds no samples".into(),
            });
        }
        for sample in &split.samples {
            check_image(
                &split.image_path(sample),
                Some((sample.image_width, sample.image_height)),
                &ReadLimits::default(),
            )?;
        }
        Ok(Self { split })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.split.samples.len()
    }

    /// Whether the split has no samples.
    pub fn is_empty(&self) -> bool {
        self.split.samples.is_empty()
    }

    /// Sample `i`.
    pub fn sample(&self, i: usize) -> &PlanningSample {
        &self.split.samples[i]
    }

    /// The split folder.
    pub fn dir(&self) -> &Path {
        &self.split.dir
    }

    /// Sample `i`'s image as `model` processes it.
    pub fn image(&self, model: &FocusDriveModel, i: usize) -> Result<ImageInput> {
        let sample = self.sample(i);
        let path = self.split.image_path(sample);
        let img = read_rgb(&path)?;
        check_size(
            &path,
            img.dimensions(),
            (sample.image_width, sample.image_height),
        )?;
        Ok(model.codec.image(&fit_frame(model, img), model.device())?)
    }

    /// Every file the split's content depends on: samples, scenes and every sample's image.
    pub fn files(&self) -> Vec<PathBuf> {
        let dir = &self.split.dir;
        let mut files = vec![dir.join(SAMPLES_FILE), dir.join(SCENES_FILE)];
        files.extend(self.split.samples.iter().map(|s| self.split.image_path(s)));
        files
    }
}
