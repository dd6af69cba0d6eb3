//! The dashboard's server in-process: routes and their security headers, the token,
//! the host and origin checks, control refused unless allowed (and published when it
//! is), malformed WebSocket messages answered with an error, unknown routes with 404.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::dashboard::start;
use common::procs::Prefix;
use ergostream::dashboard::{DashboardConfig, Subjects};
use ergostream::ipc::{IpcSettings, StreamSubscriber};
use ergostream_proto::{Control, HandLoad, Topic};
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

const TOKEN: &str = "a-long-enough-test-token";

fn config(subjects: &[u32]) -> DashboardConfig {
    DashboardConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        Subjects {
            listed: subjects.iter().map(|&s| (s, Default::default())).collect(),
            gateway: None,
            every_seen: false,
            default_limits: Default::default(),
        },
    )
}

struct Reply {
    status: u16,
    head: String,
    body: String,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.head.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case(name).then(|| v.trim())
        })
    }
}

/// One HTTP/1.1 request with `Connection: close`; `headers` may replace `Host`.
fn http(addr: SocketAddr, method: &str, path: &str, headers: &[(&str, &str)], body: &str) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut req = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        req += &format!("Host: {addr}\r\n");
    }
    for (k, v) in headers {
        req += &format!("{k}: {v}\r\n");
    }
    req += &format!("Content-Length: {}\r\n\r\n{body}", body.len());
    s.write_all(req.as_bytes()).unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    Reply {
        status,
        head: head.into(),
        body: body.into(),
    }
}

fn get(addr: SocketAddr, path: &str) -> Reply {
    http(addr, "GET", path, &[], "")
}

#[test]
fn pages_and_assets_carry_the_security_headers_and_unknown_routes_get_404() {
    let d = start(Arc::new(Prefix::new("dash_routes")), config(&[3]));
    for (path, kind) in [
        ("/", "text/html"),
        ("/subject/3", "text/html"),
        ("/assets/common.js", "text/javascript"),
        ("/assets/overview.js", "text/javascript"),
        ("/assets/subject.js", "text/javascript"),
        ("/assets/style.css", "text/css"),
        ("/api/subjects", "application/json"),
    ] {
        let r = get(d.addr, path);
        assert_eq!(r.status, 200, "{path}: {}", r.head);
        assert!(r.header("content-type").unwrap().starts_with(kind), "{path}");
        let csp = r.header("content-security-policy").expect("a CSP");
        assert!(
            csp.contains("script-src 'self'") && csp.contains("default-src 'none'"),
            "{csp}"
        );
        assert!(
            r.header("access-control-allow-origin").is_none(),
            "{path}: no CORS"
        );
        assert_eq!(r.header("x-content-type-options"), Some("nosniff"));
    }
    // The pages load nothing from elsewhere.
    for path in ["/", "/subject/3"] {
        let body = get(d.addr, path).body;
        assert!(!body.contains("http://") && !body.contains("https://"), "{path}");
    }
    let r = get(d.addr, "/api/subjects");
    let v: serde_json::Value = serde_json::from_str(&r.body).unwrap();
    assert_eq!(v["tiles"][0]["id"], 3);
    assert_eq!(v["tiles"][0]["state"], "waiting");
    assert_eq!(v["control"], false);

    for path in [
        "/nope",
        "/subject/4",
        "/subject/x",
        "/assets/../Cargo.toml",
        "/api/subjects/3",
    ] {
        let r = get(d.addr, path);
        assert_eq!(r.status, 404, "{path}");
        assert!(r.body.contains("\"error\""), "{path}: {}", r.body);
        assert!(r.header("content-security-policy").is_some());
    }
    assert_eq!(http(d.addr, "POST", "/", &[], "").status, 405);
    assert_eq!(http(d.addr, "DELETE", "/api/subjects", &[], "").status, 405);
}

#[test]
fn a_loopback_dashboard_refuses_other_host_names() {
    let d = start(Arc::new(Prefix::new("dash_host")), config(&[1]));
    assert_eq!(
        http(d.addr, "GET", "/", &[("Host", "localhost:8080")], "").status,
        200
    );
    assert_eq!(
        http(d.addr, "GET", "/", &[("Host", "[::1]:8080")], "").status,
        200
    );
    let r = http(d.addr, "GET", "/", &[("Host", "attacker.example:8080")], "");
    assert_eq!(r.status, 421, "{}", r.head);
    assert_eq!(
        http(d.addr, "GET", "/", &[("Host", "127.0.0.1.attacker.example")], "").status,
        421
    );
}

#[test]
fn a_non_loopback_address_needs_a_token() {
    let mut c = config(&[1]);
    c.listen = "0.0.0.0:8080".parse().unwrap();
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("token"), "{e}");
    c.token = Some("short".into());
    assert!(c.validate().is_err(), "a short token");
    c.token = Some(TOKEN.into());
    c.validate().unwrap();
}

#[test]
fn without_the_token_every_request_gets_401() {
    let mut c = config(&[1]);
    c.token = Some(TOKEN.into());
    let d = start(Arc::new(Prefix::new("dash_token")), c);
    for path in [
        "/",
        "/subject/1",
        "/assets/common.js",
        "/api/subjects",
        "/ws",
        "/nope",
    ] {
        let r = get(d.addr, path);
        assert_eq!(r.status, 401, "{path}");
        assert_eq!(r.header("www-authenticate"), Some("Bearer"));
    }
    let wrong = http(
        d.addr,
        "GET",
        "/",
        &[("Authorization", "Bearer a-long-enough-test-tokex")],
        "",
    );
    assert_eq!(wrong.status, 401);
    assert_eq!(get(d.addr, "/?token=a-long-enough-test-tok").status, 401);
    let bearer = format!("Bearer {TOKEN}");
    assert_eq!(
        http(d.addr, "GET", "/api/subjects", &[("Authorization", &bearer)], "").status,
        200
    );
    // Opening the page with ?token= sets the cookie its scripts and WebSocket carry.
    let r = get(d.addr, &format!("/?token={TOKEN}"));
    assert_eq!(r.status, 200);
    let cookie = r.header("set-cookie").expect("a cookie");
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    let pair = cookie.split(';').next().unwrap();
    assert_eq!(
        http(d.addr, "GET", "/assets/subject.js", &[("Cookie", pair)], "").status,
        200
    );
}

#[test]
fn control_is_refused_unless_allowed() {
    let d = start(Arc::new(Prefix::new("dash_noctl")), config(&[1]));
    let json = [("Content-Type", "application/json")];
    for (path, body) in [
        ("/api/subjects/1/calibrate", "{}"),
        ("/api/subjects/1/hand_load", "{\"kg\": 10}"),
    ] {
        let r = http(d.addr, "POST", path, &json, body);
        assert_eq!(r.status, 403, "{path}: {}", r.body);
        assert!(r.body.contains("--allow-control"), "{}", r.body);
    }
}

#[test]
fn allowed_control_reaches_the_control_and_hand_load_topics() {
    let prefix = Arc::new(Prefix::new("dash_ctl"));
    let mut c = config(&[7]);
    c.allow_control = true;
    let d = start(prefix.clone(), c);
    let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
    let node = settings.node("dashboard-test").unwrap();
    let control = StreamSubscriber::<Control>::new(&node, Topic::Control, 7).unwrap();
    let hand = StreamSubscriber::<HandLoad>::new(&node, Topic::HandLoad, 7).unwrap();
    let json = [("Content-Type", "application/json")];

    let r = http(d.addr, "POST", "/api/subjects/7/calibrate", &json, "{}");
    assert_eq!(r.status, 202, "{}", r.body);
    let r = http(
        d.addr,
        "POST",
        "/api/subjects/7/hand_load",
        &json,
        "{\"kg\": 12.5}",
    );
    assert_eq!(r.status, 202, "{}", r.body);
    let deadline = Instant::now() + Duration::from_secs(10);
    let (mut got_control, mut got_load) = (None, None);
    while (got_control.is_none() || got_load.is_none()) && Instant::now() < deadline {
        if let Some(m) = control.receive().unwrap() {
            got_control = Some(m);
        }
        if let Some(m) = hand.receive().unwrap() {
            got_load = Some(m);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let m = got_control.expect("the calibrate request on the control topic");
    assert_eq!((m.subject_id, m.command), (7, Control::CALIBRATE));
    let m = got_load.expect("the hand load on its topic");
    assert_eq!((m.subject_id, m.kg), (7, 12.5));

    // Bad requests are refused with a reason, not published.
    type Case<'a> = (&'a str, &'a [(&'a str, &'a str)], &'a str, u16);
    let cases: [Case; 7] = [
        ("/api/subjects/7/calibrate", &[], "{}", 415),
        ("/api/subjects/7/hand_load", &json, "{\"kg\": -1}", 422),
        ("/api/subjects/7/hand_load", &json, "{\"kg\": 1e9}", 422),
        ("/api/subjects/7/hand_load", &json, "{\"kg\": \"ten\"}", 400),
        ("/api/subjects/7/hand_load", &json, "not json", 400),
        ("/api/subjects/8/calibrate", &json, "{}", 404),
        (
            "/api/subjects/7/calibrate",
            &[
                ("Content-Type", "application/json"),
                ("Origin", "http://attacker.example"),
            ],
            "{}",
            403,
        ),
    ];
    for (path, headers, body, status) in cases {
        let r = http(d.addr, "POST", path, headers, body);
        assert_eq!(r.status, status, "{path} {headers:?} {body}: {}", r.body);
        assert!(r.body.contains("error"), "{}", r.body);
    }
    std::thread::sleep(Duration::from_millis(100));
    assert!(hand.receive().unwrap().is_none(), "nothing more published");
}

async fn next_json(
    ws: &mut tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
    kind: &str,
) -> serde_json::Value {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let m = tokio::time::timeout_at(deadline, ws.next())
            .await
            .unwrap_or_else(|_| panic!("no `{kind}` message"))
            .expect("the socket stays open")
            .expect("a message");
        if let Message::Text(t) = m {
            let v: serde_json::Value = serde_json::from_str(t.as_str()).expect("JSON");
            if v["type"] == kind {
                return v;
            }
        }
    }
}

#[test]
fn malformed_websocket_messages_get_an_error_and_the_socket_stays_usable() {
    let d = start(Arc::new(Prefix::new("dash_ws")), config(&[2]));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let url = format!("ws://{}/ws", d.addr);
        let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.expect("connects");
        for bad in [
            "not json",
            "{}",
            "{\"view\":\"nothing\"}",
            "{\"view\":\"subject\"}",
            "{\"view\":\"subject\",\"id\":-1}",
            "{\"view\":\"overview\",\"extra\":1}",
            "[1,2,3]",
        ] {
            ws.send(Message::text(bad)).await.unwrap();
            let e = next_json(&mut ws, "error").await;
            assert!(e["message"].as_str().unwrap().contains("expected"), "{bad}: {e}");
        }
        ws.send(Message::binary(vec![0u8, 159, 146, 150])).await.unwrap();
        next_json(&mut ws, "error").await;
        ws.send(Message::text("{\"view\":\"subject\",\"id\":99}"))
            .await
            .unwrap();
        let e = next_json(&mut ws, "error").await;
        assert_eq!(e["message"], "no such subject");
        // Still usable: the overview and a subject page come.
        ws.send(Message::text("{\"view\":\"overview\"}")).await.unwrap();
        next_json(&mut ws, "hello").await;
        let o = next_json(&mut ws, "overview").await;
        assert_eq!(o["tiles"][0]["id"], 2);
        ws.send(Message::text("{\"view\":\"subject\",\"id\":2}"))
            .await
            .unwrap();
        let h = next_json(&mut ws, "hello").await;
        assert!(h["bones"].as_array().unwrap().len() >= 15, "{h}");
        assert_eq!(h["limits"][3]["warning"], 3400.0);
        let s = next_json(&mut ws, "subject").await;
        assert_eq!(s["id"], 2);
        assert_eq!(s["reset"], true);
        assert_eq!(s["figure"].as_array().unwrap().len(), 49);

        // Too large a message closes that socket only.
        ws.send(Message::text("x".repeat(100_000))).await.unwrap();
        let ended = tokio::time::timeout(Duration::from_secs(10), async {
            loop {
                match ws.next().await {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                    Some(Ok(_)) => {}
                }
            }
        })
        .await;
        assert!(ended.is_ok(), "an oversized message ends the socket");

        // A page of another site may not open the stream.
        let mut req = url.clone().into_client_request().unwrap();
        req.headers_mut()
            .insert("Origin", "http://attacker.example".parse().unwrap());
        let refused = tokio_tungstenite::connect_async(req).await;
        assert!(refused.is_err(), "a foreign origin is refused");
    });
    assert_eq!(
        get(d.addr, "/api/subjects").status,
        200,
        "the server still answers"
    );
}
