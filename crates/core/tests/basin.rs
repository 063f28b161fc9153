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

/// Runs that stop once they have arrived give the map of runs to the
/// horizon, cell for cell and settling time for settling time, for a
/// trained pendulum (its neural basin has a border inside Ω) and for the
/// double pendulum's slice; with a torque limit too.
#[test]
fn stopping_runs_on_arrival_changes_no_cell() {
    // 100 Adam steps and 60 Gauss–Newton iterations: a solved pendulum;
    // the double pendulum after 300 and 30.
    let pendulum = trained_steps(System::pendulum(), 256, 160);
    let double = trained_steps(System::double_pendulum(), 128, 330);
    // A short horizon leaves the slow cells unsettled: mixed maps.
    let mut mixed = 0;
    for (model, per_axis, limit, axes, horizon_s) in [
        (&pendulum, 15, None, (0, 1), 20.0),
        (&pendulum, 15, Some(10.0), (0, 1), 4.0),
        (&double, 7, None, (0, 1), 20.0),
        (&double, 7, Some(19.8), (0, 2), 6.0),
    ] {
        let mut config = BasinConfig::new(per_axis);
        config.sim.torque_limit = limit;
        config.sim.t_end_s = horizon_s;
        config.axes = axes;
        let early = basin_map(model, &config);
        config.stop_on_arrival = false;
        let full = basin_map(model, &config);
        assert_eq!(
            early.neural,
            full.neural,
            "the neural map ({} dof, limit {limit:?})",
            model.dof()
        );
        assert_eq!(
            early.baseline,
            full.baseline,
            "the baseline map ({} dof, limit {limit:?})",
            model.dof()
        );
        let reached = |cells: &[Option<f64>]| cells.iter().filter(|c| c.is_some()).count();
        assert!(
            reached(&early.baseline) > 0,
            "the baseline brings some cells to x* ({} dof)",
            model.dof()
        );
        let all = early.neural.len();
        for cells in [&early.neural, &early.baseline] {
            mixed += usize::from((1..all).contains(&reached(cells)));
        }
    }
    assert!(
        mixed >= 2,
        "maps with both outcomes were compared ({mixed})"
    );
}
