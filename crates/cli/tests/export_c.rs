//! `nidapbc export --lang c`: the generated controller compiles with
//! `-std=c99 -Wall -Wextra -Werror` (at -O2, and at -Os with -DNDEBUG),
//! agrees with `nidapbc eval` at 1,000 states of Ω for every plant family,
//! its f32 variant states its own measured error truthfully, and a closed
//! loop run through the C controller reaches x* as the Rust one does.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use nalgebra::DVector;
use nidapbc::export_c::{
    build_harness, parse_line, run_harness, HarnessLine, MEASURE_SEED, MEASURE_STATES, SMALL_FLAGS,
    STRICT_FLAGS,
};
use nidapbc_core::closed_loop::{ClosedLoop, Controller};
use nidapbc_core::export::{sample_states, CExport};
use nidapbc_core::family::AnyModel;
use nidapbc_core::plant::System;
use nidapbc_core::plant_file::shipped;
use nidapbc_core::sim::{simulate, SimConfig};
use nidapbc_core::under::design::{InertiaDesign, UnderDesign};
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights::{from_json_any, to_json_any};

use common::core_common::trained_steps;

fn nidapbc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nidapbc"))
}

/// An underactuated model after a few Gauss-Newton iterations.
fn under_model(plant: UnderPlant, learned: bool) -> AnyModel {
    let mut design = UnderDesign::default_for(&plant);
    if learned {
        design.inertia = InertiaDesign::learned_for(&plant).expect("a learned design");
    }
    let mut config = UnderTrainConfig::default_for(&design);
    config.points = 64;
    config.max_iterations = 20;
    let mut trainer = UnderTrainer::new(plant, design, config).expect("valid");
    trainer.run();
    AnyModel::Under(Box::new(trainer.model()))
}

fn file_system(name: &str) -> System {
    System::from_file(shipped(name).expect("shipped")).expect("fully actuated")
}

/// One model of every family and plant kind the export writes.
fn models() -> Vec<(&'static str, AnyModel)> {
    let full = |system: System| AnyModel::Full(Box::new(trained_steps(system, 64, 30)));
    let file_under =
        |name: &str| UnderPlant::from_file(shipped(name).expect("shipped")).expect("m = 1");
    vec![
        ("pendulum", full(System::pendulum())),
        ("double_pendulum", full(System::double_pendulum())),
        (
            "torsion_pendulum_file",
            full(file_system("torsion_pendulum")),
        ),
        ("triple_pendulum_file", full(file_system("triple_pendulum"))),
        (
            "inertia_wheel",
            under_model(UnderPlant::inertia_wheel(), false),
        ),
        // Its default design keeps the file's known M_d(q), J2(q, p).
        ("ball_beam", under_model(UnderPlant::ball_beam(), false)),
        (
            "ball_beam_learned",
            under_model(UnderPlant::ball_beam(), true),
        ),
        ("cart_pole_file", under_model(file_under("cart_pole"), true)),
        // The file's known M_d, J2 (tan, asinh, J2 linear in p) as C.
        (
            "cart_pole_known",
            under_model(file_under("cart_pole"), false),
        ),
    ]
}

fn write_weights(dir: &Path, name: &str, model: &AnyModel) -> PathBuf {
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, to_json_any(model)).expect("write weights");
    path
}

fn export(weights: &Path, out: &Path, extra: &[&str]) -> CExport {
    let run = nidapbc()
        .args(["export", "--lang", "c"])
        .args(extra)
        .arg("--weights")
        .arg(weights)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run export");
    assert!(
        run.status.success(),
        "export failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    CExport {
        source: std::fs::read_to_string(out).expect("controller.c"),
        header: std::fs::read_to_string(out.with_extension("h")).expect("controller.h"),
    }
}

fn states_file(dir: &Path, states: &[Vec<f64>]) -> PathBuf {
    let path = dir.join("states.csv");
    let text: Vec<String> = states
        .iter()
        .map(|x| {
            x.iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    std::fs::write(&path, text.join("\n")).expect("states");
    path
}

/// `nidapbc eval` at the states: `(h_d, u)` per state.
fn eval(weights: &Path, states: &Path, dir: &Path, inputs: usize) -> Vec<HarnessLine> {
    let out = dir.join("eval.csv");
    let run = nidapbc()
        .arg("eval")
        .arg("--weights")
        .arg(weights)
        .arg("--states")
        .arg(states)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run eval");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    std::fs::read_to_string(&out)
        .expect("eval csv")
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.parse().expect("number"))
                .collect();
            HarnessLine {
                status: 0,
                h_d: v[0],
                u: v[v.len() - inputs..].to_vec(),
            }
        })
        .collect()
}

/// For `u` and for `H_d`: the normwise relative error
/// `max|c − r| / max|r|` over the states (what the test holds to 1e-12),
/// and the worst pointwise `|c − r| / |r|` where `|r|` is at least a
/// thousandth of that range (reported). A value that nearly cancels is
/// rounded relative to its terms, not to itself: the learned ball and
/// beam's `H_d = 0.0062` (range 5.3) differed by 7e-18, 1.2e-12 of itself
/// and 1.4e-15 of the range.
fn errors(reference: &[HarnessLine], c: &[HarnessLine]) -> [f64; 4] {
    let u_scale = reference
        .iter()
        .flat_map(|r| r.u.iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    let h_scale = reference.iter().map(|r| r.h_d.abs()).fold(0.0, f64::max);
    let mut out = [0.0_f64; 4];
    for (r, t) in reference.iter().zip(c) {
        for (a, b) in r.u.iter().zip(&t.u) {
            out[0] = out[0].max((a - b).abs() / u_scale);
            if a.abs() >= 1e-3 * u_scale {
                out[2] = out[2].max((a - b).abs() / a.abs());
            }
        }
        out[1] = out[1].max((r.h_d - t.h_d).abs() / h_scale);
        if r.h_d.abs() >= 1e-3 * h_scale {
            out[3] = out[3].max((r.h_d - t.h_d).abs() / r.h_d.abs());
        }
    }
    out
}

#[test]
fn the_c_controller_agrees_with_eval_for_every_family() {
    let dir = common::scratch_dir("export-c");
    let mut report = Vec::new();
    for (name, model) in models() {
        let case = dir.join(name);
        std::fs::create_dir_all(&case).expect("dir");
        let weights = write_weights(&case, name, &model);
        let generated = export(&weights, &case.join("controller.c"), &[]);
        assert!(
            generated.source.contains("sha256"),
            "{name}: header records the hash"
        );
        let states = sample_states(&model, MEASURE_STATES, MEASURE_SEED);
        let reference = eval(
            &weights,
            &states_file(&case, &states),
            &case,
            model.input_count(),
        );
        for (flags, label) in [(&STRICT_FLAGS[..], "O2"), (&SMALL_FLAGS[..], "Os")] {
            let binary = build_harness(&case.join(label), &generated, flags)
                .unwrap_or_else(|e| panic!("{name}: {e:#}"));
            let c = run_harness(&binary, &states).expect("harness");
            assert_eq!(c.len(), states.len(), "{name}: one line per state");
            assert!(
                c.iter().all(|l| l.status == 0),
                "{name}: every state finite"
            );
            let [u_err, h_err, u_point, h_point] = errors(&reference, &c);
            report.push(format!(
                "{name} -{label}: normwise u {u_err:.2e}, H_d {h_err:.2e}; pointwise u {u_point:.2e}, H_d {h_point:.2e}"
            ));
            assert!(
                u_err <= 1e-12 && h_err <= 1e-12,
                "{name} -{label}: normwise relative error u {u_err:.3e}, H_d {h_err:.3e}"
            );
        }
        // A non-finite state is refused, not computed.
        let binary = case.join("O2/harness");
        let mut bad = states[0].clone();
        bad[0] = f64::NAN;
        let line = run_harness(&binary, &[bad]).expect("harness");
        assert_eq!(line[0].status, -1, "{name}: NaN state refused");
        assert!(line[0].h_d.is_nan(), "{name}: H_d of a NaN state is NaN");
    }
    println!("{}", report.join("\n"));
}

#[test]
fn the_f32_variant_states_its_measured_error_and_keeps_to_it() {
    let dir = common::scratch_dir("export-f32");
    for (name, model) in [
        (
            "double_pendulum",
            AnyModel::Full(Box::new(trained_steps(System::double_pendulum(), 64, 30))),
        ),
        (
            "cart_pole_file",
            under_model(
                UnderPlant::from_file(shipped("cart_pole").expect("shipped")).expect("m = 1"),
                true,
            ),
        ),
        ("ball_beam", under_model(UnderPlant::ball_beam(), false)),
    ] {
        let case = dir.join(name);
        std::fs::create_dir_all(&case).expect("dir");
        let weights = write_weights(&case, name, &model);
        let generated = export(
            &weights,
            &case.join("controller.c"),
            &["--precision", "f32"],
        );
        assert!(generated.source.contains("typedef float nreal;"), "{name}");
        // The stated worst |du|, read back from the header comment.
        let stated: f64 = generated
            .source
            .split("|du| = ")
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| {
                panic!(
                    "{name}: no measured error in the header:\n{}",
                    &generated.source[..1500]
                )
            });
        let states = sample_states(&model, MEASURE_STATES, MEASURE_SEED);
        let reference = eval(
            &weights,
            &states_file(&case, &states),
            &case,
            model.input_count(),
        );
        let binary =
            build_harness(&case.join("f32"), &generated, &SMALL_FLAGS).expect("f32 builds");
        let c = run_harness(&binary, &states).expect("harness");
        let worst = reference
            .iter()
            .zip(&c)
            .flat_map(|(r, t)| r.u.iter().zip(&t.u).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max);
        let u_scale = reference
            .iter()
            .flat_map(|r| r.u.iter().map(|v| v.abs()))
            .fold(0.0, f64::max);
        println!(
            "{name} f32: stated |du| {stated:.3e}, measured {worst:.3e}, max |u| {u_scale:.3}"
        );
        // The statement is the truth to its two printed digits, and f32
        // is f32: well under a percent of the range of u.
        assert!((worst - stated).abs() <= 0.01 * stated + 1e-300, "{name}");
        assert!(worst > 0.0 && worst < 1e-3 * u_scale, "{name}: {worst:.3e}");
    }
}

/// The generated controller behind a pipe: one state in, `u` out.
struct CController {
    child: std::process::Child,
    reader: BufReader<std::process::ChildStdout>,
}

impl CController {
    fn start(binary: &Path) -> Self {
        let mut child = Command::new(binary)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("harness");
        let reader = BufReader::new(child.stdout.take().expect("stdout"));
        Self { child, reader }
    }
    fn control(&mut self, x: &[f64]) -> DVector<f64> {
        let stdin = self.child.stdin.as_mut().expect("stdin");
        let text: Vec<String> = x.iter().map(|v| format!("{v:?}")).collect();
        writeln!(stdin, "{}", text.join(",")).expect("write state");
        stdin.flush().expect("flush");
        let mut line = String::new();
        self.reader.read_line(&mut line).expect("read u");
        let parsed = parse_line(line.trim()).expect("a harness line");
        assert_eq!(parsed.status, 0, "finite state along the run");
        DVector::from_vec(parsed.u)
    }
}

impl Drop for CController {
    fn drop(&mut self) {
        drop(self.child.stdin.take());
        self.child.wait().ok();
    }
}

/// The check's initial states through the C controller and through the
/// Rust one (its neural law), `config`'s step and horizon: both runs end
/// within 1e-2 of x* and within 1e-9 of each other.
fn loop_through_c<M: ClosedLoop>(name: &str, model: &M, binary: &Path, config: &SimConfig) {
    let x_star = model.x_star();
    for x0 in model.initial_states() {
        let mut c = CController::start(binary);
        let through_c = simulate(model.plant(), &x0, config, |x| c.control(x), |_| 0.0);
        let mut law = model.law(Controller::Neural);
        let through_rust = simulate(
            model.plant(),
            &x0,
            config,
            |x| law.controls(x).swap_remove(0),
            |_| 0.0,
        );
        assert!(
            through_c.failure.is_none(),
            "{name} {x0:?}: {:?}",
            through_c.failure
        );
        let last = through_c.x.last().expect("states");
        let distance = last
            .iter()
            .zip(&x_star)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            distance < 1e-2,
            "{name} {x0:?}: ends {distance:.3e} from x*"
        );
        let apart = through_c
            .x
            .iter()
            .zip(&through_rust.x)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).abs()))
            .fold(0.0, f64::max);
        println!("{name} {x0:?}: ends {distance:.2e} from x*, C and Rust {apart:.2e} apart");
        assert!(
            apart < 1e-9,
            "{name} {x0:?}: C and Rust runs {apart:.3e} apart"
        );
    }
}

#[test]
fn a_closed_loop_through_the_c_controller_reaches_x_star_like_the_rust_one() {
    let dir = common::scratch_dir("export-loop");
    // The pendulum (20 s at 10 ms), and the ball and beam's file with its
    // known M_d(q), J2(q, p) (its check's 40 s at 10 ms).
    for (name, plant) in [
        ("pendulum", ["--system", "pendulum"]),
        ("ball_beam_file", ["--plant", "plants/ball_beam.toml"]),
    ] {
        let case = dir.join(name);
        std::fs::create_dir_all(&case).expect("dir");
        let weights = case.join(format!("{name}.json"));
        let train = nidapbc()
            .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
            .arg("train")
            .args(plant)
            .args(["--seed", "11", "--until-solved"])
            .arg("--out")
            .arg(&weights)
            .output()
            .expect("train");
        assert!(
            train.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&train.stderr)
        );
        let model =
            from_json_any(&std::fs::read_to_string(&weights).expect("weights")).expect("a model");
        let generated = export(&weights, &case.join("controller.c"), &[]);
        let binary = build_harness(&case.join("build"), &generated, &STRICT_FLAGS).expect("builds");
        let mut config = SimConfig {
            dt_s: 0.01,
            t_end_s: 20.0,
            torque_limit: None,
            record_every: 1,
        };
        match &model {
            AnyModel::Full(full) => loop_through_c(name, full.as_ref(), &binary, &config),
            AnyModel::Under(under) => {
                config.t_end_s = model.check_sim().t_end_s;
                loop_through_c(name, under.as_ref(), &binary, &config);
            }
        }
    }
}
