//! Shared helpers of the annotation tests: small generated worlds, screened databases, a
//! server on a random loopback port and a plain HTTP client for it.
#![allow(dead_code)] // each test target uses its own subset

use focusdrive_annotate::screen::{
    screen_split, CandidateSource, RiskSource, ScreenReport, TrafficControlSource,
};
use focusdrive_annotate::server::{self, RunningServer, ServerConfig};
use focusdrive_annotate::store::Store;
use focusdrive_annotate::{AnnotateError, ScreenConfig};
use focusdrive_data::layout::{read_split, samples_to_jsonl, SAMPLES_FILE, SCENES_FILE};
use focusdrive_data::Split;
use focusdrive_pdm::scene::scenes_to_jsonl;
use focusdrive_world::scene::{generate_scene, SceneOptions};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

/// A generated data root: `root/navtrain/…` of `scenes` world scenes from seed `seed`.
pub fn write_world(root: &Path, seed: u64, scenes: u64, width: u32, height: u32) -> PathBuf {
    let dir = root.join("navtrain");
    std::fs::create_dir_all(dir.join("images")).expect("create split folder");
    let mut samples = Vec::new();
    let mut pdm = Vec::new();
    for i in 0..scenes {
        let ws = generate_scene(seed + i, SceneOptions { width, height });
        ws.image
            .save(dir.join(&ws.sample.image))
            .expect("write image");
        samples.push(ws.sample);
        pdm.push(ws.pdm);
    }
    std::fs::write(dir.join(SAMPLES_FILE), samples_to_jsonl(&samples)).expect("write samples");
    std::fs::write(dir.join(SCENES_FILE), scenes_to_jsonl(&pdm)).expect("write scenes");
    dir
}

/// A generated world (read-only for the tests).
pub struct World {
    _dir: Option<tempfile::TempDir>,
    /// The data root.
    pub root: PathBuf,
    /// Its navtrain split.
    pub split: Split,
}

fn world(
    slot: &'static OnceLock<World>,
    seed: u64,
    scenes: u64,
    size: (u32, u32),
) -> &'static World {
    slot.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().to_path_buf();
        let split_dir = write_world(&root, seed, scenes, size.0, size.1);
        let split = read_split(&split_dir).expect("generated split reads");
        World {
            _dir: Some(dir),
            root,
            split,
        }
    })
}

impl World {
    /// The world written under `root` (by [`write_world`]); the caller keeps the folder.
    pub fn read(root: &Path) -> World {
        World {
            _dir: None,
            root: root.to_path_buf(),
            split: read_split(&root.join("navtrain")).expect("generated split reads"),
        }
    }
}

/// 120 small scenes (256×144): enough traffic for every screening rule.
pub fn many_scenes() -> &'static World {
    static SLOT: OnceLock<World> = OnceLock::new();
    world(&SLOT, 1000, 120, (256, 144))
}

/// 16 full-resolution scenes (1920×1080, the 34×60 planning grid) for the review tests.
pub fn full_hd() -> &'static World {
    static SLOT: OnceLock<World> = OnceLock::new();
    world(&SLOT, 2000, 16, (1920, 1080))
}

/// The physical candidate sources: risk and traffic control.
pub const SOURCES: [&dyn CandidateSource; 2] = [&RiskSource, &TrafficControlSource];

/// Screens `split` as `navtrain` into `store` with the physical sources and the default
/// thresholds.
pub fn screen_navtrain(store: &mut Store, split: &Split) -> Result<ScreenReport, AnnotateError> {
    screen_split(store, split, "navtrain", &SOURCES, &ScreenConfig::default())
}

/// Screens `world`'s navtrain into a new database in `dir` with the physical sources.
pub fn screened_db(world: &World, dir: &Path, config: &ScreenConfig) -> PathBuf {
    let db = dir.join("ann.sqlite");
    let mut store = Store::open_or_create(&db).expect("create database");
    screen_split(&mut store, &world.split, "navtrain", &SOURCES, config).expect("screening");
    db
}

/// The many-scene world screened into a new database in `dir` with every scene queued for a
/// second, blind review, and the annotators `names` added; returns the database and their
/// tokens, in order.
pub fn double_review_db<const N: usize>(dir: &Path, names: [&str; N]) -> (PathBuf, [String; N]) {
    let config = ScreenConfig {
        double_review_every: 1,
        ..ScreenConfig::default()
    };
    let db = screened_db(many_scenes(), dir, &config);
    let tokens = names.map(|n| add_user(&db, n));
    (db, tokens)
}

/// Adds an annotator and returns its token.
pub fn add_user(db: &Path, name: &str) -> String {
    Store::open_existing(db)
        .expect("open database")
        .add_annotator(name)
        .expect("add annotator")
        .1
}

/// A server on a random loopback port.
pub fn serve(db: &Path, data: &Path) -> RunningServer {
    serve_with(db, data, ServerConfig::default())
}

/// A server of `config` on a random loopback port.
pub fn serve_with(db: &Path, data: &Path, config: ServerConfig) -> RunningServer {
    let config = ServerConfig {
        addr: "127.0.0.1:0".into(),
        ..config
    };
    server::start(config, db, data).expect("server starts")
}

/// A screened full-HD world served on a random loopback port, with its annotators.
pub struct Served {
    /// Holds the database.
    pub dir: tempfile::TempDir,
    pub db: PathBuf,
    /// Access tokens, in the order the names were given.
    pub tokens: Vec<String>,
    pub server: RunningServer,
}

impl Served {
    /// A client of the `i`-th annotator.
    pub fn client(&self, i: usize) -> Client {
        Client::bearer(&self.server, &self.tokens[i])
    }
}

pub fn served(users: &[&str]) -> Served {
    let dir = tempfile::tempdir().expect("tempdir");
    let world = full_hd();
    let db = screened_db(world, dir.path(), &ScreenConfig::default());
    let tokens = users.iter().map(|u| add_user(&db, u)).collect();
    let server = serve(&db, &world.root);
    Served {
        dir,
        db,
        tokens,
        server,
    }
}

/// The small-scene world screened with `config` into a store, with its annotators.
pub struct Reviewed {
    /// Holds the database.
    pub dir: tempfile::TempDir,
    pub db: PathBuf,
    pub store: Store,
    pub annotators: Vec<focusdrive_annotate::store::Annotator>,
}

pub fn reviewed(config: &ScreenConfig, users: &[&str]) -> Reviewed {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = screened_db(many_scenes(), dir.path(), config);
    let store = Store::open_existing(&db).expect("open database");
    let annotators = users
        .iter()
        .map(|u| store.add_annotator(u).expect("add annotator").0)
        .collect();
    Reviewed {
        dir,
        db,
        store,
        annotators,
    }
}

/// A response: status, headers we look at, body.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub content_type: String,
    pub set_cookie: Vec<String>,
    pub csp: String,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

/// A plain HTTP/1.1 client (ureq) for one server; `headers` go with every request.
pub struct Client {
    agent: ureq::Agent,
    base: String,
    pub headers: Vec<(String, String)>,
}

impl Client {
    pub fn new(server: &RunningServer) -> Self {
        Self::with_base(format!("http://{}", server.addr()))
    }

    fn with_base(base: String) -> Self {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(30)))
            .build()
            .into();
        Client {
            agent,
            base,
            headers: Vec::new(),
        }
    }

    /// A bearer-token client for a server at `addr` (`host:port`).
    pub fn at(addr: &str, token: &str) -> Self {
        let mut c = Self::with_base(format!("http://{addr}"));
        c.headers
            .push(("Authorization".into(), format!("Bearer {token}")));
        c
    }

    /// A client that sends `Authorization: Bearer <token>`.
    pub fn bearer(server: &RunningServer, token: &str) -> Self {
        let mut c = Self::new(server);
        c.headers
            .push(("Authorization".into(), format!("Bearer {token}")));
        c
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn finish(response: Result<ureq::http::Response<ureq::Body>, ureq::Error>) -> Reply {
        Self::try_finish(response).expect("HTTP exchange")
    }

    fn try_finish(
        response: Result<ureq::http::Response<ureq::Body>, ureq::Error>,
    ) -> Option<Reply> {
        let mut response = response.ok()?;
        let header = |name: &str| {
            response
                .headers()
                .get(name)
                .and_then(|v| v.to_str().ok())
                .unwrap_or_default()
                .to_string()
        };
        let content_type = header("content-type");
        let csp = header("content-security-policy");
        let set_cookie = response
            .headers()
            .get_all("set-cookie")
            .iter()
            .filter_map(|v| v.to_str().ok().map(str::to_string))
            .collect();
        let body = response
            .body_mut()
            .with_config()
            .limit(64 * 1024 * 1024)
            .read_to_vec()
            .ok()?;
        Some(Reply {
            status: response.status().as_u16(),
            content_type,
            set_cookie,
            csp,
            body,
        })
    }

    pub fn get(&self, path: &str) -> Reply {
        let mut req = self.agent.get(self.url(path));
        for (k, v) in &self.headers {
            req = req.header(k, v);
        }
        Self::finish(req.call())
    }

    /// POSTs raw bytes with a content type (None: no content type).
    pub fn post_raw(&self, path: &str, content_type: Option<&str>, body: &[u8]) -> Reply {
        let mut req = self.agent.post(self.url(path));
        for (k, v) in &self.headers {
            req = req.header(k, v);
        }
        if let Some(ct) = content_type {
            req = req.header("Content-Type", ct);
        }
        Self::finish(req.send(body))
    }

    pub fn post(&self, path: &str, body: &serde_json::Value) -> Reply {
        self.post_raw(path, Some("application/json"), body.to_string().as_bytes())
    }

    /// A JSON POST; `None` when the exchange fails (no server).
    pub fn try_post(&self, path: &str, body: &serde_json::Value) -> Option<Reply> {
        let mut req = self.agent.post(self.url(path));
        for (k, v) in &self.headers {
            req = req.header(k, v);
        }
        Self::try_finish(
            req.header("Content-Type", "application/json")
                .send(body.to_string()),
        )
    }
}

/// Logs in with a token like the page does: a client carrying the session cookie and the
/// CSRF header, and the login reply.
pub fn login(server: &RunningServer, token: &str) -> (Client, Reply) {
    let mut client = Client::new(server);
    let reply = client.post("/api/login", &serde_json::json!({ "token": token }));
    assert_eq!(reply.status, 200, "{}", reply.text());
    let cookie = reply
        .set_cookie
        .first()
        .and_then(|c| c.split(';').next())
        .expect("session cookie")
        .to_string();
    let csrf = reply.json()["csrf"].as_str().expect("csrf").to_string();
    client.headers.push(("Cookie".into(), cookie));
    client.headers.push(("X-CSRF-Token".into(), csrf));
    (client, reply)
}

/// The review items of a database, best first: (token, pass).
pub fn items(db: &Path) -> Vec<(String, u8)> {
    let conn = rusqlite::Connection::open(db).expect("open database");
    let mut stmt = conn
        .prepare("SELECT token, pass FROM items ORDER BY priority DESC, token, pass")
        .expect("query");
    let rows = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .expect("rows")
        .collect::<Result<Vec<_>, _>>()
        .expect("items");
    rows
}
