//! The `[controller]` section of a scenario file: the settings every scheme shares (the law of
//! eq. (3) and its inputs), and the scheme with its own settings.
//!
//! ```toml
//! [controller]
//! # shared by every scheme
//! gains = { pole = 20.0 }    # or { lambda_d = 60, lambda_p = 1200, lambda_i = 8000 }
//! torque_limit_nm = 300.0    # default: the description's effort ratings, else 1000 rad/s² × the found scale
//! integral_limit = 1.0       # rad·s
//! velocity = { source = "measured" }   # or { source = "differentiator", cutoff_hz = 30, zeta = 0.8 }
//! initial_m = [4.0, 0.25]    # each joint's inertia scale; default: found by commissioning
//!
//! scheme = "mf"              # mf | fd | pid | computed-torque | tdc | adrc; what follows is mf's
//! window_s = 0.05            # T; the window has T/Ts intervals (the paper: 0.1)
//! regressor = "velocity"     # velocity (−∫g′q̇ from the law's q̇) | position (the paper: ∫g″q)
//! prefilter = { cutoff_hz = 15, order = 4 }   # low-pass q and τ before the window (default: none)
//! bank = [ { family = "sin", l = [4, 5, 6, 7, 8, 9, 10, 11, 12] },
//!          { family = "poly", ab = [[4, 4], [4, 6], [6, 4], [4, 8], [8, 4], [6, 6]] } ]
//! step_bound = { m = 0.02, n0 = 0.5, n1 = 10.0 }   # per 1 ms cycle
//! eig_floor = 0.25           # M̄ ⪰ eig_floor · diag(scale)
//! max_cond = 1e8
//! n_source = { source = "tdc", filter_hz = 40, after_s = 1, m_factor = "auto" }   # the default | { source = "window" } (the paper) | { source = "eso", bandwidth = 200 }
//! ```
//!
//! The scheme's own settings are a tagged enum ([`SchemeConfig`], one variant per file in
//! [`crate::scheme`]): a setting of another scheme is an unknown key, refused with the list of
//! the ones this scheme takes.
//!
//! Nothing with a unit is fixed here. `initial_m` is each joint's inertia scale, a gain scale
//! rather than a model: it sets the M̄ before the first estimate (and the fixed M̄ of pid, tdc
//! and adrc), and the estimator's floor (M̄ ⪰ eig_floor · diag(scale)), step bounds and
//! equation weights are per unit of it. Joint inertias of real arms span six decades, so by
//! default it is found: the loop starts with a few milliseconds of commissioning
//! ([`crate::commission`]) that measures 1/(M⁻¹)_jj of every joint from its response to small
//! coded torque probes, then closes. Given, it skips commissioning.

pub use crate::scheme::shared::{Prefilter, StepBound};
pub use crate::scheme::{Scheme, SchemeConfig};
use serde::{Deserialize, Serialize};

/// `[controller]`: the shared law settings and the scheme.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControllerConfig {
    pub law: LawConfig,
    pub scheme: SchemeConfig,
}

/// The settings of eq. (3) every scheme shares.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LawConfig {
    #[serde(default)]
    pub gains: GainsConfig,
    /// One limit for every joint, N·m; absent: each joint's effort rating from the
    /// description, or [`crate::commission::LIMIT_PER_SCALE`] × its found scale where the
    /// description has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_limit_nm: Option<f64>,
    #[serde(default = "default_integral_limit")]
    pub integral_limit: f64,
    #[serde(default)]
    pub velocity: VelocityConfig,
    /// Diagonal of the initial M̄ per joint (default 1 for every joint).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_m: Option<Vec<f64>>,
}

/// The keys of [`LawConfig`]: everything else in `[controller]` belongs to the scheme.
pub const LAW_KEYS: [&str; 5] = [
    "gains",
    "torque_limit_nm",
    "integral_limit",
    "velocity",
    "initial_m",
];

impl Default for LawConfig {
    fn default() -> Self {
        toml::from_str("").expect("defaults parse")
    }
}

impl ControllerConfig {
    pub fn kind(&self) -> Scheme {
        self.scheme.kind()
    }

    /// The law's settings as a TOML table.
    pub fn law_table(&self) -> toml::Table {
        toml::Table::try_from(&self.law).unwrap_or_default()
    }

    /// The paper's scheme's settings, if that is the scheme.
    pub fn mf(&self) -> Option<&crate::scheme::mf::MfSettings> {
        match &self.scheme {
            SchemeConfig::Mf(m) => Some(m),
            _ => None,
        }
    }

    /// The estimation window, s, of a scheme that has one.
    pub fn window_s(&self) -> Option<f64> {
        match &self.scheme {
            SchemeConfig::Mf(m) => Some(m.window_s),
            SchemeConfig::Fd(f) => Some(f.window_s),
            _ => None,
        }
    }

    /// The whole section as a TOML table (what `controller get` prints and the report lists).
    pub fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::try_from(&self.law).unwrap_or_default();
        t.extend(toml::Table::try_from(&self.scheme).unwrap_or_default());
        t
    }

    /// Parses a `[controller]` table.
    pub fn from_table(mut t: toml::Table) -> Result<Self, String> {
        let mut law = toml::Table::new();
        for k in LAW_KEYS {
            if let Some(v) = t.remove(k) {
                law.insert(k.to_string(), v);
            }
        }
        t.entry("scheme")
            .or_insert_with(|| toml::Value::String("mf".into()));
        let law = LawConfig::deserialize(law).map_err(|e| e.message().to_string())?;
        let scheme = SchemeConfig::deserialize(t).map_err(|e| {
            // serde names the scheme's own fields; say that the law's are accepted too
            let m = e.message().to_string();
            if m.starts_with("unknown field") {
                format!("{m} (or one of the law's: {})", LAW_KEYS.join(", "))
            } else {
                m
            }
        })?;
        Ok(Self { law, scheme })
    }

    /// These settings with `overlay` written over them (a `controller set`, a timeline entry).
    /// A table value merges key by key (`gains.pole = 30` keeps nothing of the old gains but
    /// what it does not contradict: giving `pole` drops lambda_*), except a tagged choice that
    /// names its `source` (`n_source = { source = "tdc", filter_hz = 30 }`, `velocity = {
    /// source = … }`), which replaces the old value whole; `n_source.filter_hz = 60` merges.
    /// Changing the scheme drops every setting of the old one: the new scheme starts from its
    /// defaults and the overlay.
    pub fn overlaid(&self, overlay: &toml::Table) -> Result<Self, String> {
        let mut t = self.to_table();
        let new_scheme = overlay.get("scheme").and_then(|v| v.as_str());
        if new_scheme.is_some_and(|s| s != self.kind().name()) {
            t.retain(|k, _| LAW_KEYS.contains(&k));
        }
        for (k, v) in overlay {
            merge(&mut t, k, v);
        }
        Self::from_table(t)
    }
}

impl ControllerConfig {
    /// [`ControllerConfig::overlaid`] with the overlay as TOML text.
    pub fn with(&self, text: &str) -> Result<Self, String> {
        let t: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        self.overlaid(&t)
    }

    /// The settings with only the scheme changed (its own settings at their defaults, the
    /// law's kept).
    pub fn with_scheme(&self, s: Scheme) -> Self {
        self.with(&format!("scheme = \"{}\"", s.name()))
            .unwrap_or_else(|_| self.clone())
    }
}

fn merge(t: &mut toml::Table, k: &str, v: &toml::Value) {
    match (t.get_mut(k), v) {
        (Some(toml::Value::Table(old)), toml::Value::Table(new)) if k == "gains" => {
            // pole and lambda_* exclude each other: the overlay's form wins
            if new.contains_key("pole") {
                old.retain(|k, _| k == "pole");
            } else if new.keys().any(|k| k.starts_with("lambda")) {
                old.remove("pole");
            }
            for (k2, v2) in new {
                old.insert(k2.clone(), v2.clone());
            }
        }
        // a tagged choice that names its variant (`n_source = { source = "tdc", … }`) is
        // that value whole: nothing of the old variant's settings carries over
        (Some(toml::Value::Table(old)), toml::Value::Table(new)) if !new.contains_key("source") => {
            for (k2, v2) in new {
                merge(old, k2, v2);
            }
        }
        _ => {
            t.insert(k.to_string(), v.clone());
        }
    }
}

impl<'de> Deserialize<'de> for ControllerConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let t = toml::Table::deserialize(d)?;
        Self::from_table(t).map_err(serde::de::Error::custom)
    }
}

impl Serialize for ControllerConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_table().serialize(s)
    }
}

/// Gains by pole placement or given directly.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct GainsConfig {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pole: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lambda_d: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lambda_p: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lambda_i: Option<f64>,
}

/// Source of ė.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields, tag = "source", rename_all = "kebab-case")]
pub enum VelocityConfig {
    /// The plant's measured q̇.
    #[default]
    Measured,
    /// A causal differentiator of the measured q.
    Differentiator {
        #[serde(default = "d_cut")]
        cutoff_hz: f64,
        #[serde(default = "d_zeta")]
        zeta: f64,
    },
}

fn default_integral_limit() -> f64 {
    1.0
}
fn d_cut() -> f64 {
    30.0
}
fn d_zeta() -> f64 {
    0.8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<ControllerConfig, String> {
        ControllerConfig::from_table(toml::from_str(s).map_err(|e| e.to_string())?)
    }

    #[test]
    fn an_empty_section_is_the_papers_scheme_with_defaults() {
        let c = parse("").unwrap();
        assert_eq!(c.kind(), Scheme::Mf);
        assert_eq!(c, ControllerConfig::default());
    }

    #[test]
    fn a_setting_of_another_scheme_is_refused_by_name() {
        let e = parse("scheme = \"tdc\"\nwindow_s = 0.1").unwrap_err();
        assert!(e.contains("unknown field `window_s`"), "{e}");
        let e = parse("adrc_bandwidth = 100").unwrap_err();
        assert!(
            e.contains("adrc_bandwidth") && e.contains("initial_m"),
            "{e}"
        );
        assert!(parse("scheme = \"adrc\"\nadrc_bandwidth = 100").is_ok());
        let e = parse("scheme = \"nope\"").unwrap_err();
        assert!(e.contains("unknown variant `nope`"), "{e}");
    }

    #[test]
    fn the_table_round_trips_for_every_scheme() {
        for &s in Scheme::ALL {
            let c = parse(&format!("scheme = \"{}\"\ninitial_m = [2, 3]", s.name())).unwrap();
            assert_eq!(c.kind(), s);
            assert_eq!(ControllerConfig::from_table(c.to_table()).unwrap(), c);
        }
    }

    #[test]
    fn an_overlay_merges_keys_and_a_new_scheme_drops_the_old_ones_settings() {
        let c =
            parse("window_s = 0.2\ngains = { lambda_d = 60, lambda_p = 1200, lambda_i = 8000 }")
                .unwrap();
        let o: toml::Table = toml::from_str("gains.pole = 30\nstep_bound.m = 0.01").unwrap();
        let d = c.overlaid(&o).unwrap();
        assert_eq!(d.law.gains.pole, Some(30.0));
        assert_eq!(d.law.gains.lambda_d, None);
        let SchemeConfig::Mf(mf) = &d.scheme else {
            panic!()
        };
        assert_eq!(
            (mf.window_s, mf.step_bound.m, mf.step_bound.n0),
            (0.2, 0.01, 0.5)
        );
        let o: toml::Table = toml::from_str("scheme = \"tdc\"").unwrap();
        let t = c.overlaid(&o).unwrap();
        assert_eq!(t.kind(), Scheme::Tdc);
        assert_eq!(t.law, c.law);
        // the same scheme again keeps its settings
        let o: toml::Table = toml::from_str("scheme = \"mf\"").unwrap();
        assert_eq!(c.overlaid(&o).unwrap(), c);
        let o: toml::Table = toml::from_str("scheme = \"tdc\"\nwindow_s = 0.1").unwrap();
        assert!(c.overlaid(&o).is_err());
    }

    #[test]
    fn an_overlay_naming_a_source_replaces_the_choice_and_one_without_merges_into_it() {
        use crate::scheme::mf::NSource;
        let n_source = |c: &ControllerConfig| match &c.scheme {
            SchemeConfig::Mf(m) => m.n_source,
            _ => panic!("not mf"),
        };
        let c = parse("").unwrap();
        assert_eq!(n_source(&c), NSource::DEFAULT);
        // a value that names its source is that value, as in a file
        let d = c
            .with("n_source = { source = \"tdc\", filter_hz = 30 }")
            .unwrap();
        let file = parse("n_source = { source = \"tdc\", filter_hz = 30 }").unwrap();
        assert_eq!(d, file);
        assert_eq!(
            n_source(&d),
            NSource::Tdc {
                filter_hz: Some(30.0),
                after_s: None,
                m_factor: None
            }
        );
        let w = c.with("n_source = { source = \"window\" }").unwrap();
        assert_eq!(n_source(&w), NSource::Window {});
        // a key of the choice in force merges into it
        let e = c.with("n_source.filter_hz = 60").unwrap();
        let NSource::Tdc {
            filter_hz,
            after_s,
            m_factor,
        } = n_source(&e)
        else {
            panic!()
        };
        assert_eq!(
            (filter_hz, after_s, m_factor),
            (
                Some(60.0),
                Some(1.0),
                Some(crate::scheme::mf::MFactor::Auto)
            )
        );
        // a setting of another source is refused, in a file and in an overlay
        assert!(parse("n_source = { source = \"window\", filter_hz = 40 }").is_err());
        assert!(w.with("n_source.filter_hz = 60").is_err());
    }

    #[test]
    fn law_keys_are_the_fields_of_the_law() {
        let law = LawConfig {
            initial_m: Some(vec![1.0]),
            torque_limit_nm: Some(100.0),
            ..LawConfig::default()
        };
        let t = toml::Table::try_from(&law).unwrap();
        let mut keys: Vec<&str> = t.keys().map(String::as_str).collect();
        let mut want = LAW_KEYS.to_vec();
        keys.sort();
        want.sort();
        assert_eq!(keys, want);
    }
}
