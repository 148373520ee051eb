//! Any arm the project simulates, as one type per joint count: the paper's planar arm (two joints
//! only) or a serial chain read from a URDF. Everything above `dynamics` is generic in N alone.

use crate::model::{Manipulator, Matrix, ParamError, Vector};
use crate::planar2::Planar2;
use crate::urdf::{ChainOptions, ChainSpec, UrdfError, DEFAULT_GRAVITY};
use crate::SerialChain;
use std::path::{Path, PathBuf};

/// An N-joint arm. `Planar2` is only ever built for N = 2 ([`Arm::planar2`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Arm<const N: usize> {
    Planar2(Planar2),
    Chain(SerialChain<N>),
}

impl<const N: usize> Arm<N> {
    /// The planar arm as an `Arm<N>`; None unless N = 2.
    pub fn planar2(p: Planar2) -> Option<Self> {
        (N == 2).then_some(Arm::Planar2(p))
    }
}

#[inline]
fn to2<const N: usize>(v: &Vector<N>) -> Vector<2> {
    Vector::<2>::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0))
}
#[inline]
fn vec_n<const N: usize>(v: Vector<2>) -> Vector<N> {
    Vector::<N>::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0))
}
#[inline]
fn mat_n<const N: usize>(m: Matrix<2>) -> Matrix<N> {
    Matrix::<N>::from_fn(|i, j| m.get((i, j)).copied().unwrap_or(0.0))
}

/// The serial chain a model is (an [`Arm::Chain`] or a [`SerialChain`] itself), or None:
/// what an engine other than the built-in one reads the hot-swapped parameters from.
pub fn chain_of<M: Manipulator<N>, const N: usize>(m: &M) -> Option<&SerialChain<N>> {
    let any = m.as_any();
    match any.downcast_ref::<Arm<N>>() {
        Some(Arm::Chain(c)) => Some(c),
        Some(Arm::Planar2(_)) => None,
        None => any.downcast_ref::<SerialChain<N>>(),
    }
}

impl<const N: usize> Manipulator<N> for Arm<N> {
    fn param_names(&self) -> &'static [&'static str] {
        match self {
            Arm::Planar2(p) => p.param_names(),
            Arm::Chain(c) => c.param_names(),
        }
    }
    fn param(&self, index: usize) -> f64 {
        match self {
            Arm::Planar2(p) => p.param(index),
            Arm::Chain(c) => c.param(index),
        }
    }
    fn set_param_unchecked(&mut self, index: usize, value: f64) {
        match self {
            Arm::Planar2(p) => p.set_param_unchecked(index, value),
            Arm::Chain(c) => c.set_param_unchecked(index, value),
        }
    }
    fn validate(&self) -> Result<(), ParamError> {
        match self {
            Arm::Planar2(_) if N != 2 => Err(ParamError::NotPositiveDefinite(format!(
                "the planar arm has 2 joints, not {N}"
            ))),
            Arm::Planar2(p) => p.validate(),
            Arm::Chain(c) => c.validate(),
        }
    }
    fn mass(&self, q: &Vector<N>) -> Matrix<N> {
        match self {
            Arm::Planar2(p) => mat_n(p.mass(&to2(q))),
            Arm::Chain(c) => c.mass(q),
        }
    }
    fn effort_limits(&self) -> Vector<N> {
        match self {
            Arm::Planar2(_) => Vector::<N>::repeat(f64::INFINITY),
            Arm::Chain(c) => c.effort_limits(),
        }
    }
    fn position_range(&self) -> (Vector<N>, Vector<N>) {
        match self {
            Arm::Planar2(_) => (
                Vector::<N>::repeat(f64::NEG_INFINITY),
                Vector::<N>::repeat(f64::INFINITY),
            ),
            Arm::Chain(c) => c.position_range(),
        }
    }
    fn coriolis(&self, q: &Vector<N>, qd: &Vector<N>) -> Matrix<N> {
        match self {
            Arm::Planar2(p) => mat_n(p.coriolis(&to2(q), &to2(qd))),
            Arm::Chain(c) => c.coriolis(q, qd),
        }
    }
    fn gravity(&self, q: &Vector<N>) -> Vector<N> {
        match self {
            Arm::Planar2(p) => vec_n(p.gravity(&to2(q))),
            Arm::Chain(c) => c.gravity(q),
        }
    }
    fn friction(&self, qd: &Vector<N>) -> Vector<N> {
        match self {
            Arm::Planar2(p) => vec_n(p.friction(&to2(qd))),
            Arm::Chain(c) => c.friction(qd),
        }
    }
    fn n_vec(&self, q: &Vector<N>, qd: &Vector<N>) -> Vector<N> {
        match self {
            Arm::Planar2(p) => vec_n(p.n_vec(&to2(q), &to2(qd))),
            Arm::Chain(c) => c.n_vec(q, qd),
        }
    }
    fn forward(&self, q: &Vector<N>, qd: &Vector<N>, tau: &Vector<N>) -> Vector<N> {
        match self {
            Arm::Planar2(p) => vec_n(p.forward(&to2(q), &to2(qd), &to2(tau))),
            Arm::Chain(c) => c.forward(q, qd, tau),
        }
    }
}

/// What steps the plant: the built-in RK4 over the chain's own dynamics, or MuJoCo over the
/// description it compiled (the `mujoco` feature, [`crate::mujoco`]).
#[derive(Debug, Clone, Default)]
pub enum Engine {
    #[default]
    BuiltIn,
    #[cfg(feature = "mujoco")]
    Mujoco(std::sync::Arc<crate::mujoco::Prepared>),
}

impl PartialEq for Engine {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Engine::BuiltIn, Engine::BuiltIn) => true,
            #[cfg(feature = "mujoco")]
            (Engine::Mujoco(a), Engine::Mujoco(b)) => std::sync::Arc::ptr_eq(a, b),
            #[cfg(feature = "mujoco")]
            _ => false,
        }
    }
}

impl Engine {
    /// "built-in" or "MuJoCo 3.17.0".
    pub fn label(&self) -> String {
        match self {
            Engine::BuiltIn => "built-in".into(),
            #[cfg(feature = "mujoco")]
            Engine::Mujoco(_) => format!("MuJoCo {}", crate::mujoco::VERSION),
        }
    }
}

/// What a build without the `mujoco` feature says of a MuJoCo model.
pub const NO_MUJOCO: &str =
    "the MuJoCo engine is not in this build: run clients/mujoco/install.sh, \
     then build with `cargo build --release --features mujoco`";

/// The `model = …` of a scenario, resolved before the joint count is known.
// Resolved once at start-up and never copied in a cycle: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum ArmSpec {
    /// `model = "planar2"`: the paper's arm (its parameters, `mass_scale` applied).
    Planar2(Planar2),
    /// `model = "models/NAME.urdf"` (or an MJCF `.xml`, read by MuJoCo): a serial chain,
    /// gravity in its base frame, and the engine that steps it.
    Urdf {
        path: PathBuf,
        spec: ChainSpec,
        gravity: [f64; 3],
        engine: Engine,
    },
}

/// Why a `model` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    #[error("model {0:?}: expected \"planar2\", or the path of a .urdf or MJCF .xml file")]
    Unknown(String),
    #[error("model {path}: {why}")]
    Mujoco { path: String, why: String },
    #[error("engine {0:?}: expected \"builtin\" or \"mujoco\"")]
    UnknownEngine(String),
    #[error("model {path}: {err}")]
    Urdf { path: String, err: UrdfError },
    #[error("gravity: the planar arm is horizontal (no gravity term); remove `gravity`")]
    PlanarGravity,
    #[error("tip, lock and armature apply to URDF models; the planar arm takes `params`")]
    PlanarOptions,
    #[error("mass_scale must be finite and > 0, got {0}")]
    MassScale(f64),
    #[error("the model has {got} joints; this build drives 1 to {max}")]
    Joints { got: usize, max: usize },
}

impl ArmSpec {
    /// Resolves `model` (a URDF path relative to `base_dir`, the scenario file's directory),
    /// reduced to a chain as `opts` say.
    ///
    /// `engine` ("builtin" or "mujoco"; None: MuJoCo for an MJCF file, built-in otherwise)
    /// picks what steps the plant.
    pub fn resolve(
        model: &str,
        base_dir: &Path,
        gravity: Option<[f64; 3]>,
        opts: &ChainOptions,
        engine: Option<&str>,
    ) -> Result<Self, ArmError> {
        let mujoco = match engine {
            None => None,
            Some(e) if e.eq_ignore_ascii_case("builtin") => Some(false),
            Some(e) if e.eq_ignore_ascii_case("mujoco") => Some(true),
            Some(e) => return Err(ArmError::UnknownEngine(e.to_string())),
        };
        let scale = opts.mass_scale.unwrap_or(1.0);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(ArmError::MassScale(scale));
        }
        if model.eq_ignore_ascii_case("planar2") {
            let geometry_only = ChainOptions {
                mass_scale: None,
                ..opts.clone()
            };
            return match (gravity, geometry_only.is_default()) {
                (Some(_), _) => Err(ArmError::PlanarGravity),
                (None, false) => Err(ArmError::PlanarOptions),
                (None, true) if mujoco == Some(true) => Err(ArmError::Mujoco {
                    path: model.into(),
                    why: "the paper's planar arm runs in the built-in engine only".into(),
                }),
                (None, true) => Ok(ArmSpec::Planar2(Planar2::default().scaled(scale))),
            };
        }
        let lower = model.to_ascii_lowercase();
        if lower.ends_with(".xml") || lower.ends_with(".mjcf") {
            return Self::resolve_mjcf(&base_dir.join(model), gravity, opts, mujoco != Some(false));
        }
        if !lower.ends_with(".urdf") {
            return Err(ArmError::Unknown(model.to_string()));
        }
        let path = base_dir.join(model);
        let mut spec = ChainSpec::load(&path, opts).map_err(|err| ArmError::Urdf {
            path: path.display().to_string(),
            err,
        })?;
        if scale != 1.0 {
            spec.scale_masses(scale);
        }
        let gravity = gravity.unwrap_or(DEFAULT_GRAVITY);
        let engine = if mujoco == Some(true) {
            Self::urdf_in_mujoco(&path, &spec, gravity)?
        } else {
            Engine::BuiltIn
        };
        Ok(ArmSpec::Urdf {
            path,
            spec,
            gravity,
            engine,
        })
    }

    #[cfg(feature = "mujoco")]
    fn urdf_in_mujoco(
        path: &Path,
        spec: &ChainSpec,
        gravity: [f64; 3],
    ) -> Result<Engine, ArmError> {
        crate::mujoco::prepare_urdf(path, spec, gravity)
            .map(|p| Engine::Mujoco(std::sync::Arc::new(p)))
            .map_err(|e| ArmError::Mujoco {
                path: path.display().to_string(),
                why: e.to_string(),
            })
    }
    #[cfg(not(feature = "mujoco"))]
    fn urdf_in_mujoco(path: &Path, _: &ChainSpec, _: [f64; 3]) -> Result<Engine, ArmError> {
        Err(ArmError::Mujoco {
            path: path.display().to_string(),
            why: NO_MUJOCO.into(),
        })
    }

    /// An MJCF file: MuJoCo compiles it, the chain is read from the compiled model; `mujoco`
    /// false runs that chain in the built-in engine instead.
    #[cfg(feature = "mujoco")]
    fn resolve_mjcf(
        path: &Path,
        gravity: Option<[f64; 3]>,
        opts: &ChainOptions,
        mujoco: bool,
    ) -> Result<Self, ArmError> {
        let err = |why: String| ArmError::Mujoco {
            path: path.display().to_string(),
            why,
        };
        let (spec, mut prep) =
            crate::mujoco::prepare_mjcf(path, opts).map_err(|e| err(e.to_string()))?;
        if let Some(g) = gravity {
            crate::urdf::finite_gravity(&g).map_err(|e| err(e.to_string()))?;
            prep.set_gravity(g);
        }
        let gravity = prep.gravity();
        let engine = if mujoco {
            Engine::Mujoco(std::sync::Arc::new(prep))
        } else {
            Engine::BuiltIn
        };
        Ok(ArmSpec::Urdf {
            path: path.to_path_buf(),
            spec,
            gravity,
            engine,
        })
    }
    #[cfg(not(feature = "mujoco"))]
    fn resolve_mjcf(
        path: &Path,
        _: Option<[f64; 3]>,
        _: &ChainOptions,
        _: bool,
    ) -> Result<Self, ArmError> {
        Err(ArmError::Mujoco {
            path: path.display().to_string(),
            why: NO_MUJOCO.into(),
        })
    }

    /// What steps this arm.
    pub fn engine(&self) -> Engine {
        match self {
            ArmSpec::Planar2(_) => Engine::BuiltIn,
            ArmSpec::Urdf { engine, .. } => engine.clone(),
        }
    }

    pub fn joints(&self) -> usize {
        match self {
            ArmSpec::Planar2(_) => 2,
            ArmSpec::Urdf { spec, .. } => spec.joints(),
        }
    }

    /// A short name for reports: "planar2" or the URDF's robot name.
    pub fn label(&self) -> String {
        match self {
            ArmSpec::Planar2(_) => "planar2".into(),
            ArmSpec::Urdf { spec, .. } => spec.name.clone(),
        }
    }

    /// The model with N joints (N must be [`Self::joints`]), default parameters.
    pub fn build<const N: usize>(&self) -> Result<Arm<N>, ArmError> {
        let wrong = || ArmError::Joints {
            got: self.joints(),
            max: protocol::MAX_JOINTS,
        };
        match self {
            ArmSpec::Planar2(p) => Arm::planar2(*p).ok_or_else(wrong),
            ArmSpec::Urdf {
                path,
                spec,
                gravity,
                ..
            } => spec
                .build::<N>(*gravity)
                .map(Arm::Chain)
                .map_err(|err| ArmError::Urdf {
                    path: path.display().to_string(),
                    err,
                }),
        }
    }
}
