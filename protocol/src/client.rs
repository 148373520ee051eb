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

/// Sends one request to the plant of deployment `dep` and waits up to `timeout` for its answer.
pub fn request(
    dep: &str,
    req: &ParamRequest,
    timeout: Duration,
) -> Result<ParamResponse, DeploymentError> {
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
    let pending = client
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
                "the plant of deployment {dep:?} did not answer within {:.1} s",
                timeout.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
