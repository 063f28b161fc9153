//! `[baseline]` of an underactuated plant file: a known IDA-PBC solution,
//! `M_d(q)`, `J2(q, p)`, `V_d(q)` and optionally `K_v`, compiled once and
//! evaluated with exact q-derivatives through the same dual numbers as the
//! plant's own formulas. The underactuated method takes it as its analytic
//! baseline and, as a design, as the fixed `M_d`, `J2` beside which the
//! network learns `V_d` (the ball and beam's Ortega et al. design, as data).
//!
//! Validation refuses, naming the key: another number of coordinates than
//! two, wrong sizes, `M_d(q)` not symmetric positive definite or `V_d` not
//! finite at the plant's validation points, `J2` not skew-symmetric or not
//! linear in `p`, a negative `K_v`.

use nalgebra::{Matrix2, Vector2};

use crate::expr::Program;
use crate::plant_file::description::BaselineSection;
use crate::plant_file::eval::{first_order_static, second_order};
use crate::plant_file::scope::{check_rows, PlantFileError, Scope};

/// A compiled `[baseline]` (two coordinates).
#[derive(Clone, Debug)]
pub struct FileBaseline {
    /// `M_d`'s upper triangle, `[00, 01, 11]`.
    inertia: Vec<Program>,
    /// `J2[0][1]` over `(q1, q2, p1, p2)` (`J2[1][0]` is its negative);
    /// `None`: `J2 = 0`.
    j2: Option<Program>,
    potential: Program,
    k_v: Option<f64>,
}

/// The baseline at one `q`: `M_d`, `∂M_d/∂q_i`, the `J2` coefficients `j`
/// (`J2 = [[0, j·p], [−j·p, 0]]`) and `V_d` with its gradient and Hessian.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineAt {
    pub m_d: Matrix2<f64>,
    pub m_d_grad: [Matrix2<f64>; 2],
    pub j2_coef: [f64; 2],
    pub v_d: f64,
    pub v_d_grad: Vector2<f64>,
    pub v_d_hess: Matrix2<f64>,
}

/// [`BaselineAt`] without `∇²V_d`: what the control law needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineLawAt {
    pub m_d: Matrix2<f64>,
    pub m_d_grad: [Matrix2<f64>; 2],
    pub j2_coef: [f64; 2],
    pub v_d: f64,
    pub v_d_grad: Vector2<f64>,
}

impl BaselineAt {
    /// What of it the control law needs.
    pub fn law(&self) -> BaselineLawAt {
        BaselineLawAt {
            m_d: self.m_d,
            m_d_grad: self.m_d_grad,
            j2_coef: self.j2_coef,
            v_d: self.v_d,
            v_d_grad: self.v_d_grad,
        }
    }
}

fn matrix2(m: &nalgebra::DMatrix<f64>) -> Matrix2<f64> {
    Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)])
}

/// Momenta at which `J2` is checked to be skew-symmetric and linear.
const J2_PROBES: [[f64; 2]; 3] = [[1.0, 0.0], [0.0, 1.0], [0.7, -1.3]];

impl FileBaseline {
    /// Compiles `section` for a plant of `n` coordinates with `scope`'s
    /// names (`J2` may also use `p_<coordinate>`), and checks it at
    /// `points` of Ω.
    pub(crate) fn compile(
        scope: &Scope<'_>,
        section: &BaselineSection,
        n: usize,
        points: &[Vec<f64>],
    ) -> Result<Self, PlantFileError> {
        if n != 2 {
            return Err(PlantFileError::new(
                "baseline",
                format!("a known solution is read for two coordinates (the underactuated method's); this plant has {n}"),
            ));
        }
        check_rows("baseline.inertia", &section.inertia, 2, Some(2))?;
        let entry = |i: usize, j: usize| {
            scope.compile(
                &format!("baseline.inertia[{i}][{j}]"),
                &section.inertia[i][j],
            )
        };
        let inertia = vec![entry(0, 0)?, entry(0, 1)?, entry(1, 1)?];
        let inertia_lower = entry(1, 0)?;
        let potential = scope.compile("baseline.potential", &section.potential)?;
        let (j2, j2_lower) = match &section.j2 {
            Some(rows) => {
                let (upper, lower) = compile_j2(scope, rows)?;
                (Some(upper), Some(lower))
            }
            None => (None, None),
        };
        let k_v = match &section.k_v {
            Some(rows) => {
                let value =
                    scope.constant_matrix("baseline.k_v", rows, (1, Some(1)), "K_v")?[(0, 0)];
                if value < 0.0 {
                    return Err(PlantFileError::new(
                        "baseline.k_v",
                        format!("K_v must be at least 0, got {value}"),
                    ));
                }
                Some(value)
            }
            None => None,
        };
        let baseline = Self {
            inertia,
            j2,
            potential,
            k_v,
        };
        for q in points {
            baseline.validate_at(q, &inertia_lower, j2_lower.as_ref())?;
        }
        Ok(baseline)
    }

    /// `M_d` symmetric positive definite and finite with its derivatives,
    /// `V_d` finite, `J2` skew and linear in `p`, at `q`.
    fn validate_at(
        &self,
        q: &[f64],
        inertia_lower: &Program,
        j2_lower: Option<&Program>,
    ) -> Result<(), PlantFileError> {
        let at_q = format!("at q = ({:.4}, {:.4})", q[0], q[1]);
        let b = self.at(q);
        let m_d_finite = b.m_d.iter().all(|v| v.is_finite())
            && b.m_d_grad.iter().all(|d| d.iter().all(|v| v.is_finite()));
        if !m_d_finite {
            return Err(PlantFileError::new(
                "baseline.inertia",
                format!("M_d(q) or a derivative is not finite {at_q}"),
            ));
        }
        let lower = inertia_lower.value(q);
        if (lower - b.m_d[(0, 1)]).abs() > 1e-9 * b.m_d.amax().max(1e-300) {
            return Err(PlantFileError::new(
                "baseline.inertia[1][0]",
                format!(
                    "M_d(q) must be symmetric: [1][0] = {lower:.6} but [0][1] = {:.6} {at_q}",
                    b.m_d[(0, 1)]
                ),
            ));
        }
        if b.m_d.cholesky().is_none() {
            return Err(PlantFileError::new(
                "baseline.inertia",
                format!(
                    "M_d(q) must be positive definite; {at_q} its smallest eigenvalue is {:.4e}",
                    b.m_d.symmetric_eigenvalues().min()
                ),
            ));
        }
        let v_d_finite = b.v_d.is_finite()
            && b.v_d_grad.iter().all(|v| v.is_finite())
            && b.v_d_hess.iter().all(|v| v.is_finite());
        if !v_d_finite {
            return Err(PlantFileError::new(
                "baseline.potential",
                format!(
                    "V_d(q) or a derivative is not finite {at_q} (V_d = {})",
                    b.v_d
                ),
            ));
        }
        if let (Some(upper), Some(lower)) = (&self.j2, j2_lower) {
            check_j2_at(q, upper, lower, &at_q)?;
        }
        Ok(())
    }

    /// The baseline at `q` (two coordinates).
    pub fn at(&self, q: &[f64]) -> BaselineAt {
        let terms = second_order(2, &self.inertia, &self.potential, q);
        BaselineAt {
            m_d: matrix2(&terms.m),
            m_d_grad: [matrix2(&terms.m_grad[0]), matrix2(&terms.m_grad[1])],
            j2_coef: self.j2_coef(q),
            v_d: terms.u,
            v_d_grad: Vector2::new(terms.u_grad[0], terms.u_grad[1]),
            v_d_hess: matrix2(&terms.u_hess),
        }
    }

    /// What the control law needs at `q`: [`FileBaseline::at`] without
    /// `∇²V_d` (and the Hessian of `M_d` under it), from first-order duals
    /// (the closed loop evaluates this at every RK4 stage).
    pub fn law_at(&self, q: &[f64]) -> BaselineLawAt {
        let terms = first_order_static::<2>(&self.inertia, &self.potential, q);
        BaselineLawAt {
            m_d: terms.m,
            m_d_grad: terms.m_grad,
            j2_coef: self.j2_coef(q),
            v_d: terms.u,
            v_d_grad: terms.u_grad,
        }
    }

    /// `J2`'s coefficients at `q`: it is linear in `p` (validated), so the
    /// value at `p = e_k` is the coefficient of `p_k`.
    fn j2_coef(&self, q: &[f64]) -> [f64; 2] {
        match &self.j2 {
            Some(j2) => [
                j2.value(&[q[0], q[1], 1.0, 0.0]),
                j2.value(&[q[0], q[1], 0.0, 1.0]),
            ],
            None => [0.0; 2],
        }
    }

    /// `M_d`'s upper triangle (`[00, 01, 11]`, over `q`) and `J2[0][1]`
    /// (over `(q1, q2, p1, p2)`: the coordinates, then the momenta; `None`
    /// for `J2 = 0`) as compiled programs (the C export writes them out).
    pub(crate) fn programs(&self) -> (&[Program], Option<&Program>) {
        (&self.inertia, self.j2.as_ref())
    }

    /// The damping injection gain the file gives, if any.
    pub fn k_v(&self) -> Option<f64> {
        self.k_v
    }
}

/// `J2`'s two off-diagonal entries over `(q, p)`; its diagonal must be 0.
fn compile_j2(
    scope: &Scope<'_>,
    rows: &[Vec<crate::plant_file::description::Entry>],
) -> Result<(Program, Program), PlantFileError> {
    check_rows("baseline.j2", rows, 2, Some(2))?;
    let names: Vec<String> = scope
        .coordinates
        .iter()
        .cloned()
        .chain(scope.coordinates.iter().map(|c| format!("p_{c}")))
        .collect();
    let with_momenta = Scope {
        coordinates: &names,
        parameters: scope.parameters,
    };
    let entry =
        |i: usize, j: usize| with_momenta.compile(&format!("baseline.j2[{i}][{j}]"), &rows[i][j]);
    for i in 0..2 {
        if entry(i, i)?.constant() != Some(0.0) {
            return Err(PlantFileError::new(
                format!("baseline.j2[{i}][{i}]"),
                "J2 must be skew-symmetric: its diagonal is 0",
            ));
        }
    }
    Ok((entry(0, 1)?, entry(1, 0)?))
}

/// `J2[1][0] = −J2[0][1]` and `J2[0][1]` linear in `p` at `q`.
fn check_j2_at(
    q: &[f64],
    upper: &Program,
    lower: &Program,
    at_q: &str,
) -> Result<(), PlantFileError> {
    let value = |program: &Program, p: [f64; 2]| program.value(&[q[0], q[1], p[0], p[1]]);
    let scale = J2_PROBES
        .iter()
        .map(|p| value(upper, *p).abs())
        .fold(1e-300, f64::max);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * scale;
    for p in J2_PROBES {
        let (j01, j10) = (value(upper, p), value(lower, p));
        if !j01.is_finite() || !close(j10, -j01) {
            return Err(PlantFileError::new(
                "baseline.j2[1][0]",
                format!("J2 must be skew-symmetric: [1][0] = {j10:.6} but [0][1] = {j01:.6} {at_q}, p = ({}, {})", p[0], p[1]),
            ));
        }
    }
    let e = |k: usize| {
        let mut p = [0.0; 2];
        p[k] = 1.0;
        value(upper, p)
    };
    let linear = close(value(upper, [0.0, 0.0]), 0.0)
        && J2_PROBES
            .iter()
            .all(|p| close(value(upper, *p), p[0] * e(0) + p[1] * e(1)))
        && close(value(upper, [2.0, 0.0]), 2.0 * e(0));
    if !linear {
        return Err(PlantFileError::new(
            "baseline.j2[0][1]",
            format!("J2 must be linear in p (J2 = [[0, j(q)·p], [−j(q)·p, 0]]); it is not {at_q}"),
        ));
    }
    Ok(())
}
