//! Export: the written split holds exactly what was accepted, on the planning grid.

use crate::common::{full_hd, items, screened_db, served};
use focusdrive_annotate::export::export;
use focusdrive_annotate::stats::Statistics;
use focusdrive_annotate::store::Store;
use focusdrive_annotate::{AnnotateError, ScreenConfig};
use focusdrive_data::focus::{read_focus_labels, FOCUS_LABELS_FILE};
use focusdrive_data::layout::{read_split, SCENES_FILE};
use focusdrive_data::sample::FocusCategory;
use focusdrive_format::PatchGrid;
use serde_json::json;
use std::collections::HashMap;

#[test]
fn export_holds_exactly_what_was_accepted() {
    let world = full_hd();
    let s = served(&["alice"]);
    let c = s.client(0);
    let queue = items(&s.db);
    assert!(queue.len() >= 4, "{queue:?}");
    // Item 0: the top candidate as proposed; item 1: moved cell, new category and text;
    // item 2: an unproposed object; item 3: rejected; the rest stay pending.
    let mut accepted: HashMap<String, (u32, FocusCategory, String)> = HashMap::new();
    for (i, (t, pass)) in queue.iter().take(4).enumerate() {
        let view = c.get(&format!("/api/items/{t}/{pass}")).json();
        let top = &view["candidates"][0];
        let (body, expect) = match i {
            0 => {
                let cell = top["cell"].as_u64().unwrap() as u32;
                let category: FocusCategory =
                    serde_json::from_value(top["category"].clone()).unwrap();
                let d = top["description"].as_str().unwrap().to_string();
                (
                    json!({"version": 0, "action": "accept", "candidate_id": top["id"], "cell": cell, "category": top["category"], "description": d}),
                    Some((cell, category, d)),
                )
            }
            1 => (
                json!({"version": 0, "action": "accept", "candidate_id": top["id"], "cell": 61, "category": "other", "description": "road works"}),
                Some((61, FocusCategory::Other, "road works".to_string())),
            ),
            2 => (
                json!({"version": 0, "action": "accept", "cell": 34 * 60 - 1, "category": "stop_sign", "description": "stop sign on the right"}),
                Some((
                    34 * 60 - 1,
                    FocusCategory::StopSign,
                    "stop sign on the right".to_string(),
                )),
            ),
            _ => (json!({"version": 0, "action": "reject"}), None),
        };
        let r = c.post(&format!("/api/items/{t}/{pass}/decision"), &body);
        assert_eq!(r.status, 200, "{}", r.text());
        if let Some(e) = expect {
            accepted.insert(t.clone(), e);
        }
    }
    s.server.stop().unwrap();

    let out = s.dir.path().join("reviewed");
    let store = Store::open_existing(&s.db).unwrap();
    let report = export(&store, &world.root, "navtrain", &out, false).unwrap();
    assert_eq!(
        (report.samples, report.labelled),
        (world.split.samples.len(), 3)
    );
    let written = read_split(&out.join("navtrain")).unwrap();
    assert_eq!(written.samples.len(), world.split.samples.len());
    let grid = PatchGrid::for_image(1920, 1080).unwrap();
    for (before, after) in world.split.samples.iter().zip(&written.samples) {
        assert_eq!(before.token, after.token);
        match (accepted.get(&after.token), &after.focus) {
            (Some((cell, category, description)), Some(f)) => {
                let [u, v] = f.object.location;
                assert_eq!(
                    grid.cell_of_normalised(u, v).unwrap(),
                    *cell,
                    "the annotator's cell back"
                );
                assert_eq!(
                    (&f.object.category, &f.object.description),
                    (category, description)
                );
            }
            (None, None) => {}
            (want, got) => panic!("{}: accepted {want:?}, exported {got:?}", after.token),
        }
        // A review decides one focus: the input's extra foci are cleared with its focus.
        assert!(after.extra_foci.is_empty(), "{}", after.token);
        // Everything else is the input's.
        let mut same = after.clone();
        same.focus = before.focus.clone();
        same.extra_foci = before.extra_foci.clone();
        assert_eq!(&same, before);
    }
    let unproposed = &written
        .samples
        .iter()
        .find(|s| s.token == queue[2].0)
        .unwrap()
        .focus
        .as_ref()
        .unwrap();
    assert_eq!(
        (unproposed.rule.as_str(), unproposed.object.token.as_str()),
        ("annotator", "annotator")
    );
    let cell_box = grid.cell_box(34 * 60 - 1).unwrap();
    assert_eq!(
        unproposed.object.image_box,
        [cell_box.x0, cell_box.y0, cell_box.x1, cell_box.y1]
    );
    assert_eq!(
        std::fs::read(out.join("navtrain").join(SCENES_FILE)).unwrap(),
        std::fs::read(world.root.join("navtrain").join(SCENES_FILE)).unwrap()
    );
    let labels = read_focus_labels(&out.join("navtrain").join(FOCUS_LABELS_FILE)).unwrap();
    assert_eq!(labels.len(), 3);
    for l in &labels {
        let s = written.samples.iter().find(|s| s.token == l.token).unwrap();
        assert_eq!(s.focus.as_ref(), Some(&l.focus));
    }
    let stats = Statistics::compute(&store, "navtrain").unwrap();
    let text = std::fs::read_to_string(out.join("navtrain/focus_stats.txt")).unwrap();
    assert_eq!(text, stats.to_text());
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("navtrain/focus_stats.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(json["annotated"]["count"], 3);
    let png = image::open(out.join("navtrain/focus_stats.png")).unwrap();
    assert!(png.width() > 100 && png.height() > 100);

    // A second export refuses to overwrite unless asked, and then replaces the folder.
    match export(&store, &world.root, "navtrain", &out, false) {
        Err(AnnotateError::Output { .. }) => {}
        other => panic!("expected an output error, got {other:?}"),
    }
    export(&store, &world.root, "navtrain", &out, true).unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        leftovers,
        ["navtrain"],
        "no partial or replaced folders left"
    );
}

#[test]
fn a_failed_export_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let world = full_hd();
    let db = screened_db(world, dir.path(), &ScreenConfig::default());
    // The data folder lost a screened scene: the export names it and writes nothing.
    let data = dir.path().join("data");
    let split_dir = data.join("navtrain");
    std::fs::create_dir_all(&split_dir).unwrap();
    let src = world.root.join("navtrain");
    let samples = std::fs::read_to_string(src.join("samples.jsonl")).unwrap();
    let scenes = std::fs::read_to_string(src.join(SCENES_FILE)).unwrap();
    let keep = samples.lines().count() - 1;
    std::fs::write(
        split_dir.join("samples.jsonl"),
        samples.lines().take(keep).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    std::fs::write(
        split_dir.join(SCENES_FILE),
        scenes.lines().take(keep).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let images = split_dir.join("images");
    std::fs::create_dir_all(&images).unwrap();
    for s in world.split.samples.iter().take(keep) {
        std::fs::copy(src.join(&s.image), split_dir.join(&s.image)).unwrap();
    }
    let out = dir.path().join("out");
    let store = Store::open_existing(&db).unwrap();
    let missing = &world.split.samples[keep].token;
    match export(&store, &data, "navtrain", &out, false) {
        Err(AnnotateError::Sample { token, field, .. }) => {
            assert_eq!((&token, field.as_str()), (missing, "token"))
        }
        other => panic!("expected the missing sample, got {other:?}"),
    }
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
    match export(&store, &world.root, "navtest", &out, false) {
        Err(AnnotateError::UnknownSplit { split, available }) => assert_eq!(
            (split.as_str(), available.as_str()),
            ("navtest", "navtrain")
        ),
        other => panic!("expected an unknown split, got {other:?}"),
    }
}
