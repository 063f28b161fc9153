//! The underactuated plants of SPEC §9: exact plant derivatives, the
//! analytic IDA-PBC solutions (both matching residuals vanish; the closed
//! loop reaches x*), exact training gradients, training to a pass, and the
//! weights file.

mod common;

use nidapbc_core::check::under::{check, simulate, UnderCheckConfig, UnderCheckJob};
use nidapbc_core::check::verdict::FINAL_STATE_TOLERANCE;
use nidapbc_core::closed_loop::{settling_time, Controller};
use nidapbc_core::family::AnyModel;
use nidapbc_core::job::Job;
use nidapbc_core::nn::rng::{seeded_rng, uniform01};
use nidapbc_core::under::design::{check_initial_states, InertiaDesign, UnderDesign};
use nidapbc_core::under::model::UnderModel;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::shaping::{
    analytic_v_d, fixed_shaping, kinetic_residual, potential_residual, PlantAt,
};
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights::common::WeightsError;
use nidapbc_core::weights::under as file;
use nidapbc_core::weights::{self, full};

fn plants() -> [UnderPlant; 2] {
    [UnderPlant::inertia_wheel(), UnderPlant::ball_beam()]
}

fn random_q(design: &UnderDesign, rng: &mut rand_chacha::ChaCha8Rng) -> [f64; 2] {
    let mut q = [0.0; 2];
    for (i, v) in q.iter_mut().enumerate() {
        *v = design.q_min[i] + uniform01(rng) * (design.q_max[i] - design.q_min[i]);
    }
    q
}

#[test]
fn plant_gradient_and_hessian_match_central_differences() {
    let mut rng = seeded_rng(3);
    for plant in plants() {
        let design = UnderDesign::default_for(&plant);
        let system = plant.plant();
        for _ in 0..20 {
            let q = random_q(&design, &mut rng);
            let x = [
                q[0],
                q[1],
                2.0 * uniform01(&mut rng) - 1.0,
                2.0 * uniform01(&mut rng) - 1.0,
            ];
            let e = system.energy(&x);
            let h = 1e-5;
            for j in 0..4 {
                let mut plus = x;
                let mut minus = x;
                plus[j] += h;
                minus[j] -= h;
                let fd = (system.hamiltonian(&plus) - system.hamiltonian(&minus)) / (2.0 * h);
                assert!(
                    (fd - e.h_grad[j]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{}: ∂H/∂x{j}",
                    plant.name()
                );
                let g_plus = system.energy_grad(&plus);
                let g_minus = system.energy_grad(&minus);
                for i in 0..4 {
                    let fd = (g_plus[i] - g_minus[i]) / (2.0 * h);
                    assert!(
                        (fd - e.h_hess[(i, j)]).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{}: ∂²H/∂x{i}∂x{j}: {fd} vs {}",
                        plant.name(),
                        e.h_hess[(i, j)]
                    );
                }
            }
            // ṗ = −∂H/∂q + G u: the input enters through G only.
            let u = 0.7;
            let with = system.dynamics(&x, &[u]);
            let without = system.dynamics(&x, &[0.0]);
            let g = plant.g();
            assert!((with[2] - without[2] - g[0] * u).abs() < 1e-12);
            assert!((with[3] - without[3] - g[1] * u).abs() < 1e-12);
            assert!((plant.g_perp().dot(&g)).abs() < 1e-15, "G⊥ G = 0");
        }
    }
}

#[test]
fn analytic_designs_make_both_matching_residuals_vanish() {
    let mut rng = seeded_rng(7);
    let mut wheel_designs = vec![UnderDesign::default_for(&UnderPlant::inertia_wheel())];
    for (a1, a2, a3) in [(1.0, -2.0, 8.0), (2.0, -3.0, 6.0)] {
        let mut d = UnderDesign::default_for(&UnderPlant::inertia_wheel());
        d.inertia = InertiaDesign::Constant { a1, a2, a3 };
        wheel_designs.push(d);
    }
    let cases: Vec<(UnderPlant, UnderDesign)> = wheel_designs
        .into_iter()
        .map(|d| (UnderPlant::inertia_wheel(), d))
        .chain([(
            UnderPlant::ball_beam(),
            UnderDesign::default_for(&UnderPlant::ball_beam()),
        )])
        .collect();
    for (plant, design) in cases {
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let q = random_q(&design, &mut rng);
            let at = PlantAt::new(&plant, &q);
            let shaping = fixed_shaping(&plant, &design, &q).expect("a fixed M_d");
            let (_, grad, _) = analytic_v_d(&plant, &design, &q).expect("an analytic V_d");
            let scale = at.v_grad.norm() + 1.0;
            worst = worst.max(potential_residual(&at, &shaping, [grad[0], grad[1]]).abs() / scale);
            for p in [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.3, -2.0]] {
                worst = worst.max(kinetic_residual(&at, &shaping, p).abs());
            }
        }
        assert!(worst < 1e-12, "{}: residual {worst:e}", plant.name());
        // The analytic V_d's gradient and Hessian are its derivatives.
        for _ in 0..20 {
            let q = random_q(&design, &mut rng);
            let (_, grad, hess) = analytic_v_d(&plant, &design, &q).expect("V_d");
            let h = 1e-6;
            for j in 0..2 {
                let mut plus = q;
                let mut minus = q;
                plus[j] += h;
                minus[j] -= h;
                let vp = analytic_v_d(&plant, &design, &plus).expect("V_d");
                let vm = analytic_v_d(&plant, &design, &minus).expect("V_d");
                assert!(((vp.0 - vm.0) / (2.0 * h) - grad[j]).abs() < 1e-6);
                for i in 0..2 {
                    assert!(((vp.1[i] - vm.1[i]) / (2.0 * h) - hess[(i, j)]).abs() < 1e-5);
                }
            }
        }
        let (v_star, _, _) = analytic_v_d(&plant, &design, &[0.0, 0.0]).expect("V_d");
        assert!(v_star.abs() < 1e-15, "V_d(q*) = 0");
    }
}

fn untrained(plant: UnderPlant, design: UnderDesign) -> UnderModel {
    let config = UnderTrainConfig::default_for(&design);
    UnderTrainer::new(plant, design, config)
        .expect("a valid design")
        .model()
}

#[test]
fn analytic_wheel_reaches_x_star_from_the_nine_states_within_60_s() {
    let plant = UnderPlant::inertia_wheel();
    let model = untrained(plant.clone(), UnderDesign::default_for(&plant));
    let config = UnderCheckConfig::default_for(&plant);
    assert_eq!(
        config.initial_states,
        check_initial_states(&UnderPlant::inertia_wheel())
    );
    assert_eq!(config.initial_states.len(), 9);
    let runs = simulate(
        &model,
        Controller::Baseline,
        &config.initial_states,
        &config.sim,
    );
    for (x0, run) in config.initial_states.iter().zip(&runs) {
        let settled = settling_time(&model, run, FINAL_STATE_TOLERANCE);
        assert!(
            settled.is_some_and(|t| t <= 60.0),
            "from {x0:?}: {settled:?}"
        );
        let last = run.x.last().expect("a trajectory");
        assert!(
            last.iter().all(|v| v.abs() < 1e-2),
            "member j = 0 of the family: {last:?}"
        );
    }
}

#[test]
fn analytic_ball_beam_settles_with_the_documented_gains() {
    let plant = UnderPlant::ball_beam();
    let design = UnderDesign::default_for(&plant);
    assert_eq!(design.k_v, 150.0, "the file's K_v");
    assert!(
        plant.params().contains(&("kp".to_string(), 5.0)),
        "the file's k_p"
    );
    let model = untrained(plant.clone(), design.clone());
    let config = UnderCheckConfig::default_for(&plant);
    let runs = simulate(
        &model,
        Controller::Baseline,
        &config.initial_states,
        &config.sim,
    );
    for (x0, run) in config.initial_states.iter().zip(&runs) {
        let settled = settling_time(&model, run, FINAL_STATE_TOLERANCE);
        assert!(
            settled.is_some_and(|t| t < 25.0),
            "from {x0:?}: {settled:?}"
        );
    }
    // SPEC §9's gains k_p = K_v = 1 are matched but do not settle in 40 s.
    let mut slow = design;
    slow.k_v = 1.0;
    let mut slow_plant = plant;
    assert!(slow_plant.set_param("kp", 1.0), "k_p is the file's");
    let slow_model = untrained(slow_plant, slow);
    let runs = simulate(
        &slow_model,
        Controller::Baseline,
        &config.initial_states[..1],
        &config.sim,
    );
    assert!(settling_time(&slow_model, &runs[0], FINAL_STATE_TOLERANCE).is_none());
}

/// The loss's gradient (from the rows' exact Jacobian) against central
/// differences of the loss.
fn assert_gradient_matches(plant: UnderPlant, design: UnderDesign) {
    let mut config = UnderTrainConfig::default_for(&design);
    config.points = 24;
    config.network.hidden = vec![6, 5];
    let mut trainer = UnderTrainer::new(plant.clone(), design, config).expect("valid");
    // A few iterations first so that no term sits at zero by accident.
    for _ in 0..3 {
        trainer.step();
    }
    let worst = common::worst_under_gradient_error(&mut trainer);
    assert!(
        worst < 1e-4,
        "{}: worst relative gradient error {worst:e}",
        plant.name()
    );
}

#[test]
fn training_gradients_match_central_differences() {
    let wheel = UnderPlant::inertia_wheel();
    assert_gradient_matches(wheel.clone(), UnderDesign::default_for(&wheel));
    let beam = UnderPlant::ball_beam();
    assert_gradient_matches(beam.clone(), UnderDesign::default_for(&beam));
    let mut learned = UnderDesign::default_for(&beam);
    learned.inertia = InertiaDesign::Learned {
        m_d11_star: 50f64.sqrt(),
    };
    assert_gradient_matches(beam, learned);
}

fn trained(plant: UnderPlant, design: UnderDesign, seed: u64) -> UnderModel {
    let mut config = UnderTrainConfig::default_for(&design);
    config.seed = seed;
    let mut trainer = UnderTrainer::new(plant, design, config).expect("valid");
    trainer.run();
    assert!(
        trainer.last_terms().total < trainer.history()[0].terms.total * 1e-3,
        "the loss falls a thousandfold"
    );
    trainer.model()
}

#[test]
fn the_wheel_trains_to_a_pass_for_the_paper_m_d_and_two_others() {
    let plant = UnderPlant::inertia_wheel();
    for (seed, (a1, a2, a3)) in [
        (11, (1.0, -1.5, 6.0)),
        (12, (1.0, -2.0, 8.0)),
        (13, (2.0, -3.0, 6.0)),
    ] {
        let mut design = UnderDesign::default_for(&plant);
        design.inertia = InertiaDesign::Constant { a1, a2, a3 };
        let model = trained(plant.clone(), design, seed);
        let config = UnderCheckConfig {
            basin_grid: 0,
            ..UnderCheckConfig::default_for(&plant)
        };
        let report = check(&model, &config);
        assert!(
            report.passed,
            "M_d = ({a1}, {a2}, {a3}):\n{}",
            report.lines().join("\n")
        );
        for case in &report.cases {
            let (neural, analytic) = (
                case.settling_time_s.expect("settles"),
                case.analytic_settling_time_s.expect("the baseline settles"),
            );
            assert!(
                neural <= 1.5 * analytic.max(0.1),
                "{:?}: {neural} s against {analytic} s",
                case.x0
            );
        }
    }
}

#[test]
fn the_ball_and_beam_with_analytic_m_d_trains_to_a_pass() {
    let plant = UnderPlant::ball_beam();
    let model = trained(plant.clone(), UnderDesign::default_for(&plant), 5);
    let report = check(&model, &UnderCheckConfig::default_for(&plant));
    assert!(report.passed, "{}", report.lines().join("\n"));
}

#[test]
fn the_check_in_pieces_equals_the_check_at_once() {
    let plant = UnderPlant::inertia_wheel();
    let model = untrained(plant.clone(), UnderDesign::default_for(&plant));
    let mut config = UnderCheckConfig::default_for(&plant);
    config.sim.t_end_s = 3.0;
    config.basin_grid = 3;
    let whole = check(&model, &config);
    let mut job = UnderCheckJob::new(model, config);
    let mut pieces = 0;
    while !job.advance(17) {
        pieces += 1;
        assert!((0.0..=1.0).contains(&job.progress()));
    }
    assert!(pieces > 4);
    assert_eq!(job.finish(), whole);
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let plant = UnderPlant::ball_beam();
    let design = UnderDesign::default_for(&plant);
    let run = || {
        let mut config = UnderTrainConfig::default_for(&design);
        config.max_iterations = 15;
        let mut trainer = UnderTrainer::new(plant.clone(), design.clone(), config).expect("valid");
        trainer.run();
        trainer.model().theta
    };
    assert_eq!(run(), run());
}

#[test]
fn infeasible_designs_are_refused_with_the_reason() {
    let plant = UnderPlant::inertia_wheel();
    let mut design = UnderDesign::default_for(&plant);
    for ((a1, a2, a3), phrase) in [
        ((1.0, 1.0, 6.0), "no V_d has a minimum"),
        ((1.0, -1.5, 2.0), "positive definite"),
        ((-1.0, -1.5, 6.0), "positive definite"),
        ((f64::NAN, -1.5, 6.0), "non-finite"),
    ] {
        design.inertia = InertiaDesign::Constant { a1, a2, a3 };
        let error = design.validate(&plant).expect_err("infeasible");
        assert!(
            error.to_string().contains(phrase),
            "({a1}, {a2}, {a3}): {error}"
        );
        assert!(UnderTrainer::new(
            plant.clone(),
            design.clone(),
            UnderTrainConfig::default_for(&design)
        )
        .is_err());
    }
    let mut negative = UnderDesign::default_for(&plant);
    negative.k_v = -1.0;
    assert!(negative
        .validate(&plant)
        .expect_err("K_v < 0")
        .to_string()
        .contains("K_v"));
    // The wheel's M_d on the ball and beam is refused, not trained.
    let beam = UnderPlant::ball_beam();
    let design = UnderDesign::default_for(&plant);
    assert!(design.validate(&beam).is_err());
}

#[test]
fn weights_files_round_trip_and_old_files_still_load() {
    let beam = UnderPlant::ball_beam();
    let mut learned = UnderDesign::default_for(&beam);
    learned.inertia = InertiaDesign::Learned { m_d11_star: 7.0 };
    let wheel = UnderPlant::inertia_wheel();
    for model in [
        trained(wheel.clone(), UnderDesign::default_for(&wheel), 1),
        untrained(beam, learned),
    ] {
        let text = file::to_json(&model);
        let back = match weights::from_json_any(&text).expect("reads") {
            AnyModel::Under(back) => *back,
            AnyModel::Full(_) => panic!("read as a fully actuated model"),
        };
        assert_eq!(file::to_json(&back), text, "re-export is identical");
        let states: Vec<f64> = [[0.3, -1.0, 0.2, 0.1], [-2.0, 0.5, -0.4, 0.0]].concat();
        let (mut ev, mut ev_back) = (model.evaluator(), back.evaluator());
        for (a, b) in model
            .controls(&mut ev, Controller::Neural, &states)
            .iter()
            .zip(back.controls(&mut ev_back, Controller::Neural, &states))
        {
            assert!(
                (a.0 - b.0).abs() < 1e-9 * (1.0 + a.0.abs())
                    && (a.1 - b.1).abs() < 1e-9 * (1.0 + a.1.abs())
            );
        }
        // The reader for the paper's plants names what the file is.
        let error = full::from_json(&text).expect_err("not a paper plant");
        assert!(matches!(error, WeightsError::OtherFamily(..)), "{error}");
        // Damaged files are refused with a message.
        let mut value: serde_json::Value = serde_json::from_str(&text).expect("json");
        value["system"]["input_matrix"] = serde_json::json!([[1.0], [0.0]]);
        assert!(file::from_json(&value.to_string()).is_err());
        let mut value: serde_json::Value = serde_json::from_str(&text).expect("json");
        value["design"]["k_v"] = serde_json::json!(-1.0);
        let error = file::from_json(&value.to_string()).expect_err("K_v < 0 is refused");
        assert!(error.to_string().contains("K_v"), "{error}");
        let mut value: serde_json::Value = serde_json::from_str(&text).expect("json");
        value["v_d"]["layers"][0]["bias"] = serde_json::json!([1.0]);
        assert!(file::from_json(&value.to_string()).is_err());
        for cut in [0, text.len() / 3, text.len() - 2] {
            assert!(weights::from_json_any(&text[..cut]).is_err());
        }
    }
    // A file of the paper's plants reads as before, through either reader.
    let pendulum = common::trained_steps(nidapbc_core::plant::System::pendulum(), 32, 2);
    let text = full::to_json(&pendulum);
    match weights::from_json_any(&text) {
        Ok(AnyModel::Full(back)) => assert_eq!(full::to_json(&back), text),
        other => panic!("a pendulum file: {other:?}"),
    }
}

#[test]
fn the_fully_learned_ball_and_beam_matches_and_passes() {
    let plant = UnderPlant::ball_beam();
    let mut design = UnderDesign::default_for(&plant);
    design.inertia = InertiaDesign::Learned {
        m_d11_star: 50f64.sqrt(),
    };
    let mut config = UnderTrainConfig::default_for(&design);
    config.points = 384;
    config.max_iterations = 260;
    let mut trainer = UnderTrainer::new(plant.clone(), design, config).expect("valid");
    trainer.run();
    let model = trainer.model();
    let report = check(
        &model,
        &UnderCheckConfig {
            basin_grid: 0,
            ..UnderCheckConfig::default_for(&plant)
        },
    );
    assert!(report.passed, "{}", report.lines().join("\n"));
    let kinetic = report
        .kinetic_relative_rms
        .expect("the kinetic residual is measured");
    assert!(kinetic < 1e-2, "{kinetic}");
    // M_d really varies with q (it is learned, not the constant start).
    let mut ev = model.evaluator();
    let values = model.point_values(&mut ev, &[0.0, 0.0, 2.5, 0.0]);
    let (at_0, at_2) = (values[0].shaping.m_d, values[1].shaping.m_d);
    assert!(
        (at_2[1][1] - at_0[1][1]).abs() > 0.05 * at_0[1][1],
        "{at_0:?} {at_2:?}"
    );
}

/// A weights file of the wheel from before it was a plant file (`system`
/// named `inertia_wheel` with `i1`, `i2`, `m3`, no `plant`) loads as the
/// shipped file with those numbers: the same plant, design and controller.
#[test]
fn a_wheel_weights_file_from_before_its_plant_file_loads_to_the_same_controller() {
    let mut wheel = UnderPlant::inertia_wheel();
    assert!(wheel.set_param("m3", 8.0) && wheel.set_param("i1", 0.12));
    let design = UnderDesign::default_for(&wheel);
    let model = untrained(wheel, design);
    let mut old: serde_json::Value = serde_json::from_str(&file::to_json(&model)).expect("JSON");
    let system = old["system"].as_object_mut().expect("a system");
    assert_eq!(system["name"], "file");
    system.insert("name".into(), "inertia_wheel".into());
    system
        .remove("plant")
        .expect("the new file embeds its plant");
    let back = match weights::from_json_any(&old.to_string()).expect("reads") {
        AnyModel::Under(back) => *back,
        AnyModel::Full(_) => panic!("read as a fully actuated model"),
    };
    assert_eq!(back.plant, model.plant);
    assert_eq!(back.design, model.design);
    let states: Vec<f64> = [[0.3, -1.0, 0.2, 0.1], [-2.0, 0.5, -0.4, 0.0]].concat();
    for controller in [Controller::Neural, Controller::Baseline] {
        let (mut ev, mut ev_back) = (model.evaluator(), back.evaluator());
        let ours = model.controls(&mut ev, controller, &states);
        let theirs = back.controls(&mut ev_back, controller, &states);
        for (a, b) in ours.iter().zip(&theirs) {
            // The networks' weights go through JSON text (as in
            // weights_files_round_trip_and_old_files_still_load).
            assert!(
                (a.0 - b.0).abs() <= 1e-12 * (1.0 + a.0.abs())
                    && (a.1 - b.1).abs() <= 1e-12 * (1.0 + a.1.abs()),
                "{controller:?}: {a:?} against {b:?}"
            );
        }
    }
    // A parameter the wheel's file refuses is named.
    old["system"]["params"]["i2"] = serde_json::json!(-1.0);
    let error = weights::from_json_any(&old.to_string()).expect_err("I2 < 0");
    assert!(error.to_string().contains("i2"), "{error}");
}
