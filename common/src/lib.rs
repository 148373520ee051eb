//! What the three processes share beyond the wire format: the reference trajectory (pure math),
//! the scenario file envelope and its error reporting, and the real-time process settings.
//!
//! `trajectory` and `scenario` are pure. `rt` is the only module here that touches the OS (clock,
//! scheduler, memory locking); the math crates never call it.

pub mod rt;
pub mod scenario;
pub mod trajectory;

pub use scenario::{ConfigError, ScenarioFile};
pub use trajectory::{Reference, Trajectory, TrajectoryConfig};
