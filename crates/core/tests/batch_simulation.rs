//! Closed-loop runs stepped in lockstep with one batched forward pass per
//! RK4 stage give the trajectories of the one-at-a-time path.

mod common;

use common::trained_steps;
use nidapbc_core::design::{spec_initial_offsets, Design};
use nidapbc_core::model::{baseline_control, baseline_energy};
use nidapbc_core::model::{simulate_baseline, simulate_neural, simulate_neural_batch};
use nidapbc_core::plant::System;
use nidapbc_core::sim::{BatchSimulation, SimConfig, Trajectory};

fn same(batched: &[Trajectory], alone: &[Trajectory]) {
    assert_eq!(batched.len(), alone.len(), "as many runs");
    for (b, a) in batched.iter().zip(alone) {
        assert_eq!(b.t_s, a.t_s, "the same sample times");
        assert_eq!(b.failure, a.failure, "the same failure");
        assert_eq!(b.x.len(), a.x.len(), "as many samples");
        for (xb, xa) in b.x.iter().zip(&a.x).chain(b.u.iter().zip(&a.u)) {
            for (vb, va) in xb.iter().zip(xa) {
                assert!(
                    (vb - va).abs() <= 1e-12 * va.abs().max(1.0),
                    "batched {vb} against alone {va}"
                );
            }
        }
        for (hb, ha) in b.h_d.iter().zip(&a.h_d) {
            assert!(
                (hb - ha).abs() <= 1e-12 * ha.abs().max(1.0),
                "the same H_d: {hb} against {ha}"
            );
        }
    }
}

#[test]
fn batched_runs_follow_the_one_at_a_time_runs() {
    for system in [System::pendulum(), System::double_pendulum()] {
        let model = trained_steps(system.clone(), 128, 40);
        let design = Design::default_for(&system);
        let x0s: Vec<Vec<f64>> = spec_initial_offsets(system.dof())
            .iter()
            .map(|o| design.state_from_offset(o))
            .collect();
        // A torque limit makes some runs saturate, others not; a short
        // horizon and sparse recording keep the test quick.
        let config = SimConfig {
            t_end_s: 6.0,
            record_every: 7,
            torque_limit: Some(15.0),
            ..SimConfig::default()
        };
        let mut evaluator = model.evaluator();
        let alone: Vec<Trajectory> = x0s
            .iter()
            .map(|x0| simulate_neural(&mut evaluator, x0, &config))
            .collect();
        let batched = simulate_neural_batch(&mut evaluator, &x0s, &config);
        same(&batched, &alone);

        // In pieces, and for the baseline (a plain per-state control).
        let mut batch = BatchSimulation::new(&x0s, &config);
        while !batch.advance(
            &system,
            13,
            |xs| {
                xs.chunks_exact(2 * system.dof())
                    .map(|x| baseline_control(&system, &design, x))
                    .collect()
            },
            |xs| {
                xs.chunks_exact(2 * system.dof())
                    .map(|x| baseline_energy(&system, &design, x))
                    .collect()
            },
        ) {}
        let baseline_alone: Vec<Trajectory> = x0s
            .iter()
            .map(|x0| simulate_baseline(&system, &design, x0, &config))
            .collect();
        same(&batch.into_trajectories(), &baseline_alone);
    }
}

#[test]
fn a_run_that_blows_up_stops_alone() {
    let system = System::pendulum();
    let design = Design::default_for(&system);
    let model = trained_steps(system.clone(), 128, 5);
    let mut evaluator = model.evaluator();
    // One state far outside any bound blows up at once; the other runs on.
    let x0s = vec![
        design.state_from_offset(&[0.3, 0.0]),
        vec![f64::NAN, 0.0],
        design.state_from_offset(&[-0.3, 0.1]),
    ];
    let config = SimConfig {
        t_end_s: 1.0,
        ..SimConfig::default()
    };
    let batched = simulate_neural_batch(&mut evaluator, &x0s, &config);
    assert!(batched[1].failure.is_some());
    assert!(batched[0].failure.is_none() && batched[2].failure.is_none());
    let alone: Vec<Trajectory> = x0s
        .iter()
        .map(|x0| simulate_neural(&mut evaluator, x0, &config))
        .collect();
    same(&batched, &alone);
}
