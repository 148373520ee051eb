//! The plant: robot models, the RK4 integrator, sensors with noise, and the plant state
//! machine. Pure: no IPC, no clock; the process shell in `main.rs` drives it in real time.

pub mod config;
pub mod integrator;
pub mod model;
pub mod noise;
pub mod planar2;
pub mod sim;

pub use model::{Manipulator, Matrix, ParamError, Vector};
pub use planar2::Planar2;
pub use sim::{Measurement, ParamSet, PlantSetup, PlantSim, TruthState, TS, TS_NS};
