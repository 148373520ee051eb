//! The offline study: the lockstep simulation (the processes' cycle code, no IPC and no clock),
//! the replay of a recording through the controller, and `monitor results`. Uses the shared
//! layer only, never [`crate::live`].

pub mod lockstep;
pub mod replay;
pub mod results;
pub mod starts;
