//! The Lyapunov region estimate: for the pendulum's baseline without a
//! torque limit `Ḣ_d ≤ 0` everywhere, so the region reaches the boundary of
//! `Ω`; with a torque limit it shrinks as the limit falls; where it stops
//! for the neural controller, `H_d` really rises along the closed loop.

mod common;

use common::trained_steps;
use nidapbc_core::closed_loop::Controller;
use nidapbc_core::job::run_to_end;
use nidapbc_core::model::simulate_neural;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::region::{region_estimate, RegionConfig, RegionJob, RegionLimit, RISE_HORIZON_S};
use nidapbc_core::sim::{saturate, SimConfig};

fn small_config(model: &TrainedModel, torque_limit: Option<f64>) -> RegionConfig {
    let n = model.dof();
    let mut config = RegionConfig::default_for(model, torque_limit);
    config.grid_per_axis = if n == 1 { 61 } else { 9 };
    config.edge_runs = 6;
    config.sim.t_end_s = 15.0;
    config
}

#[test]
fn the_pendulum_baseline_region_reaches_the_boundary_and_shrinks_with_the_torque_limit() {
    let model = trained_steps(System::pendulum(), 64, 2);
    let estimate = |limit| {
        run_to_end(RegionJob::new(
            model.clone(),
            small_config(&model, limit),
            Controller::Baseline,
        ))
    };
    let free = estimate(None);
    assert_eq!(free.limited_by, RegionLimit::Boundary, "{}", free.line());
    assert!(free.volume_fraction > 0.3, "{}", free.line());
    assert!(free.level > free.star_level);
    assert!(free.verified(), "{}", free.line());
    let mut previous = free.level;
    let mut last = free.clone();
    for limit in [30.0, 20.0, 13.0] {
        let limited = estimate(Some(limit));
        assert!(
            limited.level <= previous,
            "{limit} N·m: ℓ = {} > {previous}",
            limited.level
        );
        previous = limited.level;
        last = limited;
    }
    assert!(last.level < free.level, "{}", last.line());
    assert_eq!(
        last.limited_by,
        RegionLimit::EnergyIncrease,
        "{}",
        last.line()
    );
    assert!(last.volume_fraction < free.volume_fraction);
    // Inside it, the runs from the edge still stay inside and reach x*.
    assert!(last.verified(), "{}", last.line());
}

#[test]
fn where_the_neural_region_stops_h_d_rises_along_the_closed_loop() {
    for system in [System::pendulum(), System::double_pendulum()] {
        let model = trained_steps(system, 64, 3);
        let report = region_estimate(&model, &small_config(&model, None));
        let neural = &report.neural;
        assert!(neural.points_inside >= 1, "{}", neural.line());
        assert!(neural.level >= neural.star_level);
        assert!(neural.volume_fraction > 0.0 && neural.volume_fraction < 1.0);
        if neural.limited_by == RegionLimit::EnergyIncrease {
            // Ḣ_d = ∇H_dᵀ ẋ at the limiting state, by another path.
            let x = &neural.limiting_state;
            let mut evaluator = model.evaluator();
            let h_d_grad = evaluator.h_d_grad(x);
            let u = saturate(evaluator.control(x), None);
            let x_dot = model.system.plant().dynamics(x, u.as_slice());
            assert!(h_d_grad.dot(&x_dot) > 0.0, "{}", neural.line());
            // ... and H_d is not lower again RISE_HORIZON_S later.
            let sim = SimConfig {
                t_end_s: RISE_HORIZON_S,
                ..SimConfig::default()
            };
            let run = simulate_neural(&mut model.evaluator(), x, &sim);
            let (first, last) = (run.h_d[0], run.h_d[run.h_d.len() - 1]);
            assert!(
                run.failure.is_some() || last >= first,
                "{first} -> {last}: {}",
                neural.line()
            );
        }
        // The baseline's Ḣ_d ≤ 0 everywhere without a torque limit.
        assert_eq!(
            report.baseline.limited_by,
            RegionLimit::Boundary,
            "{}",
            report.baseline.line()
        );
    }
}
