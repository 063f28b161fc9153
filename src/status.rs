//! The training status as JSON, for automation: the JS `status()` in the
//! browser and `nidapbc gui --status-log` natively.

use nalgebra::DMatrix;

use nidapbc_core::train::loss::Residual;

use nidapbc_session::analysis::LiveCheck;

use super::analysis::AnalysisView;
use super::driver::Place;
use super::state::ExplorerState;
use super::trainer_view::TrainerView;

/// Training status for automation (the JS `status()`).
pub fn status_json(state: &ExplorerState) -> String {
    let trainer = state.session.trainer.as_ref();
    let terms = trainer.map(TrainerView::last_terms).unwrap_or_default();
    let phase = trainer.map(|t| t.phase_kind().label());
    let mut loss: serde_json::Map<String, serde_json::Value> = Residual::ALL
        .iter()
        .map(|r| (r.name().to_string(), serde_json::json!(r.of(&terms))))
        .collect();
    loss.insert("transient".into(), serde_json::json!(terms.transient));
    loss.insert("total".into(), serde_json::json!(terms.total));
    let analysis = &state.session.analysis;
    let metrics = analysis
        .metrics
        .as_ref()
        .map(|live| live_check_json(live, analysis));
    let basin = analysis.map.as_ref().and_then(|map| {
        map.basin.as_ref().map(|basin| {
            let (neural, baseline) = basin.fractions();
            serde_json::json!({
                "at_step": map.at_step,
                "cells": basin.neural.len(),
                "neural_fraction": neural,
                "baseline_fraction": baseline,
            })
        })
    });
    let region = analysis.region.as_ref().map(|live| {
        let estimate = |e: &nidapbc_core::region::RegionEstimate| {
            serde_json::json!({
                "level": e.level,
                "volume_fraction": e.volume_fraction,
                "limited_by": e.limited_by,
                "initial_inside": e.initial_inside,
                "verified": e.verified(),
            })
        };
        serde_json::json!({
            "at_step": live.at_step,
            "torque_limit": live.torque_limit,
            "neural": estimate(&live.report.neural),
            "baseline": estimate(&live.report.baseline),
        })
    });
    let value = serde_json::json!({
        "real_plant": real_plant_json(state),
        "robustness": robustness_json(state),
        "steps": trainer.map_or(0, TrainerView::steps),
        "adam_steps": trainer.map_or(0, TrainerView::adam_steps),
        "lbfgs_iterations": trainer.map_or(0, TrainerView::lbfgs_iterations),
        "phase": phase,
        "running": state.settings.running,
        "elapsed_s": trainer.map_or(0.0, TrainerView::elapsed_s),
        "training_on": state.training_place().label(),
        "workers": if state.training_place() == Place::Worker { state.session.engine_workers } else { 0 },
        "workers_wanted": state.worker_count(),
        "main_thread_cpu_ms": state.session.meters.frame_cpu_ms,
        "fps": state.session.meters.fps,
        "steps_per_s": state.session.meters.steps_per_s,
        "frame_ms": {
            "train": state.session.meters.train_ms,
            "analysis": state.session.meters.analysis_ms,
            "logic_and_layout": state.session.meters.ui_ms,
            "cpu_total": state.session.meters.frame_cpu_ms,
        },
        "system": state.settings.system.name(),
        // The plant the trainer on screen trains (it follows `system` once
        // the engine has answered).
        "trained_system": trainer.map(|t| t.system().name()),
        "plant": state.settings.system.title(),
        "design": state.settings.design,
        "j1": rows(&state.settings.design.j1),
        "design_error": state.session.design_error,
        "warnings": trainer.map(|t| t.warnings().iter().map(|w| w.message.clone()).collect::<Vec<_>>()),
        "loss": loss,
        "check": metrics,
        "map_kind": format!("{:?}", state.settings.map_kind),
        "basin": basin,
        "region": region,
        "notices": state.session.notices.iter().map(|n| n.text.clone()).collect::<Vec<_>>(),
        "under": state.session.mode.under().map(crate::under::UnderExplorer::status),
        "mode": state.session.mode.name(),
        "design_changed_at_s": state.session.design_change.map(|c| c.at_s),
        "solved_after_change_s": state.session.design_change.and_then(|c| c.solved_after_s),
        "layout": state.session.arrangement.name(),
        "column_widths": state.session.column_widths.map(|(controls, check)| [controls, check]),
        "animation": {
            "checked_at_step": state.session.animation.checked_at_step,
            "unchecked": state.session.animation.unchecked,
            "t_s": state.session.animation.t_s,
            "x0": state.session.animation.x0,
            "neural_x": state.session.animation.neural.x,
        },
    });
    value.to_string()
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// The real plant the closed loop runs on (`null`: the model's plant).
fn real_plant_json(state: &ExplorerState) -> serde_json::Value {
    let Some(real) = &state.settings.real_plant else {
        return serde_json::Value::Null;
    };
    let factors = match state.session.animation.real_loop() {
        Some(Ok(real)) => serde_json::json!(real.factors),
        Some(Err(reason)) => serde_json::json!({ "error": reason }),
        None => serde_json::Value::Null,
    };
    serde_json::json!({
        "delta": real.delta,
        "draw": real.draw,
        "rate_hz": real.digital.rate_hz,
        "encoder_cpr": real.digital.encoder_cpr,
        "delay": real.digital.delay,
        "factors": factors,
    })
}

/// The latest robustness sweep of the real plant's loop: per δ the share
/// of runs reaching x* and the median cost, neural and baseline, and the
/// margins read off the sweep.
fn robustness_json(state: &ExplorerState) -> serde_json::Value {
    let Some(live) = &state.session.analysis.robustness else {
        return serde_json::Value::Null;
    };
    let report = match &live.report {
        Ok(report) => report,
        Err(reason) => return serde_json::json!({ "at_step": live.at_step, "error": reason }),
    };
    let points: Vec<serde_json::Value> = report
        .evaluations
        .iter()
        .map(|e| {
            serde_json::json!({
                "delta": e.delta,
                "neural_success": e.neural.success_fraction(),
                "baseline_success": e.baseline.success_fraction(),
                "neural_cost_median": e.neural.cost_median,
                "baseline_cost_median": e.baseline.cost_median,
                "draws": e.neural.draws,
            })
        })
        .collect();
    serde_json::json!({
        "at_step": live.at_step,
        "took_s": live.took_s,
        "neural_margin": report.neural_margin,
        "baseline_margin": report.baseline_margin,
        "points": points,
    })
}

/// The live check shown, and the steps checked past it.
fn live_check_json(live: &LiveCheck, analysis: &AnalysisView) -> serde_json::Value {
    let m = &live.report;
    serde_json::json!({
        "at_step": live.at_step,
        "matching_relative_rms": m.matching_relative_rms,
        "grad_norm_at_star": m.grad_norm_at_star,
        "lyapunov_ok": m.lyapunov_ok,
        "closed_loop_ok": m.closed_loop_ok,
        "passed": m.passed,
        "closed_loop_skipped": m.closed_loop_skipped,
        // The last snapshot checked (newer when a passing check stayed).
        "checked_step": analysis.checked_step,
        // A newer pass waiting for its maps before it is shown.
        "pending_step": analysis.pending_step,
    })
}
