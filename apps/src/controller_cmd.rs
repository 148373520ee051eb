//! `controller set` / `controller get`: the controller's settings service through the
//! deployment's settings client, as `plant set` / `plant get` use the plant's parameters.

use anyhow::{bail, Result};
use protocol::{read_str, ParamOp};
use std::time::Duration;
use transport::client::{Outcome, SettingsClient};
use transport::deployment;

/// Exit status when the controller answered neither the request nor the question about its
/// outcome (1 is "refused").
pub const EXIT_UNKNOWN: i32 = 3;

/// `controller set` / `controller get`: exit 0 accepted, 1 refused (or an unknown key asked
/// for), 3 unknown (controller unreachable).
pub fn settings_cli(dep: &str, op: ParamOp, args: &[String], timeout: f64) -> Result<i32> {
    if !(timeout.is_finite() && timeout > 0.0) {
        bail!("--timeout must be > 0");
    }
    let text = match op {
        ParamOp::Set => controller::settings::assignments(args).map_err(anyhow::Error::msg)?,
        _ => String::new(),
    };
    let req = transport::client::settings_request(op, &text)?;
    let client = SettingsClient::connect(dep)?;
    let outcome = client.request_exact(&req, Duration::from_secs_f64(timeout));
    drop(client);
    // If the controller is gone too, this short-lived client leaves nothing behind.
    let _ = deployment::remove_if_idle(dep);
    let resp = match outcome? {
        Outcome::Answered(r) => r,
        Outcome::Asked(r) => {
            eprintln!(
                "controller: no answer within {timeout} s; the outcome below is the controller's, asked by the \
                 request's id"
            );
            r
        }
        Outcome::Unreachable => {
            eprintln!(
                "controller: unknown: controller unreachable (no answer to the request nor to the \
                 question about it within {timeout} s); check with `controller get`"
            );
            return Ok(EXIT_UNKNOWN);
        }
    };
    if resp.accepted == 0 {
        bail!("refused: {}", read_str(&resp.reason));
    }
    let settings = read_str(&resp.text);
    match op {
        ParamOp::Set => {
            println!("accepted: holds from k = {}", resp.effective_k);
            print!("{settings}");
        }
        _ => {
            println!("# next k = {}", resp.effective_k);
            if args.is_empty() {
                print!("{settings}");
            } else {
                let table: toml::Table = toml::from_str(settings)?;
                for key in args {
                    match lookup(&table, key) {
                        Some(v) => println!("{key} = {v}"),
                        None => {
                            bail!("{key:?}: no such setting (the settings in force:\n{settings})")
                        }
                    }
                }
            }
        }
    }
    Ok(0)
}

/// The value at a dotted key.
fn lookup<'a>(t: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut v = t.get(parts.next()?)?;
    for p in parts {
        v = v.as_table()?.get(p)?;
    }
    Some(v)
}
