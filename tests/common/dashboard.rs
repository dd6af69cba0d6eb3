//! A dashboard served in the test's own process, on a free loopback port, stopped and
//! joined when dropped.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use ergostream::dashboard::{serve_on, DashboardConfig};
use ergostream::ipc::IpcSettings;

use super::procs::Prefix;

pub struct Dashboard {
    pub addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    _prefix: Arc<Prefix>,
}

impl Drop for Dashboard {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            t.join().expect("the dashboard thread ends");
        }
    }
}

/// Serves `config` (its `listen` address; port 0 for a free one) on `prefix`.
pub fn start(prefix: Arc<Prefix>, config: DashboardConfig) -> Dashboard {
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
    let thread = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::bind(config.listen).await.unwrap();
            let addr = listener.local_addr().unwrap();
            let model = Arc::new(ergostream::model::Model::preset("paper").unwrap());
            let shutdown = async move {
                let _ = stop_rx.await;
            };
            serve_on(
                listener,
                config,
                model,
                settings,
                shutdown,
                |a| addr_tx.send(a).unwrap(),
                addr,
            )
            .await
            .expect("the dashboard serves");
        });
    });
    let addr = addr_rx
        .recv_timeout(Duration::from_secs(20))
        .expect("the dashboard listens");
    Dashboard {
        addr,
        stop: Some(stop_tx),
        thread: Some(thread),
        _prefix: prefix,
    }
}
