//! Screening: the candidate sources against the world's own labels, cells on the sample's
//! grid, projected boxes against the world's camera, idempotence, configuration errors.

use crate::common::{full_hd, many_scenes, screened_db};
use focusdrive_annotate::screen::{
    screen_sample, screen_split, CandidateSource, RiskSource, Source, TrafficControlSource,
};
use focusdrive_annotate::store::{Store, DEFAULT_MAX_FOCI};
use focusdrive_annotate::{AnnotateError, ScreenConfig};
use focusdrive_format::PatchGrid;
use std::collections::BTreeMap;

const SOURCES: [&dyn CandidateSource; 2] = [&RiskSource, &TrafficControlSource];

fn wide_config() -> ScreenConfig {
    ScreenConfig {
        max_candidates: 100,
        ..ScreenConfig::default()
    }
}

/// The world labels each scene's focus with its own risk screen from its internal state;
/// the screening reads only the exported files. Every risk focus must come back with the
/// same rule and cue values, every red-light focus as a red-light candidate.
#[test]
fn screening_finds_the_worlds_own_focus_objects() {
    let world = many_scenes();
    let config = wide_config();
    let mut checked: BTreeMap<String, usize> = BTreeMap::new();
    for (i, sample) in world.split.samples.iter().enumerate() {
        let Some(focus) = &sample.focus else { continue };
        let screened = screen_sample(&world.split, i, &SOURCES, &config).expect("screens");
        match focus.rule.as_str() {
            "ttc" | "safety_field" => {
                let c = screened
                    .candidates
                    .iter()
                    .find(|c| c.source == Source::Risk && c.object_key == focus.object.token)
                    .unwrap_or_else(|| {
                        panic!(
                            "{}: focus {} not proposed",
                            sample.token, focus.object.token
                        )
                    });
                assert_eq!(c.rule, focus.rule, "{}", sample.token);
                match (c.ttc_s, focus.ttc_s) {
                    (Some(a), Some(b)) => {
                        assert!((a - b).abs() < 1e-6, "{}: ttc {a} vs {b}", sample.token)
                    }
                    (a, b) => assert_eq!(
                        a.is_some(),
                        b.is_some(),
                        "{}: ttc {a:?} vs {b:?}",
                        sample.token
                    ),
                }
                let field = c.safety_field.expect("field");
                assert!(
                    (field - focus.safety_field).abs() <= 1e-6 * focus.safety_field.abs().max(1.0),
                    "{}: field {field} vs {}",
                    sample.token,
                    focus.safety_field
                );
                assert_eq!(c.category, focus.object.category);
                assert_eq!(c.description, focus.object.description);
            }
            "traffic_light" if focus.object.description.starts_with("red") => {
                let c = screened
                    .candidates
                    .iter()
                    .find(|c| c.rule == "red_light")
                    .unwrap_or_else(|| panic!("{}: red light not proposed", sample.token));
                assert_eq!(c.source, Source::TrafficControl);
                assert_eq!(
                    c.image_box,
                    Some(focus.object.image_box),
                    "the labelled signal head"
                );
            }
            _ => continue,
        }
        *checked.entry(focus.rule.clone()).or_default() += 1;
    }
    for rule in ["ttc", "safety_field", "traffic_light"] {
        assert!(
            checked.get(rule).copied().unwrap_or(0) >= 2,
            "too few `{rule}` focus scenes to check: {checked:?}"
        );
    }
}

/// Without the sample's labelled boxes the screening projects the 3-D boxes itself, with the
/// sample's intrinsics and the default mount: the world's camera, box for box.
#[test]
fn projected_boxes_equal_the_worlds_camera() {
    let world = many_scenes();
    let mut split = world.split.clone();
    let labelled: Vec<_> = split.samples.iter().map(|s| s.objects.clone()).collect();
    for s in &mut split.samples {
        s.objects.clear();
    }
    let mut compared = 0;
    for (i, objects) in labelled.iter().enumerate() {
        let screened = screen_sample(&split, i, &SOURCES, &wide_config()).expect("screens");
        for c in &screened.candidates {
            let Some(label) = objects.iter().find(|o| o.token == c.object_key) else {
                continue;
            };
            let b = c.image_box.expect("projected box");
            for k in 0..4 {
                assert!(
                    (b[k] - label.image_box[k]).abs() < 1e-6,
                    "{}: {b:?} vs {:?}",
                    c.object_key,
                    label.image_box
                );
            }
            compared += 1;
        }
    }
    assert!(compared >= 20, "only {compared} boxes compared");
}

#[test]
fn cells_are_on_the_samples_own_grid() {
    let world = full_hd();
    let mut with_candidates = 0;
    for i in 0..world.split.samples.len() {
        let screened =
            screen_sample(&world.split, i, &SOURCES, &ScreenConfig::default()).expect("screens");
        assert_eq!(
            (screened.facts.grid_rows, screened.facts.grid_cols),
            (34, 60),
            "the planning grid at 1920×1080"
        );
        let grid = PatchGrid::for_image(1920, 1080).unwrap();
        for c in &screened.candidates {
            let [u0, v0, u1, v1] = c.image_box.expect("world candidates have boxes");
            let expected = grid
                .cell_of_box(&focusdrive_format::PixelBox {
                    x0: u0,
                    y0: v0,
                    x1: u1,
                    y1: v1,
                })
                .unwrap();
            assert_eq!(c.cell, Some(expected), "{}", c.object_key);
        }
        with_candidates += usize::from(!screened.candidates.is_empty());
        // The recorded ego path is drawn from the bottom of the image upwards.
        if let (Some(first), Some(last)) = (
            screened.facts.ego_path.first(),
            screened.facts.ego_path.last(),
        ) {
            assert!(first[1] > last[1], "path {:?}", screened.facts.ego_path);
        }
    }
    assert!(with_candidates >= 4, "{with_candidates}");
    let small = many_scenes();
    let screened = screen_sample(&small.split, 0, &SOURCES, &ScreenConfig::default()).unwrap();
    let grid = PatchGrid::for_image(256, 144).unwrap();
    assert_eq!(
        (screened.facts.grid_rows, screened.facts.grid_cols),
        (grid.rows, grid.cols)
    );
}

fn table(db: &std::path::Path, sql: &str) -> Vec<String> {
    let conn = rusqlite::Connection::open(db).unwrap();
    let mut stmt = conn.prepare(sql).unwrap();
    let n = stmt.column_count();
    let rows = stmt
        .query_map([], |r| {
            (0..n)
                .map(|i| r.get_ref(i).map(|v| format!("{v:?}")))
                .collect::<Result<Vec<_>, _>>()
                .map(|v| v.join("|"))
        })
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap();
    rows
}

#[test]
fn screening_twice_changes_nothing() {
    let world = many_scenes();
    let dir = tempfile::tempdir().unwrap();
    let config = ScreenConfig {
        double_review_every: 3,
        ..ScreenConfig::default()
    };
    let db = screened_db(world, dir.path(), &config);
    let dump = |db: &std::path::Path| {
        [
            "SELECT * FROM scenes ORDER BY token",
            "SELECT * FROM candidates ORDER BY id",
            "SELECT * FROM items ORDER BY token, pass",
        ]
        .map(|q| table(db, q))
    };
    let before = dump(&db);
    assert!(!before[1].is_empty() && !before[2].is_empty());
    let mut store = Store::open_existing(&db).unwrap();
    let again = screen_split(&mut store, &world.split, "navtrain", &SOURCES, &config).unwrap();
    assert_eq!(again.counts.candidates_new, 0);
    assert_eq!(again.counts.candidates_changed, 0);
    assert_eq!(again.counts.candidates_deactivated, 0);
    assert_eq!(again.counts.items_created, 0);
    // Scene rows keep their first screening time too: nothing differs.
    assert_eq!(dump(&db), before);
    // Double review: some scenes have a second pass, and only scenes with candidates.
    let second = table(&db, "SELECT token FROM items WHERE pass = 2");
    let first = table(&db, "SELECT token FROM items WHERE pass = 1");
    assert!(
        !second.is_empty() && second.len() < first.len(),
        "{} of {}",
        second.len(),
        first.len()
    );
    assert!(second.iter().all(|t| first.contains(t)));
    // A stricter threshold retires candidates instead of deleting them.
    let strict = ScreenConfig {
        ttc_s: 0.5,
        safety_field: 1e9,
        pet_s: 0.01,
        ..config
    };
    let report = screen_split(&mut store, &world.split, "navtrain", &SOURCES, &strict).unwrap();
    assert!(report.counts.candidates_deactivated > 0);
    assert_eq!(
        table(&db, "SELECT id FROM candidates ORDER BY id").len(),
        before[1].len()
    );
}

#[test]
fn every_rule_fires_somewhere() {
    let world = many_scenes();
    let mut rules: BTreeMap<String, usize> = BTreeMap::new();
    for i in 0..world.split.samples.len() {
        let screened = screen_sample(&world.split, i, &SOURCES, &wide_config()).unwrap();
        for c in screened.candidates {
            *rules
                .entry(format!("{}/{}", c.source.name(), c.rule))
                .or_default() += 1;
        }
    }
    // The world's drivers yield, so its recordings hold no near-conflicts: the interaction
    // rule is checked on a constructed crossing below.
    for rule in [
        "risk/ttc",
        "risk/safety_field",
        "traffic_control/red_light",
        "traffic_control/yield_crossing",
    ] {
        assert!(
            rules.contains_key(rule),
            "no `{rule}` candidate in {rules:?}"
        );
    }
}

#[test]
fn bad_configuration_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (r#"{"ttc_s": -1}"#, "ttc_s"),
        (r#"{"camera": {"height_m": 0}}"#, "camera.height_m"),
        (r#"{"ttc": 2}"#, "ttc"),
        (r#"{"max_candidates": "six"}"#, "max_candidates"),
    ];
    for (text, field) in cases {
        let path = dir.path().join("screen.json");
        std::fs::write(&path, text).unwrap();
        match ScreenConfig::from_json_file(&path) {
            Err(AnnotateError::Config {
                field: f, problem, ..
            }) => {
                assert_eq!(f, field, "{text}: {problem}");
            }
            other => panic!("{text}: expected a config error, got {other:?}"),
        }
    }
    let path = dir.path().join("ok.json");
    std::fs::write(&path, r#"{"ttc_s": 2.5, "camera": {"forward_m": 1.0}}"#).unwrap();
    let c = ScreenConfig::from_json_file(&path).unwrap();
    assert_eq!(
        (c.ttc_s, c.camera.forward_m, c.camera.height_m),
        (2.5, 1.0, ScreenConfig::default().camera.height_m)
    );
}

/// A pedestrian stands 4.5 m right of the ego's path, then runs across it behind the ego:
/// no collision course at t0 (TTC and field stay quiet), but the recorded tracks pass the
/// same place about a second apart — an interaction.
#[test]
fn a_crossing_just_behind_the_ego_is_an_interaction() {
    use focusdrive_pdm::scene::{ObjectType, TrackedObject};
    use focusdrive_world::geometry::{Pose, V2};
    let world = many_scenes();
    let i = world
        .split
        .samples
        .iter()
        .position(|s| s.ego.vx > 8.0 && s.future[3].y.abs() < 0.5)
        .expect("a scene driving straight at speed");
    let mut split = world.split.clone();
    let ego = Pose::new(
        split.scenes[i].ego.x,
        split.scenes[i].ego.y,
        split.scenes[i].ego.heading,
    );
    let x = split.samples[i].future[3].x + focusdrive_world::sim::EGO_REAR_AXLE_TO_CENTRE;
    for (k, frame) in split.scenes[i].frames.iter_mut().enumerate() {
        let t = 0.1 * k as f64;
        let (y, vy) = if t < 1.5 {
            (-4.5, 0.0)
        } else {
            (-4.5 + 3.0 * (t - 1.5), 3.0)
        };
        let p = ego.apply(V2::new(x, y));
        let v = ego.rotate(V2::new(0.0, vy));
        frame.objects.push(TrackedObject {
            token: "ped_constructed".into(),
            kind: ObjectType::Pedestrian,
            x: p.x,
            y: p.y,
            heading: ego.heading + std::f64::consts::FRAC_PI_2,
            length: 0.5,
            width: 0.6,
            vx: v.x,
            vy: v.y,
        });
    }
    let screened = screen_sample(&split, i, &SOURCES, &wide_config()).unwrap();
    let c = screened
        .candidates
        .iter()
        .find(|c| c.source == Source::Risk && c.object_key == "ped_constructed")
        .unwrap_or_else(|| panic!("not proposed: {:?}", screened.candidates));
    assert_eq!(c.rule, "interaction");
    assert_eq!(c.ttc_s, None);
    let pet = c.pet_s.expect("pet");
    assert!(pet > 0.2 && pet < 1.0, "{pet}");
    assert!(c.image_box.is_some(), "projected into the image");
    assert_eq!(
        c.category,
        focusdrive_data::sample::FocusCategory::Pedestrian
    );
}

/// A stand-in for the FocusDrive model's focus span: one location per scene.
struct FixedModel {
    location: [f64; 2],
}

impl CandidateSource for FixedModel {
    fn source(&self) -> Source {
        Source::Model
    }

    fn propose(
        &self,
        _input: &focusdrive_annotate::screen::ScreenInput,
    ) -> Result<Vec<focusdrive_annotate::screen::Candidate>, AnnotateError> {
        Ok(vec![focusdrive_annotate::screen::Candidate {
            source: Source::Model,
            object_key: "cell:model".into(),
            rule: "focus_span".into(),
            category: focusdrive_data::sample::FocusCategory::Other,
            description: "model focus".into(),
            relative_position: String::new(),
            image_box: None,
            location: Some(self.location),
            cell: None,
            score: 0.95,
            ttc_s: None,
            safety_field: None,
            pet_s: None,
        }])
    }
}

#[test]
fn a_model_source_plugs_in() {
    use focusdrive_annotate::stats::Statistics;
    use focusdrive_annotate::store::Decision;
    let world = full_hd();
    let dir = tempfile::tempdir().unwrap();
    let mut store = Store::open_or_create(&dir.path().join("ann.sqlite")).unwrap();
    let model = FixedModel {
        location: [0.5, 0.75],
    };
    let sources: [&dyn CandidateSource; 3] = [&RiskSource, &TrafficControlSource, &model];
    let report = screen_split(
        &mut store,
        &world.split,
        "navtrain",
        &sources,
        &ScreenConfig::default(),
    )
    .unwrap();
    // The model proposes in every scene, so every scene is queued.
    assert_eq!(report.with_candidates, world.split.samples.len());
    assert_eq!(
        report.by_source[2],
        ("model".to_string(), world.split.samples.len())
    );
    let token = &world.split.samples[0].token;
    let view = store.item(token, 1).unwrap();
    let c = view
        .candidates
        .iter()
        .find(|c| c.candidate.source == Source::Model)
        .expect("model candidate");
    let expected = PatchGrid::for_image(1920, 1080)
        .unwrap()
        .cell_of_normalised(0.5, 0.75)
        .unwrap();
    assert_eq!(c.candidate.cell, Some(expected));
    let (alice, _) = store.add_annotator("alice").unwrap();
    let decision = Decision::Accept {
        candidate_id: Some(c.id),
        cell: expected,
        category: c.candidate.category,
        description: c.candidate.description.clone(),
        extra_foci: Vec::new(),
    };
    store
        .decide(&alice, token, 1, 0, decision, DEFAULT_MAX_FOCI)
        .unwrap();
    let stats = Statistics::compute(&store, "navtrain").unwrap();
    let model_row = stats.sources.iter().find(|s| s.key == "model").unwrap();
    assert_eq!((model_row.count, model_row.percent), (1, Some(100.0)));

    // A source must stay inside the image.
    let outside = FixedModel {
        location: [1.5, 0.5],
    };
    let sources: [&dyn CandidateSource; 1] = [&outside];
    match screen_split(
        &mut store,
        &world.split,
        "navtrain",
        &sources,
        &ScreenConfig::default(),
    ) {
        Err(AnnotateError::Source {
            source_name,
            token: t,
            ..
        }) => {
            assert_eq!(
                (source_name, t.as_str()),
                ("model", world.split.samples[0].token.as_str())
            );
        }
        other => panic!("expected a source error, got {other:?}"),
    }
}
