//! Who may speak for a subject: the peers a listening bridge accepts frames from, per
//! subject and topic (`[[peers]]` in its file), and how a frame's sender is known.
//!
//! # How a frame's sender is known
//!
//! Zenoh 1.x gives a subscriber no authenticated sender: `Sample::source_info` and the
//! transport and link queries of `Session::info` (with the user name or certificate
//! common name of a peer) are behind Zenoh's `unstable` feature, and `source_info` is
//! whatever the publisher wrote into it. Zenoh's access control (ACL) is the one place
//! that sees a transport's authenticated identity, but it only allows or drops a
//! message, silently (Zenoh traces it), so it cannot count or log per peer and subject.
//!
//! So the two work together:
//! - every bridge with an identity (its `[auth] user`, else its TLS certificate's
//!   common name) puts its frames on `ergostream/<site>/<subject>/<topic>/<identity>`;
//! - a bridge with `[[peers]]` configures Zenoh's ACL so that a peer authenticated as
//!   `U` may put only on keys ending in `/U` ([`access_control`]): a key's last chunk
//!   is then the authenticated sender, and no peer can put under another's name;
//! - the bridge itself checks that sender against `[[peers]]` for each frame's subject
//!   and topic ([`Senders`]): frames of any other subject or topic are refused,
//!   counted per peer and subject, and logged once per peer and subject.
//!
//! Frames of users in the users file who are not in `[[peers]]` reach the bridge (their
//! own name is allowed by the ACL) and are refused, counted and logged there. A TLS
//! peer whose certificate's common name is not in `[[peers]]` has no key of its own:
//! Zenoh drops its frames before the bridge sees them.

use ahash::{AHashMap, AHashSet};
use ergostream_proto::Topic;

/// Longest peer name (a chunk of every key the peer puts on).
pub const MAX_NAME: usize = 64;
/// Most peer/subject pairs counted one by one per topic (a peer sending for millions of
/// subjects cannot make the bridge's memory grow; the total is always counted).
pub const MAX_TRACKED: usize = 1024;

/// Whether `name` can be a peer's name: 1 to [`MAX_NAME`] ASCII letters, digits, `.`,
/// `-` or `_` (it is a chunk of the keys; no Zenoh wildcard or separator).
pub fn is_peer_name(name: &str) -> bool {
    (1..=MAX_NAME).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'-' | b'_'))
        && !name.starts_with('.')
}

/// How a peer proves who it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProvenBy {
    /// Zenoh user/password: the user name.
    User,
    /// Mutual TLS: the certificate's subject common name.
    CommonName,
}

/// What one peer may publish to this bridge.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PeerGrant {
    pub name: String,
    pub by: ProvenBy,
    /// Inclusive ranges of subject ids.
    pub subjects: Vec<(u32, u32)>,
    pub topics: Vec<Topic>,
}

impl PeerGrant {
    pub fn permits(&self, topic: Topic, subject: u32) -> bool {
        self.topics.contains(&topic) && self.subjects.iter().any(|&(a, b)| (a..=b).contains(&subject))
    }

    /// `1-5, 9`.
    pub fn subjects_text(&self) -> String {
        self.subjects
            .iter()
            .map(|&(a, b)| if a == b { a.to_string() } else { format!("{a}-{b}") })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// `floor1 (user): subjects 1-5 of imu, hand_load`.
    pub fn describe(&self) -> String {
        let by = match self.by {
            ProvenBy::User => "user",
            ProvenBy::CommonName => "certificate",
        };
        let topics: Vec<&str> = self.topics.iter().map(|t| t.name()).collect();
        let one = matches!(self.subjects[..], [(a, b)] if a == b);
        format!(
            "{} ({by}): {} {} of {}",
            self.name,
            if one { "subject" } else { "subjects" },
            self.subjects_text(),
            topics.join(", ")
        )
    }
}

/// The `[[peers]]` of a bridge, checked (names unique, no subject of a topic granted to
/// two peers).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Grants {
    pub peers: Vec<PeerGrant>,
}

impl Grants {
    pub fn peer(&self, name: &str) -> Option<&PeerGrant> {
        self.peers.iter().find(|p| p.name == name)
    }
}

/// The key chunks a peer of that name may put on: `ergostream/<site>/*/*/<name>`.
pub fn own_keys(site: &str, name: &str) -> String {
    format!("ergostream/{site}/*/*/{name}")
}

/// Zenoh's `access_control` section binding each identity to its key chunk: every
/// message is allowed both ways except puts (and deletes) coming in, which a peer may
/// make only on its own keys ([`own_keys`]). `users` are the users file's names (each
/// may put under its name; the bridge then checks it against `grants`), and each TLS
/// peer of `grants` may put under its certificate's common name.
pub fn access_control(site: &str, users: &[String], grants: &Grants) -> serde_json::Value {
    use serde_json::json;
    let mut rules = vec![
        json!({
            "id": "everything-but-puts",
            "messages": ["declare_subscriber", "query", "declare_queryable", "reply",
                         "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
            "flows": ["ingress", "egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }),
        json!({
            "id": "puts-out",
            "messages": ["put", "delete"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }),
    ];
    // Every transport of this build is TCP or TLS.
    let mut subjects = vec![json!({"id": "every-peer", "link_protocols": ["tcp", "tls"]})];
    let mut policies =
        vec![json!({"rules": ["everything-but-puts", "puts-out"], "subjects": ["every-peer"]})];
    let identities = users
        .iter()
        .filter(|u| is_peer_name(u))
        .map(|u| (u.as_str(), ProvenBy::User))
        .chain(
            grants
                .peers
                .iter()
                .filter(|p| p.by == ProvenBy::CommonName)
                .map(|p| (p.name.as_str(), ProvenBy::CommonName)),
        );
    for (i, (name, by)) in identities.enumerate() {
        let (subject, rule) = (format!("peer-{i}"), format!("puts-as-peer-{i}"));
        subjects.push(match by {
            ProvenBy::User => json!({"id": subject, "usernames": [name]}),
            ProvenBy::CommonName => json!({"id": subject, "cert_common_names": [name]}),
        });
        rules.push(json!({
            "id": rule,
            "messages": ["put"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [own_keys(site, name)],
        }));
        policies.push(json!({"rules": [rule], "subjects": [subject]}));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The subject common name of the first certificate of a PEM file, as Zenoh's TLS link
/// reads it (the first CN of the subject); `None` if there is none or it is not text.
pub fn certificate_common_name(pem: &str) -> Option<String> {
    let der = pem_certificate(pem)?;
    let (tag, cert, _) = tlv(&der)?;
    if tag != 0x30 {
        return None;
    }
    let (tag, tbs, _) = tlv(cert)?;
    if tag != 0x30 {
        return None;
    }
    // version [0] (optional), serial, signature, issuer, validity, subject.
    let mut rest = tbs;
    let mut fields = Vec::with_capacity(6);
    while fields.len() < 6 && !rest.is_empty() {
        let (tag, content, next) = tlv(rest)?;
        if !(fields.is_empty() && tag == 0xa0) {
            fields.push((tag, content));
        }
        rest = next;
    }
    let &(tag, subject) = fields.get(4)?;
    if tag != 0x30 {
        return None;
    }
    let mut sets = subject;
    while !sets.is_empty() {
        let (_, set, next) = tlv(sets)?;
        let mut attrs = set;
        while !attrs.is_empty() {
            let (_, attr, after) = tlv(attrs)?;
            let (oid_tag, oid, value) = tlv(attr)?;
            if oid_tag == 0x06 && oid == [0x55, 0x04, 0x03] {
                let (vtag, v, _) = tlv(value)?;
                // UTF8String, PrintableString, IA5String, TeletexString.
                return matches!(vtag, 0x0c | 0x13 | 0x16 | 0x14)
                    .then(|| String::from_utf8(v.to_vec()).ok())
                    .flatten();
            }
            attrs = after;
        }
        sets = next;
    }
    None
}

/// The DER bytes of the first `CERTIFICATE` block of a PEM text.
fn pem_certificate(pem: &str) -> Option<Vec<u8>> {
    const BEGIN: &str = "-----BEGIN CERTIFICATE-----";
    let start = pem.find(BEGIN)? + BEGIN.len();
    let end = start + pem[start..].find("-----END CERTIFICATE-----")?;
    base64(&pem[start..end])
}

fn base64(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in text.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => break,
            c if c.is_ascii_whitespace() => continue,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// One DER element: its tag, its content and what follows it.
fn tlv(b: &[u8]) -> Option<(u8, &[u8], &[u8])> {
    let (&tag, rest) = b.split_first()?;
    let (&first, rest) = rest.split_first()?;
    let (len, rest) = if first < 0x80 {
        (usize::from(first), rest)
    } else {
        let n = usize::from(first & 0x7f);
        if n == 0 || n > 4 || rest.len() < n {
            return None;
        }
        let len = rest[..n].iter().fold(0usize, |l, &x| (l << 8) | usize::from(x));
        (len, &rest[n..])
    };
    (rest.len() >= len).then(|| (tag, &rest[..len], &rest[len..]))
}

/// Frames one peer sent for one subject that it may not publish.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ForbiddenFrames {
    pub peer: String,
    pub subject: u32,
    pub frames: u64,
}

/// The sender check of one imported topic: with `[[peers]]`, refuses the frames of a
/// subject its sender may not publish (counted per peer and subject, logged once per
/// peer and subject); without, takes every frame but warns once when a subject arrives
/// from a second sender.
pub struct Senders<'a> {
    topic: Topic,
    grants: Option<&'a Grants>,
    /// Refused frames by peer, then subject (at most [`MAX_TRACKED`] pairs).
    forbidden: AHashMap<String, AHashMap<u32, u64>>,
    pairs: usize,
    /// Refused frames, all of them.
    total: u64,
    /// Senders seen (logged at their first frame).
    seen: AHashSet<String>,
    /// Without `[[peers]]`: the first sender of each subject.
    first_sender: AHashMap<u32, String>,
    /// Without `[[peers]]`: the other senders of a subject already warned about.
    warned: AHashMap<String, AHashSet<u32>>,
    overflow_logged: bool,
}

/// What a frame's sender is shown as in the log and the counters.
fn shown(sender: Option<&str>) -> &str {
    sender.unwrap_or("-")
}

impl<'a> Senders<'a> {
    pub fn new(topic: Topic, grants: Option<&'a Grants>) -> Self {
        Senders {
            topic,
            grants,
            forbidden: AHashMap::new(),
            pairs: 0,
            total: 0,
            seen: AHashSet::new(),
            first_sender: AHashMap::new(),
            warned: AHashMap::new(),
            overflow_logged: false,
        }
    }

    /// Whether a frame of `subject` from `sender` (the key's last chunk; `None`: a key
    /// without one) is taken.
    pub fn admit(&mut self, sender: Option<&str>, subject: u32) -> bool {
        let Some(grants) = self.grants else {
            self.unbound(sender, subject);
            return true;
        };
        let grant = sender.and_then(|s| grants.peer(s));
        if grant.is_some_and(|g| g.permits(self.topic, subject)) {
            self.first_frame(sender, subject);
            return true;
        }
        self.total += 1;
        let name = shown(sender);
        if let Some(n) = self.forbidden.get_mut(name).and_then(|m| m.get_mut(&subject)) {
            *n += 1;
            return false;
        }
        if self.pairs >= MAX_TRACKED {
            if !self.overflow_logged {
                self.overflow_logged = true;
                tracing::error!(
                    "{} in: refused frames of more than {MAX_TRACKED} peer/subject pairs; \
                     further pairs are counted in the total only and not logged",
                    self.topic.name()
                );
            }
            return false;
        }
        self.pairs += 1;
        self.forbidden
            .entry(name.to_string())
            .or_default()
            .insert(subject, 1);
        let why = match (sender, grant) {
            (None, _) => "its key names no sender".to_string(),
            (Some(_), None) => "this peer is not in [[peers]]".to_string(),
            (Some(_), Some(g)) if !g.topics.contains(&self.topic) => {
                format!("it may not publish {}", self.topic.name())
            }
            (Some(_), Some(g)) => format!("it may publish subjects {} only", g.subjects_text()),
        };
        tracing::error!(
            "{} in: refused the frames of subject {subject} from peer `{name}`: {why} \
             (logged once per peer and subject; counted as forbidden)",
            self.topic.name()
        );
        false
    }

    fn first_frame(&mut self, sender: Option<&str>, subject: u32) {
        let name = shown(sender);
        if self.seen.len() < MAX_TRACKED && !self.seen.contains(name) {
            self.seen.insert(name.to_string());
            tracing::info!(
                "{} in: peer `{name}` publishes (first frame: subject {subject})",
                self.topic.name()
            );
        }
    }

    fn unbound(&mut self, sender: Option<&str>, subject: u32) {
        let name = shown(sender);
        match self.first_sender.get(&subject) {
            Some(first) if first == name => {}
            Some(first) => {
                let warned = self.warned.get(name).is_some_and(|w| w.contains(&subject));
                if !warned && self.pairs < MAX_TRACKED {
                    self.pairs += 1;
                    tracing::warn!(
                        "{} in: subject {subject} also comes from peer `{name}` (first from `{first}`); \
                         both are taken: name who may publish it in [[peers]]",
                        self.topic.name()
                    );
                    self.warned.entry(name.to_string()).or_default().insert(subject);
                }
            }
            None if self.first_sender.len() < MAX_TRACKED => {
                self.first_frame(sender, subject);
                self.first_sender.insert(subject, name.to_string());
            }
            None => {}
        }
    }

    /// Frames refused, all of them.
    pub fn forbidden(&self) -> u64 {
        self.total
    }

    /// Frames refused per peer and subject, sorted.
    pub fn forbidden_frames(&self) -> Vec<ForbiddenFrames> {
        let mut out: Vec<ForbiddenFrames> = self
            .forbidden
            .iter()
            .flat_map(|(peer, m)| {
                m.iter().map(|(&subject, &frames)| ForbiddenFrames {
                    peer: peer.clone(),
                    subject,
                    frames,
                })
            })
            .collect();
        out.sort_by(|a, b| (&a.peer, a.subject).cmp(&(&b.peer, b.subject)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grants() -> Grants {
        Grants {
            peers: vec![
                PeerGrant {
                    name: "floor1".into(),
                    by: ProvenBy::User,
                    subjects: vec![(1, 5)],
                    topics: vec![Topic::Imu],
                },
                PeerGrant {
                    name: "floor2".into(),
                    by: ProvenBy::CommonName,
                    subjects: vec![(11, 11), (13, 15)],
                    topics: vec![Topic::Imu, Topic::Loads],
                },
            ],
        }
    }

    #[test]
    fn peer_names() {
        for ok in [
            "floor1",
            "floor-2",
            "centre.plant-a.example",
            "a_b",
            &"x".repeat(64),
        ] {
            assert!(is_peer_name(ok), "{ok}");
        }
        for bad in [
            "",
            "a/b",
            "a*",
            "$x",
            "a b",
            "@x",
            ".x",
            "a?",
            "a#",
            &"x".repeat(65),
        ] {
            assert!(!is_peer_name(bad), "{bad}");
        }
    }

    #[test]
    fn grants_permit_their_subjects_and_topics_only() {
        let g = grants();
        let (one, two) = (g.peer("floor1").unwrap(), g.peer("floor2").unwrap());
        assert!(one.permits(Topic::Imu, 1) && one.permits(Topic::Imu, 5));
        assert!(!one.permits(Topic::Imu, 6) && !one.permits(Topic::Loads, 1));
        assert!(two.permits(Topic::Loads, 14) && !two.permits(Topic::Loads, 12));
        assert_eq!(two.subjects_text(), "11, 13-15");
        assert!(g.peer("floor3").is_none());
    }

    #[test]
    fn forbidden_frames_are_counted_per_peer_and_subject() {
        let g = grants();
        let mut s = Senders::new(Topic::Imu, Some(&g));
        assert!(s.admit(Some("floor1"), 1));
        for _ in 0..3 {
            assert!(!s.admit(Some("floor2"), 1));
        }
        assert!(!s.admit(Some("mallory"), 2));
        assert!(!s.admit(None, 3));
        assert!(s.admit(Some("floor2"), 11));
        assert_eq!(s.forbidden(), 5);
        assert_eq!(
            s.forbidden_frames(),
            vec![
                ForbiddenFrames {
                    peer: "-".into(),
                    subject: 3,
                    frames: 1
                },
                ForbiddenFrames {
                    peer: "floor2".into(),
                    subject: 1,
                    frames: 3
                },
                ForbiddenFrames {
                    peer: "mallory".into(),
                    subject: 2,
                    frames: 1
                },
            ]
        );
        let mut loads = Senders::new(Topic::Loads, Some(&g));
        assert!(!loads.admit(Some("floor1"), 1), "floor1 may not publish loads");
    }

    #[test]
    fn the_tracked_pairs_are_bounded() {
        let g = grants();
        let mut s = Senders::new(Topic::Imu, Some(&g));
        for subject in 100..100 + 2 * MAX_TRACKED as u32 {
            assert!(!s.admit(Some("floor2"), subject));
        }
        assert_eq!(s.forbidden(), 2 * MAX_TRACKED as u64);
        assert_eq!(s.forbidden_frames().len(), MAX_TRACKED);
    }

    #[test]
    fn without_peers_every_frame_is_taken() {
        let mut s = Senders::new(Topic::Imu, None);
        assert!(s.admit(Some("floor1"), 1));
        assert!(s.admit(Some("floor2"), 1));
        assert!(s.admit(None, 1));
        assert_eq!(s.forbidden(), 0);
    }

    #[test]
    fn the_acl_binds_each_identity_to_its_keys() {
        let acl = access_control("plant", &["floor1".into(), "bad name".into()], &grants());
        let text = acl.to_string();
        assert!(text.contains("ergostream/plant/*/*/floor1"), "{text}");
        assert!(text.contains("ergostream/plant/*/*/floor2"), "{text}");
        assert!(!text.contains("bad name"), "{text}");
        assert_eq!(acl["default_permission"], "deny");
        // Zenoh takes it.
        let mut c = ::zenoh::Config::default();
        c.insert_json5("access_control", &text).unwrap();
    }

    #[test]
    fn common_name_of_a_certificate() {
        // Signed by a CA "CN=site CA", subject "/O=site/CN=floor-2/CN=second" (EC P-256):
        // the subject's first common name, not the issuer's.
        let pem = "-----BEGIN CERTIFICATE-----
MIIBPjCB5QIUcoEXNGZkYfgBmWFb5je8HBiUPskwCgYIKoZIzj0EAwIwEjEQMA4G
A1UEAwwHc2l0ZSBDQTAeFw0yNjEyMjQxOTA5MTlaFw0zNjEyMjExOTA5MTlaMDIx
DTALBgNVBAoMBHNpdGUxEDAOBgNVBAMMB2Zsb29yLTIxDzANBgNVBAMMBnNlY29u
ZDBZMBMGByqGSM49AgEGCCqGSM49AwEHA0IABD7w13jaGOVirBe0J0c3R2X/dd5m
54GJvi7wTwfTnZvioz8crpYRfMfLXaIHV6bE9YFN+79a7p5MxKYJdp86XuEwCgYI
KoZIzj0EAwIDSAAwRQIgTZ6wenBqaZGJolhldQSIk2Xe2dI2XdtsE2PTVRBLvo4C
IQC9W0igHpEVLVbUbFmkdLPTQeuUj3sElah8PZTchM3+mQ==
-----END CERTIFICATE-----";
        assert_eq!(certificate_common_name(pem).as_deref(), Some("floor-2"));
        assert_eq!(certificate_common_name("no certificate"), None);
        assert_eq!(
            certificate_common_name("-----BEGIN CERTIFICATE-----\n!!\n-----END CERTIFICATE-----"),
            None
        );
    }
}
