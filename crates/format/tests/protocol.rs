//! Integration tests of the text protocol: fixture table, round trips, property tests of
//! the parser, exact grid mapping on the paper's grids.

use focusdrive_format::*;
use proptest::prelude::*;
use serde_json::Value;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// Table of sample completions (hand-written, including malformed model outputs) with the
/// parse each must give.
#[test]
fn completion_fixture_table() {
    let path = fixture("completions/cases.jsonl");
    let text = std::fs::read_to_string(&path).expect("fixture present");
    let mut n = 0;
    for (i, line) in text.lines().enumerate() {
        let case: Value = serde_json::from_str(line)
            .unwrap_or_else(|e| panic!("{}:{}: {e}", path.display(), i + 1));
        let name = case["name"].as_str().expect("name");
        let parsed = parse_planning(case["text"].as_str().expect("text"));
        if let Some(err) = case["error"].as_str() {
            let got = format!("{parsed:?}");
            assert!(got.contains(err), "{name}: expected {err}, got {got}");
            n += 1;
            continue;
        }
        let p = parsed.unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            p.read,
            case["read"].as_u64().expect("read") as usize,
            "{name}"
        );
        assert_eq!(p.waypoints.len(), NUM_WAYPOINTS, "{name}");
        let last: Vec<f64> = case["last"]
            .as_array()
            .expect("last")
            .iter()
            .map(|v| v.as_f64().expect("num"))
            .collect();
        assert_eq!(
            p.waypoints[7],
            Waypoint::new(last[0], last[1], last[2]),
            "{name}"
        );
        assert_eq!(p.plan.as_deref(), case["plan"].as_str(), "{name}");
        assert_eq!(
            p.focus.as_ref().map(|f| f.description.as_str()),
            case["description"].as_str(),
            "{name}"
        );
        let reference = p.focus.and_then(|f| match f.target {
            Some(FocusTarget::Reference(j)) => Some(j as u64),
            _ => None,
        });
        assert_eq!(reference, case["reference"].as_u64(), "{name}");
        n += 1;
    }
    assert_eq!(n, 9, "all fixture cases ran");
}

fn arb_waypoint() -> impl Strategy<Value = Waypoint> {
    (-100.0..100.0f64, -50.0..50.0f64, -3.2..3.2f64).prop_map(|(x, y, h)| Waypoint::new(x, y, h))
}

fn arb_description() -> impl Strategy<Value = String> {
    "[a-z][a-z ]{0,20}[a-z]"
}

proptest! {
    #[test]
    fn parser_never_panics(s in "\\PC*") {
        let _ = parse_planning(&s);
        let _ = parse_warmup(&s);
        let _ = parse_focus(&s);
    }

    #[test]
    fn parser_never_panics_on_protocol_like_text(parts in proptest::collection::vec(
        prop_oneof![
            Just("<answer>".to_string()), Just("</answer>".to_string()), Just("<focus>".to_string()),
            Just("</focus>".to_string()), Just("<plan>".to_string()), Just("[".to_string()), Just("]".to_string()),
            Just(", ".to_string()), Just("<|VRT_".to_string()), Just("|>".to_string()), Just(" at (".to_string()),
            "[0-9.\\-]{1,6}", "\\PC{0,4}",
        ], 0..40)) {
        let s: String = parts.concat();
        if let Ok(p) = parse_planning(&s) {
            prop_assert_eq!(p.waypoints.len(), NUM_WAYPOINTS);
            prop_assert!(p.read >= 1 && p.read <= NUM_WAYPOINTS);
            // The spans of the reasoning, in order: the first is the focus, the rest extras.
            let foci = parse_foci(s.split("<answer>").next().unwrap_or(&s));
            prop_assert_eq!(p.focus_count(), foci.len());
            prop_assert_eq!(p.focus.as_ref(), foci.first());
            prop_assert_eq!(p.extra_foci.as_slice(), foci.get(1..).unwrap_or_default());
        }
        prop_assert_eq!(parse_focus(&s), parse_foci(&s).into_iter().next());
    }

    #[test]
    fn multi_focus_round_trip(
        poses in proptest::collection::vec(arb_waypoint(), 1..=8),
        foci in proptest::collection::vec((arb_description(), 0u32..2040), 0..=4),
    ) {
        let foci: Vec<Focus> = foci
            .into_iter()
            .map(|(description, cell)| Focus { description, target: FocusTarget::Reference(cell) })
            .collect();
        let c = PlanningCompletion {
            focus: foci.first().cloned(),
            extra_foci: foci.get(1..).unwrap_or_default().to_vec(),
            plan: "Ego should slow down and turn left.".into(),
            waypoints: poses.clone(),
        };
        let p = parse_planning(&c.text()).expect("own output parses");
        prop_assert_eq!(p.focus_count(), foci.len());
        let read: Vec<(String, Option<FocusTarget>)> = p
            .focus
            .iter()
            .chain(&p.extra_foci)
            .map(|f| (f.description.clone(), f.target))
            .collect();
        let want: Vec<(String, Option<FocusTarget>)> =
            foci.iter().map(|f| (f.description.clone(), Some(f.target))).collect();
        prop_assert_eq!(read, want);
        prop_assert_eq!(p.plan.as_deref(), Some(c.plan.as_str()));
        prop_assert_eq!(p.read, poses.len());
        for (got, want) in p.waypoints.iter().zip(&poses) {
            prop_assert_eq!(*got, want.rounded());
        }
        // The completion serialises and reads back (extras skipped when empty).
        let json = serde_json::to_string(&c).expect("plain data");
        prop_assert_eq!(json.contains("extra_foci"), foci.len() > 1);
        let back: PlanningCompletion = serde_json::from_str(&json).expect("reads back");
        prop_assert_eq!((back.focus, back.extra_foci), (c.focus, c.extra_foci));
    }

    #[test]
    fn planning_round_trip(
        poses in proptest::collection::vec(arb_waypoint(), 1..=8),
        description in arb_description(),
        cell in 0u32..2040,
        with_focus in any::<bool>(),
    ) {
        let c = PlanningCompletion {
            focus: with_focus.then(|| Focus { description: description.clone(), target: FocusTarget::Reference(cell) }),
            extra_foci: Vec::new(),
            plan: "Ego should keep speed and go straight.".into(),
            waypoints: poses.clone(),
        };
        let p = parse_planning(&c.text()).expect("own output parses");
        prop_assert_eq!(p.read, poses.len());
        for (got, want) in p.waypoints.iter().zip(&poses) {
            prop_assert_eq!(*got, want.rounded());
        }
        prop_assert_eq!(p.plan.as_deref(), Some(c.plan.as_str()));
        match with_focus {
            true => {
                let f = p.focus.expect("focus");
                prop_assert_eq!(f.description, description);
                prop_assert_eq!(f.target, Some(FocusTarget::Reference(cell)));
            }
            false => prop_assert!(p.focus.is_none()),
        }
        let cot = parse_planning(&c.text_cot()).expect("text-CoT parses");
        prop_assert!(cot.focus.is_none());
    }

    #[test]
    fn text2d_round_trip(description in arb_description(), x in 0.0..1.0f64, y in 0.0..1.0f64) {
        let f = Focus { description: description.clone(), target: FocusTarget::Text2D { x, y } };
        let p = parse_focus(&f.text()).expect("span");
        prop_assert_eq!(p.description, description);
        let r = Waypoint::new(x, y, 0.0).rounded();
        prop_assert_eq!(p.target, Some(FocusTarget::Text2D { x: r.x, y: r.y }));
    }

    #[test]
    fn warmup_round_trip(objects in proptest::collection::vec((arb_description(), arb_description(), 0u32..2040), 1..6)) {
        let objects: Vec<WarmupObject> = objects
            .into_iter()
            .map(|(description, relative_position, reference)| WarmupObject { description, relative_position, reference })
            .collect();
        prop_assert_eq!(parse_warmup(&warmup_completion(&objects)), objects);
    }

    #[test]
    fn gaze_completion_round_trip(cell in 0u32..576, explanation in "[A-Za-z ,]{1,40}") {
        let text = gaze_completion(cell, &explanation);
        prop_assert!(text.starts_with(GAZE_SCAFFOLD));
        let f = parse_focus(&text).expect("span");
        prop_assert_eq!(f.description, "safety-critical object");
        prop_assert_eq!(f.target, Some(FocusTarget::Reference(cell)));
    }

    #[test]
    fn normalised_location_lands_in_its_cell_box(x in 0.0..=1.0f64, y in 0.0..=1.0f64) {
        for (w, h) in [(1920u32, 1080u32), (1024, 576)] {
            let g = PatchGrid::for_image(w, h).expect("paper size");
            let cell = g.cell_of_normalised(x, y).expect("inside");
            let b = g.cell_box(cell).expect("cell");
            let (px, py) = (x * w as f64, y * h as f64);
            prop_assert!(px >= b.x0 - 1e-9 && px <= b.x1 + 1e-9 && py >= b.y0 - 1e-9 && py <= b.y1 + 1e-9);
        }
    }
}

/// The paper's grids: 34×60 (2040 references) for 1920×1080 and 18×32 (576) for 1024×576.
#[test]
fn paper_grid_sizes() {
    let plan = PatchGrid::for_image(1920, 1080).expect("paper size");
    assert_eq!((plan.rows, plan.cols, plan.num_cells()), (34, 60, 2040));
    assert_eq!((plan.resized_width, plan.resized_height), (1920, 1088));
    let gaze = PatchGrid::for_image(1024, 576).expect("paper size");
    assert_eq!((gaze.rows, gaze.cols, gaze.num_cells()), (18, 32, 576));
}

/// Every pixel of the paper's images lies in exactly one cell box, and that cell is the one
/// the integer pixel mapping gives; every cell centre maps back to its cell; row-major order.
#[test]
fn grid_mapping_exact_both_ways_on_paper_grids() {
    for (w, h) in [(1920u32, 1080u32), (1024, 576)] {
        let g = PatchGrid::for_image(w, h).expect("paper size");
        let boxes: Vec<PixelBox> = (0..g.num_cells())
            .map(|c| g.cell_box(c).expect("cell"))
            .collect();
        for j in 0..h {
            for i in 0..w {
                let cell = g.cell_of_pixel_index(i, j).expect("inside");
                let (cx, cy) = (i as f64 + 0.5, j as f64 + 0.5);
                let b = boxes[cell as usize];
                assert!(
                    cx >= b.x0 && cx < b.x1 && cy >= b.y0 && cy < b.y1,
                    "{w}x{h} pixel ({i},{j}) cell {cell} box {b:?}"
                );
            }
        }
        for cell in 0..g.num_cells() {
            let (u, v) = g.cell_centre_normalised(cell).expect("cell");
            assert_eq!(g.cell_of_normalised(u, v).ok(), Some(cell));
            assert_eq!(g.cell_of_box(&boxes[cell as usize]).ok(), Some(cell));
            assert_eq!(g.cells_with_centre_in(&boxes[cell as usize]), vec![cell]);
        }
    }
    let g = PatchGrid::for_image(1920, 1080).expect("paper size");
    // Row-major: top-left, top-right, second row start, bottom-right.
    assert_eq!(g.cell_of_normalised(0.0, 0.0).ok(), Some(0));
    assert_eq!(g.cell_of_normalised(1.0, 0.0).ok(), Some(59));
    assert_eq!(g.cell_of_normalised(0.0, 1.5 / 34.0).ok(), Some(60));
    assert_eq!(g.cell_of_normalised(1.0, 1.0).ok(), Some(2039));
    assert_eq!(g.cell_box_processed(61).ok(), Some((32, 32, 64, 64)));
    assert_eq!(g.cell_box(2040).ok(), None);
    assert!(g.cell_of_normalised(1.01, 0.5).is_err());
    assert!(g.cell_of_normalised(f64::NAN, 0.5).is_err());
}
