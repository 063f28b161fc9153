//! A weights file any tool can read: `examples/load_weights.py` (numpy and
//! the file, no project code) rebuilds `H_d`, `∇H_d` and `u(x)` and agrees
//! with `nidapbc eval` to 1e-12 at a few hundred states, on both systems.

mod common;

use std::path::Path;
use std::process::Command;

use nidapbc_core::plant::System;
use nidapbc_core::weights::to_json;
use rand_chacha::rand_core::{RngCore, SeedableRng};

/// Largest relative difference, each entry against the larger of the two
/// values and a floor of 1e-12 of its column's largest magnitude (a `u`
/// that is nearly zero carries the error of the terms it cancels).
fn worst_relative(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let columns = a[0].len();
    let mut worst: f64 = 0.0;
    for c in 0..columns {
        let scale = a.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
        for (ra, rb) in a.iter().zip(b) {
            let err =
                (ra[c] - rb[c]).abs() / ra[c].abs().max(rb[c].abs()).max(1e-12 * scale).max(1e-300);
            worst = worst.max(err);
        }
    }
    worst
}

fn read_csv(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("csv");
    let mut lines = text.lines();
    let header = lines.next().expect("header").to_string();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    (header, rows)
}

#[test]
fn numpy_loader_agrees_with_nidapbc_eval() {
    let python = Command::new("python3")
        .args(["-c", "import numpy"])
        .status()
        .expect("python3 runs");
    assert!(
        python.success(),
        "numpy is missing: `pip install numpy` (scripts/test-all.sh installs it)"
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let script = root.join("examples/load_weights.py");
    let dir = common::scratch_dir("python-loader");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    for system in [System::pendulum(), System::double_pendulum()] {
        // Trained a little: weights of every kind of magnitude, R2 away from
        // its start.
        let model = common::trained_steps(system.clone(), 64, 40);
        let weights = dir.join(format!("{}.json", system.name()));
        std::fs::write(&weights, to_json(&model)).expect("weights");
        let lo = model.design.domain.lower();
        let hi = model.design.domain.upper();
        let mut states = String::new();
        for _ in 0..300 {
            let x: Vec<String> = lo
                .iter()
                .zip(&hi)
                .map(|(l, h)| {
                    let t = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                    (l + (h - l) * t).to_string()
                })
                .collect();
            states.push_str(&x.join(","));
            states.push('\n');
        }
        let states_file = dir.join(format!("{}-states.csv", system.name()));
        std::fs::write(&states_file, states).expect("states");
        let ours = dir.join(format!("{}-nidapbc.csv", system.name()));
        let theirs = dir.join(format!("{}-numpy.csv", system.name()));
        let eval = Command::new(env!("CARGO_BIN_EXE_nidapbc"))
            .arg("eval")
            .arg("--weights")
            .arg(&weights)
            .arg("--states")
            .arg(&states_file)
            .arg("--out")
            .arg(&ours)
            .output()
            .expect("run nidapbc eval");
        assert!(
            eval.status.success(),
            "{}",
            String::from_utf8_lossy(&eval.stderr)
        );
        let numpy = Command::new("python3")
            .arg(&script)
            .args([&weights, &states_file, &theirs])
            .output()
            .expect("run the numpy loader");
        assert!(
            numpy.status.success(),
            "{}",
            String::from_utf8_lossy(&numpy.stderr)
        );
        let (header_ours, rows_ours) = read_csv(&ours);
        let (header_theirs, rows_theirs) = read_csv(&theirs);
        assert_eq!(header_ours, header_theirs);
        assert_eq!(rows_ours.len(), 300);
        assert_eq!(rows_theirs.len(), 300);
        let worst = worst_relative(&rows_ours, &rows_theirs);
        assert!(
            worst <= 1e-12,
            "{}: worst relative difference {worst:e}",
            system.name()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
