//! Benchmarks of the training step, the forward pass, the controller and
//! the time to a working controller (issue 4).
//!
//! The measuring functions are pure computation timed with `web_time`, no
//! I/O, so the same code runs natively and on wasm32 (the
//! explorer can call them from the browser). Only `run` prints.
//!
//! # Floating-point operation count
//!
//! A training step runs each network forward over `C` channels per point
//! (value; `d = 2n` gradient channels; `d(d+1)/2` Hessian channels, see
//! [`crate::nn::kernel`]) and then its exact adjoint. For a network with layer
//! sizes `s_0 = d, s_1 … s_L` (tanh) and `s_{L+1} = o` (linear), with
//! `G = d` input-gradient channels when `C > 1` (else 0) and `P` Hessian
//! pairs when the Hessian is carried (else 0), the count per point is
//! ([`mlp_flops_per_point`]; a multiply-add is 2 flops, `tanh` counts 1):
//!
//! forward
//! - first layer: `2·d·s_1` (value rows only; its derivative rows are the
//!   weights themselves, `G·s_1` multiplies by the input scale) `+ s_1` bias;
//! - hidden layer `l ≥ 1`: one GEMM over all channels, `2·C·s_l·s_{l+1}`,
//!   `+ s_{l+1}` bias;
//! - output: `2·C·s_L·o + 2·o`;
//! - per tanh unit: `1` (tanh) `+ [C > 1]·(4 + G + 4·P)` (`s1 = 1 - t²`,
//!   `s2 = -2 t s1`, `a_j = s1 z_j`, `a_jk = s1 z_jk + s2 z_j z_k`);
//!
//! backward
//! - output: `2·C·s_L·o` (weight adjoint) `+ 2·C·s_L·o` (input adjoint) `+ o`;
//! - per tanh unit: `3` for the value alone, else `13 + 3·G + 12·P`;
//! - bias adjoints: `s_l` per hidden layer;
//! - hidden layer `l ≥ 1`: `2·C·s_l·s_{l+1}` (weights) `+ 2·C·s_l·s_{l+1}`
//!   (input adjoint); first layer: `2·d·s_1 + G·s_1`.
//!
//! A step sums this over the passes [`crate::train::loss::Loss::evaluate`] makes:
//! `H_a` at the collocation points (Hessian order for the pendulum, whose
//! `f_lyap` is evaluated there; gradient order for the double pendulum),
//! `H_a` at the zero-momentum copies (Hessian order, double pendulum only),
//! `R2` at the collocation points (value only), plus about 12 flops per
//! weight for the Adam update. With the 3×20 networks this is 39.8k flops
//! per point for the pendulum and 119k for the double pendulum. Not
//! counted: the residual assembly per point (the `2n × 2n` spectra of `F_d`
//! and `∇²H_d` and their derivatives), which is small next to the networks
//! but not a fixed number of flops; the GFLOP/s reported are therefore a
//! slight underestimate of the work done. The forward benchmark counts the
//! forward part alone at value order (`Order::Value`).
//!
//! # Peak
//!
//! `peak_from_cpuinfo` derives the double-precision FMA peak of one core
//! from `/proc/cpuinfo`: flops per cycle from the vector ISA and the
//! vendor's FMA width (AMD Zen 2–4 and Intel AVX2 cores: two 256-bit FMA
//! pipes, 2 × 4 × 2 = 16; Zen 4 runs AVX-512 as two 256-bit halves, so also
//! 16; Intel AVX-512 server cores and Zen 5: 32), times the clock reported
//! as `cpu MHz` (under a hypervisor the nominal TSC clock; a core that
//! boosts higher has a higher real peak, so the % shown is an upper bound).
//! Natively the loss blocks run on a rayon pool: step rows are measured on
//! one thread and on every core, and their % of peak is of the cores used.
//! GEMMs are the `gemm` crate's, single-threaded inside each block.

use serde::Serialize;
use web_time::Instant;

use crate::check::full::CheckConfig;
use crate::design::{Design, ValidDesign};
use crate::model::{TrainedModel, TrainingRecord};
use crate::nn::kernel::{channel_count, Mlp, Order, Workspace};
use crate::nn::networks::{NetworkConfig, Networks};
use crate::plant::System;
use crate::sim::{is_blown_up, rk4_step};
use crate::solve::{train_until_solved, CheckCadence};
use crate::train::collocation::sample_domain;
use crate::train::config::{Optimizer, TrainConfig};
use crate::train::gauss_newton as gn;
use crate::train::loss::Loss;
use crate::train::optim::{Adam, AdamConfig};
use crate::train::trainer::Trainer;

/// What a row measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchKind {
    /// One training step: loss with every residual, exact gradient, Adam.
    Step,
    /// The `H_a` network forward, value only (what a heat map needs).
    Forward,
    /// `u(x)` and one RK4 step of the closed loop (what the animation needs).
    Control,
    /// Time to a working controller (SPEC §7 holds).
    Solve,
    /// One part of a Gauss–Newton iteration (rows and Jacobian, `JᵀJ`,
    /// the damped solve) at the shipped defaults.
    GaussNewton,
    /// One RK4 step of many closed-loop runs under the neural controller,
    /// one run at a time or batched ([`crate::sim::BatchSimulation`]).
    ClosedLoop,
    /// The plant alone: one RK4 step under the analytical baseline (four
    /// vector fields and four baseline laws, no network), and `H`, `∇H`,
    /// `∇²H` at one state (what the loss reads at its points).
    Plant,
    /// The control law alone, `u(x)` at one state: the Rust evaluator's,
    /// or the exported C controller's (`case` says which; the CLI times
    /// the C through the export harness).
    Law,
}

/// One benchmark result; fields that do not apply to a kind are omitted
/// from the JSON.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchRow {
    pub bench: BenchKind,
    pub system: String,
    /// For `solve`: the design, e.g. `J1=1.0`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points: Option<usize>,
    /// Threads the step ran on (natively the loss blocks run on a rayon
    /// pool; wasm32 is single-threaded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    /// Median over the repeats, ms (for `control`: per RK4 step).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ms_per_step: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub us_per_point: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gflops: Option<f64>,
    /// Counted flops per point (see the module documentation).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flops_per_point: Option<f64>,
    /// Timed repeats behind the median.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub repeats: Option<usize>,
    /// `solve`: training wall time until the check passed (or gave up), s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// `solve`: Adam steps plus L-BFGS iterations at that point.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// `solve`: wall time including the periodic checks, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_seconds: Option<f64>,
    /// `solve`: whether SPEC §7 was reached within the cap.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub passed: Option<bool>,
    /// `solve`: the optimiser after Adam (`adam-lbfgs`, `gauss-newton`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimizer: Option<String>,
    /// `solve`: the training seed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// `gauss_newton`: residual rows `m` and `H_a` weights `p`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rows: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub params: Option<usize>,
    /// `gauss_newton`: memory of what the part builds (`J`, `JᵀJ`), MB;
    /// `solve`: the largest resident set seen natively, MB.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub megabytes: Option<f64>,
    /// `law` of the C controller: its code size at `-Os`, text + data
    /// bytes (`size` of the object).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub code_bytes: Option<usize>,
}

/// The row's system: a paper plant's name, or for any other plant file
/// its own name and `_file` (`triple_pendulum_file`).
pub fn system_label(system: &System) -> String {
    match system.paper_plant() {
        Some(paper) => paper.name().to_string(),
        None => format!(
            "{}_file",
            system
                .file_plant()
                .name()
                .to_lowercase()
                .replace("simple ", "")
                .replace(' ', "_")
        ),
    }
}

impl BenchRow {
    pub fn new(bench: BenchKind, system: &System) -> Self {
        Self {
            bench,
            system: system_label(system),
            case: None,
            points: None,
            threads: None,
            ms_per_step: None,
            us_per_point: None,
            gflops: None,
            flops_per_point: None,
            repeats: None,
            seconds: None,
            steps: None,
            wall_seconds: None,
            passed: None,
            optimizer: None,
            seed: None,
            rows: None,
            params: None,
            megabytes: None,
            code_bytes: None,
        }
    }

    /// Fills the timing fields from a median time per step.
    pub fn with_timing(
        mut self,
        seconds: f64,
        points: usize,
        flops_per_point: f64,
        repeats: usize,
    ) -> Self {
        self.points = Some(points);
        self.ms_per_step = Some(seconds * 1e3);
        self.us_per_point = Some(seconds * 1e6 / points.max(1) as f64);
        self.repeats = Some(repeats);
        if flops_per_point > 0.0 && seconds > 0.0 {
            self.flops_per_point = Some(flops_per_point);
            self.gflops = Some(flops_per_point * points as f64 / seconds * 1e-9);
        }
        self
    }

    /// One JSON object on one line.
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}

/// Floating-point operations per point of one forward pass of `mlp` at
/// `order` and, if `backward`, of its adjoint too (see the module
/// documentation for the derivation).
pub fn mlp_flops_per_point(mlp: &Mlp, order: Order, backward: bool) -> f64 {
    let d = mlp.input_dim();
    let c = channel_count(order, d) as f64;
    let g = if order == Order::Value { 0.0 } else { d as f64 };
    let p = if order == Order::Hessian {
        (d * (d + 1) / 2) as f64
    } else {
        0.0
    };
    let s: Vec<f64> = mlp.sizes.iter().map(|&v| v as f64).collect();
    let last = s.len() - 1;
    let (s_l, o) = (s[last - 1], s[last]);
    let hidden_units: f64 = s[1..last].iter().sum();
    let derivatives = c > 1.0;

    let mut forward = 2.0 * s[0] * s[1] + g * s[1] + s[1];
    for l in 1..last - 1 {
        forward += 2.0 * c * s[l] * s[l + 1] + s[l + 1];
    }
    forward += 2.0 * c * s_l * o + 2.0 * o;
    let tanh_forward = if derivatives {
        1.0 + 4.0 + g + 4.0 * p
    } else {
        1.0
    };
    forward += hidden_units * tanh_forward;
    if !backward {
        return forward;
    }

    let mut reverse = 4.0 * c * s_l * o + o;
    let tanh_reverse = if derivatives {
        13.0 + 3.0 * g + 12.0 * p
    } else {
        3.0
    };
    reverse += hidden_units * (tanh_reverse + 1.0);
    for l in 1..last - 1 {
        reverse += 4.0 * c * s[l] * s[l + 1];
    }
    reverse += 2.0 * s[0] * s[1] + g * s[1];
    forward + reverse
}

fn order_for_channels(channels: usize, d: usize) -> Order {
    if channels <= 1 {
        Order::Value
    } else if channels == channel_count(Order::Gradient, d) {
        Order::Gradient
    } else {
        Order::Hessian
    }
}

/// Flops per collocation point of one training step of `loss` (networks
/// forward and backward over every pass; Adam amortised over the points).
pub fn step_flops_per_point(loss: &Loss) -> f64 {
    let d = 2 * loss.system().dof();
    let (colloc, zero_p) = loss.channels();
    let mut flops = mlp_flops_per_point(&loss.nets().h_a, order_for_channels(colloc, d), true);
    if zero_p > 0 {
        flops += mlp_flops_per_point(&loss.nets().h_a, order_for_channels(zero_p, d), true);
    }
    flops += mlp_flops_per_point(&loss.nets().r2, Order::Value, true);
    let points = loss.point_count().max(1) as f64;
    flops + ADAM_FLOPS_PER_WEIGHT * loss.nets().param_count() as f64 / points
}

/// Adam: two moment updates, two bias corrections, a square root, a
/// division and the update.
const ADAM_FLOPS_PER_WEIGHT: f64 = 12.0;

fn median(samples: &mut [f64]) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    samples.sort_by(f64::total_cmp);
    let mid = samples.len() / 2;
    if samples.len() % 2 == 1 {
        samples[mid]
    } else {
        0.5 * (samples[mid - 1] + samples[mid])
    }
}

/// Warm-up runs before timing.
const WARM_UP: usize = 3;

/// Times `body` `repeats` times after a warm-up; returns the median, s.
fn time_median(repeats: usize, mut body: impl FnMut()) -> f64 {
    for _ in 0..WARM_UP {
        body();
    }
    let mut samples: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let start = Instant::now();
            body();
            start.elapsed().as_secs_f64()
        })
        .collect();
    median(&mut samples)
}

/// The shipped default design, networks and initial weights of a system.
fn default_setup(system: &System) -> (Design, Networks, Vec<f64>) {
    let design = Design::default_for(system);
    let nets = Networks::new(system.dof(), &NetworkConfig::default(), &design);
    let theta = nets.init(0);
    (design, nets, theta)
}

/// The shipped default design's untrained networks (seed 0) as a model, for the closed-loop
/// and law rows (the CLI exports it for the C rows).
pub fn default_model(system: &System) -> TrainedModel {
    let (design, nets, theta) = default_setup(system);
    TrainedModel {
        system: system.clone(),
        design,
        nets,
        theta,
        record: TrainingRecord::default(),
    }
}

/// One full training step (loss with every residual, exact gradient, Adam
/// update) at `points` collocation points: median of `repeats`.
pub fn step_benchmark(system: &System, points: usize, repeats: usize) -> BenchRow {
    let (design, nets, mut theta) = default_setup(system);
    let x = sample_domain(&design, points, 0);
    let mut loss = Loss::new(system.clone(), design, nets, x);
    let flops = step_flops_per_point(&loss);
    let mut grad = vec![0.0; theta.len()];
    let mut adam = Adam::new(theta.len());
    let config = AdamConfig::default();
    let seconds = time_median(repeats, || {
        loss.evaluate(&theta, Some(&mut grad));
        adam.update(&config, config.learning_rate, &mut theta, &grad);
    });
    BenchRow::new(BenchKind::Step, system).with_timing(seconds, points, flops, repeats)
}

/// The `H_a` network forward at value order over `points` states (a heat
/// map's worth of work): median of `repeats`.
pub fn forward_benchmark(system: &System, points: usize, repeats: usize) -> BenchRow {
    let (design, nets, theta) = default_setup(system);
    let x = sample_domain(&design, points, 1);
    let (theta_h, _) = nets.split(&theta);
    let mut ws = Workspace::default();
    let flops = mlp_flops_per_point(&nets.h_a, Order::Value, false);
    let seconds = time_median(repeats, || {
        nets.h_a.forward(theta_h, &x, Order::Value, &mut ws);
    });
    BenchRow::new(BenchKind::Forward, system).with_timing(seconds, points, flops, repeats)
}

/// The controller `u(x)` and one RK4 step of the closed loop (four control
/// evaluations and four plant vector fields), from a state inside `Ω`:
/// median of `repeats` steps.
pub fn control_benchmark(system: &System, repeats: usize) -> BenchRow {
    let model = default_model(system);
    let design = model.design.clone();
    let mut evaluator = model.evaluator();
    let dt = 0.01;
    let x0 = design.state_from_offset(&vec![0.3; 2 * system.dof()]);
    let mut x = nalgebra::DVector::from_column_slice(&x0);
    let seconds = time_median(repeats, || {
        let u = evaluator.control(x.as_slice());
        let next = rk4_step(system, &x, &u, dt, |x| evaluator.control(x));
        // Untrained weights need not stabilise: restart from x0 once the
        // state leaves Ω rather than wander off and time another regime.
        x = if !is_blown_up(next.as_slice()) && design.domain.contains(next.as_slice()) {
            next
        } else {
            nalgebra::DVector::from_column_slice(&x0)
        };
    });
    BenchRow::new(BenchKind::Control, system).with_timing(seconds, 1, 0.0, repeats)
}

/// `u(x)` of the Rust evaluator at one state, per call: the median over
/// `repeats` passes over `states` (time per pass / states).
pub fn law_benchmark(system: &System, states: &[Vec<f64>], repeats: usize) -> BenchRow {
    let mut evaluator = default_model(system).evaluator();
    let mut sink = 0.0;
    let seconds = time_median(repeats, || {
        for x in states {
            sink += evaluator.control(x)[0];
        }
    });
    std::hint::black_box(sink);
    let mut row = BenchRow::new(BenchKind::Law, system).with_timing(
        seconds / states.len().max(1) as f64,
        1,
        0.0,
        repeats,
    );
    row.case = Some("Rust u(x)".into());
    row
}

/// One RK4 step of `runs` closed-loop runs under the neural controller
/// (from states spread over `Ω`), one run at a time and batched: two rows,
/// medians of `repeats` steps, `points` = runs.
pub fn closed_loop_benchmark(system: &System, runs: usize, repeats: usize) -> Vec<BenchRow> {
    let model = default_model(system);
    let design = model.design.clone();
    let d = 2 * system.dof();
    let x0s: Vec<Vec<f64>> = (0..runs)
        .map(|k| {
            let offset: Vec<f64> = (0..d)
                .map(|i| 0.8 * (((k * (i + 3) + i) % 17) as f64 / 8.0 - 1.0))
                .collect();
            design.state_from_offset(&offset)
        })
        .collect();
    // Untrained weights need not stabilise: every repeat starts again from
    // the same states, one step each (what is timed is the step).
    let config = crate::sim::SimConfig {
        t_end_s: 0.01,
        ..crate::sim::SimConfig::default()
    };
    let mut evaluator = model.evaluator();
    let one_at_a_time = time_median(repeats, || {
        for x0 in &x0s {
            let mut run = crate::sim::Simulation::new(x0, &config);
            run.advance(system, 1, |x| evaluator.control(x), |_| 0.0);
        }
    });
    let batched = time_median(repeats, || {
        let mut batch = crate::sim::BatchSimulation::new(&x0s, &config);
        batch.advance(
            system,
            1,
            |xs| evaluator.controls(xs),
            |xs| vec![0.0; xs.len() / d],
        );
    });
    [("one at a time", one_at_a_time), ("batched", batched)]
        .into_iter()
        .map(|(case, seconds)| {
            let mut row = BenchRow::new(BenchKind::ClosedLoop, system)
                .with_timing(seconds, runs, 0.0, repeats);
            row.case = Some(case.to_string());
            row
        })
        .collect()
}

/// The plant's own cost (no network): an RK4 step of the closed loop
/// under the analytical baseline from a state inside `Ω`, and one
/// `energy` (`H`, `∇H`, `∇²H`); medians of `repeats`, two rows.
pub fn plant_benchmark(system: &System, repeats: usize) -> Vec<BenchRow> {
    let design = Design::default_for(system);
    let x0 = design.state_from_offset(&vec![0.3; 2 * system.dof()]);
    let dt = 0.01;
    let law = |x: &[f64]| crate::model::baseline_control(system, &design, x);
    let mut x = nalgebra::DVector::from_column_slice(&x0);
    let step = time_median(repeats, || {
        let u = law(x.as_slice());
        x = rk4_step(system, &x, &u, dt, law);
    });
    let mut sink = 0.0;
    let energy = time_median(repeats, || {
        sink += system.plant().energy(&x0).h;
    });
    std::hint::black_box(sink);
    [("rk4 step, baseline", step), ("H, ∇H, ∇²H", energy)]
        .into_iter()
        .map(|(case, seconds)| {
            let mut row =
                BenchRow::new(BenchKind::Plant, system).with_timing(seconds, 1, 0.0, repeats);
            row.case = Some(case.to_string());
            row
        })
        .collect()
}

/// The parts of one Gauss–Newton iteration at the shipped defaults of a
/// system (networks, points): the residual rows with their exact Jacobian,
/// `JᵀJ`, and the damped Cholesky solve; medians of `repeats`.
pub fn gauss_newton_benchmark(system: &System, repeats: usize) -> Vec<BenchRow> {
    let design = Design::default_for(system);
    let config = TrainConfig::default_for(system);
    let nets = Networks::new(system.dof(), &config.net, &design);
    let theta = nets.init(0);
    let x = sample_domain(&design, config.points, 0);
    let loss = Loss::new(system.clone(), design, nets, x);
    let n_h = loss.nets().h_a.param_count();
    let theta_h = &theta[..n_h];
    let mut rows = gn::residual_rows(&loss, theta_h);
    let rows_s = time_median(repeats, || rows = gn::residual_rows(&loss, theta_h));
    let mut gram = gn::gram(&rows);
    let gram_s = time_median(repeats, || gram = gn::gram(&rows));
    let d = gn::damping_scale(&gram);
    let grad: Vec<f64> = rows.jt_r().iter().map(|v| 2.0 * v).collect();
    let solve_s = time_median(repeats, || {
        // A failed factorisation is timed too: the trainer pays it as well.
        let _delta: Option<Vec<f64>> = gn::solve(&gram, d, &grad, 1e-3);
    });
    let part = |name: &str, seconds: f64, bytes: Option<usize>| {
        let mut row = BenchRow::new(BenchKind::GaussNewton, system);
        row.case = Some(name.to_string());
        row.points = Some(loss.point_count());
        row.ms_per_step = Some(seconds * 1e3);
        row.repeats = Some(repeats);
        row.rows = Some(rows.count());
        row.params = Some(n_h);
        row.megabytes = bytes.map(|b| b as f64 / 1e6);
        row
    };
    let jacobian_bytes = rows.jacobian.len() * std::mem::size_of::<f64>();
    vec![
        part("rows+Jacobian", rows_s, Some(jacobian_bytes)),
        part("JᵀJ", gram_s, Some(gram.bytes())),
        part("Cholesky+solve", solve_s, Some(gram.bytes())),
    ]
}

/// Time to a working controller: trains from the shipped defaults with
/// `J1 = j1·I`, the given optimiser after Adam and seed, checking on the
/// default [`CheckCadence`], until SPEC §7 holds, training ends, or
/// `training_cap_s` of training time has passed.
pub fn solve_benchmark(
    system: &System,
    j1: f64,
    optimizer: Optimizer,
    seed: u64,
    training_cap_s: f64,
) -> BenchRow {
    let n = system.dof();
    let design = Design::paper_case(system, j1);
    let case = if n == 1 {
        format!("J1={j1:?}")
    } else {
        format!("J1=diag({j1:?})")
    };
    let mut row = BenchRow::new(BenchKind::Solve, system);
    row.case = Some(case);
    row.optimizer = Some(optimizer.label().to_string());
    row.seed = Some(seed);
    let mut config = TrainConfig::for_optimizer(system, optimizer);
    config.seed = seed;
    row.points = Some(config.points);
    let mut trainer = match ValidDesign::new(system.clone(), design) {
        Ok(design) => Trainer::new(design, config),
        Err(_) => {
            row.passed = Some(false);
            return row;
        }
    };
    let outcome = train_until_solved(
        &mut trainer,
        &CheckConfig::default_for(n),
        CheckCadence::default(),
        training_cap_s,
        |_| true,
    );
    row.seconds = Some(outcome.training_s);
    row.steps = Some(outcome.steps);
    row.wall_seconds = Some(outcome.wall_s);
    row.passed = Some(outcome.passed);
    row
}

/// Training-time cap of one solve benchmark, s.
pub const SOLVE_CAP_S: f64 = 900.0;
