//! `nidapbc` on the underactuated plants (SPEC §9): train to a pass,
//! check, figures, and the flags that do not apply refused by name.

use std::path::PathBuf;
use std::process::{Command, Output};

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nidapbc-under-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn nidapbc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nidapbc"))
        .args(args)
        .output()
        .expect("run nidapbc")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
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
        stdout.contains("inertia-wheel pendulum") && stdout.contains("SOLVED"),
        "{stdout}"
    );
    let json_line = stdout.lines().last().expect("a JSON line");
    let report: serde_json::Value = serde_json::from_str(json_line).expect("JSON report");
    assert_eq!(report["passed"], true);
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("the file")).expect("JSON");
    assert_eq!(
        file["system"]["params"]["m3"], 8.0,
        "--param reached the file"
    );
    assert!(report["basin_fraction"].as_f64().is_some());
    let figures = dir.join("figures");
    let drawn = nidapbc(&[
        "figures",
        "--weights",
        out_s,
        "--out",
        figures.to_str().expect("path"),
    ]);
    assert!(drawn.status.success(), "{}", text(&drawn.stderr));
    for name in [
        "v_d_maps.png",
        "v_d_maps.svg",
        "trajectories.png",
        "trajectories.svg",
    ] {
        let size = std::fs::metadata(figures.join(name))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(size > 10_000, "{name}: {size} bytes");
    }
    // Commands of the paper's plants name what the file is.
    let simulated = nidapbc(&[
        "simulate",
        "--weights",
        out_s,
        "--out",
        dir.join("s.csv").to_str().expect("path"),
    ]);
    assert!(!simulated.status.success());
    assert!(
        text(&simulated.stderr).contains("underactuated"),
        "{}",
        text(&simulated.stderr)
    );
}

#[test]
fn flags_that_do_not_apply_and_infeasible_designs_are_refused() {
    let dir = temp_dir();
    let out = dir.join("never.json");
    let out_s = out.to_str().expect("utf-8 path");
    for (args, phrase) in [
        (vec!["--system", "inertia-wheel", "--j1", "1"], "--j1"),
        (vec!["--system", "ball-beam", "--m-d", "1,-1.5,6"], "--m-d"),
        (
            vec!["--system", "inertia-wheel", "--m-d", "1,1,6"],
            "a1 + a2",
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
            vec!["--system", "inertia-wheel", "--learn-inertia"],
            "ball and beam",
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
