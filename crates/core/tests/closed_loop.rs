//! A shortened double-pendulum training really brings the real plant to x*
//! from every SPEC §7 initial condition (an assertion on the simulated
//! state, not on the loss).

use nidapbc_core::design::{spec_initial_offsets, Design, ValidDesign};
use nidapbc_core::model::simulate_neural;
use nidapbc_core::plant::System;
use nidapbc_core::sim::{distance, SimConfig};
use nidapbc_core::train::config::{Optimizer, TrainConfig};
use nidapbc_core::train::trainer::Trainer;

#[test]
fn shortened_double_pendulum_training_converges_in_closed_loop() {
    let system = System::double_pendulum();
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = 256;
    config.schedule.optimizer = Optimizer::AdamLbfgs;
    config.schedule.max_adam_steps = 600;
    config.schedule.max_lbfgs_iterations = 300;
    let mut trainer = Trainer::new(
        ValidDesign::new(system, design.clone()).expect("valid design"),
        config,
    );
    let initial_loss = trainer.last_terms().total;
    while trainer.step() {}
    assert!(trainer.lbfgs_iterations() > 0);
    assert!(trainer.last_terms().total < 0.1 * initial_loss);

    let model = trainer.model();
    let mut evaluator = model.evaluator();
    let x_star = design.x_star();
    let sim = SimConfig {
        t_end_s: 30.0,
        record_every: 50,
        ..SimConfig::default()
    };
    for offset in spec_initial_offsets(2) {
        let x0 = design.state_from_offset(&offset);
        let start = distance(&x0, &x_star);
        let traj = simulate_neural(&mut evaluator, &x0, &sim);
        assert!(traj.failure.is_none(), "from {x0:?}: {:?}", traj.failure);
        let end = distance(traj.final_state().expect("states"), &x_star);
        assert!(
            end < 1e-2,
            "from {x0:?} (|x0 - x*| = {start:.2}) it ends {end:.2e} from x*"
        );
        // The desired energy decreases along the closed loop (passivity).
        let (first, last) = (traj.h_d[0], traj.h_d[traj.h_d.len() - 1]);
        assert!(last < first, "H_d rose from {first} to {last}");
    }
}
