//! What the user fixes for an underactuated design (SPEC §9): the target
//! inertia `M_d` (constant, analytic or learned), the damping gain `K_v`,
//! the Lyapunov margin `c` on `∇²V_d(q*)`, the training domain over `q`
//! and the loss weights. `q* = 0` (upright wheel pendulum; ball at the
//! beam's centre, beam level): the equilibria an underactuated plant can be
//! given are those with `G⊥ ∇V(q*) = 0`, and the analytic baselines are
//! written for the origin.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::plant::{MechanicalSystem, SystemError};
use crate::under::closed_form::ClosedFormVd;
use crate::under::plant::UnderPlant;

/// How `M_d` (and `J2`) are obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum InertiaDesign {
    /// A constant `M_d = [[a1, a2], [a2, a3]]` with `J2 = 0`: the
    /// inertia-wheel pendulum's design, where the kinetic equation holds
    /// identically and the network learns `V_d` only.
    Constant { a1: f64, a2: f64, a3: f64 },
    /// A plant file's known solution (`[baseline]`): its `M_d(q)` and
    /// `J2(q, p)`; the network learns `V_d` (the ball and beam's Ortega et
    /// al. design, SPEC §9; weights files from before it was a file call
    /// it `ball_beam_analytic`).
    #[serde(alias = "ball_beam_analytic")]
    FileBaseline,
    /// `M_d(q) = L(q) L(q)ᵀ + εI` and `J2 = [[0, j], [−j, 0]]`,
    /// `j = j(q)·p`, learned with `V_d`; `M_d11(q*)` is held at
    /// `m_d11_star` because `(αM_d, αJ2, V_d/α)` matches whenever
    /// `(M_d, J2, V_d)` does.
    /// Training starts from the file's known `M_d(q*)` (Ortega et al.'s for
    /// the ball and beam) or else the linearised start, scaled to that
    /// value (a constant; see `under::train` for the starts measured).
    Learned { m_d11_star: f64 },
}

impl InertiaDesign {
    /// The learned `M_d` at the scale of its start (`learned_start_m_d`:
    /// for the ball and beam Ortega et al.'s `M_d11(q*) = √(2L²)`); `None`
    /// for a file with no start.
    pub fn learned_for(plant: &UnderPlant) -> Option<Self> {
        learned_start_m_d(plant).map(|m_d0| InertiaDesign::Learned {
            m_d11_star: m_d0[(0, 0)],
        })
    }
}

/// Where a learned `M_d` starts (a constant): a plant file's known
/// `M_d(q*)` when it gives one (`[baseline]`; the ball and beam's
/// Ortega et al. design), else the linearised start `M_d0`
/// ([`crate::under::start`]); `None` without a start.
pub(crate) fn learned_start_m_d(plant: &UnderPlant) -> Option<nalgebra::Matrix2<f64>> {
    let file = plant.file_plant();
    match file.baseline() {
        Some(known) => Some(known.at(&[0.0, 0.0]).m_d),
        None => crate::under::start::linearised_start(plant, M_D_EPSILON).ok(),
    }
}

/// Weights of the loss terms (SPEC §9 "Loss").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderWeights {
    pub potential: f64,
    pub kinetic: f64,
    /// `‖∇V_d(q*)‖² + V_d(q*)²`.
    pub eq: f64,
    /// `max{0, c − λ_min(∇²V_d(q*))}`.
    pub lyap: f64,
    /// `(M_d11(q*) − m_d11_star)²` when `M_d` is learned.
    pub scale: f64,
    /// The potential matching to first order at `q*` when `M_d` is learned
    /// (0 for the shipped designs of the wheel and the ball and beam).
    #[serde(default)]
    pub linear: f64,
    /// `V_d(q) ≥ ½c‖q − q*‖²` at the collocation points, the Lyapunov
    /// margin over Ω and not only at `q*`: the potential matching leaves a
    /// function of the characteristic coordinate free, and on the
    /// cart-pole's known `M_d` the network's went negative a metre from
    /// `q*` while matching to 0.3 % (docs/METHOD.md §11). Weighted where
    /// `M_d` is given (a known solution satisfies it); 0 for a learned one.
    #[serde(default)]
    pub floor: f64,
}

impl Default for UnderWeights {
    fn default() -> Self {
        Self {
            potential: 1.0,
            kinetic: 1.0,
            eq: 1.0,
            lyap: 1.0,
            scale: 1.0,
            linear: 0.0,
            floor: 0.0,
        }
    }
}

/// An underactuated design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderDesign {
    pub inertia: InertiaDesign,
    /// Damping injection `u_di = −K_v Gᵀ ∇_p H_d`.
    pub k_v: f64,
    /// Required `λ_min(∇²V_d(q*))`.
    pub c: f64,
    /// The analytic baseline's free gain: `k` of `(k/2) z²` (wheel) or
    /// `k_p` (ball and beam).
    pub baseline_gain: f64,
    /// Training and check domain over `q`.
    pub q_min: Vec<f64>,
    pub q_max: Vec<f64>,
    /// Momentum half-range of `Ω` per coordinate (the region estimate's
    /// box; training and the check work over `q`).
    #[serde(default = "default_p_max")]
    pub p_max: Vec<f64>,
    pub weights: UnderWeights,
}

/// `p_max` of a file written before it existed.
fn default_p_max() -> Vec<f64> {
    vec![1.0, 1.0]
}

/// `ε` of a learned `M_d = L Lᵀ + εI`.
pub(crate) const M_D_EPSILON: f64 = 1e-2;

impl UnderDesign {
    /// The defaults of a plant file: its suggested design (`[design]`: the
    /// wheel's is the paper's constant `M_d = (1, −1.5, 6)`, `k = 0.1`,
    /// `K_v = 10`, SPEC §9, with every loss weight 1); else its known `M_d`,
    /// `J2` with its `K_v` where it gives them (the ball and beam:
    /// Ortega et al.'s, `K_v = 150` and `k_p = 5` measured to converge,
    /// docs/METHOD.md §9); else a learned `M_d` from the linearised start.
    /// `[design]`'s `k_v`, `c` and `gain` apply to each of these.
    pub fn default_for(plant: &UnderPlant) -> Self {
        let file = plant.file_plant();
        let (q_min, q_max) = file.q_range();
        let start_design = (file.design_inertia().is_none() && file.baseline().is_none())
            .then(|| crate::under::start::linearised_design(plant, M_D_EPSILON).ok())
            .flatten();
        // Where the start holds ∇²V_d(q*), c only guards the minimum:
        // half the held curvature.
        let start_c = start_design
            .and_then(|d| d.v_d_hess)
            .map(|k| 0.5 * k.symmetric_eigenvalues().min());
        let (inertia, k_v, weights) = match (file.design_inertia(), file.baseline()) {
            // M_d given: the kinetic matching holds identically and the
            // network learns V_d, every term weighted alike (SPEC §9).
            (Some(m_d), _) => (
                InertiaDesign::Constant {
                    a1: m_d[(0, 0)],
                    a2: m_d[(0, 1)],
                    a3: m_d[(1, 1)],
                },
                1.0,
                UnderWeights::default(),
            ),
            // As the hand-written ball and beam: the known M_d, J2, the
            // network learns V_d, the equilibrium rows weighted.
            (None, Some(known)) => (
                InertiaDesign::FileBaseline,
                known.k_v().unwrap_or(1.0),
                UnderWeights {
                    eq: 100.0,
                    floor: 1.0,
                    ..UnderWeights::default()
                },
            ),
            // Without a start there is nothing to train; validate then
            // says why.
            // The start's K_v makes the learned loop's linearisation the
            // LQR's where the start matches it (under::start).
            (None, None) => (
                InertiaDesign::learned_for(plant)
                    .unwrap_or(InertiaDesign::Learned { m_d11_star: 0.0 }),
                start_design.and_then(|d| d.k_v).unwrap_or(1.0),
                UnderWeights {
                    // With the LQR's fast loop held at q*, the kinetic
                    // residual lagged the potential one (the acrobot,
                    // seed 0, 400 iterations: 2.9 % against 0.36 % at
                    // weight 1; 1.4 % at 10; seeds 0-3 at 800 iterations:
                    // 2 of 4 pass at 10, 2 at 100, the others' kinetic
                    // closer to 1 % at 100: 1.04-1.19 % against 1.6-2.5 %;
                    // at 100 all four pass within 1,500 iterations).
                    kinetic: 100.0,
                    eq: 100.0,
                    lyap: 100.0,
                    linear: 100.0,
                    // M_d(q*) held at the start (see under::train).
                    scale: 100.0,
                    ..UnderWeights::default()
                },
            ),
        };
        let suggested = file.suggested_design();
        let suggested =
            |key: fn(&crate::plant_file::DesignSection) -> Option<f64>| suggested.and_then(key);
        Self {
            inertia,
            k_v: suggested(|d| d.k_v).unwrap_or(k_v),
            c: suggested(|d| d.c).or(start_c).unwrap_or(0.05),
            baseline_gain: suggested(|d| d.gain).unwrap_or(1.0),
            q_min: q_min.to_vec(),
            q_max: q_max.to_vec(),
            p_max: file.p_max().to_vec(),
            weights,
        }
    }

    pub fn q_star(&self) -> [f64; 2] {
        [0.0, 0.0]
    }
    pub fn x_star(&self) -> Vec<f64> {
        vec![0.0; 4]
    }
    pub fn learns_inertia(&self) -> bool {
        matches!(self.inertia, InertiaDesign::Learned { .. })
    }
    pub(crate) fn domain_center(&self) -> Vec<f64> {
        self.q_min
            .iter()
            .zip(&self.q_max)
            .map(|(a, b)| 0.5 * (a + b))
            .collect()
    }
    pub(crate) fn domain_half_width(&self) -> Vec<f64> {
        self.q_min
            .iter()
            .zip(&self.q_max)
            .map(|(a, b)| 0.5 * (b - a))
            .collect()
    }

    /// The closed-form `V_d` of a constant `M_d` on this plant, where it
    /// exists (the wheel's: `z = q2 + γ2 q1`).
    pub fn closed_form(&self, plant: &UnderPlant) -> Option<ClosedFormVd> {
        match self.inertia {
            InertiaDesign::Constant { a1, a2, a3 } => {
                ClosedFormVd::of(plant, [a1, a2, a3], self.baseline_gain)
            }
            _ => None,
        }
    }

    /// Whether the baseline is the LQR at `x*`: neither a known solution
    /// in the plant file (`[baseline]`) nor a closed-form `V_d` of this
    /// design.
    pub fn baseline_is_lqr(&self, plant: &UnderPlant) -> bool {
        plant.file_plant().baseline().is_none() && self.closed_form(plant).is_none()
    }

    /// Checks the design against the plant; each error says what to change.
    pub fn validate(&self, plant: &UnderPlant) -> Result<(), UnderDesignError> {
        plant.validate().map_err(UnderDesignError::Plant)?;
        for (name, value) in [
            ("K_v", self.k_v),
            ("c", self.c),
            ("baseline gain", self.baseline_gain),
        ] {
            if !value.is_finite() || value <= 0.0 {
                return Err(UnderDesignError::Positive { name, value });
            }
        }
        if self.q_min.len() != 2 || self.q_max.len() != 2 {
            return Err(UnderDesignError::Domain(
                "q_min and q_max need two entries".into(),
            ));
        }
        for i in 0..2 {
            let (lo, hi) = (self.q_min[i], self.q_max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < 0.0 && hi > 0.0) {
                return Err(UnderDesignError::Domain(format!(
                    "q{} must range over a finite interval around q* = 0 (got [{lo}, {hi}])",
                    i + 1
                )));
            }
        }
        let w = &self.weights;
        for (name, value) in [
            ("potential", w.potential),
            ("kinetic", w.kinetic),
            ("eq", w.eq),
            ("lyap", w.lyap),
            ("scale", w.scale),
            ("linear", w.linear),
        ] {
            if !value.is_finite() || value < 0.0 {
                return Err(UnderDesignError::Weight { name, value });
            }
        }
        let file = plant.file_plant();
        match &self.inertia {
            InertiaDesign::Constant { a1, a2, a3 } => {
                validate_file_constant(plant, file, [*a1, *a2, *a3])
            }
            InertiaDesign::FileBaseline => {
                if file.baseline().is_none() {
                    return Err(UnderDesignError::NoFileBaseline {
                        plant: plant.title(),
                    });
                }
                Ok(())
            }
            InertiaDesign::Learned { .. } => {
                if file.baseline().is_none() {
                    crate::under::start::linearised_start(plant, M_D_EPSILON)
                        .map_err(|why| UnderDesignError::NoStart { why })?;
                }
                self.validate_scale()
            }
        }
    }

    /// `M_d11(q*)` of a learned `M_d`: finite and above `ε`.
    fn validate_scale(&self) -> Result<(), UnderDesignError> {
        match self.inertia {
            InertiaDesign::Learned { m_d11_star } => {
                if !m_d11_star.is_finite() || m_d11_star <= M_D_EPSILON {
                    return Err(UnderDesignError::Positive {
                        name: "M_d11(q*)",
                        value: m_d11_star,
                    });
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// A constant `M_d = [[a1, a2], [a2, a3]]`: finite and positive definite.
fn validate_positive_definite([a1, a2, a3]: [f64; 3]) -> Result<(), UnderDesignError> {
    if ![a1, a2, a3].iter().all(|v| v.is_finite()) {
        return Err(UnderDesignError::NotFinite);
    }
    if a1 <= 0.0 || a1 * a3 <= a2 * a2 {
        return Err(UnderDesignError::NotPositiveDefinite {
            a1,
            det: a1 * a3 - a2 * a2,
        });
    }
    Ok(())
}

/// A user's constant `M_d = [[a1, a2], [a2, a3]]` for a plant file:
/// positive definite, a constant `M(q)` (else the kinetic equation cannot
/// match with `J2 = 0`), and a positive linearised margin.
fn validate_file_constant(
    plant: &UnderPlant,
    file: &crate::plant_file::FilePlant,
    m_d: [f64; 3],
) -> Result<(), UnderDesignError> {
    validate_positive_definite(m_d)?;
    let [a1, a2, a3] = m_d;
    // J2 = 0 and M_d constant leave the kinetic equation
    // G⊥∇_q(pᵀM⁻¹p) = 0, which holds only for a constant M.
    let (q_min, q_max) = file.q_range();
    let corners = [
        [q_min[0], q_min[1]],
        [q_min[0], q_max[1]],
        [q_max[0], q_min[1]],
        [q_max[0], q_max[1]],
        [0.5 * q_max[0], 0.5 * q_min[1]],
    ];
    let varies = corners.iter().any(|q| {
        file.mass_matrix_grad(q)
            .iter()
            .any(|d| d.amax() > 1e-12 * file.mass_matrix(q).amax())
    });
    if varies {
        return Err(UnderDesignError::ConstantNeedsConstantM {
            plant: plant.title(),
        });
    }
    let m_d = nalgebra::Matrix2::new(a1, a2, a2, a3);
    let margin = crate::under::start::linearised_margin(plant, &m_d);
    if margin.is_nan() || margin <= 0.0 {
        return Err(UnderDesignError::NoLinearisedMinimum { margin });
    }
    Ok(())
}

/// An underactuated design the tool cannot train.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum UnderDesignError {
    #[error("{0}")]
    Plant(SystemError),
    #[error("{name} = {value} must be a positive finite number")]
    Positive { name: &'static str, value: f64 },
    #[error("loss weight {name} = {value} must be finite and non-negative")]
    Weight { name: &'static str, value: f64 },
    #[error("domain: {0}")]
    Domain(String),
    #[error("M_d has a non-finite entry")]
    NotFinite,
    #[error(
        "M_d = [[a1, a2], [a2, a3]] must be positive definite: a1 = {a1} must be > 0 and \
         a1·a3 − a2² = {det:.4} must be > 0 (the desired kinetic energy ½ pᵀM_d⁻¹p is the \
         closed loop's kinetic energy)"
    )]
    NotPositiveDefinite { a1: f64, det: f64 },
    #[error("{why}")]
    NoStart { why: String },
    #[error(
        "the {plant}'s file gives no known solution ([baseline] with its M_d, J2 and V_d); \
         learn M_d instead"
    )]
    NoFileBaseline { plant: String },
    #[error(
        "a constant M_d (J2 = 0) matches the {plant}'s kinetic equation only if its M(q) is \
         constant; learn M_d instead"
    )]
    ConstantNeedsConstantM { plant: String },
    #[error(
        "no V_d has a minimum at q* with this M_d: the linearised potential matching needs \
         G⊥ M_d M⁻¹ ∇²V G⊥ᵀ > 0 at q*, here {margin:.4}"
    )]
    NoLinearisedMinimum { margin: f64 },
}

/// The solved check's initial states `(q1, q2, p1, p2)`: the plant file's
/// `[check]` states (the wheel's are SPEC §9's with the swing-up from
/// `q1 = 3` mirrored; the ball and beam's the ball off centre either way,
/// the beam tilted, both, and a push).
pub fn check_initial_states(plant: &UnderPlant) -> Vec<Vec<f64>> {
    plant.file_plant().check_states()
}
