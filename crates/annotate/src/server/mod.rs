//! The review web app: axum + tokio over the store, with pages shipped in the binary.
//!
//! What it is: an HTTP server (by default on 127.0.0.1:7878) serving the queue, review and
//! statistics pages and the JSON API they use (`/api/…`, see [`api`]). Pages are static
//! HTML, CSS and JavaScript compiled into the binary (no build step); user text is only
//! ever inserted with `textContent` there, and the one server-rendered page (statistics)
//! escapes everything it prints. Every response carries a strict Content-Security-Policy
//! (scripts and styles only from the app itself, no inline code).
//!
//! Security: every `/api` request but login needs an annotator — a `Bearer` access token
//! (scripts) or the session cookie of a login (the pages; `HttpOnly`, `SameSite=Strict`),
//! and a write with the cookie also needs the session's CSRF token in `X-CSRF-Token` and,
//! when the browser sends one, a same-host `Origin`. Request bodies are limited to
//! [`ServerConfig::body_limit`] bytes. Images are looked up by scene token in a table built
//! at start-up from the database and checked against the data folder (each one as screening
//! checks it, and sent with the MIME type of its content), so nothing a request says becomes
//! a file path.
//!
//! Concurrency: reads use a small pool of connections; writes go through one connection in
//! turn (SQLite allows one writer), each in its own transaction, on tokio's blocking pool.
//! What it is not: a TLS endpoint — put it behind one (or an SSH tunnel) before binding it
//! to anything but loopback.

mod api;
mod auth;
mod pages;

use crate::error::AnnotateError;
use crate::store::{Store, DEFAULT_MAX_FOCI};
use focusdrive_imageio::{check_image, ReadLimits};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Settings of the review server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServerConfig {
    /// Address to bind (`127.0.0.1:7878`; port 0 picks a free one).
    pub addr: String,
    /// Largest accepted request body, bytes.
    pub body_limit: usize,
    /// How long a login lasts, s.
    pub session_ttl_s: i64,
    /// Idle read connections kept open.
    pub readers: usize,
    /// Longest wait for a request's header (from the connection, or the previous response),
    /// after which the connection is closed.
    pub header_timeout: Duration,
    /// Longest wait for a request's whole body (408 after it).
    pub body_timeout: Duration,
    /// Most connections served at once; one more is closed as soon as it is accepted.
    pub max_connections: usize,
    /// K: most reviewed foci per item (the first and `max_foci − 1` further ones, in
    /// order); at least 1.
    pub max_foci: usize,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            addr: "127.0.0.1:7878".into(),
            body_limit: 16 * 1024,
            session_ttl_s: 12 * 3600,
            readers: 4,
            header_timeout: Duration::from_secs(10),
            body_timeout: Duration::from_secs(10),
            max_connections: 256,
            max_foci: DEFAULT_MAX_FOCI,
        }
    }
}

/// An image the server may send: its file and MIME type.
#[derive(Debug, Clone)]
struct ImageFile {
    path: PathBuf,
    mime: &'static str,
}

/// What every handler shares.
#[derive(Debug)]
struct AppState {
    db: PathBuf,
    config: ServerConfig,
    writer: Mutex<Store>,
    readers: Mutex<Vec<Store>>,
    images: HashMap<String, ImageFile>,
}

impl AppState {
    /// Runs `f` on a read connection (from the pool, or a new one).
    fn with_reader<T>(&self, f: impl FnOnce(&Store) -> T) -> Result<T, AnnotateError> {
        let pooled = self.readers.lock().ok().and_then(|mut pool| pool.pop());
        let store = match pooled {
            Some(s) => s,
            None => Store::open_existing(&self.db)?,
        };
        let out = f(&store);
        if let Ok(mut pool) = self.readers.lock() {
            if pool.len() < self.config.readers {
                pool.push(store);
            }
        }
        Ok(out)
    }

    /// Runs `f` on the write connection.
    fn with_writer<T>(&self, f: impl FnOnce(&mut Store) -> T) -> T {
        // A panic while holding the lock cannot leave a transaction open (rusqlite rolls
        // back on drop), so a poisoned lock is still a usable connection.
        let mut store = self.writer.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut store)
    }
}

/// The image table: every screened scene's image under `data/<split>/`, checked as screening
/// checks it (`focusdrive_imageio::check_image`: a complete PNG or JPEG of the screened size,
/// within the read limits), with the MIME type of its content.
fn image_table(store: &Store, data: &Path) -> Result<HashMap<String, ImageFile>, AnnotateError> {
    let mut table = HashMap::new();
    for split in store.splits()? {
        let dir = data.join(&split);
        if !dir.is_dir() {
            return Err(AnnotateError::DataFolder {
                path: dir,
                problem: format!("split `{split}` was screened into the database but is not here"),
            });
        }
        for (token, image, size) in store.scene_images(&split)? {
            let bad = |problem: String| AnnotateError::Sample {
                token: token.clone(),
                field: "image".into(),
                problem,
            };
            let inside = Path::new(&image)
                .components()
                .all(|c| matches!(c, Component::Normal(_)));
            if !inside {
                return Err(bad(format!(
                    "`{image}` must be a path inside the split folder"
                )));
            }
            let path = dir.join(&image);
            let header = check_image(&path, Some(size), &ReadLimits::default())
                .map_err(|e| bad(e.to_string()))?;
            table.insert(
                token.clone(),
                ImageFile {
                    path,
                    mime: header.mime(),
                },
            );
        }
    }
    Ok(table)
}

/// Serves connections from `listener` until `shutdown`: at most `max_connections` at once
/// (one more is closed at once), each HTTP/1.1 with hyper's header read timeout; on shutdown
/// each connection finishes its request in flight and the loop waits for them all.
async fn accept_loop(
    listener: tokio::net::TcpListener,
    app: axum::Router,
    config: &ServerConfig,
    mut shutdown: tokio::sync::oneshot::Receiver<()>,
) {
    use hyper_util::rt::{TokioIo, TokioTimer};
    use hyper_util::service::TowerToHyperService;
    let slots = Arc::new(tokio::sync::Semaphore::new(config.max_connections));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    loop {
        let (stream, peer) = tokio::select! {
            _ = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok(pair) => pair,
                Err(e) => {
                    // EMFILE and the like: wait a little rather than spin.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            tracing::warn!(%peer, limit = config.max_connections, "connection limit reached; closing the new connection");
            drop(stream);
            continue;
        };
        let service = TowerToHyperService::new(app.clone());
        let header_timeout = config.header_timeout;
        let mut stop = stop_rx.clone();
        tokio::spawn(async move {
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(header_timeout);
            let conn = builder.serve_connection(TokioIo::new(stream), service);
            tokio::pin!(conn);
            let result = tokio::select! {
                r = conn.as_mut() => r,
                _ = async { stop.wait_for(|s| *s).await.map(|_| ()) } => {
                    conn.as_mut().graceful_shutdown();
                    conn.await
                }
            };
            if let Err(e) = result {
                tracing::debug!(%peer, error = %e, "connection ended");
            }
            drop(slot);
        });
    }
    let _ = stop_tx.send(true);
    // Every connection gives its slot back when it ends.
    let _ = slots
        .acquire_many(config.max_connections.min(u32::MAX as usize) as u32)
        .await;
}

/// A server running on its own thread.
#[derive(Debug)]
pub struct RunningServer {
    addr: SocketAddr,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<Result<(), AnnotateError>>>,
}

impl RunningServer {
    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops accepting, finishes the requests in flight and waits for the thread.
    pub fn stop(mut self) -> Result<(), AnnotateError> {
        self.shutdown_and_join()
    }

    /// Blocks until Ctrl-C (SIGINT), then stops.
    pub fn run_until_interrupted(mut self) -> Result<(), AnnotateError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| AnnotateError::Serve {
                addr: self.addr.to_string(),
                source: e,
            })?;
        runtime
            .block_on(tokio::signal::ctrl_c())
            .map_err(|e| AnnotateError::Serve {
                addr: self.addr.to_string(),
                source: e,
            })?;
        tracing::info!("interrupted; stopping");
        self.shutdown_and_join()
    }

    fn shutdown_and_join(&mut self) -> Result<(), AnnotateError> {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(AnnotateError::Serve {
                addr: self.addr.to_string(),
                source: std::io::Error::other("the server thread panicked"),
            }),
            None => Ok(()),
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        let _ = self.shutdown_and_join();
    }
}

/// Opens the database, checks the data folder, binds and starts serving on a new thread.
pub fn start(config: ServerConfig, db: &Path, data: &Path) -> Result<RunningServer, AnnotateError> {
    if config.max_foci == 0 {
        return Err(AnnotateError::ServerSetting {
            field: "max_foci",
            problem: "expected at least 1 (the first focus)".into(),
        });
    }
    let writer = Store::open_existing(db)?;
    let images = image_table(&writer, data)?;
    let serve_err = |source| AnnotateError::Serve {
        addr: config.addr.clone(),
        source,
    };
    let listener = std::net::TcpListener::bind(&config.addr).map_err(serve_err)?;
    listener.set_nonblocking(true).map_err(serve_err)?;
    let addr = listener.local_addr().map_err(serve_err)?;
    if !addr.ip().is_loopback() {
        tracing::warn!(%addr, "serving beyond loopback: tokens and cookies travel unencrypted without a TLS proxy");
    }
    let state = Arc::new(AppState {
        db: db.to_path_buf(),
        config: config.clone(),
        writer: Mutex::new(writer),
        readers: Mutex::new(Vec::new()),
        images,
    });
    let app = api::router(state);
    let config = config.clone();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let addr_text = addr.to_string();
    let thread = std::thread::Builder::new()
        .name("annotate-server".into())
        .spawn(move || {
            let io = |source| AnnotateError::Serve {
                addr: addr_text.clone(),
                source,
            };
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()
                .map_err(io)?;
            runtime.block_on(async {
                let listener = tokio::net::TcpListener::from_std(listener).map_err(io)?;
                accept_loop(listener, app, &config, rx).await;
                Ok(())
            })
        })
        .map_err(serve_err)?;
    tracing::info!(%addr, db = %db.display(), "review server listening");
    Ok(RunningServer {
        addr,
        shutdown: Some(tx),
        thread: Some(thread),
    })
}
