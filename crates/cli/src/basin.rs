//! `nidapbc basin`: the basins of attraction of a trained file of either
//! family, neural against baseline, over a slice of Ω, as a PNG and a CSV.

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};

use nidapbc_core::basin::{BasinConfig, BasinMap};
use nidapbc_core::family::{AnyModel, Family};
use nidapbc_core::limits;

use crate::figures::basin::write_basin_png;

/// The slices `--slice` accepts, and their axes in the state `(q, p)`.
pub fn slice_axes(name: &str, dof: usize, plant: &str) -> Result<(usize, usize)> {
    match (name, dof) {
        ("qp", 1) => Ok((0, 1)),
        ("q1q2", 2) => Ok((0, 1)),
        ("q1p1", 2) => Ok((0, 2)),
        ("q2p2", 2) => Ok((1, 3)),
        _ => bail!(
            "--slice {name}: for the {plant} the slices are {}",
            if dof == 1 { "qp" } else { "q1q2, q1p1, q2p2" }
        ),
    }
}

/// An axis's name, with its unit where every plant of the family shares
/// it (the paper's joints are angles; the underactuated plants mix
/// positions and angles).
fn axis_name(index: usize, dof: usize, family: Family) -> String {
    let (kind, joint) = if index < dof {
        ("q", index)
    } else {
        ("p", index - dof)
    };
    let unit = match (family, kind) {
        (Family::FullyActuated, "q") => " (rad)",
        (Family::FullyActuated, _) => " (N·m·s)",
        (Family::Underactuated, _) => "",
    };
    if dof == 1 {
        format!("{kind}{unit}")
    } else {
        format!("{kind}{}{unit}", joint + 1)
    }
}

/// Computes the basins and writes `out` (PNG) and, if given, `csv`.
pub fn basin_to_files(
    model: &AnyModel,
    slice: Option<&str>,
    grid: usize,
    t_end: f64,
    torque_limit: Option<f64>,
    out: &Path,
    csv: Option<&Path>,
) -> Result<BasinMap> {
    let dof = model.state_dim() / 2;
    let title = model.title().to_lowercase();
    let axes = slice_axes(
        slice.unwrap_or(if dof == 1 { "qp" } else { "q1q2" }),
        dof,
        &title,
    )?;
    if grid < 2 {
        bail!("--grid must be at least 2 (got {grid})");
    }
    limits::check_grid(grid, 2).map_err(|e| anyhow::anyhow!("--grid: {e}"))?;
    let mut config = BasinConfig::new(grid);
    config.axes = axes;
    config.sim.t_end_s = t_end;
    limits::check_sim(config.sim.dt_s, t_end).map_err(|e| anyhow::anyhow!("--t-end: {e}"))?;
    if let Some(limit) = torque_limit {
        if !(limit.is_finite() && limit > 0.0) {
            bail!("--torque-limit must be a positive number of N·m (got {limit})");
        }
    }
    config.sim.torque_limit = torque_limit;
    let map = model.basin_map(&config);
    let x_star = model.x_star();
    let family = model.family();
    write_basin_png(
        &map,
        (
            &axis_name(axes.0, dof, family),
            &axis_name(axes.1, dof, family),
        ),
        t_end,
        (x_star[axes.0], x_star[axes.1]),
        out,
    )
    .with_context(|| format!("cannot write {}", out.display()))?;
    if let Some(csv) = csv {
        let mut text = String::from(
            "x,y,neural_reaches,neural_settling_s,baseline_reaches,baseline_settling_s\n",
        );
        for (k, start) in map.starts.iter().enumerate() {
            let cell = |c: Option<f64>| match c {
                Some(t) => format!("1,{t}"),
                None => "0,".to_string(),
            };
            text.push_str(&format!(
                "{},{},{},{}\n",
                start[axes.0],
                start[axes.1],
                cell(map.neural[k]),
                cell(map.baseline[k])
            ));
        }
        std::fs::File::create(csv)
            .and_then(|mut f| f.write_all(text.as_bytes()))
            .with_context(|| format!("cannot write {}", csv.display()))?;
    }
    Ok(map)
}
