//! The Xsens MVN real-time network stream (UDP) as live IMU frames.
//!
//! Written from Xsens' "MVN real-time network streaming protocol specification"
//! (layout in [`datagram`]). The bridge listens on a UDP address (MVN's default port
//! is 9763), reassembles each character's samples ([`reassembly`]), turns them into
//! `ImuFrame`s ([`frames`]) and publishes them on `Topic::Imu` of the character's
//! subject, with the event notification the service's ingest waits on.
//!
//! - Data: tracker (sensor) orientation and free acceleration, type 23, when the
//!   character sends it (`DataChoice::Auto`); else segment orientations, type 02, as
//!   sensors aligned with their segments (calibration then sees identity mountings),
//!   with zero free acceleration marked `status::NO_FREE_ACC`. Sites come from
//!   `model::mvn::site_of_segment`; segments without a site are skipped.
//! - Rates: neither type carries angular velocity; each is derived from the previous
//!   sample's orientation (backward difference, sensor frame) and marked
//!   `status::GYRO_DERIVED`; zero after a gap.
//! - Sequence: sample counter − the character's first sample counter (gaps are lost
//!   samples). `timestamp_ns`: CLOCK_MONOTONIC when the sample's first datagram
//!   arrived, so the service's latencies are measured from arrival.
//! - Bad input (garbage, duplicates, reordering, loss, unknown characters) is counted
//!   and logged with the datagram number and field, never fatal. The counters go to
//!   the log every [`STATUS_EVERY`] and are returned at the end.
//!
//! The stream is unauthenticated: anyone who can send UDP to the listening address
//! can inject frames. The default address is the loopback one; listen on a LAN
//! address only on a network you trust.

pub mod datagram;
pub mod frames;
pub mod reassembly;

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ergostream_proto::{ImuFrame, Topic};

pub use frames::{Bridge, DataChoice, Subjects, Summary};

use crate::ipc::{IpcError, IpcSettings, IpcSetupError, StreamPublisher};
use crate::support::clock::monotonic_ns;

/// MVN's default streaming address on this host.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:9763";
/// How often the counters are logged.
pub const STATUS_EVERY: Duration = Duration::from_secs(10);
/// Longest a receive waits before held samples and the stop request are looked at.
const RECEIVE_TIMEOUT: Duration = Duration::from_millis(5);
/// Socket receive buffer asked for (bursts of a whole suit at 240 Hz, several
/// characters), bytes; the kernel may cap it (`net.core.rmem_max`).
const RECEIVE_BUFFER_BYTES: libc::c_int = 4 << 20;
/// Datagrams read from the queue after a stop request, at most.
const MAX_DRAINED: usize = 65_536;
/// Largest UDP payload.
const MAX_DATAGRAM: usize = 65536;

/// Where to listen and what to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct MvnConfig {
    pub listen: SocketAddr,
    pub subjects: Subjects,
    pub data: DataChoice,
}

/// Why the bridge could not run (bad datagrams never are).
#[derive(Debug, thiserror::Error)]
pub enum MvnError {
    #[error("listening on udp {addr}")]
    Bind {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("udp socket")]
    Socket(#[source] std::io::Error),
    #[error("publishing character {character} as subject {subject}")]
    Publisher {
        character: u8,
        subject: u32,
        #[source]
        source: IpcSetupError,
    },
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

fn enlarge_receive_buffer(socket: &UdpSocket) {
    use std::os::fd::AsRawFd;
    let size = RECEIVE_BUFFER_BYTES;
    // SAFETY: setsockopt on an open socket with a pointer to a c_int and its size.
    let r = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&size as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r != 0 {
        tracing::debug!("SO_RCVBUF: {}", std::io::Error::last_os_error());
    }
}

/// Publishers by character, opened when a character's first frame is ready.
struct Publishers {
    node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    by_character: Vec<Option<StreamPublisher<ImuFrame>>>,
    errors: u64,
    /// Frames dropped for values beyond the plausibility bounds.
    implausible: u64,
}

impl Publishers {
    fn publish(&mut self, bridge: &mut Bridge) -> Result<(), MvnError> {
        for r in bridge.ready() {
            if let Err(e) = ergostream_proto::plausible::check_frame(&r.frame) {
                self.implausible += 1;
                if self.implausible <= 5 || self.implausible.is_multiple_of(1000) {
                    tracing::warn!(
                        "character {} (subject {}), sample {}: {e}; frame dropped ({} so far)",
                        r.character,
                        r.subject,
                        r.frame.sequence,
                        self.implausible
                    );
                }
                continue;
            }
            let slot = &mut self.by_character[usize::from(r.character)];
            if slot.is_none() {
                let p = StreamPublisher::new(&self.node, Topic::Imu, r.subject).map_err(|source| {
                    MvnError::Publisher {
                        character: r.character,
                        subject: r.subject,
                        source,
                    }
                })?;
                tracing::info!(
                    "character {} publishes as subject {} on {}",
                    r.character,
                    r.subject,
                    Topic::Imu.service_name(r.subject)
                );
                *slot = Some(p);
            }
            if let Some(p) = slot {
                if let Err(e) = p.send(&r.frame) {
                    self.errors += 1;
                    if self.errors <= 5 || self.errors.is_multiple_of(1000) {
                        tracing::warn!("{}", crate::support::text::error_chain(&e));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Runs the bridge until `stop` turns true (checked at least every 5 ms and when a
/// signal interrupts the receive). `listening` hears the bound address (port 0
/// binds a free one). Returns every counter.
pub fn run(
    config: &MvnConfig,
    settings: &IpcSettings,
    stop: &AtomicBool,
    listening: impl FnOnce(SocketAddr),
) -> Result<Summary, MvnError> {
    let socket = UdpSocket::bind(config.listen).map_err(|source| MvnError::Bind {
        addr: config.listen,
        source,
    })?;
    enlarge_receive_buffer(&socket);
    socket
        .set_read_timeout(Some(RECEIVE_TIMEOUT))
        .map_err(MvnError::Socket)?;
    let local = socket.local_addr().map_err(MvnError::Socket)?;
    let node = settings.node(&format!("ergostream-bridge-mvn-{}", std::process::id()))?;
    let mut publishers = Publishers {
        node,
        by_character: (0..256).map(|_| None).collect(),
        errors: 0,
        implausible: 0,
    };
    let mut bridge = Bridge::new(&config.subjects, config.data);
    if !local.ip().is_loopback() {
        tracing::warn!("udp {local}: the MVN stream is unauthenticated; anyone who can reach this address can send frames");
    }
    tracing::info!("listening for MVN datagrams on udp {local}");
    listening(local);
    let mut buf = vec![0u8; MAX_DATAGRAM];
    let mut last_tick = monotonic_ns();
    let mut last_status = Instant::now();
    let mut receive_errors = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match socket.recv_from(&mut buf) {
            Ok((len, peer)) => bridge.datagram(&buf[..len], monotonic_ns(), Some(peer)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) => {}
            Err(e) => {
                // Not input: a socket error (ICMP reports and the like); keep listening.
                receive_errors += 1;
                if receive_errors <= 5 || receive_errors.is_multiple_of(1000) {
                    tracing::warn!("udp {local}: receiving: {e} ({receive_errors} so far)");
                }
                std::thread::sleep(RECEIVE_TIMEOUT);
            }
        }
        let now = monotonic_ns();
        if now.saturating_sub(last_tick) >= RECEIVE_TIMEOUT.as_nanos() as u64 {
            bridge.tick(now);
            last_tick = now;
        }
        publishers.publish(&mut bridge)?;
        if last_status.elapsed() >= STATUS_EVERY {
            last_status = Instant::now();
            tracing::info!("{}", bridge.status_line());
        }
    }
    // What arrived before the stop still counts: the queue is read to its end (at most
    // a receive buffer's worth, so a sender that keeps sending cannot hold the stop up).
    if socket.set_nonblocking(true).is_ok() {
        for _ in 0..MAX_DRAINED {
            let Ok((len, peer)) = socket.recv_from(&mut buf) else {
                break;
            };
            bridge.datagram(&buf[..len], monotonic_ns(), Some(peer));
            publishers.publish(&mut bridge)?;
        }
    }
    bridge.finish();
    publishers.publish(&mut bridge)?;
    let mut summary = bridge.summary();
    summary.publish_errors = publishers.errors;
    summary.implausible = publishers.implausible;
    Ok(summary)
}

crate::ipc::ipc_error_from!(MvnError);
