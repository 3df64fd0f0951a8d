//! Hardening: blind double review through the API, image checks at screening and serving,
//! databases that are not ours, a second data root, an empty split, and the server's limits
//! (declared length, header and body timeouts, connections) against real clients on loopback.

use crate::common::{
    add_user, double_review_db, many_scenes, screen_navtrain, screened_db, serve, serve_with,
    write_world, Client, World,
};
use focusdrive_annotate::server::{self, ServerConfig};
use focusdrive_annotate::store::Store;
use focusdrive_annotate::{AnnotateError, ScreenConfig};
use serde_json::json;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};

/// The first token with two review passes.
fn double_reviewed(db: &Path) -> String {
    let conn = rusqlite::Connection::open(db).expect("open database");
    conn.query_row(
        "SELECT token FROM items WHERE pass = 2 ORDER BY priority DESC, token LIMIT 1",
        [],
        |r| r.get(0),
    )
    .expect("a double-reviewed scene")
}

#[test]
fn double_review_is_blind_through_the_api_until_both_passes_are_decided() {
    let dir = tempfile::tempdir().unwrap();
    let world = many_scenes();
    let (db, [alice, bob, carol]) = double_review_db(dir.path(), ["alice", "bob", "carol"]);
    Store::open_existing(&db)
        .unwrap()
        .set_admin("carol", true)
        .unwrap();
    let server = serve(&db, &world.root);
    let (a, b, c) = (
        Client::bearer(&server, &alice),
        Client::bearer(&server, &bob),
        Client::bearer(&server, &carol),
    );
    let token = double_reviewed(&db);
    let pass1 = format!("/api/items/{token}/1");
    let decision = json!({"version": 0, "action": "accept", "cell": 7, "category": "vehicle", "description": "white car"});
    assert_eq!(a.post(&format!("{pass1}/decision"), &decision).status, 200);
    // Bob may still review pass 2: pass 1 is closed to him, through every door.
    for path in [pass1.clone(), format!("{pass1}/history")] {
        let r = b.get(&path);
        assert_eq!(r.status, 403, "{path}: {}", r.text());
        assert!(r.text().contains("blind"), "{}", r.text());
        assert!(!r.text().contains("white car"), "{}", r.text());
    }
    // A write on pass 1 neither succeeds nor sends the state back (no 409 with `current`).
    for version in [0, 1] {
        let mut body = decision.clone();
        body["version"] = json!(version);
        let r = b.post(&format!("{pass1}/decision"), &body);
        assert_eq!(r.status, 403, "{}", r.text());
        assert!(r.json().get("current").is_none(), "{}", r.text());
    }
    assert_eq!(
        b.post(&format!("{pass1}/undo"), &json!({"version": 1}))
            .status,
        403
    );
    let log = b.get("/api/audit?after=0").json();
    assert!(
        log.as_array()
            .unwrap()
            .iter()
            .all(|e| e["token"] != token.as_str()),
        "{log}"
    );
    // Pass 2 is open to Bob; alice's own pass is open to her; the admin reads everything.
    assert_eq!(b.get(&format!("/api/items/{token}/2")).status, 200);
    assert_eq!(a.get(&pass1).json()["description"], "white car");
    assert_eq!(c.get(&pass1).json()["description"], "white car");
    assert_eq!(
        c.get(&format!("{pass1}/history"))
            .json()
            .as_array()
            .unwrap()
            .len(),
        1
    );
    let admin_log = c.get("/api/audit?after=0").json();
    assert!(admin_log
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["token"] == token.as_str()));
    // Once Bob decided pass 2, both passes are open to both.
    let r = b.post(
        &format!("/api/items/{token}/2/decision"),
        &json!({"version": 0, "action": "reject"}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(b.get(&pass1).json()["description"], "white car");
    assert_eq!(
        a.get(&format!("/api/items/{token}/2")).json()["status"],
        "rejected"
    );
    // An unknown item's history is 404, not an empty list.
    let r = a.get("/api/items/no-such-token/1/history");
    assert_eq!(r.status, 404, "{}", r.text());
}

/// A data root with one split of `n` small scenes; returns the world.
fn small_world(root: &Path, seed: u64, n: u64) -> World {
    write_world(root, seed, n, 256, 144);
    World::read(root)
}

#[test]
fn images_are_checked_before_screening_and_serving_and_sent_with_their_real_type() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let world = small_world(&root, 3000, 3);
    let sample = &world.split.samples[2];
    let path = world.split.image_path(sample);
    let good = std::fs::read(&path).unwrap();
    // Wrong size: refused naming the sample, and no database is written.
    image::RgbImage::new(100, 100).save(&path).unwrap();
    let db = dir.path().join("ann.sqlite");
    let mut store = Store::open_or_create(&db).unwrap();
    match screen_navtrain(&mut store, &world.split) {
        Err(AnnotateError::Sample { token, problem, .. }) => {
            assert_eq!(token, sample.token);
            assert!(
                problem.contains("100×100") && problem.contains("256×144"),
                "{problem}"
            );
        }
        other => panic!("expected a sample refusal, got {other:?}"),
    }
    assert!(store.splits().unwrap().is_empty());
    // JPEG bytes under the .png name: screened, and served as JPEG.
    let img = image::load_from_memory(&good).unwrap();
    let jpeg =
        focusdrive_imageio::encode(&img, focusdrive_imageio::OutputFormat::Jpeg, &path).unwrap();
    std::fs::write(&path, &jpeg).unwrap();
    screen_navtrain(&mut store, &world.split).unwrap();
    drop(store);
    let token = add_user(&db, "alice");
    {
        let server = serve(&db, &root);
        let r = Client::bearer(&server, &token).get(&format!("/images/{}", sample.token));
        assert_eq!((r.status, r.content_type.as_str()), (200, "image/jpeg"));
        assert_eq!(r.body, jpeg);
        let other = &world.split.samples[0].token;
        let r = Client::bearer(&server, &token).get(&format!("/images/{other}"));
        assert_eq!(r.content_type, "image/png");
    }
    // A cut image after screening: the server does not start.
    std::fs::write(&path, &jpeg[..jpeg.len() / 2]).unwrap();
    let err = server::start(
        ServerConfig {
            addr: "127.0.0.1:0".into(),
            ..ServerConfig::default()
        },
        &db,
        &root,
    )
    .unwrap_err();
    assert!(
        matches!(&err, AnnotateError::Sample { token, .. } if *token == sample.token),
        "{err}"
    );
    assert!(err.to_string().contains("truncated"), "{err}");
}

#[test]
fn foreign_databases_a_second_data_root_and_an_empty_split_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Another application's SQLite file is left exactly as it was.
    let foreign = dir.path().join("other.sqlite");
    {
        let conn = rusqlite::Connection::open(&foreign).unwrap();
        conn.execute_batch("CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT); INSERT INTO notes (text) VALUES ('mine');")
            .unwrap();
    }
    let before = std::fs::read(&foreign).unwrap();
    for open in [Store::open_existing, Store::open_or_create] {
        match open(&foreign) {
            Err(AnnotateError::NotOurs { path, problem }) => {
                assert_eq!(path, foreign);
                assert!(problem.contains("notes"), "{problem}");
            }
            other => panic!("expected NotOurs, got {other:?}"),
        }
    }
    assert!(
        std::fs::read(&foreign).unwrap() == before,
        "the foreign file changed"
    );
    let marked = dir.path().join("marked.sqlite");
    rusqlite::Connection::open(&marked)
        .unwrap()
        .execute_batch("PRAGMA application_id = 42; CREATE TABLE t (x);")
        .unwrap();
    assert!(matches!(
        Store::open_existing(&marked),
        Err(AnnotateError::NotOurs { .. })
    ));

    // One database, one data root.
    let first = small_world(&dir.path().join("a"), 3100, 2);
    let second = small_world(&dir.path().join("b"), 3200, 2);
    let db = dir.path().join("ann.sqlite");
    let mut store = Store::open_or_create(&db).unwrap();
    screen_navtrain(&mut store, &first.split).unwrap();
    // Screening the same root again is fine.
    screen_navtrain(&mut store, &first.split).unwrap();
    match screen_navtrain(&mut store, &second.split) {
        Err(AnnotateError::OtherDataRoot {
            recorded, given, ..
        }) => {
            assert_eq!(recorded, std::fs::canonicalize(&first.root).unwrap());
            assert_eq!(given, std::fs::canonicalize(&second.root).unwrap());
        }
        other => panic!("expected OtherDataRoot, got {other:?}"),
    }
    assert_eq!(store.scene_images("navtrain").unwrap().len(), 2);

    // An empty split is an error, not "0 samples screened".
    let empty_root = dir.path().join("empty");
    let split_dir = empty_root.join("navtrain");
    std::fs::create_dir_all(&split_dir).unwrap();
    std::fs::write(split_dir.join(focusdrive_data::layout::SAMPLES_FILE), "").unwrap();
    std::fs::write(split_dir.join(focusdrive_data::layout::SCENES_FILE), "").unwrap();
    let empty = focusdrive_data::read_split(&split_dir).unwrap();
    let mut fresh = Store::open_or_create(&dir.path().join("fresh.sqlite")).unwrap();
    match screen_navtrain(&mut fresh, &empty) {
        Err(AnnotateError::DataFolder { path, problem }) => {
            assert_eq!(path, split_dir);
            assert!(problem.contains("no samples"), "{problem}");
        }
        other => panic!("expected an empty-split refusal, got {other:?}"),
    }
}

/// Sends `bytes` on a new connection and reads until a response head arrives, the server
/// closes the connection or `wait` passes; returns what arrived and whether it was closed.
fn exchange(addr: &str, bytes: &[u8], wait: Duration) -> (String, bool) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(wait)).unwrap();
    let _ = s.write_all(bytes);
    let mut out = Vec::new();
    let closed = loop {
        let mut buf = [0u8; 4096];
        match s.read(&mut buf) {
            Ok(0) => break true,
            Ok(n) => {
                out.extend_from_slice(&buf[..n]);
                if out.windows(4).any(|w| w == b"\r\n\r\n") {
                    break false;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => break true,
            Err(_) => break false,
        }
    };
    (String::from_utf8_lossy(&out).into_owned(), closed)
}

#[test]
fn the_server_bounds_lengths_timeouts_and_connections_on_loopback() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let world = small_world(&root, 3300, 2);
    let db = screened_db(&world, dir.path(), &ScreenConfig::default());
    let token = add_user(&db, "alice");
    let limit = 4;
    let server = serve_with(
        &db,
        &root,
        ServerConfig {
            header_timeout: Duration::from_millis(500),
            body_timeout: Duration::from_millis(500),
            max_connections: limit,
            ..ServerConfig::default()
        },
    );
    let addr = server.addr().to_string();
    // A declared length over the limit is refused before any of the body is sent.
    let started = Instant::now();
    let (reply, _) = exchange(
        &addr,
        format!("POST /api/login HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 1000000000\r\n\r\n").as_bytes(),
        Duration::from_secs(5),
    );
    assert!(reply.starts_with("HTTP/1.1 413"), "{reply}");
    assert!(started.elapsed() < Duration::from_secs(3));
    // A body that stops arriving: 408 after the body timeout.
    let (reply, _) = exchange(
        &addr,
        format!("POST /api/login HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"tok").as_bytes(),
        Duration::from_secs(5),
    );
    assert!(reply.starts_with("HTTP/1.1 408"), "{reply}");

    // Slowloris, bounded: `limit` connections that never finish their header, then one more.
    let started = Instant::now();
    let slow: Vec<TcpStream> = (0..limit)
        .map(|_| {
            let mut s = TcpStream::connect(&addr).expect("connect");
            s.write_all(b"GET /api/session HTTP/1.1\r\nHost: x\r\n")
                .unwrap();
            s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            s
        })
        .collect();
    std::thread::sleep(Duration::from_millis(100));
    // The connection over the limit is closed at once, with nothing sent.
    let (reply, closed) = exchange(&addr, b"", Duration::from_millis(400));
    assert!(closed && reply.is_empty(), "{reply:?} closed={closed}");
    // The header timeout closes every half-open connection.
    for mut s in slow {
        let mut buf = [0u8; 256];
        match s.read(&mut buf) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => {}
            Err(e) => panic!("a half-open connection was still held: {e}"),
        }
    }
    assert!(
        started.elapsed() < Duration::from_secs(4),
        "{:?}",
        started.elapsed()
    );
    // A connection that sends nothing at all is closed too.
    let (_, closed) = exchange(&addr, b"", Duration::from_secs(3));
    assert!(closed);
    // And the server still answers.
    let r = Client::bearer(&server, &token).get("/api/session");
    assert_eq!(r.status, 200, "{}", r.text());
}
