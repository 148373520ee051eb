//! The request clients shared by `plant set/get`, `controller set/get` and the launcher's
//! scenario timeline, so a scripted change and a manual one take exactly the same path: the
//! plant's parameter service and the controller's settings service speak the same exchange
//! (a request with an id, an answer, and an outcome query by id when the answer is late).

use crate::deployment::{self, DeploymentError, Role};
use iceoryx2::prelude::ZeroCopySend;
use protocol::{
    write_str, ParamOp, ParamRequest, ParamResponse, SettingsRequest, SettingsResponse, MAX_PARAMS,
    PARAM_NAME_LEN, SETTINGS_LEN,
};
use std::time::{Duration, Instant};

/// A request of an id-keyed exchange.
pub trait Ask: Copy + std::fmt::Debug + ZeroCopySend + 'static {
    type Answer: Answer;
    /// The service, and who serves it (for messages).
    const ROLE: Role;
    const WHO: &'static str;
    fn id(&self) -> u64;
    /// "What became of request `id`?"
    fn outcome_query(id: u64) -> Self;
    /// The error when nobody serves the service.
    fn absent(dep: &str, detail: String) -> DeploymentError;
}

/// Its answer.
pub trait Answer: Copy + std::fmt::Debug + ZeroCopySend + 'static {
    /// For an outcome query: whether the server had seen the id.
    fn known(&self) -> bool;
    /// Marks the answer not applied (an outcome query for an id never seen).
    fn refuse(&mut self);
}

impl Ask for ParamRequest {
    type Answer = ParamResponse;
    const ROLE: Role = Role::Params;
    const WHO: &'static str = "plant";
    fn id(&self) -> u64 {
        self.id
    }
    fn outcome_query(id: u64) -> Self {
        ParamRequest {
            op: ParamOp::Outcome,
            id,
            ..ParamRequest::default()
        }
    }
    fn absent(dep: &str, detail: String) -> DeploymentError {
        DeploymentError::NoPlant {
            dep: dep.to_string(),
            detail,
        }
    }
}

impl Answer for ParamResponse {
    fn known(&self) -> bool {
        self.known != 0
    }
    fn refuse(&mut self) {
        self.accepted = 0;
    }
}

impl Ask for SettingsRequest {
    type Answer = SettingsResponse;
    const ROLE: Role = Role::Settings;
    const WHO: &'static str = "controller";
    fn id(&self) -> u64 {
        self.id
    }
    fn outcome_query(id: u64) -> Self {
        SettingsRequest {
            op: ParamOp::Outcome,
            id,
            ..SettingsRequest::default()
        }
    }
    fn absent(dep: &str, detail: String) -> DeploymentError {
        DeploymentError::NoController {
            dep: dep.to_string(),
            detail,
        }
    }
}

impl Answer for SettingsResponse {
    fn known(&self) -> bool {
        self.known != 0
    }
    fn refuse(&mut self) {
        self.accepted = 0;
    }
}

/// A settings request: `op` with `text` (TOML keys of `[controller]`, for a set).
pub fn settings_request(op: ParamOp, text: &str) -> Result<SettingsRequest, DeploymentError> {
    if text.len() >= SETTINGS_LEN {
        return Err(DeploymentError::Request(format!(
            "the settings are {} bytes; at most {} per request",
            text.len(),
            SETTINGS_LEN - 1
        )));
    }
    let mut req = SettingsRequest {
        op,
        id: new_request_id(),
        ..SettingsRequest::default()
    };
    write_str(&mut req.text, text);
    Ok(req)
}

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

/// What a request came to, as far as the client can know it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per request, never in a loop
pub enum Outcome<A> {
    /// The server's own answer (accepted or rejected), within the timeout.
    Answered(A),
    /// No answer within the timeout, so the server was asked what became of the request's id;
    /// this is what it said (or the request's own answer, come while it was being asked).
    Asked(A),
    /// The server answered neither the request nor the question about it: the change may or
    /// may not have been applied. Never reported as a failure or a success.
    Unreachable,
}

type PendingResponse<Q, A> =
    iceoryx2::pending_response::PendingResponse<iceoryx2::prelude::ipc::Service, Q, (), A, ()>;

/// A connection to one deployment's request service (the plant's parameters, the
/// controller's settings), kept open so a timeline can send requests without setting up a node
/// each time.
pub struct Client<Q: Ask> {
    dep: String,
    client: iceoryx2::port::client::Client<iceoryx2::prelude::ipc::Service, Q, (), Q::Answer, ()>,
    // Declared after the port: fields drop in order, the node last.
    _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
}

/// The plant's parameter client.
pub type ParamClient = Client<ParamRequest>;
/// The controller's settings client.
pub type SettingsClient = Client<SettingsRequest>;

impl<Q: Ask> Client<Q> {
    /// Opens the service of deployment `dep` (which must exist).
    pub fn connect(dep: &str) -> Result<Self, DeploymentError> {
        let node = deployment::node(dep, &format!("{}-client", Q::ROLE.suffix()))?;
        let opened = node
            .service_builder(&deployment::service_name(dep, Q::ROLE)?)
            .request_response::<Q, Q::Answer>()
            .open();
        let svc = match opened {
            Ok(svc) => svc,
            Err(e) => {
                // Nobody serves it: leave nothing of this short-lived client behind.
                drop(node);
                let _ = deployment::remove_if_idle(dep);
                return Err(Q::absent(dep, e.to_string()));
            }
        };
        let client = svc
            .client_builder()
            .create()
            .map_err(|e| DeploymentError::iox(format!("{} client", Q::ROLE.suffix()), e))?;
        Ok(Self {
            dep: dep.to_string(),
            _node: node,
            client,
        })
    }

    /// Sends `req` and waits up to `timeout` for its answer; when none comes, asks the server
    /// what became of `req`'s id (waiting up to `max(timeout, 1 s)` for that) before
    /// concluding anything, so the outcome printed is the server's true state. `Unreachable`
    /// only when the server answered neither.
    pub fn request_exact(
        &self,
        req: &Q,
        timeout: Duration,
    ) -> Result<Outcome<Q::Answer>, DeploymentError> {
        let first = self
            .client
            .send_copy(*req)
            .map_err(|e| DeploymentError::iox("sending the request", e))?;
        let recv =
            |p: &PendingResponse<Q, Q::Answer>| -> Result<Option<Q::Answer>, DeploymentError> {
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
        // The first request stays pending (its answer may still come) while the server is
        // asked what became of its id.
        let second = self
            .client
            .send_copy(Q::outcome_query(req.id()))
            .map_err(|e| DeploymentError::iox("sending the outcome query", e))?;
        let until = Instant::now() + timeout.max(Duration::from_secs(1));
        while Instant::now() <= until {
            if let Some(r) = recv(&first)? {
                return Ok(Outcome::Asked(r));
            }
            if let Some(r) = recv(&second)? {
                // The server handles requests in order: an id it has not seen when it answers
                // the question never reached it, so nothing was applied.
                let mut r = r;
                if !r.known() {
                    r.refuse();
                }
                return Ok(Outcome::Asked(r));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        Ok(Outcome::Unreachable)
    }

    /// Sends `req` and waits up to `timeout` for the answer.
    pub fn request(&self, req: &Q, timeout: Duration) -> Result<Q::Answer, DeploymentError> {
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
                    who: Q::WHO,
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
