//! Hostile command lines (issue 16): absurd sizes, non-finite or negative
//! numbers, wrong shapes, unwritable and missing paths. Each must end in a
//! clear error: exit status 1 or 2 (never a signal or an allocation
//! abort), a message on stderr naming what is wrong, within a time bound.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TIME_BOUND: Duration = Duration::from_secs(20);

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nidapbc-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Runs `nidapbc args…`, killing it after [`TIME_BOUND`]; returns the exit
/// code (`None` for a signal), stderr, and whether it was killed.
fn run(args: &[String]) -> (Option<i32>, String, bool) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nidapbc"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn nidapbc");
    let mut stderr = child.stderr.take().expect("stderr pipe");
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _: std::io::Result<usize> = stderr.read_to_string(&mut text);
        text
    });
    let start = Instant::now();
    let (status, killed) = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break (status, false);
        }
        if start.elapsed() > TIME_BOUND {
            let _: std::io::Result<()> = child.kill();
            break (child.wait().expect("wait after kill"), true);
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code(), reader.join().unwrap_or_default(), killed)
}

/// A small valid weights file to feed `simulate` hostile numbers.
fn small_weights(dir: &Path) -> PathBuf {
    let out = dir.join("small.json");
    let args: Vec<String> = [
        "train",
        "--points",
        "32",
        "--hidden",
        "4",
        "--max-steps",
        "2",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect();
    let (code, stderr, _) = run(&args);
    assert_eq!(code, Some(0), "training the small file failed: {stderr}");
    out
}

/// The paths the table needs: a good weights file, one whose step counts
/// overflow, and outputs in a temp folder.
struct Paths {
    dir: String,
    weights: String,
    overflowing: String,
    out: String,
    csv: String,
}

fn paths() -> Paths {
    let dir = temp_dir();
    let weights = small_weights(&dir);
    // A weights file whose step counts overflow a u64 when added.
    let text = std::fs::read_to_string(&weights).expect("read small file");
    let mut doc: serde_json::Value = serde_json::from_str(&text).expect("json");
    doc["training"]["adam_steps"] = 200.into();
    doc["training"]["lbfgs_iterations"] = u64::MAX.into();
    doc["training"]["steps"] = 200.into();
    let overflowing = dir.join("overflow.json");
    std::fs::write(&overflowing, doc.to_string()).expect("write");
    Paths {
        dir: dir.display().to_string(),
        weights: weights.display().to_string(),
        overflowing: overflowing.display().to_string(),
        out: dir.join("out.json").display().to_string(),
        csv: dir.join("out.csv").display().to_string(),
    }
}

fn strings(items: &[&str]) -> Vec<String> {
    items.iter().map(|s| s.to_string()).collect()
}

/// `train` with a small step cap (should a line wrongly start training).
fn train(p: &Paths, extra: &[&str]) -> Vec<String> {
    let mut v = strings(&["train"]);
    v.extend(strings(extra));
    v.extend(strings(&["--max-steps", "2"]));
    if !extra.contains(&"--out") {
        v.extend(["--out".into(), p.out.clone()]);
    }
    v
}

fn simulate(p: &Paths, extra: &[&str]) -> Vec<String> {
    let mut v = vec!["simulate".into(), "--weights".into(), p.weights.clone()];
    v.extend(strings(extra));
    if !extra.contains(&"--out") {
        v.extend(["--out".into(), p.csv.clone()]);
    }
    v
}

/// Each hostile command line and a word its error message must contain.
fn table(p: &Paths) -> Vec<(Vec<String>, &'static str)> {
    vec![
        (train(p, &["--points", "1000000000"]), "--points"),
        (train(p, &["--points", "0"]), "--points"),
        (train(p, &["--points", "-5"]), "--points"),
        (train(p, &["--hidden", "100000,100000,100000"]), "--hidden"),
        (
            train(p, &["--hidden", "20,20,20,20,20,20,20,20,20,20"]),
            "--hidden",
        ),
        (train(p, &["--hidden", "0"]), "--hidden"),
        (
            train(p, &["--points", "65536", "--hidden", "256,256"]),
            "memory",
        ),
        (
            train(
                p,
                &["--system", "double-pendulum", "--hidden", "1024,1024,1024"],
            ),
            "memory",
        ),
        (
            train(p, &["--lbfgs-memory", "1000000000"]),
            "--lbfgs-memory",
        ),
        (train(p, &["--lr", "nan"]), "--lr"),
        (train(p, &["--lr", "-1"]), "--lr"),
        (train(p, &["--c", "-1"]), "c must be positive"),
        (train(p, &["--c", "inf"]), "c"),
        (train(p, &["--lambda", "nan"]), "λ"),
        (train(p, &["--rate", "-1"]), "c_cl must be a positive"),
        (train(p, &["--rate", "0"]), "c_cl must be a positive"),
        (train(p, &["--rate", "nan"]), "c_cl"),
        (train(p, &["--j1", "[[1,2]]"]), "--j1"),
        (train(p, &["--j1", "[[1e400]]"]), "--j1"),
        (train(p, &["--j2", "[1,2,3]"]), "--j2"),
        (train(p, &["--g-d", "0"]), "G_d"),
        (train(p, &["--q-star", "nan"]), "--q-star"),
        (train(p, &["--p-max", "1e999"]), "--p-max"),
        (train(p, &["--sample-margin", "inf"]), "--sample-margin"),
        (train(p, &["--edge-fraction", "2"]), "--edge-fraction"),
        (train(p, &["--seed", "-1"]), "--seed"),
        (train(p, &["--max-steps", "-1"]), "--max-steps"),
        (train(p, &["--out", "/proc/x/y.json"]), "--out"),
        (simulate(p, &["--dt", "0"]), "--dt"),
        (simulate(p, &["--dt", "nan"]), "--dt"),
        (simulate(p, &["--dt", "1e-300"]), "--t-end/--dt"),
        (simulate(p, &["--t-end", "1e300"]), "--t-end/--dt"),
        (simulate(p, &["--t-end", "-1"]), "t_end"),
        (simulate(p, &["--torque-limit", "nan"]), "--torque-limit"),
        (simulate(p, &["--torque-limit", "-1"]), "--torque-limit"),
        (simulate(p, &["--x0", "[1,2,3]"]), "--x0"),
        (simulate(p, &["--out", "/proc/x/y.csv"]), "cannot write"),
        (
            vec![
                "check".into(),
                "--weights".into(),
                "/nonexistent.json".into(),
            ],
            "/nonexistent.json",
        ),
        (
            vec!["check".into(), "--weights".into(), p.overflowing.clone()],
            "lbfgs_iterations",
        ),
        (
            vec![
                "figures".into(),
                "--weights".into(),
                "/nonexistent.json".into(),
                "--out".into(),
                p.dir.clone(),
            ],
            "/nonexistent.json",
        ),
    ]
}

#[test]
fn hostile_command_lines_fail_cleanly_and_fast() {
    let p = paths();
    let table = table(&p);
    let mut failures = vec![];
    for (args, word) in &table {
        let start = Instant::now();
        let (code, stderr, killed) = run(args);
        let took = start.elapsed();
        let line = args.join(" ");
        if killed {
            failures.push(format!("{line}: still running after {TIME_BOUND:?}"));
        } else if !matches!(code, Some(1 | 2)) {
            failures.push(format!("{line}: exit {code:?} (want 1 or 2): {stderr}"));
        } else if !stderr.contains(word) {
            failures.push(format!("{line}: stderr lacks '{word}': {stderr}"));
        }
        println!("{took:>10.2?}  exit {code:?}  {line}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
