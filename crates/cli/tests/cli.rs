//! The `nidapbc` binary end to end: a pendulum trained with the defaults
//! until it passes SPEC §7 passes `check` too, `simulate` brings both controllers to x*, and
//! bad input gives a clear message and a non-zero exit.

mod common;

use std::process::Command;

fn nidapbc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nidapbc"))
}

#[test]
fn train_then_check_passes_spec_section_7_and_simulate_reaches_x_star() {
    let dir = common::scratch_dir("train");
    let weights = dir.join("pendulum-j1-1.json");
    // The paper's pendulum case J1 = 1.0 with the shipped defaults (Adam,
    // then Gauss-Newton) from a seed no other test uses, until it passes.
    let train = nidapbc()
        .args([
            "train", "--system", "pendulum", "--j1", "1.0", "--seed", "7",
        ])
        .arg("--until-solved")
        .arg("--out")
        .arg(&weights)
        .output()
        .expect("run train");
    let stderr = String::from_utf8_lossy(&train.stderr);
    assert!(train.status.success(), "train failed: {stderr}");
    assert!(stderr.contains("matching"), "no progress report: {stderr}");
    assert!(
        stderr.contains("Gauss-Newton (Levenberg-Marquardt)"),
        "{stderr}"
    );
    assert!(stderr.contains("the solved check passed after"), "{stderr}");

    let check = nidapbc()
        .arg("check")
        .arg("--weights")
        .arg(&weights)
        .output()
        .expect("run check");
    let stdout = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "check failed:\n{stdout}");
    assert!(stdout.contains("PASS overall"), "{stdout}");
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.starts_with("PASS closed loop"))
            .count(),
        8
    );
    // The region estimate follows, both controllers; the baseline's
    // reaches the boundary of Ω without a torque limit.
    assert!(
        stdout.contains("region estimate (neural): ℓ = "),
        "{stdout}"
    );
    assert!(
        stdout.contains("region estimate (baseline)")
            && stdout
                .lines()
                .any(|l| l.contains("(baseline)") && l.contains("reaches the boundary of Ω")),
        "{stdout}"
    );
    let limited = nidapbc()
        .args(["check", "--json", "--torque-limit", "12"])
        .arg("--weights")
        .arg(&weights)
        .output()
        .expect("run check");
    let stdout = String::from_utf8_lossy(&limited.stdout);
    let json: serde_json::Value =
        serde_json::from_str(stdout.lines().last().expect("a JSON line")).expect("JSON");
    assert_eq!(json["region"]["baseline"]["torque_limit"], 12.0);
    assert_eq!(json["region"]["baseline"]["limited_by"], "energy_increase");

    // simulate: neural and baseline from the same state, the real plant.
    let csv = dir.join("traj.csv");
    let text = simulate_from_x0_0_3_1_0(&weights, &csv);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("controller,ic,t_s,q1,p1,u1,h_d"));
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    for controller in ["neural", "baseline"] {
        let last = rows
            .iter()
            .rev()
            .find(|r| r[0] == controller)
            .expect("rows for each controller");
        let q: f64 = last[3].parse().expect("q");
        let p: f64 = last[4].parse().expect("p");
        assert!(
            (q - std::f64::consts::FRAC_PI_2).abs() < 1e-2 && p.abs() < 1e-2,
            "{controller} ends at ({q}, {p})"
        );
        assert_eq!(rows.iter().filter(|r| r[0] == controller).count(), 1501);
    }

    basin_covers_the_plane(&weights, &dir);
    a_warm_start_solves_a_new_design(&weights, &dir);
    std::fs::remove_dir_all(&dir).ok();
}

/// `train --init`: from the trained file, a new `J1` of the same plant is
/// solved again (its check passes), and another plant's run refuses the
/// file by name.
fn a_warm_start_solves_a_new_design(weights: &std::path::Path, dir: &std::path::Path) {
    let warm = dir.join("pendulum-j1-0.8.json");
    let train = nidapbc()
        .args([
            "train",
            "--system",
            "pendulum",
            "--j1",
            "0.8",
            "--until-solved",
        ])
        .arg("--init")
        .arg(weights)
        .arg("--out")
        .arg(&warm)
        .output()
        .expect("run train");
    let stderr = String::from_utf8_lossy(&train.stderr);
    assert!(train.status.success(), "warm train failed: {stderr}");
    assert!(stderr.contains("the solved check passed after"), "{stderr}");
    let check = nidapbc()
        .arg("check")
        .arg("--weights")
        .arg(&warm)
        .output()
        .expect("run check");
    let stdout = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "check failed:\n{stdout}");
    let text = std::fs::read_to_string(&warm).expect("the warm file");
    let json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    assert_eq!(
        json["design"]["j1"],
        serde_json::json!([[0.8]]),
        "{}",
        json["design"]
    );
    let refused = nidapbc()
        .args(["train", "--system", "double-pendulum", "--init"])
        .arg(weights)
        .arg("--out")
        .arg(dir.join("never.json"))
        .output()
        .expect("run train");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "another plant is refused");
    assert!(stderr.contains("another plant"), "{stderr}");
}

/// `nidapbc basin` on the trained pendulum: over the (q, p) plane of Ω,
/// both controllers reach x* from every cell of a coarse grid; a PNG and a
/// CSV of every cell; a slice of the other system is refused.
fn basin_covers_the_plane(weights: &std::path::Path, dir: &std::path::Path) {
    let (png, cells) = (dir.join("basin.png"), dir.join("basin.csv"));
    let basin = nidapbc()
        .args(["basin", "--grid", "7", "--t-end", "15"])
        .arg("--weights")
        .arg(weights)
        .arg("--out")
        .arg(&png)
        .arg("--csv")
        .arg(&cells)
        .output()
        .expect("run basin");
    let stdout = String::from_utf8_lossy(&basin.stdout);
    assert!(
        basin.status.success(),
        "{}",
        String::from_utf8_lossy(&basin.stderr)
    );
    assert!(
        stdout.contains("100.0 % of the slice reaches x* under the neural controller, 100.0 % under the baseline (49 cells)"),
        "{stdout}"
    );
    assert!(
        std::fs::metadata(&png).expect("png").len() > 10_000,
        "the basin PNG is written"
    );
    let text = std::fs::read_to_string(&cells).expect("csv");
    assert!(
        text.starts_with("x,y,neural_reaches,neural_settling_s,baseline_reaches"),
        "the CSV has its header: {text}"
    );
    assert_eq!(text.lines().count(), 50, "a header and one line per cell");
    assert!(
        text.lines()
            .skip(1)
            .all(|l| l.split(',').nth(2) == Some("1")),
        "every cell near x* reaches it under the neural controller"
    );
    let wrong_slice = nidapbc()
        .args(["basin", "--slice", "q1q2"])
        .arg("--weights")
        .arg(weights)
        .arg("--out")
        .arg(&png)
        .output()
        .expect("run basin");
    assert!(
        !wrong_slice.status.success(),
        "a slice the pendulum has not is refused"
    );
    assert!(
        String::from_utf8_lossy(&wrong_slice.stderr).contains("the slices are qp"),
        "the refusal names the slices there are"
    );
}

#[test]
fn bad_input_gives_clear_errors_and_exit_status() {
    let dir = common::scratch_dir("bad");
    let out = dir.join("w.json");
    let singular = nidapbc()
        .args(["train", "--system", "pendulum", "--j1", "-1", "--out"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(!singular.status.success());
    let stderr = String::from_utf8_lossy(&singular.stderr);
    assert!(stderr.contains("I + J1 is singular"), "{stderr}");
    assert!(!out.exists(), "an infeasible design must not write a file");

    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"format": "something-else", "version": 1}"#).expect("write");
    let check = nidapbc()
        .arg("check")
        .arg("--weights")
        .arg(&bad)
        .output()
        .expect("run");
    assert_eq!(check.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&check.stderr);
    assert!(
        stderr.contains("not a neural-ida-pbc weights file"),
        "{stderr}"
    );

    let missing = nidapbc()
        .args(["check", "--weights", "/nonexistent/w.json"])
        .output()
        .expect("run");
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read"));

    let bad_matrix = nidapbc()
        .args([
            "train",
            "--system",
            "double-pendulum",
            "--j1",
            "[[1,2]]",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run");
    assert!(!bad_matrix.status.success());
    assert!(String::from_utf8_lossy(&bad_matrix.stderr).contains("--j1"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn same_seed_gives_byte_identical_files_from_the_binary() {
    let dir = common::scratch_dir("seed");
    let run = |name: &str, seed: &str| {
        let out = dir.join(name);
        let status = nidapbc()
            .args([
                "train",
                "--system",
                "double-pendulum",
                "--points",
                "64",
                "--max-steps",
                "40",
            ])
            .args(["--max-adam-steps", "30", "--seed", seed, "--out"])
            .arg(&out)
            .output()
            .expect("run train");
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        std::fs::read(out).expect("weights")
    };
    let first = run("a.json", "5");
    let second = run("b.json", "5");
    assert!(first == second, "two runs with seed 5 differ");
    assert!(
        run("c.json", "6") != first,
        "seed 6 gave the same file as seed 5"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `--rate` puts `c_cl` into the design and the file; without it the file
/// has no such field (the rate is off).
#[test]
fn the_rate_flag_reaches_the_weights_file() {
    let dir = common::scratch_dir("rate");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let status = nidapbc()
            .args(["train", "--points", "32", "--max-steps", "3"])
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("run train");
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        let text = std::fs::read_to_string(out).expect("weights");
        let doc: serde_json::Value = serde_json::from_str(&text).expect("json");
        doc["design"].get("rate").cloned()
    };
    assert_eq!(run("on.json", &["--rate", "1.5"]), Some(1.5.into()));
    assert_eq!(run("off.json", &[]), None);
    std::fs::remove_dir_all(&dir).ok();
}

/// A plant that exists only as a file: the torsion-spring pendulum of
/// plants/ trains with `--plant` until it passes, and every command reads
/// the weights file alone (it carries the plant's formulas): `check`
/// passes, `simulate` reaches x*, `figures` draws.
#[test]
fn a_plant_file_trains_checks_and_simulates() {
    let dir = common::scratch_dir("plant-file");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let plant = root.join("plants/torsion_pendulum.toml");
    let weights = dir.join("torsion.json");
    let train = nidapbc()
        .args(["train", "--until-solved", "--param", "k=3"])
        .arg("--plant")
        .arg(&plant)
        .arg("--out")
        .arg(&weights)
        .output()
        .expect("run train");
    let stderr = String::from_utf8_lossy(&train.stderr);
    assert!(train.status.success(), "train failed: {stderr}");
    assert!(stderr.contains("the solved check passed after"), "{stderr}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&weights).expect("weights")).expect("JSON");
    assert_eq!(doc["system"]["name"], "file");
    assert_eq!(
        doc["system"]["plant"]["name"],
        "Pendulum on a torsion spring"
    );
    assert_eq!(
        doc["system"]["params"]["k"], 3.0,
        "--param reached the file"
    );

    let check = nidapbc()
        .arg("check")
        .arg("--weights")
        .arg(&weights)
        .output()
        .expect("run check");
    let stdout = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "check failed:\n{stdout}");
    assert!(stdout.contains("PASS overall"), "{stdout}");

    let csv = dir.join("traj.csv");
    let text = simulate_from_x0_0_3_1_0(&weights, &csv);
    let last = text
        .lines()
        .rev()
        .find(|l| l.starts_with("neural"))
        .expect("neural rows");
    let fields: Vec<f64> = last
        .split(',')
        .skip(3)
        .take(2)
        .map(|v| v.parse().expect("number"))
        .collect();
    assert!(
        (fields[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-2 && fields[1].abs() < 1e-2,
        "the neural loop ends at {fields:?}"
    );

    let figures = dir.join("figures");
    let drawn = nidapbc()
        .arg("figures")
        .arg("--weights")
        .arg(&weights)
        .arg("--out")
        .arg(&figures)
        .output()
        .expect("run figures");
    assert!(
        drawn.status.success(),
        "{}",
        String::from_utf8_lossy(&drawn.stderr)
    );
    assert!(
        std::fs::read_dir(&figures)
            .expect("figures written")
            .count()
            >= 3,
        "figures drawn"
    );

    std::fs::remove_dir_all(&dir).ok();
}

/// A broken plant file is refused naming its key and column, and nothing
/// is written.
#[test]
fn a_broken_plant_file_is_refused_naming_key_and_column() {
    let dir = common::scratch_dir("plant-file-broken");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let plant = root.join("plants/torsion_pendulum.toml");
    let broken = dir.join("broken.toml");
    let text = std::fs::read_to_string(&plant)
        .expect("plant")
        .replace("k/2*(q - q0)^2", "k/2*(q - q_zero)^2");
    std::fs::write(&broken, text).expect("write");
    let refused = nidapbc()
        .args(["train", "--max-steps", "1"])
        .arg("--plant")
        .arg(&broken)
        .arg("--out")
        .arg(dir.join("never.json"))
        .output()
        .expect("run train");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "a broken plant is refused");
    assert!(
        stderr.contains("energy.potential, column 31: unknown name `q_zero`"),
        "{stderr}"
    );
    assert!(!dir.join("never.json").exists(), "nothing written");
    std::fs::remove_dir_all(&dir).ok();
}

/// `nidapbc simulate --x0 [0.3, 1.0] --t-end 15` of a one-coordinate
/// weights file into `csv`; the CSV's text.
fn simulate_from_x0_0_3_1_0(weights: &std::path::Path, csv: &std::path::Path) -> String {
    let sim = nidapbc()
        .args(["simulate", "--x0", "[0.3, 1.0]", "--t-end", "15"])
        .arg("--weights")
        .arg(weights)
        .arg("--out")
        .arg(csv)
        .output()
        .expect("run simulate");
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    std::fs::read_to_string(csv).expect("csv")
}
