//! Rigid-body manipulator models, paper eq. (1): τ = M(q) q̈ + C(q, q̇) q̇ + Q(q) + τf(q̇).
//!
//! Pure math, no clock, no IPC. The plant simulates a [`Manipulator`]; the controller's
//! computed-torque baseline takes one as its (nominal) model. The paper's arm is [`Planar2`];
//! any serial arm of revolute and prismatic joints is a [`SerialChain`] reduced from a URDF tree
//! ([`ChainSpec`]).

pub mod arm;
pub mod chain;
pub mod model;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod planar2;
pub mod urdf;

pub use arm::{Arm, ArmError, ArmSpec, Engine, NO_MUJOCO};
pub use chain::{
    Inertial, JointKind, Link, SerialChain, CHAIN_PARAMS, PAYLOAD_PARAMS, TRIANGLE_TOLERANCE,
};
pub use model::{sign0, with_model_params, Manipulator, Matrix, ParamError, Vector};
pub use planar2::Planar2;
pub use urdf::{
    Armature, ChainOptions, ChainSpec, JointInfo, LockedJoint, MergedBody, UrdfError,
    DEFAULT_GRAVITY,
};
