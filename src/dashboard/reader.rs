//! The dashboard's only contact with the service: a thread that reads the subjects'
//! topics into the [`Hub`] every poll period, and publishes the control requests the
//! pages make (when allowed). It reads on a timer instead of waking on every sample:
//! fifty subjects at 100 Hz on five topics would wake it 25 000 times a second, while a
//! 20 ms poll reads the same frames in 50 wakes (the topics buffer 0.64 s). Its
//! per-subject readers have no event listener at all.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LoadFrame, Topic,
};
use iceoryx2::prelude::{ipc, Node, ZeroCopySend};

use super::state::Hub;
use super::Subjects;
use crate::ipc::{
    GatewayPublisher, GatewaySubscriber, IpcError, IpcSettings, PolledSubscriber, StreamPublisher,
};
use crate::pipeline::monitor::Limits;
use crate::support::clock::monotonic_ns;

/// A request from a page to the service.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlRequest {
    Calibrate { subject: u32 },
    HandLoad { subject: u32, kg: f64 },
}

/// One subject's own topics.
struct SubjectStreams {
    id: u32,
    imu: PolledSubscriber<ImuFrame>,
    joints: PolledSubscriber<JointFrame>,
    loads: PolledSubscriber<LoadFrame>,
    alerts: PolledSubscriber<AlertEvent>,
    cumulative: PolledSubscriber<CumulativeLoad>,
}

/// A gateway's topics (every subject in each sample).
struct GatewayStreams {
    imu: GatewaySubscriber<ImuFrame>,
    joints: GatewaySubscriber<JointFrame>,
    loads: GatewaySubscriber<LoadFrame>,
    alerts: GatewaySubscriber<AlertEvent>,
    cumulative: GatewaySubscriber<CumulativeLoad>,
}

enum Streams {
    PerSubject(Vec<SubjectStreams>),
    Gateway {
        name: String,
        streams: Box<GatewayStreams>,
    },
}

/// Publishers of the control requests, made on first use and kept (a message leaves
/// with its publisher, and the service reads its input topics with each IMU frame).
#[derive(Default)]
struct Controls {
    calibrate: ahash::AHashMap<u32, StreamPublisher<Control>>,
    hand_load: ahash::AHashMap<u32, StreamPublisher<HandLoad>>,
    gateway_calibrate: Option<GatewayPublisher<Control>>,
    gateway_hand_load: Option<GatewayPublisher<HandLoad>>,
}

fn stream_publisher<'a, T: Debug + ZeroCopySend + Copy + 'static>(
    map: &'a mut ahash::AHashMap<u32, StreamPublisher<T>>,
    node: &Node<ipc::Service>,
    topic: Topic,
    subject: u32,
) -> Result<&'a StreamPublisher<T>, IpcError> {
    if !map.contains_key(&subject) {
        map.insert(subject, StreamPublisher::new(node, topic, subject)?);
    }
    Ok(&map[&subject])
}

impl Controls {
    fn send(
        &mut self,
        node: &Node<ipc::Service>,
        gateway: Option<&str>,
        r: ControlRequest,
    ) -> Result<(), IpcError> {
        let now = monotonic_ns();
        match (r, gateway) {
            (ControlRequest::Calibrate { subject }, g) => {
                let m = Control {
                    timestamp_ns: now,
                    subject_id: subject,
                    command: Control::CALIBRATE,
                };
                match g {
                    Some(g) => {
                        if self.gateway_calibrate.is_none() {
                            self.gateway_calibrate = Some(GatewayPublisher::new(node, Topic::Control, g)?);
                        }
                        self.gateway_calibrate
                            .as_ref()
                            .map_or(Ok(()), |p| Ok(p.send(&[m])?))
                    }
                    None => stream_publisher(&mut self.calibrate, node, Topic::Control, subject)?
                        .send(&m)
                        .map(|_| ())
                        .map_err(IpcError::from),
                }
            }
            (ControlRequest::HandLoad { subject, kg }, g) => {
                let m = HandLoad {
                    timestamp_ns: now,
                    subject_id: subject,
                    reserved: 0,
                    kg,
                };
                match g {
                    Some(g) => {
                        if self.gateway_hand_load.is_none() {
                            self.gateway_hand_load = Some(GatewayPublisher::new(node, Topic::HandLoad, g)?);
                        }
                        self.gateway_hand_load
                            .as_ref()
                            .map_or(Ok(()), |p| Ok(p.send(&[m])?))
                    }
                    None => stream_publisher(&mut self.hand_load, node, Topic::HandLoad, subject)?
                        .send(&m)
                        .map(|_| ())
                        .map_err(IpcError::from),
                }
            }
        }
    }
}

/// What the reader thread needs.
pub struct ReaderSetup {
    pub settings: IpcSettings,
    pub subjects: Subjects,
    pub nv: usize,
    pub poll: Duration,
}

fn open(node: &Node<ipc::Service>, subjects: &Subjects) -> Result<Streams, IpcError> {
    Ok(match &subjects.gateway {
        Some(g) => Streams::Gateway {
            name: g.clone(),
            streams: Box::new(GatewayStreams {
                imu: GatewaySubscriber::new(node, Topic::Imu, g)?,
                joints: GatewaySubscriber::new(node, Topic::Joints, g)?,
                loads: GatewaySubscriber::new(node, Topic::Loads, g)?,
                alerts: GatewaySubscriber::new(node, Topic::Alerts, g)?,
                cumulative: GatewaySubscriber::new(node, Topic::Cumulative, g)?,
            }),
        },
        None => Streams::PerSubject(
            subjects
                .listed
                .iter()
                .map(|&(id, _)| {
                    Ok(SubjectStreams {
                        id,
                        imu: PolledSubscriber::new(node, Topic::Imu, id)?,
                        joints: PolledSubscriber::new(node, Topic::Joints, id)?,
                        loads: PolledSubscriber::new(node, Topic::Loads, id)?,
                        alerts: PolledSubscriber::new(node, Topic::Alerts, id)?,
                        cumulative: PolledSubscriber::new(node, Topic::Cumulative, id)?,
                    })
                })
                .collect::<Result<_, IpcError>>()?,
        ),
    })
}

/// Reads every waiting sample of one per-subject topic, in place.
fn drain<T: Debug + ZeroCopySend + Copy + 'static>(sub: &PolledSubscriber<T>, mut on: impl FnMut(&T)) {
    while let Ok(Some(sample)) = sub.subscriber.receive() {
        on(&sample);
    }
}

/// Reads every waiting slice of one gateway topic, in place.
fn drain_gateway<T: Debug + ZeroCopySend + Copy + 'static>(
    sub: &GatewaySubscriber<T>,
    mut on: impl FnMut(&T),
) {
    let _ = sub.drain_events();
    while let Ok(Some(slice)) = sub.receive() {
        slice.values().iter().for_each(&mut on);
    }
}

/// Subject of a gateway element, added when the dashboard shows every subject it sees.
fn subject_of<'a>(
    hub: &'a mut Hub,
    id: u32,
    subjects: &Subjects,
    nv: usize,
) -> Option<&'a mut super::state::SubjectState> {
    if hub.get(id).is_none() && subjects.every_seen && hub.subjects.len() < super::MAX_SUBJECTS {
        let limits: Limits = subjects.default_limits;
        return Some(hub.add(id, limits, nv));
    }
    hub.get_mut(id)
}

fn poll(streams: &Streams, hub: &Mutex<Hub>, subjects: &Subjects, nv: usize) {
    let now = monotonic_ns();
    let mut hub = hub.lock().unwrap_or_else(|e| e.into_inner());
    match streams {
        Streams::PerSubject(list) => {
            for s in list {
                let Some(st) = hub.get_mut(s.id) else { continue };
                drain(&s.imu, |_| st.on_imu(now));
                drain(&s.joints, |f| st.on_joints(f));
                drain(&s.loads, |f| st.on_loads(f, now));
                drain(&s.alerts, |a| st.on_alert(a));
                drain(&s.cumulative, |c| st.on_cumulative(c));
            }
        }
        Streams::Gateway { streams: g, .. } => {
            drain_gateway(&g.imu, |f| {
                if let Some(st) = subject_of(&mut hub, f.subject_id, subjects, nv) {
                    st.on_imu(now)
                }
            });
            drain_gateway(&g.joints, |f| {
                if let Some(st) = subject_of(&mut hub, f.subject_id, subjects, nv) {
                    st.on_joints(f)
                }
            });
            drain_gateway(&g.loads, |f| {
                if let Some(st) = subject_of(&mut hub, f.subject_id, subjects, nv) {
                    st.on_loads(f, now)
                }
            });
            drain_gateway(&g.alerts, |a| {
                if let Some(st) = subject_of(&mut hub, a.subject_id, subjects, nv) {
                    st.on_alert(a)
                }
            });
            drain_gateway(&g.cumulative, |c| {
                if let Some(st) = subject_of(&mut hub, c.subject_id, subjects, nv) {
                    st.on_cumulative(c)
                }
            });
        }
    }
}

/// Opens the topics (reporting the outcome on `ready`), then reads them every
/// `setup.poll` and publishes `controls` until `stop`.
pub fn run(
    setup: ReaderSetup,
    hub: Arc<Mutex<Hub>>,
    controls: Receiver<ControlRequest>,
    stop: Arc<AtomicBool>,
    ready: std::sync::mpsc::Sender<Result<(), IpcError>>,
) {
    let opened = setup
        .settings
        .node(&format!("ergostream-dashboard-{}", std::process::id()))
        .map_err(IpcError::from)
        .and_then(|node| open(&node, &setup.subjects).map(|s| (node, s)));
    let (node, streams) = match opened {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let gateway = match &streams {
        Streams::Gateway { name, .. } => Some(name.clone()),
        Streams::PerSubject(_) => None,
    };
    let mut publishers = Controls::default();
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        poll(&streams, &hub, &setup.subjects, setup.nv);
        while let Ok(r) = controls.try_recv() {
            match publishers.send(&node, gateway.as_deref(), r) {
                Ok(()) => tracing::info!(?r, "control request published"),
                Err(e) => {
                    tracing::warn!(?r, error = %crate::support::text::error_chain(&e), "control request not published")
                }
            }
        }
        crate::ipc::sweep_dead_nodes(&node);
        next += setup.poll;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
}
