//! The JSON API and the router.
//!
//! ```text
//! POST /api/login                          {"token"} → {"annotator", "csrf"} + session cookie
//! POST /api/logout                         ends the session
//! GET  /api/session                        {"annotator", "csrf", "max_foci"}
//! GET  /api/queue?limit=N                  {"progress", "entries"}
//! GET  /api/items/{token}/{pass}           the item (state, version, grid, candidates, ego path)
//! POST /api/items/{token}/{pass}/decision  {"version", "action": "accept"|"reject",
//!                                           "candidate_id"?, "cell", "category", "description",
//!                                           "extra_foci"?: [{"candidate_id"?, "cell",
//!                                           "category", "description"}, …]}
//! POST /api/items/{token}/{pass}/undo      {"version"}
//! POST /api/items/{token}/{pass}/skip      {}
//! GET  /api/items/{token}/{pass}/history   the item's audit entries
//! GET  /api/audit?after=ID&limit=N         the audit log
//! GET  /api/stats?split=S                  the statistics
//! GET  /images/{token}                     the scene's front image
//! ```
//!
//! Blind double review: until both passes of a double-reviewed scene are decided, an
//! annotator neither reads nor changes a pass another annotator decided (item, history,
//! decision, undo: 403) and the audit log leaves those entries out; an admin sees all.
//!
//! Errors are `{"error": message, "field"?: name, "current"?: item}` with 400 (malformed
//! JSON or parameter), 401 (no annotator), 403 (CSRF, other pass, blind pass, someone
//! else's change),
//! 404 (an unknown item, its history included), 408 (body too slow), 409 (version conflict:
//! `current` is the item as it is now), 413 (body too large, refused on its declared length),
//! 415 (not JSON), 422 (a field's value, more than `max_foci` foci) or 500.
//!
//! An accept takes up to [`super::ServerConfig::max_foci`] (K) foci: the first in the
//! top-level fields, the further ones in order in `extra_foci`.

use super::auth::{cookie, Auth, SESSION_COOKIE};
use super::{pages, AppState};
use crate::error::{AnnotateError, ReviewError};
use crate::stats::Statistics;
use crate::store::{Decision, FocusChoice, ItemView, Store};
use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, FromRequest, Path, Query, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use focusdrive_data::sample::FocusCategory;
use serde::Deserialize;
use serde_json::json;
use std::collections::HashMap;
use std::sync::Arc;

/// Most queue entries one request returns.
const MAX_QUEUE: usize = 500;
/// Most audit entries one request returns.
const MAX_AUDIT: usize = 1000;

/// An error response.
#[derive(Debug)]
pub(super) struct ApiError {
    status: StatusCode,
    message: String,
    field: Option<&'static str>,
    current: Option<Box<ItemView>>,
}

impl ApiError {
    pub(super) fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
            field: None,
            current: None,
        }
    }

    fn field(status: StatusCode, field: &'static str, message: impl Into<String>) -> Self {
        Self {
            field: Some(field),
            ..Self::new(status, message)
        }
    }

    pub(super) fn from_join(e: tokio::task::JoinError) -> Self {
        tracing::error!(error = %e, "request task failed");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal error")
    }
}

impl From<AnnotateError> for ApiError {
    fn from(e: AnnotateError) -> Self {
        tracing::error!(error = %e, "store failure");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
    }
}

impl From<ReviewError> for ApiError {
    fn from(e: ReviewError) -> Self {
        let message = e.to_string();
        match e {
            ReviewError::NotFound { .. } => Self::new(StatusCode::NOT_FOUND, message),
            ReviewError::Conflict { current, .. } => Self {
                current: Some(current),
                ..Self::new(StatusCode::CONFLICT, message)
            },
            ReviewError::Invalid { field, .. } => {
                Self::field(StatusCode::UNPROCESSABLE_ENTITY, field, message)
            }
            ReviewError::TooManyFoci { .. } | ReviewError::InvalidExtraFocus { .. } => {
                Self::field(StatusCode::UNPROCESSABLE_ENTITY, "extra_foci", message)
            }
            ReviewError::OtherPass { .. }
            | ReviewError::NotYourChange { .. }
            | ReviewError::Blind { .. } => Self::new(StatusCode::FORBIDDEN, message),
            ReviewError::NothingToUndo { .. } => Self::new(StatusCode::CONFLICT, message),
            ReviewError::Store(e) => e.into(),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut body = json!({ "error": self.message });
        if let Some(f) = self.field {
            body["field"] = json!(f);
        }
        if let Some(c) = self.current {
            body["current"] = json!(c);
        }
        (self.status, Json(body)).into_response()
    }
}

/// A JSON body whose rejections are [`ApiError`]s with serde's message.
pub(super) struct ApiJson<T>(pub T);

impl<T, S> FromRequest<S> for ApiJson<T>
where
    T: serde::de::DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(v)) => Ok(ApiJson(v)),
            Err(rejection) => {
                let status = match &rejection {
                    JsonRejection::JsonDataError(_) => StatusCode::UNPROCESSABLE_ENTITY,
                    JsonRejection::JsonSyntaxError(_) => StatusCode::BAD_REQUEST,
                    JsonRejection::MissingJsonContentType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    _ => rejection.status(),
                };
                Err(ApiError::new(status, rejection.body_text()))
            }
        }
    }
}

async fn read<T: Send + 'static>(
    state: &Arc<AppState>,
    f: impl FnOnce(&Store) -> T + Send + 'static,
) -> Result<T, ApiError> {
    let st = state.clone();
    Ok(tokio::task::spawn_blocking(move || st.with_reader(f))
        .await
        .map_err(ApiError::from_join)??)
}

async fn write<T: Send + 'static>(
    state: &Arc<AppState>,
    f: impl FnOnce(&mut Store) -> T + Send + 'static,
) -> Result<T, ApiError> {
    let st = state.clone();
    tokio::task::spawn_blocking(move || st.with_writer(f))
        .await
        .map_err(ApiError::from_join)
}

fn param<T: std::str::FromStr>(
    q: &HashMap<String, String>,
    name: &'static str,
    default: T,
) -> Result<T, ApiError> {
    match q.get(name) {
        None => Ok(default),
        Some(v) => v.parse().map_err(|_| {
            ApiError::field(
                StatusCode::BAD_REQUEST,
                name,
                format!("query parameter `{name}`: `{v}` is not a valid value"),
            )
        }),
    }
}

fn pass_of(text: &str) -> Result<u8, ApiError> {
    match text {
        "1" => Ok(1),
        "2" => Ok(2),
        _ => Err(ApiError::field(
            StatusCode::BAD_REQUEST,
            "pass",
            format!("pass must be 1 or 2, got `{text}`"),
        )),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LoginRequest {
    token: String,
}

fn session_cookie(value: &str, max_age: i64) -> HeaderValue {
    let text =
        format!("{SESSION_COOKIE}={value}; HttpOnly; SameSite=Strict; Path=/; Max-Age={max_age}");
    // Hex secrets and digits only: always a valid header value.
    HeaderValue::from_str(&text).unwrap_or_else(|_| HeaderValue::from_static(""))
}

async fn login(
    State(state): State<Arc<AppState>>,
    ApiJson(req): ApiJson<LoginRequest>,
) -> Result<Response, ApiError> {
    let token = req.token.trim().to_string();
    let annotator = read(&state, move |s| s.authenticate(&token))
        .await??
        .ok_or_else(|| {
            ApiError::new(StatusCode::UNAUTHORIZED, "unknown or disabled access token")
        })?;
    let ttl = state.config.session_ttl_s;
    let id = annotator.id;
    let session = write(&state, move |s| s.create_session(id, ttl)).await??;
    let mut response =
        Json(json!({ "annotator": annotator.name, "csrf": session.csrf })).into_response();
    response
        .headers_mut()
        .insert(header::SET_COOKIE, session_cookie(&session.cookie, ttl));
    Ok(response)
}

async fn logout(
    State(state): State<Arc<AppState>>,
    _auth: Auth,
    request: Request,
) -> Result<Response, ApiError> {
    let (parts, _) = request.into_parts();
    if let Some(value) = cookie(&parts, SESSION_COOKIE).map(str::to_string) {
        write(&state, move |s| s.end_session(&value)).await??;
    }
    let mut response = Json(json!({ "logged_out": true })).into_response();
    response
        .headers_mut()
        .insert(header::SET_COOKIE, session_cookie("", 0));
    Ok(response)
}

async fn session(State(state): State<Arc<AppState>>, auth: Auth) -> Json<serde_json::Value> {
    Json(json!({
        "annotator": auth.annotator.name,
        "csrf": auth.csrf,
        "max_foci": state.config.max_foci,
    }))
}

async fn queue(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, ApiError> {
    let limit = param(&q, "limit", 50usize)?.min(MAX_QUEUE);
    let queue = read(&state, move |s| s.queue(&auth.annotator, limit)).await??;
    Ok(Json(queue).into_response())
}

async fn item(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Path((token, pass)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let pass = pass_of(&pass)?;
    let view = read(&state, move |s| {
        s.check_blind(&auth.annotator, &token, pass)?;
        s.item(&token, pass)
    })
    .await??;
    Ok(Json(view).into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DecisionRequest {
    version: i64,
    action: DecisionAction,
    candidate_id: Option<i64>,
    cell: Option<u32>,
    category: Option<FocusCategory>,
    description: Option<String>,
    #[serde(default)]
    extra_foci: Vec<FocusChoice>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum DecisionAction {
    Accept,
    Reject,
}

fn decision_of(req: DecisionRequest) -> Result<Decision, ApiError> {
    let missing = |field: &'static str| {
        ApiError::field(
            StatusCode::UNPROCESSABLE_ENTITY,
            field,
            format!("field `{field}`: required to accept"),
        )
    };
    Ok(match req.action {
        DecisionAction::Reject => Decision::Reject,
        DecisionAction::Accept => Decision::Accept {
            candidate_id: req.candidate_id,
            cell: req.cell.ok_or_else(|| missing("cell"))?,
            category: req.category.ok_or_else(|| missing("category"))?,
            description: req.description.ok_or_else(|| missing("description"))?,
            extra_foci: req.extra_foci,
        },
    })
}

async fn decision(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Path((token, pass)): Path<(String, String)>,
    ApiJson(req): ApiJson<DecisionRequest>,
) -> Result<Response, ApiError> {
    let pass = pass_of(&pass)?;
    let version = req.version;
    let decision = decision_of(req)?;
    let max_foci = state.config.max_foci;
    let view = write(&state, move |s| {
        s.decide(&auth.annotator, &token, pass, version, decision, max_foci)
    })
    .await??;
    Ok(Json(view).into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct UndoRequest {
    version: i64,
}

async fn undo(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Path((token, pass)): Path<(String, String)>,
    ApiJson(req): ApiJson<UndoRequest>,
) -> Result<Response, ApiError> {
    let pass = pass_of(&pass)?;
    let view = write(&state, move |s| {
        s.undo(&auth.annotator, &token, pass, req.version)
    })
    .await??;
    Ok(Json(view).into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SkipRequest {}

async fn skip(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Path((token, pass)): Path<(String, String)>,
    ApiJson(_): ApiJson<SkipRequest>,
) -> Result<Response, ApiError> {
    let pass = pass_of(&pass)?;
    write(&state, move |s| s.skip(&auth.annotator, &token, pass)).await??;
    Ok(Json(json!({ "skipped": true })).into_response())
}

async fn history(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Path((token, pass)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let pass = pass_of(&pass)?;
    let entries = read(&state, move |s| {
        // An unknown item is 404, not an empty history.
        s.item(&token, pass)?;
        s.check_blind(&auth.annotator, &token, pass)?;
        Ok::<_, ReviewError>(s.item_history(&token, pass)?)
    })
    .await??;
    Ok(Json(entries).into_response())
}

async fn audit(
    State(state): State<Arc<AppState>>,
    auth: Auth,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, ApiError> {
    let after = param(&q, "after", 0i64)?;
    let limit = param(&q, "limit", MAX_AUDIT)?.min(MAX_AUDIT);
    let entries = read(&state, move |s| s.audit_for(&auth.annotator, after, limit)).await??;
    Ok(Json(entries).into_response())
}

/// The split a statistics request is about: `split=`, else navtrain, else the first screened.
pub(super) async fn stats_of(
    state: &Arc<AppState>,
    q: &HashMap<String, String>,
) -> Result<Statistics, ApiError> {
    let asked = q.get("split").cloned();
    let stats = read(state, move |s| {
        let split = match asked {
            Some(split) => split,
            None => {
                let splits = s.splits()?;
                let pick = splits.iter().find(|x| *x == "navtrain").or(splits.first());
                pick.cloned().unwrap_or_else(|| "navtrain".into())
            }
        };
        Statistics::compute(s, &split)
    })
    .await?;
    stats.map_err(|e| match e {
        AnnotateError::UnknownSplit { .. } => {
            ApiError::field(StatusCode::NOT_FOUND, "split", e.to_string())
        }
        other => other.into(),
    })
}

async fn stats(
    State(state): State<Arc<AppState>>,
    _auth: Auth,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, ApiError> {
    Ok(Json(stats_of(&state, &q).await?).into_response())
}

async fn image(
    State(state): State<Arc<AppState>>,
    _auth: Auth,
    Path(token): Path<String>,
) -> Result<Response, ApiError> {
    let Some(file) = state.images.get(&token) else {
        return Err(ApiError::new(StatusCode::NOT_FOUND, "no scene image here"));
    };
    let bytes = tokio::fs::read(&file.path)
        .await
        .map_err(|e| ApiError::from(AnnotateError::io(&file.path, e)))?;
    Ok((
        [
            (header::CONTENT_TYPE, file.mime),
            (header::CACHE_CONTROL, "private, max-age=3600"),
        ],
        bytes,
    )
        .into_response())
}

/// The Content-Security-Policy of every response: nothing but this app's own files.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; \
     connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'";

async fn security_headers(request: Request, next: Next) -> Response {
    let (method, path) = (request.method().clone(), request.uri().path().to_string());
    let started = std::time::Instant::now();
    let mut response = next.run(request).await;
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    if path.starts_with("/api/") {
        h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    }
    tracing::debug!(%method, path, status = response.status().as_u16(), micros = started.elapsed().as_micros() as u64, "request");
    response
}

/// Reads a request's body before any handler sees it: refused with 413 at once when its
/// declared `Content-Length` exceeds the limit (nothing of it is read), with 413 when more
/// arrives than the limit, and with 408 when it takes longer than the body timeout.
async fn bounded_body(
    State(state): State<Arc<AppState>>,
    request: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let limit = state.config.body_limit;
    let too_large = |what: String| {
        ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("the request body {what}; the limit is {limit} bytes"),
        )
    };
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if let Some(n) = declared.filter(|n| *n > limit as u64) {
        return Err(too_large(format!("declares {n} bytes")));
    }
    let (parts, body) = request.into_parts();
    let timeout = state.config.body_timeout;
    let bytes = match tokio::time::timeout(timeout, axum::body::to_bytes(body, limit)).await {
        Err(_) => {
            return Err(ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                format!(
                    "the request body did not arrive within {} s",
                    timeout.as_secs_f64()
                ),
            ))
        }
        Ok(Err(_)) => return Err(too_large("exceeds it".into())),
        Ok(Ok(bytes)) => bytes,
    };
    Ok(next
        .run(Request::from_parts(parts, axum::body::Body::from(bytes)))
        .await)
}

/// The whole app.
pub(super) fn router(state: Arc<AppState>) -> Router {
    let limit = state.config.body_limit;
    Router::new()
        .route("/api/login", post(login))
        .route("/api/logout", post(logout))
        .route("/api/session", get(session))
        .route("/api/queue", get(queue))
        .route("/api/items/{token}/{pass}", get(item))
        .route("/api/items/{token}/{pass}/decision", post(decision))
        .route("/api/items/{token}/{pass}/undo", post(undo))
        .route("/api/items/{token}/{pass}/skip", post(skip))
        .route("/api/items/{token}/{pass}/history", get(history))
        .route("/api/audit", get(audit))
        .route("/api/stats", get(stats))
        .route("/images/{token}", get(image))
        .merge(pages::routes())
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such page") })
        .layer(DefaultBodyLimit::max(limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            bounded_body,
        ))
        .layer(axum::middleware::from_fn(security_headers))
        .with_state(state)
}
