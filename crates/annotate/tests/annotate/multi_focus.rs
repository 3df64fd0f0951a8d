//! Up to K reviewed foci per item: accepts with further foci through the HTTP API (the
//! default K = 2 and a server with K = 3), their limits and checks, blind double review of
//! them, the export's `extra_foci` in order, and a schema-version-2 database migrating.

use crate::common::{double_review_db, full_hd, items, many_scenes, screened_db, served, Client};
use focusdrive_annotate::export::export;
use focusdrive_annotate::server::{self, ServerConfig};
use focusdrive_annotate::store::{Decision, FocusChoice, Store, DEFAULT_MAX_FOCI};
use focusdrive_annotate::{AnnotateError, ReviewError, ScreenConfig};
use focusdrive_data::focus::FOCUS_LABELS_FILE;
use focusdrive_data::layout::read_split;
use focusdrive_data::sample::{FocusCategory, FocusLabel};
use focusdrive_format::PatchGrid;
use serde_json::{json, Value};

fn decision_path(token: &str, pass: u8) -> String {
    format!("/api/items/{token}/{pass}/decision")
}

/// An accept of cell 10 with the further foci `extra`.
fn accept_with(version: i64, extra: Value) -> Value {
    json!({"version": version, "action": "accept", "cell": 10, "category": "vehicle",
           "description": "white car", "extra_foci": extra})
}

/// (cell, category, description, rule) of an exported focus, the cell read back from its
/// location on the full-HD grid.
fn exported(f: &FocusLabel) -> (u32, FocusCategory, String, String) {
    let grid = PatchGrid::for_image(1920, 1080).unwrap();
    let [u, v] = f.object.location;
    (
        grid.cell_of_normalised(u, v).unwrap(),
        f.object.category,
        f.object.description.clone(),
        f.rule.clone(),
    )
}

#[test]
fn accepts_hold_further_foci_in_order_within_k_and_the_export_writes_them() {
    let world = full_hd();
    let s = served(&["alice"]);
    let c = s.client(0);
    assert_eq!(c.get("/api/session").json()["max_foci"], 2);
    let queue = items(&s.db);
    assert!(queue.len() >= 3, "{queue:?}");
    let [(a, pa), (b, pb), (third, p3)] = [0, 1, 2].map(|i| queue[i].clone());
    let other_candidate =
        c.get(&format!("/api/items/{b}/{pb}")).json()["candidates"][0]["id"].clone();
    let second =
        json!({"cell": 61, "category": "pedestrian", "description": "  child by the kerb "});

    // Refused, each with the item, the index and the field named; nothing changes.
    let refusals = [
        (
            json!([second, second]),
            format!("item `{a}` pass {pa}: 3 foci given, at most 2 allowed"),
        ),
        (
            json!([{"cell": 34 * 60, "category": "vehicle", "description": "car"}]),
            format!(
                "item `{a}` pass {pa}: extra_foci[0].cell: cell 2040 is outside the 34×60 grid"
            ),
        ),
        (
            json!([{"candidate_id": other_candidate, "cell": 5, "category": "vehicle", "description": "car"}]),
            format!("item `{a}` pass {pa}: extra_foci[0].candidate_id: candidate"),
        ),
    ];
    for (extra, message) in refusals {
        let r = c.post(&decision_path(&a, pa), &accept_with(0, extra.clone()));
        assert_eq!(r.status, 422, "{extra}: {}", r.text());
        assert_eq!(r.json()["field"], "extra_foci", "{}", r.text());
        let error = r.json()["error"].as_str().unwrap().to_string();
        assert!(error.starts_with(&message), "{error} ≠ {message}…");
    }
    let r = c.post(
        &decision_path(&a, pa),
        &accept_with(
            0,
            json!([{"cell": 5, "category": "vehicle", "description": "\u{7}"}]),
        ),
    );
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(
        r.json()["error"]
            .as_str()
            .unwrap()
            .contains("extra_foci[0].description: must not contain control characters"),
        "{}",
        r.text()
    );
    assert_eq!(c.get(&format!("/api/items/{a}/{pa}")).json()["version"], 0);

    // Two foci: the further one is stored trimmed, in the item and in the audit log.
    let r = c.post(&decision_path(&a, pa), &accept_with(0, json!([second])));
    assert_eq!(r.status, 200, "{}", r.text());
    let want = json!([{"cell": 61, "category": "pedestrian", "description": "child by the kerb"}]);
    assert_eq!(r.json()["extra_foci"], want);
    assert_eq!(
        c.get(&format!("/api/items/{a}/{pa}")).json()["extra_foci"],
        want
    );
    // One focus: the state has no `extra_foci` at all, as before multi-focus review.
    let r = c.post(
        &decision_path(&b, pb),
        &json!({"version": 0, "action": "accept", "cell": 12, "category": "vehicle", "description": "bus"}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    assert!(r.json().get("extra_foci").is_none(), "{}", r.text());
    let history = c.get(&format!("/api/items/{b}/{pb}/history")).json();
    assert!(history[0]["after"].get("extra_foci").is_none(), "{history}");
    let history = c.get(&format!("/api/items/{a}/{pa}/history")).json();
    assert_eq!(history[0]["after"]["extra_foci"], want, "{history}");
    s.server.stop().unwrap();

    // With K = 3 two further foci are kept in the reviewer's order (not sorted).
    let server = server::start(
        ServerConfig {
            addr: "127.0.0.1:0".into(),
            max_foci: 3,
            ..ServerConfig::default()
        },
        &s.db,
        &world.root,
    )
    .unwrap();
    let c = Client::bearer(&server, &s.tokens[0]);
    let two = json!([
        {"cell": 900, "category": "traffic_light", "description": "red light"},
        {"cell": 300, "category": "bicycle", "description": "cyclist"}
    ]);
    let r = c.post(&decision_path(&third, p3), &accept_with(0, two.clone()));
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["extra_foci"], two);
    server.stop().unwrap();
    match server::start(
        ServerConfig {
            addr: "127.0.0.1:0".into(),
            max_foci: 0,
            ..ServerConfig::default()
        },
        &s.db,
        &world.root,
    ) {
        Err(AnnotateError::ServerSetting { field, .. }) => assert_eq!(field, "max_foci"),
        other => panic!("expected a max_foci error, got {:?}", other.err()),
    }

    let out = s.dir.path().join("reviewed");
    let store = Store::open_existing(&s.db).unwrap();
    let report = export(&store, &world.root, "navtrain", &out, false).unwrap();
    assert_eq!(report.labelled, 3);
    let written = read_split(&out.join("navtrain")).unwrap();
    let sample = |t: &str| written.samples.iter().find(|s| s.token == t).unwrap();
    let first = |t: &str| exported(sample(t).focus.as_ref().unwrap());
    let extras = |t: &str| {
        sample(t)
            .extra_foci
            .iter()
            .map(exported)
            .collect::<Vec<_>>()
    };
    let mine = |cell, category, d: &str| (cell, category, d.to_string(), "annotator".to_string());
    assert_eq!(first(&a), mine(10, FocusCategory::Vehicle, "white car"));
    assert_eq!(
        extras(&a),
        [mine(61, FocusCategory::Pedestrian, "child by the kerb")]
    );
    assert_eq!(first(&b), mine(12, FocusCategory::Vehicle, "bus"));
    assert!(extras(&b).is_empty());
    assert_eq!(
        extras(&third),
        [
            mine(900, FocusCategory::TrafficLight, "red light"),
            mine(300, FocusCategory::Bicycle, "cyclist")
        ]
    );
    // The labels file: `extra_foci` only on the lines of scenes reviewed with more than one.
    let text = std::fs::read_to_string(out.join("navtrain").join(FOCUS_LABELS_FILE)).unwrap();
    for line in text.lines() {
        let record: Value = serde_json::from_str(line).unwrap();
        let token = record["token"].as_str().unwrap();
        assert_eq!(
            record.get("extra_foci").is_some(),
            token == a || token == third,
            "{line}"
        );
    }
    // The statistics count first foci only: three vehicles.
    let stats: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("navtrain/focus_stats.json")).unwrap(),
    )
    .unwrap();
    let vehicle = stats["categories"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["key"] == "vehicle")
        .unwrap();
    assert_eq!(vehicle["count"], 3, "{stats}");
}

#[test]
fn blind_double_review_hides_the_other_pass_s_further_foci() {
    let dir = tempfile::tempdir().unwrap();
    let world = many_scenes();
    let (db, [alice, bob]) = double_review_db(dir.path(), ["alice", "bob"]);
    let server = crate::common::serve(&db, &world.root);
    let (a, b) = (
        Client::bearer(&server, &alice),
        Client::bearer(&server, &bob),
    );
    let (token, _) = items(&db).into_iter().find(|(_, p)| *p == 2).unwrap();
    let secret = "the hidden second focus";
    let body = json!({"version": 0, "action": "accept", "cell": 3, "category": "vehicle",
                      "description": "car", "extra_foci": [{"cell": 4, "category": "bicycle", "description": secret}]});
    let r = a.post(&decision_path(&token, 1), &body);
    assert_eq!(r.status, 200, "{}", r.text());
    for path in [
        format!("/api/items/{token}/1"),
        format!("/api/items/{token}/1/history"),
        format!("/api/items/{token}/2"),
        "/api/audit?after=0".to_string(),
    ] {
        let r = b.get(&path);
        assert!(!r.text().contains(secret), "{path}: {}", r.text());
    }
    assert_eq!(b.get(&format!("/api/items/{token}/1")).status, 403);
    // A write on pass 1 sends nothing back either.
    let r = b.post(&decision_path(&token, 1), &body);
    assert_eq!(r.status, 403, "{}", r.text());
    assert!(!r.text().contains(secret), "{}", r.text());
    // Once bob has decided pass 2, pass 1 opens to him with its further foci.
    let mut own = body.clone();
    own["extra_foci"] = json!([]);
    assert_eq!(b.post(&decision_path(&token, 2), &own).status, 200);
    let r = b.get(&format!("/api/items/{token}/1"));
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["extra_foci"][0]["description"], secret);
    server.stop().unwrap();
}

#[test]
fn a_schema_version_2_database_migrates_and_reads() {
    let dir = tempfile::tempdir().unwrap();
    let world = many_scenes();
    let db = screened_db(world, dir.path(), &ScreenConfig::default());
    let queue = items(&db);
    let accept = |cell, extra_foci| Decision::Accept {
        candidate_id: None,
        cell,
        category: FocusCategory::Vehicle,
        description: "car".into(),
        extra_foci,
    };
    {
        let mut store = Store::open_existing(&db).unwrap();
        let (alice, _) = store.add_annotator("alice").unwrap();
        let (t, p) = &queue[0];
        store
            .decide(&alice, t, *p, 0, accept(2, Vec::new()), DEFAULT_MAX_FOCI)
            .unwrap();
    }
    // Back to what a version-2 build wrote: no `extra_foci` column, user_version 2.
    {
        let conn = rusqlite::Connection::open(&db).unwrap();
        conn.execute_batch("ALTER TABLE items DROP COLUMN extra_foci; PRAGMA user_version = 2;")
            .unwrap();
        let columns: Vec<String> = conn
            .prepare("SELECT name FROM pragma_table_info('items')")
            .unwrap()
            .query_map([], |r| r.get(0))
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert!(!columns.iter().any(|c| c == "extra_foci"), "{columns:?}");
    }
    let mut store = Store::open_existing(&db).unwrap();
    assert_eq!(store.schema_version().unwrap(), 3);
    let (t, p) = &queue[0];
    let item = store.item(t, *p).unwrap();
    assert_eq!((item.state.cell, item.state.extra_foci.len()), (Some(2), 0));
    assert_eq!(store.item_history(t, *p).unwrap().len(), 1);
    let alice = store.annotators().unwrap().remove(0);
    let further = vec![FocusChoice {
        candidate_id: None,
        cell: 5,
        category: FocusCategory::Pedestrian,
        description: " walker ".into(),
    }];
    let (t1, p1) = &queue[1];
    // K = 1 allows no further focus: a typed error naming the item.
    match store.decide(&alice, t1, *p1, 0, accept(3, further.clone()), 1) {
        Err(ReviewError::TooManyFoci {
            token,
            pass,
            given,
            max_foci,
        }) => assert_eq!(
            (token.as_str(), pass, given, max_foci),
            (t1.as_str(), *p1, 2, 1)
        ),
        other => panic!("expected TooManyFoci, got {other:?}"),
    }
    let view = store
        .decide(&alice, t1, *p1, 0, accept(3, further), DEFAULT_MAX_FOCI)
        .unwrap();
    assert_eq!(view.state.extra_foci[0].description, "walker");
    let out = dir.path().join("out");
    let report = export(&store, &world.root, "navtrain", &out, false).unwrap();
    assert_eq!(report.labelled, 2);
    let written = read_split(&out.join("navtrain")).unwrap();
    let extra = |t: &str| {
        written
            .samples
            .iter()
            .find(|s| s.token == t)
            .unwrap()
            .extra_foci
            .iter()
            .map(|f| f.object.description.clone())
            .collect::<Vec<_>>()
    };
    assert!(extra(t).is_empty());
    assert_eq!(extra(t1), ["walker"]);
}
