//! Plants as data: a plant file gives `M(q)`, `V(q)`, `D` and `G` as
//! formulas (`crate::expr`) with named parameters, the equilibrium and the
//! domain; [`FilePlant`] compiles and validates it and is a
//! [`MechanicalSystem`] with exact derivatives (num-dual numbers through
//! the compiled formulas).
//!
//! Validation refuses, naming the key: unknown names and syntax errors
//! (with the column), wrong sizes, `M(q)` not symmetric positive definite
//! at `q*` or at sampled points of Ω, `D` not symmetric PSD, `G` of the
//! wrong rank, `q*` outside Ω, non-finite values.

mod baseline;
mod description;
mod eval;
mod scope;

pub use baseline::{BaselineAt, BaselineLawAt, FileBaseline};
pub use description::{
    BaselineSection, CheckSection, DesignSection, DomainSection, DrawingKind, DrawingSection,
    EnergySection, Entry, Parameters, PlantFile,
};
pub use scope::PlantFileError;

use nalgebra::{DMatrix, DVector};

use crate::expr::{is_reserved, Program};
use crate::limits::{MAX_CHECK_HORIZON_S, MAX_CHECK_STATES, MAX_COORDINATES, MAX_PLANT_FILE_BYTES};
use crate::mechanical::{ConfigurationTerms, MechanicalSystem};
use crate::plant_file::scope::{check_rows, Scope};

/// A compiled, validated plant file.
#[derive(Clone, Debug)]
pub struct FilePlant {
    file: PlantFile,
    n: usize,
    m: usize,
    /// `M`'s upper triangle, row-major (`i ≤ j`); the lower mirrors it
    /// (validation checks the file's lower triangle agrees).
    mass: Vec<Program>,
    potential: Program,
    damping: DMatrix<f64>,
    input: DMatrix<f64>,
    q_star: Vec<f64>,
    q_min: Vec<f64>,
    q_max: Vec<f64>,
    p_max: Vec<f64>,
    /// Link lengths for drawing chains.
    links: Vec<f64>,
    /// `[baseline]`, compiled and validated.
    baseline: Option<FileBaseline>,
    /// `[design]`'s constant `M_d`, evaluated and validated.
    design_inertia: Option<DMatrix<f64>>,
}

impl PartialEq for FilePlant {
    fn eq(&self, other: &Self) -> bool {
        self.file == other.file
    }
}

impl serde::Serialize for FilePlant {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.file.serialize(serializer)
    }
}

impl<'de> serde::Deserialize<'de> for FilePlant {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let file = PlantFile::deserialize(deserializer)?;
        FilePlant::new(file).map_err(serde::de::Error::custom)
    }
}

fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Points of Ω where `M(q)` must be symmetric positive definite and the
/// formulas finite: `q*`, the centre, the corners (n ≤ 4: at most 16) and
/// a fixed low-discrepancy sample (deterministic: no seed involved).
fn validation_points(q_star: &[f64], q_min: &[f64], q_max: &[f64]) -> Vec<Vec<f64>> {
    let n = q_star.len();
    let mut points = vec![q_star.to_vec()];
    points.push(
        q_min
            .iter()
            .zip(q_max)
            .map(|(a, b)| 0.5 * (a + b))
            .collect(),
    );
    for corner in 0..(1_usize << n) {
        points.push(
            (0..n)
                .map(|i| {
                    if corner & (1 << i) == 0 {
                        q_min[i]
                    } else {
                        q_max[i]
                    }
                })
                .collect(),
        );
    }
    // Halton sequence in bases 2, 3, 5, 7.
    let bases = [2_u32, 3, 5, 7];
    for k in 1..=200_u32 {
        points.push(
            (0..n)
                .map(|i| {
                    let (mut f, mut r, mut index) = (1.0, 0.0, k);
                    while index > 0 {
                        f /= f64::from(bases[i]);
                        r += f * f64::from(index % bases[i]);
                        index /= bases[i];
                    }
                    q_min[i] + r * (q_max[i] - q_min[i])
                })
                .collect(),
        );
    }
    points
}

fn format_point(names: &[String], q: &[f64]) -> String {
    names
        .iter()
        .zip(q)
        .map(|(name, v)| format!("{name} = {v:.4}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl FilePlant {
    /// Reads a plant file's TOML text.
    pub fn from_toml(text: &str) -> Result<Self, PlantFileError> {
        if text.len() > MAX_PLANT_FILE_BYTES {
            return Err(PlantFileError::new(
                "",
                format!(
                    "the plant file is {} bytes; at most {MAX_PLANT_FILE_BYTES} are allowed",
                    text.len()
                ),
            ));
        }
        let file: PlantFile = toml::from_str(text).map_err(|e| {
            // toml's message names the key or shows the line; keep it whole.
            PlantFileError::new(
                "",
                format!("not a valid plant file: {}", e.to_string().trim_end()),
            )
        })?;
        Self::new(file)
    }

    /// Compiles and validates a plant description.
    pub fn new(file: PlantFile) -> Result<Self, PlantFileError> {
        if file.name.trim().is_empty() {
            return Err(PlantFileError::new("name", "must not be empty"));
        }
        let n = check_names(&file)?;
        let scope = Scope {
            coordinates: &file.coordinates,
            parameters: &file.parameters,
        };
        let (mass, mass_lower) = compile_mass(&scope, &file, n)?;
        let potential = scope.compile("energy.potential", &file.energy.potential)?;
        let damping = damping_of(&scope, &file, n)?;
        let input = input_of(&scope, &file, n)?;
        let m = input.ncols();
        let (q_star, q_min, q_max, p_max) = domain_of(&scope, &file, n)?;
        let links = links_of(&scope, &file, n)?;
        if file.baseline.is_some() && m == n {
            return Err(PlantFileError::new(
                "baseline",
                "a known solution is for underactuated plants; a fully actuated plant's baseline is the potential compensation",
            ));
        }
        let baseline = match &file.baseline {
            Some(section) => Some(FileBaseline::compile(
                &scope,
                section,
                n,
                &validation_points(&q_star, &q_min, &q_max),
            )?),
            None => None,
        };
        let design_inertia = design_inertia_of(&scope, &file, n, m)?;

        let plant = Self {
            n,
            m,
            mass,
            potential,
            damping,
            input,
            q_star,
            q_min,
            q_max,
            p_max,
            links,
            baseline,
            design_inertia,
            file,
        };
        plant.validate_over_domain(&mass_lower)?;
        plant.validate_check()?;
        Ok(plant)
    }

    /// `[check]`: states of `2n` finite numbers with `q` in Ω, a positive
    /// horizon of at most [`MAX_CHECK_HORIZON_S`].
    fn validate_check(&self) -> Result<(), PlantFileError> {
        let Some(check) = &self.file.check else {
            return Ok(());
        };
        if check.initial_states.len() > MAX_CHECK_STATES {
            return Err(PlantFileError::new(
                "check.initial_states",
                format!("at most {MAX_CHECK_STATES} states"),
            ));
        }
        for (k, x) in check.initial_states.iter().enumerate() {
            let key = format!("check.initial_states[{k}]");
            if x.len() != 2 * self.n {
                return Err(PlantFileError::new(
                    key,
                    format!("a state is (q, p): {} numbers, got {}", 2 * self.n, x.len()),
                ));
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(PlantFileError::new(key, "must be finite numbers"));
            }
            let inside = (0..self.n).all(|i| self.q_min[i] <= x[i] && x[i] <= self.q_max[i]);
            if !inside {
                return Err(PlantFileError::new(key, "q must lie inside domain.q_range"));
            }
        }
        for (key, limit) in [
            ("check.input_limit", check.input_limit),
            ("check.basin_input_limit", check.basin_input_limit),
        ] {
            if let Some(limit) = limit.filter(|l| !(l.is_finite() && *l > 0.0)) {
                return Err(PlantFileError::new(
                    key,
                    format!("must be a positive number, got {limit}"),
                ));
            }
        }
        if let Some(t) = check.horizon_s {
            if !(t.is_finite() && t > 0.0 && t <= MAX_CHECK_HORIZON_S) {
                return Err(PlantFileError::new(
                    "check.horizon_s",
                    format!("must be in (0, {MAX_CHECK_HORIZON_S}] s, got {t}"),
                ));
            }
        }
        Ok(())
    }

    /// The check's initial states: the file's, or each coordinate at ±
    /// half its range about `q*`, at rest.
    pub fn check_states(&self) -> Vec<Vec<f64>> {
        if let Some(check) = self
            .file
            .check
            .as_ref()
            .filter(|c| !c.initial_states.is_empty())
        {
            return check.initial_states.clone();
        }
        let mut states = Vec::new();
        for i in 0..self.n {
            for side in [1.0, -1.0] {
                let mut x = self.q_star.clone();
                let reach = if side > 0.0 {
                    self.q_max[i] - self.q_star[i]
                } else {
                    self.q_min[i] - self.q_star[i]
                };
                x[i] += 0.5 * reach;
                x.extend(std::iter::repeat_n(0.0, self.n));
                states.push(x);
            }
        }
        states
    }

    /// The check's horizon, if the file gives one.
    pub fn check_horizon_s(&self) -> Option<f64> {
        self.file.check.as_ref().and_then(|c| c.horizon_s)
    }

    /// The check's input limit, if the file gives one.
    pub fn check_input_limit(&self) -> Option<f64> {
        self.file.check.as_ref().and_then(|c| c.input_limit)
    }

    /// The input limit of the check's basins map: `basin_input_limit`, else
    /// `input_limit`.
    pub fn check_basin_input_limit(&self) -> Option<f64> {
        let check = self.file.check.as_ref()?;
        check.basin_input_limit.or(check.input_limit)
    }

    /// `M(q)` symmetric positive definite and every formula finite at
    /// `q*` and sampled points of Ω.
    fn validate_over_domain(
        &self,
        mass_lower: &[(usize, usize, Program)],
    ) -> Result<(), PlantFileError> {
        let names = &self.file.coordinates;
        for q in validation_points(&self.q_star, &self.q_min, &self.q_max) {
            let at = || {
                if q == self.q_star {
                    "at q*".to_owned()
                } else {
                    format!("at {}", format_point(names, &q))
                }
            };
            let terms = self.configuration_terms(&q);
            let m = &terms.m;
            for i in 0..self.n {
                for j in 0..self.n {
                    let finite = m[(i, j)].is_finite()
                        && terms.m_grad.iter().all(|d| d[(i, j)].is_finite())
                        && terms.m_hess.iter().all(|d| d[(i, j)].is_finite());
                    if !finite {
                        return Err(PlantFileError::new(
                            format!("energy.mass_matrix[{i}][{j}]"),
                            format!(
                                "is not finite {} (value {}, or a derivative)",
                                at(),
                                m[(i, j)]
                            ),
                        ));
                    }
                }
            }
            for (i, j, program) in mass_lower {
                let lower = program.value(&q);
                let upper = m[(*j, *i)];
                if (lower - upper).abs() > 1e-9 * m.amax().max(1e-300) || !lower.is_finite() {
                    return Err(PlantFileError::new(
                        format!("energy.mass_matrix[{i}][{j}]"),
                        format!(
                            "M(q) must be symmetric: [{i}][{j}] = {lower:.6} but [{j}][{i}] = {upper:.6} {}",
                            at()
                        ),
                    ));
                }
            }
            if m.clone().cholesky().is_none() {
                let min_eig = m.clone().symmetric_eigenvalues().min();
                return Err(PlantFileError::new(
                    "energy.mass_matrix",
                    format!("M(q) must be positive definite; {} its smallest eigenvalue is {min_eig:.4e}", at()),
                ));
            }
            let potential_finite = terms.u.is_finite()
                && terms.u_grad.iter().all(|v| v.is_finite())
                && terms.u_hess.iter().all(|v| v.is_finite());
            if !potential_finite {
                return Err(PlantFileError::new(
                    "energy.potential",
                    format!(
                        "V(q) or a derivative is not finite {} (V = {})",
                        at(),
                        terms.u
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The description as given (with the parameter values in force).
    pub fn file(&self) -> &PlantFile {
        &self.file
    }

    pub fn name(&self) -> &str {
        &self.file.name
    }

    pub fn coordinates(&self) -> &[String] {
        &self.file.coordinates
    }

    pub fn parameters(&self) -> &[(String, f64)] {
        &self.file.parameters.0
    }

    /// The same plant with one parameter changed (recompiled, validated).
    pub fn with_parameter(&self, name: &str, value: f64) -> Result<Self, PlantFileError> {
        self.with_parameters(&[(name.to_owned(), value)])
    }

    /// The same plant with these parameters changed, recompiled and
    /// validated once (unchanged values cost no compilation).
    pub fn with_parameters(&self, values: &[(String, f64)]) -> Result<Self, PlantFileError> {
        let mut file = self.file.clone();
        let mut changed = false;
        for (name, value) in values {
            match file.parameters.0.iter_mut().find(|(n, _)| n == name) {
                Some(slot) => {
                    changed |= slot.1 != *value;
                    slot.1 = *value;
                }
                None => {
                    return Err(PlantFileError::new(
                        format!("parameters.{name}"),
                        "the plant has no such parameter",
                    ))
                }
            }
        }
        if changed {
            Self::new(file)
        } else {
            Ok(self.clone())
        }
    }

    /// The same plant with natural damping `D` (written into the file as
    /// numbers).
    pub fn with_damping(&self, damping: &DMatrix<f64>) -> Result<Self, PlantFileError> {
        let mut file = self.file.clone();
        file.energy.damping = Some(
            damping
                .row_iter()
                .map(|row| row.iter().map(|v| Entry::Number(*v)).collect())
                .collect(),
        );
        Self::new(file)
    }

    /// The file's TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.file)
            .unwrap_or_else(|e| format!("# could not write the plant: {e}\n"))
    }

    pub fn q_star(&self) -> &[f64] {
        &self.q_star
    }

    /// `M`'s upper triangle (row-major, `i ≤ j`) and `U` as compiled
    /// programs (the C export writes them out).
    pub(crate) fn programs(&self) -> (&[Program], &Program) {
        (&self.mass, &self.potential)
    }

    /// Ω in `q`: lower and upper corners.
    pub fn q_range(&self) -> (&[f64], &[f64]) {
        (&self.q_min, &self.q_max)
    }

    pub fn p_max(&self) -> &[f64] {
        &self.p_max
    }

    /// Whether the parameter `name` enters the plant (a formula of
    /// `[energy]`, `[domain]` or `[drawing]` names it); one that does not
    /// is a gain of the known solution alone (the ball and beam's `kp`).
    pub fn enters_plant(&self, name: &str) -> bool {
        let names = |entry: &Entry| {
            entry
                .text()
                .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .any(|token| token == name)
        };
        let energy = &self.file.energy;
        let rows = |rows: &Option<Vec<Vec<Entry>>>| rows.iter().flatten().flatten().any(&names);
        let domain = &self.file.domain;
        energy.mass_matrix.iter().flatten().any(&names)
            || names(&energy.potential)
            || rows(&energy.damping)
            || rows(&energy.input_matrix)
            || domain.q_star.iter().any(&names)
            || domain.q_range.iter().flatten().any(&names)
            || self
                .file
                .drawing
                .iter()
                .flat_map(|drawing| &drawing.links)
                .any(&names)
    }

    /// The design the file suggests (`[design]`), if it gives one.
    pub fn suggested_design(&self) -> Option<&DesignSection> {
        self.file.design.as_ref()
    }

    /// `[design]`'s constant `M_d`, if the file gives one.
    pub fn design_inertia(&self) -> Option<&DMatrix<f64>> {
        self.design_inertia.as_ref()
    }

    /// Whether `M(q)` is constant (no formula of it reads a coordinate).
    pub fn has_constant_mass(&self) -> bool {
        self.mass.iter().all(|entry| !entry.reads_any())
    }

    /// The one coordinate `V(q)` depends on, if it reads exactly one.
    pub fn potential_coordinate(&self) -> Option<usize> {
        let mut read = (0..self.n).filter(|i| self.potential.reads(*i));
        match (read.next(), read.next()) {
            (Some(i), None) => Some(i),
            _ => None,
        }
    }

    /// The file's known solution (`[baseline]`), if it gives one.
    pub fn baseline(&self) -> Option<&FileBaseline> {
        self.baseline.as_ref()
    }

    pub fn is_underactuated(&self) -> bool {
        self.m < self.n
    }

    pub fn drawing(&self) -> (DrawingKind, &[f64]) {
        match &self.file.drawing {
            Some(drawing) => (drawing.kind, &self.links),
            None => (DrawingKind::Bars, &[]),
        }
    }
}

impl MechanicalSystem for FilePlant {
    fn dof(&self) -> usize {
        self.n
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        eval::mass_value(self.n, &self.mass, q)
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        self.first_order_terms(q).1
    }
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        self.configuration_terms(q).m_hess
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.potential.value(q)
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        self.first_order_terms(q).2
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        self.configuration_terms(q).u_hess
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
    fn input_count(&self) -> usize {
        self.m
    }
    fn input_matrix(&self) -> DMatrix<f64> {
        self.input.clone()
    }
    fn input_force(&self, u: &[f64], i: usize) -> f64 {
        (0..self.m).map(|k| self.input[(i, k)] * u[k]).sum()
    }
    fn configuration_terms(&self, q: &[f64]) -> ConfigurationTerms {
        eval::second_order(self.n, &self.mass, &self.potential, q)
    }
    fn first_order_terms(&self, q: &[f64]) -> (DMatrix<f64>, Vec<DMatrix<f64>>, DVector<f64>) {
        eval::first_order(self.n, &self.mass, &self.potential, q)
    }
    fn energy_grad(&self, x: &[f64]) -> DVector<f64> {
        eval::energy_grad(self.n, &self.mass, &self.potential, x)
    }
}

/// The plants shipped in `plants/`, by their short names (what
/// `--system` and the explorer's plant menu accept).
pub const SHIPPED: [(&str, &str); 8] = [
    ("pendulum", include_str!("../../../../plants/pendulum.toml")),
    (
        "double_pendulum",
        include_str!("../../../../plants/double_pendulum.toml"),
    ),
    (
        "triple_pendulum",
        include_str!("../../../../plants/triple_pendulum.toml"),
    ),
    (
        "inertia_wheel",
        include_str!("../../../../plants/inertia_wheel.toml"),
    ),
    (
        "ball_beam",
        include_str!("../../../../plants/ball_beam.toml"),
    ),
    (
        "torsion_pendulum",
        include_str!("../../../../plants/torsion_pendulum.toml"),
    ),
    (
        "cart_pole",
        include_str!("../../../../plants/cart_pole.toml"),
    ),
    ("acrobot", include_str!("../../../../plants/acrobot.toml")),
];

/// A shipped plant by short name.
pub fn shipped(name: &str) -> Option<FilePlant> {
    SHIPPED
        .iter()
        .find(|(short, _)| *short == name)
        .and_then(|(_, text)| FilePlant::from_toml(text).ok())
}

/// The coordinates' and parameters' names; returns n.
fn check_names(file: &PlantFile) -> Result<usize, PlantFileError> {
    let n = file.coordinates.len();
    if n == 0 || n > MAX_COORDINATES {
        return Err(PlantFileError::new(
            "coordinates",
            format!("a plant has 1 to {MAX_COORDINATES} coordinates, got {n}"),
        ));
    }
    for (i, name) in file.coordinates.iter().enumerate() {
        let key = format!("coordinates[{i}]");
        if !is_identifier(name) {
            return Err(PlantFileError::new(
                key,
                format!(
                    "`{name}` is not a name (letters, digits and _, not starting with a digit)"
                ),
            ));
        }
        if is_reserved(name) {
            return Err(PlantFileError::new(
                key,
                format!("`{name}` is a reserved word"),
            ));
        }
        if file.coordinates[..i].contains(name) {
            return Err(PlantFileError::new(key, format!("`{name}` is named twice")));
        }
    }
    for (i, (name, value)) in file.parameters.0.iter().enumerate() {
        let key = format!("parameters.{name}");
        if !is_identifier(name) {
            return Err(PlantFileError::new(key, format!("`{name}` is not a name")));
        }
        if is_reserved(name) {
            return Err(PlantFileError::new(
                key,
                format!("`{name}` is a reserved word"),
            ));
        }
        if file.coordinates.contains(name) {
            return Err(PlantFileError::new(key, "is also a coordinate's name"));
        }
        if file.parameters.0[..i]
            .iter()
            .any(|(other, _)| other == name)
        {
            return Err(PlantFileError::new(key, "is given twice"));
        }
        if !value.is_finite() {
            return Err(PlantFileError::new(
                key,
                format!("is {value}, not a finite number"),
            ));
        }
    }
    Ok(n)
}

/// `M(q)`'s upper triangle (evaluated) and its lower one (checked for
/// symmetry only).
#[expect(clippy::type_complexity, reason = "two lists of one use")]
fn compile_mass(
    scope: &Scope<'_>,
    file: &PlantFile,
    n: usize,
) -> Result<(Vec<Program>, Vec<(usize, usize, Program)>), PlantFileError> {
    check_rows("energy.mass_matrix", &file.energy.mass_matrix, n, Some(n))?;
    let mut mass = Vec::with_capacity(n * (n + 1) / 2);
    let mut mass_lower = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let key = format!("energy.mass_matrix[{i}][{j}]");
            let program = scope.compile(&key, &file.energy.mass_matrix[i][j])?;
            if j >= i {
                mass.push(program);
            } else {
                mass_lower.push((i, j, program));
            }
        }
    }
    Ok((mass, mass_lower))
}

/// `D`: constant, symmetric, positive semidefinite.
fn damping_of(
    scope: &Scope<'_>,
    file: &PlantFile,
    n: usize,
) -> Result<DMatrix<f64>, PlantFileError> {
    let damping = match &file.energy.damping {
        Some(rows) => scope.constant_matrix("energy.damping", rows, (n, Some(n)), "damping D")?,
        None => DMatrix::zeros(n, n),
    };
    if (&damping - damping.transpose()).amax() > 1e-12 * damping.amax().max(1.0) {
        return Err(PlantFileError::new("energy.damping", "D must be symmetric"));
    }
    let min_eig = damping.clone().symmetric_eigenvalues().min();
    if min_eig < -1e-12 * damping.amax().max(1.0) {
        return Err(PlantFileError::new(
            "energy.damping",
            format!("D must be positive semidefinite (smallest eigenvalue {min_eig:.3e})"),
        ));
    }

    Ok(damping)
}

/// `[design]`: for an underactuated plant only; `K_v`, `c` and the gain
/// positive, the constant `M_d` (if given) symmetric positive definite.
fn design_inertia_of(
    scope: &Scope<'_>,
    file: &PlantFile,
    n: usize,
    m: usize,
) -> Result<Option<DMatrix<f64>>, PlantFileError> {
    let Some(design) = &file.design else {
        return Ok(None);
    };
    if m == n {
        return Err(PlantFileError::new(
            "design",
            "a suggested design is for underactuated plants; a fully actuated plant's design is set in the tool",
        ));
    }
    for (key, value) in [("k_v", design.k_v), ("c", design.c), ("gain", design.gain)] {
        if let Some(value) = value {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlantFileError::new(
                    format!("design.{key}"),
                    format!("must be a positive number, got {value}"),
                ));
            }
        }
    }
    let Some(rows) = &design.inertia else {
        return Ok(None);
    };
    let m_d = scope.constant_matrix("design.inertia", rows, (n, Some(n)), "a constant M_d")?;
    if (&m_d - m_d.transpose()).amax() > 1e-12 * m_d.amax().max(1.0) {
        return Err(PlantFileError::new(
            "design.inertia",
            "M_d must be symmetric",
        ));
    }
    let min_eig = m_d.clone().symmetric_eigenvalues().min();
    if min_eig <= 0.0 {
        return Err(PlantFileError::new(
            "design.inertia",
            format!("M_d must be positive definite (smallest eigenvalue {min_eig:.3e})"),
        ));
    }
    Ok(Some(m_d))
}

/// `G`: constant, full column rank; the identity when fully actuated.
fn input_of(scope: &Scope<'_>, file: &PlantFile, n: usize) -> Result<DMatrix<f64>, PlantFileError> {
    let input = match &file.energy.input_matrix {
        Some(rows) => {
            scope.constant_matrix("energy.input_matrix", rows, (n, None), "the input matrix G")?
        }
        None => DMatrix::identity(n, n),
    };
    let m = input.ncols();
    if m > n {
        return Err(PlantFileError::new(
            "energy.input_matrix",
            format!("G is n × m with m ≤ n inputs; got {m} columns for {n} coordinates"),
        ));
    }
    let singular = input.clone().svd(false, false).singular_values;
    let (largest, smallest) = (singular.max(), singular.min());
    if smallest.partial_cmp(&(1e-9 * largest)) != Some(std::cmp::Ordering::Greater) {
        return Err(PlantFileError::new(
            "energy.input_matrix",
            format!(
                "G must have rank {m} (its columns are dependent: singular values {:?})",
                singular.as_slice()
            ),
        ));
    }
    if m == n && (&input - DMatrix::identity(n, n)).amax() > 0.0 {
        return Err(PlantFileError::new(
                "energy.input_matrix",
                "a fully actuated plant's G must be the identity (one torque per coordinate; leave the key out)",
            ));
    }
    if m < n && !(n == 2 && m == 1) {
        return Err(PlantFileError::new(
                "energy.input_matrix",
                format!("the underactuated method handles two coordinates and one input; this plant has {n} and {m}"),
            ));
    }

    Ok(input)
}

/// `q*`, Ω's ranges and `p_max`.
#[expect(clippy::type_complexity, reason = "four lists of one use")]
fn domain_of(
    scope: &Scope<'_>,
    file: &PlantFile,
    n: usize,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>), PlantFileError> {
    let domain = &file.domain;
    if domain.q_star.len() != n {
        return Err(PlantFileError::new(
            "domain.q_star",
            format!(
                "must give {n} values (one per coordinate), got {}",
                domain.q_star.len()
            ),
        ));
    }
    let q_star = domain
        .q_star
        .iter()
        .enumerate()
        .map(|(i, e)| scope.constant(&format!("domain.q_star[{i}]"), e, "q*"))
        .collect::<Result<Vec<f64>, _>>()?;
    check_rows("domain.q_range", &domain.q_range, n, Some(2))?;
    let mut q_min = Vec::with_capacity(n);
    let mut q_max = Vec::with_capacity(n);
    for (i, range) in domain.q_range.iter().enumerate() {
        let low = scope.constant(&format!("domain.q_range[{i}][0]"), &range[0], "Ω")?;
        let high = scope.constant(&format!("domain.q_range[{i}][1]"), &range[1], "Ω")?;
        if low.partial_cmp(&high) != Some(std::cmp::Ordering::Less) {
            return Err(PlantFileError::new(
                format!("domain.q_range[{i}]"),
                format!("must be [low, high] with low < high, got [{low}, {high}]"),
            ));
        }
        if !(low..=high).contains(&q_star[i]) {
            return Err(PlantFileError::new(
                format!("domain.q_star[{i}]"),
                format!(
                    "q* = {:.4} lies outside Ω's range [{low:.4}, {high:.4}] for {}",
                    q_star[i], file.coordinates[i]
                ),
            ));
        }
        q_min.push(low);
        q_max.push(high);
    }
    if domain.p_max.len() != n {
        return Err(PlantFileError::new(
            "domain.p_max",
            format!(
                "must give {n} values (one per coordinate), got {}",
                domain.p_max.len()
            ),
        ));
    }
    let p_max = domain
        .p_max
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let key = format!("domain.p_max[{i}]");
            let value = scope.constant(&key, e, "p_max")?;
            if value > 0.0 {
                Ok(value)
            } else {
                Err(PlantFileError::new(
                    key,
                    format!("must be positive, got {value}"),
                ))
            }
        })
        .collect::<Result<Vec<f64>, _>>()?;

    Ok((q_star, q_min, q_max, p_max))
}

/// The drawing's link lengths (a chain needs one per coordinate).
fn links_of(scope: &Scope<'_>, file: &PlantFile, n: usize) -> Result<Vec<f64>, PlantFileError> {
    let links = match &file.drawing {
        Some(drawing) => drawing
            .links
            .iter()
            .enumerate()
            .map(|(i, e)| scope.constant(&format!("drawing.links[{i}]"), e, "a link length"))
            .collect::<Result<Vec<f64>, _>>()?,
        None => Vec::new(),
    };
    if let Some(drawing) = &file.drawing {
        let chain = matches!(
            drawing.kind,
            DrawingKind::AbsoluteChain | DrawingKind::RelativeChain | DrawingKind::UprightChain
        );
        if chain && links.len() != n {
            return Err(PlantFileError::new(
                "drawing.links",
                format!("a chain needs {n} link lengths, got {}", links.len()),
            ));
        }
        if drawing.kind == DrawingKind::CartPole && (n != 2 || links.len() != 1) {
            return Err(PlantFileError::new(
                "drawing.links",
                "a cart-pole has two coordinates (cart, pole) and one link length (the pole's)",
            ));
        }
        let two_bodies = match drawing.kind {
            DrawingKind::BallBeam => Some("a ball and beam has two coordinates (ball, beam)"),
            DrawingKind::InertiaWheel => {
                Some("an inertia-wheel pendulum has two coordinates (pendulum, wheel)")
            }
            _ => None,
        };
        if let Some(why) = two_bodies.filter(|_| n != 2 || !links.is_empty()) {
            return Err(PlantFileError::new(
                "drawing",
                format!("{why} and no link lengths"),
            ));
        }
    }
    Ok(links)
}
