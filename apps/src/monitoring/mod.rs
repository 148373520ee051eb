//! The `monitor` binary's commands, as library code the binary dispatches to.

pub mod attach;
pub mod bench;
mod beside;
pub mod dashboard;
pub mod launch;
pub mod new_arm;
pub mod offline;
