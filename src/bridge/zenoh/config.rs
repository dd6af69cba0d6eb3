//! The bridge's TOML configuration and the Zenoh configuration made from it.
//!
//! ```toml
//! site = "plant-a"                 # keys: ergostream/<site>/<subject>/<topic>
//! mode = "peer"                    # Zenoh mode: peer, client or router
//! listen = ["tcp/10.0.0.1:7447"]   # Zenoh endpoints to listen on ...
//! connect = ["tcp/10.0.0.2:7447"]  # ... and to connect to (retried until they answer)
//! export = ["imu"]                 # topics taken from the local services to Zenoh
//! import = ["control", "hand_load"] # topics taken from Zenoh to the local services
//! gateway = "floor1"               # local services: this gateway's (else `subjects`')
//! subjects = []                    # per-subject services of these subjects; with a
//!                                  # gateway, only these subjects (empty: all)
//! zenoh_config = "zenoh.json5"     # Zenoh's own configuration, passed through
//!
//! [auth]                           # Zenoh user/password authentication
//! user = "floor1"
//! password_file = "floor1.password"
//! users_file = "users.txt"         # `user:password` lines: the peers accepted
//!
//! [tls]                            # Zenoh TLS with mutual certificates
//! root_ca = "ca.pem"
//! certificate = "floor1.pem"
//! private_key = "floor1.key"
//! ```
//!
//! Without `[auth]` with a `users_file` or `[tls]`, every listen endpoint must be a
//! loopback address: the bridge never accepts unauthenticated peers from the network.
//! With `[tls]` alone, every listen endpoint off the loopback must be `tls/`.

use std::net::IpAddr;
use std::path::{Path, PathBuf};

use ergostream_proto::{is_gateway_name, Topic};
use serde::Deserialize;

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
    pub auth: Option<AuthFile>,
    #[serde(default)]
    pub tls: Option<TlsFile>,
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
    /// Whether peers must authenticate (user/password with a users file, or mutual TLS).
    pub authenticated: bool,
    pub zenoh: ::zenoh::Config,
}

/// Why the configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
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
    #[error("topic `{0}`: not a topic (imu, truth, joints, loads, alerts, cumulative, hand_load, control)")]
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
    #[error(
        "listen endpoint `{0}` is off the loopback and peers are not authenticated: \
         configure [auth] with a users_file or [tls] (see deploy/README.md), or listen on 127.0.0.1"
    )]
    Unauthenticated(String),
    #[error(
        "listen endpoint `{0}`: with [tls] and no [auth] users_file, listen off the loopback on tls/ only"
    )]
    PlainWithTls(String),
    #[error("Zenoh configuration {file}: {message}")]
    ZenohFile { file: PathBuf, message: String },
    #[error("Zenoh configuration `{key}`: {message}")]
    ZenohKey { key: String, message: String },
}

fn read(file: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        file: file.into(),
        source,
    })
}

fn topics(names: &[String]) -> Result<Vec<Topic>, ConfigError> {
    names
        .iter()
        .map(|n| Topic::parse(n.trim()).ok_or_else(|| ConfigError::Topic(n.clone())))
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

fn insert(config: &mut ::zenoh::Config, key: &str, value: &str) -> Result<(), ConfigError> {
    config
        .insert_json5(key, value)
        .map_err(|e| ConfigError::ZenohKey {
            key: key.into(),
            message: e.to_string(),
        })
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
    if let Some(v) = config
        .get_json(key)
        .ok()
        .and_then(|j| serde_json::from_str::<serde_json::Value>(&j).ok())
    {
        strings(&v, &mut out);
    }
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

impl ZenohBridgeConfig {
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let text = read(file)?;
        let parsed: ZenohBridgeFile = toml::from_str(&text).map_err(|source| ConfigError::Parse {
            file: file.into(),
            source,
        })?;
        let base = file.parent().unwrap_or(Path::new("."));
        Self::from_file(parsed, base)
    }

    /// Checks `f`; relative paths in it are taken from `base`.
    pub fn from_file(f: ZenohBridgeFile, base: &Path) -> Result<Self, ConfigError> {
        if !is_gateway_name(&f.site) {
            return Err(ConfigError::Site(f.site));
        }
        let (export, import) = (topics(&f.export)?, topics(&f.import)?);
        if export.is_empty() && import.is_empty() {
            return Err(ConfigError::NoTopics);
        }
        if let Some(t) = export.iter().find(|t| import.contains(t)) {
            return Err(ConfigError::BothWays(t.name()));
        }
        let local = match f.gateway {
            Some(g) if !is_gateway_name(&g) => return Err(ConfigError::Gateway(g)),
            Some(name) => Local::Gateway {
                name,
                subjects: f.subjects,
            },
            None if f.subjects.is_empty() => return Err(ConfigError::NoLocal),
            None => Local::Subjects(f.subjects),
        };
        let mut zenoh = match &f.zenoh_config {
            Some(p) => {
                let p = beside(base, p);
                ::zenoh::Config::from_file(&p).map_err(|e| ConfigError::ZenohFile {
                    file: p.clone(),
                    message: e.to_string(),
                })?
            }
            None => {
                let mut c = ::zenoh::Config::default();
                insert(&mut c, "scouting/multicast/enabled", "false")?;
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
                return Err(ConfigError::Mode(mode.clone()));
            }
            insert(&mut zenoh, "mode", &format!("\"{mode}\""))?;
        }
        if let Some(l) = &f.listen {
            insert(&mut zenoh, "listen/endpoints", &json_strings(l))?;
        }
        if let Some(c) = &f.connect {
            insert(&mut zenoh, "connect/endpoints", &json_strings(c))?;
        }
        let mut users_checked = false;
        if let Some(a) = &f.auth {
            let password = match (&a.password, &a.password_file) {
                (Some(_), Some(_)) => {
                    return Err(ConfigError::Auth(
                        "give password or password_file, not both".into(),
                    ))
                }
                (Some(p), None) => Some(p.clone()),
                (None, Some(file)) => Some(read(&beside(base, file))?.trim().to_string()),
                (None, None) => None,
            };
            match (&a.user, &password) {
                (Some(user), Some(password)) => {
                    insert(
                        &mut zenoh,
                        "transport/auth/usrpwd/user",
                        &serde_json::to_string(user).unwrap_or_default(),
                    )?;
                    insert(
                        &mut zenoh,
                        "transport/auth/usrpwd/password",
                        &serde_json::to_string(password).unwrap_or_default(),
                    )?;
                }
                (None, None) => {}
                _ => return Err(ConfigError::Auth("user and password go together".into())),
            }
            if let Some(users) = &a.users_file {
                let users = beside(base, users);
                read(&users)?;
                insert(
                    &mut zenoh,
                    "transport/auth/usrpwd/dictionary_file",
                    &serde_json::to_string(&users.display().to_string()).unwrap_or_default(),
                )?;
                users_checked = true;
            }
        }
        if let Some(t) = &f.tls {
            let path = |p: &Path| -> Result<String, ConfigError> {
                let p = beside(base, p);
                read(&p)?;
                Ok(serde_json::to_string(&p.display().to_string()).unwrap_or_default())
            };
            let (ca, cert, key) = (path(&t.root_ca)?, path(&t.certificate)?, path(&t.private_key)?);
            for (k, v) in [
                ("transport/link/tls/root_ca_certificate", &ca),
                ("transport/link/tls/listen_certificate", &cert),
                ("transport/link/tls/listen_private_key", &key),
                ("transport/link/tls/connect_certificate", &cert),
                ("transport/link/tls/connect_private_key", &key),
            ] {
                insert(&mut zenoh, k, v)?;
            }
            insert(&mut zenoh, "transport/link/tls/enable_mtls", "true")?;
        }
        let tls = f.tls.is_some();
        for e in endpoints(&zenoh, "listen/endpoints") {
            if is_loopback(&e) || users_checked {
                continue;
            }
            if !tls {
                return Err(ConfigError::Unauthenticated(e));
            }
            if !e.starts_with("tls/") {
                return Err(ConfigError::PlainWithTls(e));
            }
        }
        Ok(ZenohBridgeConfig {
            site: f.site,
            export,
            import,
            local,
            authenticated: users_checked || tls,
            zenoh,
        })
    }

    /// The key expression of one subject's topic.
    pub fn key(&self, subject: u32, topic: Topic) -> String {
        format!("ergostream/{}/{subject}/{}", self.site, topic.name())
    }

    /// The key expression of a topic's every subject.
    pub fn key_all(&self, topic: Topic) -> String {
        format!("ergostream/{}/*/{}", self.site, topic.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ZenohBridgeConfig, ConfigError> {
        let dir = std::env::temp_dir();
        ZenohBridgeConfig::from_file(toml::from_str(text).expect("toml"), &dir)
    }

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
               gateway = "floor1""#,
        )
        .unwrap();
        assert_eq!(c.export, vec![Topic::Imu]);
        assert_eq!(c.import, vec![Topic::Control, Topic::HandLoad]);
        assert!(!c.authenticated);
        assert_eq!(c.key(7, Topic::Imu), "ergostream/plant/7/imu");
        assert_eq!(c.key_all(Topic::Control), "ergostream/plant/*/control");
        assert!(c.local.carries(12345));
        // Peers listen nowhere unless told.
        assert_eq!(endpoints(&c.zenoh, "listen/endpoints"), Vec::<String>::new());
        assert_eq!(
            endpoints(&c.zenoh, "connect/endpoints"),
            vec!["tcp/10.0.0.1:7447"]
        );
    }

    #[test]
    fn unauthenticated_listeners_stay_on_the_loopback() {
        let base = r#"site = "plant"
                      export = ["imu"]
                      gateway = "g""#;
        assert!(parse(&format!("{base}\nlisten = [\"tcp/127.0.0.1:7447\"]")).is_ok());
        let e = parse(&format!("{base}\nlisten = [\"tcp/0.0.0.0:7447\"]")).unwrap_err();
        assert!(matches!(e, ConfigError::Unauthenticated(_)), "{e}");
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
        assert_eq!(
            c.zenoh.get_json("transport/auth/usrpwd/password").unwrap(),
            "\"secret\""
        );
    }

    #[test]
    fn tls_listens_on_tls_only() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["ca.pem", "c.pem", "c.key"] {
            std::fs::write(dir.path().join(f), "x").unwrap();
        }
        let text = |listen: &str| {
            format!(
                r#"site = "plant"
                   listen = ["{listen}"]
                   export = ["imu"]
                   gateway = "g"
                   [tls]
                   root_ca = "ca.pem"
                   certificate = "c.pem"
                   private_key = "c.key""#
            )
        };
        let ok = ZenohBridgeConfig::from_file(toml::from_str(&text("tls/0.0.0.0:7447")).unwrap(), dir.path());
        assert!(ok.unwrap().authenticated);
        let e = ZenohBridgeConfig::from_file(toml::from_str(&text("tcp/0.0.0.0:7447")).unwrap(), dir.path())
            .unwrap_err();
        assert!(matches!(e, ConfigError::PlainWithTls(_)), "{e}");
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
