//! A real browser: Debian's headless Chromium driven over the DevTools protocol (CDP).
//!
//! Logs in with a token, opens a scene, clicks a patch, edits the description through the
//! keyboard shortcut, accepts with the keyboard, reloads and sees the decision persisted,
//! then undoes it with the keyboard. Screenshots go to
//! `$CARGO_TARGET_TMPDIR/annotate-browser/`. Skips with a message when Chromium is absent,
//! except under `CI=true` (`.ci/run` installs Debian's `chromium`, so a missing browser there
//! fails the test instead of passing it silently).

use crate::common::{items, served, Client, Served};
use base64::Engine as _;
use serde_json::{json, Value};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

const CHROMIUM: &str = "/usr/bin/chromium";

struct Browser {
    child: Child,
    _profile: tempfile::TempDir,
    socket: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
    session: Option<String>,
    /// JavaScript exceptions and console errors reported by the page.
    page_errors: Vec<String>,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Browser {
    fn launch(binary: &Path) -> Browser {
        let profile = tempfile::tempdir().expect("profile folder");
        let child = Command::new(binary)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--remote-debugging-port=0",
                "--window-size=1600,1000",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromium");
        // Chromium writes the port it chose and the browser target's path to this file.
        let port_file = profile.path().join("DevToolsActivePort");
        let deadline = Instant::now() + Duration::from_secs(60);
        let (port, path) = loop {
            if let Ok(text) = std::fs::read_to_string(&port_file) {
                let mut lines = text.lines();
                if let (Some(port), Some(path)) = (lines.next(), lines.next()) {
                    break (port.to_string(), path.to_string());
                }
            }
            assert!(
                Instant::now() < deadline,
                "chromium did not open its DevTools port"
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        let (socket, _) =
            tungstenite::connect(format!("ws://127.0.0.1:{port}{path}")).expect("DevTools socket");
        if let MaybeTlsStream::Plain(s) = socket.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(60)))
                .expect("socket timeout");
        }
        let mut browser = Browser {
            child,
            _profile: profile,
            socket,
            next_id: 0,
            session: None,
            page_errors: Vec::new(),
        };
        let target = browser.call("Target.createTarget", json!({"url": "about:blank"}));
        let attached = browser.call(
            "Target.attachToTarget",
            json!({"targetId": target["targetId"], "flatten": true}),
        );
        browser.session = Some(
            attached["sessionId"]
                .as_str()
                .expect("session id")
                .to_string(),
        );
        browser.call("Page.enable", json!({}));
        browser.call("Runtime.enable", json!({}));
        browser.call(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": 1600, "height": 1000, "deviceScaleFactor": 1, "mobile": false}),
        );
        browser
    }

    /// Sends a command (to the page once attached) and waits for its result.
    fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = &self.session {
            msg["sessionId"] = json!(s);
        }
        self.socket
            .send(Message::text(msg.to_string()))
            .expect("send to chromium");
        loop {
            let frame = self.socket.read().expect("read from chromium");
            let Message::Text(text) = frame else { continue };
            let v: Value = serde_json::from_str(text.as_str()).expect("CDP JSON");
            match v["method"].as_str() {
                Some("Runtime.exceptionThrown") => {
                    self.page_errors
                        .push(v["params"]["exceptionDetails"].to_string());
                }
                Some("Runtime.consoleAPICalled") if v["params"]["type"] == "error" => {
                    self.page_errors.push(v["params"]["args"].to_string());
                }
                _ => {}
            }
            if v["id"].as_u64() == Some(id) {
                assert!(v.get("error").is_none(), "{method}: {}", v["error"]);
                return v["result"].clone();
            }
        }
    }

    fn eval(&mut self, expression: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expression, "returnByValue": true, "awaitPromise": true}),
        );
        assert!(
            r.get("exceptionDetails").is_none(),
            "{expression}: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    fn wait_for(&mut self, condition: &str) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.eval(&format!("Boolean({condition})")) != json!(true) {
            assert!(
                Instant::now() < deadline,
                "timed out waiting for `{condition}`; page errors {:?}",
                self.page_errors
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn goto(&mut self, url: &str) {
        self.call("Page.navigate", json!({"url": url}));
        self.wait_for("document.readyState === 'complete'");
    }

    fn click(&mut self, x: f64, y: f64) {
        self.call(
            "Input.dispatchMouseEvent",
            json!({"type": "mouseMoved", "x": x, "y": y}),
        );
        for kind in ["mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1}),
            );
        }
    }

    /// Presses one key: a printable character, `Enter` or `Escape`.
    fn key(&mut self, key: &str) {
        let (code, vk, text) = match key {
            "Enter" => ("Enter".to_string(), 13, "\r".to_string()),
            "Escape" => ("Escape".to_string(), 27, String::new()),
            c => (
                format!("Key{}", c.to_uppercase()),
                c.to_uppercase().chars().next().map_or(0, |x| x as u32),
                c.to_string(),
            ),
        };
        let mut down =
            json!({"type": "keyDown", "key": key, "code": code, "windowsVirtualKeyCode": vk});
        if !text.is_empty() {
            down["text"] = json!(text);
        }
        self.call("Input.dispatchKeyEvent", down);
        self.call(
            "Input.dispatchKeyEvent",
            json!({"type": "keyUp", "key": key, "code": code, "windowsVirtualKeyCode": vk}),
        );
    }

    fn screenshot(&mut self, path: &Path) {
        let shot = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let png = base64::engine::general_purpose::STANDARD
            .decode(shot["data"].as_str().expect("image data"))
            .expect("base64");
        std::fs::write(path, png).expect("write screenshot");
        println!("screenshot: {}", path.display());
    }
}

fn artefacts() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("annotate-browser");
    std::fs::create_dir_all(&dir).expect("artefact folder");
    dir
}

#[test]
fn review_in_a_real_browser() {
    let binary =
        std::env::var_os("CHROMIUM").map_or_else(|| PathBuf::from(CHROMIUM), PathBuf::from);
    if !binary.is_file() {
        let missing = format!("{} not found (apt-get install chromium)", binary.display());
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true and no browser: {missing}"
        );
        eprintln!("skipping the browser test: {missing}");
        return;
    }
    let Served {
        dir: _dir,
        db,
        tokens,
        server,
    } = served(&["alice"]);
    let token = &tokens[0];
    let base = format!("http://{}", server.addr());
    let (scene, pass) = items(&db).remove(0);
    let mut b = Browser::launch(&binary);

    // 1. Log in with the token, as a person would: type it and press Enter.
    b.goto(&format!("{base}/login"));
    b.eval("document.getElementById('token').focus()");
    b.call("Input.insertText", json!({"text": token}));
    b.key("Enter");
    b.wait_for("location.pathname === '/' && document.querySelector('#queue tbody tr')");
    assert!(b
        .eval("document.getElementById('progress').textContent")
        .as_str()
        .unwrap()
        .contains("0 of"));

    // 2. Open the scene; the grid is the 34×60 planning grid.
    let review = format!("{base}/review?token={scene}&pass={pass}");
    b.goto(&review);
    b.wait_for(
        "document.body.dataset.ready === '1' && document.getElementById('frame').naturalWidth > 0",
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#grid line').length"),
        json!(33 + 59)
    );

    // 3. Click the patch at row 10, column 5 and add it as a further focus (`f`, with the
    // top candidate's category and description); then click the patch at row 20, column 45.
    let rect = b.eval("(() => { const r = document.getElementById('overlay').getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()");
    let r: Vec<f64> = rect
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    b.click(r[0] + 5.5 / 60.0 * r[2], r[1] + 10.5 / 34.0 * r[3]);
    b.key("f");
    b.wait_for("document.querySelectorAll('#extra-foci li').length === 1");
    let further = 10 * 60 + 5;
    b.click(r[0] + 45.5 / 60.0 * r[2], r[1] + 20.5 / 34.0 * r[3]);
    let cell = 20 * 60 + 45;
    assert_eq!(
        b.eval("document.getElementById('overlay').dataset.selectedCell"),
        json!(cell.to_string())
    );

    // 4. Edit the description: `e` focuses it; the text carries markup that must stay text.
    let description = r#"reviewed <img src=x onerror="window.__pwned=1"> car"#;
    b.key("e");
    b.wait_for("document.activeElement === document.getElementById('description')");
    b.eval("document.getElementById('description').select()");
    b.call("Input.insertText", json!({"text": description}));
    b.key("Escape");
    b.screenshot(&artefacts().join("review.png"));

    // 5. Accept with the keyboard.
    b.key("a");
    b.wait_for(&format!(
        "(document.body.dataset.lastSaved || '').startsWith('{scene}/{pass}/')"
    ));

    // 6. Reload the scene: the decision is there.
    b.goto(&review);
    b.wait_for(
        "document.body.dataset.ready === '1' && document.getElementById('frame').naturalWidth > 0",
    );
    assert!(b
        .eval("document.getElementById('status').textContent")
        .as_str()
        .unwrap()
        .starts_with("accepted"));
    assert_eq!(
        b.eval("document.getElementById('description').value"),
        json!(description)
    );
    assert_eq!(
        b.eval("document.getElementById('overlay').dataset.selectedCell"),
        json!(cell.to_string())
    );
    b.wait_for("document.querySelectorAll('#history li').length === 1");
    assert!(b
        .eval("document.getElementById('history').textContent")
        .as_str()
        .unwrap()
        .contains("alice accept"));
    // The markup stayed text: no handler ran, no element was made of it.
    assert_eq!(b.eval("typeof window.__pwned"), json!("undefined"));
    assert_eq!(b.eval("document.querySelectorAll('img').length"), json!(1));
    b.screenshot(&artefacts().join("review-reloaded.png"));
    let api = Client::bearer(&server, token);
    let stored = api.get(&format!("/api/items/{scene}/{pass}")).json();
    assert_eq!(
        (stored["cell"].clone(), stored["description"].clone()),
        (json!(cell), json!(description))
    );
    assert_eq!(stored["extra_foci"][0]["cell"], json!(further), "{stored}");
    assert_eq!(
        b.eval("document.querySelectorAll('#extra-foci li').length"),
        json!(1)
    );

    // 7. Undo with the keyboard.
    b.key("u");
    b.wait_for("document.getElementById('status').textContent.startsWith('pending')");
    let stored = api.get(&format!("/api/items/{scene}/{pass}")).json();
    assert_eq!(
        (stored["status"].clone(), stored["version"].clone()),
        (json!("pending"), json!(2))
    );

    // 8. The statistics page with its chart, after a few more decisions through the API.
    for (k, (t, p)) in items(&db).iter().skip(1).take(4).enumerate() {
        let top = &api.get(&format!("/api/items/{t}/{p}")).json()["candidates"][0];
        let body = if k == 3 {
            json!({"version": 0, "action": "reject"})
        } else {
            json!({"version": 0, "action": "accept", "candidate_id": top["id"], "cell": top["cell"].as_u64().unwrap_or(0),
                   "category": top["category"], "description": top["description"]})
        };
        assert_eq!(
            api.post(&format!("/api/items/{t}/{p}/decision"), &body)
                .status,
            200
        );
    }
    b.goto(&format!("{base}/stats"));
    b.wait_for(
        "document.querySelector('img.chart') && document.querySelector('img.chart').complete",
    );
    assert!(
        b.eval("document.querySelector('img.chart').naturalWidth")
            .as_u64()
            .unwrap()
            > 100
    );
    assert!(b
        .eval("document.body.textContent")
        .as_str()
        .unwrap()
        .contains("Object categories (Table 6)"));
    b.eval("document.querySelector('img.chart').scrollIntoView()");
    b.screenshot(&artefacts().join("stats.png"));
    let chart = api.get("/stats.png");
    assert_eq!(chart.content_type, "image/png");
    std::fs::write(artefacts().join("chart.png"), &chart.body).expect("write chart");
    assert!(b.page_errors.is_empty(), "page errors: {:?}", b.page_errors);
}
