//! Everything a running plant can hot-swap ([`ParamSet`]): the model's named parameters, each
//! signal's noise RMS per joint and the safe-torque damping per joint, changed all or nothing.
//! Its own module because both the setup (which builds it) and the simulation (which installs
//! it) take it.

use dynamics::{Manipulator, ParamError};

/// Measured signals, in the order of [`ParamSet::noise_rms`].
pub const SIGNALS: [&str; 3] = ["Q", "QD", "TAU"];

/// Everything that can be hot-swapped: the model's parameters, each signal's noise RMS per
/// joint, and the safe-torque damping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSet<M, const N: usize> {
    pub model: M,
    /// σ of q, q̇, τ per joint.
    pub noise_rms: [[f64; N]; 3],
    /// Which signals have a noise kind other than none (setting an RMS there is refused).
    pub noisy: [bool; 3],
    /// D of the safe torque τ = −D q̇ per joint, Nm·s/rad.
    pub safe_damping: [f64; N],
}

impl<M: Manipulator<N>, const N: usize> ParamSet<M, N> {
    /// Every parameter name, model first (start-up and CLI use only: allocates).
    pub fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .model
            .param_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        for s in SIGNALS {
            for j in 0..N {
                v.push(format!("{s}_NOISE_RMS{}", j + 1));
            }
        }
        for j in 0..N {
            v.push(format!("SAFE_D{}", j + 1));
        }
        v
    }

    /// The value of a named parameter (names are case-insensitive).
    pub fn get(&self, name: &str) -> Option<f64> {
        if let Some(i) = self.model.param_index(name) {
            return Some(self.model.param(i));
        }
        if let Some(j) = parse_safe_d::<N>(name) {
            return Some(self.safe_damping[j]);
        }
        let (s, j) = parse_noise_name::<N>(name)?;
        Some(self.noise_rms[s][j])
    }

    /// A copy with all `pairs` applied, or the reason none can be: an unknown name, a non-finite
    /// or out-of-range value, or a model that fails its physical check.
    pub fn with(&self, pairs: &[(&str, f64)]) -> Result<Self, ParamError> {
        let mut out = *self;
        for &(name, value) in pairs {
            if !value.is_finite() {
                return Err(ParamError::NonFinite {
                    name: name.to_string(),
                    value,
                });
            }
            if let Some(i) = out.model.param_index(name) {
                out.model.set_param_unchecked(i, value);
            } else if name.eq_ignore_ascii_case("SAFE_D") || parse_safe_d::<N>(name).is_some() {
                if value < 0.0 {
                    return Err(ParamError::OutOfRange {
                        name: name.into(),
                        value,
                        why: "damping must be >= 0".into(),
                    });
                }
                match parse_safe_d::<N>(name) {
                    Some(j) => out.safe_damping[j] = value,
                    None => out.safe_damping = [value; N],
                }
            } else if let Some((s, j)) = parse_noise_name::<N>(name) {
                if value < 0.0 {
                    return Err(ParamError::OutOfRange {
                        name: name.into(),
                        value,
                        why: "an RMS must be >= 0".into(),
                    });
                }
                if !out.noisy[s] && value > 0.0 {
                    return Err(ParamError::OutOfRange {
                        name: name.into(),
                        value,
                        why: format!(
                            "noise kind of {} is none; choose hp or white in the config",
                            SIGNALS[s].to_lowercase()
                        ),
                    });
                }
                out.noise_rms[s][j] = value;
            } else {
                return Err(ParamError::Unknown(
                    name.to_string(),
                    self.names().join(", "),
                ));
            }
        }
        out.model.validate()?;
        Ok(out)
    }
}

fn parse_noise_name<const N: usize>(name: &str) -> Option<(usize, usize)> {
    let upper = name.to_ascii_uppercase();
    for (s, sig) in SIGNALS.iter().enumerate() {
        if let Some(rest) = upper
            .strip_prefix(sig)
            .and_then(|r| r.strip_prefix("_NOISE_RMS"))
        {
            let j: usize = rest.parse().ok()?;
            if (1..=N).contains(&j) {
                return Some((s, j - 1));
            }
        }
    }
    None
}

/// `SAFE_D<j>` (1-based, case-insensitive) → joint index.
fn parse_safe_d<const N: usize>(name: &str) -> Option<usize> {
    let rest = name
        .get(..6)?
        .eq_ignore_ascii_case("SAFE_D")
        .then(|| &name[6..])?;
    let j: usize = rest.parse().ok()?;
    (1..=N).contains(&j).then(|| j - 1)
}
