//! `nidapbc` on the underactuated plants (docs/METHOD.md §9): train to a
//! pass, check (with the region estimate), figures, simulate, and the flags
//! that do not apply refused by name.

use common::{nidapbc, text};
use std::path::PathBuf;

mod common;

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nidapbc-under-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn the_wheel_trains_until_solved_and_check_figures_read_the_file() {
    let dir = temp_dir();
    let out = dir.join("wheel.json");
    let out_s = out.to_str().expect("utf-8 path");
    let trained = nidapbc(&[
        "train",
        "--system",
        "inertia-wheel",
        "--m-d",
        "1,-2,8",
        "--param",
        "m3=8",
        "--seed",
        "4",
        "--until-solved",
        "--out",
        out_s,
    ]);
    let stderr = text(&trained.stderr);
    assert!(trained.status.success(), "{stderr}");
    assert!(stderr.contains("the solved check passed"), "{stderr}");
    let checked = nidapbc(&["check", "--weights", out_s, "--json"]);
    let stdout = text(&checked.stdout);
    assert!(
        checked.status.success(),
        "{stdout}{}",
        text(&checked.stderr)
    );
    assert!(
        stdout.contains("Inertia-wheel pendulum") && stdout.contains("PASS overall"),
        "{stdout}"
    );
    assert!(
        stdout.contains("region estimate (neural)"),
        "the region estimate runs for every family: {stdout}"
    );
    let json_line = stdout.lines().last().expect("a JSON line");
    let report: serde_json::Value = serde_json::from_str(json_line).expect("JSON report");
    assert_eq!(report["passed"], true, "the JSON agrees with the exit code");
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("the file")).expect("JSON");
    assert_eq!(
        file["system"]["params"]["m3"], 8.0,
        "--param reached the file"
    );
    // The common record: q*, the network sizes, the optimiser's count.
    assert_eq!(
        file["design"]["q_star"],
        serde_json::json!([0.0, 0.0]),
        "q* is written"
    );
    assert_eq!(
        file["v_d"]["sizes"],
        serde_json::json!([2, 16, 16, 1]),
        "the V_d network's sizes are written"
    );
    let training = &file["training"];
    assert_eq!(
        training["steps"], training["gauss_newton_iterations"],
        "an underactuated run is Gauss–Newton iterations alone"
    );
    assert!(
        training["loss"]["potential"]
            .as_f64()
            .is_some_and(|v| v >= 0.0),
        "the loss is recorded per term: {training}"
    );
    // The basin fraction is the share of the basin cells reached.
    let cells = report["basin_neural"].as_array().expect("the basin cells");
    assert_eq!(cells.len(), 81, "a 9 × 9 basin grid");
    let reached = cells.iter().filter(|c| c.as_bool() == Some(true)).count();
    let fraction = report["basin_fraction"].as_f64().expect("a basin fraction");
    assert!(
        (fraction - reached as f64 / 81.0).abs() < 1e-12,
        "basin fraction {fraction} against {reached} of 81 cells"
    );
    assert_eq!(
        cells[40].as_bool(),
        Some(true),
        "the cell at q* = 0 (the grid's centre) is in the neural basin"
    );
    assert_the_figures_are_drawn(out_s, &dir);
    assert_the_simulation_reaches_x_star(out_s, &dir);
    std::fs::remove_dir_all(&dir).ok();
}

/// `nidapbc figures` on the file: well-formed PNGs of their size, whole
/// SVGs with labelled axes.
fn assert_the_figures_are_drawn(out_s: &str, dir: &std::path::Path) {
    let figures = dir.join("figures");
    let drawn = nidapbc(&[
        "figures",
        "--weights",
        out_s,
        "--out",
        figures.to_str().expect("path"),
    ]);
    assert!(drawn.status.success(), "{}", text(&drawn.stderr));
    for (stem, size) in [("v_d_maps", (1800, 560)), ("trajectories", (1200, 1000))] {
        let png = figures.join(format!("{stem}.png"));
        assert_eq!(
            common::png_dimensions(&png),
            size,
            "{} is a well-formed PNG of its size",
            png.display()
        );
        let svg = std::fs::read_to_string(figures.join(format!("{stem}.svg"))).expect("an SVG");
        assert!(
            svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{stem}.svg is a whole SVG document"
        );
        assert!(
            svg.contains("q₁") || svg.contains("t (s)"),
            "{stem}.svg labels its axes"
        );
    }
}

/// `nidapbc simulate` reads the file: one input column, and the first
/// neural run ends at x* = 0.
fn assert_the_simulation_reaches_x_star(out_s: &str, dir: &std::path::Path) {
    // simulate and eval read every family: the wheel's runs reach x*.
    let csv = dir.join("s.csv");
    let simulated = nidapbc(&[
        "simulate",
        "--weights",
        out_s,
        "--out",
        csv.to_str().expect("path"),
    ]);
    assert!(simulated.status.success(), "{}", text(&simulated.stderr));
    let table = std::fs::read_to_string(&csv).expect("the CSV");
    let header = table.lines().next().expect("a header");
    assert_eq!(
        header, "controller,ic,t_s,q1,q2,p1,p2,u1,h_d",
        "one input column for one input"
    );
    let last_neural: Vec<f64> = table
        .lines()
        .rfind(|l| l.starts_with("neural,0,"))
        .expect("rows of the first neural run")
        .split(',')
        .skip(3)
        .take(4)
        .map(|v| v.parse().expect("a number"))
        .collect();
    let distance = last_neural.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        distance < 1e-2,
        "the first simulated run ends at x* = 0: {last_neural:?}"
    );
}

#[test]
fn flags_that_do_not_apply_and_infeasible_designs_are_refused() {
    let dir = temp_dir();
    let out = dir.join("never.json");
    let out_s = out.to_str().expect("utf-8 path");
    for (args, phrase) in [
        (vec!["--system", "inertia-wheel", "--j1", "1"], "--j1"),
        (
            vec!["--system", "ball-beam", "--m-d", "1,-1.5,6"],
            "only if its M(q) is constant",
        ),
        (
            vec!["--system", "inertia-wheel", "--m-d", "1,1,6"],
            "no V_d has a minimum",
        ),
        (
            vec!["--system", "inertia-wheel", "--m-d", "1,2"],
            "three numbers",
        ),
        (vec!["--system", "inertia-wheel", "--k-v=-3"], "K_v"),
        (
            vec!["--system", "pendulum", "--m-d", "1,-1.5,6"],
            "underactuated",
        ),
        (
            vec!["--system", "inertia-wheel", "--m-d11", "2"],
            "needs --learn-inertia",
        ),
    ] {
        let mut all = vec!["train"];
        all.extend(&args);
        all.extend(["--out", out_s]);
        let run = nidapbc(&all);
        let stderr = text(&run.stderr);
        assert!(
            matches!(run.status.code(), Some(1 | 2)),
            "{args:?}: {stderr}"
        );
        assert!(stderr.contains(phrase), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote a file");
    }
}
