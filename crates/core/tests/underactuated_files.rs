//! Underactuated plant files through the underactuated method: the
//! cart-pole file trains (exact gradients), its LQR baseline solves the
//! Riccati equation of the plant's exact linearisation and brings the real
//! plant to `x*`, its model round-trips through the weights file, and
//! files the method cannot take are refused with the reason.

mod common;

use nalgebra::{DMatrix, DVector};
use nidapbc_core::check::under::{simulate, UnderCheckConfig};
use nidapbc_core::check::verdict::FINAL_STATE_TOLERANCE;
use nidapbc_core::closed_loop::{ClosedLoop, Controller};
use nidapbc_core::family::AnyModel;
use nidapbc_core::lqr;
use nidapbc_core::plant::MechanicalSystem;
use nidapbc_core::plant_file::{shipped, FilePlant, SHIPPED};
use nidapbc_core::under::design::UnderDesign;
use nidapbc_core::under::model::UnderModel;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights;

fn shipped_text(name: &str) -> &'static str {
    SHIPPED
        .iter()
        .find(|(file, _)| *file == name)
        .expect("shipped")
        .1
}

/// The cart-pole as a file without a known solution (its `[baseline]`
/// cut out): the plant the learned `M_d` and the LQR baseline are for.
fn cart_pole() -> UnderPlant {
    let text = shipped_text("cart_pole");
    let (head, rest) = text.split_once("[baseline]").expect("a known solution");
    let tail = &rest[rest.find("[check]").expect("a [check] after it")..];
    let file = FilePlant::from_toml(&format!("{head}{tail}")).expect("a valid file");
    assert!(file.baseline().is_none(), "the known solution is cut out");
    UnderPlant::from_file(file).expect("the method takes it")
}

/// The shipped cart-pole's known solution (Acosta et al.'s construction,
/// docs/METHOD.md §11) solves both matching equations exactly: on 1,000
/// points of Ω both residuals vanish to rounding, while without its J2 the
/// kinetic one does not; `M_d` is positive definite there, and the check's
/// runs from every published state reach `x*` under it without a force
/// limit, but not the ±1.0 rad ones under the basins' 20 N.
#[test]
fn the_cart_pole_s_known_solution_solves_the_matching_equations() {
    use nidapbc_core::under::design::InertiaDesign;
    use nidapbc_core::under::shaping::{
        analytic_v_d, fixed_shaping, kinetic_residual, potential_residual, PlantAt,
    };
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    let plant = UnderPlant::from_file(shipped("cart_pole").expect("shipped")).expect("m = 1");
    let design = UnderDesign::default_for(&plant);
    assert_eq!(design.inertia, InertiaDesign::FileBaseline);
    assert_eq!(design.k_v, 1250.0, "the file's K_v");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(25);
    let mut uniform =
        |lo: f64, hi: f64| lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1_u64 << 53) as f64;
    let mut worst_without_j2 = 0.0_f64;
    for _ in 0..1000 {
        let q = [uniform(-2.0, 2.0), uniform(-1.2, 1.2)];
        let at = PlantAt::new(&plant, &q);
        let shaping = fixed_shaping(&plant, &design, &q).expect("the file's shaping");
        let eig = nalgebra::Matrix2::from_fn(|i, j| shaping.m_d[i][j]).symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "M_d at {q:?}: {eig}");
        let (_, v_d_grad, _) = analytic_v_d(&plant, &design, &q).expect("the file's V_d");
        let potential = potential_residual(&at, &shaping, [v_d_grad[0], v_d_grad[1]]);
        let scale = 1.0 + at.v_grad.norm();
        assert!(
            potential.abs() < 1e-12 * scale,
            "potential {potential:e} at {q:?}"
        );
        let mut without_j2 = shaping;
        without_j2.j2_coef = [0.0, 0.0];
        for p in [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]] {
            let kinetic = kinetic_residual(&at, &shaping, p);
            assert!(
                kinetic.abs() < 1e-9,
                "kinetic {kinetic:e} at {q:?}, p {p:?}"
            );
            worst_without_j2 = worst_without_j2.max(kinetic_residual(&at, &without_j2, p).abs());
        }
    }
    assert!(
        worst_without_j2 > 1.0,
        "J2 does the work: {worst_without_j2}"
    );

    // The floor rows' exact gradient (the random V_d is below its floor
    // at most points).
    let mut trainer = small_trainer(plant.clone());
    assert!(
        trainer.model().design.weights.floor > 0.0,
        "the floor is on"
    );
    trainer.step();
    assert!(trainer.last_terms().floor > 0.0, "the floor is active");
    let worst = common::worst_under_gradient_error(&mut trainer);
    assert!(worst < 1e-4, "worst relative gradient error {worst:e}");

    let model = trainer.model();
    let config = UnderCheckConfig::default_for(&plant);
    let states = config.initial_states.clone();
    assert_eq!(states.len(), 12);
    for (x0, run) in states
        .iter()
        .zip(simulate(&model, Controller::Baseline, &states, &config.sim))
    {
        let end = run.x.last().expect("a state");
        assert!(
            end.iter().map(|v| v * v).sum::<f64>().sqrt() < FINAL_STATE_TOLERANCE,
            "from {x0:?} the known solution ends at {end:?}"
        );
    }
    let mut limited = config.sim.clone();
    limited.torque_limit = config.basin_torque_limit;
    let far: Vec<Vec<f64>> = states
        .iter()
        .filter(|x| x[1].abs() > 0.9)
        .cloned()
        .collect();
    assert_eq!(far.len(), 4);
    for run in simulate(&model, Controller::Baseline, &far, &limited) {
        let end = run.x.last().expect("a state");
        let reached = run.failure.is_none()
            && end.iter().map(|v| v * v).sum::<f64>().sqrt() < FINAL_STATE_TOLERANCE;
        assert!(!reached, "20 N cannot catch the pole at 1.0 rad: {end:?}");
    }
}

fn small_trainer(plant: UnderPlant) -> UnderTrainer {
    let design = UnderDesign::default_for(&plant);
    let mut config = UnderTrainConfig::default_for(&design);
    config.points = 24;
    config.network.hidden = vec![6, 5];
    UnderTrainer::new(plant, design, config).expect("a valid design")
}

#[test]
fn the_cart_pole_file_trains_with_exact_gradients() {
    let mut trainer = small_trainer(cart_pole());
    assert!(trainer.model().design.learns_inertia(), "M_d is learned");
    for _ in 0..3 {
        trainer.step();
    }
    let worst = common::worst_under_gradient_error(&mut trainer);
    assert!(worst < 1e-4, "worst relative gradient error {worst:e}");
    let first = trainer.history()[0].terms.total;
    for _ in 0..20 {
        trainer.step();
    }
    assert!(
        trainer.last_terms().total < 0.1 * first,
        "the loss falls: {first:e} → {:e}",
        trainer.last_terms().total
    );
}

/// The shipped cart-pole trains to a pass of the solved check: `V_d`
/// learned beside the known `M_d`, `J2` (seed 0 passes after 240
/// Gauss–Newton iterations), every published state brought to `x*`, and
/// the check reports the LQR beside the known solution.
#[test]
fn the_cart_pole_trains_beside_its_known_solution_to_a_pass() {
    use nidapbc_core::check::under::passes;

    let plant = UnderPlant::from_file(shipped("cart_pole").expect("shipped")).expect("m = 1");
    let design = UnderDesign::default_for(&plant);
    let config = UnderTrainConfig::default_for(&design);
    let budget = config.max_iterations;
    let mut trainer = UnderTrainer::new(plant.clone(), design, config).expect("valid");
    let check_config = UnderCheckConfig {
        basin_grid: 3,
        ..UnderCheckConfig::default_for(&plant)
    };
    let report = loop {
        let more = (0..20).all(|_| trainer.step());
        if let Some(report) = passes(&trainer.model(), &check_config) {
            break report;
        }
        assert!(more, "no pass within {budget} iterations");
    };
    assert_eq!(report.baseline, "known solution");
    assert_eq!(report.cases.len(), 12);
    assert!(report
        .cases
        .iter()
        .all(|c| c.passed && c.analytic_settling_time_s.is_some() && c.lqr_peak_input.is_some()));
    let lqr = report.lqr_max_real_eig.expect("the LQR's slowest mode");
    assert!((lqr + 0.8175).abs() < 1e-3, "LQR {lqr}");
    assert!(report.lqr_basin_fraction.is_some() && report.basin_lqr.len() == 9);
    // The LQR misses the states at 1.0 rad (it asks for 160 N and loses
    // the pole); the learned and the known solution bring them back.
    let far: Vec<_> = report
        .cases
        .iter()
        .filter(|c| c.x0[1].abs() > 0.9)
        .collect();
    assert!(far.iter().all(|c| c.lqr_settling_time_s.is_none()));
}

/// `ẋ = f(x, u)` of the plant: `q̇ = ∂H/∂p`, `ṗ = −∂H/∂q − D ∂H/∂p + G u`.
fn dynamics(plant: &dyn MechanicalSystem, x: &[f64], u: &[f64]) -> DVector<f64> {
    let n = plant.dof();
    let grad = plant.energy_grad(x);
    let dh_dp = grad.rows(n, n).into_owned();
    let force = plant.input_matrix() * DVector::from_column_slice(u);
    let mut f = DVector::zeros(2 * n);
    f.rows_mut(0, n).copy_from(&dh_dp);
    let p_dot = -grad.rows(0, n) - plant.damping() * &dh_dp + force;
    f.rows_mut(n, n).copy_from(&p_dot);
    f
}

#[test]
fn the_lqr_is_the_exact_linearisation_s_riccati_solution_and_stabilises_the_real_plant() {
    let plant = cart_pole();
    let file = plant.file_plant().clone();
    let (q_weight, r_weight) = lqr::default_weights(4, 1);
    let design = lqr::Lqr::design(&file, &[0.0, 0.0], q_weight.clone(), r_weight.clone())
        .expect("the cart-pole is stabilisable");
    // A and B against central differences of the nonlinear dynamics.
    let x_star = [0.0; 4];
    let h = 1e-6;
    let mut a_fd = DMatrix::zeros(4, 4);
    for j in 0..4 {
        let (mut plus, mut minus) = (x_star, x_star);
        plus[j] += h;
        minus[j] -= h;
        let column = (dynamics(&file, &plus, &[0.0]) - dynamics(&file, &minus, &[0.0])) / (2.0 * h);
        a_fd.set_column(j, &column);
    }
    let b_fd = (dynamics(&file, &x_star, &[h]) - dynamics(&file, &x_star, &[-h])) / (2.0 * h);
    assert!(
        (&design.a - &a_fd).norm() < 1e-6,
        "A {} vs {a_fd}",
        design.a
    );
    assert!((design.b.column(0) - b_fd).norm() < 1e-6, "B");
    // The Riccati residual vanishes and A − BK is Hurwitz.
    let p = &design.p;
    let residual = design.a.transpose() * p + p * &design.a
        - p * &design.b * r_weight.clone().try_inverse().expect("R") * design.b.transpose() * p
        + &q_weight;
    assert!(
        residual.norm() < 1e-8 * p.norm(),
        "CARE residual {}",
        residual.norm()
    );
    assert!(design
        .closed_loop()
        .complex_eigenvalues()
        .iter()
        .all(|e| e.re < 0.0));
    // On the real plant, through the model's baseline: to x* from the pole
    // at 0.3 rad, with the cart at 0 and at 0.5 m.
    let trainer = small_trainer(plant.clone());
    let model: UnderModel = trainer.model();
    let config = UnderCheckConfig::default_for(&plant);
    let x0s = vec![vec![0.0, 0.3, 0.0, 0.0], vec![0.5, 0.3, 0.0, 0.0]];
    for run in simulate(&model, Controller::Baseline, &x0s, &config.sim) {
        let end = run.x.last().expect("a state");
        let distance = end.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(
            distance < FINAL_STATE_TOLERANCE,
            "LQR ends at {end:?} after {} s",
            config.sim.t_end_s
        );
    }
}

#[test]
fn a_plant_file_model_round_trips_through_the_weights_file() {
    let mut trainer = small_trainer(cart_pole());
    for _ in 0..3 {
        trainer.step();
    }
    let model = trainer.model();
    let text = weights::under::to_json(&model);
    let back = match weights::from_json_any(&text).expect("reads") {
        AnyModel::Under(back) => *back,
        AnyModel::Full(_) => panic!("read as a fully actuated model"),
    };
    assert_eq!(
        back.plant, model.plant,
        "the plant file travels in the weights"
    );
    assert_eq!(
        weights::under::to_json(&back),
        text,
        "re-export is identical"
    );
    let states: Vec<f64> = [[0.3, -1.0, 0.2, 0.1], [-1.5, 0.5, -0.4, 0.0]].concat();
    let (mut ev, mut ev_back) = (model.evaluator(), back.evaluator());
    for controller in [Controller::Neural, Controller::Baseline] {
        let before = model.controls(&mut ev, controller, &states);
        let after = back.controls(&mut ev_back, controller, &states);
        for (a, b) in before.iter().zip(&after) {
            // The file stores the layers on unscaled q: equal to rounding.
            assert!(
                (a.0 - b.0).abs() < 1e-9 * (1.0 + a.0.abs())
                    && (a.1 - b.1).abs() < 1e-9 * (1.0 + a.1.abs()),
                "{a:?} vs {b:?}"
            );
        }
    }
    // A changed parameter travels too, and the file's formulas with it.
    let mut value: serde_json::Value = serde_json::from_str(&text).expect("json");
    value["system"]["params"]["mp"] = serde_json::json!(0.3);
    let heavier = weights::under::from_json(&value.to_string()).expect("reads");
    assert_eq!(
        heavier
            .plant
            .params()
            .iter()
            .find(|(n, _)| n == "mp")
            .map(|p| p.1),
        Some(0.3)
    );
}

fn cart_pole_with(find: &str, replace: &str) -> Result<FilePlant, String> {
    let text = shipped_text("cart_pole");
    assert!(text.contains(find), "{find}");
    FilePlant::from_toml(&text.replace(find, replace)).map_err(|e| e.to_string())
}

#[test]
fn files_the_method_cannot_take_are_refused_with_the_reason() {
    let moved =
        cart_pole_with(r#"q_star = ["0", "0"]"#, r#"q_star = ["0.5", "0"]"#).expect("a valid file");
    let error = UnderPlant::from_file(moved).expect_err("q* must be 0");
    assert!(error.to_string().contains("q* = 0"), "{error}");

    let error = cart_pole_with(
        "[0.0, 0.3, 0, 0], [0.0, -0.3, 0, 0]",
        "[0.0, 0.3, 0], [0.0, -0.3, 0, 0]",
    )
    .expect_err("a state of three numbers");
    assert!(error.contains("check.initial_states[0]"), "{error}");
    let error = cart_pole_with(
        "[0.0, 0.3, 0, 0], [0.0, -0.3, 0, 0]",
        "[0.0, 1.5, 0, 0], [0.0, -0.3, 0, 0]",
    )
    .expect_err("outside Ω");
    assert!(error.contains("inside domain.q_range"), "{error}");
    let error = cart_pole_with("horizon_s = 30.0", "horizon_s = -1.0").expect_err("negative");
    assert!(error.contains("check.horizon_s"), "{error}");
    let error =
        cart_pole_with("basin_input_limit = 20.0", "basin_input_limit = 0.0").expect_err("zero");
    assert!(error.contains("check.basin_input_limit"), "{error}");
    let error =
        cart_pole_with("basin_input_limit = 20.0", "input_limit = -1.0").expect_err("negative");
    assert!(error.contains("check.input_limit"), "{error}");
    let config = UnderCheckConfig::default_for(&cart_pole());
    assert_eq!(
        config.sim.torque_limit, None,
        "the runs report their peak force"
    );
    assert_eq!(
        config.basin_torque_limit,
        Some(20.0),
        "the file's force limit is the basins'"
    );
    let limited =
        cart_pole_with("basin_input_limit = 20.0", "input_limit = 15.0").expect("a valid file");
    assert_eq!(
        limited.check_basin_input_limit(),
        Some(15.0),
        "without its own key the basins take the runs' limit"
    );
    let error = cart_pole_with(r#"links = ["l"]"#, r#"links = ["l", "l"]"#).expect_err("two links");
    assert!(error.contains("drawing.links"), "{error}");
}

/// A user's wheel: the shipped file without its `[design]` (nothing in it
/// names the wheel's solution), given the paper's constant `M_d` (SPEC §9),
/// finds the closed-form `V_d` from its formulas (constant `M`, `V` of `q1`
/// alone) as its baseline and trains through the general method to a pass
/// of the solved check, as the shipped wheel does with its `[design]`.
#[test]
fn a_wheel_file_without_its_design_finds_the_closed_form_baseline_and_passes() {
    use nidapbc_core::check::under::check;
    use nidapbc_core::under::design::{InertiaDesign, UnderWeights};

    let mut text = shipped("inertia_wheel").expect("shipped").file().clone();
    text.design = None;
    text.name = "My wheel".into();
    let plant = UnderPlant::from_file(FilePlant::new(text).expect("valid")).expect("the method");
    let mut design = UnderDesign::default_for(&plant);
    assert!(design.learns_inertia(), "without [design] M_d is learned");
    assert!(
        design.baseline_is_lqr(&plant),
        "and the baseline is the LQR"
    );
    design.inertia = InertiaDesign::Constant {
        a1: 1.0,
        a2: -1.5,
        a3: 6.0,
    };
    design.k_v = 10.0;
    // The learned design's c is half the curvature its start holds.
    design.c = 0.05;
    design.baseline_gain = 0.1;
    design.weights = UnderWeights::default();
    assert_eq!(
        design,
        UnderDesign::default_for(&UnderPlant::inertia_wheel()),
        "the shipped file's [design] is this design"
    );
    assert!(!design.baseline_is_lqr(&plant), "a closed form exists");
    design.validate(&plant).expect("the paper's M_d is valid");
    let mut config = UnderTrainConfig::default_for(&design);
    config.max_iterations = 80;
    let mut trainer = UnderTrainer::new(plant.clone(), design, config).expect("valid");
    trainer.run();
    let report = check(&trainer.model(), &UnderCheckConfig::default_for(&plant));
    assert!(report.passed, "{}", report.lines().join("\n"));
    assert_eq!(report.baseline, "analytic");
    assert_eq!(report.cases.len(), 9, "the file's [check] states");

    // A constant M_d cannot match the cart-pole's kinetic equation.
    let mut constant = UnderDesign::default_for(&cart_pole());
    constant.inertia = InertiaDesign::Constant {
        a1: 1.0,
        a2: -0.5,
        a3: 1.0,
    };
    let error = constant.validate(&cart_pole()).expect_err("M(q) varies");
    assert!(error.to_string().contains("learn M_d"), "{error}");
    // Nor can an M_d that gives V_d no minimum on the wheel.
    let mut wrong = UnderDesign::default_for(&plant);
    wrong.inertia = InertiaDesign::Constant {
        a1: 1.0,
        a2: 0.5,
        a3: 6.0,
    };
    let error = wrong.validate(&plant).expect_err("a1 + a2 > 0");
    assert!(
        error.to_string().contains("no V_d has a minimum"),
        "{error}"
    );
}

/// The wheel's analytic solution as it was written out by hand (SPEC §9):
/// `V_d = I1 m3 / (a1 + a2) (cos q1 − 1) + (k/2) z²`, `z = q2 + γ2 q1`,
/// `γ2 = −I1 (a2 + a3) / (I2 (a1 + a2))`, with its gradient and Hessian.
fn wheel_v_d_by_hand(
    [i1, i2, m3]: [f64; 3],
    [a1, a2, a3]: [f64; 3],
    k: f64,
    q: [f64; 2],
) -> (f64, [f64; 2], [[f64; 2]; 2], f64) {
    let gamma2 = -i1 * (a2 + a3) / (i2 * (a1 + a2));
    let amp = i1 * m3 / (a1 + a2);
    let z = q[1] + gamma2 * q[0];
    let (s, c) = q[0].sin_cos();
    (
        amp * (c - 1.0) + 0.5 * k * z * z,
        [-amp * s + k * z * gamma2, k * z],
        [
            [-amp * c + k * gamma2 * gamma2, k * gamma2],
            [k * gamma2, k],
        ],
        gamma2,
    )
}

/// The closed-form `V_d` found from a plant file's formulas is the wheel's
/// analytic solution written out by hand, for the paper's and other `M_d`,
/// parameters and gains, to 1e-12 at 1,000 points of Ω; its equilibria are
/// the wheel's family `(2πj, −2πjγ2)`. A potential of `q1` that is not
/// periodic (a torsion spring added) keeps the closed form, which still
/// solves the potential PDE, with `q*` its one equilibrium; a potential of
/// both coordinates has none (the LQR is then the baseline).
#[test]
fn the_closed_form_v_d_of_a_plant_file_is_the_wheel_s_analytic_solution() {
    use nidapbc_core::under::design::InertiaDesign;
    use nidapbc_core::under::shaping::{analytic_v_d, fixed_shaping, potential_residual, PlantAt};

    let mut rng = nidapbc_core::nn::rng::seeded_rng(11);
    let mut uniform =
        |lo: f64, hi: f64| lo + (hi - lo) * nidapbc_core::nn::rng::uniform01(&mut rng);
    for (params, m_d, k) in [
        ([0.1, 0.2, 10.0], [1.0, -1.5, 6.0], 0.1),
        ([0.1, 0.2, 10.0], [2.0, -3.0, 6.0], 0.5),
        ([0.3, 0.05, 4.0], [1.0, -2.0, 8.0], 2.0),
    ] {
        let mut plant = UnderPlant::inertia_wheel();
        for (name, value) in ["i1", "i2", "m3"].iter().zip(params) {
            assert!(plant.set_param(name, value), "{name}");
        }
        let mut design = UnderDesign::default_for(&plant);
        design.inertia = InertiaDesign::Constant {
            a1: m_d[0],
            a2: m_d[1],
            a3: m_d[2],
        };
        design.baseline_gain = k;
        design.validate(&plant).expect("valid");
        let closed_form = design.closed_form(&plant).expect("a closed form");
        let mut worst: f64 = 0.0;
        let mut gamma2 = f64::NAN;
        for _ in 0..1000 {
            let q = [uniform(-3.1, 3.1), uniform(-12.0, 12.0)];
            let (v, grad, hess) = analytic_v_d(&plant, &design, &q).expect("V_d");
            let (v_ref, grad_ref, hess_ref, g2) = wheel_v_d_by_hand(params, m_d, k, q);
            gamma2 = g2;
            let scale = 1.0 + v_ref.abs();
            worst = worst.max((v - v_ref).abs() / scale);
            for i in 0..2 {
                worst = worst.max((grad[i] - grad_ref[i]).abs() / scale);
                for j in 0..2 {
                    worst = worst.max((hess[(i, j)] - hess_ref[i][j]).abs() / scale);
                }
            }
        }
        assert!(worst < 1e-12, "{params:?} {m_d:?}: {worst:e}");
        assert!((closed_form.z_grad[0] - gamma2).abs() < 1e-12 * gamma2.abs());
        for turns in [-2.0, -1.0, 0.0, 1.0, 3.0] {
            let q1 = turns * std::f64::consts::TAU;
            let [e1, e2] = closed_form.nearest_equilibrium(&plant, &[q1 + 0.4, 5.0]);
            assert!(
                (e1 - q1).abs() < 1e-12 && (e2 + gamma2 * q1).abs() < 1e-9,
                "{turns}"
            );
        }
    }

    // The wheel on a torsion spring: V of q1 alone, not periodic.
    let with_potential = |potential: &str| {
        let mut text = shipped("inertia_wheel").expect("shipped").file().clone();
        text.parameters.0.push(("ks".into(), 2.0));
        text.energy.potential = potential.into();
        UnderPlant::from_file(FilePlant::new(text).expect("valid")).expect("the method")
    };
    let spring = with_potential("m3*(cos(q1) - 1) + ks*q1^2/2");
    let design = UnderDesign::default_for(&spring);
    let closed_form = design.closed_form(&spring).expect("V is of q1 alone");
    assert_eq!(
        closed_form.nearest_equilibrium(&spring, &[6.5, 1.0]),
        [0.0, 0.0]
    );
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let q = [uniform(-3.1, 3.1), uniform(-12.0, 12.0)];
        let at = PlantAt::new(&spring, &q);
        let shaping = fixed_shaping(&spring, &design, &q).expect("constant M_d");
        let (_, grad, _) = analytic_v_d(&spring, &design, &q).expect("V_d");
        worst = worst.max(
            potential_residual(&at, &shaping, [grad[0], grad[1]]).abs() / (1.0 + at.v_grad.norm()),
        );
    }
    assert!(worst < 1e-12, "the closed form solves the PDE: {worst:e}");
    // V of both coordinates: no closed form, the LQR.
    let coupled = with_potential("m3*(cos(q1) - 1) + ks*(q1 - q2)^2/2");
    let design = UnderDesign::default_for(&coupled);
    assert!(design.closed_form(&coupled).is_none());
    assert!(design.baseline_is_lqr(&coupled));
}

/// The acrobot file (torque at the elbow): the method takes it, its
/// linearised start exists, and its LQR brings the real plant to `x*`
/// from every initial state of its check (small offsets: the balancing
/// region is small, see plants/acrobot.toml).
#[test]
fn the_acrobot_file_has_a_start_and_its_lqr_balances_it_from_the_check_s_states() {
    let plant = UnderPlant::from_file(shipped("acrobot").expect("shipped")).expect("m = 1");
    let design = UnderDesign::default_for(&plant);
    assert!(design.learns_inertia(), "M(q) varies: M_d is learned");
    // Drawn as a two-link arm standing on its shoulder, of its links.
    assert_eq!(
        plant.file_plant().drawing(),
        (
            nidapbc_core::plant_file::DrawingKind::UprightChain,
            &[1.0, 1.0][..]
        )
    );
    let model = small_trainer(plant.clone()).model();
    let config = UnderCheckConfig::default_for(&plant);
    assert_eq!(config.sim.t_end_s, 30.0, "the file's horizon");
    let x0s = model.initial_states();
    assert_eq!(x0s.len(), 8);
    for (x0, run) in x0s
        .iter()
        .zip(simulate(&model, Controller::Baseline, &x0s, &config.sim))
    {
        let end = run.x.last().expect("a state");
        let distance = end.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(
            distance < FINAL_STATE_TOLERANCE,
            "LQR from {x0:?} ends at {end:?}"
        );
    }
}

/// A plant file's known solution (`[baseline]`) is the design and the
/// baseline: the ball and beam from its file carries Ortega et al.'s
/// `M_d`, `J2` and `V_d` as formulas, equal to their closed forms written
/// out here (values and exact derivatives, 1,000 points of Ω), and trains
/// to a pass of the solved check against that solution.
#[test]
fn the_ball_and_beam_from_its_file_trains_beside_its_known_solution_to_a_pass() {
    use nidapbc_core::check::under::check;
    use nidapbc_core::under::design::InertiaDesign;
    use nidapbc_core::under::shaping::{analytic_v_d, fixed_shaping};
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    let plant = UnderPlant::from_file(shipped("ball_beam").expect("shipped")).expect("the method");
    let design = UnderDesign::default_for(&plant);
    assert_eq!(
        design.inertia,
        InertiaDesign::FileBaseline,
        "the file's M_d"
    );
    assert_eq!(design.k_v, 150.0, "the file's K_v");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut uniform =
        |lo: f64, hi: f64| lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1_u64 << 53) as f64;
    let close = |what: &str, a: &[f64], b: &[f64]| {
        let scale = b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-13 * scale,
                "{what}: {a:?} against {b:?}"
            );
        }
    };
    for _ in 0..1000 {
        let q = [uniform(-3.0, 3.0), uniform(-1.0, 1.0)];
        let file = fixed_shaping(&plant, &design, &q).expect("the file's shaping");
        let reference = ortega_ball_beam(5.0, 9.81, 5.0, q);
        close("M_d", file.m_d.as_flattened(), reference.m_d.as_flattened());
        close(
            "∂M_d/∂q1",
            file.m_d_grad[0].as_flattened(),
            reference.m_d_q1.as_flattened(),
        );
        close("∂M_d/∂q2", file.m_d_grad[1].as_flattened(), &[0.0; 4]);
        close("J2", &file.j2_coef, &reference.j2_coef);
        let (v, grad, hess) = analytic_v_d(&plant, &design, &q).expect("the file's V_d");
        close("V_d", &[v], &[reference.v_d]);
        close("∇V_d", grad.as_slice(), &reference.v_d_grad);
        close("∇²V_d", hess.as_slice(), reference.v_d_hess.as_flattened());
    }

    let mut config = UnderTrainConfig::default_for(&design);
    // The budget it passed with before a file's known M_d had 600.
    config.max_iterations = 200;
    let mut trainer = UnderTrainer::new(plant.clone(), design, config).expect("valid");
    trainer.run();
    let report = check(&trainer.model(), &UnderCheckConfig::default_for(&plant));
    assert!(report.passed, "{}", report.lines().join("\n"));
    assert_eq!(report.baseline, "known solution", "the file's [baseline]");
    assert_eq!(report.cases.len(), 6, "the file's [check] states");
    assert!(
        report
            .cases
            .iter()
            .all(|c| c.analytic_settling_time_s.is_some()),
        "the known solution settles from every state"
    );

    // A file without a known solution cannot take the design.
    let mut borrowed = UnderDesign::default_for(&cart_pole());
    borrowed.inertia = InertiaDesign::FileBaseline;
    let error = borrowed.validate(&cart_pole()).expect_err("no [baseline]");
    assert!(error.to_string().contains("[baseline]"), "{error}");
}

/// Ortega et al.'s ball-and-beam solution in closed form (the reference
/// the file's formulas are tested against).
struct Ortega {
    m_d: [[f64; 2]; 2],
    m_d_q1: [[f64; 2]; 2],
    j2_coef: [f64; 2],
    v_d: f64,
    v_d_grad: [f64; 2],
    /// Column-major, as nalgebra's `as_slice`.
    v_d_hess: [[f64; 2]; 2],
}

/// `s = L² + q1²`, `M_d = s [[√(2/s), 1], [1, √(2s)]]`,
/// `j = q1 (p1 − √(2/s) p2)`, `V_d = g (1 − cos q2) + (k_p/2) e²` with
/// `e = q2 − asinh(q1/L)/√2`.
fn ortega_ball_beam(l: f64, g: f64, k_p: f64, q: [f64; 2]) -> Ortega {
    let s = l * l + q[0] * q[0];
    let root = s.sqrt();
    let sqrt2 = std::f64::consts::SQRT_2;
    let e = q[1] - (q[0] / l).asinh() / sqrt2;
    let de_dq1 = -1.0 / (sqrt2 * root);
    let (sn, cs) = q[1].sin_cos();
    let h12 = k_p * de_dq1;
    Ortega {
        m_d: [[sqrt2 * root, s], [s, sqrt2 * s * root]],
        m_d_q1: [
            [sqrt2 * q[0] / root, 2.0 * q[0]],
            [2.0 * q[0], 3.0 * sqrt2 * q[0] * root],
        ],
        j2_coef: [q[0], -q[0] * sqrt2 / root],
        v_d: g * (1.0 - cs) + 0.5 * k_p * e * e,
        v_d_grad: [k_p * e * de_dq1, g * sn + k_p * e],
        v_d_hess: [
            [
                k_p * de_dq1 * de_dq1 + k_p * e * q[0] / (sqrt2 * s * root),
                h12,
            ],
            [h12, g * cs + k_p],
        ],
    }
}

/// `[baseline]` is validated as the plant is: a J2 that is not skew or not
/// linear in p, an indefinite M_d and a negative K_v are refused by key.
#[test]
fn a_plant_file_s_known_solution_is_validated_by_key() {
    let text = SHIPPED
        .iter()
        .find(|(name, _)| *name == "ball_beam")
        .expect("shipped")
        .1;
    let with = |find: &str, replace: &str| {
        assert!(text.contains(find), "{find}");
        FilePlant::from_toml(&text.replace(find, replace))
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let error = with(
        r#"["-q1*(p_q1 - sqrt(2/(l^2 + q1^2))*p_q2)", "0"]"#,
        r#"["q1*(p_q1 - sqrt(2/(l^2 + q1^2))*p_q2)", "0"]"#,
    )
    .expect_err("J2 not skew");
    assert!(error.contains("baseline.j2[1][0]"), "{error}");
    let error = with("p_q1 - sqrt", "p_q1^2 - sqrt").expect_err("J2 not linear in p");
    assert!(error.contains("baseline.j2[0][1]"), "{error}");
    let error = with(r#"["l^2 + q1^2", "sqrt(2)"#, r#"["-l^2 - q1^2", "sqrt(2)"#)
        .expect_err("M_d not symmetric");
    assert!(error.contains("baseline.inertia[1][0]"), "{error}");
    let error = with(r#"k_v = [["150"]]"#, r#"k_v = [["-1"]]"#).expect_err("K_v < 0");
    assert!(error.contains("baseline.k_v"), "{error}");
    let error = with("kp/2*", "kp/2*p_q1*").expect_err("V_d of q only");
    assert!(error.contains("baseline.potential"), "{error}");
}
