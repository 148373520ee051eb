//! The controller's settings thread: requests are decided by [`SettingsDesk`] (library code
//! with unit tests, which also builds the controllers to switch to: that allocates, so it is
//! here and not in the cycle); a valid set goes to the cycle through a bounded channel and is
//! answered only once the cycle has installed it, with the k it holds from. The replaced
//! controllers come back to be dropped here. As with the plant's parameters, there is no
//! time-out on the hand-over: a set is either installed at the cycle's next boundary or, if the
//! cycle stops first, reported as not applied. Each installed set is then published on the
//! deployment's settings-change stream (its k and the TOML it named), which the monitor
//! reports and records, so that `monitor replay` installs it at the same k.

use controller::settings::{Decision, SettingsDesk, Switch};
use controller::Controller;
use protocol::{SettingsChange, SettingsRequest, SettingsResponse};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use transport::deployment::{self, DeploymentError, Role};

/// The cycle's end of the settings thread.
pub struct SettingsLink<const N: usize> {
    pub switches: mpsc::Receiver<Box<Switch<N>>>,
    /// (k the settings hold from, the replaced controllers).
    pub acks: mpsc::SyncSender<(u64, Box<Switch<N>>)>,
}

impl<const N: usize> SettingsLink<N> {
    /// A pending switch, if one waits (non-blocking; allocates nothing).
    pub fn poll(&self) -> Option<Box<Switch<N>>> {
        self.switches.try_recv().ok()
    }
}

/// The running settings thread.
pub struct SettingsThread {
    handle: JoinHandle<()>,
    running: Arc<AtomicBool>,
}

impl SettingsThread {
    /// Serves deployment `dep`'s settings; `proto` is built as the running controller is.
    /// `next_k` is the k of the next sample the cycle will observe.
    pub fn spawn<const N: usize>(
        dep: &str,
        proto: Controller<N>,
        next_k: Arc<AtomicU64>,
    ) -> std::io::Result<(Self, SettingsLink<N>)> {
        let (switch_tx, switches) = mpsc::sync_channel::<Box<Switch<N>>>(1);
        let (acks, ack_rx) = mpsc::sync_channel::<(u64, Box<Switch<N>>)>(1);
        let running = Arc::new(AtomicBool::new(true));
        let handle = {
            let (dep, running) = (dep.to_string(), running.clone());
            std::thread::Builder::new()
                .name("controller-settings".into())
                .spawn(move || {
                    let desk = SettingsDesk::new(proto);
                    if let Err(e) = serve(&dep, desk, switch_tx, ack_rx, next_k, running) {
                        eprintln!("controller: settings service unavailable: {e}");
                    }
                })?
        };
        Ok((Self { handle, running }, SettingsLink { switches, acks }))
    }

    /// Tells the thread the cycle has stopped and waits for it.
    pub fn stop(self) {
        self.running.store(false, Ordering::Relaxed);
        let _ = self.handle.join();
    }
}

fn serve<const N: usize>(
    dep: &str,
    mut desk: SettingsDesk<N>,
    switch_tx: mpsc::SyncSender<Box<Switch<N>>>,
    ack_rx: mpsc::Receiver<(u64, Box<Switch<N>>)>,
    next_k: Arc<AtomicU64>,
    running: Arc<AtomicBool>,
) -> Result<(), DeploymentError> {
    let node = deployment::node(dep, "controller-settings")?;
    let svc = node
        .service_builder(&deployment::service_name(dep, Role::Settings)?)
        .request_response::<SettingsRequest, SettingsResponse>()
        .open_or_create()
        .map_err(|e| DeploymentError::iox(format!("settings service of {dep:?}"), e))?;
    let server = svc
        .server_builder()
        .create()
        .map_err(|e| DeploymentError::iox(format!("settings server of {dep:?}"), e))?;
    let changes_svc = deployment::pubsub::<SettingsChange>(&node, dep)?;
    let changes = changes_svc
        .publisher_builder()
        .create()
        .map_err(|e| DeploymentError::iox(format!("settings change publisher of {dep:?}"), e))?;
    deployment::secure(dep)?;
    let stopped = "the controller's cycle has stopped";
    let publish = |k: u64, req: &SettingsRequest| {
        if let Ok(out) = changes.loan_uninit() {
            let _ = out
                .write_payload(SettingsChange { k, text: req.text })
                .send();
        }
    };
    while running.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(2));
        while let Ok(Some(req)) = server.receive() {
            let k = next_k.load(Ordering::Relaxed);
            let resp = match desk.decide(req.payload(), k) {
                Decision::Reply(r) => *r,
                Decision::Apply(switch) => {
                    if switch_tx.send(switch).is_err() {
                        desk.not_applied(stopped, k)
                    } else {
                        loop {
                            match ack_rx.recv_timeout(Duration::from_millis(100)) {
                                // the replaced controllers are dropped here, off the cycle
                                Ok((k, _old)) => {
                                    publish(k, req.payload());
                                    break desk.applied(k);
                                }
                                Err(_) if running.load(Ordering::Relaxed) => continue,
                                Err(_) => match ack_rx.try_recv() {
                                    Ok((k, _old)) => {
                                        publish(k, req.payload());
                                        break desk.applied(k);
                                    }
                                    Err(_) => break desk.not_applied(stopped, k),
                                },
                            }
                        }
                    }
                }
            };
            if let Ok(out) = req.loan_uninit() {
                let _ = out.write_payload(resp).send();
            }
        }
    }
    Ok(())
}
