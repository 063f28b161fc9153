//! `nidapbc export --lang c`: the core's generated controller written to
//! `controller.c` and `controller.h`; for `--precision f32`, its error
//! against the f64 code measured with the C compiler and stated in its
//! header. Also what the tests and the bench use to compile and run a
//! generated controller (the core's harness around it).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{bail, Context, Result};

use nidapbc_core::export::{
    c_export, c_harness, sample_states, CExport, CExportOptions, Precision,
};
use nidapbc_core::family::AnyModel;

/// The flags every build of a generated controller must pass.
pub const STRICT_FLAGS: [&str; 5] = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"];
/// The small-size build (`-Os`, asserts off).
pub const SMALL_FLAGS: [&str; 6] = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-DNDEBUG", "-Os"];

/// The C compiler: `$CC`, else `cc`.
pub fn compiler() -> String {
    std::env::var("CC").unwrap_or_else(|_| "cc".into())
}

/// One state's line from the harness.
#[derive(Clone, Debug, PartialEq)]
pub struct HarnessLine {
    pub status: i32,
    pub h_d: f64,
    pub u: Vec<f64>,
}

/// Writes `export` as `dir/controller.{c,h}`, compiles it with the harness
/// and `flags`, and returns the harness binary.
pub fn build_harness(dir: &Path, export: &CExport, flags: &[&str]) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(dir.join("controller.c"), &export.source)?;
    std::fs::write(dir.join("controller.h"), &export.header)?;
    std::fs::write(dir.join("harness.c"), c_harness())?;
    let binary = dir.join("harness");
    let output = Command::new(compiler())
        .args(flags)
        .arg("-I")
        .arg(dir)
        .arg(dir.join("harness.c"))
        .arg(dir.join("controller.c"))
        .arg("-o")
        .arg(&binary)
        .arg("-lm")
        .output()
        .with_context(|| format!("cannot run the C compiler `{}`", compiler()))?;
    if !output.status.success() {
        bail!(
            "{} {} failed:\n{}",
            compiler(),
            flags.join(" "),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    Ok(binary)
}

fn states_text(states: &[Vec<f64>]) -> String {
    let mut text = String::new();
    for x in states {
        let items: Vec<String> = x.iter().map(|v| format!("{v:?}")).collect();
        text.push_str(&items.join(","));
        text.push('\n');
    }
    text
}

/// Runs the harness over `states`.
pub fn run_harness(binary: &Path, states: &[Vec<f64>]) -> Result<Vec<HarnessLine>> {
    let mut child = Command::new(binary)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot run {}", binary.display()))?;
    let input = states_text(states);
    let mut stdin = child.stdin.take().context("harness stdin")?;
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let output = child.wait_with_output()?;
    writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    if !output.status.success() {
        bail!("{} exited with {}", binary.display(), output.status);
    }
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(parse_line)
        .collect()
}

/// Parses `status,h_d,u1,…`.
pub fn parse_line(line: &str) -> Result<HarnessLine> {
    let mut items = line.split(',');
    let status = items
        .next()
        .and_then(|s| s.trim().parse().ok())
        .with_context(|| format!("bad harness line '{line}'"))?;
    let values = items
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<Vec<f64>, _>>()
        .with_context(|| format!("bad harness line '{line}'"))?;
    let Some((h_d, u)) = values.split_first() else {
        bail!("bad harness line '{line}'");
    };
    Ok(HarnessLine {
        status,
        h_d: *h_d,
        u: u.to_vec(),
    })
}

/// The states the f32 error is measured at (and the tests compare at).
pub const MEASURE_STATES: usize = 1_000;
pub const MEASURE_SEED: u64 = 1;

/// Worst `|Δu|` and `|ΔH_d|` of `test` against `reference`, and the
/// largest `|u|`, `|H_d|` of the reference (the scales they are stated
/// against).
pub fn worst_errors(reference: &[HarnessLine], test: &[HarnessLine]) -> [f64; 4] {
    let mut out = [0.0_f64; 4];
    for (r, t) in reference.iter().zip(test) {
        for (a, b) in r.u.iter().zip(&t.u) {
            out[0] = out[0].max((a - b).abs());
            out[2] = out[2].max(a.abs());
        }
        out[1] = out[1].max((r.h_d - t.h_d).abs());
        out[3] = out[3].max(r.h_d.abs());
    }
    out
}

/// The f32 code's error against the f64 code, measured, in words.
fn measure_f32(model: &AnyModel, options: &CExportOptions) -> Result<String> {
    let dir = std::env::temp_dir().join(format!("nidapbc-export-{}", std::process::id()));
    let reference = c_export(model, options)?;
    let single = c_export(
        model,
        &CExportOptions {
            precision: Precision::F32,
            ..options.clone()
        },
    )?;
    let states = sample_states(model, MEASURE_STATES, MEASURE_SEED);
    let run = |name: &str, export: &CExport| -> Result<Vec<HarnessLine>> {
        let binary = build_harness(&dir.join(name), export, &STRICT_FLAGS)?;
        run_harness(&binary, &states)
    };
    let result = run("f64", &reference).and_then(|r| Ok((r, run("f32", &single)?)));
    std::fs::remove_dir_all(&dir).ok();
    let (reference, single) = result?;
    let [du, dh, u_max, h_max] = worst_errors(&reference, &single);
    Ok(format!(
        "worst error against the f64 code at {MEASURE_STATES} states of the design's domain (seed {MEASURE_SEED}):\n *           |du| = {du:.2e} ({:.2e} of max |u| = {u_max:.3}), |dH_d| = {dh:.2e} ({:.2e} of max |H_d| = {h_max:.3})",
        du / u_max.max(f64::MIN_POSITIVE),
        dh / h_max.max(f64::MIN_POSITIVE),
    ))
}

/// `nidapbc export --lang c`: writes `out` and the header beside it (the
/// same name with `.h`).
pub fn export_command(
    model: &AnyModel,
    weights_bytes: Vec<u8>,
    precision: Precision,
    input_limit: Option<f64>,
    out: &Path,
) -> Result<()> {
    if input_limit.is_some_and(|l| !(l.is_finite() && l > 0.0)) {
        bail!("--input-limit must be a positive number");
    }
    let mut options = CExportOptions {
        precision: Precision::F64,
        generator: format!("nidapbc {}", env!("CARGO_PKG_VERSION")),
        weights_file: weights_bytes,
        input_limit,
        f32_error: None,
    };
    if precision == Precision::F32 {
        options.f32_error = Some(match measure_f32(model, &options) {
            Ok(statement) => statement,
            Err(e) => {
                eprintln!("warning: the f32 error was not measured: {e:#}");
                format!("error against the f64 code not measured ({e})")
            }
        });
        options.precision = Precision::F32;
    }
    let export = c_export(model, &options)?;
    let header = out.with_extension("h");
    if header == out {
        bail!("--out must name the .c file (the header is written beside it as .h)");
    }
    std::fs::write(out, &export.source)
        .with_context(|| format!("cannot write {}", out.display()))?;
    std::fs::write(&header, &export.header)
        .with_context(|| format!("cannot write {}", header.display()))?;
    eprintln!(
        "wrote {} ({} bytes) and {} ({})",
        out.display(),
        export.source.len(),
        header.display(),
        precision.name()
    );
    Ok(())
}
