//! The parameter client shared by `plant set/get` and the launcher's scenario timeline, so a
//! scripted payload change and a manual one take exactly the same path.

use crate::deployment::{self, DeploymentError, Role};
use crate::{write_str, ParamOp, ParamRequest, ParamResponse, MAX_PARAMS, PARAM_NAME_LEN};
use std::time::{Duration, Instant};

/// Builds a request from names (and values for a set).
pub fn build(op: ParamOp, pairs: &[(&str, f64)]) -> Result<ParamRequest, DeploymentError> {
    if pairs.len() > MAX_PARAMS {
        return Err(DeploymentError(format!(
            "at most {MAX_PARAMS} parameters per request"
        )));
    }
    let mut req = ParamRequest {
        op,
        count: pairs.len() as u32,
        ..ParamRequest::default()
    };
    for (i, (name, v)) in pairs.iter().enumerate() {
        if name.is_empty() || name.len() >= PARAM_NAME_LEN {
            return Err(DeploymentError(format!(
                "{name:?}: parameter names are 1 to {} characters",
                PARAM_NAME_LEN - 1
            )));
        }
        write_str(&mut req.names[i], name);
        req.values[i] = *v;
    }
    Ok(req)
}

/// A connection to the parameter service of one deployment's plant, kept open so a timeline
/// can send requests without setting up a node each time.
pub struct ParamClient {
    dep: String,
    _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    client: iceoryx2::port::client::Client<
        iceoryx2::prelude::ipc::Service,
        ParamRequest,
        (),
        ParamResponse,
        (),
    >,
}

impl ParamClient {
    /// Opens the plant's parameter service of deployment `dep` (which must exist).
    pub fn connect(dep: &str) -> Result<Self, DeploymentError> {
        let node = deployment::node(dep, "param-client")?;
        let svc = node
            .service_builder(&deployment::service_name(dep, Role::Params)?)
            .request_response::<ParamRequest, ParamResponse>()
            .open()
            .map_err(|e| DeploymentError(format!("no running plant in deployment {dep:?} ({e:?}); start one with `plant run` or `monitor run`")))?;
        let client = svc
            .client_builder()
            .create()
            .map_err(|e| DeploymentError(format!("params client: {e:?}")))?;
        Ok(Self {
            dep: dep.to_string(),
            _node: node,
            client,
        })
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
            .map_err(|e| DeploymentError(format!("sending the request: {e:?}")))?;
        let until = Instant::now() + timeout;
        loop {
            if let Some(r) = pending
                .receive()
                .map_err(|e| DeploymentError(format!("receiving the answer: {e:?}")))?
            {
                return Ok(*r.payload());
            }
            if Instant::now() > until {
                return Err(DeploymentError(format!(
                    "the plant of deployment {:?} did not answer within {:.1} s",
                    self.dep,
                    timeout.as_secs_f64()
                )));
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
    ParamClient::connect(dep)?.request(req, timeout)
}
