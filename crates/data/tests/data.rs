//! Integration tests of the data layouts: a split written by the synthetic world (fixture),
//! errors that name file, line and field, and the W3DA reader's loader quirks.

use focusdrive_data::layout::{
    parse_samples, read_split, samples_to_jsonl, SAMPLES_FILE, SCENES_FILE,
};
use focusdrive_data::sample::{FocusCategory, FocusLabel, ObjectLabel};
use focusdrive_data::w3da::{
    describe_dropped, frame_paths, read_w3da, scene_before, scene_from_question, DropReason,
    W3daRecord, QUESTION_TEMPLATE,
};
use focusdrive_data::DataError;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// A navtrain split of 2 scenes written by
/// `focusdrive world generate --scenes 2 --seed 12 --width 64 --height 36`.
#[test]
fn world_split_fixture_reads() {
    let split = read_split(&fixture("split")).expect("fixture reads");
    assert_eq!(split.samples.len(), 2);
    for (s, scene) in split.samples.iter().zip(&split.scenes) {
        assert_eq!(s.token, scene.token);
        assert_eq!(s.future.len(), 8);
        assert_eq!((s.image_width, s.image_height), (64, 36));
        assert!(split.image_path(s).is_file());
        let human = scene.human.as_ref().expect("human");
        assert!((human[7].x - s.future[7].x).abs() < 1e-9);
    }
    // Serialising what was read gives the file back.
    let text = std::fs::read_to_string(fixture("split").join(SAMPLES_FILE)).expect("read");
    assert_eq!(samples_to_jsonl(&split.samples), text);
}

/// Files written before multi-focus read and write back byte for byte (no `extra_foci` key
/// appears), and a sample's extra foci survive a round trip.
#[test]
fn samples_without_extra_foci_write_unchanged() {
    let text = std::fs::read_to_string(fixture("split").join(SAMPLES_FILE)).expect("fixture");
    let path = Path::new(SAMPLES_FILE);
    let samples = parse_samples(&text, path).expect("parses");
    assert!(samples.iter().all(|s| s.extra_foci.is_empty()));
    assert_eq!(samples_to_jsonl(&samples), text);
    let mut with = samples.clone();
    let focus = FocusLabel {
        object: ObjectLabel {
            token: "veh_1".into(),
            category: FocusCategory::Vehicle,
            description: "white car".into(),
            relative_position: "ahead in the ego lane, 9 m away".into(),
            image_box: [10.0, 12.0, 20.0, 18.0],
            location: [0.25, 0.4],
        },
        rule: "ttc".into(),
        risk: 0.7,
        ttc_s: Some(2.0),
        safety_field: 3.0,
    };
    with[0].focus = Some(focus.clone());
    with[0].extra_foci = vec![focus];
    let written = samples_to_jsonl(&with);
    assert!(written.lines().next().unwrap().contains("\"extra_foci\""));
    assert_eq!(parse_samples(&written, path).expect("parses"), with);
    // Extra foci need a first focus.
    with[0].focus = None;
    let err = parse_samples(&samples_to_jsonl(&with), path).expect_err("no first focus");
    assert!(
        matches!(&err, DataError::Line { line: 1, field, .. } if field == "extra_foci"),
        "{err}"
    );
}

fn first_line() -> String {
    let text = std::fs::read_to_string(fixture("split").join(SAMPLES_FILE)).expect("read");
    text.lines().next().expect("a line").to_string()
}

#[test]
fn bad_field_names_file_line_and_field() {
    let line = first_line().replacen("\"driving_command\":[", "\"driving_command\":[7,", 1);
    let text = format!(
        "{}\n{line}\n",
        first_line().replacen("\"token\":\"", "\"token\":\"x", 1)
    );
    let err = parse_samples(&text, Path::new("s.jsonl")).expect_err("5 numbers");
    let msg = err.to_string();
    assert!(
        msg.starts_with("s.jsonl line 2: field `driving_command`"),
        "{msg}"
    );

    let two_hot = first_line()
        .replace(
            "\"driving_command\":[0,1,0,0]",
            "\"driving_command\":[1,1,0,0]",
        )
        .replace(
            "\"driving_command\":[1,0,0,0]",
            "\"driving_command\":[1,1,0,0]",
        )
        .replace(
            "\"driving_command\":[0,0,1,0]",
            "\"driving_command\":[1,1,0,0]",
        );
    let msg = parse_samples(&two_hot, Path::new("s.jsonl"))
        .expect_err("two-hot")
        .to_string();
    assert!(
        msg.contains("line 1: field `driving_command`") && msg.contains("one-hot"),
        "{msg}"
    );

    let unknown = first_line().replacen("\"token\"", "\"tokn\"", 1);
    let msg = parse_samples(&unknown, Path::new("s.jsonl"))
        .expect_err("unknown field")
        .to_string();
    assert!(msg.contains("line 1") && msg.contains("tokn"), "{msg}");

    let dup = format!("{}\n{}\n", first_line(), first_line());
    let msg = parse_samples(&dup, Path::new("s.jsonl"))
        .expect_err("duplicate")
        .to_string();
    assert!(
        msg.contains("line 2: field `token`: duplicate token"),
        "{msg}"
    );
}

#[test]
fn missing_scene_or_image_is_an_error() {
    let dir = tempfile::tempdir().expect("tmp");
    let src = fixture("split");
    std::fs::write(
        dir.path().join(SAMPLES_FILE),
        std::fs::read(src.join(SAMPLES_FILE)).expect("read"),
    )
    .expect("write");
    std::fs::create_dir_all(dir.path().join("images")).expect("mkdir");
    let images: Vec<_> = std::fs::read_dir(src.join("images"))
        .expect("images")
        .filter_map(|e| e.ok())
        .collect();
    for e in &images {
        std::fs::copy(e.path(), dir.path().join("images").join(e.file_name())).expect("copy");
    }
    let scenes = std::fs::read_to_string(src.join(SCENES_FILE)).expect("read");
    std::fs::write(
        dir.path().join(SCENES_FILE),
        scenes
            .lines()
            .next()
            .map(|l| format!("{l}\n"))
            .unwrap_or_default(),
    )
    .expect("write");
    match read_split(dir.path()) {
        Err(DataError::Token { problem, .. }) => {
            assert!(problem.contains("no PDM scene"), "{problem}")
        }
        other => panic!("expected a token error, got {other:?}"),
    }
    std::fs::write(dir.path().join(SCENES_FILE), scenes).expect("write");
    std::fs::remove_file(
        images[0]
            .path()
            .strip_prefix(&src)
            .map(|p| dir.path().join(p))
            .expect("inside"),
    )
    .expect("remove");
    match read_split(dir.path()) {
        Err(DataError::Token { problem, .. }) => {
            assert!(problem.contains("does not exist"), "{problem}")
        }
        other => panic!("expected a missing-image error, got {other:?}"),
    }
}

#[test]
fn w3da_reader_follows_the_loader() {
    let root = tempfile::tempdir().expect("tmp");
    let write = |vid: &str, frame: &str, answer: &str| {
        let (raw, gaze, json) = frame_paths("SYNTH", "test", vid, frame, "png");
        for p in [&raw, &gaze] {
            let p = root.path().join(p);
            std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
            std::fs::write(&p, b"not read here").expect("write");
        }
        let rec = W3daRecord {
            raw_frames: raw,
            gazemap_frames: gaze,
            questions: format!("A road. {QUESTION_TEMPLATE}"),
            answers: answer.into(),
            token: None,
            boxes: vec![[1.0, 2.0, 30.0, 40.0]],
        };
        std::fs::write(
            root.path().join(json),
            serde_json::to_string(&rec).expect("json"),
        )
        .expect("write");
    };
    write("0002", "000001", "Region 1: car. Reason 1: To brake.");
    write("0001", "000002", "Region 1: car. Reason 1: To brake.");
    write("0001", "000001", "Region 1: car. Reason 1: To brake.");
    write("0001", "000003", "Region 1: car, no reason given.");
    let split = read_w3da(root.path(), "SYNTH", "test").expect("reads");
    // The frame without a reason is dropped and counted.
    assert_eq!(split.dropped.len(), 1, "{:?}", split.dropped);
    assert_eq!(split.dropped[0].reason, DropReason::NoReason);
    assert!(split.dropped[0]
        .frame
        .ends_with("0001/raw_frames/000003.png"));
    assert_eq!(
        describe_dropped(&split.dropped),
        "1 × no `Reason` in the answer"
    );
    let frames = split.frames;
    let names: Vec<String> = frames.iter().map(|f| f.record.raw_frames.clone()).collect();
    assert_eq!(
        names,
        vec![
            "SYNTH/test/0001/raw_frames/000001.png",
            "SYNTH/test/0001/raw_frames/000002.png",
            "SYNTH/test/0002/raw_frames/000001.png"
        ]
    );
    assert_eq!(scene_from_question(&frames[0].record.questions), "A road.");
    assert_eq!(
        scene_from_question("No template here."),
        "No template here."
    );
    assert_eq!(frames[0].record.boxes, vec![[1.0, 2.0, 30.0, 40.0]]);
    assert_eq!(
        scene_before(
            "Rain at dusk.  Where is the gaze? List regions.",
            "Where is"
        ),
        "Rain at dusk."
    );
}

#[test]
fn w3da_record_without_boxes_reads_as_the_loader_wrote_it() {
    let text = r#"{"raw_frames": "a.jpg", "gazemap_frames": "b.jpg", "questions": "q", "answers": "Reason"}"#;
    let rec: W3daRecord = serde_json::from_str(text).expect("parses");
    assert!(rec.boxes.is_empty() && rec.token.is_none());
    assert!(!serde_json::to_string(&rec).expect("json").contains("boxes"));
}

mod focus_labels {
    use super::fixture;
    use focusdrive_data::focus::{
        apply_focus_labels, focus_labels_to_jsonl, parse_focus_labels, FocusRecord,
    };
    use focusdrive_data::layout::read_split;
    use focusdrive_data::sample::{FocusCategory, FocusLabel, ObjectLabel};
    use focusdrive_data::DataError;
    use std::path::Path;

    fn label(token: &str, location: [f64; 2]) -> FocusRecord {
        FocusRecord {
            token: token.into(),
            focus: FocusLabel {
                object: ObjectLabel {
                    token: "veh_3".into(),
                    category: FocusCategory::Vehicle,
                    description: "white car".into(),
                    relative_position: "ahead in the ego lane, 18 m away".into(),
                    image_box: [10.0, 12.0, 20.0, 18.0],
                    location,
                },
                rule: "ttc".into(),
                risk: 0.5,
                ttc_s: Some(1.5),
                safety_field: 12.0,
            },
            extra_foci: Vec::new(),
        }
    }

    #[test]
    fn categories_are_table_6_in_order_and_match_serde() {
        let labels: Vec<&str> = FocusCategory::ALL.iter().map(|c| c.label()).collect();
        assert_eq!(
            labels,
            [
                "Vehicle",
                "Traffic light",
                "Stop sign",
                "Pedestrian",
                "Bicycle",
                "Other"
            ]
        );
        for c in FocusCategory::ALL {
            let json = serde_json::to_string(&c).expect("serialises");
            assert_eq!(json, format!("\"{}\"", c.name()));
            assert_eq!(FocusCategory::from_name(c.name()), Some(c));
        }
        assert_eq!(FocusCategory::from_name("cyclist"), None);
    }

    #[test]
    fn labels_round_trip_and_apply_to_a_split() {
        let mut split = read_split(&fixture("split")).expect("fixture reads");
        let token = split.samples[1].token.clone();
        let records = vec![label(&token, [0.25, 0.5])];
        let text = focus_labels_to_jsonl(&records);
        let back = parse_focus_labels(&text, Path::new("focus_labels.jsonl")).expect("parses");
        assert_eq!(back, records);
        let n = apply_focus_labels(&mut split.samples, &back, Path::new("focus_labels.jsonl"))
            .expect("tokens exist");
        assert_eq!(n, 1);
        // The labelled sample has the record's focus, the other lost the world's own.
        assert_eq!(split.samples[1].focus.as_ref(), Some(&records[0].focus));
        assert_eq!(split.samples[0].focus, None);
    }

    /// Multi-focus: a record's extra foci travel with it and apply in order; a record without
    /// them is written exactly as before (no `extra_foci` key) and clears a sample's extras.
    #[test]
    fn extra_foci_round_trip_and_apply_in_order() {
        let mut split = read_split(&fixture("split")).expect("fixture reads");
        let (t0, t1) = (
            split.samples[0].token.clone(),
            split.samples[1].token.clone(),
        );
        let mut multi = label(&t0, [0.25, 0.5]);
        let (mut second, mut third) = (label("x", [0.75, 0.5]), label("x", [0.1, 0.9]));
        second.focus.object.description = "red traffic light".into();
        third.focus.object.description = "cyclist".into();
        multi.extra_foci = vec![second.focus.clone(), third.focus.clone()];
        let single = label(&t1, [0.5, 0.5]);
        let text = focus_labels_to_jsonl(&[multi.clone(), single.clone()]);
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].contains("\"extra_foci\""));
        assert!(
            !lines[1].contains("extra_foci"),
            "single focus writes as before"
        );
        let back = parse_focus_labels(&text, Path::new("f.jsonl")).expect("parses");
        assert_eq!(back, vec![multi.clone(), single]);
        split.samples[1].extra_foci = vec![second.focus.clone()];
        apply_focus_labels(&mut split.samples, &back, Path::new("f.jsonl")).expect("applies");
        let order: Vec<&str> = split.samples[0]
            .foci()
            .map(|f| f.object.description.as_str())
            .collect();
        assert_eq!(order, ["white car", "red traffic light", "cyclist"]);
        assert!(split.samples[1].extra_foci.is_empty());
        assert_eq!(split.samples[1].foci().count(), 1);
        // An extra focus outside the image is named by its field.
        let mut bad = multi;
        bad.extra_foci[1].object.location = [0.5, 1.5];
        let err = parse_focus_labels(&focus_labels_to_jsonl(&[bad]), Path::new("f.jsonl"))
            .expect_err("outside the image");
        assert!(
            matches!(&err, DataError::Line { line: 1, field, .. } if field == "extra_foci[].object.location"),
            "{err}"
        );
    }

    #[test]
    fn bad_labels_name_line_and_field() {
        let good = focus_labels_to_jsonl(&[label("a", [0.5, 0.5])]);
        let outside = focus_labels_to_jsonl(&[label("b", [0.5, 1.5])]);
        let err = parse_focus_labels(&format!("{good}{outside}"), Path::new("f.jsonl"))
            .expect_err("location outside the image");
        assert!(
            matches!(&err, DataError::Line { line: 2, field, .. } if field == "focus.object.location"),
            "{err}"
        );
        let err = parse_focus_labels(&format!("{good}{good}"), Path::new("f.jsonl"))
            .expect_err("duplicate");
        assert!(
            matches!(&err, DataError::Line { line: 2, field, .. } if field == "token"),
            "{err}"
        );
        let typo = good.replace("\"category\":\"vehicle\"", "\"category\":\"lorry\"");
        let err = parse_focus_labels(&typo, Path::new("f.jsonl")).expect_err("category");
        assert!(
            matches!(&err, DataError::Line { line: 1, field, .. } if field == "focus.object.category"),
            "{err}"
        );
        let mut split = read_split(&fixture("split")).expect("fixture reads");
        let before = split.samples.clone();
        let err = apply_focus_labels(
            &mut split.samples,
            &[label("not-a-token", [0.5, 0.5])],
            Path::new("f.jsonl"),
        )
        .expect_err("unknown token");
        assert!(
            matches!(&err, DataError::Token { token, .. } if token == "not-a-token"),
            "{err}"
        );
        assert_eq!(split.samples, before, "nothing applied on error");
    }
}
