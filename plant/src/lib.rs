//! The plant: robot models, the RK4 integrator, sensors with noise, and the plant state
//! machine. Pure: no IPC, no clock; the process shell in `main.rs` drives it in real time.

pub mod config;
pub mod describe;
pub mod integrator;
pub mod noise;
pub mod offline;
pub mod param_set;
pub mod params;
pub mod setup;
pub mod sim;
pub mod tick;
pub mod wire;

pub use dynamics::{Arm, ArmSpec, Manipulator, Matrix, ParamError, Planar2, Vector};
pub use param_set::ParamSet;
pub use setup::{PlantSetup, SetupError};
pub use sim::{Measurement, PlantSim, TruthState, TS, TS_NS};
