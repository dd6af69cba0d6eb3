//! HTTP and WebSocket routes of the dashboard, and the checks every request passes:
//! the token (when set), the `Host` a loopback dashboard answers to (a page of another
//! site rebound to 127.0.0.1 is refused), the `Origin` of WebSockets and control
//! requests, and the security headers of every response (no CORS headers at all).
//!
//! Routes: `GET /` overview page, `GET /subject/{id}` a subject's page, `GET
//! /assets/*` their scripts and style, `GET /api/subjects` the overview as JSON, `GET
//! /ws` updates (the page sends `{"view":"overview"}` or `{"view":"subject","id":N}`),
//! `POST /api/subjects/{id}/calibrate` and `POST /api/subjects/{id}/hand_load` with
//! `{"kg": x}` (only with `--allow-control`). Anything else: 404 with a JSON error.

use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};

use axum::body::Body;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use tokio::sync::mpsc;

use super::push::{tile, Clients, View};
use super::reader::ControlRequest;
use super::state::Hub;
use super::DashboardConfig;
use crate::model::Model;

/// Name of the cookie that carries the token after a page was opened with `?token=`.
pub const TOKEN_COOKIE: &str = "ergostream_token";
/// Largest message a page may send over the WebSocket, bytes.
pub const MAX_WS_MESSAGE: usize = 4096;
/// Heaviest hand load a page may set, kg.
pub const MAX_HAND_LOAD_KG: f64 = 100.0;

/// Scripts, styles and connections from this origin only; nothing inline, no frames.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
                       connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

const OVERVIEW_HTML: &str = include_str!("web/overview.html");
const SUBJECT_HTML: &str = include_str!("web/subject.html");
const COMMON_JS: &str = include_str!("web/common.js");
const OVERVIEW_JS: &str = include_str!("web/overview.js");
const SUBJECT_JS: &str = include_str!("web/subject.js");
const STYLE_CSS: &str = include_str!("web/style.css");

#[derive(Clone)]
pub struct AppState {
    pub config: Arc<DashboardConfig>,
    pub hub: Arc<Mutex<Hub>>,
    pub clients: Arc<Clients>,
    pub model: Arc<Model>,
    pub controls: Arc<Mutex<Sender<ControlRequest>>>,
    /// Turns true when the dashboard stops: open WebSockets close.
    pub closing: tokio::sync::watch::Receiver<bool>,
}

pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(|| async { html(OVERVIEW_HTML) }))
        .route("/subject/{id}", get(subject_page))
        .route(
            "/assets/common.js",
            get(|| async { asset(COMMON_JS, "text/javascript") }),
        )
        .route(
            "/assets/overview.js",
            get(|| async { asset(OVERVIEW_JS, "text/javascript") }),
        )
        .route(
            "/assets/subject.js",
            get(|| async { asset(SUBJECT_JS, "text/javascript") }),
        )
        .route(
            "/assets/style.css",
            get(|| async { asset(STYLE_CSS, "text/css") }),
        )
        .route("/api/subjects", get(subjects))
        .route("/api/subjects/{id}/calibrate", post(calibrate))
        .route("/api/subjects/{id}/hand_load", post(hand_load))
        .route("/ws", get(ws))
        .fallback(|| async { error(StatusCode::NOT_FOUND, "no such page") })
        .layer(middleware::from_fn_with_state(state.clone(), guard))
        .with_state(state)
}

fn error(status: StatusCode, message: &str) -> Response {
    (status, Json(serde_json::json!({ "error": message }))).into_response()
}

fn html(body: &'static str) -> Response {
    asset(body, "text/html; charset=utf-8")
}

fn asset(body: &'static str, kind: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(kind)),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
        ],
        body,
    )
        .into_response()
}

/// Equal strings, in time independent of where they differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The token a request carries: `Authorization: Bearer`, the cookie, or `?token=`.
fn tokens(req: &Request) -> impl Iterator<Item = &str> {
    let headers = req.headers();
    let bearer = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    let cookies = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|c| c.trim().strip_prefix(TOKEN_COOKIE)?.strip_prefix('='));
    let query = req
        .uri()
        .query()
        .into_iter()
        .flat_map(|q| q.split('&'))
        .filter_map(|p| p.strip_prefix("token="));
    bearer.into_iter().chain(cookies).chain(query)
}

/// The host part of a `Host` header (`[::1]:8080` → `[::1]`).
fn host_name(host: &str) -> &str {
    if host.starts_with('[') {
        host.split_inclusive(']').next().unwrap_or(host)
    } else {
        host.split(':').next().unwrap_or(host)
    }
}

/// Whether the `Origin` (if any) is this dashboard as the browser reached it.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else {
        return true;
    };
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .is_some_and(|o| o == host)
}

fn secure(mut r: Response) -> Response {
    let h = r.headers_mut();
    h.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CSP));
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    r
}

async fn guard(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let loopback = st.config.listen.ip().is_loopback();
    if loopback {
        let host = req
            .headers()
            .get(header::HOST)
            .and_then(|v| v.to_str().ok())
            .map(host_name);
        let local = matches!(host, Some("localhost" | "127.0.0.1" | "[::1]"))
            || host.is_some_and(|h| h.parse::<std::net::Ipv4Addr>().is_ok_and(|ip| ip.is_loopback()));
        if !local {
            return secure(error(
                StatusCode::MISDIRECTED_REQUEST,
                "a loopback dashboard answers only to localhost, 127.0.0.1 or [::1]",
            ));
        }
    }
    let mut set_cookie = false;
    if let Some(token) = &st.config.token {
        let ok = tokens(&req).any(|t| same(t.as_bytes(), token.as_bytes()));
        if !ok {
            let mut r = error(StatusCode::UNAUTHORIZED, "a token is required");
            r.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            return secure(r);
        }
        // A page opened with `?token=`: its scripts and WebSocket carry the cookie.
        set_cookie = req.uri().query().is_some_and(|q| q.contains("token="));
    }
    let mut r = next.run(req).await;
    if let (true, Some(token)) = (set_cookie, &st.config.token) {
        if let Ok(v) = HeaderValue::from_str(&format!(
            "{TOKEN_COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
        )) {
            r.headers_mut().insert(header::SET_COOKIE, v);
        }
    }
    secure(r)
}

async fn subject_page(State(st): State<AppState>, Path(id): Path<String>) -> Response {
    match id.parse::<u32>() {
        Ok(id) if st.hub.lock().unwrap_or_else(|e| e.into_inner()).get(id).is_some() => html(SUBJECT_HTML),
        _ => error(StatusCode::NOT_FOUND, "no such subject"),
    }
}

async fn subjects(State(st): State<AppState>) -> Response {
    let now = crate::clock::monotonic_ns();
    let hub = st.hub.lock().unwrap_or_else(|e| e.into_inner());
    let tiles: Vec<_> = hub.subjects.iter().map(|s| tile(s, now)).collect();
    Json(serde_json::json!({ "control": st.config.allow_control, "tiles": tiles })).into_response()
}

/// Checks of a control request; the subject it names.
fn control_allowed(st: &AppState, headers: &HeaderMap, id: &str) -> Result<u32, Response> {
    if !st.config.allow_control {
        return Err(error(
            StatusCode::FORBIDDEN,
            "control is disabled: the dashboard was started without --allow-control",
        ));
    }
    if !same_origin(headers) {
        return Err(error(
            StatusCode::FORBIDDEN,
            "control requests come from this dashboard's pages only",
        ));
    }
    let known = id
        .parse::<u32>()
        .ok()
        .filter(|&id| st.hub.lock().unwrap_or_else(|e| e.into_inner()).get(id).is_some());
    known.ok_or_else(|| error(StatusCode::NOT_FOUND, "no such subject"))
}

fn send_control(st: &AppState, r: ControlRequest) -> Response {
    let sent = st.controls.lock().unwrap_or_else(|e| e.into_inner()).send(r);
    match sent {
        Ok(()) => (StatusCode::ACCEPTED, Json(serde_json::json!({ "sent": true }))).into_response(),
        Err(_) => error(StatusCode::SERVICE_UNAVAILABLE, "the dashboard is stopping"),
    }
}

async fn calibrate(State(st): State<AppState>, headers: HeaderMap, Path(id): Path<String>) -> Response {
    // A JSON content type: a cross-site form cannot send one without a preflight,
    // which this server never grants.
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    match control_allowed(&st, &headers, &id) {
        Err(r) => r,
        Ok(_) if !json => error(StatusCode::UNSUPPORTED_MEDIA_TYPE, "expected application/json"),
        Ok(subject) => send_control(&st, ControlRequest::Calibrate { subject }),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HandLoadBody {
    kg: f64,
}

async fn hand_load(
    State(st): State<AppState>,
    headers: HeaderMap,
    Path(id): Path<String>,
    body: Body,
) -> Response {
    let subject = match control_allowed(&st, &headers, &id) {
        Ok(s) => s,
        Err(r) => return r,
    };
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !json {
        return error(StatusCode::UNSUPPORTED_MEDIA_TYPE, "expected application/json");
    }
    let Ok(bytes) = axum::body::to_bytes(body, 1024).await else {
        return error(StatusCode::PAYLOAD_TOO_LARGE, "body too large");
    };
    match serde_json::from_slice::<HandLoadBody>(&bytes) {
        Ok(b) if b.kg.is_finite() && (0.0..=MAX_HAND_LOAD_KG).contains(&b.kg) => {
            send_control(&st, ControlRequest::HandLoad { subject, kg: b.kg })
        }
        Ok(_) => error(
            StatusCode::UNPROCESSABLE_ENTITY,
            &format!("kg: a mass from 0 to {MAX_HAND_LOAD_KG} kg"),
        ),
        Err(e) => error(
            StatusCode::BAD_REQUEST,
            &format!("expected {{\"kg\": number}}: {e}"),
        ),
    }
}

async fn ws(State(st): State<AppState>, headers: HeaderMap, upgrade: WebSocketUpgrade) -> Response {
    // Browsers send the Origin of the page opening a WebSocket, and no CORS rule
    // applies to WebSockets: a page of another site must not read the stream.
    if !same_origin(&headers) {
        return error(
            StatusCode::FORBIDDEN,
            "WebSockets from this dashboard's pages only",
        );
    }
    upgrade
        .max_message_size(MAX_WS_MESSAGE)
        .max_frame_size(MAX_WS_MESSAGE)
        .on_upgrade(move |socket| session(st, socket))
}

/// What a page asks for over the WebSocket.
#[derive(Debug, Deserialize)]
#[serde(tag = "view", rename_all = "snake_case", deny_unknown_fields)]
enum Ask {
    Overview {},
    Subject { id: u32 },
}

fn ws_error(message: &str) -> Utf8Bytes {
    Utf8Bytes::from(serde_json::json!({ "type": "error", "message": message }).to_string())
}

/// The page's description: what it may do and how to draw the figure.
fn hello(st: &AppState, view: &Ask) -> Utf8Bytes {
    let bones: Vec<[usize; 2]> = st
        .model
        .links
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(_, l)| !l.at_parent_origin)
        .map(|(i, l)| [l.parent, i])
        .collect();
    let frame_of = |joint: &str| {
        st.model
            .joints
            .iter()
            .find(|j| j.name == joint)
            .and_then(|j| j.frames.first().copied())
    };
    let limits = match view {
        Ask::Subject { id } => st
            .hub
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(*id)
            .map(|s| {
                crate::pipeline::monitor::Quantity::L5S1
                    .map(|q| super::push::LevelsOut::from(s.limits.levels(q)))
                    .to_vec()
            }),
        Ask::Overview {} => None,
    };
    Utf8Bytes::from(
        serde_json::json!({
            "type": "hello",
            "control": st.config.allow_control,
            "history_s": super::state::HISTORY_S,
            "bones": bones,
            "marks": { "hip": frame_of("right_hip"), "knee": frame_of("right_knee"), "neck": frame_of("neck") },
            "limits": limits,
        })
        .to_string(),
    )
}

async fn session(st: AppState, mut socket: WebSocket) {
    let (tx, mut rx) = mpsc::channel::<Utf8Bytes>(st.config.client_queue);
    let id = st.clients.add(tx.clone());
    let mut closing = st.closing.clone();
    loop {
        tokio::select! {
            out = rx.recv() => match out {
                // A browser that stops reading blocks only this send (its queue then
                // fills and its updates are dropped); stopping the dashboard ends it.
                Some(m) => tokio::select! {
                    sent = socket.send(Message::Text(m)) => if sent.is_err() { break },
                    _ = closing.changed() => break,
                },
                None => break,
            },
            inc = socket.recv() => match inc {
                Some(Ok(Message::Text(t))) => match serde_json::from_str::<Ask>(t.as_str()) {
                    Ok(ask) => {
                        let view = match ask {
                            Ask::Overview {} => Some(View::Overview),
                            Ask::Subject { id } if st.hub.lock().unwrap_or_else(|e| e.into_inner()).get(id).is_some() => {
                                Some(View::Subject(id))
                            }
                            Ask::Subject { .. } => None,
                        };
                        match view {
                            Some(v) => {
                                let _ = tx.try_send(hello(&st, &ask));
                                st.clients.set_view(id, v);
                            }
                            None => { let _ = tx.try_send(ws_error("no such subject")); }
                        }
                    }
                    Err(e) => {
                        let _ = tx.try_send(ws_error(&format!(
                            "expected {{\"view\":\"overview\"}} or {{\"view\":\"subject\",\"id\":N}}: {e}"
                        )));
                    }
                },
                Some(Ok(Message::Binary(_))) => {
                    let _ = tx.try_send(ws_error("binary messages are not understood"));
                }
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                Some(Ok(_)) => {}
            },
            _ = closing.changed() => break,
        }
    }
    st.clients.remove(id);
    let _ = socket.send(Message::Close(None)).await;
}
