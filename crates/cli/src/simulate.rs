//! `nidapbc simulate`: the real plant under the neural controller and the
//! baseline, written as CSV, for a model of either family.

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};

use nidapbc_core::closed_loop::Controller;
use nidapbc_core::family::AnyModel;
use nidapbc_core::limits;
use nidapbc_core::model::{simulate_baseline, simulate_neural};
use nidapbc_core::sim::{SimConfig, Trajectory};

use crate::args::vector_from_text;

pub fn simulate_to_csv(
    model: &AnyModel,
    x0: Option<&str>,
    t_end: Option<f64>,
    dt: f64,
    torque_limit: Option<f64>,
    out: &Path,
) -> Result<()> {
    let n = model.state_dim() / 2;
    let m = model.input_count();
    if !(dt.is_finite() && dt > 0.0) {
        bail!("--dt must be a positive number");
    }
    let t_end_s = t_end.unwrap_or(model.check_sim().t_end_s);
    limits::check_sim(dt, t_end_s).map_err(|e| anyhow::anyhow!("--t-end/--dt: {e}"))?;
    if let Some(limit) = torque_limit {
        if limit.is_nan() || limit < 0.0 {
            bail!("--torque-limit must be a non-negative number (got {limit})");
        }
    }
    let config = SimConfig {
        dt_s: dt,
        t_end_s,
        torque_limit,
        record_every: 1,
    };
    let initial_states: Vec<Vec<f64>> = match x0 {
        Some(text) => {
            vec![vector_from_text(text, 2 * n).map_err(|e| anyhow::anyhow!("--x0: {e}"))?]
        }
        None => model.initial_states(),
    };
    let mut file = std::io::BufWriter::new(
        std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?,
    );
    let mut header = vec!["controller".to_string(), "ic".into(), "t_s".into()];
    header.extend((0..n).map(|i| format!("q{}", i + 1)));
    header.extend((0..n).map(|i| format!("p{}", i + 1)));
    header.extend((0..m).map(|i| format!("u{}", i + 1)));
    header.push("h_d".into());
    writeln!(file, "{}", header.join(","))?;
    let runs: Vec<(Trajectory, Trajectory)> = match model {
        // One run at a time, as this command has always written them.
        AnyModel::Full(model) => {
            let mut evaluator = model.evaluator();
            initial_states
                .iter()
                .map(|x| {
                    (
                        simulate_neural(&mut evaluator, x, &config),
                        simulate_baseline(&model.system, &model.design, x, &config),
                    )
                })
                .collect()
        }
        AnyModel::Under(_) => model
            .simulate(Controller::Neural, &initial_states, &config)
            .into_iter()
            .zip(model.simulate(Controller::Baseline, &initial_states, &config))
            .collect(),
    };
    for (ic, (neural, baseline)) in runs.iter().enumerate() {
        for (name, traj) in [("neural", neural), ("baseline", baseline)] {
            write_trajectory(&mut file, name, ic, traj)?;
            if let Some(failure) = &traj.failure {
                eprintln!("warning: {name} run {ic} stopped early: {failure:?}");
            }
        }
    }
    Ok(())
}

fn write_trajectory(file: &mut impl Write, name: &str, ic: usize, traj: &Trajectory) -> Result<()> {
    for k in 0..traj.t_s.len() {
        let mut row = vec![name.to_string(), ic.to_string(), format!("{}", traj.t_s[k])];
        row.extend(traj.x[k].iter().map(|v| format!("{v}")));
        row.extend(traj.u[k].iter().map(|v| format!("{v}")));
        row.push(format!("{}", traj.h_d[k]));
        writeln!(file, "{}", row.join(","))?;
    }
    Ok(())
}
