//! The plant's parameter thread: requests are decided by [`ParamDesk`] (library code with unit
//! tests); a valid change goes to the 1 ms loop through a bounded channel and is answered only
//! once the loop has taken it (its epoch and the k from which it holds). There is no time-out
//! on that: a change handed to the loop is either installed at its next tick or, if the loop
//! stops first, reported as not applied, so an answer is never contradicted by what the plant
//! does. Validation allocates and formats; that is why it is here and not in the loop.

use crate::plant_loop::{Change, ParamLink};
use plant::params::{Decision, ParamDesk};
use protocol::{ParamRequest, ParamResponse};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use transport::deployment::{self, DeploymentError, Role};

/// The running parameter thread.
pub struct ParamThread {
    handle: JoinHandle<()>,
    running: Arc<AtomicBool>,
}

impl ParamThread {
    /// Starts serving deployment `dep`'s parameter service with `current` as the plant's
    /// parameters; returns the thread and the loop's end of the link. `current_k` is the
    /// loop's k, read to answer "from which k".
    pub fn spawn<const N: usize>(
        dep: &str,
        current: Change<N>,
        current_k: Arc<AtomicU64>,
    ) -> std::io::Result<(Self, ParamLink<N>)> {
        let (change_tx, changes) = mpsc::sync_channel::<Change<N>>(4);
        let (acks, ack_rx) = mpsc::sync_channel::<(u64, u64)>(4);
        let running = Arc::new(AtomicBool::new(true));
        let handle = {
            let (dep, running) = (dep.to_string(), running.clone());
            std::thread::Builder::new()
                .name("plant-params".into())
                .spawn(move || {
                    if let Err(e) = serve(&dep, current, change_tx, ack_rx, current_k, running) {
                        eprintln!("plant: parameter service unavailable: {e}");
                    }
                })?
        };
        Ok((Self { handle, running }, ParamLink { changes, acks }))
    }

    /// Tells the thread the loop has stopped and waits for it (within its 2 ms poll and a
    /// pending answer's 100 ms).
    pub fn stop(self) {
        self.running.store(false, Ordering::Relaxed);
        let _ = self.handle.join();
    }
}

fn serve<const N: usize>(
    dep: &str,
    current: Change<N>,
    change_tx: mpsc::SyncSender<Change<N>>,
    ack_rx: mpsc::Receiver<(u64, u64)>,
    current_k: Arc<AtomicU64>,
    running: Arc<AtomicBool>,
) -> Result<(), DeploymentError> {
    let node = deployment::node(dep, "plant-params")?;
    let svc = node
        .service_builder(&deployment::service_name(dep, Role::Params)?)
        .request_response::<ParamRequest, ParamResponse>()
        .open_or_create()
        .map_err(|e| DeploymentError::iox(format!("params service of {dep:?}"), e))?;
    let server = svc
        .server_builder()
        .create()
        .map_err(|e| DeploymentError::iox(format!("params server of {dep:?}"), e))?;
    deployment::secure(dep)?;
    let mut desk = ParamDesk::new(current);
    while running.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(2));
        while let Ok(Some(req)) = server.receive() {
            let resp = match desk.decide(req.payload(), current_k.load(Ordering::Relaxed)) {
                Decision::Reply(r) => r,
                Decision::Apply(new) => {
                    while ack_rx.try_recv().is_ok() {}
                    if change_tx.send(new).is_err() {
                        desk.not_applied("the plant loop has stopped")
                    } else {
                        loop {
                            match ack_rx.recv_timeout(Duration::from_millis(100)) {
                                Ok((ep, k)) => break desk.applied(new, ep, k),
                                Err(_) if running.load(Ordering::Relaxed) => continue,
                                // The loop has ended; it may have taken the change last.
                                Err(_) => match ack_rx.try_recv() {
                                    Ok((ep, k)) => break desk.applied(new, ep, k),
                                    Err(_) => break desk.not_applied("the plant loop has stopped"),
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
