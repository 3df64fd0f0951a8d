//! A small synthetic planning set written by the tests: `navtrain` and `navtest` split folders
//! in the planning layout, from the world's scenes, and a tiny base model for it.

use candle_core::Device;
use focusdrive_data::layout::{image_rel_path, samples_to_jsonl, SAMPLES_FILE, SCENES_FILE};
use focusdrive_format::Variant;
use focusdrive_model::model::{ModelDescription, ModelLoadOptions};
use focusdrive_model::padt::PadtConfig;
use focusdrive_model::qwen3vl::{write_tiny_checkpoint, TinySpec};
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::scene::scenes_to_jsonl;
use focusdrive_train::plan::encode::tokenizer_corpus;
use focusdrive_train::plan::PlanSet;
use focusdrive_world::scene::{generate_scene, SceneOptions, WorldScene};
use std::path::Path;

/// The tests' image size, 256×144.
pub const SMALL: SceneOptions = SceneOptions {
    width: 256,
    height: 144,
};

/// Writes `root/<split>` with the world scenes of `seeds` at 256×144.
pub fn write_split(root: &Path, split: &str, seeds: std::ops::Range<u64>) {
    write_scenes(root, split, seeds.map(|seed| generate_scene(seed, SMALL)));
}

/// Writes `root/<split>` with `scenes`, in order (e.g. the frames of a log).
pub fn write_scenes(root: &Path, split: &str, world: impl IntoIterator<Item = WorldScene>) {
    let dir = root.join(split);
    std::fs::create_dir_all(dir.join("images")).unwrap();
    let (mut samples, mut scenes) = (Vec::new(), Vec::new());
    for s in world {
        s.image
            .save(dir.join(image_rel_path(&s.sample.token, "png")))
            .unwrap();
        samples.push(s.sample);
        scenes.push(s.pdm);
    }
    std::fs::write(dir.join(SAMPLES_FILE), samples_to_jsonl(&samples)).unwrap();
    std::fs::write(dir.join(SCENES_FILE), scenes_to_jsonl(&scenes)).unwrap();
}

/// A tiny planning world and a fresh tiny base model made for its corpus.
pub struct Run {
    _tmp: tempfile::TempDir,
    /// The data root (`navtrain`, `navtest`).
    pub root: std::path::PathBuf,
    /// The base model directory.
    pub base: std::path::PathBuf,
}

/// `train` training scenes and 2 test scenes.
pub fn tiny_world(train: u64) -> Run {
    tiny_world_with(train, 2)
}

/// `train` training scenes (seeds 0, 1, …) and `test` held-out scenes (seeds 100, 101, …).
pub fn tiny_world_with(train: u64, test: u64) -> Run {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("world");
    write_split(&root, "navtrain", 0..train);
    write_split(&root, "navtest", 100..100 + test);
    let set = PlanSet::read(&root, "navtrain").unwrap();
    let base = tmp.path().join("base");
    let corpus = tokenizer_corpus(&set.split.samples).unwrap();
    write_tiny_checkpoint(&base, &corpus, &TinySpec::default(), 5).unwrap();
    Run {
        _tmp: tmp,
        root,
        base,
    }
}

/// The model of `dir` as a trainable planner of `variant` (fresh heads on a base model).
pub fn planner(dir: &Path, variant: Variant) -> FocusDriveModel {
    FocusDriveModel::load(
        dir,
        &ModelLoadOptions {
            description: Some(ModelDescription {
                padt: PadtConfig {
                    variant,
                    ..PadtConfig::default()
                },
                ..ModelDescription::default()
            }),
            seed: 1,
            device: Device::Cpu,
        },
    )
    .unwrap()
}

/// Every sample's image is checked when the split is read, before any step: a wrong size, a
/// cut file and a non-image are refused naming the file.
#[test]
fn a_bad_image_anywhere_in_the_split_is_refused_when_it_is_read() {
    use focusdrive_imageio::ImageIoError;
    use focusdrive_train::TrainError;
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("world");
    write_split(&root, "navtrain", 0..3);
    let set = PlanSet::read(&root, "navtrain").unwrap();
    // The last sample's image, so that a lazy reader would meet it last.
    let last = set.split.image_path(set.sample(2));
    let good = std::fs::read(&last).unwrap();
    image::RgbImage::new(100, 100).save(&last).unwrap();
    match PlanSet::read(&root, "navtrain") {
        Err(TrainError::Image(ImageIoError::Size {
            path,
            expected,
            found,
        })) => assert_eq!(
            (path, expected, found),
            (last.clone(), (256, 144), (100, 100))
        ),
        other => panic!("expected a size refusal, got {other:?}"),
    }
    std::fs::write(&last, &good[..good.len() / 2]).unwrap();
    match PlanSet::read(&root, "navtrain") {
        Err(TrainError::Image(ImageIoError::Truncated { path, .. })) => assert_eq!(path, last),
        other => panic!("expected a truncation refusal, got {other:?}"),
    }
    std::fs::write(&last, b"GIF89a, or rather not").unwrap();
    match PlanSet::read(&root, "navtrain") {
        Err(TrainError::Image(ImageIoError::Decode { path, .. })) => assert_eq!(path, last),
        other => panic!("expected a decode refusal, got {other:?}"),
    }
}
