//! Updates for the pages, at their own rates: each message is built once per tick and
//! handed to every browser showing that page through its bounded queue. A browser
//! that does not keep up (its queue full) loses that update, only it; the dashboard
//! counts what it lost, tells it so, and sends it the whole 30 s history once it has
//! room again, so its charts have no silent holes.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::ws::Utf8Bytes;
use serde::Serialize;
use tokio::sync::mpsc;

use super::state::{judged, severity, AlertRow, Hub, SourceState, SubjectState};
use super::DashboardConfig;
use crate::dynamics::{forward_kinematics, Data, Pose};
use crate::model::Model;
use crate::pipeline::monitor::{Levels, Quantity};
use crate::support::clock::monotonic_ns;

/// What a browser watches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Nothing,
    Overview,
    Subject(u32),
}

struct Client {
    id: u64,
    view: View,
    tx: mpsc::Sender<Utf8Bytes>,
    /// Updates lost because the queue was full.
    dropped: u64,
    /// `dropped` as last told to the browser.
    told: u64,
    /// The next update must carry the whole history (new view, or updates lost).
    resync: bool,
}

/// The browsers connected, with their queues.
#[derive(Default)]
pub struct Clients {
    inner: Mutex<ClientList>,
}

#[derive(Default)]
struct ClientList {
    next: u64,
    list: Vec<Client>,
}

impl Clients {
    fn lock(&self) -> std::sync::MutexGuard<'_, ClientList> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Registers a browser; its updates go to `tx`.
    pub fn add(&self, tx: mpsc::Sender<Utf8Bytes>) -> u64 {
        let mut c = self.lock();
        c.next += 1;
        let id = c.next;
        c.list.push(Client {
            id,
            view: View::Nothing,
            tx,
            dropped: 0,
            told: 0,
            resync: true,
        });
        id
    }

    pub fn remove(&self, id: u64) {
        self.lock().list.retain(|c| c.id != id);
    }

    pub fn set_view(&self, id: u64, view: View) {
        if let Some(c) = self.lock().list.iter_mut().find(|c| c.id == id) {
            c.view = view;
            c.resync = true;
        }
    }

    pub fn len(&self) -> usize {
        self.lock().list.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Updates dropped for browser `id` so far.
    pub fn dropped(&self, id: u64) -> Option<u64> {
        self.lock().list.iter().find(|c| c.id == id).map(|c| c.dropped)
    }
}

/// Hands `msg` to a client's queue; false (and counted) when it is full.
fn offer(c: &mut Client, msg: &Utf8Bytes) -> bool {
    match c.tx.try_send(msg.clone()) {
        Ok(()) => true,
        Err(mpsc::error::TrySendError::Full(_)) => {
            c.dropped += 1;
            c.resync = true;
            false
        }
        Err(mpsc::error::TrySendError::Closed(_)) => false,
    }
}

fn text<T: Serialize>(v: &T) -> Utf8Bytes {
    Utf8Bytes::from(serde_json::to_string(v).unwrap_or_else(|_| "{}".into()))
}

/// A pair of levels for the pages (null when absent).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct LevelsOut {
    pub warning: Option<f64>,
    pub critical: Option<f64>,
}

impl From<Levels> for LevelsOut {
    fn from(l: Levels) -> Self {
        LevelsOut {
            warning: l.warning,
            critical: l.critical,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct AlertOut {
    /// 0 extension, 1 lateral flexion, 2 twist, 3 compression.
    pub quantity: u32,
    /// 1 warning, 2 critical.
    pub severity: u32,
    pub level: f64,
    /// s from the subject's time base.
    pub start_s: f64,
    /// The service's clock (estimate time), ns.
    pub start_ns: u64,
    /// null while running.
    pub end_s: Option<f64>,
    pub peak: f64,
    pub impulse: f64,
    pub duration_s: f64,
}

fn alert_out(s: &SubjectState, r: &AlertRow) -> AlertOut {
    AlertOut {
        quantity: r.quantity,
        severity: r.severity,
        level: r.level,
        start_s: s.seconds(r.start_ns),
        start_ns: r.start_ns,
        end_s: (!r.running()).then(|| s.seconds(r.end_ns)),
        peak: r.peak,
        impulse: r.impulse,
        duration_s: r.duration_s,
    }
}

/// One tile of the overview.
#[derive(Debug, Clone, Serialize)]
pub struct Tile {
    pub id: u32,
    pub state: SourceState,
    pub sequence: Option<u64>,
    /// N m
    pub extension: Option<f64>,
    /// N
    pub compression: Option<f64>,
    /// 0 fine, 1 warning, 2 critical.
    pub extension_severity: u8,
    pub compression_severity: u8,
    pub extension_levels: LevelsOut,
    pub compression_levels: LevelsOut,
    pub hand_load_kg: Option<f64>,
    pub alert: Option<AlertOut>,
    pub lifts: Option<u64>,
    /// N m s
    pub extension_impulse: Option<f64>,
    pub seconds_above_warning: Option<f64>,
}

pub fn tile(s: &SubjectState, now_ns: u64) -> Tile {
    let l = s.latest.as_ref();
    let c = s.cumulative.as_ref();
    let ext_levels = s.limits.levels(Quantity::Extension);
    let comp_levels = s.limits.levels(Quantity::Compression);
    Tile {
        id: s.id,
        state: s.state(now_ns),
        sequence: l.map(|l| l.sequence),
        extension: l.map(|l| l.extension_nm),
        compression: l.map(|l| l.compression_n),
        extension_severity: l.map_or(0, |l| severity(ext_levels, l.extension_nm)),
        compression_severity: l.map_or(0, |l| severity(comp_levels, l.compression_n)),
        extension_levels: ext_levels.into(),
        compression_levels: comp_levels.into(),
        hand_load_kg: l.map(|l| l.hand_load_kg),
        alert: s.running_alert().map(|r| alert_out(s, r)),
        lifts: c.map(|c| c.lifts),
        extension_impulse: c.map(|c| c.extension_impulse_nms),
        seconds_above_warning: c.map(|c| c.seconds_above_warning),
    }
}

#[derive(Serialize)]
struct OverviewMsg<'a> {
    r#type: &'static str,
    tiles: &'a [Tile],
}

#[derive(Serialize)]
struct CumulativeOut {
    lifts: u64,
    extension_impulse: f64,
    seconds_above_warning: f64,
    peak_compression: f64,
    peak_extension: f64,
}

/// One update of a subject's page.
#[derive(Serialize)]
struct SubjectMsg<'a> {
    r#type: &'static str,
    id: u32,
    state: SourceState,
    /// true: `samples` is the whole history, replacing what the page holds.
    reset: bool,
    sequence: Option<u64>,
    /// IMU frame time of the latest loads, ns (the service's clock).
    frame_ns: Option<u64>,
    /// s from the time base.
    t_s: Option<f64>,
    /// Latest extension, lateral flexion, twist (N m), compression (N).
    values: Option<[f64; 4]>,
    /// Severity (0, 1, 2) of each of `values` against its levels.
    severities: [u8; 4],
    hand_load_kg: Option<f64>,
    flags: u32,
    /// `[t_s, extension, lateral flexion, twist, compression]` since the last update.
    samples: &'a [[f32; 5]],
    /// null when unchanged since the last update.
    alerts: Option<Vec<AlertOut>>,
    cumulative: Option<CumulativeOut>,
    /// Frame origins in frame 0 (x left, y up, z forward), mm, frame order.
    figure: &'a [[i32; 3]],
    /// Sequence of the joint frame the figure was drawn from.
    figure_sequence: u64,
    /// Loads frames the dashboard missed.
    lost: u64,
}

/// Builds the messages; owns the forward-kinematics scratch.
pub struct Pusher {
    model: Arc<Model>,
    data: Data,
    figure: Vec<[i32; 3]>,
    samples: Vec<[f32; 5]>,
    tiles: Vec<Tile>,
    overview_every: u32,
    tick: Duration,
    /// Per subject: history cursor and alert-log length sent last.
    cursors: ahash::AHashMap<u32, (u64, usize, Option<AlertRow>)>,
}

impl Pusher {
    pub fn new(config: &DashboardConfig, model: Arc<Model>) -> Self {
        let tick = Duration::from_secs_f64(1.0 / config.subject_hz);
        let overview_every = (config.subject_hz / config.overview_hz).round().max(1.0) as u32;
        Pusher {
            data: Data::new(&model),
            figure: vec![[0; 3]; model.n_frames()],
            samples: Vec::with_capacity(super::state::HISTORY_FRAMES),
            tiles: Vec::new(),
            model,
            overview_every,
            tick,
            cursors: Default::default(),
        }
    }

    pub fn overview(&mut self, hub: &Hub) -> Utf8Bytes {
        let now = monotonic_ns();
        self.tiles.clear();
        self.tiles.extend(hub.subjects.iter().map(|s| tile(s, now)));
        text(&OverviewMsg {
            r#type: "overview",
            tiles: &self.tiles,
        })
    }

    /// A subject's update: the whole history when `reset`, else what is new since the
    /// last update built for it.
    pub fn subject(&mut self, s: &SubjectState, reset: bool) -> Utf8Bytes {
        let now = monotonic_ns();
        let (cursor, alerts_sent, last_alert) = self.cursors.get(&s.id).copied().unwrap_or((0, 0, None));
        self.samples.clear();
        let since = if reset { 0 } else { cursor };
        self.samples.extend(s.history.since(since).map(|p| {
            [
                s.seconds(p.t_ns) as f32,
                p.values[0],
                p.values[1],
                p.values[2],
                p.values[3],
            ]
        }));
        let alerts_changed = s.alerts.len() != alerts_sent || s.alerts.back().copied() != last_alert;
        let alerts = (reset || alerts_changed).then(|| s.alerts.iter().map(|r| alert_out(s, r)).collect());
        if !reset {
            self.cursors
                .insert(s.id, (s.history.pushed, s.alerts.len(), s.alerts.back().copied()));
        }
        forward_kinematics(&self.model, &mut self.data, &s.q, &Pose::identity());
        for (p, pose) in self.figure.iter_mut().zip(&self.data.world_from_frame) {
            let t = pose.translation * 1000.0;
            *p = [t.x.round() as i32, t.y.round() as i32, t.z.round() as i32];
        }
        let l = s.latest.as_ref();
        let values = l.map(|l| [l.extension_nm, l.lateral_flexion_nm, l.twist_nm, l.compression_n]);
        let mut severities = [0u8; 4];
        if let Some(v) = values {
            for (k, q) in Quantity::L5S1.into_iter().enumerate() {
                severities[k] = severity(s.limits.levels(q), judged(q, v[k]));
            }
        }
        text(&SubjectMsg {
            r#type: "subject",
            id: s.id,
            state: s.state(now),
            reset,
            sequence: l.map(|l| l.sequence),
            frame_ns: l.map(|l| l.frame_ns),
            t_s: l.map(|l| s.seconds(l.t_ns)),
            values,
            severities,
            hand_load_kg: l.map(|l| l.hand_load_kg),
            flags: l.map_or(0, |l| l.flags),
            samples: &self.samples,
            alerts,
            cumulative: s.cumulative.map(|c| CumulativeOut {
                lifts: c.lifts,
                extension_impulse: c.extension_impulse_nms,
                seconds_above_warning: c.seconds_above_warning,
                peak_compression: c.peak_compression_n,
                peak_extension: c.peak_extension_nm,
            }),
            figure: &self.figure,
            figure_sequence: s.q_sequence,
            lost: s.loads_lost,
        })
    }
}

/// `{"type":"dropped","count":n}`: updates this browser lost so far.
fn dropped_msg(n: u64) -> Utf8Bytes {
    Utf8Bytes::from(format!("{{\"type\":\"dropped\",\"count\":{n}}}"))
}

/// One tick: builds each page's update once and offers it to its browsers.
pub fn tick(p: &mut Pusher, hub: &Mutex<Hub>, clients: &Clients, n: u64) {
    let mut list = clients.lock();
    if list.list.is_empty() {
        return;
    }
    let hub = hub.lock().unwrap_or_else(|e| e.into_inner());
    let overview_due = n.is_multiple_of(p.overview_every as u64);
    let mut overview: Option<Utf8Bytes> = None;
    // Subjects with a page open: (id, update) built once per tick.
    let mut updates: Vec<(u32, Utf8Bytes)> = Vec::new();
    for c in list.list.iter_mut() {
        if c.told != c.dropped && c.tx.capacity() > 1 {
            let m = dropped_msg(c.dropped);
            if offer(c, &m) {
                c.told = c.dropped;
            }
        }
        match c.view {
            View::Nothing => {}
            View::Overview => {
                if overview_due || c.resync {
                    let m = overview.get_or_insert_with(|| p.overview(&hub)).clone();
                    if offer(c, &m) {
                        c.resync = false;
                    }
                }
            }
            View::Subject(id) => {
                let Some(s) = hub.get(id) else { continue };
                if c.resync {
                    // Only when it has room: a full queue would drop it again.
                    if c.tx.capacity() > 0 {
                        let m = p.subject(s, true);
                        if offer(c, &m) {
                            c.resync = false;
                        }
                    } else {
                        c.dropped += 1;
                    }
                    continue;
                }
                let m = match updates.iter().find(|(i, _)| *i == id) {
                    Some((_, m)) => m.clone(),
                    None => {
                        let m = p.subject(s, false);
                        updates.push((id, m.clone()));
                        m
                    }
                };
                offer(c, &m);
            }
        }
    }
}

/// Ticks at the subject pages' rate until `stop`.
pub async fn run(mut p: Pusher, hub: Arc<Mutex<Hub>>, clients: Arc<Clients>, stop: Arc<AtomicBool>) {
    let mut every = tokio::time::interval(p.tick);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut n = 0u64;
    while !stop.load(Ordering::Relaxed) {
        every.tick().await;
        tick(&mut p, &hub, &clients, n);
        n += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_for_that_client_only_and_asks_for_a_resync() {
        let clients = Clients::default();
        let (slow_tx, _slow_rx) = mpsc::channel(2);
        let (fast_tx, mut fast_rx) = mpsc::channel(2);
        let slow = clients.add(slow_tx);
        let fast = clients.add(fast_tx);
        clients.set_view(slow, View::Overview);
        clients.set_view(fast, View::Overview);
        let model = Arc::new(Model::preset("paper").unwrap());
        let mut config = DashboardConfig::new(
            "127.0.0.1:0".parse().unwrap(),
            super::super::Subjects {
                listed: vec![(1, Default::default())],
                gateway: None,
                every_seen: false,
                default_limits: Default::default(),
            },
        );
        config.overview_hz = 25.0;
        let mut p = Pusher::new(&config, model.clone());
        let mut hub = Hub::default();
        hub.add(1, Default::default(), model.nv());
        let hub = Mutex::new(hub);
        for n in 0..10 {
            tick(&mut p, &hub, &clients, n);
            while fast_rx.try_recv().is_ok() {}
        }
        assert_eq!(clients.dropped(fast), Some(0));
        assert_eq!(clients.dropped(slow), Some(8));
    }
}
