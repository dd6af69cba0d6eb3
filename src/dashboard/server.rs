//! HTTP and WebSocket routes of the dashboard, and the checks every request passes:
//! the token (when set), the `Host` a loopback dashboard answers to (a page of another
//! site rebound to 127.0.0.1 is refused), the `Origin` of WebSockets and control
//! requests, and the security headers of every response (no CORS headers at all).
//! The checks run as soon as a request's head is in, before any body is read; the
//! first request of a connection that passes them admits the connection (see
//! [`super::connections`]), a refused one closes it.
//!
//! Routes: `GET /` overview page, `GET /subject/{id}` a subject's page, `GET
//! /assets/*` their scripts and style, `GET /api/subjects` the overview as JSON, `GET
//! /ws` updates (the page sends `{"view":"overview"}` or `{"view":"subject","id":N}`),
//! `POST /api/subjects/{id}/calibrate` and `POST /api/subjects/{id}/hand_load` with
//! `{"kg": x}` (only with `--allow-control`). Anything else: 404 with a JSON error.

use std::borrow::Cow;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};

use axum::body::Body;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use tokio::sync::mpsc;

use super::connections::ConnHandle;
use super::push::{tile, Clients, View};
use super::reader::ControlRequest;
use super::state::Hub;
use super::DashboardConfig;
use crate::model::Model;

/// Name of the cookie that carries the token after a page was opened with `?token=`.
pub const TOKEN_COOKIE: &str = "ergostream_token";
/// Largest message a page may send over the WebSocket, bytes.
pub const MAX_WS_MESSAGE: usize = 4096;
/// Heaviest hand load a page may set, kg: the plausibility bound of every entry.
pub use ergostream_proto::plausible::MAX_HAND_LOAD_KG;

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

/// The credentials of an `Authorization` header of the `Bearer` scheme, whose name is
/// case-insensitive (RFC 9110 11.1).
fn bearer(value: &str) -> Option<&str> {
    let value = value.trim_start();
    let at = value.find([' ', '\t'])?;
    let (scheme, credentials) = value.split_at(at);
    scheme.eq_ignore_ascii_case("bearer").then(|| credentials.trim())
}

/// `%XX` escapes decoded (a `+` stays a `+`: a token may hold one); None if malformed.
fn percent_decoded(s: &str) -> Option<Cow<'_, [u8]>> {
    if !s.contains('%') {
        return Some(Cow::Borrowed(s.as_bytes()));
    }
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = b.get(i + 1..i + 3)?;
            let hex = std::str::from_utf8(hex).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    Some(Cow::Owned(out))
}

/// The token a request carries: `Authorization: Bearer`, the cookie, or `?token=`.
fn tokens(req: &Request) -> impl Iterator<Item = Cow<'_, [u8]>> {
    let headers = req.headers();
    let bearer = headers
        .get_all(header::AUTHORIZATION)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .filter_map(bearer)
        .map(|t| Cow::Borrowed(t.as_bytes()));
    let cookies = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|c| c.trim().strip_prefix(TOKEN_COOKIE)?.strip_prefix('='))
        .map(|t| Cow::Borrowed(t.as_bytes()));
    let query = req
        .uri()
        .query()
        .into_iter()
        .flat_map(|q| q.split('&'))
        .filter_map(|p| p.strip_prefix("token="))
        .filter_map(percent_decoded);
    bearer.chain(cookies).chain(query)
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

/// A refusal by the checks: the connection closes after it (a connection that has
/// not passed them stays waiting, and is closed after its deadline anyway).
fn refused(mut r: Response) -> Response {
    r.headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    secure(r)
}

async fn guard(State(st): State<AppState>, req: Request, next: Next) -> Response {
    if let Some(r) = check(&st, &req) {
        return refused(r);
    }
    // Passed: the connection is admitted (kept when room is made) while the request
    // runs and after; a WebSocket it turns into has no deadline.
    let mut busy = match req.extensions().get::<ConnectInfo<ConnHandle>>() {
        Some(ConnectInfo(conn)) => match conn.admit() {
            Some(b) => Some(b),
            None => {
                return refused(error(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "this connection was closed to make room: connect again",
                ))
            }
        },
        None => None,
    };
    // A page opened with `?token=`: its scripts and WebSocket carry the cookie.
    let set_cookie = st.config.token.is_some() && req.uri().query().is_some_and(|q| q.contains("token="));
    let mut r = next.run(req).await;
    if let Some(b) = busy.as_mut() {
        if r.status() == StatusCode::SWITCHING_PROTOCOLS {
            b.upgraded();
        }
    }
    drop(busy);
    if let (true, Some(token)) = (set_cookie, &st.config.token) {
        // The token's characters (super::TOKEN_CHARACTERS) are those of a cookie value.
        if let Ok(v) = HeaderValue::from_str(&format!(
            "{TOKEN_COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
        )) {
            r.headers_mut().insert(header::SET_COOKIE, v);
        }
    }
    secure(r)
}

/// The host and token checks; the refusal if one fails.
fn check(st: &AppState, req: &Request) -> Option<Response> {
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
            return Some(error(
                StatusCode::MISDIRECTED_REQUEST,
                "a loopback dashboard answers only to localhost, 127.0.0.1 or [::1]",
            ));
        }
    }
    if let Some(token) = &st.config.token {
        let ok = tokens(req).any(|t| same(&t, token.as_bytes()));
        if !ok {
            let mut r = error(
                StatusCode::UNAUTHORIZED,
                "a valid token is required (Authorization: Bearer, or open the page once with ?token=)",
            );
            r.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            return Some(r);
        }
    }
    None
}

async fn subject_page(State(st): State<AppState>, Path(id): Path<String>) -> Response {
    match id.parse::<u32>() {
        Ok(id) if st.hub.lock().unwrap_or_else(|e| e.into_inner()).get(id).is_some() => html(SUBJECT_HTML),
        _ => error(StatusCode::NOT_FOUND, "no such subject"),
    }
}

async fn subjects(State(st): State<AppState>) -> Response {
    let now = crate::support::clock::monotonic_ns();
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
        Ok(b) if ergostream_proto::plausible::check_hand_load(b.kg).is_ok() => {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearer_scheme_is_case_insensitive() {
        for v in ["Bearer abc", "bearer abc", "BEARER  abc ", "\tbEaReR\tabc"] {
            assert_eq!(bearer(v), Some("abc"), "{v:?}");
        }
        for v in ["Basic abc", "Bearerabc", "Bearer", ""] {
            assert_eq!(bearer(v), None, "{v:?}");
        }
    }

    #[test]
    fn query_tokens_are_percent_decoded_and_plus_stays() {
        assert_eq!(percent_decoded("a+b/c=").as_deref(), Some(&b"a+b/c="[..]));
        assert_eq!(percent_decoded("a%2Bb%2fc%3D").as_deref(), Some(&b"a+b/c="[..]));
        assert_eq!(percent_decoded("a%2"), None);
        assert_eq!(percent_decoded("a%zz"), None);
    }
}
