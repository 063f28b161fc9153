//! What a plant file says, as written: the TOML of `plants/*.toml`, and the
//! same shape as JSON inside a weights file or a shared link.

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// One entry of a formula field: a number or a formula's text.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Entry {
    Number(f64),
    Formula(String),
}

impl Entry {
    /// The formula's text (a number written as Rust writes it, which
    /// parses back to the same `f64`).
    pub fn text(&self) -> String {
        match self {
            Entry::Number(value) => format_number(*value),
            Entry::Formula(text) => text.clone(),
        }
    }
}

impl From<&str> for Entry {
    fn from(text: &str) -> Self {
        Entry::Formula(text.to_owned())
    }
}

/// A number as a formula would write it (`1`, `0.25`, `1e-6`), shortest
/// round-trip form.
pub(crate) fn format_number(value: f64) -> String {
    format!("{value:?}").trim_end_matches(".0").to_owned()
}

/// The parameters in the order the file gives them (each a slider).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Parameters(pub Vec<(String, f64)>);

impl Parameters {
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.0.iter().map(|(n, _)| n.as_str())
    }
}

impl Serialize for Parameters {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, value) in &self.0 {
            map.serialize_entry(name, value)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Parameters {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct InOrder;
        impl<'de> Visitor<'de> for InOrder {
            type Value = Parameters;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a table of parameter names and numbers")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Parameters, A::Error> {
                let mut out = Vec::new();
                while let Some((name, value)) = map.next_entry::<String, f64>()? {
                    if out.len() >= crate::limits::MAX_PLANT_PARAMETERS {
                        return Err(serde::de::Error::custom(format!(
                            "more than {} parameters",
                            crate::limits::MAX_PLANT_PARAMETERS
                        )));
                    }
                    out.push((name, value));
                }
                Ok(Parameters(out))
            }
        }
        deserializer.deserialize_map(InOrder)
    }
}

/// `[energy]`: the plant's Hamiltonian data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergySection {
    /// `M(q)`, n × n formulas of the coordinates and parameters.
    pub mass_matrix: Vec<Vec<Entry>>,
    /// `V(q)`, J.
    pub potential: Entry,
    /// `D`, n × n, constant in `q`; left out: no damping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<Vec<Vec<Entry>>>,
    /// `G`, n × m, constant in `q`; left out: the identity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_matrix: Option<Vec<Vec<Entry>>>,
}

/// `[domain]`: the equilibrium and the box Ω the controller is designed on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    /// `q*`, one formula per coordinate (parameters and `pi` allowed).
    pub q_star: Vec<Entry>,
    /// Ω in `q`: `[low, high]` per coordinate.
    pub q_range: Vec<Vec<Entry>>,
    /// Ω's momentum half-range per coordinate.
    pub p_max: Vec<Entry>,
}

/// `[baseline]` of an underactuated plant: a known IDA-PBC solution
/// (`M_d`, `J2`, `V_d`), which the explorer and the check compare the
/// learned controller with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineSection {
    /// `M_d(q)`, n × n.
    pub inertia: Vec<Vec<Entry>>,
    /// `J2(q, p)`, n × n skew-symmetric, formulas of `q`, `p` (named
    /// `p_<coordinate>`) and the parameters; left out: zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub j2: Option<Vec<Vec<Entry>>>,
    /// `V_d(q)`.
    pub potential: Entry,
    /// Damping injection gain `K_v` (m × m); left out: the design's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_v: Option<Vec<Vec<Entry>>>,
}

/// `[design]` of an underactuated plant: optional; the design the tool
/// starts from when the file is opened (each key left out: the method's
/// default). A constant `inertia` asks for the design of a constant `M_d`
/// with `J2 = 0` (the inertia-wheel pendulum's, SPEC §9), where the network
/// learns `V_d` alone and, for a plant with constant `M` whose `V` is of one
/// coordinate, the closed-form `V_d` is the baseline (docs/METHOD.md §9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSection {
    /// A constant `M_d`, n × n formulas of the parameters, symmetric
    /// positive definite.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia: Option<Vec<Vec<Entry>>>,
    /// Damping injection gain `K_v`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_v: Option<f64>,
    /// The required `λ_min(∇²V_d(q*))`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c: Option<f64>,
    /// The closed-form `V_d`'s free gain `k` of `(k/2) z²`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
}

/// How the explorer draws the plant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DrawingKind {
    /// A chain of links hanging from a pivot; link `i` at angle `q_i`
    /// from the downward vertical.
    AbsoluteChain,
    /// A chain whose `q_i` is link `i`'s angle relative to link `i − 1`.
    RelativeChain,
    /// Bars, one per coordinate (any plant).
    Bars,
    /// A cart at `q1` on a rail with a pole at angle `q2` from upright
    /// (the first link is the pole's length).
    CartPole,
    /// A chain standing up from a pivot: link 1 at `q1` from the upward
    /// vertical, link `i` at `q_i` relative to link `i − 1` (the acrobot).
    UprightChain,
    /// A ball at `q1` (m) along a beam tilted by `q2` from level.
    BallBeam,
    /// A pendulum at `q1` from upright carrying a wheel turned to `q2`.
    InertiaWheel,
}

/// `[drawing]`: optional; left out, the plant is drawn as bars.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawingSection {
    pub kind: DrawingKind,
    /// Link lengths (formulas of the parameters), for chains.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub links: Vec<Entry>,
}

/// `[check]`: optional; the solved check's closed-loop runs of an
/// underactuated plant (left out: each coordinate at ± half its range, at
/// rest, for 40 s).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckSection {
    /// Initial states `(q, p)`, `2n` numbers each, `q` inside Ω.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub initial_states: Vec<Vec<f64>>,
    /// The horizon of each run, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_s: Option<f64>,
    /// The actuators' limit `|u_i| ≤ input_limit` in the check's runs,
    /// both controllers (left out: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_limit: Option<f64>,
    /// The limit in the check's basins map (left out: `input_limit`). The
    /// cart-pole's runs from ±1.0 rad need more than its 20 N from any
    /// controller while its basin is judged at 20 N (issue 25).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basin_input_limit: Option<f64>,
}

/// A plant file: its name, coordinates, parameters, energy, domain and
/// optionally a known solution and how to draw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantFile {
    pub name: String,
    /// One sentence shown beside the name (optional).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub about: String,
    /// The generalised coordinates' names, `n` of them.
    pub coordinates: Vec<String>,
    /// Name → value, SI units.
    #[serde(default)]
    pub parameters: Parameters,
    pub energy: EnergySection,
    pub domain: DomainSection,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<BaselineSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design: Option<DesignSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drawing: Option<DrawingSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check: Option<CheckSection>,
}
