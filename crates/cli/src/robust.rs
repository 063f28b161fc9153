//! `nidapbc robust`: would the controller work on the real rig? A seeded
//! Monte-Carlo study of the trained controller and the baseline on real
//! plants that differ from the model, through a digital loop (sampled,
//! held, encoder-quantised; docs/METHOD.md §12): the table on stdout, the
//! sweep over δ as CSV and PNG.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use nidapbc_core::family::AnyModel;
use nidapbc_core::robust::config::RobustConfig;
use nidapbc_core::robust::monte_carlo::{ControllerSummary, Evaluation, Margin, RobustReport};

use crate::args::matrix_from_text;

/// The flags of `nidapbc robust`.
#[derive(Clone, Debug, PartialEq, clap::Args)]
pub struct RobustArgs {
    /// The weights file (neural-ida-pbc JSON) to study.
    #[arg(long)]
    pub weights: PathBuf,
    /// The mismatch δ, a fraction in [0, 1): each draw scales every
    /// physical parameter by 1 + δξ, ξ uniform in [−1, 1].
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.2)]
    pub mismatch: f64,
    /// Draws of the plant (each run from every initial state of the check).
    #[arg(long, allow_negative_numbers = true, default_value_t = 200)]
    pub samples: usize,
    /// The seed of the draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The controller's sample rate, Hz (zero-order hold between samples).
    #[arg(long, allow_negative_numbers = true, default_value_t = 200.0)]
    pub rate_hz: f64,
    /// Encoder counts per revolution of every angle.
    #[arg(long, allow_negative_numbers = true, default_value_t = 4096)]
    pub encoder_cpr: u32,
    /// Exact angles: no encoder quantisation (velocities still by
    /// differences).
    #[arg(long)]
    pub exact_angles: bool,
    /// Resolution of a linear coordinate (a cart, the ball on the beam), m
    /// per count.
    #[arg(long, allow_negative_numbers = true, default_value_t = nidapbc_core::robust::config::DEFAULT_LINEAR_RESOLUTION_M)]
    pub linear_resolution: f64,
    /// The control computed at one sample reaches the plant at the next.
    #[arg(long)]
    pub delay: bool,
    /// The actuator's symmetric limit on every input, N·m (default: a plant
    /// file's `[check]` input_limit, else none).
    #[arg(long, allow_negative_numbers = true)]
    pub torque_limit: Option<f64>,
    /// Unmodelled damping D_extra added to the plant's, N·m·s: a number
    /// (times I), a diagonal list or rows.
    #[arg(long, allow_hyphen_values = true)]
    pub extra_damping: Option<String>,
    /// A fixed factor on one parameter, NAME=FACTOR (repeatable), applied
    /// before the draws: --factor m=1.1.
    #[arg(long = "factor")]
    pub factors: Vec<String>,
    /// A run succeeds if it ends within this distance of x* and stays.
    #[arg(long, allow_negative_numbers = true, default_value_t = nidapbc_core::check::verdict::FINAL_STATE_TOLERANCE)]
    pub tolerance: f64,
    /// The input's weight ρ in the cost ∫ ‖x − x*‖² + ρ ‖u − u*‖² dt.
    #[arg(long, allow_negative_numbers = true, default_value_t = nidapbc_core::robust::config::DEFAULT_RHO)]
    pub rho: f64,
    /// The horizon of every run, s (default: the solved check's).
    #[arg(long, allow_negative_numbers = true)]
    pub t_end: Option<f64>,
    /// Skip the robustness margin's bisection.
    #[arg(long)]
    pub no_margin: bool,
    /// Run every run to the horizon (no early stop once its outcome is
    /// settled; slower, for comparison).
    #[arg(long)]
    pub full_horizon: bool,
    /// Also the sweep over δ = 0, 10, …, 50 % (implied by --csv and --png).
    #[arg(long)]
    pub sweep: bool,
    /// The sweep table as CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// The sweep plot as PNG: success and median cost against δ.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Also print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The study's settings from the flags (checked by the core when it runs).
pub fn config_from_args(model: &AnyModel, args: &RobustArgs) -> Result<RobustConfig> {
    let mut config = model.robust_config();
    config.mismatch.delta = args.mismatch;
    config.samples = args.samples;
    config.seed = args.seed;
    config.digital.rate_hz = args.rate_hz;
    config.digital.encoder_cpr = (!args.exact_angles).then_some(args.encoder_cpr);
    config.digital.linear_resolution_m = args.linear_resolution;
    config.digital.delay = args.delay;
    if args.torque_limit.is_some() {
        config.mismatch.torque_limit = args.torque_limit;
    }
    if let Some(text) = &args.extra_damping {
        let n = model.state_dim() / 2;
        let d = matrix_from_text(text, n).map_err(|e| anyhow::anyhow!("--extra-damping: {e}"))?;
        config.mismatch.extra_damping = Some(d);
    }
    for text in &args.factors {
        let (name, value) = text
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--factor {text}: expected NAME=FACTOR"))?;
        let value: f64 = value
            .trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--factor {text}: {value} is not a number"))?;
        config
            .mismatch
            .factors
            .push((name.trim().to_owned(), value));
    }
    config.tolerance = args.tolerance;
    config.rho = args.rho;
    if let Some(t_end) = args.t_end {
        config.t_end_s = t_end;
    }
    config.margin = !args.no_margin;
    config.stop_early = !args.full_horizon;
    if args.sweep || args.csv.is_some() || args.png.is_some() {
        config.sweep = RobustConfig::standard_sweep();
    }
    config.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(config)
}

/// Refuses an output path whose folder does not exist.
fn check_parent(flag: &str, path: &Path) -> Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        bail!(
            "{flag}: cannot write {}: {} is not a directory",
            path.display(),
            parent.display()
        );
    }
    Ok(())
}

/// `nidapbc robust`: the study, its table on stdout, the sweep's files.
pub fn run(model: &AnyModel, args: &RobustArgs) -> Result<String> {
    let config = config_from_args(model, args)?;
    if let Some(path) = &args.csv {
        check_parent("--csv", path)?;
    }
    if let Some(path) = &args.png {
        check_parent("--png", path)?;
    }
    let start = web_time::Instant::now();
    let report = model.robust(config).map_err(|e| anyhow::anyhow!("{e}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let mut text = report_text(&model.title(), &report);
    text.push_str(&format!(
        "\n{} runs ({} controller samples) simulated in {seconds:.1} s",
        report.runs_simulated, report.samples_simulated
    ));
    if let Some(path) = &args.csv {
        std::fs::write(path, sweep_csv(&report))
            .with_context(|| format!("cannot write {}", path.display()))?;
        text.push_str(&format!("\n{}", path.display()));
    }
    if let Some(path) = &args.png {
        crate::figures::robust::write_sweep_png(&report, &model.title(), path)?;
        text.push_str(&format!("\n{}", path.display()));
    }
    if args.json {
        text.push('\n');
        text.push_str(&serde_json::to_string(&report)?);
    }
    Ok(text)
}

/// A fraction as a percentage for the table.
fn percent(v: f64) -> String {
    if v == 0.0 {
        "0 %".into()
    } else if v < 0.01 {
        format!("{:.2} %", 100.0 * v)
    } else {
        format!("{:.1} %", 100.0 * v)
    }
}

/// A margin in words.
pub fn margin_text(margin: &Margin) -> String {
    match margin.failed_at {
        None => format!(
            "≥ {} (every draw succeeds up to the bound)",
            percent(margin.delta)
        ),
        Some(0.0) => "0 % (fails on the nominal plant)".into(),
        Some(hi) => format!(
            "{} (a draw fails at {})",
            delta_percent(margin.delta),
            delta_percent(hi)
        ),
    }
}

/// A small δ with three significant digits, as a percentage.
fn delta_percent(v: f64) -> String {
    let p = 100.0 * v;
    let decimals = if p >= 10.0 {
        1
    } else if p >= 1.0 {
        2
    } else if p >= 0.1 {
        3
    } else {
        4
    };
    format!("{p:.decimals$} %")
}

fn number(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "∞".into()
    }
}

fn summary_row(s: &ControllerSummary, margin: Option<&Margin>) -> String {
    format!(
        "{:<9} {:>8} {:>9} {:>11} {:>11} {:>9} {:>11}  {}",
        s.controller.name(),
        percent(s.success_fraction()),
        format!("{}/{}", s.draws_succeeded, s.draws),
        number(s.cost_median),
        number(s.cost_p90),
        number(s.peak_input),
        format!("{:.2e}", s.final_error_median),
        margin.map_or("—".into(), margin_text)
    )
}

/// The report as the terminal shows it.
pub fn report_text(title: &str, report: &RobustReport) -> String {
    let c = &report.config;
    let names: Vec<&str> = report.params.iter().map(|(n, _)| n.as_str()).collect();
    let encoder = match c.digital.encoder_cpr {
        Some(cpr) => format!(
            "encoders {cpr} counts/rev ({:.2e} rad per count; lengths {:.1e} m)",
            std::f64::consts::TAU / f64::from(cpr),
            c.digital.linear_resolution_m
        ),
        None => "exact angles".into(),
    };
    let period_ms = 1000.0 / c.digital.rate_hz;
    let mut lines = vec![
        format!(
            "Robustness of the {title} controller (docs/METHOD.md §12): {} draws × {} initial states, δ = {}",
            c.samples,
            report.initial_states.len(),
            percent(c.mismatch.delta)
        ),
        format!(
            "  real plant: {} each × (1 + δξ), ξ uniform in [−1, 1] (seed {}){}; {}; {}",
            names.join(", "),
            c.seed,
            if c.mismatch.factors.is_empty() {
                String::new()
            } else {
                format!(
                    ", fixed factors {}",
                    c.mismatch
                        .factors
                        .iter()
                        .map(|(n, f)| format!("{n} × {f}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            },
            c.mismatch
                .extra_damping
                .as_ref()
                .map_or("no extra damping".into(), |d| format!(
                    "extra damping {:?}",
                    d.row_iter().map(|r| r.iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>()
                )),
            c.mismatch
                .torque_limit
                .map_or("no input limit".into(), |l| format!("|u| ≤ {l}"))
        ),
        format!(
            "  digital loop: {} Hz zero-order hold ({} RK4 step(s) of {:.3} ms per sample), {encoder}, velocities by backward differences, {}",
            c.digital.rate_hz,
            report.substeps,
            period_ms / report.substeps as f64,
            if c.digital.delay { "one-sample delay" } else { "no delay" }
        ),
        format!(
            "  success: within {:.0e} of x* from some sample to the end of {:.0} s{}; cost Σ T_s (‖x − x*‖² + {} ‖u − u*‖²)",
            c.tolerance,
            c.t_end_s,
            if c.stop_early { " (a run ends once that is settled)" } else { " (every run to the end)" },
            c.rho
        ),
        String::new(),
        format!(
            "{:<9} {:>8} {:>9} {:>11} {:>11} {:>9} {:>11}  margin (every draw succeeds)",
            "", "success", "draws ok", "cost med", "cost p90", "peak |u|", "|x(T)−x*|"
        ),
        summary_row(&report.at.neural, report.neural_margin.as_ref()),
        summary_row(&report.at.baseline, report.baseline_margin.as_ref()),
    ];
    if !report.sweep.is_empty() {
        lines.push(String::new());
        lines.push(format!(
            "{:>6} {:>9} {:>9} {:>11} {:>11} {:>11} {:>11}",
            "δ", "neural ok", "base ok", "neural med", "base med", "neural p90", "base p90"
        ));
        for e in &report.sweep {
            lines.push(format!(
                "{:>6} {:>9} {:>9} {:>11} {:>11} {:>11} {:>11}",
                percent(e.delta),
                percent(e.neural.success_fraction()),
                percent(e.baseline.success_fraction()),
                number(e.neural.cost_median),
                number(e.baseline.cost_median),
                number(e.neural.cost_p90),
                number(e.baseline.cost_p90)
            ));
        }
    }
    lines.push(
        "  the margin is sampled: every one of these draws succeeds, not every plant within ±δ (docs/METHOD.md §12)".into(),
    );
    lines.join("\n")
}

/// The sweep as CSV: one row per δ and controller.
pub fn sweep_csv(report: &RobustReport) -> String {
    let mut csv = String::from(
        "delta,controller,runs,success_fraction,draws_succeeded,draws,cost_median,cost_p90,peak_input,final_error_median,blew_up\n",
    );
    let rows = |e: &Evaluation| [e.neural.clone(), e.baseline.clone()];
    for e in &report.sweep {
        for s in rows(e) {
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{}\n",
                e.delta,
                s.controller.name(),
                s.runs,
                s.success_fraction(),
                s.draws_succeeded,
                s.draws,
                s.cost_median,
                s.cost_p90,
                s.peak_input,
                s.final_error_median,
                s.blew_up
            ));
        }
    }
    csv
}

/// The draws of the margin `nidapbc check` prints (a fast setting).
pub const CHECK_MARGIN_SAMPLES: usize = 50;

/// The line `nidapbc check` prints after its verdict: both margins at the
/// study's defaults with fewer draws; not part of the verdict.
pub fn check_margin_line(model: &AnyModel) -> String {
    let mut config = model.robust_config();
    config.samples = CHECK_MARGIN_SAMPLES;
    let setting = format!(
        "{CHECK_MARGIN_SAMPLES} draws × {} states, {} Hz, {} counts/rev",
        model.initial_states().len(),
        config.digital.rate_hz,
        config.digital.encoder_cpr.unwrap_or(0)
    );
    match model.robust_margins(config) {
        Ok((neural, baseline, _)) => format!(
            "     robustness margin (every draw succeeds; a fast setting: {setting}; not part of the verdict; nidapbc robust for the study): neural {}, baseline {}",
            margin_text(&neural),
            margin_text(&baseline)
        ),
        Err(e) => format!("     robustness margin: not computed ({e})"),
    }
}
