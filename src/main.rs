//! `nidapbc`: the headless face of Neural IDA-PBC Explorer (train,
//! simulate, check, figures, bench), driving the same core as the app.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use web_time::{Duration, Instant};

use neural_ida_pbc::check::{check, CheckConfig};
use neural_ida_pbc::design::{matrix_from_text, vector_from_text, Design, ResidualPoints};
use neural_ida_pbc::model::TrainedModel;
use neural_ida_pbc::plant::System;
use neural_ida_pbc::sim::{simulate_baseline, simulate_neural, SimConfig, Trajectory};
use neural_ida_pbc::trainer::{Phase, Schedule, TrainConfig, Trainer};
use neural_ida_pbc::weights;

#[derive(Parser)]
#[command(
    name = "nidapbc",
    version,
    about = "Neural IDA-PBC: learn energy-shaping controllers with physics-informed neural networks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum SystemArg {
    Pendulum,
    DoublePendulum,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum ScheduleArg {
    /// Tuned defaults that pass SPEC §7 (see README).
    Fast,
    /// The paper's: Adam at lr 1e-3 until it stalls (≤ 20,000 steps), then L-BFGS.
    Paper,
}

#[derive(clap::Args)]
struct TrainArgs {
    #[arg(long, value_enum, default_value = "pendulum")]
    system: SystemArg,
    /// J1: a number (diag), a list (diagonal) or rows, e.g. '[[-0.5,0],[0,-0.5]]'.
    #[arg(long, allow_hyphen_values = true)]
    j1: Option<String>,
    /// J2 (skew-symmetric), same forms as --j1.
    #[arg(long, allow_hyphen_values = true)]
    j2: Option<String>,
    #[arg(long)]
    c: Option<f64>,
    #[arg(long)]
    lambda: Option<f64>,
    /// G_d (SPD), same forms as --j1.
    #[arg(long)]
    g_d: Option<String>,
    /// K_v of the baseline, same forms as --j1 (default 2√(G_d M(q*)) per axis).
    #[arg(long)]
    k_v: Option<String>,
    /// q*, a number (all joints) or a list, rad.
    #[arg(long, allow_hyphen_values = true)]
    q_star: Option<String>,
    /// Momentum half-range of Ω (a number or a list).
    #[arg(long)]
    p_max: Option<String>,
    /// Evaluate f_comp and f_lyap at the collocation points (the paper's
    /// literal loss) instead of at p = 0.
    #[arg(long)]
    literal: bool,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Collocation points (default per system).
    #[arg(long)]
    points: Option<usize>,
    /// Stop after this many steps (Adam steps + L-BFGS iterations).
    #[arg(long)]
    max_steps: Option<u64>,
    /// Adam learning rate.
    #[arg(long)]
    lr: Option<f64>,
    #[arg(long, value_enum, default_value = "fast")]
    schedule: ScheduleArg,
    /// Adam steps at most before L-BFGS takes over.
    #[arg(long)]
    max_adam_steps: Option<u64>,
    /// L-BFGS iterations at most.
    #[arg(long)]
    max_lbfgs_iterations: Option<u64>,
    /// Resample the collocation points every this many Adam steps.
    #[arg(long)]
    resample_every: Option<u64>,
    /// Resample the points and restart L-BFGS every this many iterations.
    #[arg(long)]
    lbfgs_resample_every: Option<u64>,
    /// Draw collocation points from Ω widened by this fraction of its
    /// half-width on every side.
    #[arg(long)]
    sample_margin: Option<f64>,
    /// Fraction of collocation points drawn with the arcsine density
    /// (denser near the faces of Ω).
    #[arg(long)]
    edge_fraction: Option<f64>,
    /// L-BFGS memory (pairs kept).
    #[arg(long)]
    lbfgs_memory: Option<usize>,
    /// Hidden layer widths, e.g. 20,20,20.
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    #[arg(long)]
    out: PathBuf,
}

// Parsed once per process; the size difference does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Train H_a and R_a for a design and write the weights file.
    Train(TrainArgs),
    /// Simulate the real plant under the neural controller and the baseline.
    Simulate {
        #[arg(long)]
        weights: PathBuf,
        /// Initial state (q…, p…) as a list; default: the SPEC §7 set.
        #[arg(long, allow_hyphen_values = true)]
        x0: Option<String>,
        #[arg(long)]
        t_end: Option<f64>,
        #[arg(long, default_value_t = 0.01)]
        dt: f64,
        /// Symmetric torque limit, N·m.
        #[arg(long)]
        torque_limit: Option<f64>,
        #[arg(long)]
        out: PathBuf,
    },
    /// SPEC §7 metrics on an evaluation grid; exit status 0 only if all hold.
    Check {
        #[arg(long)]
        weights: PathBuf,
        /// Also print the report as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Write the paper's figures (PNG and SVG) for a trained file.
    Figures {
        #[arg(long)]
        weights: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Benchmarks: training step, forward pass, control, time to a working controller.
    Bench {
        /// One JSON object per row on stdout as well.
        #[arg(long)]
        json: bool,
        /// Skip the (slow) time-to-working-controller rows.
        #[arg(long)]
        quick: bool,
    },
    /// Open the explorer in a native window.
    Gui {
        /// Append the app's status (the browser's `status()` JSON) to this
        /// file once a second, for scripts and measurements.
        #[arg(long)]
        status_log: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Train(args) => train(args).map(|_| ExitCode::SUCCESS),
        Command::Simulate {
            weights,
            x0,
            t_end,
            dt,
            torque_limit,
            out,
        } => {
            let model = read_weights(&weights)?;
            simulate_to_csv(&model, x0.as_deref(), t_end, dt, torque_limit, &out)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Check { weights, json } => {
            let model = read_weights(&weights)?;
            let report = check(&model, &CheckConfig::default_for(model.dof()));
            let mut text = report.lines().join("\n");
            if json {
                text.push('\n');
                text.push_str(&serde_json::to_string(&report)?);
            }
            print_stdout(&text);
            Ok(if report.passed {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Command::Figures { weights, out } => {
            let model = read_weights(&weights)?;
            let written =
                neural_ida_pbc::figures::write_figures(&model, &out).map_err(anyhow::Error::msg)?;
            let list: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
            print_stdout(&list.join("\n"));
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { json, quick } => {
            neural_ida_pbc::bench::run(json, quick).map_err(anyhow::Error::msg)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Gui { status_log } => gui(status_log),
    }
}

/// Prints to stdout; a closed pipe (`| head`) is not an error.
fn print_stdout(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}").and_then(|_| out.flush());
}

#[cfg(feature = "gui")]
fn gui(status_log: Option<PathBuf>) -> Result<ExitCode> {
    let status_log = status_log
        .map(|path| {
            std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))
        })
        .transpose()?;
    neural_ida_pbc::app::run_native(status_log).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "gui"))]
fn gui(_status_log: Option<PathBuf>) -> Result<ExitCode> {
    bail!("this nidapbc was built without the `gui` feature")
}

fn read_weights(path: &PathBuf) -> Result<TrainedModel> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    weights::from_json(&text)
        .with_context(|| format!("{} is not a usable weights file", path.display()))
}

/// The design and training configuration the arguments describe.
fn setup_from_args(args: &TrainArgs) -> Result<(System, Design, TrainConfig)> {
    let system = match args.system {
        SystemArg::Pendulum => System::pendulum(),
        SystemArg::DoublePendulum => System::double_pendulum(),
    };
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
    if let Some(c) = args.c {
        design.c = c;
    } else if n == 2 && (design.j1.clone() - nalgebra::DMatrix::identity(2, 2)).amax() < 1e-12 {
        // SPEC §2: the Lyapunov bound for J1 = diag(1.0) is 0.19.
        design.c = 0.15;
    }
    if let Some(lambda) = args.lambda {
        design.lambda = lambda;
    }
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
    let mut config = TrainConfig::default_for(&system);
    config.seed = args.seed;
    if args.schedule == ScheduleArg::Paper {
        config.schedule = Schedule::paper();
        config.adam.learning_rate = 1e-3;
    }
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
        config.sampling.margin = margin;
    }
    if let Some(fraction) = args.edge_fraction {
        config.sampling.edge_fraction = fraction;
    }
    if let Some(memory) = args.lbfgs_memory {
        config.schedule.lbfgs_memory = memory.max(1);
    }
    if let Some(every) = args.resample_every {
        config.schedule.resample_every = every;
    }
    if let Some(points) = args.points {
        if points == 0 {
            bail!("--points must be positive");
        }
        config.points = points;
    }
    if let Some(lr) = args.lr {
        if !(lr.is_finite() && lr > 0.0) {
            bail!("--lr must be a positive number");
        }
        config.adam.learning_rate = lr;
    }
    if let Some(hidden) = &args.hidden {
        if hidden.is_empty() || hidden.contains(&0) {
            bail!("--hidden needs at least one positive width");
        }
        config.net.hidden = hidden.clone();
    }
    Ok((system, design, config))
}

fn train(args: TrainArgs) -> Result<()> {
    let (system, design, config) = setup_from_args(&args)?;
    let mut trainer = Trainer::new(system, design, config).map_err(|e| anyhow::anyhow!("{e}"))?;
    for warning in &trainer.warnings {
        eprintln!("warning: {}", warning.message);
    }
    let max_steps = args.max_steps.unwrap_or(u64::MAX);
    let start = Instant::now();
    let mut last_report = Instant::now();
    let mut events_seen = 0;
    while trainer.steps() < max_steps {
        let more = trainer.step();
        for event in &trainer.events[events_seen..] {
            eprintln!("[step {}] {}", event.step, event.message);
        }
        events_seen = trainer.events.len();
        if last_report.elapsed() >= Duration::from_secs(1) || !more {
            report_progress(&trainer, start.elapsed().as_secs_f64());
            last_report = Instant::now();
        }
        if !more {
            break;
        }
    }
    report_progress(&trainer, start.elapsed().as_secs_f64());
    let model = trainer.model();
    let json = weights::to_json(&model);
    std::fs::write(&args.out, json)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    eprintln!(
        "wrote {} ({} Adam steps + {} L-BFGS iterations, {:.1} s)",
        args.out.display(),
        trainer.adam_steps,
        trainer.lbfgs_iterations,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn report_progress(trainer: &Trainer, elapsed_s: f64) {
    let t = &trainer.last_terms;
    let phase = match trainer.phase {
        Phase::Adam => "adam",
        Phase::Lbfgs => "lbfgs",
        Phase::Done => "done",
    };
    eprintln!(
        "step {:>6} [{phase:>5}] {elapsed_s:>7.1} s  total {:.3e}  damping {:.2e} harmonic {:.2e} eq {:.2e} lyap {:.2e} matching {:.2e} comp {:.2e}",
        trainer.steps(),
        t.total,
        t.damping,
        t.harmonic,
        t.eq,
        t.lyap,
        t.matching,
        t.comp
    );
}

fn simulate_to_csv(
    model: &TrainedModel,
    x0: Option<&str>,
    t_end: Option<f64>,
    dt: f64,
    torque_limit: Option<f64>,
    out: &PathBuf,
) -> Result<()> {
    let n = model.dof();
    if !(dt.is_finite() && dt > 0.0) {
        bail!("--dt must be a positive number");
    }
    let config = SimConfig {
        dt_s: dt,
        t_end_s: t_end.unwrap_or(if n == 1 { 20.0 } else { 30.0 }),
        torque_limit,
        record_every: 1,
    };
    let initial_states: Vec<Vec<f64>> = match x0 {
        Some(text) => {
            vec![vector_from_text(text, 2 * n).map_err(|e| anyhow::anyhow!("--x0: {e}"))?]
        }
        None => CheckConfig::default_for(n)
            .initial_offsets
            .iter()
            .map(|o| model.design.state_from_offset(o))
            .collect(),
    };
    let mut evaluator = model.evaluator();
    let mut file = std::io::BufWriter::new(
        std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?,
    );
    let mut header = vec!["controller".to_string(), "ic".into(), "t_s".into()];
    header.extend((0..n).map(|i| format!("q{}", i + 1)));
    header.extend((0..n).map(|i| format!("p{}", i + 1)));
    header.extend((0..n).map(|i| format!("u{}", i + 1)));
    header.push("h_d".into());
    writeln!(file, "{}", header.join(","))?;
    for (ic, x) in initial_states.iter().enumerate() {
        let neural = simulate_neural(&mut evaluator, x, &config);
        let baseline = simulate_baseline(&model.system, &model.design, x, &config);
        for (name, traj) in [("neural", &neural), ("baseline", &baseline)] {
            write_trajectory(&mut file, name, ic, traj)?;
            if let Some(failure) = &traj.failure {
                eprintln!("warning: {name} run {ic} stopped early: {failure:?}");
            }
        }
    }
    Ok(())
}

fn write_trajectory(file: &mut impl Write, name: &str, ic: usize, traj: &Trajectory) -> Result<()> {
    for k in 0..traj.t_s.len() {
        let mut row = vec![name.to_string(), ic.to_string(), format!("{}", traj.t_s[k])];
        row.extend(traj.x[k].iter().map(|v| format!("{v}")));
        row.extend(traj.u[k].iter().map(|v| format!("{v}")));
        row.push(format!("{}", traj.h_d[k]));
        writeln!(file, "{}", row.join(","))?;
    }
    Ok(())
}
