//! The `train` arguments, their parsing into a design and a training
//! configuration, and the matrix and vector forms the flags accept.

use anyhow::{bail, Result};
use clap::ValueEnum;
use nalgebra::{DMatrix, DVector};
use std::path::PathBuf;

use nidapbc_core::design::{Design, ResidualPoints};
use nidapbc_core::limits;
use nidapbc_core::plant::System;
use nidapbc_core::plant_file::{shipped, FilePlant};
use nidapbc_core::train::config::{Optimizer, RobustTraining, Schedule, TrainConfig};
use nidapbc_core::under::plant::UnderPlant;

#[derive(Clone, Copy, ValueEnum, PartialEq)]
pub enum SystemArg {
    Pendulum,
    DoublePendulum,
    /// plants/triple_pendulum.toml: three links, fully actuated (n = 3).
    TriplePendulum,
    /// Underactuated (docs/METHOD.md §9): the inertia-wheel pendulum.
    InertiaWheel,
    /// Underactuated (docs/METHOD.md §9): the ball and beam.
    BallBeam,
}

impl SystemArg {
    /// The paper's plant, or `None` for an underactuated one.
    pub fn fully_actuated(self) -> Option<System> {
        match self {
            SystemArg::Pendulum => Some(System::pendulum()),
            SystemArg::DoublePendulum => Some(System::double_pendulum()),
            SystemArg::TriplePendulum => {
                shipped("triple_pendulum").and_then(|plant| System::from_file(plant).ok())
            }
            SystemArg::InertiaWheel | SystemArg::BallBeam => None,
        }
    }
    /// The underactuated plant, or `None` for the paper's.
    pub fn underactuated(self) -> Option<UnderPlant> {
        match self {
            SystemArg::InertiaWheel => Some(UnderPlant::inertia_wheel()),
            SystemArg::BallBeam => Some(UnderPlant::ball_beam()),
            SystemArg::Pendulum | SystemArg::DoublePendulum | SystemArg::TriplePendulum => None,
        }
    }
    /// The paper's plant; an underactuated one is refused with its reason.
    pub fn system(self) -> Result<System> {
        self.fully_actuated().ok_or_else(|| {
            anyhow::anyhow!(
                "this command covers the fully actuated plants (pendulum, double-pendulum, triple-pendulum)"
            )
        })
    }
}

/// The plant a training run is for.
pub enum PlantChoice {
    Full(System),
    Under(UnderPlant),
}

/// Reads a plant file (TOML), every problem named with the path.
pub fn read_plant_file(path: &std::path::Path) -> Result<FilePlant> {
    let size = std::fs::metadata(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?
        .len();
    if size > limits::MAX_PLANT_FILE_BYTES as u64 {
        bail!(
            "{}: {size} bytes; a plant file may have at most {} bytes",
            path.display(),
            limits::MAX_PLANT_FILE_BYTES
        );
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    FilePlant::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// `name=value` of `--param`.
pub fn parse_param(text: &str) -> Result<(&str, f64)> {
    let (name, value) = text
        .split_once('=')
        .ok_or_else(|| anyhow::anyhow!("--param {text}: expected NAME=VALUE"))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--param {text}: {value} is not a number"))?;
    Ok((name.trim(), value))
}

impl TrainArgs {
    /// The plant of the run: `--plant FILE` (with `--param`s applied), or
    /// the `--system` shorthand.
    pub fn plant(&self) -> Result<PlantChoice> {
        let Some(path) = &self.plant else {
            return Ok(match self.system.underactuated() {
                Some(plant) => PlantChoice::Under(plant),
                None => PlantChoice::Full(self.system.system()?),
            });
        };
        let mut plant = read_plant_file(path)?;
        for text in &self.params {
            let (name, value) = parse_param(text)?;
            plant = plant
                .with_parameter(name, value)
                .map_err(|e| anyhow::anyhow!("--param {text}: {e}"))?;
        }
        if plant.is_underactuated() {
            let plant = UnderPlant::from_file(plant)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            return Ok(PlantChoice::Under(plant));
        }
        Ok(PlantChoice::Full(System::from_file(plant)?))
    }
}

impl OptimizerArg {
    pub fn optimizer(self) -> Optimizer {
        match self {
            OptimizerArg::GaussNewton => Optimizer::GaussNewton,
            OptimizerArg::AdamLbfgs => Optimizer::AdamLbfgs,
        }
    }
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
pub enum ScheduleArg {
    /// Tuned defaults that pass the solved check (see docs/MEASUREMENTS.md).
    Fast,
    /// The paper's: Adam at lr 1e-3 until it stalls (≤ 20,000 steps), then L-BFGS.
    Paper,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
pub enum OptimizerArg {
    /// Levenberg-Marquardt on the H_a weights after a short Adam warm-up.
    GaussNewton,
    /// L-BFGS on the H_a weights after Adam.
    AdamLbfgs,
}

#[derive(clap::Args)]
pub struct TrainArgs {
    /// The plant, by the name of a shipped file (plants/).
    #[arg(long, value_enum, default_value = "pendulum")]
    pub system: SystemArg,
    /// A plant file (TOML: coordinates, parameters, M(q), V(q), D, G, q*,
    /// Ω; see plants/ and docs/METHOD.md): trains that plant instead of
    /// --system.
    #[arg(long, value_name = "FILE")]
    pub plant: Option<PathBuf>,
    /// A constant M_d of an underactuated plant with constant M(q), a1,a2,a3
    /// for [[a1, a2], [a2, a3]] (the inertia-wheel pendulum's default is the
    /// paper's 1,-1.5,6, its file's `[design]`; needs a1 > 0, a1·a3 > a2² and,
    /// for the wheel, a1 + a2 < 0).
    #[arg(long, allow_hyphen_values = true, value_delimiter = ',')]
    pub m_d: Option<Vec<f64>>,
    /// The closed-form baseline's gain of a constant M_d: k of (k/2)z²
    /// (the wheel's default 0.1; the ball and beam's k_p is its file's
    /// parameter kp, --param kp=5).
    #[arg(long, allow_negative_numbers = true)]
    pub baseline_gain: Option<f64>,
    /// Learn M_d(q) = L Lᵀ + εI and J2 too (the default of a plant file
    /// without a known solution or a `[design]`; for the ball and beam
    /// instead of Ortega et al.'s M_d, J2, for the wheel instead of its
    /// constant M_d).
    #[arg(long)]
    pub learn_inertia: bool,
    /// A physical parameter, name=value, repeatable: of a plant file (any
    /// name in its `[parameters]` table, e.g. k=3 for plants/torsion_pendulum.toml)
    /// or of an underactuated plant: i1, i2, m3 (wheel; default 0.1, 0.2,
    /// 10) or l, g, kp (ball and beam; 5, 9.81, 5).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// With --learn-inertia: M_d11(q*), which fixes the scale (default √(2L²)).
    #[arg(long, allow_negative_numbers = true)]
    pub m_d11: Option<f64>,
    /// J1, the added interconnection: a number (diag), a list (diagonal) or
    /// rows, e.g. '[[-0.5,0],[0,-0.5]]' (default: diag(-0.5)).
    #[arg(long, allow_hyphen_values = true)]
    pub j1: Option<String>,
    /// J2 (skew-symmetric), same forms as --j1 (default: 0).
    #[arg(long, allow_hyphen_values = true)]
    pub j2: Option<String>,
    /// The margin c > 0 on the spectra of F_d and of the Hessian of H_d
    /// (default: 0.4; 0.15 for the double pendulum with J1 = diag(1.0); for a plant file, half the p-curvature bound over Ω where that bound is below 0.4).
    #[arg(long, allow_negative_numbers = true)]
    pub c: Option<f64>,
    /// λ ≥ 0, the weight of the complementary residual (default: 1).
    #[arg(long, allow_negative_numbers = true)]
    pub lambda: Option<f64>,
    /// c_cl > 0, s⁻¹: add the closed-loop rate residual max{0, c_cl + max Re σ(F_d ∇²H_d)(x*)} (off by default).
    #[arg(long, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// G_d (SPD), the potential gain of the complementary target, same forms
    /// as --j1 (default: 5 I).
    #[arg(long)]
    pub g_d: Option<String>,
    /// K_v of the baseline, same forms as --j1 (default 2√(G_d M(q*)) per axis).
    #[arg(long)]
    pub k_v: Option<String>,
    /// q*, the equilibrium to assign: a number (all joints) or a list, rad
    /// (default: π/2 for every joint; Ω follows it).
    #[arg(long, allow_hyphen_values = true)]
    pub q_star: Option<String>,
    /// Momentum half-range of Ω, kg·m²/s (a number or a list; default: 5
    /// for the pendulum, 2 for the double pendulum).
    #[arg(long)]
    pub p_max: Option<String>,
    /// Evaluate f_comp and f_lyap at the collocation points (the paper's
    /// literal loss) instead of at p = 0.
    #[arg(long)]
    pub literal: bool,
    /// Seed of the weights and the collocation points.
    #[arg(long, allow_negative_numbers = true, default_value_t = 0)]
    pub seed: u64,
    /// Collocation points (default: 512 for the pendulum, 1,024 for the
    /// double pendulum).
    #[arg(long, allow_negative_numbers = true)]
    pub points: Option<usize>,
    /// Train for robustness: --robust-variants copies of the plant with
    /// each physical parameter within ±δ, a fraction (0.3: ±30 %), whose
    /// rest points under the nominal law are held near x* (the rest-point
    /// residual, docs/METHOD.md §12). The paper's plants and fully actuated
    /// plant files. Default: off.
    #[arg(long, value_name = "DELTA")]
    pub robust: Option<f64>,
    /// Perturbed copies for --robust (n rows each at x*).
    #[arg(long, default_value_t = 8)]
    pub robust_variants: usize,
    /// Seed of --robust's copies (default 1: other plants than the first
    /// draws of `nidapbc robust`, whose seed is 0).
    #[arg(long, default_value_t = 1)]
    pub robust_seed: u64,
    /// The weight of --robust's rest-point residual in the loss (larger:
    /// a stiffer H_d at x*, at the cost of the matching).
    #[arg(long, allow_negative_numbers = true, default_value_t = nidapbc_core::train::config::DEFAULT_REST_WEIGHT)]
    pub robust_weight: f64,
    /// Stop after this many steps (Adam steps + L-BFGS iterations +
    /// Gauss-Newton iterations; default: when the schedule ends).
    #[arg(long, allow_negative_numbers = true)]
    pub max_steps: Option<u64>,
    /// Adam learning rate (default: 1e-2; 1e-3 with --schedule paper).
    #[arg(long, allow_negative_numbers = true)]
    pub lr: Option<f64>,
    /// The training schedule.
    #[arg(long, value_enum, default_value = "fast")]
    pub schedule: ScheduleArg,
    /// The optimiser after Adam (default: gauss-newton; adam-lbfgs with
    /// --schedule paper).
    #[arg(long, value_enum)]
    pub optimizer: Option<OptimizerArg>,
    /// Gauss-Newton iterations at most (default: 300 for the pendulum, 250
    /// for the double pendulum and other two-coordinate plants, 400 for
    /// three or four coordinates).
    #[arg(long)]
    pub max_gn_iterations: Option<u64>,
    /// Adam warm-up steps before Gauss-Newton (default: 100 for the
    /// pendulum, 300 for the double pendulum).
    #[arg(long)]
    pub gn_adam_steps: Option<u64>,
    /// Adam steps at most before L-BFGS takes over (default: 3,000 for the
    /// pendulum, 2,000 for the double pendulum).
    #[arg(long, allow_negative_numbers = true)]
    pub max_adam_steps: Option<u64>,
    /// L-BFGS iterations at most (default: 2,000 for the pendulum, 18,000
    /// for the double pendulum).
    #[arg(long, allow_negative_numbers = true)]
    pub max_lbfgs_iterations: Option<u64>,
    /// Resample the collocation points every this many Adam steps
    /// (default: never).
    #[arg(long, allow_negative_numbers = true)]
    pub resample_every: Option<u64>,
    /// Resample the points and restart L-BFGS every this many iterations
    /// (default: never).
    #[arg(long, allow_negative_numbers = true)]
    pub lbfgs_resample_every: Option<u64>,
    /// Draw collocation points from Ω widened by this fraction of its
    /// half-width on every side (default: 0 for the pendulum, 0.1 for the
    /// double pendulum).
    #[arg(long, allow_negative_numbers = true)]
    pub sample_margin: Option<f64>,
    /// Fraction of collocation points drawn with the arcsine density
    /// (denser near the faces of Ω; default: 0 for the pendulum, 0.5 for
    /// the double pendulum).
    #[arg(long, allow_negative_numbers = true)]
    pub edge_fraction: Option<f64>,
    /// L-BFGS memory, pairs kept (default: 20).
    #[arg(long, allow_negative_numbers = true)]
    pub lbfgs_memory: Option<usize>,
    /// Hidden layer widths of both networks, e.g. 20,20,20 (default: 20,20,20;
    /// 32,32,32 for the double pendulum with adam-lbfgs).
    #[arg(long, allow_negative_numbers = true, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Stop as soon as `nidapbc check` passes (the solved check, checked
    /// whenever the running phase's steps have grown 15 %, so a seed stops
    /// at the same step on any machine) and exit 0 only then.
    /// Without it a run also stops once solved, unless a budget
    /// (--max-steps, --max-gn-iterations, --max-adam-steps,
    /// --max-lbfgs-iterations) or --schedule paper asks for the whole
    /// schedule.
    #[arg(long)]
    pub until_solved: bool,
    /// Start from this weights file's networks (a warm start: a design
    /// change of the same plant, its network sizes kept) instead of the
    /// seed; refused if the file is of another plant or other sizes.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// The weights file to write (neural-ida-pbc JSON).
    #[arg(long)]
    pub out: PathBuf,
}

impl TrainArgs {
    /// Whether the run stops once solved: always with --until-solved, and
    /// unless the flags ask for the whole schedule (a budget, the paper's
    /// schedule).
    pub fn stops_when_solved(&self) -> bool {
        let whole_schedule = self.max_steps.is_some()
            || self.max_gn_iterations.is_some()
            || self.max_adam_steps.is_some()
            || self.max_lbfgs_iterations.is_some()
            || self.schedule == ScheduleArg::Paper;
        self.until_solved || !whole_schedule
    }
}

/// `--optimizer`, `--max-gn-iterations`, `--gn-adam-steps`.
fn apply_optimizer_args(args: &TrainArgs, schedule: &mut Schedule) {
    if let Some(arg) = args.optimizer {
        schedule.optimizer = arg.optimizer();
    }
    if let Some(iterations) = args.max_gn_iterations {
        schedule.max_gn_iterations = iterations;
    }
    if let Some(steps) = args.gn_adam_steps {
        schedule.gn_adam_steps = steps;
    }
}

/// The design and training configuration the arguments describe.
pub fn setup_from_args(args: &TrainArgs) -> Result<(System, Design, TrainConfig)> {
    let system = match args.plant()? {
        PlantChoice::Full(system) => system,
        PlantChoice::Under(_) => args.system.system()?,
    };
    for (given, flag) in [
        (args.m_d.is_some(), "--m-d"),
        (args.baseline_gain.is_some(), "--baseline-gain"),
        (args.learn_inertia, "--learn-inertia"),
        (args.m_d11.is_some(), "--m-d11"),
        (
            !args.params.is_empty() && system.paper_plant().is_some(),
            "--param",
        ),
    ] {
        if given {
            bail!("{flag} applies to the underactuated plants (inertia-wheel, ball-beam) only");
        }
    }
    let n = system.dof();
    let mut design = Design::default_for(&system);
    let matrix = |text: &str, name: &str| {
        matrix_from_text(text, n).map_err(|e| anyhow::anyhow!("--{name}: {e}"))
    };
    if let Some(text) = &args.j1 {
        design.j1 = matrix(text, "j1")?;
    }
    if let Some(text) = &args.j2 {
        design.j2 = matrix(text, "j2")?;
    }
    design.c = args.c.unwrap_or_else(|| design.default_c(&system));
    if let Some(lambda) = args.lambda {
        design.lambda = lambda;
    }
    design.rate = args.rate;
    let g_d_given = args.g_d.is_some();
    if let Some(text) = &args.g_d {
        design.g_d = matrix(text, "g-d")?;
    }
    if let Some(text) = &args.q_star {
        design.q_star = vector_from_text(text, n).map_err(|e| anyhow::anyhow!("--q-star: {e}"))?;
        let half = design.domain.half_width();
        for (i, (q, h)) in design.q_star.iter().zip(half).enumerate().take(n) {
            design.domain.q_min[i] = q - h;
            design.domain.q_max[i] = q + h;
        }
    }
    if let Some(text) = &args.p_max {
        let p = vector_from_text(text, n).map_err(|e| anyhow::anyhow!("--p-max: {e}"))?;
        design.domain.p_max = p.clone();
        design.domain.p_min = p.iter().map(|v| -v).collect();
    }
    if args.literal {
        design.comp_points = ResidualPoints::Collocation;
        design.lyap_points = ResidualPoints::Collocation;
    }
    if let Some(text) = &args.k_v {
        design.k_v = matrix(text, "k-v")?;
    } else if g_d_given || args.q_star.is_some() {
        design.k_v = design.default_k_v(&system);
    }
    let mut config = training_config(args, &system)?;
    if let Some(delta) = args.robust {
        let robust = RobustTraining {
            delta,
            variants: args.robust_variants,
            seed: args.robust_seed,
            weight: args.robust_weight,
        };
        nidapbc_core::robust::real_plant::training_variants(&system, &robust)
            .map_err(|e| anyhow::anyhow!("--robust: {e}"))?;
        config.robust = Some(robust);
    }
    Ok((system, design, config))
}

/// The training configuration the arguments describe, its sizes checked
/// against `nidapbc_core::limits` before anything is allocated.
fn training_config(args: &TrainArgs, system: &System) -> Result<TrainConfig> {
    let n = system.dof();
    // `--optimizer adam-lbfgs` is today's L-BFGS path, its network included.
    let optimizer = args
        .optimizer
        .map_or(Optimizer::GaussNewton, OptimizerArg::optimizer);
    let mut config = TrainConfig::for_optimizer(system, optimizer);
    config.seed = args.seed;
    if args.schedule == ScheduleArg::Paper {
        config.schedule = Schedule::paper();
        config.adam.learning_rate = 1e-3;
    }
    apply_optimizer_args(args, &mut config.schedule);
    if let Some(steps) = args.max_adam_steps {
        config.schedule.max_adam_steps = steps;
        config.schedule.min_adam_steps = config.schedule.min_adam_steps.min(steps);
    }
    if let Some(iterations) = args.max_lbfgs_iterations {
        config.schedule.max_lbfgs_iterations = iterations;
    }
    if let Some(every) = args.lbfgs_resample_every {
        config.schedule.lbfgs_resample_every = every;
    }
    if let Some(margin) = args.sample_margin {
        if !(margin.is_finite() && (0.0..=10.0).contains(&margin)) {
            bail!("--sample-margin must be a number from 0 to 10 (got {margin})");
        }
        config.sampling.margin = margin;
    }
    if let Some(fraction) = args.edge_fraction {
        if !(0.0..=1.0).contains(&fraction) {
            bail!("--edge-fraction must be a number from 0 to 1 (got {fraction})");
        }
        config.sampling.edge_fraction = fraction;
    }
    if let Some(memory) = args.lbfgs_memory {
        let memory = memory.max(1);
        limits::check_lbfgs_memory(memory).map_err(|e| anyhow::anyhow!("--lbfgs-memory: {e}"))?;
        config.schedule.lbfgs_memory = memory;
    }
    if let Some(every) = args.resample_every {
        config.schedule.resample_every = every;
    }
    if let Some(points) = args.points {
        limits::check_points(points).map_err(|e| anyhow::anyhow!("--points: {e}"))?;
        config.points = points;
    }
    if let Some(lr) = args.lr {
        if !(lr.is_finite() && lr > 0.0) {
            bail!("--lr must be a positive number");
        }
        config.adam.learning_rate = lr;
    }
    if let Some(hidden) = &args.hidden {
        limits::check_hidden(hidden).map_err(|e| anyhow::anyhow!("--hidden: {e}"))?;
        config.net.hidden = hidden.clone();
    }
    limits::check_training(
        n,
        &config.net.hidden,
        config.points,
        config.schedule.lbfgs_memory,
    )
    .map_err(|e| anyhow::anyhow!("--points/--hidden: {e}"))?;
    Ok(config)
}

/// Parses a matrix given as a scalar (`-0.5`, meaning `diag(-0.5)`), a
/// list (`[1, 2]`, meaning `diag(1, 2)`) or nested rows (`[[1,0],[0,1]]`).
pub fn matrix_from_text(text: &str, n: usize) -> Result<DMatrix<f64>, String> {
    let value: serde_json::Value = serde_json::from_str(text.trim())
        .map_err(|e| format!("'{text}' is not a number or matrix: {e}"))?;
    let number = |v: &serde_json::Value| v.as_f64().ok_or_else(|| format!("'{v}' is not a number"));
    match &value {
        serde_json::Value::Number(_) => Ok(DMatrix::identity(n, n) * number(&value)?),
        serde_json::Value::Array(rows) if rows.iter().all(|r| r.is_number()) => {
            if rows.len() != n {
                return Err(format!("expected {n} diagonal entries, got {}", rows.len()));
            }
            let diag: Result<Vec<f64>, String> = rows.iter().map(number).collect();
            Ok(DMatrix::from_diagonal(&DVector::from_vec(diag?)))
        }
        serde_json::Value::Array(rows) => {
            if rows.len() != n {
                return Err(format!("expected {n} rows, got {}", rows.len()));
            }
            let mut m = DMatrix::zeros(n, n);
            for (i, row) in rows.iter().enumerate() {
                let row = row
                    .as_array()
                    .ok_or_else(|| format!("row {i} is not a list"))?;
                if row.len() != n {
                    return Err(format!("row {i} has {} entries, expected {n}", row.len()));
                }
                for (j, v) in row.iter().enumerate() {
                    m[(i, j)] = number(v)?;
                }
            }
            Ok(m)
        }
        _ => Err(format!("'{text}' is not a number or matrix")),
    }
}

/// Parses a vector given as a scalar (repeated) or a list.
pub fn vector_from_text(text: &str, n: usize) -> Result<Vec<f64>, String> {
    let value: serde_json::Value = serde_json::from_str(text.trim())
        .map_err(|e| format!("'{text}' is not a number or list: {e}"))?;
    match &value {
        serde_json::Value::Number(x) => Ok(vec![x.as_f64().unwrap_or(f64::NAN); n]),
        serde_json::Value::Array(items) => {
            if items.len() != n {
                return Err(format!("expected {n} entries, got {}", items.len()));
            }
            items
                .iter()
                .map(|v| v.as_f64().ok_or_else(|| format!("'{v}' is not a number")))
                .collect()
        }
        _ => Err(format!("'{text}' is not a number or list")),
    }
}
