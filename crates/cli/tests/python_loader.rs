//! A weights file any tool can read: `examples/load_weights.py` (numpy and
//! the file, no project code) rebuilds `H_d`, `∇H_d` and `u(x)` and agrees
//! with `nidapbc eval` to 1e-12 at a few hundred states, for every family:
//! the paper's pendulum and double pendulum, plant files (a pendulum on a
//! torsion spring with every kind of formula, the triple pendulum), the
//! inertia-wheel pendulum, the ball and beam, and the ball and beam with a
//! learned `M_d`.

mod common;

use std::path::Path;
use std::process::Command;

use nidapbc_core::plant::System;
use nidapbc_core::under::design::{InertiaDesign, UnderDesign};
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights::{full, under};
use rand_chacha::rand_core::{RngCore, SeedableRng};

/// States compared per file.
const STATES: usize = 300;

/// Gauss–Newton iterations an underactuated model is trained for.
const UNDER_STEPS: usize = 20;

/// Largest difference per column over that column's largest magnitude
/// (normwise relative error, worst column): an entry that is the
/// difference of nearly equal terms (an underactuated model's `∂H_d/∂q`
/// where `½ yᵀ ∂M_d/∂q y` cancels `∂V_d/∂q`, a `u` near zero) carries the
/// rounding of the terms it cancels, in either tool.
fn worst_relative(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let columns = a[0].len();
    let mut worst: f64 = 0.0;
    for c in 0..columns {
        let scale = a
            .iter()
            .chain(b)
            .map(|r| r[c].abs())
            .fold(0.0, f64::max)
            .max(1e-300);
        for (ra, rb) in a.iter().zip(b) {
            worst = worst.max((ra[c] - rb[c]).abs() / scale);
        }
    }
    worst
}

fn read_csv(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_else(|| panic!("{} has no header", path.display()))
        .to_string();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| {
                    v.parse().unwrap_or_else(|e| {
                        panic!("{}: '{v}' is not a number: {e}", path.display())
                    })
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// One weights file to compare, with the box its states are drawn from.
struct Case {
    name: String,
    json: String,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Inputs `m` (the number of `u` columns).
    inputs: usize,
}

/// A paper plant's default design, trained a little: weights of every kind
/// of magnitude, `R2` away from its start.
fn full_case(name: &str, system: System) -> Case {
    let model = common::core_common::trained_steps(system.clone(), 64, 40);
    Case {
        name: name.to_string(),
        json: full::to_json(&model),
        lower: model.design.domain.lower(),
        upper: model.design.domain.upper(),
        inputs: model.design.domain.lower().len() / 2,
    }
}

/// An underactuated plant's default design (`learned`: with `M_d` and `J2`
/// learned too), after [`UNDER_STEPS`] Gauss–Newton iterations; states over
/// `q ∈ [q_min, q_max]`, `p ∈ [−p_max, p_max]`.
fn under_case(plant: UnderPlant, learned: bool) -> Case {
    let mut design = UnderDesign::default_for(&plant);
    if learned {
        design.inertia = InertiaDesign::learned_for(&plant)
            .unwrap_or_else(|| panic!("the {} has no learned M_d", plant.title()));
    }
    let name = format!(
        "{}{}",
        plant.title().replace(' ', "_"),
        if learned { "-learned" } else { "" }
    );
    let config = UnderTrainConfig::default_for(&design);
    let mut trainer = UnderTrainer::new(plant, design, config)
        .unwrap_or_else(|e| panic!("{name}: the default design is refused: {e}"));
    let start = trainer.model_ref().theta.clone();
    for _ in 0..UNDER_STEPS {
        trainer.step();
    }
    let model = trainer.model();
    assert!(
        model.theta != start,
        "{name}: {UNDER_STEPS} Gauss–Newton iterations left the weights at their start"
    );
    assert!(
        model.nets.shape.is_some() == learned,
        "{name}: a shape network exactly when M_d is learned"
    );
    let design = &model.design;
    let lower = vec![
        design.q_min[0],
        design.q_min[1],
        -design.p_max[0],
        -design.p_max[1],
    ];
    let upper = vec![
        design.q_max[0],
        design.q_max[1],
        design.p_max[0],
        design.p_max[1],
    ];
    Case {
        name,
        json: under::to_json(&model),
        lower,
        upper,
        inputs: 1,
    }
}

/// A pendulum on a torsion spring whose formulas use every operator and
/// most functions (the numpy loader evaluates them itself).
const SPRING_PENDULUM: &str = r#"
name = "Pendulum on a torsion spring"
coordinates = ["theta"]
[parameters]
m = 0.8
l = 0.6
g = 9.81
k = 2.5
theta0 = 0.2
J = 0.05
[energy]
mass_matrix = [["m*l^2 + J*(1 + 0.1*tanh(theta)^2)"]]
potential = "m*g*l*(1 - cos(theta)) + k/2*(theta - theta0)^2 + 0.01*sqrt(1 + theta^2)*exp(-theta^2/2) - 0.02*sin(theta)/(2 + cosh(theta/3)) + 0.001*abs(theta + 5)^1.5 + 0.01*log(3 + asinh(theta)) * tan(theta/4)"
damping = [["0.1"]]
[domain]
q_star = ["pi/2"]
q_range = [["-pi/2", "3*pi/2"]]
p_max = [4]
"#;

fn file_system(text: &str) -> System {
    let plant = nidapbc_core::plant_file::FilePlant::from_toml(text)
        .unwrap_or_else(|e| panic!("the test's plant file is valid: {e}"));
    System::from_file(plant).expect("fully actuated")
}

/// Writes the case's weights and states, runs `nidapbc eval` and the numpy
/// loader on them, and returns the worst relative difference.
fn compare(case: &Case, script: &Path, dir: &Path, rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
    let name = &case.name;
    let weights = dir.join(format!("{name}.json"));
    std::fs::write(&weights, &case.json).expect("write the weights file");
    let mut states = String::new();
    for _ in 0..STATES {
        let x: Vec<String> = case
            .lower
            .iter()
            .zip(&case.upper)
            .map(|(l, h)| {
                let t = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                (l + (h - l) * t).to_string()
            })
            .collect();
        states.push_str(&x.join(","));
        states.push('\n');
    }
    let states_file = dir.join(format!("{name}-states.csv"));
    std::fs::write(&states_file, states).expect("write the states file");
    let ours = dir.join(format!("{name}-nidapbc.csv"));
    let theirs = dir.join(format!("{name}-numpy.csv"));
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
        "{name}: nidapbc eval failed: {}",
        String::from_utf8_lossy(&eval.stderr)
    );
    let numpy = Command::new("python3")
        .arg(script)
        .args([&weights, &states_file, &theirs])
        .output()
        .expect("run the numpy loader");
    assert!(
        numpy.status.success(),
        "{name}: the numpy loader failed: {}",
        String::from_utf8_lossy(&numpy.stderr)
    );
    let (header_ours, rows_ours) = read_csv(&ours);
    let (header_theirs, rows_theirs) = read_csv(&theirs);
    let n = case.lower.len() / 2;
    let expected: Vec<String> = std::iter::once("h_d".to_string())
        .chain((1..=2 * n).map(|j| format!("dh_d_dx{j}")))
        .chain((1..=case.inputs).map(|i| format!("u{i}")))
        .collect();
    assert_eq!(
        header_ours,
        expected.join(","),
        "{name}: nidapbc eval's columns"
    );
    assert_eq!(
        header_ours, header_theirs,
        "{name}: the numpy loader's columns differ from nidapbc eval's"
    );
    for (who, rows) in [
        ("nidapbc eval", &rows_ours),
        ("the numpy loader", &rows_theirs),
    ] {
        assert_eq!(
            rows.len(),
            STATES,
            "{name}: {who} wrote {} rows",
            rows.len()
        );
        assert!(
            rows.iter().all(|r| r.len() == expected.len()),
            "{name}: {who} wrote a row without {} numbers",
            expected.len()
        );
        // A NaN would slip through the comparison (f64::max drops it).
        assert!(
            rows.iter().flatten().all(|v| v.is_finite()),
            "{name}: {who} wrote a non-finite value"
        );
    }
    worst_relative(&rows_ours, &rows_theirs)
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
    let cases = [
        full_case("pendulum", System::pendulum()),
        full_case("double_pendulum", System::double_pendulum()),
        full_case("spring_pendulum_file", file_system(SPRING_PENDULUM)),
        full_case(
            "triple_pendulum_file",
            file_system(include_str!("../../../plants/triple_pendulum.toml")),
        ),
        under_case(UnderPlant::inertia_wheel(), false),
        under_case(UnderPlant::ball_beam(), false),
        under_case(UnderPlant::ball_beam(), true),
        // A plant file's known M_d, J2 ([baseline]), evaluated by the
        // script from the file's formulas.
        under_case(
            UnderPlant::from_file(nidapbc_core::plant_file::shipped("ball_beam").expect("shipped"))
                .expect("the underactuated method takes it"),
            false,
        ),
        // The cart-pole's known M_d, J2 (Acosta et al.'s, with tan, asinh
        // and J2 linear in p), evaluated by the script from its formulas.
        under_case(
            UnderPlant::from_file(nidapbc_core::plant_file::shipped("cart_pole").expect("shipped"))
                .expect("the underactuated method takes it"),
            false,
        ),
        // An underactuated plant file (M_d and J2 learned, the plant's
        // formulas evaluated by the script).
        under_case(
            UnderPlant::from_file(nidapbc_core::plant_file::shipped("cart_pole").expect("shipped"))
                .expect("the underactuated method takes it"),
            true,
        ),
    ];
    let mut report = Vec::new();
    for case in &cases {
        let worst = compare(case, &script, &dir, &mut rng);
        eprintln!("{}: worst relative difference {worst:e}", case.name);
        report.push((case.name.clone(), worst));
    }
    std::fs::remove_dir_all(&dir).ok();
    let failed: Vec<String> = report
        .iter()
        .filter(|(_, worst)| *worst > 1e-12)
        .map(|(name, worst)| format!("{name}: {worst:e}"))
        .collect();
    assert!(
        failed.is_empty(),
        "worst relative difference above 1e-12 (nidapbc eval against examples/load_weights.py): {}",
        failed.join("; ")
    );
}
