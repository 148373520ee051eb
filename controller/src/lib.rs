//! The controller: modulating functions, the real-time estimator, the adaptive PID law of eq. (3),
//! and the per-cycle controller that combines them. Pure: no IPC, no clock.

pub mod adrc;
pub mod baseline;
pub mod commission;
pub mod config;
pub mod cycle;
pub mod estimator;
pub mod filter;
pub mod law;
pub mod mf;
pub mod observation;
pub mod scheme;
pub mod session;
pub mod settings;
pub mod velocity;
pub mod wire;

pub use baseline::NominalSchedule;
pub use config::ControllerConfig;
pub use cycle::{Controller, Observation, Output};
pub use scheme::{Scheme, SchemeConfig};
pub use session::{Session, Took};
