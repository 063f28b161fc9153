//! `nidapbc simulate`: the real plant under the neural controller and the
//! baseline, written as CSV.

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};

use nidapbc_core::check::CheckConfig;
use nidapbc_core::limits;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::sim::{simulate_baseline, simulate_neural, SimConfig, Trajectory};

use crate::args::vector_from_text;

pub fn simulate_to_csv(
    model: &TrainedModel,
    x0: Option<&str>,
    t_end: Option<f64>,
    dt: f64,
    torque_limit: Option<f64>,
    out: &Path,
) -> Result<()> {
    let n = model.dof();
    if !(dt.is_finite() && dt > 0.0) {
        bail!("--dt must be a positive number");
    }
    let t_end_s = t_end.unwrap_or(if n == 1 { 20.0 } else { 30.0 });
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
        None => CheckConfig::default_for(n)
            .initial_offsets
            .iter()
            .map(|o| model.design.state_from_offset(o))
            .collect(),
    };
    let mut evaluator = model.evaluator();
    let mut file = std::io::BufWriter::new(
        std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?,
    );
    let mut header = vec!["controller".to_string(), "ic".into(), "t_s".into()];
    header.extend((0..n).map(|i| format!("q{}", i + 1)));
    header.extend((0..n).map(|i| format!("p{}", i + 1)));
    header.extend((0..n).map(|i| format!("u{}", i + 1)));
    header.push("h_d".into());
    writeln!(file, "{}", header.join(","))?;
    for (ic, x) in initial_states.iter().enumerate() {
        let neural = simulate_neural(&mut evaluator, x, &config);
        let baseline = simulate_baseline(&model.system, &model.design, x, &config);
        for (name, traj) in [("neural", &neural), ("baseline", &baseline)] {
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
