//! The bridge's TOML configuration and the Zenoh configuration made from it.
//!
//! ```toml
//! site = "plant-a"                 # keys: ergostream/<site>/<subject>/<topic>/<sender>
//! mode = "peer"                    # Zenoh mode: peer, client or router
//! listen = ["tcp/10.0.0.1:7447"]   # Zenoh endpoints to listen on ...
//! connect = ["tcp/10.0.0.2:7447"]  # ... and to connect to (retried until they answer)
//! export = ["imu"]                 # topics taken from the local services to Zenoh
//! import = ["control", "hand_load"] # topics taken from Zenoh to the local services
//! gateway = "floor1"               # local services: this gateway's (else `subjects`')
//! subjects = []                    # per-subject services of these subjects; with a
//!                                  # gateway, only these subjects (empty: all)
//! zenoh_config = "zenoh.json5"     # Zenoh's own configuration, passed through
//! scouting = false                 # Zenoh's multicast and gossip scouting (needs
//!                                  # [auth] user and password)
//!
//! [auth]                           # Zenoh user/password authentication
//! user = "floor1"                  # this bridge's name towards its peers (and in its keys)
//! password_file = "floor1.password"
//! users_file = "users.txt"         # `user:password` lines: the peers accepted
//!
//! [tls]                            # Zenoh TLS with mutual certificates
//! root_ca = "ca.pem"
//! certificate = "floor1.pem"       # its common name: this bridge's name without [auth] user
//! private_key = "floor1.key"
//!
//! [[peers]]                        # who may publish what to this bridge (one per peer)
//! user = "floor2"                  # a user of users_file, or `common_name = "floor2"`
//!                                  # (a TLS peer's certificate)
//! subjects = [11, 12, "13-20"]     # subject ids and ranges it may publish
//! topics = ["loads", "alerts"]     # of these topics (default: every imported topic)
//! ```
//!
//! Authentication: peers connecting to this bridge are authenticated by the users file
//! (at least one `user:password` line) or mutual TLS; this bridge authenticates itself
//! to the peers it connects to by `[auth] user` and password or TLS. Every listen or
//! connect endpoint off the loopback needs the matching authentication (with `[tls]`
//! alone, a `tls/` endpoint), and scouting needs `[auth] user` and password; otherwise
//! the configuration is refused. Scouting is off unless `scouting = true`, whatever
//! `zenoh_config` says.
//!
//! `[[peers]]` binds subjects to identities ([`super::trust`]): a frame is taken only
//! if its sender may publish its subject and topic.

use std::net::IpAddr;
use std::path::{Path, PathBuf};

use ergostream_proto::{is_gateway_name, Topic};
use serde::Deserialize;

use super::trust::{self, Grants, PeerGrant, ProvenBy};

/// Reconnection to a `connect` endpoint that went away: first retry after this, ms,
/// doubling up to [`RETRY_MAX_MS`] (Zenoh's own default is 1 s up to 4 s: frames sent
/// while a restarted peer waits for the retry would be lost).
pub const RETRY_INIT_MS: u64 = 100;
pub const RETRY_MAX_MS: u64 = 500;

/// The configuration file as written.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ZenohBridgeFile {
    pub site: String,
    #[serde(default)]
    pub mode: Option<String>,
    #[serde(default)]
    pub listen: Option<Vec<String>>,
    #[serde(default)]
    pub connect: Option<Vec<String>>,
    #[serde(default)]
    pub export: Vec<String>,
    #[serde(default)]
    pub import: Vec<String>,
    #[serde(default)]
    pub gateway: Option<String>,
    #[serde(default)]
    pub subjects: Vec<u32>,
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    #[serde(default)]
    pub scouting: bool,
    #[serde(default)]
    pub auth: Option<AuthFile>,
    #[serde(default)]
    pub tls: Option<TlsFile>,
    #[serde(default)]
    pub peers: Vec<PeerFile>,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AuthFile {
    pub user: Option<String>,
    pub password: Option<String>,
    pub password_file: Option<PathBuf>,
    pub users_file: Option<PathBuf>,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TlsFile {
    pub root_ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

/// One `[[peers]]` entry as written.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PeerFile {
    #[serde(default)]
    pub user: Option<String>,
    #[serde(default)]
    pub common_name: Option<String>,
    /// Subject ids (integers) and ranges (`"11-20"`).
    #[serde(default)]
    pub subjects: Vec<toml::Value>,
    #[serde(default)]
    pub topics: Option<Vec<String>>,
}

/// Where the local side of the bridge reads and writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Local {
    /// A gateway's services; `subjects` empty: every subject.
    Gateway { name: String, subjects: Vec<u32> },
    /// The per-subject services of these subjects.
    Subjects(Vec<u32>),
}

impl Local {
    /// Whether frames of `subject` cross the bridge.
    pub fn carries(&self, subject: u32) -> bool {
        match self {
            Local::Gateway { subjects, .. } => subjects.is_empty() || subjects.contains(&subject),
            Local::Subjects(s) => s.contains(&subject),
        }
    }
}

/// The checked configuration.
#[derive(Debug, Clone)]
pub struct ZenohBridgeConfig {
    pub site: String,
    pub export: Vec<Topic>,
    pub import: Vec<Topic>,
    pub local: Local,
    /// Whether peers connecting here must authenticate (a users file with at least one
    /// user, or mutual TLS).
    pub authenticated: bool,
    /// The users of the users file (empty without one).
    pub users: Vec<String>,
    /// Whether this bridge authenticates itself with a user and password.
    pub credentials: bool,
    /// Whether TLS is configured.
    pub tls: bool,
    /// This bridge's name towards its peers: its `[auth] user`, else its certificate's
    /// common name; the last chunk of the keys it puts on.
    pub identity: Option<String>,
    /// Who may publish which subjects and topics here (`None`: anyone).
    pub grants: Option<Grants>,
    /// Whether Zenoh's scouting (multicast, gossip) is left as Zenoh's configuration says.
    pub scouting: bool,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Things to tell at the start (the configuration was taken, but something in it
    /// deserves a look).
    pub notes: Vec<String>,
    pub zenoh: ::zenoh::Config,
}

/// Why the configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ZenohConfigError {
    #[error("{file}")]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}")]
    Parse {
        file: PathBuf,
        #[source]
        source: toml::de::Error,
    },
    #[error("site `{0}`: give 1 to 64 ASCII letters, digits, `-` or `_`")]
    Site(String),
    #[error("gateway `{0}`: give 1 to 64 ASCII letters, digits, `-` or `_`")]
    Gateway(String),
    #[error("topic `{0}`: not a topic (imu, truth, joints, loads, alerts, cumulative, hand_load, control, scores, lifts)")]
    Topic(String),
    #[error("topic `{0}` is both exported and imported: its frames would come back")]
    BothWays(&'static str),
    #[error("nothing to forward: give `export` or `import` topics")]
    NoTopics,
    #[error("no local services: give `gateway` or `subjects`")]
    NoLocal,
    #[error("mode `{0}`: give peer, client or router")]
    Mode(String),
    #[error("[auth]: {0}")]
    Auth(String),
    #[error("{what} {file} is empty")]
    Empty { what: &'static str, file: PathBuf },
    #[error("users file {file}: {message}")]
    UsersFile { file: PathBuf, message: String },
    #[error(
        "{field} `{value}`: a peer's name is 1 to 64 ASCII letters, digits, `.`, `-` or `_` \
         (it is the last chunk of the keys the peer puts on)"
    )]
    Name { field: &'static str, value: String },
    #[error("[tls] certificate {file}: {message}")]
    Certificate { file: PathBuf, message: String },
    #[error(
        "listen endpoint `{0}` is off the loopback and peers are not authenticated: \
         configure [auth] with a users_file or [tls] (see deploy/README.md), or listen on 127.0.0.1"
    )]
    Unauthenticated(String),
    #[error(
        "listen endpoint `{0}`: with [tls] and no [auth] users_file, listen off the loopback on tls/ only"
    )]
    PlainWithTls(String),
    #[error(
        "connect endpoint `{0}` is off the loopback and this bridge does not authenticate: \
         configure [auth] user and password or [tls] (with a tls/ endpoint), or connect to 127.0.0.1"
    )]
    ConnectUnauthenticated(String),
    #[error("connect endpoint `{0}`: with [tls] and no [auth] user and password, connect off the loopback on tls/ only")]
    PlainConnectWithTls(String),
    #[error("scouting = true: {0}")]
    Scouting(String),
    #[error("[[peers]] {index} ({name}): {message}")]
    Peer {
        index: usize,
        name: String,
        message: String,
    },
    #[error("Zenoh configuration {file}: {message}")]
    ZenohFile { file: PathBuf, message: String },
    #[error("Zenoh configuration `{key}`: {message}")]
    ZenohKey { key: String, message: String },
}

fn read(file: &Path) -> Result<String, ZenohConfigError> {
    std::fs::read_to_string(file).map_err(|source| ZenohConfigError::Read {
        file: file.into(),
        source,
    })
}

fn topics(names: &[String]) -> Result<Vec<Topic>, ZenohConfigError> {
    names
        .iter()
        .map(|n| Topic::parse(n.trim()).ok_or_else(|| ZenohConfigError::Topic(n.clone())))
        .collect()
}

/// Whether a Zenoh endpoint (`tcp/127.0.0.1:7447`, `tls/localhost:7447#...`) names a
/// loopback address.
pub fn is_loopback(endpoint: &str) -> bool {
    let address = endpoint
        .split_once('/')
        .map_or(endpoint, |(_, a)| a)
        .split(['#', '?'])
        .next()
        .unwrap_or("");
    let host = match address.rsplit_once(':') {
        Some((h, _)) => h,
        None => address,
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

fn json_strings(list: &[String]) -> String {
    serde_json::to_string(list).unwrap_or_else(|_| "[]".into())
}

fn insert(config: &mut ::zenoh::Config, key: &str, value: &str) -> Result<(), ZenohConfigError> {
    config
        .insert_json5(key, value)
        .map_err(|e| ZenohConfigError::ZenohKey {
            key: key.into(),
            message: e.to_string(),
        })
}

/// A key of the Zenoh configuration as JSON (`null` when unset).
fn json_of(config: &::zenoh::Config, key: &str) -> serde_json::Value {
    config
        .get_json(key)
        .ok()
        .and_then(|j| serde_json::from_str(&j).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// Every endpoint string under `key` of the Zenoh configuration (a list, or a list per
/// mode).
fn endpoints(config: &::zenoh::Config, key: &str) -> Vec<String> {
    fn strings(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) => out.push(s.clone()),
            serde_json::Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
            serde_json::Value::Object(o) => o.values().for_each(|x| strings(x, out)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    strings(&json_of(config, key), &mut out);
    out
}

/// Paths in the file are relative to the file's folder.
fn beside(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.into()
    } else {
        base.join(p)
    }
}

/// The users of a users file, as Zenoh reads it (one `user:password` a line, blanks
/// trimmed, empty lines skipped); refused if it names nobody (Zenoh would then check
/// no one), or a line is not `user:password`. Errors name the line, never a password.
pub fn read_users(file: &Path) -> Result<Vec<String>, ZenohConfigError> {
    let text = read(file)?;
    let err = |message: String| ZenohConfigError::UsersFile {
        file: file.into(),
        message,
    };
    let mut users: Vec<String> = Vec::new();
    for (n, line) in text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())) {
        if line.is_empty() {
            continue;
        }
        let Some((user, password)) = line.split_once(':') else {
            return Err(err(format!("line {n}: not `user:password`")));
        };
        let user = user.trim();
        if user.is_empty() {
            return Err(err(format!("line {n}: empty user")));
        }
        if password.trim().is_empty() {
            return Err(err(format!("line {n}: user `{user}` has an empty password")));
        }
        if users.iter().any(|u| u == user) {
            return Err(err(format!("line {n}: user `{user}` given twice")));
        }
        users.push(user.to_string());
    }
    if users.is_empty() {
        return Err(err(
            "names no peer (no `user:password` line): no peer could authenticate, and Zenoh \
             would check no one"
                .into(),
        ));
    }
    Ok(users)
}

/// Subject ids and `"a-b"` ranges of a `[[peers]]` entry, as sorted ranges (those that
/// touch merged).
fn subject_ranges(values: &[toml::Value]) -> Result<Vec<(u32, u32)>, String> {
    let id = |text: &str| text.trim().parse::<u32>().ok();
    let mut ranges = values
        .iter()
        .map(|v| match v {
            toml::Value::Integer(i) => u32::try_from(*i)
                .map(|s| (s, s))
                .map_err(|_| format!("subjects: `{i}` is not a subject id (0 to {})", u32::MAX)),
            toml::Value::String(s) => match s.split_once('-').map(|(a, b)| (id(a), id(b))) {
                Some((Some(a), Some(b))) if a <= b => Ok((a, b)),
                _ => Err(format!(
                    "subjects: `\"{s}\"` is not a range `\"first-last\"` of subject ids"
                )),
            },
            other => Err(format!(
                "subjects: `{other}`: give subject ids or ranges `\"11-20\"`"
            )),
        })
        .collect::<Result<Vec<_>, String>>()?;
    ranges.sort_unstable();
    let mut merged: Vec<(u32, u32)> = Vec::with_capacity(ranges.len());
    for (a, b) in ranges {
        match merged.last_mut() {
            Some(last) if a <= last.1.saturating_add(1) => last.1 = last.1.max(b),
            _ => merged.push((a, b)),
        }
    }
    Ok(merged)
}

/// The `[[peers]]` entries, checked against the bridge's imports, users and TLS.
fn grants(
    entries: &[PeerFile],
    import: &[Topic],
    users_file: Option<(&Path, &[String])>,
    tls: bool,
) -> Result<Grants, ZenohConfigError> {
    let mut out = Grants::default();
    for (i, e) in entries.iter().enumerate() {
        let shown = e.user.as_deref().or(e.common_name.as_deref()).unwrap_or("?");
        let err = |message: String| ZenohConfigError::Peer {
            index: i + 1,
            name: shown.to_string(),
            message,
        };
        let (name, by) = match (&e.user, &e.common_name) {
            (Some(u), None) => (u.clone(), ProvenBy::User),
            (None, Some(c)) => (c.clone(), ProvenBy::CommonName),
            _ => return Err(err("give either `user` or `common_name`".into())),
        };
        let field = match by {
            ProvenBy::User => "user",
            ProvenBy::CommonName => "common_name",
        };
        if !trust::is_peer_name(&name) {
            return Err(err(format!(
                "{field} `{name}`: a peer's name is 1 to 64 ASCII letters, digits, `.`, `-` or `_`"
            )));
        }
        match by {
            ProvenBy::User => match users_file {
                None => {
                    return Err(err(format!(
                        "user `{name}`: only a users file ([auth] users_file) proves a peer's user"
                    )))
                }
                Some((file, users)) if !users.contains(&name) => {
                    return Err(err(format!(
                        "user `{name}` is not in the users file {}",
                        file.display()
                    )))
                }
                Some(_) => {}
            },
            ProvenBy::CommonName => {
                if !tls {
                    return Err(err(format!(
                        "common_name `{name}`: only [tls] proves a peer's certificate"
                    )));
                }
                if let Some((file, _)) = users_file.filter(|(_, u)| u.contains(&name)) {
                    return Err(err(format!(
                        "common_name `{name}` is also a user of the users file {}: one name, one peer",
                        file.display()
                    )));
                }
            }
        }
        if out.peer(&name).is_some() {
            return Err(err(format!("`{name}` is given twice")));
        }
        if e.subjects.is_empty() {
            return Err(err("subjects: give the subject ids it may publish".into()));
        }
        let subjects = subject_ranges(&e.subjects).map_err(err)?;
        let topics = match &e.topics {
            None => import.to_vec(),
            Some(t) => {
                let t = topics(t).map_err(|e| err(format!("topics: {e}")))?;
                if let Some(x) = t.iter().find(|x| !import.contains(x)) {
                    return Err(err(format!(
                        "topics: `{}` is not imported by this bridge",
                        x.name()
                    )));
                }
                if t.is_empty() {
                    return Err(err("topics: empty (leave it out for every imported topic)".into()));
                }
                t
            }
        };
        for other in &out.peers {
            for t in topics.iter().filter(|t| other.topics.contains(t)) {
                for &(a, b) in &subjects {
                    if let Some(&(c, _)) = other.subjects.iter().find(|&&(c, d)| a <= d && c <= b) {
                        return Err(err(format!(
                            "subject {} of {} is granted to `{}` too: each subject of a topic has one publisher",
                            a.max(c),
                            t.name(),
                            other.name
                        )));
                    }
                }
            }
        }
        out.peers.push(PeerGrant {
            name,
            by,
            subjects,
            topics,
        });
    }
    Ok(out)
}

impl ZenohBridgeConfig {
    pub fn load(file: &Path) -> Result<Self, ZenohConfigError> {
        let text = read(file)?;
        let parsed: ZenohBridgeFile = toml::from_str(&text).map_err(|source| ZenohConfigError::Parse {
            file: file.into(),
            source,
        })?;
        let base = file.parent().unwrap_or(Path::new("."));
        Self::from_file(parsed, base)
    }

    /// Checks `f`; relative paths in it are taken from `base`.
    pub fn from_file(f: ZenohBridgeFile, base: &Path) -> Result<Self, ZenohConfigError> {
        if !is_gateway_name(&f.site) {
            return Err(ZenohConfigError::Site(f.site));
        }
        let (export, import) = (topics(&f.export)?, topics(&f.import)?);
        if export.is_empty() && import.is_empty() {
            return Err(ZenohConfigError::NoTopics);
        }
        if let Some(t) = export.iter().find(|t| import.contains(t)) {
            return Err(ZenohConfigError::BothWays(t.name()));
        }
        let local = match f.gateway {
            Some(g) if !is_gateway_name(&g) => return Err(ZenohConfigError::Gateway(g)),
            Some(name) => Local::Gateway {
                name,
                subjects: f.subjects,
            },
            None if f.subjects.is_empty() => return Err(ZenohConfigError::NoLocal),
            None => Local::Subjects(f.subjects),
        };
        let mut notes = Vec::new();
        let zenoh_file = f.zenoh_config.as_ref().map(|p| beside(base, p));
        let mut zenoh = match &zenoh_file {
            Some(p) => {
                let c = ::zenoh::Config::from_file(p).map_err(|e| ZenohConfigError::ZenohFile {
                    file: p.clone(),
                    message: e.to_string(),
                })?;
                // The bridge's checks below rest on [auth]: credentials set behind its
                // back would escape them.
                for key in ["user", "password", "dictionary_file"] {
                    if !json_of(&c, &format!("transport/auth/usrpwd/{key}")).is_null() {
                        return Err(ZenohConfigError::ZenohFile {
                            file: p.clone(),
                            message: format!(
                                "transport/auth/usrpwd/{key} is set: give user, password and users_file in [auth] of the bridge's file"
                            ),
                        });
                    }
                }
                c
            }
            None => {
                let mut c = ::zenoh::Config::default();
                insert(
                    &mut c,
                    "connect/retry",
                    &format!(
                        "{{period_init_ms: {RETRY_INIT_MS}, period_max_ms: {RETRY_MAX_MS}, period_increase_factor: 2}}"
                    ),
                )?;
                // Zenoh's peers listen on every address by default.
                insert(&mut c, "listen/endpoints", "[]")?;
                c
            }
        };
        if let Some(mode) = &f.mode {
            if !["peer", "client", "router"].contains(&mode.as_str()) {
                return Err(ZenohConfigError::Mode(mode.clone()));
            }
            insert(&mut zenoh, "mode", &format!("\"{mode}\""))?;
        }
        if let Some(l) = &f.listen {
            insert(&mut zenoh, "listen/endpoints", &json_strings(l))?;
        }
        if let Some(c) = &f.connect {
            insert(&mut zenoh, "connect/endpoints", &json_strings(c))?;
        }

        // [auth]: this bridge's own credentials and the peers it accepts.
        let mut users = Vec::new();
        let mut users_file = None;
        let mut user = None;
        if let Some(a) = &f.auth {
            let password = match (&a.password, &a.password_file) {
                (Some(_), Some(_)) => {
                    return Err(ZenohConfigError::Auth(
                        "give password or password_file, not both".into(),
                    ))
                }
                (Some(p), None) if p.trim().is_empty() => {
                    return Err(ZenohConfigError::Auth("password is empty".into()))
                }
                (Some(p), None) => Some(p.clone()),
                (None, Some(file)) => {
                    let file = beside(base, file);
                    let p = read(&file)?.trim().to_string();
                    if p.is_empty() {
                        return Err(ZenohConfigError::Empty {
                            what: "[auth] password_file",
                            file,
                        });
                    }
                    Some(p)
                }
                (None, None) => None,
            };
            match (&a.user, &password) {
                (Some(u), Some(password)) => {
                    if !trust::is_peer_name(u) {
                        return Err(ZenohConfigError::Name {
                            field: "[auth] user",
                            value: u.clone(),
                        });
                    }
                    insert(
                        &mut zenoh,
                        "transport/auth/usrpwd/user",
                        &serde_json::to_string(u).unwrap_or_default(),
                    )?;
                    insert(
                        &mut zenoh,
                        "transport/auth/usrpwd/password",
                        &serde_json::to_string(password).unwrap_or_default(),
                    )?;
                    user = Some(u.clone());
                }
                (None, None) => {}
                _ => return Err(ZenohConfigError::Auth("user and password go together".into())),
            }
            if let Some(file) = &a.users_file {
                let file = beside(base, file);
                users = read_users(&file)?;
                insert(
                    &mut zenoh,
                    "transport/auth/usrpwd/dictionary_file",
                    &serde_json::to_string(&file.display().to_string()).unwrap_or_default(),
                )?;
                users_file = Some(file);
            }
            if user.is_none() && users_file.is_none() {
                return Err(ZenohConfigError::Auth(
                    "authenticates nobody: give user and password (to connect), users_file (to accept peers), or both"
                        .into(),
                ));
            }
        }

        // [tls]: mutual certificates.
        let mut common_name = None;
        if let Some(t) = &f.tls {
            let path = |p: &Path| -> Result<(PathBuf, String), ZenohConfigError> {
                let p = beside(base, p);
                let text = read(&p)?;
                Ok((p, text))
            };
            let ((ca, _), (cert, cert_text), (key, _)) =
                (path(&t.root_ca)?, path(&t.certificate)?, path(&t.private_key)?);
            let json = |p: &Path| serde_json::to_string(&p.display().to_string()).unwrap_or_default();
            for (k, v) in [
                ("transport/link/tls/root_ca_certificate", &ca),
                ("transport/link/tls/listen_certificate", &cert),
                ("transport/link/tls/listen_private_key", &key),
                ("transport/link/tls/connect_certificate", &cert),
                ("transport/link/tls/connect_private_key", &key),
            ] {
                insert(&mut zenoh, k, &json(v))?;
            }
            insert(&mut zenoh, "transport/link/tls/enable_mtls", "true")?;
            if user.is_none() {
                let cn = trust::certificate_common_name(&cert_text).ok_or_else(|| {
                    ZenohConfigError::Certificate {
                        file: cert.clone(),
                        message: "no subject common name found: it names this bridge to its peers".into(),
                    }
                })?;
                if !trust::is_peer_name(&cn) {
                    return Err(ZenohConfigError::Certificate {
                        file: cert,
                        message: format!(
                            "common name `{cn}`: a peer's name is 1 to 64 ASCII letters, digits, `.`, `-` or `_` \
                             (it is the last chunk of the keys this bridge puts on)"
                        ),
                    });
                }
                common_name = Some(cn);
            }
        }
        let tls = f.tls.is_some();
        let credentials = user.is_some();
        let authenticated = !users.is_empty() || tls;

        // Endpoints off the loopback only with authentication that covers them.
        let listen = endpoints(&zenoh, "listen/endpoints");
        let connect = endpoints(&zenoh, "connect/endpoints");
        for e in listen.iter().filter(|e| !is_loopback(e)) {
            if !users.is_empty() {
                continue;
            }
            if !tls {
                return Err(ZenohConfigError::Unauthenticated(e.clone()));
            }
            if !e.starts_with("tls/") {
                return Err(ZenohConfigError::PlainWithTls(e.clone()));
            }
        }
        for e in connect.iter().filter(|e| !is_loopback(e)) {
            if credentials {
                continue;
            }
            if !tls {
                return Err(ZenohConfigError::ConnectUnauthenticated(e.clone()));
            }
            if !e.starts_with("tls/") {
                return Err(ZenohConfigError::PlainConnectWithTls(e.clone()));
            }
        }

        // Scouting finds peers and connects to them, on any address: only when this
        // bridge authenticates on every link it opens (Zenoh's user/password; TLS covers
        // tls/ links only), and only when asked.
        if f.scouting {
            if !credentials {
                return Err(ZenohConfigError::Scouting(
                    "the peers scouting finds would be connected to unauthenticated: give [auth] user and password"
                        .into(),
                ));
            }
        } else {
            let on: Vec<&str> = [
                ("multicast", "scouting/multicast/enabled"),
                ("gossip", "scouting/gossip/enabled"),
            ]
            .into_iter()
            .filter(|(_, k)| json_of(&zenoh, k) != serde_json::Value::Bool(false))
            .map(|(what, _)| what)
            .collect();
            if let (Some(file), false) = (&zenoh_file, on.is_empty()) {
                notes.push(format!(
                    "{} scouting of {} (or Zenoh's default) is forced off: set `scouting = true` in the bridge's file \
                     (with [auth] user and password) to keep it",
                    on.join(" and "),
                    file.display()
                ));
            }
            insert(&mut zenoh, "scouting/multicast/enabled", "false")?;
            insert(&mut zenoh, "scouting/gossip/enabled", "false")?;
        }

        // [[peers]]: who may publish what here.
        let grants = if f.peers.is_empty() {
            if !import.is_empty() && authenticated {
                notes.push(
                    "no [[peers]]: every authenticated peer may publish every subject of the imported topics"
                        .into(),
                );
            }
            None
        } else {
            let g = grants(
                &f.peers,
                &import,
                users_file.as_deref().map(|f| (f, users.as_slice())),
                tls,
            )?;
            if import.is_empty() {
                return Err(ZenohConfigError::Peer {
                    index: 1,
                    name: g.peers[0].name.clone(),
                    message: "this bridge imports nothing: [[peers]] say who may publish to it".into(),
                });
            }
            if json_of(&zenoh, "access_control/enabled") == serde_json::Value::Bool(true) {
                return Err(ZenohConfigError::ZenohKey {
                    key: "access_control".into(),
                    message: "set by [[peers]]: remove it from zenoh_config".into(),
                });
            }
            let acl = trust::access_control(&f.site, &users, &g);
            insert(&mut zenoh, "access_control", &acl.to_string())?;
            let unnamed: Vec<&str> = users
                .iter()
                .filter(|u| !trust::is_peer_name(u))
                .map(String::as_str)
                .collect();
            if !unnamed.is_empty() {
                notes.push(format!(
                    "users {} of the users file cannot be a key's chunk: Zenoh drops every frame they put",
                    unnamed.join(", ")
                ));
            }
            Some(g)
        };
        Ok(ZenohBridgeConfig {
            site: f.site,
            export,
            import,
            local,
            authenticated,
            users,
            credentials,
            tls,
            identity: user.or(common_name),
            grants,
            scouting: f.scouting,
            listen,
            connect,
            notes,
            zenoh,
        })
    }

    /// The key expression of one subject's topic, as this bridge puts it.
    pub fn key(&self, subject: u32, topic: Topic) -> String {
        match &self.identity {
            Some(name) => format!("ergostream/{}/{subject}/{}/{name}", self.site, topic.name()),
            None => format!("ergostream/{}/{subject}/{}", self.site, topic.name()),
        }
    }

    /// The key expression of a topic's every subject, from every sender.
    pub fn key_all(&self, topic: Topic) -> String {
        format!("ergostream/{}/*/{}/**", self.site, topic.name())
    }

    /// Who can reach this bridge and whom it reaches, in one line: the start banner.
    pub fn exposure(&self) -> String {
        let mut parts = Vec::new();
        if self.listen.is_empty() {
            parts.push("listening nowhere".to_string());
        } else if self.listen.iter().all(|e| is_loopback(e)) && !self.authenticated {
            parts.push("listening on the loopback only".to_string());
        } else {
            let mut how = Vec::new();
            if !self.users.is_empty() {
                how.push(format!("user/password, {} users", self.users.len()));
            }
            if self.tls {
                how.push("TLS certificates".to_string());
            }
            parts.push(format!("peers authenticated ({})", how.join("; ")));
        }
        if !self.connect.is_empty() {
            let off = self.connect.iter().any(|e| !is_loopback(e));
            parts.push(match (&self.identity, off) {
                (Some(name), _) => format!("connecting as {name}"),
                (None, false) => "connecting on the loopback only".to_string(),
                (None, true) => "connecting".to_string(),
            });
        }
        if !self.import.is_empty() {
            parts.push(match &self.grants {
                Some(g) => format!(
                    "subjects bound to peers: {}",
                    g.peers
                        .iter()
                        .map(PeerGrant::describe)
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
                None => "any peer may publish any subject".to_string(),
            });
        }
        parts.push(
            if self.scouting {
                "scouting on"
            } else {
                "scouting off"
            }
            .to_string(),
        );
        parts.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ZenohBridgeConfig, ZenohConfigError> {
        let dir = std::env::temp_dir();
        ZenohBridgeConfig::from_file(toml::from_str(text).expect("toml"), &dir)
    }

    /// `text` taken with `files` (name, content) written beside it.
    fn parse_with(text: &str, files: &[(&str, &str)]) -> Result<ZenohBridgeConfig, ZenohConfigError> {
        let dir = tempfile::tempdir().unwrap();
        for (name, content) in files {
            std::fs::write(dir.path().join(name), content).unwrap();
        }
        ZenohBridgeConfig::from_file(toml::from_str(text).expect("toml"), dir.path())
    }

    const CENTRE: &str = r#"site = "plant"
        listen = ["tcp/10.0.0.1:7447"]
        import = ["imu", "loads"]
        gateway = "centre"
        [auth]
        users_file = "users"
    "#;
    const USERS: &str = "floor1:one\nfloor2:two\n";

    #[test]
    fn loopback_endpoints() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "tls/localhost:7447",
            "tcp/127.0.0.2:1#iface=lo",
        ] {
            assert!(is_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/[::]:7447",
            "tcp/10.0.0.1:7447",
            "tls/centre:7447",
        ] {
            assert!(!is_loopback(e), "{e}");
        }
    }

    #[test]
    fn a_gateway_config() {
        let c = parse(
            r#"site = "plant"
               connect = ["tcp/10.0.0.1:7447"]
               export = ["imu"]
               import = ["control", "hand_load"]
               gateway = "floor1"
               [auth]
               user = "floor1"
               password = "secret""#,
        )
        .unwrap();
        assert_eq!(c.export, vec![Topic::Imu]);
        assert_eq!(c.import, vec![Topic::Control, Topic::HandLoad]);
        assert!(!c.authenticated && c.credentials);
        assert_eq!(c.identity.as_deref(), Some("floor1"));
        assert_eq!(c.key(7, Topic::Imu), "ergostream/plant/7/imu/floor1");
        assert_eq!(c.key_all(Topic::Control), "ergostream/plant/*/control/**");
        assert!(c.local.carries(12345));
        // Peers listen nowhere unless told, and scouting is off.
        assert_eq!(endpoints(&c.zenoh, "listen/endpoints"), Vec::<String>::new());
        assert_eq!(
            endpoints(&c.zenoh, "connect/endpoints"),
            vec!["tcp/10.0.0.1:7447"]
        );
        assert_eq!(c.zenoh.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.zenoh.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert!(c.exposure().contains("connecting as floor1"), "{}", c.exposure());
        assert!(c.exposure().contains("scouting off"), "{}", c.exposure());
    }

    #[test]
    fn an_anonymous_bridge_puts_on_keys_without_a_sender() {
        let c = parse(
            r#"site = "plant"
               connect = ["tcp/127.0.0.1:7447"]
               export = ["imu"]
               gateway = "g""#,
        )
        .unwrap();
        assert_eq!(c.identity, None);
        assert_eq!(c.key(7, Topic::Imu), "ergostream/plant/7/imu");
        assert!(
            c.exposure().contains("connecting on the loopback only"),
            "{}",
            c.exposure()
        );
    }

    #[test]
    fn unauthenticated_listeners_stay_on_the_loopback() {
        let base = r#"site = "plant"
                      export = ["imu"]
                      gateway = "g""#;
        assert!(parse(&format!("{base}\nlisten = [\"tcp/127.0.0.1:7447\"]")).is_ok());
        let e = parse(&format!("{base}\nlisten = [\"tcp/0.0.0.0:7447\"]")).unwrap_err();
        assert!(matches!(e, ZenohConfigError::Unauthenticated(_)), "{e}");
    }

    #[test]
    fn unauthenticated_bridges_connect_on_the_loopback_only() {
        let base = r#"site = "plant"
                      export = ["imu"]
                      gateway = "g""#;
        assert!(parse(&format!("{base}\nconnect = [\"tcp/127.0.0.1:7447\"]")).is_ok());
        let e = parse(&format!("{base}\nconnect = [\"tcp/10.0.0.1:7447\"]")).unwrap_err();
        assert!(matches!(e, ZenohConfigError::ConnectUnauthenticated(_)), "{e}");
        assert!(e.to_string().contains("tcp/10.0.0.1:7447"), "{e}");
        // A users file authenticates those who connect here, not this bridge.
        let e = parse_with(
            &format!("{base}\nconnect = [\"tcp/10.0.0.1:7447\"]\n[auth]\nusers_file = \"users\""),
            &[("users", USERS)],
        )
        .unwrap_err();
        assert!(matches!(e, ZenohConfigError::ConnectUnauthenticated(_)), "{e}");
    }

    #[test]
    fn users_file_authenticates() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("users"), "a:b\n").unwrap();
        std::fs::write(dir.path().join("pw"), "secret\n").unwrap();
        let f: ZenohBridgeFile = toml::from_str(
            r#"site = "plant"
               listen = ["tcp/0.0.0.0:7447"]
               import = ["imu"]
               gateway = "centre"
               [auth]
               user = "centre"
               password_file = "pw"
               users_file = "users""#,
        )
        .unwrap();
        let c = ZenohBridgeConfig::from_file(f, dir.path()).unwrap();
        assert!(c.authenticated);
        assert_eq!(c.users, vec!["a"]);
        assert_eq!(
            c.zenoh.get_json("transport/auth/usrpwd/password").unwrap(),
            "\"secret\""
        );
        assert!(
            c.exposure()
                .contains("peers authenticated (user/password, 1 users)"),
            "{}",
            c.exposure()
        );
        assert!(
            c.exposure().contains("any peer may publish any subject"),
            "{}",
            c.exposure()
        );
        assert!(
            c.notes.iter().any(|n| n.contains("no [[peers]]")),
            "{:?}",
            c.notes
        );
    }

    #[test]
    fn a_users_file_that_names_nobody_is_refused() {
        for (content, needle) in [
            ("", "names no peer"),
            ("\n  \n\t\n", "names no peer"),
            ("floor1\n", "line 1: not `user:password`"),
            ("a:b\n:pw\n", "line 2: empty user"),
            ("floor1:  \n", "line 1: user `floor1` has an empty password"),
            ("a:b\na:c\n", "line 2: user `a` given twice"),
        ] {
            let e = parse_with(CENTRE, &[("users", content)]).unwrap_err();
            let text = e.to_string();
            assert!(
                matches!(e, ZenohConfigError::UsersFile { .. }),
                "{content:?}: {text}"
            );
            assert!(
                text.contains("users file") && text.contains("users:"),
                "{content:?}: {text}"
            );
            assert!(text.contains(needle), "{content:?}: {text}");
            assert!(
                !text.contains("two") && !text.contains(":b"),
                "no password in {text}"
            );
        }
        // A missing file names itself.
        let e = parse_with(CENTRE, &[]).unwrap_err();
        assert!(matches!(e, ZenohConfigError::Read { .. }), "{e}");
    }

    #[test]
    fn authentication_that_authenticates_nobody_is_refused() {
        let base = r#"site = "plant"
                      connect = ["tcp/127.0.0.1:7447"]
                      export = ["imu"]
                      gateway = "g""#;
        for (auth, needle) in [
            ("[auth]\n", "authenticates nobody"),
            ("[auth]\nuser = \"g\"\npassword = \"\"", "password is empty"),
            ("[auth]\nuser = \"g\"\npassword_file = \"pw\"", "password_file"),
            ("[auth]\nuser = \"a b\"\npassword = \"x\"", "[auth] user `a b`"),
        ] {
            let e = parse_with(&format!("{base}\n{auth}"), &[("pw", "\n")])
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{auth}: {e}");
        }
    }

    #[test]
    fn tls_listens_and_connects_on_tls_only() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["ca.pem", "c.key"] {
            std::fs::write(dir.path().join(f), "x").unwrap();
        }
        // make-certs.sh's kind: a CA-signed P-256 certificate, CN=floor-2.
        std::fs::write(dir.path().join("c.pem"), CERT).unwrap();
        let text = |endpoints: &str| {
            format!(
                r#"site = "plant"
                   {endpoints}
                   export = ["imu"]
                   gateway = "g"
                   [tls]
                   root_ca = "ca.pem"
                   certificate = "c.pem"
                   private_key = "c.key""#
            )
        };
        let load = |e: &str| ZenohBridgeConfig::from_file(toml::from_str(&text(e)).unwrap(), dir.path());
        let ok = load("listen = [\"tls/0.0.0.0:7447\"]").unwrap();
        assert!(ok.authenticated);
        assert_eq!(
            ok.identity.as_deref(),
            Some("floor-2"),
            "the certificate's common name"
        );
        assert!(load("connect = [\"tls/10.0.0.1:7447\"]").is_ok());
        let e = load("listen = [\"tcp/0.0.0.0:7447\"]").unwrap_err();
        assert!(matches!(e, ZenohConfigError::PlainWithTls(_)), "{e}");
        let e = load("connect = [\"tcp/10.0.0.1:7447\"]").unwrap_err();
        assert!(matches!(e, ZenohConfigError::PlainConnectWithTls(_)), "{e}");
        // A certificate without a readable common name names its file.
        std::fs::write(dir.path().join("c.pem"), "not a certificate").unwrap();
        let e = load("listen = [\"tls/0.0.0.0:7447\"]").unwrap_err();
        assert!(matches!(e, ZenohConfigError::Certificate { .. }), "{e}");
        assert!(e.to_string().contains("c.pem"), "{e}");
    }

    /// Signed by "CN=site CA"; subject "/O=site/CN=floor-2/CN=second".
    const CERT: &str = "-----BEGIN CERTIFICATE-----
MIIBPjCB5QIUcoEXNGZkYfgBmWFb5je8HBiUPskwCgYIKoZIzj0EAwIwEjEQMA4G
A1UEAwwHc2l0ZSBDQTAeFw0yNjEyMjQxOTA5MTlaFw0zNjEyMjExOTA5MTlaMDIx
DTALBgNVBAoMBHNpdGUxEDAOBgNVBAMMB2Zsb29yLTIxDzANBgNVBAMMBnNlY29u
ZDBZMBMGByqGSM49AgEGCCqGSM49AwEHA0IABD7w13jaGOVirBe0J0c3R2X/dd5m
54GJvi7wTwfTnZvioz8crpYRfMfLXaIHV6bE9YFN+79a7p5MxKYJdp86XuEwCgYI
KoZIzj0EAwIDSAAwRQIgTZ6wenBqaZGJolhldQSIk2Xe2dI2XdtsE2PTVRBLvo4C
IQC9W0igHpEVLVbUbFmkdLPTQeuUj3sElah8PZTchM3+mQ==
-----END CERTIFICATE-----";

    #[test]
    fn scouting_needs_credentials_and_is_otherwise_forced_off() {
        let base = r#"site = "plant"
                      connect = ["tcp/127.0.0.1:7447"]
                      export = ["imu"]
                      gateway = "g""#;
        let e = parse(&format!("{base}\nscouting = true")).unwrap_err();
        assert!(matches!(e, ZenohConfigError::Scouting(_)), "{e}");
        let ok = parse(&format!(
            "{base}\nscouting = true\n[auth]\nuser = \"g\"\npassword = \"p\""
        ))
        .unwrap();
        assert!(ok.scouting);
        // A Zenoh configuration that turns multicast scouting on is overruled.
        // (Zenoh's peers listen on every address unless told: `listen` says where.)
        let c = parse_with(
            &format!("{base}\nlisten = []\nzenoh_config = \"z.json5\""),
            &[("z.json5", "{ scouting: { multicast: { enabled: true } } }")],
        )
        .unwrap();
        assert!(!c.scouting);
        assert_eq!(c.zenoh.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.zenoh.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert!(
            c.notes
                .iter()
                .any(|n| n.contains("forced off") && n.contains("z.json5")),
            "{:?}",
            c.notes
        );
        // Credentials set in the Zenoh configuration would escape the checks.
        let e = parse_with(
            &format!("{base}\nzenoh_config = \"z.json5\""),
            &[(
                "z.json5",
                "{ transport: { auth: { usrpwd: { dictionary_file: \"empty\" } } } }",
            )],
        )
        .unwrap_err();
        assert!(e.to_string().contains("dictionary_file"), "{e}");
    }

    #[test]
    fn peers_bind_subjects_to_identities() {
        let c = parse_with(
            &format!(
                r#"{CENTRE}
                [[peers]]
                user = "floor1"
                subjects = [1, 2, "3-5"]
                topics = ["imu"]
                [[peers]]
                user = "floor2"
                subjects = ["11-20"]"#
            ),
            &[("users", USERS)],
        )
        .unwrap();
        let g = c.grants.as_ref().unwrap();
        let (one, two) = (g.peer("floor1").unwrap(), g.peer("floor2").unwrap());
        assert!(one.permits(Topic::Imu, 3) && !one.permits(Topic::Imu, 11) && !one.permits(Topic::Loads, 1));
        assert!(two.permits(Topic::Loads, 20) && two.permits(Topic::Imu, 11));
        let acl = c.zenoh.get_json("access_control").unwrap();
        assert!(acl.contains("ergostream/plant/*/*/floor1"), "{acl}");
        assert!(
            c.exposure()
                .contains("subjects bound to peers: floor1 (user): subjects 1-5 of imu"),
            "{}",
            c.exposure()
        );
        assert!(
            !c.notes.iter().any(|n| n.contains("no [[peers]]")),
            "{:?}",
            c.notes
        );
    }

    #[test]
    fn peers_refusals_name_the_entry_and_field() {
        let cases = [
            (
                "user = \"floor3\"\nsubjects = [1]",
                "[[peers]] 1 (floor3): user `floor3` is not in the users file",
            ),
            (
                "user = \"floor1\"\ncommon_name = \"x\"\nsubjects = [1]",
                "either `user` or `common_name`",
            ),
            ("subjects = [1]", "either `user` or `common_name`"),
            ("user = \"floor1\"", "subjects: give"),
            ("user = \"floor1\"\nsubjects = [-1]", "subjects: `-1`"),
            ("user = \"floor1\"\nsubjects = [\"5-3\"]", "subjects: `\"5-3\"`"),
            ("user = \"floor1\"\nsubjects = [1.5]", "subjects: `1.5`"),
            (
                "user = \"floor1\"\nsubjects = [1]\ntopics = [\"control\"]",
                "topics: `control` is not imported",
            ),
            (
                "user = \"floor1\"\nsubjects = [1]\ntopics = [\"imus\"]",
                "topics: topic `imus`",
            ),
            ("common_name = \"floor9\"\nsubjects = [1]", "only [tls] proves"),
        ];
        for (entry, needle) in cases {
            let e = parse_with(&format!("{CENTRE}\n[[peers]]\n{entry}"), &[("users", USERS)])
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{entry}: {e}");
        }
        let overlap = "[[peers]]\nuser = \"floor1\"\nsubjects = [\"1-10\"]\n[[peers]]\nuser = \"floor2\"\nsubjects = [10]";
        let e = parse_with(&format!("{CENTRE}\n{overlap}"), &[("users", USERS)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[[peers]] 2 (floor2): subject 10 of imu is granted to `floor1` too"),
            "{e}"
        );
        let twice =
            "[[peers]]\nuser = \"floor1\"\nsubjects = [1]\n[[peers]]\nuser = \"floor1\"\nsubjects = [2]";
        let e = parse_with(&format!("{CENTRE}\n{twice}"), &[("users", USERS)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("given twice"), "{e}");
        // Without a users file, a user cannot be proven.
        let e = parse(
            "site = \"p\"\nimport = [\"imu\"]\ngateway = \"c\"\n[[peers]]\nuser = \"floor1\"\nsubjects = [1]",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("only a users file"), "{e}");
    }

    #[test]
    fn the_deploy_examples_are_taken() {
        // Their secrets, stand-ins at the paths they name.
        let etc = tempfile::tempdir().unwrap();
        std::fs::create_dir(etc.path().join("tls")).unwrap();
        for (name, text) in [
            ("zenoh-users.txt", "floor1:one\nfloor2:two\n"),
            ("zenoh-centre.password", "c\n"),
            ("zenoh-floor1.password", "one\n"),
            ("zenoh-floor2.password", "two\n"),
            ("tls/ca.pem", "x"),
            ("tls/centre.pem", CERT),
            ("tls/centre.key", "x"),
        ] {
            std::fs::write(etc.path().join(name), text).unwrap();
        }
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/zenoh");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let text = std::fs::read_to_string(&p)
                    .unwrap()
                    .replace("/etc/ergostream/", &format!("{}/", etc.path().display()));
                let f: ZenohBridgeFile =
                    toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                let c =
                    ZenohBridgeConfig::from_file(f, &dir).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                if !c.import.is_empty() && c.authenticated {
                    assert!(c.grants.is_some(), "{}: subjects bound", p.display());
                }
                n += 1;
            }
        }
        assert!(n >= 4, "{n} examples");
    }

    #[test]
    fn refusals() {
        let cases = [
            (
                r#"site = "a b"
                export = ["imu"]
                gateway = "g""#,
                "site",
            ),
            (
                r#"site = "a"
                export = ["imus"]
                gateway = "g""#,
                "topic",
            ),
            (
                r#"site = "a"
                export = ["imu"]
                import = ["imu"]
                gateway = "g""#,
                "both",
            ),
            (
                r#"site = "a"
                gateway = "g""#,
                "nothing",
            ),
            (
                r#"site = "a"
                export = ["imu"]"#,
                "no local",
            ),
            (
                r#"site = "a"
                mode = "broker"
                export = ["imu"]
                gateway = "g""#,
                "mode",
            ),
            (
                r#"site = "a"
                export = ["imu"]
                gateway = "g"
                [auth]
                user = "u""#,
                "together",
            ),
        ];
        for (text, needle) in cases {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
