//! The review store without HTTP: versions, conflicts, undo, blind double review, the
//! append-only audit log.

use crate::common::{items, reviewed, Reviewed};
use focusdrive_annotate::store::{Decision, ItemStatus, DEFAULT_MAX_FOCI};
use focusdrive_annotate::{ReviewError, ScreenConfig};
use focusdrive_data::sample::FocusCategory;

fn accept(cell: u32, description: &str) -> Decision {
    Decision::Accept {
        candidate_id: None,
        cell,
        category: FocusCategory::Vehicle,
        description: description.into(),
        extra_foci: Vec::new(),
    }
}

#[test]
fn versions_conflicts_and_undo() {
    let Reviewed {
        dir: _dir,
        db,
        mut store,
        annotators,
    } = reviewed(&ScreenConfig::default(), &["alice", "bob"]);
    let (alice, bob) = (&annotators[0], &annotators[1]);
    let (token, pass) = items(&db).remove(0);

    let v1 = store
        .decide(
            alice,
            &token,
            pass,
            0,
            accept(3, "  white car "),
            DEFAULT_MAX_FOCI,
        )
        .unwrap();
    assert_eq!((v1.version, v1.state.status), (1, ItemStatus::Accepted));
    assert_eq!(
        v1.state.description.as_deref(),
        Some("white car"),
        "trimmed"
    );
    assert_eq!(v1.decided_by_name.as_deref(), Some("alice"));

    // Bob still holds version 0: refused, with Alice's state.
    match store.decide(bob, &token, pass, 0, Decision::Reject, DEFAULT_MAX_FOCI) {
        Err(ReviewError::Conflict { expected, current }) => {
            assert_eq!((expected, current.version), (0, 1));
            assert_eq!(current.state.description.as_deref(), Some("white car"));
        }
        other => panic!("expected a conflict, got {other:?}"),
    }
    // Bob cannot undo Alice's change; Alice can, and gets the pending state back.
    assert!(matches!(
        store.undo(bob, &token, pass, 1),
        Err(ReviewError::NotYourChange { by, .. }) if by == "alice"
    ));
    let undone = store.undo(alice, &token, pass, 1).unwrap();
    assert_eq!(
        (undone.version, undone.state.status),
        (2, ItemStatus::Pending)
    );
    assert_eq!(undone.state.cell, None);
    // Undoing the undo brings the accept back (as a new version).
    let redone = store.undo(alice, &token, pass, 2).unwrap();
    assert_eq!((redone.version, redone.state.cell), (3, Some(3)));

    let history = store.item_history(&token, pass).unwrap();
    let actions: Vec<&str> = history.iter().map(|e| e.action.as_str()).collect();
    assert_eq!(actions, ["accept", "undo", "undo"]);
    for (k, e) in history.iter().enumerate() {
        assert_eq!(
            (e.version_before, e.version_after),
            (k as i64, k as i64 + 1)
        );
    }
    assert_eq!(history[2].after, redone.state);
    assert!(matches!(
        store.undo(alice, "no-such-token", 1, 0),
        Err(ReviewError::NotFound { .. })
    ));
}

#[test]
fn invalid_decisions_change_nothing() {
    let Reviewed {
        dir: _dir,
        db,
        mut store,
        annotators,
    } = reviewed(&ScreenConfig::default(), &["alice"]);
    let alice = &annotators[0];
    let (token, pass) = items(&db).remove(0);
    let view = store.item(&token, pass).unwrap();
    let cells = view.scene.grid_rows * view.scene.grid_cols;
    let cases = [
        (accept(cells, "car"), "cell"),
        (accept(0, "   "), "description"),
        (accept(0, &"x".repeat(201)), "description"),
        (accept(0, "two\nlines"), "description"),
        (
            Decision::Accept {
                candidate_id: Some(987_654),
                cell: 0,
                category: FocusCategory::Other,
                description: "cone".into(),
                extra_foci: Vec::new(),
            },
            "candidate_id",
        ),
    ];
    for (decision, field) in cases {
        match store.decide(alice, &token, pass, 0, decision, DEFAULT_MAX_FOCI) {
            Err(ReviewError::Invalid { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected invalid `{field}`, got {other:?}"),
        }
    }
    assert_eq!(store.item(&token, pass).unwrap().version, 0);
    assert!(store.audit(0, 100).unwrap().is_empty());
}

#[test]
fn double_review_is_blind() {
    let config = ScreenConfig {
        double_review_every: 1,
        ..ScreenConfig::default()
    };
    let Reviewed {
        dir: _dir,
        db,
        mut store,
        annotators,
    } = reviewed(&config, &["alice", "bob"]);
    let (alice, bob) = (&annotators[0], &annotators[1]);
    let token = items(&db)[0].0.clone();
    store
        .decide(alice, &token, 1, 0, Decision::Reject, DEFAULT_MAX_FOCI)
        .unwrap();
    assert!(matches!(
        store.decide(alice, &token, 2, 0, Decision::Reject, DEFAULT_MAX_FOCI),
        Err(ReviewError::OtherPass { other_pass: 1, .. })
    ));
    // Alice's queue no longer offers the second pass; Bob's does.
    let offered = |who| {
        store
            .queue(who, 10_000)
            .unwrap()
            .entries
            .iter()
            .any(|e| e.token == token && e.pass == 2)
    };
    assert!(!offered(alice));
    assert!(offered(bob));
    store
        .decide(bob, &token, 2, 0, accept(5, "white car"), DEFAULT_MAX_FOCI)
        .unwrap();
    let q = store.queue(bob, 10).unwrap();
    assert_eq!((q.progress.decided, q.progress.mine), (2, 1));
}

#[test]
fn the_audit_log_refuses_updates_and_deletes() {
    let Reviewed {
        dir: _dir,
        db,
        mut store,
        annotators,
    } = reviewed(&ScreenConfig::default(), &["alice"]);
    let alice = &annotators[0];
    let (token, pass) = items(&db).remove(0);
    store
        .decide(alice, &token, pass, 0, Decision::Reject, DEFAULT_MAX_FOCI)
        .unwrap();
    let conn = rusqlite::Connection::open(&db).unwrap();
    for sql in ["UPDATE audit SET action = 'accept'", "DELETE FROM audit"] {
        let err = conn.execute(sql, []).expect_err(sql);
        assert!(err.to_string().contains("append-only"), "{sql}: {err}");
    }
    assert_eq!(store.audit(0, 10).unwrap().len(), 1);
    assert_eq!(store.integrity_check().unwrap(), "ok");
}
