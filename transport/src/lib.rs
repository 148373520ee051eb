//! How the three processes reach each other: a deployment's private paths and iceoryx2 config
//! ([`deployment`]), the one QoS of every service, each process's bundle of ports ([`ports`]), and the parameter client ([`client`]) shared by
//! `plant set/get` and the launcher's timeline. The wire types themselves are `protocol`'s.

pub mod client;
pub mod deployment;
pub mod ports;

pub use deployment::{DeploymentError, Role};
