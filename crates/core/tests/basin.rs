//! Basins of attraction: the pendulum's baseline reaches x* from all of Ω
//! without a torque limit, and from less of it as the limit falls.

mod common;

use common::trained_steps;
use nidapbc_core::basin::{basin_map, BasinConfig};
use nidapbc_core::plant::System;
use nidapbc_core::sim::distance;

#[test]
fn the_baseline_basin_is_all_of_omega_and_shrinks_with_the_torque_limit() {
    let model = trained_steps(System::pendulum(), 128, 5);
    let mut config = BasinConfig::new(9);
    config.sim.t_end_s = 15.0;
    let free = basin_map(&model, &config);
    assert_eq!(free.starts.len(), 81);
    assert_eq!(free.fractions().1, 1.0, "{:?}", free.baseline);
    let x_star = model.design.x_star();
    // The cell at x* itself has settled from the start.
    let at_star = free.starts.iter().position(|x| distance(x, &x_star) < 1e-9);
    if let Some(k) = at_star {
        assert_eq!(free.baseline[k], Some(0.0));
    }
    let mut previous = 1.0;
    for limit in [6.0, 2.0, 0.5] {
        config.sim.torque_limit = Some(limit);
        let fraction = basin_map(&model, &config).fractions().1;
        assert!(fraction <= previous, "{limit} N·m: {fraction} > {previous}");
        previous = fraction;
    }
    assert!(
        previous < 0.5,
        "0.5 N·m cannot hold the pendulum: {previous}"
    );
}
