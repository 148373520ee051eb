//! A test-only scheme, written by following the README's "add a scheme" walkthrough: M̄ is
//! diag(initial_m) and N̄ is the torque applied over the last period, low-passed by a first-order
//! lag of time constant `lag_s` (a crude disturbance estimate). It is one file and one variant of
//! [`super::SchemeConfig`]; its test runs it in closed loop against the plant library.

use super::{bad, Context, Observed, Part, SchemeError, Step, Terms};
use crate::observation::Observation;

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// `scheme = "hold"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HoldSettings {
    #[serde(default = "d_lag")]
    pub lag_s: f64,
}

fn d_lag() -> f64 {
    0.05
}

#[derive(Debug, Clone)]
pub struct Hold<const N: usize> {
    m: SMatrix<f64, N, N>,
    n: SVector<f64, N>,
    alpha: f64,
}

impl<const N: usize> Hold<N> {
    pub fn new(s: &HoldSettings, cx: &Context<N>) -> Result<Self, SchemeError> {
        if !(s.lag_s.is_finite() && s.lag_s >= 0.0) {
            return Err(bad("lag_s", "must be finite and >= 0"));
        }
        Ok(Self {
            m: *cx.m0,
            n: SVector::zeros(),
            alpha: cx.ts / (s.lag_s + cx.ts),
        })
    }
}

impl<const N: usize> Part<N> for Hold<N> {
    fn observe(&mut self, s: &Step<N>) -> Observed<N> {
        let next = self.n + (s.applied - self.n) * self.alpha;
        if next.iter().all(|v| v.is_finite()) {
            self.n = next;
        }
        Observed::default()
    }

    fn terms(&self) -> Terms<N> {
        Terms {
            m_bar: self.m,
            n_bar: self.n,
        }
    }

    fn start_from(&mut self, t: &Terms<N>, _last: Option<&Observation<N>>) {
        self.n = t.n_bar;
    }
}

impl super::Settings for HoldSettings {
    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(Hold::new(self, cx)?))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use crate::cycle::{Controller, Observation, Output};
    use crate::session::Session;
    use crate::ControllerConfig;
    use plant::config::PlantConfig;
    use plant::{PlantSetup, PlantSim};
    use scenario::trajectory::{Trajectory, TrajectoryConfig};

    /// Closed loop on the paper's arm (noise-free) for `cycles`, the settings overlay
    /// `switches[i].1` installed at cycle `switches[i].0`; every output, in order.
    pub(crate) fn closed_loop(
        settings: &str,
        cycles: u64,
        switches: &[(u64, &str)],
    ) -> Vec<Output<2>> {
        let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        let setup = PlantSetup::planar2(&PlantConfig::default(), &traj, 10.0, 1).unwrap();
        let cfg: ControllerConfig = toml::from_str(settings).unwrap();
        let c = Controller::<2>::new(&cfg, &traj, 1e-3, Some(setup.params.model)).unwrap();
        let mut s = Session::new(c, None, false);
        let mut p = PlantSim::new(&setup);
        let mut out = Vec::new();
        for k in 0..cycles {
            for (at, text) in switches {
                if *at == k {
                    let t: toml::Table = toml::from_str(text).unwrap();
                    assert_eq!(s.reconfigure(&t).unwrap(), k, "holds from this cycle");
                }
            }
            let (m, fl) = p.measure();
            s.take(
                &Observation {
                    k,
                    q: m.q,
                    qd: m.qd,
                    tau: m.tau,
                },
                fl,
            );
            let o = s.control();
            p.advance(Some(&o.tau));
            out.push(o);
        }
        out
    }

    pub(crate) fn max_e(outs: &[Output<2>], from: usize) -> f64 {
        outs[from..]
            .iter()
            .flat_map(|o| o.e.iter().map(|e| e.abs()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_test_only_scheme_is_built_from_its_config_and_tracks_in_closed_loop() {
        let hold = closed_loop(
            "scheme = \"hold\"\nlag_s = 0.02\ninitial_m = [3.0, 0.2]",
            4000,
            &[],
        );
        let pid = closed_loop("scheme = \"pid\"\ninitial_m = [3.0, 0.2]", 4000, &[]);
        let (h, p) = (max_e(&hold, 500), max_e(&pid, 500));
        eprintln!("max |e| after 0.5 s: hold {h}, pid {p}");
        assert!(hold.iter().all(|o| o.tau.iter().all(|t| t.is_finite())));
        assert!(h < 0.05, "hold does not track: {h}");
        // a setting of another scheme cannot be written for it
        let bad: Result<ControllerConfig, _> = toml::from_str("scheme = \"hold\"\nwindow_s = 0.1");
        assert!(bad.is_err());
        let bad: ControllerConfig = toml::from_str("scheme = \"hold\"\nlag_s = -1").unwrap();
        let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        let e = Controller::<2>::new(&bad, &traj, 1e-3, None).unwrap_err();
        assert!(e.to_string().contains("lag_s"), "{e}");
    }
}
