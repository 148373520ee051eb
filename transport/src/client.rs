//! The parameter client shared by `plant set/get` and the launcher's scenario timeline, so a
//! scripted payload change and a manual one take exactly the same path.

use crate::deployment::{self, DeploymentError, Role};
use protocol::{write_str, ParamOp, ParamRequest, ParamResponse, MAX_PARAMS, PARAM_NAME_LEN};
use std::time::{Duration, Instant};

/// Builds a request from names (and values for a set).
pub fn build(op: ParamOp, pairs: &[(&str, f64)]) -> Result<ParamRequest, DeploymentError> {
    if pairs.len() > MAX_PARAMS {
        return Err(DeploymentError::Request(format!(
            "at most {MAX_PARAMS} parameters per request"
        )));
    }
    let mut req = ParamRequest {
        op,
        count: pairs.len() as u32,
        id: new_request_id(),
        ..ParamRequest::default()
    };
    for (i, (name, v)) in pairs.iter().enumerate() {
        if name.is_empty() || name.len() >= PARAM_NAME_LEN {
            return Err(DeploymentError::Request(format!(
                "{name:?}: parameter names are 1 to {} characters",
                PARAM_NAME_LEN - 1
            )));
        }
        write_str(&mut req.names[i], name);
        req.values[i] = *v;
    }
    Ok(req)
}

/// An id no other request of this machine is likely to carry: the pid, a per-process counter
/// and the clock, mixed.
pub fn new_request_id() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let c = COUNTER.fetch_add(1, Ordering::Relaxed);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let mut x = (std::process::id() as u64) << 40 ^ c << 24 ^ t;
    // splitmix64 finaliser: spreads the bits; 0 is reserved for "no id".
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d049bb133111eb);
    (x ^ (x >> 31)).max(1)
}

/// What a parameter request came to, as far as the client can know it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per request, never in a loop
pub enum Outcome {
    /// The plant's own answer (accepted or rejected).
    Answered(ParamResponse),
    /// The plant answered neither the request nor the question about it: the change may or may
    /// not have been applied. Never reported as a failure or a success.
    Unreachable,
}

type PendingResponse = iceoryx2::pending_response::PendingResponse<
    iceoryx2::prelude::ipc::Service,
    ParamRequest,
    (),
    ParamResponse,
    (),
>;

/// A connection to the parameter service of one deployment's plant, kept open so a timeline
/// can send requests without setting up a node each time.
pub struct ParamClient {
    dep: String,
    client: iceoryx2::port::client::Client<
        iceoryx2::prelude::ipc::Service,
        ParamRequest,
        (),
        ParamResponse,
        (),
    >,
    // Declared after the port: fields drop in order, the node last.
    _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
}

impl ParamClient {
    /// Opens the plant's parameter service of deployment `dep` (which must exist).
    pub fn connect(dep: &str) -> Result<Self, DeploymentError> {
        let node = deployment::node(dep, "param-client")?;
        let opened = node
            .service_builder(&deployment::service_name(dep, Role::Params)?)
            .request_response::<ParamRequest, ParamResponse>()
            .open();
        let svc = match opened {
            Ok(svc) => svc,
            Err(e) => {
                // No plant: leave nothing of this short-lived client behind.
                drop(node);
                let _ = deployment::remove_if_idle(dep);
                return Err(DeploymentError::NoPlant {
                    dep: dep.to_string(),
                    detail: e.to_string(),
                });
            }
        };
        let client = svc
            .client_builder()
            .create()
            .map_err(|e| DeploymentError::iox("params client", e))?;
        Ok(Self {
            dep: dep.to_string(),
            _node: node,
            client,
        })
    }

    /// Sends `req` and waits up to `timeout` for its answer; when none comes, asks the plant
    /// what became of `req.id` (waiting up to `max(timeout, 1 s)` for that) before concluding
    /// anything, so the outcome printed is the plant's true state. `Unreachable` only when the
    /// plant answered neither.
    pub fn request_exact(
        &self,
        req: &ParamRequest,
        timeout: Duration,
    ) -> Result<Outcome, DeploymentError> {
        let first = self
            .client
            .send_copy(*req)
            .map_err(|e| DeploymentError::iox("sending the request", e))?;
        let recv = |p: &PendingResponse| -> Result<Option<ParamResponse>, DeploymentError> {
            Ok(p.receive()
                .map_err(|e| DeploymentError::iox("receiving the answer", e))?
                .map(|r| *r.payload()))
        };
        let until = Instant::now() + timeout;
        while Instant::now() <= until {
            if let Some(r) = recv(&first)? {
                return Ok(Outcome::Answered(r));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        // The first request stays pending (its answer may still come) while the plant is asked
        // what became of its id.
        let ask = ParamRequest {
            op: ParamOp::Outcome,
            id: req.id,
            ..ParamRequest::default()
        };
        let second = self
            .client
            .send_copy(ask)
            .map_err(|e| DeploymentError::iox("sending the outcome query", e))?;
        let until = Instant::now() + timeout.max(Duration::from_secs(1));
        while Instant::now() <= until {
            if let Some(r) = recv(&first)? {
                return Ok(Outcome::Answered(r));
            }
            if let Some(r) = recv(&second)? {
                // The plant handles requests in order: an id it has not seen when it answers
                // the question never reached it, so nothing was applied.
                let mut r = r;
                if r.known == 0 {
                    r.accepted = 0;
                }
                return Ok(Outcome::Answered(r));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        Ok(Outcome::Unreachable)
    }

    /// Sends `req` and waits up to `timeout` for the answer.
    pub fn request(
        &self,
        req: &ParamRequest,
        timeout: Duration,
    ) -> Result<ParamResponse, DeploymentError> {
        let pending = self
            .client
            .send_copy(*req)
            .map_err(|e| DeploymentError::iox("sending the request", e))?;
        let until = Instant::now() + timeout;
        loop {
            if let Some(r) = pending
                .receive()
                .map_err(|e| DeploymentError::iox("receiving the answer", e))?
            {
                return Ok(*r.payload());
            }
            if Instant::now() > until {
                return Err(DeploymentError::Timeout {
                    dep: self.dep.clone(),
                    secs: timeout.as_secs_f64(),
                });
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// Sends one request to the plant of deployment `dep` and waits up to `timeout` for its answer.
pub fn request(
    dep: &str,
    req: &ParamRequest,
    timeout: Duration,
) -> Result<ParamResponse, DeploymentError> {
    let r = ParamClient::connect(dep)?.request(req, timeout);
    // The client's node is gone: if the plant is gone too, leave nothing behind.
    let _ = deployment::remove_if_idle(dep);
    r
}
