//! Design data fixed by the user (SPEC §2) and its validation.
//!
//! Errors are designs the method cannot run (`I + J1` singular, `J2` not
//! skew-symmetric, …); warnings are designs it can run but whose residuals
//! cannot all reach zero (SPEC §4 notes), which a student should be told.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::plant::{System, SystemError};

/// The box `Ω` of collocation points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    pub q_min: Vec<f64>,
    pub q_max: Vec<f64>,
    pub p_min: Vec<f64>,
    pub p_max: Vec<f64>,
}

impl Domain {
    /// Lower corner of the box in state order `(q, p)`.
    pub fn lower(&self) -> Vec<f64> {
        self.q_min.iter().chain(&self.p_min).copied().collect()
    }
    pub fn upper(&self) -> Vec<f64> {
        self.q_max.iter().chain(&self.p_max).copied().collect()
    }
    pub fn center(&self) -> Vec<f64> {
        self.lower()
            .iter()
            .zip(self.upper())
            .map(|(lo, hi)| 0.5 * (lo + hi))
            .collect()
    }
    pub fn half_width(&self) -> Vec<f64> {
        self.lower()
            .iter()
            .zip(self.upper())
            .map(|(lo, hi)| 0.5 * (hi - lo))
            .collect()
    }
    pub fn contains(&self, x: &[f64]) -> bool {
        x.iter()
            .zip(self.lower().iter().zip(self.upper()))
            .all(|(v, (lo, hi))| *v >= *lo && *v <= hi)
    }
}

/// Where a residual is evaluated (SPEC §4 notes on the double pendulum).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResidualPoints {
    /// At the collocation points `x_k` themselves (the paper's literal loss).
    Collocation,
    /// At `(q_k, 0)`: removes the conflict with the matching equation.
    ZeroMomentum,
}

/// Everything the user chooses about the closed loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// Configuration to stabilise, rad.
    pub q_star: Vec<f64>,
    /// `J1` (n × n).
    pub j1: DMatrix<f64>,
    /// `J2` (n × n, skew-symmetric).
    pub j2: DMatrix<f64>,
    /// Margin on `σ(F_d)` and `σ(∇²H_d)`.
    pub c: f64,
    /// Weight of the complementary residual.
    pub lambda: f64,
    /// SPD gain of the complementary target `G_d (q - q*)`.
    pub g_d: DMatrix<f64>,
    /// Damping injection of the analytical baseline (n × n).
    pub k_v: DMatrix<f64>,
    pub domain: Domain,
    /// Where `f_comp` is evaluated.
    pub comp_points: ResidualPoints,
    /// Where `f_lyap` is evaluated.
    pub lyap_points: ResidualPoints,
    /// `c_cl`, s⁻¹: the closed-loop rate residual
    /// `max{0, c_cl + max Re σ(F_d(x*) ∇²H_d(x*))}` asks every mode of the
    /// closed loop linearised at `x*` to decay at least as fast as
    /// `e^(−c_cl t)`. Beyond the paper; `None` (the default) leaves it out.
    #[serde(default)]
    pub rate: Option<f64>,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum DesignError {
    #[error("infeasible design: I + J1 is singular (det = {det:.3e}); the matching equation cannot be solved for ∂H_d/∂p. Choose J1 with I + J1 invertible (J1 = -I is not).")]
    SingularInterconnection { det: f64 },
    #[error("J2 must be skew-symmetric (J2 + J2ᵀ has an entry of {max:.3e})")]
    J2NotSkew { max: f64 },
    #[error("G_d must be symmetric positive definite (smallest eigenvalue {min_eig:.3e})")]
    GdNotSpd { min_eig: f64 },
    #[error("K_v must be symmetric positive semidefinite")]
    KvNotPsd,
    #[error("c must be positive (got {0})")]
    NonPositiveC(f64),
    #[error("λ must be non-negative (got {0})")]
    NegativeLambda(f64),
    #[error("the closed-loop rate c_cl must be a positive number of s⁻¹ when set (got {0})")]
    NonPositiveRate(f64),
    #[error("x* = {0:?} lies outside the domain Ω")]
    StarOutsideDomain(Vec<f64>),
    #[error("the domain Ω is empty or inverted in coordinate {0}")]
    EmptyDomain(usize),
    #[error("{name} has the wrong size: expected {expected}, got {got}")]
    WrongSize {
        name: &'static str,
        expected: String,
        got: String,
    },
    #[error("{0} contains a non-finite number")]
    NonFinite(&'static str),
    #[error("{0}")]
    System(#[from] SystemError),
}

/// A design the method can run but not satisfy exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignWarning {
    pub message: String,
}

impl Design {
    /// The paper's design for a system, with the SPEC §2 defaults; a plant
    /// file's own `q*` and Ω.
    pub fn default_for(system: &System) -> Self {
        let n = system.dof();
        let plant = system.file_plant();
        // The paper's residual points: collocation for the pendulum, zero
        // momentum for more coordinates (SPEC §2).
        let points = if n == 1 {
            ResidualPoints::Collocation
        } else {
            ResidualPoints::ZeroMomentum
        };
        let (q_min, q_max) = plant.q_range();
        let q_star = plant.q_star().to_vec();
        let domain = Domain {
            q_min: q_min.to_vec(),
            q_max: q_max.to_vec(),
            p_min: plant.p_max().iter().map(|p| -p).collect(),
            p_max: plant.p_max().to_vec(),
        };
        let c = 0.4;
        let g_d = DMatrix::identity(n, n) * 5.0;
        let mut design = Design {
            q_star,
            j1: DMatrix::identity(n, n) * -0.5,
            j2: DMatrix::zeros(n, n),
            c,
            lambda: 1.0,
            g_d,
            k_v: DMatrix::zeros(n, n),
            domain,
            comp_points: points,
            lyap_points: points,
            rate: None,
        };
        design.k_v = design.default_k_v(system);
        design.c = design.default_c(system);
        design
    }

    /// The `c` the paper uses with this `J1` (SPEC §2): 0.4, except for the
    /// double pendulum with `J1 = diag(1.0)`, whose Lyapunov bound is 0.19,
    /// where it is 0.15.
    pub fn paper_c(system: &System, j1: &DMatrix<f64>) -> f64 {
        let n = system.dof();
        let is_identity = j1.shape() == (n, n) && (j1 - DMatrix::identity(n, n)).amax() < 1e-12;
        if n == 2 && is_identity {
            0.15
        } else {
            0.4
        }
    }

    /// The default `c` for this design's `J1`: the paper's
    /// ([`Design::paper_c`]), unless the plant is not one of the paper's
    /// and that `c` exceeds the p-curvature bound the matching equation fixes over Ω
    /// ([`Design::lyapunov_bound`]): then half the bound. Over the triple
    /// pendulum's bound of 0.396, c = 0.4 stalls at 14 % held-out matching,
    /// c = 0.3 at 11 %, c = 0.2 reaches 2.9 % (docs/MEASUREMENTS.md); where
    /// the paper's c is below the bound (the pendulum and double pendulum
    /// given as other files) it stays.
    pub fn default_c(&self, system: &System) -> f64 {
        let paper = Self::paper_c(system, &self.j1);
        if system.paper_plant().is_some() {
            return paper;
        }
        match self.lyapunov_bound(system) {
            Some(bound) if bound.is_finite() && bound > 0.0 && bound < paper => 0.5 * bound,
            _ => paper,
        }
    }

    /// One of the paper's cases: its defaults with `J1 = j1·I` and the `c`
    /// of [`Design::paper_c`].
    pub fn paper_case(system: &System, j1: f64) -> Self {
        let n = system.dof();
        let mut design = Self::default_for(system);
        design.j1 = DMatrix::identity(n, n) * j1;
        design.c = Self::paper_c(system, &design.j1);
        design
    }

    /// `K_v = 2 √(G_d,ii M_ii(q*))` per axis: each joint alone critically
    /// damped in the linearised baseline (SPEC §6).
    pub fn default_k_v(&self, system: &System) -> DMatrix<f64> {
        let n = system.dof();
        let m = system.plant().mass_matrix(&self.q_star);
        DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                2.0 * (self.g_d[(i, i)] * m[(i, i)]).max(0.0).sqrt()
            } else {
                0.0
            }
        })
    }

    pub fn dof(&self) -> usize {
        self.q_star.len()
    }

    /// `x* = (q*, 0)`.
    pub fn x_star(&self) -> Vec<f64> {
        let mut x = self.q_star.clone();
        x.extend(std::iter::repeat_n(0.0, self.dof()));
        x
    }

    /// `I + J1`.
    pub fn interconnection(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dof(), self.dof()) + &self.j1
    }

    /// Errors for designs the method cannot run.
    pub fn validate(&self, system: &System) -> Result<(), DesignError> {
        system.validate()?;
        let n = system.dof();
        let square = |name: &'static str, m: &DMatrix<f64>| {
            if m.nrows() != n || m.ncols() != n {
                Err(DesignError::WrongSize {
                    name,
                    expected: format!("{n}×{n}"),
                    got: format!("{}×{}", m.nrows(), m.ncols()),
                })
            } else if m.iter().any(|v| !v.is_finite()) {
                Err(DesignError::NonFinite(name))
            } else {
                Ok(())
            }
        };
        square("J1", &self.j1)?;
        square("J2", &self.j2)?;
        square("G_d", &self.g_d)?;
        square("K_v", &self.k_v)?;
        let vector = |name: &'static str, v: &Vec<f64>| {
            if v.len() != n {
                Err(DesignError::WrongSize {
                    name,
                    expected: format!("{n}"),
                    got: format!("{}", v.len()),
                })
            } else if v.iter().any(|x| !x.is_finite()) {
                Err(DesignError::NonFinite(name))
            } else {
                Ok(())
            }
        };
        vector("q*", &self.q_star)?;
        vector("q_min", &self.domain.q_min)?;
        vector("q_max", &self.domain.q_max)?;
        vector("p_min", &self.domain.p_min)?;
        vector("p_max", &self.domain.p_max)?;
        if !self.c.is_finite() {
            return Err(DesignError::NonFinite("c"));
        }
        if !self.lambda.is_finite() {
            return Err(DesignError::NonFinite("λ"));
        }
        if self.c <= 0.0 {
            return Err(DesignError::NonPositiveC(self.c));
        }
        if self.lambda < 0.0 {
            return Err(DesignError::NegativeLambda(self.lambda));
        }
        if let Some(rate) = self.rate {
            // Written so that NaN fails too.
            if !(rate.is_finite() && rate > 0.0) {
                return Err(DesignError::NonPositiveRate(rate));
            }
        }
        let a = self.interconnection();
        let det = a.determinant();
        let scale = a.amax().max(1.0).powi(n as i32);
        if det.abs() < 1e-9 * scale {
            return Err(DesignError::SingularInterconnection { det });
        }
        let skew = (&self.j2 + self.j2.transpose()).amax();
        if skew > 1e-12 {
            return Err(DesignError::J2NotSkew { max: skew });
        }
        let g_asym = (&self.g_d - self.g_d.transpose()).amax();
        let g_min = self.g_d.clone().symmetric_eigenvalues().min();
        if g_asym > 1e-12 || g_min <= 0.0 {
            return Err(DesignError::GdNotSpd { min_eig: g_min });
        }
        let k_asym = (&self.k_v - self.k_v.transpose()).amax();
        if k_asym > 1e-12 || self.k_v.clone().symmetric_eigenvalues().min() < -1e-12 {
            return Err(DesignError::KvNotPsd);
        }
        let (lo, hi) = (self.domain.lower(), self.domain.upper());
        for i in 0..2 * n {
            if lo[i] >= hi[i] {
                return Err(DesignError::EmptyDomain(i));
            }
        }
        if !self.domain.contains(&self.x_star()) {
            return Err(DesignError::StarOutsideDomain(self.x_star()));
        }
        Ok(())
    }

    /// The largest `c` the transient residual can meet: the product of the
    /// 2n eigenvalues of `F_d` is `det(I + J1)²`, so `Re σ ≤ -c` for all of
    /// them needs `c ≤ |det(I + J1)|^{1/n}` (= `a` for `J1 = (a - 1) I`).
    pub fn transient_bound(&self) -> f64 {
        self.interconnection()
            .determinant()
            .abs()
            .powf(1.0 / self.dof() as f64)
    }

    /// `min_q λ_min((I + J1)⁻¹ M(q)⁻¹)` over a grid of the domain's `q`
    /// box: the p-curvature the matching equation fixes, which bounds the `c`
    /// the Lyapunov residual can meet. `None` if `I + J1` is singular.
    pub fn lyapunov_bound(&self, system: &System) -> Option<f64> {
        let a_inv = self.interconnection().try_inverse()?;
        let n = self.dof();
        // A grid over Ω in q (a few thousand points at most).
        let samples: usize = match n {
            1 => 201,
            2 => 41,
            3 => 17,
            _ => 9,
        };
        let mut min_eig = f64::INFINITY;
        let mut q = vec![0.0; n];
        let total = samples.pow(n as u32);
        for index in 0..total {
            let mut rest = index;
            for (i, qi) in q.iter_mut().enumerate() {
                let step = rest % samples;
                rest /= samples;
                let t = step as f64 / (samples - 1) as f64;
                *qi = self.domain.q_min[i] + t * (self.domain.q_max[i] - self.domain.q_min[i]);
            }
            let m_inv = system.plant().mass_matrix(&q).try_inverse()?;
            let curvature = &a_inv * m_inv;
            let sym = (&curvature + curvature.transpose()) * 0.5;
            min_eig = min_eig.min(sym.symmetric_eigenvalues().min());
        }
        Some(min_eig)
    }

    /// The closed-loop rate at `x*` that the transient residual leaves to
    /// the heaviest mode, s⁻¹, for `J1 = (a − 1) I` and `J2 = 0` (`None`
    /// for other designs). With matching (`∇²_p H_d = M⁻¹/a` at `x*`) the
    /// closed loop linearised at `x*` is `M ÿ + (B/a) ẏ + a ∇²_q H_d y = 0`,
    /// `B = D + R2`, so the mode along the top eigenvector of `M(x*)` (mass
    /// `m`) decays at most at `β / (2 |a| m)`, `β` the eigenvalue of `B`
    /// along it. Where `f_damping` is zero every eigenvalue of `B` is at
    /// most `(a² + c²)/c` (the slower root of `λ² + βλ + a²` at most `-c`),
    /// which bounds that rate: `(a² + c²) / (2 c |a| m)`. Above it
    /// `f_rate` and `f_damping` conflict (SPEC §4 notes: the double
    /// pendulum with `J1 = diag(-0.5)`, `c = 0.4`, gives 0.39 s⁻¹).
    pub fn rate_bound(&self, system: &System) -> Option<f64> {
        let n = self.dof();
        let a = self.j1[(0, 0)] + 1.0;
        let scalar_j1 = (&self.j1 - DMatrix::identity(n, n) * (a - 1.0)).amax() < 1e-12;
        if !scalar_j1 || self.j2.amax() > 1e-12 || a == 0.0 {
            return None;
        }
        let heaviest = system
            .plant()
            .mass_matrix(&self.q_star)
            .symmetric_eigenvalues()
            .max();
        let beta_max = (a * a + self.c * self.c) / self.c;
        Some(beta_max / (2.0 * a.abs() * heaviest))
    }

    /// How far `(I + J1)⁻¹ M(q)⁻¹` is from symmetric over the q box: where
    /// it is not symmetric it cannot be the p-Hessian of any `H_d`, so the
    /// matching residual cannot reach zero (SPEC §4).
    pub(crate) fn matching_asymmetry(&self, system: &System) -> Option<f64> {
        let a_inv = self.interconnection().try_inverse()?;
        let n = self.dof();
        let mut worst: f64 = 0.0;
        for step in 0..21 {
            let t = step as f64 / 20.0;
            let q: Vec<f64> = (0..n)
                .map(|i| {
                    self.domain.q_min[i] + t * (self.domain.q_max[i] - self.domain.q_min[i])
                        - if i % 2 == 1 { 0.3 * t } else { 0.0 }
                })
                .collect();
            let m_inv = system.plant().mass_matrix(&q).try_inverse()?;
            let curvature = &a_inv * m_inv;
            let asym = (&curvature - curvature.transpose()).amax();
            let size = curvature.amax().max(1e-300);
            worst = worst.max(asym / size);
        }
        Some(worst)
    }

    /// What the design asks for that the residuals cannot deliver.
    /// None for a design that does not validate.
    pub fn warnings(&self, system: &System) -> Vec<DesignWarning> {
        if self.validate(system).is_err() {
            return vec![];
        }
        self.warnings_of_valid(system)
    }

    /// [`Design::warnings`] of a design already validated against `system`.
    fn warnings_of_valid(&self, system: &System) -> Vec<DesignWarning> {
        let mut warnings = vec![];
        let transient = self.transient_bound();
        if self.c > transient + 1e-12 {
            warnings.push(DesignWarning {
                message: format!(
                    "c = {:.3} exceeds the fastest decay any damping can give F_d (|det(I+J1)|^(1/n) = {:.3}): the transient residual cannot reach zero",
                    self.c, transient
                ),
            });
        }
        if let Some(lyap) = self.lyapunov_bound(system) {
            if self.c > lyap + 1e-12 {
                warnings.push(DesignWarning {
                    message: format!(
                        "c = {:.3} exceeds the p-curvature the matching equation fixes (min λ((I+J1)⁻¹M⁻¹) = {:.3}): f_lyap and f_matching conflict",
                        self.c, lyap
                    ),
                });
            }
        }
        if let (Some(rate), Some(bound)) = (self.rate, self.rate_bound(system)) {
            if rate > bound + 1e-12 {
                // The largest c that leaves the damping room for this rate:
                // (a² + c²)/(2 c a m) = c_cl solved for c.
                // c² − K c + a² ≥ 0 with K = 2|a| m c_cl, and
                // 2|a| m = (a² + c²)/(c · bound).
                let a = (self.j1[(0, 0)] + 1.0).abs();
                let k = rate * (a * a + self.c * self.c) / (self.c * bound);
                let c_max = 0.5 * (k - (k * k - 4.0 * a * a).max(0.0).sqrt());
                warnings.push(DesignWarning {
                    message: format!(
                        "c_cl = {rate:.3} s⁻¹ exceeds the closed-loop rate the transient margin c = {:.3} leaves the heaviest mode at x* ((a²+c²)/(2c·a·m) = {bound:.3} s⁻¹): f_rate and f_damping conflict, and the rate is met by bending H_d against f_matching; c ≤ {c_max:.3} removes the conflict",
                        self.c
                    ),
                });
            }
        }
        if let Some(asym) = self.matching_asymmetry(system) {
            if asym > 1e-9 {
                warnings.push(DesignWarning {
                    message: format!(
                        "(I+J1)⁻¹M(q)⁻¹ is not symmetric (relative asymmetry {asym:.2e}): no H_d solves the matching equation exactly, its residual cannot reach zero"
                    ),
                });
            }
        }
        warnings
    }

    /// Offsets in fractions of `Ω`'s half-widths → absolute initial states.
    pub fn state_from_offset(&self, offset: &[f64]) -> Vec<f64> {
        let x_star = self.x_star();
        let half = self.domain.half_width();
        x_star
            .iter()
            .zip(offset.iter().zip(half))
            .map(|(s, (o, h))| s + o * h)
            .collect()
    }
}

/// A design validated against its system ([`Design::validate`]), once:
/// the trainer takes this instead of validating again.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidDesign {
    system: System,
    design: Design,
}

impl ValidDesign {
    /// Validates `design` for `system`.
    pub fn new(system: System, design: Design) -> Result<Self, DesignError> {
        design.validate(&system)?;
        Ok(Self { system, design })
    }
    pub fn system(&self) -> &System {
        &self.system
    }
    pub fn design(&self) -> &Design {
        &self.design
    }
    /// [`Design::warnings`], without validating again.
    pub fn warnings(&self) -> Vec<DesignWarning> {
        self.design.warnings_of_valid(&self.system)
    }
}

/// SPEC §7 initial conditions, as offsets from `x*` in fractions of `Ω`'s
/// half-widths.
pub fn spec_initial_offsets(n: usize) -> Vec<Vec<f64>> {
    if n == 1 {
        vec![
            vec![0.8, 0.0],
            vec![-0.8, 0.0],
            vec![0.0, 0.8],
            vec![0.0, -0.8],
            vec![0.5, 0.5],
            vec![-0.5, -0.5],
            vec![0.5, -0.5],
            vec![-0.5, 0.5],
        ]
    } else if n == 2 {
        vec![
            vec![0.5, 0.5, 0.0, 0.0],
            vec![-0.5, -0.5, 0.0, 0.0],
            vec![0.5, -0.5, 0.0, 0.0],
            vec![-0.5, 0.5, 0.0, 0.0],
            vec![0.0, 0.0, 0.5, -0.5],
            vec![0.3, -0.3, -0.3, 0.3],
            vec![-0.4, 0.2, 0.3, 0.3],
            vec![0.2, 0.4, -0.4, 0.2],
        ]
    } else {
        // The same eight patterns, continued along every coordinate.
        let cycle =
            |pattern: &[f64]| -> Vec<f64> { (0..n).map(|i| pattern[i % pattern.len()]).collect() };
        let state = |q: Vec<f64>, p: Vec<f64>| -> Vec<f64> { q.into_iter().chain(p).collect() };
        let zero = vec![0.0; n];
        vec![
            state(cycle(&[0.5]), zero.clone()),
            state(cycle(&[-0.5]), zero.clone()),
            state(cycle(&[0.5, -0.5]), zero.clone()),
            state(cycle(&[-0.5, 0.5]), zero.clone()),
            state(zero.clone(), cycle(&[0.5, -0.5])),
            state(cycle(&[0.3, -0.3]), cycle(&[-0.3, 0.3])),
            state(cycle(&[-0.4, 0.2]), cycle(&[0.3])),
            state(cycle(&[0.2, 0.4]), cycle(&[-0.4, 0.2])),
        ]
    }
}
