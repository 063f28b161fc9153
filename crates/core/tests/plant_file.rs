//! Plant files: the shipped files equal the hand-written plants (kept here
//! as the reference), the formulas' derivatives are exact, and every kind
//! of bad file is refused with a message naming its key.

use nalgebra::{DMatrix, DVector};
use nidapbc_core::expr::{Binding, Formula};
use nidapbc_core::nn::rng::{seeded_rng, uniform01};
use nidapbc_core::plant::MechanicalSystem;
use nidapbc_core::plant_file::{shipped, FilePlant, PlantFileError, SHIPPED};

/// The simple pendulum written out by hand (the reference for
/// `plants/pendulum.toml`): `M = m l²`, `U = m g₀ l (1 - cos q)`.
struct Pendulum {
    /// Bob mass, kg.
    m: f64,
    /// Rod length, m.
    l: f64,
    /// Gravitational acceleration, m/s².
    g: f64,
    /// Natural damping `D` (1 × 1), N·m·s.
    damping: DMatrix<f64>,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self {
            m: 1.0,
            l: 1.0,
            g: 9.81,
            damping: DMatrix::zeros(1, 1),
        }
    }
}

impl MechanicalSystem for Pendulum {
    fn dof(&self) -> usize {
        1
    }
    fn mass_matrix(&self, _q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, self.m * self.l * self.l)
    }
    fn mass_matrix_grad(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(1, 1)]
    }
    fn mass_matrix_hess(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(1, 1)]
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.m * self.g * self.l * (1.0 - q[0].cos())
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_element(1, self.m * self.g * self.l * q[0].sin())
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, self.m * self.g * self.l * q[0].cos())
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// The inertia-wheel pendulum written out by hand (SPEC §9; the reference
/// for `plants/inertia_wheel.toml`): `q1` the pendulum from upright, `q2`
/// the wheel, `M = diag(I1, I2)`, `V = m3 (cos q1 − 1)`.
struct InertiaWheel {
    i1: f64,
    i2: f64,
    m3: f64,
    damping: DMatrix<f64>,
}

impl Default for InertiaWheel {
    fn default() -> Self {
        Self {
            i1: 0.1,
            i2: 0.2,
            m3: 10.0,
            damping: DMatrix::zeros(2, 2),
        }
    }
}

impl MechanicalSystem for InertiaWheel {
    fn dof(&self) -> usize {
        2
    }
    fn mass_matrix(&self, _q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[self.i1, 0.0, 0.0, self.i2])
    }
    fn mass_matrix_grad(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(2, 2); 2]
    }
    fn mass_matrix_hess(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(2, 2); 4]
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.m3 * (q[0].cos() - 1.0)
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(&[-self.m3 * q[0].sin(), 0.0])
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[-self.m3 * q[0].cos(), 0.0, 0.0, 0.0])
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
    fn input_count(&self) -> usize {
        1
    }
    fn input_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, 1, &[-1.0, 1.0])
    }
    fn input_force(&self, u: &[f64], i: usize) -> f64 {
        if i == 0 {
            -u[0]
        } else {
            u[0]
        }
    }
}

/// The double pendulum written out by hand, absolute link angles (SPEC §1):
/// the reference for `plants/double_pendulum.toml`.
struct DoublePendulum {
    /// Link masses, kg.
    m1: f64,
    m2: f64,
    /// Link lengths, m.
    l1: f64,
    l2: f64,
    /// Gravitational acceleration, m/s².
    g: f64,
    /// Natural damping `D` (2 × 2), N·m·s.
    damping: DMatrix<f64>,
}

impl Default for DoublePendulum {
    fn default() -> Self {
        Self {
            m1: 1.0,
            m2: 1.0,
            l1: 1.0,
            l2: 1.0,
            g: 9.81,
            damping: DMatrix::zeros(2, 2),
        }
    }
}

impl MechanicalSystem for DoublePendulum {
    fn dof(&self) -> usize {
        2
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        let off = self.m2 * self.l1 * self.l2 * (q[0] - q[1]).cos();
        DMatrix::from_row_slice(
            2,
            2,
            &[
                (self.m1 + self.m2) * self.l1 * self.l1,
                off,
                off,
                self.m2 * self.l2 * self.l2,
            ],
        )
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        // Only the off-diagonal term depends on q, through q1 - q2.
        let d_off = -self.m2 * self.l1 * self.l2 * (q[0] - q[1]).sin();
        let off = |s: f64| DMatrix::from_row_slice(2, 2, &[0.0, s, s, 0.0]);
        vec![off(d_off), off(-d_off)]
    }
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        let dd_off = -self.m2 * self.l1 * self.l2 * (q[0] - q[1]).cos();
        let off = |s: f64| DMatrix::from_row_slice(2, 2, &[0.0, s, s, 0.0]);
        vec![off(dd_off), off(-dd_off), off(-dd_off), off(dd_off)]
    }
    fn potential(&self, q: &[f64]) -> f64 {
        (self.m1 + self.m2) * self.g * self.l1 * (1.0 - q[0].cos())
            + self.m2 * self.g * self.l2 * (1.0 - q[1].cos())
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(&[
            (self.m1 + self.m2) * self.g * self.l1 * q[0].sin(),
            self.m2 * self.g * self.l2 * q[1].sin(),
        ])
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(
            2,
            2,
            &[
                (self.m1 + self.m2) * self.g * self.l1 * q[0].cos(),
                0.0,
                0.0,
                self.m2 * self.g * self.l2 * q[1].cos(),
            ],
        )
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// The ball and beam written out by hand (the reference for
/// `plants/ball_beam.toml`): `q1` ball position along the beam, `q2` beam angle; the
/// torque acts on the beam, `G = (0, 1)ᵀ`. `M = diag(1, L² + q1²)`,
/// `V = g₀ q1 sin q2` (unit ball mass, as in Ortega et al. 2002).
struct BallBeam {
    /// `L` of the beam inertia `L² + q1²`, m.
    l: f64,
    /// Gravitational acceleration, m/s².
    g: f64,
    /// Natural damping `D` (2 × 2).
    damping: DMatrix<f64>,
}

impl Default for BallBeam {
    /// `L = 5`, as in swankun/MLBasedESC.jl's example (SPEC §9).
    fn default() -> Self {
        Self {
            l: 5.0,
            g: 9.81,
            damping: DMatrix::zeros(2, 2),
        }
    }
}

impl MechanicalSystem for BallBeam {
    fn dof(&self) -> usize {
        2
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, self.l * self.l + q[0] * q[0]])
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![
            DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 2.0 * q[0]]),
            DMatrix::zeros(2, 2),
        ]
    }
    fn mass_matrix_hess(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        let mut hess = vec![DMatrix::zeros(2, 2); 4];
        hess[0][(1, 1)] = 2.0;
        hess
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.g * q[0] * q[1].sin()
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(&[self.g * q[1].sin(), self.g * q[0] * q[1].cos()])
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        let (s, c) = q[1].sin_cos();
        DMatrix::from_row_slice(2, 2, &[0.0, self.g * c, self.g * c, -self.g * q[0] * s])
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
    fn input_count(&self) -> usize {
        1
    }
    fn input_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, 1, &[0.0, 1.0])
    }
    fn input_force(&self, u: &[f64], i: usize) -> f64 {
        if i == 1 {
            u[0]
        } else {
            0.0
        }
    }
}

/// The triple pendulum written out by hand (absolute angles, point masses
/// at the link ends): the reference for `plants/triple_pendulum.toml`.
struct TriplePendulum {
    m: [f64; 3],
    l: [f64; 3],
    g: f64,
    damping: DMatrix<f64>,
}

impl TriplePendulum {
    /// Mass beyond joint `k` (of links k, k+1, …).
    fn beyond(&self, k: usize) -> f64 {
        self.m[k..].iter().sum()
    }
}

impl MechanicalSystem for TriplePendulum {
    fn dof(&self) -> usize {
        3
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(3, 3, |i, j| {
            self.beyond(i.max(j)) * self.l[i] * self.l[j] * (q[i] - q[j]).cos()
        })
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        (0..3)
            .map(|k| {
                DMatrix::from_fn(3, 3, |i, j| {
                    let a = self.beyond(i.max(j)) * self.l[i] * self.l[j];
                    let s = -(q[i] - q[j]).sin();
                    let d = f64::from(u8::from(k == i)) - f64::from(u8::from(k == j));
                    a * s * d
                })
            })
            .collect()
    }
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        let mut out = Vec::new();
        for k in 0..3 {
            for l in 0..3 {
                out.push(DMatrix::from_fn(3, 3, |i, j| {
                    let a = self.beyond(i.max(j)) * self.l[i] * self.l[j];
                    let c = -(q[i] - q[j]).cos();
                    let dk = f64::from(u8::from(k == i)) - f64::from(u8::from(k == j));
                    let dl = f64::from(u8::from(l == i)) - f64::from(u8::from(l == j));
                    a * c * dk * dl
                }));
            }
        }
        out
    }
    fn potential(&self, q: &[f64]) -> f64 {
        (0..3)
            .map(|k| self.beyond(k) * self.g * self.l[k] * (1.0 - q[k].cos()))
            .sum()
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_fn(3, |k, _| self.beyond(k) * self.g * self.l[k] * q[k].sin())
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(3, 3, |i, j| {
            if i == j {
                self.beyond(i) * self.g * self.l[i] * q[i].cos()
            } else {
                0.0
            }
        })
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// `|a − b| ≤ 1e-13 · max(1, |a|, |b|)` entrywise (the largest entry sets
/// the scale of a matrix's near-zero entries).
fn assert_close(what: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    let scale = a.iter().chain(b).fold(1.0_f64, |acc, v| acc.max(v.abs()));
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-13 * scale,
            "{what}[{k}]: file {x} against hand-written {y}"
        );
    }
}

/// `H`, `∇H`, `∇²H` (and `G`) of a shipped file equal the hand-written
/// plant's at 1,000 random states of a box around Ω.
fn assert_equal_plants(name: &str, reference: &dyn MechanicalSystem, p_scale: f64) {
    let file = shipped(name).unwrap_or_else(|| panic!("{name} is shipped and valid"));
    let n = reference.dof();
    assert_eq!(file.dof(), n, "{name}: dof");
    assert_eq!(file.input_matrix(), reference.input_matrix(), "{name}: G");
    assert_eq!(file.damping(), reference.damping(), "{name}: D");
    let mut rng = seeded_rng(7);
    for _ in 0..1000 {
        let x: Vec<f64> = (0..2 * n)
            .map(|i| {
                let r = 2.0 * uniform01(&mut rng) - 1.0;
                if i < n {
                    4.0 * r
                } else {
                    p_scale * r
                }
            })
            .collect();
        let a = file.energy(&x);
        let b = reference.energy(&x);
        assert_close(&format!("{name} H"), &[a.h], &[b.h]);
        assert_close(
            &format!("{name} ∇H"),
            a.h_grad.as_slice(),
            b.h_grad.as_slice(),
        );
        assert_close(
            &format!("{name} ∇²H"),
            a.h_hess.as_slice(),
            b.h_hess.as_slice(),
        );
        assert_close(
            &format!("{name} ∇H (first-order pass)"),
            file.energy_grad(&x).as_slice(),
            b.h_grad.as_slice(),
        );
        let u: Vec<f64> = (0..reference.input_count())
            .map(|k| 0.3 + k as f64)
            .collect();
        assert_close(
            &format!("{name} ẋ"),
            file.dynamics(&x, &u).as_slice(),
            reference.dynamics(&x, &u).as_slice(),
        );
    }
}

/// A plant file through the trait's generic `∇H` (its own `energy_grad`
/// is a fixed-size fast path, tested equal to this: the same numbers).
struct Generic<'a>(&'a FilePlant);

impl MechanicalSystem for Generic<'_> {
    fn dof(&self) -> usize {
        self.0.dof()
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        self.0.mass_matrix(q)
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        self.0.mass_matrix_grad(q)
    }
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        self.0.mass_matrix_hess(q)
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.0.potential(q)
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        self.0.potential_grad(q)
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        self.0.potential_hess(q)
    }
    fn damping(&self) -> &DMatrix<f64> {
        self.0.damping()
    }
    fn first_order_terms(&self, q: &[f64]) -> (DMatrix<f64>, Vec<DMatrix<f64>>, DVector<f64>) {
        self.0.first_order_terms(q)
    }
}

#[test]
fn a_plant_file_s_fast_gradient_is_the_generic_one() {
    let mut rng = seeded_rng(3);
    for (name, _) in SHIPPED {
        let file = shipped(name).unwrap_or_else(|| panic!("{name} is shipped"));
        let generic = Generic(&file);
        let n = file.dof();
        let mut states = vec![vec![0.0; 2 * n], vec![-0.0; 2 * n]];
        for _ in 0..200 {
            states.push(
                (0..2 * n)
                    .map(|_| 6.0 * uniform01(&mut rng) - 3.0)
                    .collect(),
            );
        }
        for x in states {
            let (fast, slow) = (file.energy_grad(&x), generic.energy_grad(&x));
            for (a, b) in fast.iter().zip(slow.iter()) {
                // The same number (a zero's sign may differ: the static
                // and the dynamic products skip exact zeros differently).
                assert!(
                    a == b || (a.is_nan() && b.is_nan()),
                    "{name} ∇H at {x:?}: {a} against {b}"
                );
            }
        }
    }
}

#[test]
fn shipped_files_equal_the_hand_written_plants() {
    assert_equal_plants("pendulum", &Pendulum::default(), 5.0);
    assert_equal_plants("double_pendulum", &DoublePendulum::default(), 2.0);
    assert_equal_plants(
        "triple_pendulum",
        &TriplePendulum {
            m: [1.0; 3],
            l: [1.0; 3],
            g: 9.81,
            damping: DMatrix::zeros(3, 3),
        },
        2.0,
    );
    assert_equal_plants("inertia_wheel", &InertiaWheel::default(), 1.0);
    assert_equal_plants("ball_beam", &BallBeam::default(), 10.0);
}

#[test]
fn every_shipped_file_reads_and_writes_back_unchanged() {
    for (name, text) in SHIPPED {
        let plant = FilePlant::from_toml(text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let again =
            FilePlant::from_toml(&plant.to_toml()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(plant, again, "{name}: TOML round trip");
        let json = serde_json::to_string(&plant).expect("serialises");
        let back: FilePlant = serde_json::from_str(&json).expect("JSON round trip");
        assert_eq!(plant, back, "{name}: JSON round trip");
    }
}

#[test]
fn parameters_keep_the_files_order() {
    let plant = shipped("double_pendulum").expect("shipped");
    let names: Vec<&str> = plant.parameters().iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["m1", "m2", "l1", "l2", "g"], "file order");
    let heavier = plant.with_parameter("m2", 2.0).expect("valid");
    let q = [0.3, -0.4];
    assert!(
        (heavier.mass_matrix(&q)[(1, 1)] - 2.0).abs() < 1e-15,
        "m2 = 2 gives M22 = m2 l2² = 2"
    );
}

/// Every function and operator, differentiated by the dual numbers,
/// against central differences of the `f64` evaluation.
#[test]
fn formula_derivatives_match_finite_differences() {
    let text = "sin(a*x)*cos(y) + tan(x/3) + exp(-x*y) + log(2 + y^2) + sqrt(1 + x^2) \
                + sinh(x/2) * cosh(y/3) + tanh(x - y) + asinh(x*y) + abs(x - 5) + x^y^0.5 / (1 + y^2) - -x^3";
    let formula = Formula::parse(text).expect("parses");
    let bind = |name: &str| match name {
        "x" => Some(Binding::Coordinate(0)),
        "y" => Some(Binding::Coordinate(1)),
        "a" => Some(Binding::Value(1.7)),
        _ => None,
    };
    let program = formula.compile(&bind, &["x", "y", "a"]).expect("compiles");
    for q in [[0.7, 1.3], [1.9, 0.2], [0.35, 2.4]] {
        let (value, grad, hess) = num_dual::hessian(
            |v| {
                let coords: Vec<_> = v.iter().copied().collect();
                program.eval(&coords, &mut Vec::new())
            },
            nalgebra::SVector::<f64, 2>::from(q),
        );
        assert!((value - program.value(&q)).abs() < 1e-14, "value at {q:?}");
        let h = 1e-5;
        for i in 0..2 {
            let shifted = |d: f64| {
                let mut p = q;
                p[i] += d;
                p
            };
            let fd = (program.value(&shifted(h)) - program.value(&shifted(-h))) / (2.0 * h);
            assert!(
                (grad[i] - fd).abs() < 1e-7 * (1.0 + fd.abs()),
                "∂/∂q{i} at {q:?}: {} vs {fd}",
                grad[i]
            );
            for j in 0..2 {
                let grad_at = |d: f64| {
                    let (_, g, _) = num_dual::hessian(
                        |v| {
                            let coords: Vec<_> = v.iter().copied().collect();
                            program.eval(&coords, &mut Vec::new())
                        },
                        nalgebra::SVector::<f64, 2>::from(shifted(d)),
                    );
                    g[j]
                };
                let fd2 = (grad_at(h) - grad_at(-h)) / (2.0 * h);
                assert!(
                    (hess[(i, j)] - fd2).abs() < 1e-6 * (1.0 + fd2.abs()),
                    "∂²/∂q{i}∂q{j} at {q:?}: {} vs {fd2}",
                    hess[(i, j)]
                );
            }
        }
    }
}

#[test]
fn operators_bind_as_in_mathematics() {
    let value = |text: &str| {
        let formula = Formula::parse(text).expect("parses");
        formula
            .compile(&|_| None, &[])
            .expect("constant")
            .value(&[])
    };
    assert_eq!(value("2^3^2"), 512.0, "^ is right-associative");
    assert_eq!(value("-2^2"), -4.0, "unary minus below ^");
    assert_eq!(value("2^-1"), 0.5, "a signed exponent");
    assert_eq!(value("1 - 2 - 3"), -4.0, "- is left-associative");
    assert_eq!(value("8 / 4 / 2"), 1.0, "/ is left-associative");
    assert_eq!(value("2 + 3 * 4"), 14.0, "* before +");
    assert_eq!(value("(2 + 3) * 4"), 20.0, "parentheses");
    assert_eq!(value("1.5e2 + .5"), 150.5, "number forms");
    assert!((value("cos(pi)") + 1.0).abs() < 1e-15, "pi");
}

/// A pendulum file with one line replaced.
fn pendulum_with(find: &str, replace: &str) -> Result<FilePlant, PlantFileError> {
    let text = SHIPPED[0].1;
    assert!(text.contains(find), "the pendulum file contains {find:?}");
    FilePlant::from_toml(&text.replacen(find, replace, 1))
}

fn double_with(find: &str, replace: &str) -> Result<FilePlant, PlantFileError> {
    let text = SHIPPED[1].1;
    assert!(
        text.contains(find),
        "the double pendulum file contains {find:?}"
    );
    FilePlant::from_toml(&text.replacen(find, replace, 1))
}

fn refused(result: Result<FilePlant, PlantFileError>) -> PlantFileError {
    match result {
        Ok(plant) => panic!("{} should have been refused", plant.name()),
        Err(e) => e,
    }
}

#[test]
fn bad_files_are_refused_naming_the_key() {
    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", "m*g*L*(1 - cos(q))"));
    assert_eq!(e.key, "energy.potential", "{e}");
    assert_eq!(e.column, Some(5), "{e}");
    assert!(e.message.contains("unknown name `L`"), "{e}");

    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", "m*g*l*(1 - cos(q)"));
    assert_eq!(e.key, "energy.potential", "{e}");
    assert!(e.message.contains("expected `)`"), "{e}");
    assert_eq!(e.column, Some(18), "{e}");

    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", "m*g*l*(1 - cos q)"));
    assert!(e.message.contains("cos"), "{e}");

    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", "m*g*l*(1 - cosine(q))"));
    assert!(e.message.contains("unknown function `cosine`"), "{e}");

    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", "m*g*l*(1 - cos(q)) $"));
    assert!(e.message.contains("unexpected character"), "{e}");

    let e = refused(pendulum_with(r#"[["m*l^2"]]"#, r#"[["m*l^2", "0"]]"#));
    assert_eq!(e.key, "energy.mass_matrix", "{e}");
    assert!(e.message.contains("must be 1×1"), "{e}");

    let e = refused(pendulum_with(r#"[["m*l^2"]]"#, r#"[["-m*l^2"]]"#));
    assert!(e.message.contains("positive definite"), "{e}");

    let e = refused(pendulum_with(r#"[["m*l^2"]]"#, r#"[["m*l^2*cos(q)"]]"#));
    assert!(
        e.message.contains("positive definite"),
        "{e}: M < 0 for part of Ω"
    );

    let e = refused(double_with(
        r#"["m2*l1*l2*cos(q1 - q2)",    "m2*l2^2"]"#,
        r#"["m2*l1*l2*sin(q1 - q2)",    "m2*l2^2"]"#,
    ));
    assert_eq!(e.key, "energy.mass_matrix[1][0]", "{e}");
    assert!(e.message.contains("symmetric"), "{e}");

    let e = refused(pendulum_with(
        r#"damping = [["0"]]"#,
        r#"damping = [["-1"]]"#,
    ));
    assert_eq!(e.key, "energy.damping", "{e}");
    assert!(e.message.contains("semidefinite"), "{e}");

    let e = refused(pendulum_with(
        r#"damping = [["0"]]"#,
        r#"damping = [["q"]]"#,
    ));
    assert!(e.message.contains("constant in q"), "{e}");

    let e = refused(double_with(
        "damping = [[\"0\", \"0\"], [\"0\", \"0\"]]",
        "damping = [[\"0\", \"0\"], [\"0\", \"0\"]]\ninput_matrix = [[\"0\"], [\"0\"]]",
    ));
    assert_eq!(e.key, "energy.input_matrix", "{e}");
    assert!(e.message.contains("rank"), "{e}");

    let e = refused(pendulum_with(
        r#"q_star = ["pi/2"]"#,
        r#"q_star = ["2*pi"]"#,
    ));
    assert_eq!(e.key, "domain.q_star[0]", "{e}");
    assert!(e.message.contains("outside"), "{e}");

    let e = refused(pendulum_with(
        r#"q_star = ["pi/2"]"#,
        r#"q_star = ["log(0)"]"#,
    ));
    assert!(e.message.contains("finite"), "{e}");

    let e = refused(pendulum_with("p_max = [5.0]", "p_max = [-5.0]"));
    assert_eq!(e.key, "domain.p_max[0]", "{e}");

    let e = refused(pendulum_with(
        r#"potential = "m*g*l*(1 - cos(q))""#,
        r#"potential = "log(q)""#,
    ));
    assert_eq!(e.key, "energy.potential", "{e}: log of a negative q in Ω");

    let e = refused(pendulum_with("m = 1.0", "m = 1.0\npi = 3.0"));
    assert!(e.message.contains("reserved"), "{e}");

    let e = refused(pendulum_with("[energy]", "[energy]\nmas_matrix = 1"));
    assert!(
        e.message.contains("mas_matrix"),
        "{e}: a misspelt key is named"
    );

    let long = format!("m*g*l*(1 - cos(q)) + {}", "0 + ".repeat(600));
    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", &format!("{long}0")));
    assert!(e.message.contains("characters"), "{e}");

    let deep = format!("{}q{}", "(".repeat(80), ")".repeat(80));
    let e = refused(pendulum_with("m*g*l*(1 - cos(q))", &deep));
    assert!(e.message.contains("levels deep"), "{e}");

    let five = r#"coordinates = ["a", "b", "c", "d", "e"]"#;
    let e = refused(pendulum_with(r#"coordinates = ["q"]"#, five));
    assert_eq!(e.key, "coordinates", "{e}");

    let e = refused(FilePlant::from_toml("this is not toml"));
    assert!(e.message.contains("not a valid plant file"), "{e}");
}

#[test]
fn a_gain_of_the_known_solution_alone_does_not_enter_the_plant() {
    let beam = shipped("ball_beam").expect("shipped");
    assert!(beam.enters_plant("l"), "l is in M(q)");
    assert!(beam.enters_plant("g"), "g is in V(q)");
    assert!(!beam.enters_plant("kp"), "kp is only in [baseline]");
    let double = shipped("double_pendulum").expect("shipped");
    for name in ["m1", "m2", "l1", "l2", "g"] {
        assert!(
            double.enters_plant(name),
            "{name} enters the double pendulum"
        );
    }
}
