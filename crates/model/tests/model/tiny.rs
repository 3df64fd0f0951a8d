//! The tiny checkpoint writer: a directory that loads like any Hugging Face checkpoint,
//! with a tokenizer trained on the given corpus and weights reproducible from the seed.

use focusdrive_model::qwen3vl::{
    checkpoint, generate, write_tiny_checkpoint, Checkpoint, CheckpointLoadOptions,
    SamplingOptions, TinySpec,
};

fn corpus() -> Vec<String> {
    [
        "The ego vehicle approaches a red traffic light and slows down.",
        "A pedestrian crosses ahead; Ego should focus on the safety-critical object.",
        "Number of regions: 2. Region 1: the white car ahead. Reason 1: To keep a safe distance.",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn tiny_checkpoint_loads_tokenises_and_generates() {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path().join("tiny");
    write_tiny_checkpoint(&dir, &corpus(), &TinySpec::default(), 7).expect("writes");
    let ckpt = Checkpoint::load(&dir, &CheckpointLoadOptions::default()).expect("loads");
    let cfg = ckpt.model.config();
    // The table has unused rows past the tokenizer, as the real Qwen3-VL table does.
    let tok_size = ckpt.tokenizer.vocab_size();
    assert!(
        cfg.text_config.vocab_size > tok_size,
        "{} rows for {tok_size} tokens",
        cfg.text_config.vocab_size
    );
    assert_eq!(cfg.text_config.vocab_size % 64, 0);
    // The trained BPE compresses its corpus well below one token per byte.
    let text = &corpus()[1];
    let ids = ckpt.tokenizer.encode(text).expect("encodes");
    assert!(
        ids.len() * 3 < text.len(),
        "{} tokens for {} bytes",
        ids.len(),
        text.len()
    );
    assert_eq!(ckpt.tokenizer.decode(&ids).expect("decodes"), *text);
    let image = image::RgbImage::from_fn(512, 288, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 90])
    });
    let processed = ckpt.processor.process(&image).expect("processes");
    assert_eq!((processed.grid.h, processed.grid.w), (18, 32));
    let pv = ckpt
        .processor
        .pixel_values(&processed.levels, ckpt.model.device())
        .expect("pixels");
    let prompt = ckpt
        .tokenizer
        .chat_ids("Describe.", processed.grid.merged_tokens(2))
        .expect("ids");
    let params = SamplingOptions::greedy(4, ckpt.tokenizer.default_stop_ids());
    let out = generate(
        &ckpt.model,
        &prompt,
        Some((&pv, &[processed.grid])),
        &params,
        false,
        |_| Ok(()),
    )
    .expect("generates");
    assert!(!out.tokens.is_empty());
}

#[test]
fn the_same_seed_gives_the_same_weights_and_another_seed_does_not() {
    let tmp = tempfile::tempdir().expect("tmp");
    let read = |seed: u64, name: &str| {
        let dir = tmp.path().join(name);
        write_tiny_checkpoint(&dir, &corpus(), &TinySpec::default(), seed).expect("writes");
        std::fs::read(dir.join("model.safetensors")).expect("weights")
    };
    let (a, b, c) = (read(1, "a"), read(1, "b"), read(2, "c"));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let cfg = checkpoint::load_config(&tmp.path().join("a")).expect("config");
    assert_eq!(cfg.text_config.hidden_size, TinySpec::default().hidden);
}

#[test]
fn an_existing_directory_is_not_overwritten() {
    let tmp = tempfile::tempdir().expect("tmp");
    let err = write_tiny_checkpoint(tmp.path(), &corpus(), &TinySpec::default(), 0).unwrap_err();
    assert!(err.to_string().contains("already exists"), "{err}");
}

#[test]
fn a_non_finite_weight_is_refused_at_load_naming_the_tensor() {
    use focusdrive_model::model::{FocusDriveModel, ModelLoadOptions};
    use focusdrive_model::ModelError;
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path().join("tiny");
    write_tiny_checkpoint(&dir, &corpus(), &TinySpec::default(), 7).expect("writes");
    let file = dir.join("model.safetensors");
    let mut tensors =
        candle_core::safetensors::load(&file, &candle_core::Device::Cpu).expect("reads");
    let name = "model.language_model.layers.0.mlp.up_proj.weight";
    let t = &tensors[name];
    let mut values: Vec<f32> = t
        .to_dtype(candle_core::DType::F32)
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1())
        .expect("values");
    values[5] = f32::NAN;
    let poisoned = candle_core::Tensor::from_vec(values, t.dims(), &candle_core::Device::Cpu)
        .and_then(|p| p.to_dtype(t.dtype()))
        .expect("tensor");
    tensors.insert(name.to_string(), poisoned);
    candle_core::safetensors::save(&tensors, &file).expect("saves");
    let check = |e: &ModelError| match e {
        ModelError::NonFinite {
            name: n,
            index,
            value,
            ..
        } => assert_eq!((n.as_str(), *index, *value), (name, 5, "NaN"), "{e}"),
        other => panic!("expected NonFinite, got {other}"),
    };
    check(&Checkpoint::load(&dir, &CheckpointLoadOptions::default()).expect_err("refused"));
    match FocusDriveModel::load(&dir, &ModelLoadOptions::default()) {
        Err(e) => check(&e),
        Ok(_) => panic!("a model with a NaN weight loaded"),
    }
}
