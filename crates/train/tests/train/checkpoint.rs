//! Checkpoints: bit-exact round trip, identical resume, atomicity, keep-K, clear errors.

use crate::common::{bits, optimiser, train, Mlp, SCHEDULE};
use candle_core::{Device, Var};
use focusdrive_train::{
    latest_checkpoint, load_checkpoint, save_checkpoint, LogEntry, Param, ParamGroup, TrainError,
    TrainState,
};
use std::collections::BTreeMap;
use std::path::Path;

fn state_at(step: u64, losses: &[f64]) -> TrainState {
    let mut state = TrainState::new(7, SCHEDULE, serde_json::json!({"run": "toy", "accum": 2}));
    state.step = step;
    state.cursor = 2 * step;
    state.history = losses
        .iter()
        .enumerate()
        .map(|(i, &loss)| LogEntry {
            step: i as u64 + 1,
            epoch: 0,
            loss,
            lr: 1e-2,
            grad_norm: f64::NAN,
            extra: BTreeMap::from([("micro".to_string(), 2.0)]),
        })
        .collect();
    state
}

fn all_bits(mlp: &Mlp) -> Vec<Vec<u32>> {
    mlp.params()
        .iter()
        .map(|p| bits(p.var.as_tensor()))
        .collect()
}

#[test]
fn resume_after_five_steps_equals_ten_straight_bit_for_bit() -> focusdrive_train::Result<()> {
    let straight = Mlp::new()?;
    let mut opt = optimiser(&straight)?;
    let losses_straight = train(&straight, &mut opt, 0, 10)?;

    let out = tempfile::tempdir().expect("temp dir");
    let first = Mlp::new()?;
    let mut opt1 = optimiser(&first)?;
    let losses1 = train(&first, &mut opt1, 0, 5)?;
    let dir = save_checkpoint(
        out.path(),
        5,
        &first.groups,
        &opt1,
        &state_at(5, &losses1),
        2,
    )?;
    assert_eq!(dir, out.path().join("checkpoint-5"));

    let resumed = Mlp::new()?; // fresh variables, the initial values
    let mut opt2 = optimiser(&resumed)?;
    assert_ne!(all_bits(&resumed), all_bits(&first));
    let latest = latest_checkpoint(out.path())?.expect("a checkpoint");
    let state = load_checkpoint(&latest, &resumed.groups, &mut opt2)?;
    assert_eq!(state.step, 5);
    assert_eq!(state.cursor, 10);
    assert_eq!(state.history.len(), 5);
    assert!(state.history[0].grad_norm.is_nan());
    assert_eq!(state.history[0].loss, losses1[0]);
    assert_eq!(state.config["accum"], 2);
    assert!(state.timestamp > 0);
    assert_eq!(opt2.step_count(), 5);
    // Round trip is bit-exact: parameters and moments.
    assert_eq!(all_bits(&resumed), all_bits(&first));
    let (s1, s2) = (opt1.state_tensors()?, opt2.state_tensors()?);
    assert_eq!(s1.len(), s2.len());
    for (name, t) in &s1 {
        if name.ends_with(".step") || name == "step_count" {
            assert_eq!(
                t.to_scalar::<i64>()?,
                s2[name].to_scalar::<i64>()?,
                "{name}"
            );
        } else {
            assert_eq!(bits(t), bits(&s2[name]), "{name}");
        }
    }
    let losses2 = train(&resumed, &mut opt2, 5, 10)?;
    assert_eq!(all_bits(&resumed), all_bits(&straight));
    let resumed_losses: Vec<f64> = losses1.into_iter().chain(losses2).collect();
    assert_eq!(resumed_losses, losses_straight);
    assert!(
        losses_straight[9] < losses_straight[0],
        "the toy run learns"
    );
    Ok(())
}

#[test]
fn leftover_temp_and_incomplete_checkpoints_are_ignored() -> focusdrive_train::Result<()> {
    let out = tempfile::tempdir().expect("temp dir");
    assert_eq!(latest_checkpoint(&out.path().join("absent"))?, None);
    assert_eq!(latest_checkpoint(out.path())?, None);
    let mlp = Mlp::new()?;
    let mut opt = optimiser(&mlp)?;
    let losses = train(&mlp, &mut opt, 0, 2)?;
    save_checkpoint(out.path(), 2, &mlp.groups, &opt, &state_at(2, &losses), 3)?;
    // A crash mid-write of step 3 leaves a temp dir; a copy of step 4 lacks its optimiser file.
    let tmp = out.path().join(".checkpoint-3.tmp");
    std::fs::create_dir(&tmp).expect("mkdir");
    for f in ["model.safetensors", "optimizer.safetensors", "state.json"] {
        std::fs::copy(out.path().join("checkpoint-2").join(f), tmp.join(f)).expect("copy");
    }
    let partial = out.path().join("checkpoint-4");
    std::fs::create_dir(&partial).expect("mkdir");
    for f in ["model.safetensors", "state.json"] {
        std::fs::copy(out.path().join("checkpoint-2").join(f), partial.join(f)).expect("copy");
    }
    assert_eq!(
        latest_checkpoint(out.path())?,
        Some(out.path().join("checkpoint-2"))
    );
    let err = load_checkpoint(&partial, &mlp.groups, &mut opt).unwrap_err();
    assert!(
        matches!(err, TrainError::Incomplete { ref missing, .. } if missing == "optimizer.safetensors"),
        "{err}"
    );
    // Saving step 3 replaces the leftover temp dir.
    let losses = train(&mlp, &mut opt, 2, 3)?;
    save_checkpoint(out.path(), 3, &mlp.groups, &opt, &state_at(3, &losses), 3)?;
    assert!(!tmp.exists());
    assert_eq!(
        latest_checkpoint(out.path())?,
        Some(out.path().join("checkpoint-3"))
    );
    Ok(())
}

#[test]
fn keep_k_deletes_the_oldest_after_the_new_one_is_in_place() -> focusdrive_train::Result<()> {
    let out = tempfile::tempdir().expect("temp dir");
    let mlp = Mlp::new()?;
    let mut opt = optimiser(&mlp)?;
    for step in 1..=4 {
        train(&mlp, &mut opt, step - 1, step)?;
        save_checkpoint(out.path(), step, &mlp.groups, &opt, &state_at(step, &[]), 2)?;
    }
    let mut names: Vec<String> = std::fs::read_dir(out.path())
        .expect("read_dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["checkpoint-3", "checkpoint-4"]);
    // Re-saving an existing step replaces it and still keeps two.
    save_checkpoint(out.path(), 4, &mlp.groups, &opt, &state_at(4, &[1.0]), 2)?;
    assert!(out.path().join("checkpoint-3").exists());
    let state = focusdrive_train::read_state(&out.path().join("checkpoint-4"))?;
    assert_eq!(state.history.len(), 1);
    let err = save_checkpoint(out.path(), 5, &mlp.groups, &opt, &state_at(5, &[]), 0).unwrap_err();
    assert!(err.to_string().contains("keep"), "{err}");
    let err = save_checkpoint(out.path(), 6, &mlp.groups, &opt, &state_at(5, &[]), 1).unwrap_err();
    assert!(
        matches!(
            err,
            TrainError::StepMismatch {
                step: 6,
                state_step: 5
            }
        ),
        "{err}"
    );
    Ok(())
}

#[test]
fn a_later_save_removes_checkpoints_whose_deletion_was_interrupted() -> focusdrive_train::Result<()>
{
    let out = tempfile::tempdir().expect("temp dir");
    let mlp = Mlp::new()?;
    let mut opt = optimiser(&mlp)?;
    for step in 1..=2 {
        train(&mlp, &mut opt, step - 1, step)?;
        save_checkpoint(out.path(), step, &mlp.groups, &opt, &state_at(step, &[]), 3)?;
    }
    // A kill while an older build deleted checkpoint-1 file by file: two of three files gone.
    for f in ["model.safetensors", "optimizer.safetensors"] {
        std::fs::remove_file(out.path().join("checkpoint-1").join(f)).expect("rm");
    }
    // A kill inside the atomic deletion: the renamed directory is still there.
    let doomed = out.path().join(".checkpoint-0.deleting.tmp");
    std::fs::create_dir(&doomed).expect("mkdir");
    std::fs::write(doomed.join("state.json"), b"{}").expect("write");
    // An incomplete checkpoint newer than the one being saved is not ours to remove.
    let newer = out.path().join("checkpoint-9");
    std::fs::create_dir(&newer).expect("mkdir");
    train(&mlp, &mut opt, 2, 3)?;
    save_checkpoint(out.path(), 3, &mlp.groups, &opt, &state_at(3, &[]), 3)?;
    let mut names: Vec<String> = std::fs::read_dir(out.path())
        .expect("read_dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["checkpoint-2", "checkpoint-3", "checkpoint-9"]);
    Ok(())
}

fn saved(out: &Path) -> focusdrive_train::Result<(Mlp, std::path::PathBuf)> {
    let mlp = Mlp::new()?;
    let mut opt = optimiser(&mlp)?;
    let losses = train(&mlp, &mut opt, 0, 1)?;
    let dir = save_checkpoint(out, 1, &mlp.groups, &opt, &state_at(1, &losses), 1)?;
    Ok((mlp, dir))
}

#[test]
fn corrupt_state_json_names_file_and_field() -> focusdrive_train::Result<()> {
    let out = tempfile::tempdir().expect("temp dir");
    let (_, dir) = saved(out.path())?;
    let path = dir.join("state.json");
    let text = std::fs::read_to_string(&path).expect("read");
    let broken = text.replacen("\"cursor\": 2", "\"cursor\": \"two\"", 1);
    assert_ne!(broken, text);
    std::fs::write(&path, broken).expect("write");
    let err = latest_checkpoint(out.path()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("state.json") && msg.contains("`cursor`"),
        "{msg}"
    );
    let nested = text.replacen("\"micro\": 2.0", "\"micro\": [1]", 1);
    assert_ne!(nested, text);
    std::fs::write(&path, nested).expect("write");
    let msg = latest_checkpoint(out.path()).unwrap_err().to_string();
    assert!(msg.contains("history[0].extra.micro"), "{msg}");
    Ok(())
}

#[test]
fn mismatched_parameters_are_errors_that_change_nothing() -> focusdrive_train::Result<()> {
    let out = tempfile::tempdir().expect("temp dir");
    let (_, dir) = saved(out.path())?;
    let fresh = Mlp::new()?;
    let before: Vec<Vec<u32>> = all_bits(&fresh);
    // A different shape for `head.b`.
    let mut groups = fresh.groups.clone();
    groups[1].params[1] = Param::new(
        "head.b",
        Var::zeros(3, candle_core::DType::F32, &Device::Cpu)?,
    );
    let mut opt = focusdrive_train::AdamW::new(groups.clone(), Default::default())?;
    let msg = load_checkpoint(&dir, &groups, &mut opt)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("`head.b`") && msg.contains("[3]") && msg.contains("[2]"),
        "{msg}"
    );
    assert_eq!(all_bits(&fresh), before);
    // A parameter the checkpoint does not have.
    let mut groups = fresh.groups.clone();
    groups.push(ParamGroup::new(
        "extra",
        vec![Param::new(
            "gaze.adapter",
            Var::zeros(2, candle_core::DType::F32, &Device::Cpu)?,
        )],
        1e-4,
    ));
    let mut opt = focusdrive_train::AdamW::new(groups.clone(), Default::default())?;
    let msg = load_checkpoint(&dir, &groups, &mut opt)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("model.safetensors") && msg.contains("`gaze.adapter`"),
        "{msg}"
    );
    // A parameter the run does not have.
    let mut groups = fresh.groups.clone();
    groups[1].params.pop();
    let mut opt = focusdrive_train::AdamW::new(groups.clone(), Default::default())?;
    let msg = load_checkpoint(&dir, &groups, &mut opt)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("`head.b`") && msg.contains("matches no parameter"),
        "{msg}"
    );
    assert_eq!(all_bits(&fresh), before);
    Ok(())
}

#[test]
fn duplicate_names_are_rejected() {
    let dev = Device::Cpu;
    let p = |n: &str| {
        Param::new(
            n,
            Var::zeros(1, candle_core::DType::F32, &dev).expect("var"),
        )
    };
    let groups = vec![
        ParamGroup::new("a", vec![p("w")], 1e-3),
        ParamGroup::new("b", vec![p("w")], 1e-3),
    ];
    let err = focusdrive_train::AdamW::new(groups, Default::default()).unwrap_err();
    assert!(err.to_string().contains("`w`"), "{err}");
}
