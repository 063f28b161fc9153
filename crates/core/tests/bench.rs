//! Benchmark rows: their JSON form (one object per line, the fields of
//! issue 4) and the flop count they report.

use nidapbc_core::bench::{mlp_flops_per_point, step_benchmark, step_flops_per_point, BenchKind};
use nidapbc_core::design::Design;
use nidapbc_core::nn::kernel::{Mlp, Order};
use nidapbc_core::nn::networks::{NetworkConfig, Networks};
use nidapbc_core::plant::System;
use nidapbc_core::train::collocation::sample_domain;
use nidapbc_core::train::loss::Loss;

#[test]
fn step_row_serialises_to_one_json_line_with_the_issue_fields() {
    let row = step_benchmark(&System::pendulum(), 64, 2);
    assert_eq!(row.bench, BenchKind::Step);
    let line = row.to_json_line();
    assert!(!line.contains('\n'));
    let value: serde_json::Value = serde_json::from_str(&line).expect("valid JSON");
    assert_eq!(value["bench"], "step");
    assert_eq!(value["system"], "pendulum");
    assert_eq!(value["points"], 64);
    for field in ["ms_per_step", "us_per_point", "gflops"] {
        let v = value[field].as_f64().expect(field);
        assert!(v.is_finite() && v > 0.0, "{field} = {v}");
    }
    // Fields of other kinds are left out, not written as null.
    assert!(value.get("seconds").is_none());
    assert!(value.get("steps").is_none());
}

#[test]
fn flop_count_of_a_small_network_matches_the_formula() {
    // 2 → 3 → 1, value only: forward 2·2·3 + 3 (bias) + 2·3·1 + 2 + 3 (tanh)
    // = 26; backward 4·3·1 + 1 + 3·(3 + 1) + 2·2·3 = 37.
    let mlp = Mlp::new(vec![2, 3, 1]);
    assert_eq!(mlp_flops_per_point(&mlp, Order::Value, false), 26.0);
    assert_eq!(mlp_flops_per_point(&mlp, Order::Value, true), 26.0 + 37.0);
}

#[test]
fn step_flops_per_point_are_near_the_reference_count() {
    // Issue 4 quotes about 48k (pendulum) and 162k (double pendulum) for a
    // JAX implementation that also counts its residual assembly and evaluates
    // the double pendulum's Hessian everywhere; the networks alone are less.
    for (system, lo, hi) in [
        (System::pendulum(), 35e3, 48e3),
        (System::double_pendulum(), 80e3, 162e3),
    ] {
        let design = Design::default_for(&system);
        let nets = Networks::new(system.dof(), &NetworkConfig::default(), &design);
        let x = sample_domain(&design, 1024, 0);
        let loss = Loss::new(system.clone(), design, nets, x);
        let flops = step_flops_per_point(&loss);
        assert!(flops > lo && flops < hi, "{}: {flops}", system.name());
    }
}
