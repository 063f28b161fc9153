//! The `nidapbc bench` table: runs the core's measuring functions
//! (`nidapbc_core::bench`) on one thread and on every core, and prints the
//! rows with the share of the CPU's FMA peak, read from `/proc/cpuinfo`.

use nidapbc_core::bench::{
    closed_loop_benchmark, control_benchmark, default_model, forward_benchmark,
    gauss_newton_benchmark, law_benchmark, plant_benchmark, solve_benchmark, step_benchmark,
    BenchKind, BenchRow, SOLVE_CAP_S,
};
use nidapbc_core::export::{c_export, sample_states, CExportOptions, Precision};
use nidapbc_core::family::AnyModel;

use crate::export_c::{build_harness, compiler, MEASURE_SEED, SMALL_FLAGS, STRICT_FLAGS};
use nidapbc_core::plant::System;
use nidapbc_core::solve::CheckCadence;
use nidapbc_core::train::config::Optimizer;
use serde::Serialize;

/// A double-precision FMA peak and how it was derived.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PeakEstimate {
    pub model: String,
    pub clock_ghz: f64,
    /// Double-precision flops per cycle per core (FMA = 2).
    pub flops_per_cycle: f64,
    pub cores: usize,
    pub reasoning: String,
}

impl PeakEstimate {
    pub fn per_core_gflops(&self) -> f64 {
        self.clock_ghz * self.flops_per_cycle
    }
    pub fn all_cores_gflops(&self) -> f64 {
        self.per_core_gflops() * self.cores as f64
    }
}

/// Derives the FMA peak from the text of `/proc/cpuinfo` (see the module
/// documentation); `None` if the text names no clock.
pub fn peak_from_cpuinfo(cpuinfo: &str) -> Option<PeakEstimate> {
    let field = |name: &str| {
        cpuinfo.lines().find_map(|line| {
            let (key, value) = line.split_once(':')?;
            (key.trim() == name).then(|| value.trim().to_string())
        })
    };
    let mhz: f64 = field("cpu MHz")?.parse().ok()?;
    let vendor = field("vendor_id").unwrap_or_default();
    let family: u32 = field("cpu family")
        .and_then(|f| f.parse().ok())
        .unwrap_or(0);
    let model = field("model name").unwrap_or_else(|| "unknown CPU".into());
    let flags = field("flags").unwrap_or_default();
    let has = |flag: &str| flags.split_whitespace().any(|f| f == flag);
    let cores = cpuinfo
        .lines()
        .filter(|l| l.split(':').next().map(str::trim) == Some("processor"))
        .count()
        .max(1);
    let (flops_per_cycle, why) = if vendor == "AuthenticAMD" && family >= 0x1a {
        (32.0, "AMD family 1Ah (Zen 5): two 512-bit FMA pipes, 2×8×2")
    } else if vendor == "AuthenticAMD" && family >= 0x17 && has("avx2") && has("fma") {
        (
            16.0,
            if has("avx512f") {
                "AMD family 19h with AVX-512 (Zen 4): AVX-512 runs on two 256-bit FMA pipes, 2×4×2"
            } else {
                "AMD Zen 2/3: two 256-bit FMA pipes, 2×4×2"
            },
        )
    } else if has("avx512f") && has("fma") {
        (32.0, "AVX-512 with two 512-bit FMA units assumed, 2×8×2")
    } else if has("avx2") && has("fma") {
        (16.0, "AVX2+FMA, two 256-bit FMA units, 2×4×2")
    } else if has("avx") {
        (
            8.0,
            "AVX without FMA: one 256-bit add and one multiply per cycle",
        )
    } else {
        (4.0, "SSE2: one 128-bit add and one multiply per cycle")
    };
    Some(PeakEstimate {
        model,
        clock_ghz: mhz / 1e3,
        flops_per_cycle,
        cores,
        reasoning: format!("{why} flops/cycle at the reported {mhz:.0} MHz"),
    })
}

/// Repeats that fill about `budget_s` given one timed sample, within limits.
fn repeats_for(sample_s: f64, budget_s: f64) -> usize {
    let estimate = budget_s / sample_s.max(1e-7);
    estimate.clamp(7.0, 400.0) as usize
}

/// What `nidapbc bench` runs.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchOptions {
    /// One JSON object per row on stdout as well.
    pub json: bool,
    /// Shorter timing budgets; no solve rows.
    pub quick: bool,
    /// Only the solve rows.
    pub solve_only: bool,
    /// Seeds of the solve rows.
    pub seeds: Vec<u64>,
    /// Optimisers of the solve rows, side by side.
    pub optimizers: Vec<Optimizer>,
    /// Systems of the solve rows (both paper cases of each).
    pub systems: Vec<System>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            json: false,
            quick: false,
            solve_only: false,
            seeds: vec![0],
            optimizers: Optimizer::ALL.to_vec(),
            systems: vec![System::pendulum(), System::double_pendulum()],
        }
    }
}

/// Runs the benchmarks and prints the table (and one JSON object per row
/// on stdout if `json`).
pub fn run(options: &BenchOptions) {
    let json = options.json;
    let quick = options.quick;
    let peak = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| peak_from_cpuinfo(&text));
    match &peak {
        Some(p) => {
            println!(
                "# CPU: {} × {}; assumed double-precision FMA peak {:.1} GFLOP/s per core ({:.1} for all {} cores): {}",
                p.cores,
                p.model,
                p.per_core_gflops(),
                p.all_cores_gflops(),
                p.cores,
                p.reasoning
            );
        }
        None => println!("# CPU: peak unknown (no /proc/cpuinfo); % of peak not shown"),
    }
    println!("# f64 throughout; % of peak is of the cores a row used (its `threads`)");
    println!(
        "# flop counts: GEMMs of every channel forward and backward + tanh-channel work + Adam (see src/bench.rs)"
    );
    let mut rows = Vec::new();
    let emit = |row: BenchRow, rows: &mut Vec<BenchRow>| {
        print_row(&row, peak.as_ref());
        if json {
            println!("{}", row.to_json_line());
        }
        rows.push(row);
    };
    print_header();
    if !options.solve_only {
        micro_benchmarks(quick, &mut |row| emit(row, &mut rows));
        for system in [System::pendulum(), System::double_pendulum()] {
            if let Some(ratio) = step_ratio(&rows, system.name()) {
                println!(
                    "# {}: step time at N = 4096 is {ratio:.2}× that at N = 1024 (linear: 4×)",
                    system.name()
                );
            }
        }
    }
    if quick && !options.solve_only {
        return;
    }
    let cadence = CheckCadence::default();
    println!(
        "# time to a working controller (the solved check, docs/METHOD.md §7): training seconds, checks excluded; a check whenever the phase's steps grew {:.0} % (≥ {} iteration, ≥ {} Adam steps; none in Gauss–Newton's Adam warm-up); cap {SOLVE_CAP_S:.0} s; peak = the process's resident high-water mark during the row",
        (cadence.growth - 1.0) * 100.0,
        cadence.min_steps,
        cadence.min_adam_steps
    );
    for system in &options.systems {
        for j1 in [-0.5, 1.0] {
            for &seed in &options.seeds {
                let mut times = Vec::new();
                for &optimizer in &options.optimizers {
                    reset_peak_memory();
                    let mut row = solve_benchmark(system, j1, optimizer, seed, SOLVE_CAP_S);
                    row.megabytes = peak_memory_mb();
                    times.push((optimizer, row.seconds, row.passed == Some(true)));
                    emit(row, &mut rows);
                }
                print_ratio(&times);
            }
        }
    }
}

/// The step, forward, control and Gauss–Newton part rows.
fn micro_benchmarks(quick: bool, emit: &mut dyn FnMut(BenchRow)) {
    let budget_s = if quick { 0.6 } else { 2.0 };
    let systems = [System::pendulum(), System::double_pendulum()];
    // A plant beyond the paper's two (n = 3), for the training, control,
    // closed-loop and plant rows.
    let files: Vec<System> = ["triple_pendulum"]
        .into_iter()
        .filter_map(nidapbc_core::plant_file::shipped)
        .filter_map(|plant| System::from_file(plant).ok())
        .collect();
    let sizes = [256, 1024, 4096];
    for system in &systems {
        for &points in &sizes {
            for threads in thread_counts() {
                let row = on_threads(threads, || {
                    let probe = step_benchmark(system, points, 1);
                    let repeats = repeats_for(probe.ms_per_step.unwrap_or(1.0) * 1e-3, budget_s);
                    step_benchmark(system, points, repeats)
                });
                emit(row);
            }
        }
    }
    // The training step of the other files, at the default 1,024 points.
    for system in &files {
        for threads in thread_counts() {
            let row = on_threads(threads, || {
                let probe = step_benchmark(system, 1024, 1);
                let repeats = repeats_for(probe.ms_per_step.unwrap_or(1.0) * 1e-3, budget_s);
                step_benchmark(system, 1024, repeats)
            });
            emit(row);
        }
    }
    for system in &systems {
        for &points in &sizes {
            let probe = forward_benchmark(system, points, 1);
            let repeats = repeats_for(probe.ms_per_step.unwrap_or(1.0) * 1e-3, budget_s);
            emit(forward_benchmark(system, points, repeats));
        }
    }
    for system in systems.iter().chain(&files) {
        let probe = control_benchmark(system, 10);
        let repeats = repeats_for(probe.ms_per_step.unwrap_or(1.0) * 1e-3, budget_s / 2.0);
        emit(control_benchmark(system, repeats));
    }
    for system in systems.iter().chain(&files) {
        for row in closed_loop_benchmark(system, 64, if quick { 20 } else { 60 }) {
            emit(row);
        }
    }
    for system in systems.iter().chain(&files) {
        for row in plant_benchmark(system, if quick { 2_000 } else { 20_000 }) {
            emit(row);
        }
    }
    for system in &systems {
        for row in gauss_newton_benchmark(system, if quick { 2 } else { 5 }) {
            emit(row);
        }
    }
    for system in &systems {
        law_rows(system, quick, emit);
    }
}

/// `u(x)` per call: the Rust evaluator, then the exported C controller
/// (f64 and f32, built at -O2 with the system's C compiler, timed by the
/// export harness over the same states) with its -Os code size. Without
/// a C compiler the C rows are skipped with a note.
fn law_rows(system: &System, quick: bool, emit: &mut dyn FnMut(BenchRow)) {
    let model = AnyModel::Full(Box::new(default_model(system)));
    let states = sample_states(&model, 1_000, MEASURE_SEED);
    emit(law_benchmark(system, &states, if quick { 5 } else { 21 }));
    for precision in [Precision::F64, Precision::F32] {
        match c_law_row(system, &model, &states, precision, quick) {
            Ok(row) => emit(row),
            Err(e) => eprintln!("C controller rows skipped: {e:#}"),
        }
    }
}

fn c_law_row(
    system: &System,
    model: &AnyModel,
    states: &[Vec<f64>],
    precision: Precision,
    quick: bool,
) -> anyhow::Result<BenchRow> {
    let export = c_export(
        model,
        &CExportOptions {
            precision,
            generator: "nidapbc bench".into(),
            weights_file: Vec::new(),
            input_limit: None,
            f32_error: None,
        },
    )?;
    let dir = std::env::temp_dir().join(format!(
        "nidapbc-bench-c-{}-{}-{}",
        std::process::id(),
        system.name(),
        precision.name()
    ));
    let result = time_c(&dir, &export, states, if quick { 20 } else { 100 });
    std::fs::remove_dir_all(&dir).ok();
    let (ns_per_call, code_bytes, passes) = result?;
    let mut row =
        BenchRow::new(BenchKind::Law, system).with_timing(ns_per_call * 1e-9, 1, 0.0, passes);
    row.case = Some(format!("C {} u(x) -O2", precision.name()));
    row.code_bytes = Some(code_bytes);
    Ok(row)
}

/// ns per call over `passes` passes, and the -Os object's text + data.
fn time_c(
    dir: &std::path::Path,
    export: &nidapbc_core::export::CExport,
    states: &[Vec<f64>],
    passes: usize,
) -> anyhow::Result<(f64, usize, usize)> {
    use std::io::Write;
    let binary = build_harness(dir, export, &STRICT_FLAGS)?;
    let mut child = std::process::Command::new(&binary)
        .args(["bench", &passes.to_string()])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()?;
    let text: String = states
        .iter()
        .map(|x| {
            let items: Vec<String> = x.iter().map(|v| format!("{v:?}")).collect();
            items.join(",") + "\n"
        })
        .collect();
    child
        .stdin
        .take()
        .ok_or_else(|| anyhow::anyhow!("harness stdin"))?
        .write_all(text.as_bytes())?;
    let output = child.wait_with_output()?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let ns: f64 = stdout
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| anyhow::anyhow!("harness bench printed '{stdout}'"))?;
    Ok((ns, object_size(dir)?, passes))
}

/// `size` of controller.c compiled alone at -Os: text + data bytes.
fn object_size(dir: &std::path::Path) -> anyhow::Result<usize> {
    let object = dir.join("controller.o");
    let compiled = std::process::Command::new(compiler())
        .args(SMALL_FLAGS)
        .arg("-c")
        .arg(dir.join("controller.c"))
        .arg("-o")
        .arg(&object)
        .status()?;
    anyhow::ensure!(compiled.success(), "-Os build failed");
    let output = std::process::Command::new("size").arg(&object).output()?;
    let text = String::from_utf8_lossy(&output.stdout);
    // Berkeley format: "text data bss dec hex filename", then the numbers.
    let numbers: Vec<usize> = text
        .lines()
        .nth(1)
        .unwrap_or("")
        .split_whitespace()
        .take(2)
        .filter_map(|v| v.parse().ok())
        .collect();
    anyhow::ensure!(numbers.len() == 2, "size printed '{text}'");
    Ok(numbers[0] + numbers[1])
}

/// The Gauss–Newton time against the others' of one case and seed.
fn print_ratio(times: &[(Optimizer, Option<f64>, bool)]) {
    let gn = times
        .iter()
        .find(|(o, _, passed)| *o == Optimizer::GaussNewton && *passed);
    let lbfgs = times
        .iter()
        .find(|(o, _, passed)| *o == Optimizer::AdamLbfgs && *passed);
    if let (Some((_, Some(gn), _)), Some((_, Some(lbfgs), _))) = (gn, lbfgs) {
        println!(
            "#   Gauss-Newton {gn:.2} s vs Adam+L-BFGS {lbfgs:.2} s: {:.1}× faster",
            lbfgs / gn.max(1e-9)
        );
    }
}

/// Resets the process's resident high-water mark (Linux; elsewhere a no-op).
fn reset_peak_memory() {
    let _ignored: std::io::Result<()> = std::fs::write("/proc/self/clear_refs", "5");
}

/// The process's resident high-water mark, MB (Linux `VmHWM`).
fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1e3)
}

/// Thread counts the step rows are measured at: one, and every core.
fn thread_counts() -> Vec<usize> {
    #[cfg(not(target_arch = "wasm32"))]
    {
        let all = rayon::current_num_threads();
        if all > 1 {
            return vec![1, all];
        }
    }
    vec![1]
}

/// Runs `body` on a pool of `threads` threads and labels its row so.
fn on_threads(threads: usize, body: impl FnOnce() -> BenchRow + Send) -> BenchRow {
    #[cfg(not(target_arch = "wasm32"))]
    let mut row = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(body),
        Err(_) => body(),
    };
    #[cfg(target_arch = "wasm32")]
    let mut row = body();
    row.threads = Some(threads);
    row
}

fn step_ratio(rows: &[BenchRow], system: &str) -> Option<f64> {
    let threads = thread_counts().last().copied();
    let ms = |points: usize| {
        rows.iter()
            .find(|r| {
                r.bench == BenchKind::Step
                    && r.system == system
                    && r.points == Some(points)
                    && r.threads == threads
            })
            .and_then(|r| r.ms_per_step)
    };
    Some(ms(4096)? / ms(1024)?)
}

fn print_header() {
    println!(
        "{:<8} {:<22} {:<18} {:>6} {:>7} {:>10} {:>9} {:>9} {:>8} {:>7} {:>8}",
        "bench",
        "system",
        "case",
        "N",
        "threads",
        "ms/step",
        "µs/point",
        "flop/pt",
        "GFLOP/s",
        "%peak",
        "repeats"
    );
}

fn print_row(row: &BenchRow, peak: Option<&PeakEstimate>) {
    let opt = |v: Option<f64>, width: usize, decimals: usize| match v {
        Some(v) => format!("{v:>width$.decimals$}"),
        None => format!("{:>width$}", "-"),
    };
    if row.bench == BenchKind::Solve {
        println!(
            "{:<8} {:<16} {:<15} {:>6} {:<12} seed {} : {} s training ({} s wall with checks), {} steps, peak {} MB: {}",
            "solve",
            row.system,
            row.case.as_deref().unwrap_or("-"),
            row.points.map_or("-".into(), |p| p.to_string()),
            row.optimizer.as_deref().unwrap_or("-"),
            row.seed.map_or("-".into(), |s| s.to_string()),
            opt(row.seconds, 0, 2).trim(),
            opt(row.wall_seconds, 0, 1).trim(),
            row.steps.map_or("-".into(), |s| s.to_string()),
            opt(row.megabytes, 0, 0).trim(),
            if row.passed == Some(true) {
                "solved check PASSED"
            } else {
                "NOT reached within the cap"
            }
        );
        return;
    }
    if row.bench == BenchKind::GaussNewton {
        println!(
            "{:<8} {:<16} {:<15} {:>6} {:>7} {} ms  ({} rows × {} weights, {} MB)",
            "gn",
            row.system,
            row.case.as_deref().unwrap_or("-"),
            row.points.map_or("-".into(), |p| p.to_string()),
            rayon::current_num_threads(),
            opt(row.ms_per_step, 10, 1),
            row.rows.map_or("-".into(), |r| r.to_string()),
            row.params.map_or("-".into(), |p| p.to_string()),
            opt(row.megabytes, 0, 1).trim(),
        );
        return;
    }
    let kind = match row.bench {
        BenchKind::Step => "step",
        BenchKind::Forward => "forward",
        BenchKind::Control => "control",
        BenchKind::Solve => "solve",
        BenchKind::GaussNewton => "gn",
        BenchKind::ClosedLoop => "sim",
        BenchKind::Plant => "plant",
        BenchKind::Law => "law",
    };
    let percent = match (row.gflops, peak) {
        (Some(g), Some(p)) => {
            Some(100.0 * g / (p.per_core_gflops() * row.threads.unwrap_or(1) as f64))
        }
        _ => None,
    };
    let case = match (row.bench, row.case.as_deref()) {
        (BenchKind::Control, _) => "u(x)+RK4 step",
        (BenchKind::ClosedLoop | BenchKind::Plant | BenchKind::Law, Some(case)) => case,
        _ => "-",
    };
    let size = row.code_bytes.map_or(String::new(), |b| {
        format!("  ({b} bytes of code and data at -Os)")
    });
    println!(
        "{:<8} {:<22} {:<18} {:>6} {:>7} {} {} {} {} {} {:>8}{size}",
        kind,
        row.system,
        case,
        row.points.map_or("-".into(), |p| p.to_string()),
        row.threads.map_or("-".into(), |t| t.to_string()),
        opt(row.ms_per_step, 10, 4),
        opt(row.us_per_point, 9, 3),
        opt(row.flops_per_point, 9, 0),
        opt(row.gflops, 8, 2),
        percent.map_or(format!("{:>7}", "-"), |p| format!("{p:>6.1}%")),
        row.repeats.map_or("-".into(), |r| r.to_string()),
    );
}
