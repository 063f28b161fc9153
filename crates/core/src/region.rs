//! A Lyapunov region estimate: the largest level `ℓ` such that the
//! connected component of `{H_d ≤ ℓ}` around `x*` stays inside `Ω` and
//! `Ḣ_d = ∇H_dᵀ ẋ ≤ 0` along the *real* plant under `u(x)` (saturated by
//! the torque limit, if any) at every point of a grid over `Ω`, for the
//! neural controller and for the baseline; then checked by simulating from
//! states on the region's edge.
//!
//! It is an estimate: the conditions hold at the grid points, not proven
//! between them, and the simulations sample the edge. What it says if the
//! grid is fine enough: a run that starts inside stays inside (`H_d` never
//! rises), and by LaSalle tends to the largest invariant set where
//! `Ḣ_d = 0` — which is `x*` when the damping acts on every momentum.
//!
//! The learned `H_d` is matched only approximately, so along the real
//! plant `Ḣ_d` is slightly positive on a thin set (measured on the
//! pendulum: a strip around `p = 0`, 0.4 % of the grid, at 1e-4 of
//! `|∇H_d| |ẋ|`), which would stop a strict estimate next to `x*`. A grid
//! point where `Ḣ_d > 0` is therefore accepted if `H_d` is lower again
//! [`RISE_HORIZON_S`] later along the closed loop (a non-monotonic
//! Lyapunov condition over that horizon); the largest rise on the way is
//! reported, and runs from inside stay below `ℓ` plus that rise.
//!
//! The component is grown from `x*` by a priority flood: each grid point's
//! key is the lowest level at which it joins the component (the minimax of
//! `H_d` over the grid paths from `x*`), and points are taken in key order
//! until one that breaks a condition (on a face of `Ω`, `Ḣ_d > 0`, or not
//! finite) would join. The region is every point with a key below that
//! one's.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::check::verdict::FINAL_STATE_TOLERANCE;
use crate::closed_loop::{self, box_grid, settling_time, BatchLaw, ClosedLoop, Controller};
use crate::job::{run_to_end, Job};
use crate::plant::MechanicalSystem;
use crate::sim::{saturate, BatchSimulation, SimConfig};

/// `Ḣ_d` counts as positive above this fraction of `|∇H_d| |ẋ|` (rounding).
const RATE_ROUNDING: f64 = 1e-10;
/// A run from the edge "stays inside" if `H_d` never exceeds `ℓ` by more
/// than this fraction of `ℓ − H_d(x*)` (the RK4 step's own error).
const LEVEL_SLACK: f64 = 1e-3;
/// Horizon over which `H_d` must fall again where `Ḣ_d > 0`, s.
pub const RISE_HORIZON_S: f64 = 0.5;
/// Grid points evaluated per piece of a [`RegionJob`].
const GRID_PIECE_POINTS: usize = 256;
/// Integration steps per piece of a [`RegionJob`] (its own `finish`).
const SIM_PIECE_STEPS: usize = 10;

/// Settings of an estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionConfig {
    /// Grid points per state coordinate (finer than the solved check's).
    pub grid_per_axis: usize,
    /// Torque limit of the closed loop, N·m (none: the design's own).
    pub torque_limit: Option<f64>,
    /// Runs started on the region's edge to verify it.
    pub edge_runs: usize,
    /// Horizon and step of those runs.
    pub sim: SimConfig,
    /// The solved check's initial states (reported: how many lie inside).
    pub initial_states: Vec<Vec<f64>>,
}

impl RegionConfig {
    /// 201² points for the pendulum (the check has 61²), 17⁴ for a plant
    /// with two coordinates (the double pendulum's check has 13⁴).
    pub fn default_for<M: ClosedLoop>(model: &M, torque_limit: Option<f64>) -> Self {
        let n = model.state_dim() / 2;
        Self {
            grid_per_axis: if n == 1 { 201 } else { 17 },
            torque_limit,
            edge_runs: 16,
            sim: SimConfig {
                t_end_s: if n == 1 { 20.0 } else { 30.0 },
                record_every: 5,
                torque_limit,
                ..SimConfig::default()
            },
            initial_states: model.initial_states(),
        }
    }
}

/// Whether the estimate's grid is affordable for a state of `state_dim`
/// coordinates (the default 17 points per axis): up to two coordinates
/// (17⁴ = 83,521 states). Beyond, the reason (n = 3 would be 17⁶ = 24
/// million states, each with a closed-loop step, far beyond a tab's
/// budget; the solved check samples Ω there).
pub fn affordable(state_dim: usize) -> Result<(), String> {
    if state_dim <= 4 {
        return Ok(());
    }
    let states = 17_f64.powi(state_dim as i32);
    Err(format!(
        "not estimated for n = {}: its grid over Ω would have 17^{state_dim} = {states:.3e} states (the solved check samples Ω instead)",
        state_dim / 2
    ))
}

/// What stopped the level from growing further.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegionLimit {
    /// The component would leave `Ω` (it reached a face).
    Boundary,
    /// `H_d` would rise along the closed loop at this state (`Ḣ_d > 0`).
    EnergyIncrease,
    /// `H_d` or `Ḣ_d` is not finite there.
    NotFinite,
}

/// The estimate for one controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionEstimate {
    pub controller: Controller,
    /// The level `ℓ`.
    pub level: f64,
    /// `H_d(x*)` on the grid (the bottom of the region).
    pub star_level: f64,
    pub grid_per_axis: usize,
    /// Grid points in the region, and the fraction of all of `Ω`'s.
    pub points_inside: usize,
    pub volume_fraction: f64,
    pub limited_by: RegionLimit,
    /// The grid state that stopped it.
    pub limiting_state: Vec<f64>,
    /// Grid points inside where `Ḣ_d > 0` but `H_d` is lower again
    /// [`RISE_HORIZON_S`] later, and the largest rise of `H_d` on the way.
    #[serde(default)]
    pub rising_points: usize,
    #[serde(default)]
    pub max_rise: f64,
    /// Of the solved check's initial states, how many lie inside.
    pub initial_inside: usize,
    pub initial_states: usize,
    /// Runs from the edge: how many stayed in `{H_d ≤ ℓ}` and how many
    /// reached `x*` within the horizon.
    pub edge_runs: usize,
    pub edge_runs_stayed: usize,
    pub edge_runs_settled: usize,
    pub torque_limit: Option<f64>,
}

impl RegionEstimate {
    /// Whether the runs from the edge confirm it.
    pub fn verified(&self) -> bool {
        self.edge_runs_stayed == self.edge_runs && self.edge_runs_settled == self.edge_runs
    }

    /// One line for the CLI and the live diagnostics.
    pub fn line(&self) -> String {
        let limited = match self.limited_by {
            RegionLimit::Boundary => "reaches the boundary of Ω".to_string(),
            RegionLimit::EnergyIncrease => format!(
                "stopped where H_d would rise, at {:?}",
                rounded(&self.limiting_state)
            ),
            RegionLimit::NotFinite => format!(
                "stopped where H_d is not finite, at {:?}",
                rounded(&self.limiting_state)
            ),
        };
        let rising = if self.rising_points > 0 {
            format!(
                ", Ḣ_d > 0 at {} points inside (H_d rises by at most {:.1e} and is lower {RISE_HORIZON_S} s later)",
                self.rising_points, self.max_rise
            )
        } else {
            String::new()
        };
        format!(
            "region estimate ({}): ℓ = {:.4} (H_d(x*) = {:.2e}), {:.1}% of Ω, {} of {} initial states inside, {}{rising}; from its edge {} of {} runs stay inside and {} reach x*",
            self.controller.name(),
            self.level,
            self.star_level,
            100.0 * self.volume_fraction,
            self.initial_inside,
            self.initial_states,
            limited,
            self.edge_runs_stayed,
            self.edge_runs,
            self.edge_runs_settled
        )
    }
}

fn rounded(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| (v * 1000.0).round() / 1000.0).collect()
}

/// Both controllers' estimates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionReport {
    pub neural: RegionEstimate,
    pub baseline: RegionEstimate,
}

impl RegionReport {
    pub fn lines(&self) -> Vec<String> {
        vec![self.neural.line(), self.baseline.line()]
    }
}

/// Both estimates, run to the end.
pub fn region_estimate<M: ClosedLoop>(model: &M, config: &RegionConfig) -> RegionReport {
    let run = |controller| run_to_end(RegionJob::new(model.clone(), config.clone(), controller));
    RegionReport {
        neural: run(Controller::Neural),
        baseline: run(Controller::Baseline),
    }
}

/// `H_d` and `Ḣ_d` (with its rounding tolerance) at many states.
struct Rates {
    h_d: Vec<f64>,
    h_d_dot: Vec<f64>,
    tolerance: Vec<f64>,
}

/// `H_d`, `Ḣ_d = ∇H_dᵀ ẋ` of the real plant under the saturated control.
fn rates(
    law: &mut dyn BatchLaw,
    plant: &dyn MechanicalSystem,
    x: &[f64],
    torque_limit: Option<f64>,
) -> Rates {
    let d = 2 * plant.dof();
    let energy = law.energy_and_controls(x);
    let mut out = Rates {
        h_d: energy.h_d,
        h_d_dot: Vec::with_capacity(energy.controls.len()),
        tolerance: Vec::with_capacity(energy.controls.len()),
    };
    for ((state, grad), u) in x.chunks_exact(d).zip(&energy.h_d_grad).zip(energy.controls) {
        let u = saturate(u, torque_limit);
        let x_dot = plant.dynamics(state, u.as_slice());
        out.h_d_dot.push(grad.dot(&x_dot));
        out.tolerance
            .push(RATE_ROUNDING * grad.norm() * x_dot.norm());
    }
    out
}

/// A min-heap entry of the flood: lower key first, then lower index (so
/// the order, and the region, is deterministic).
#[derive(PartialEq)]
struct Entry {
    key: f64,
    index: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then_with(|| other.index.cmp(&self.index))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The region on the grid.
struct Flood {
    /// Grid indices inside, in the order taken (keys non-decreasing).
    inside: Vec<usize>,
    level: f64,
    star_level: f64,
    limited_by: RegionLimit,
    limiting_index: usize,
}

/// Grows the component of `{H_d ≤ ℓ}` around `start` (see the module);
/// `rise_accepted[k]`: `Ḣ_d > 0` at `k` but `H_d` falls again soon.
fn flood(per_axis: usize, d: usize, rates: &Rates, rise_accepted: &[bool], start: usize) -> Flood {
    let total = rates.h_d.len();
    let coordinate = |index: usize, axis: usize| (index / per_axis.pow(axis as u32)) % per_axis;
    let on_face = |index: usize| {
        (0..d).any(|axis| {
            let c = coordinate(index, axis);
            c == 0 || c + 1 == per_axis
        })
    };
    let breaks = |index: usize| -> Option<RegionLimit> {
        let (h, rate) = (rates.h_d[index], rates.h_d_dot[index]);
        if !h.is_finite() || !rate.is_finite() {
            Some(RegionLimit::NotFinite)
        } else if index != start && rate > rates.tolerance[index] && !rise_accepted[index] {
            // x* itself is exempt: Ḣ_d(x*) is zero up to the learned
            // equilibrium's error.
            Some(RegionLimit::EnergyIncrease)
        } else if on_face(index) {
            Some(RegionLimit::Boundary)
        } else {
            None
        }
    };
    let mut queued = vec![false; total];
    let mut heap = BinaryHeap::new();
    let mut inside: Vec<(usize, f64)> = Vec::new();
    heap.push(Entry {
        key: rates.h_d[start],
        index: start,
    });
    queued[start] = true;
    let mut stop = (f64::INFINITY, RegionLimit::Boundary, start);
    while let Some(Entry { key, index }) = heap.pop() {
        if let Some(limit) = breaks(index) {
            stop = (key, limit, index);
            break;
        }
        inside.push((index, key));
        for axis in 0..d {
            let stride = per_axis.pow(axis as u32);
            let c = coordinate(index, axis);
            let neighbours = [
                (c > 0).then(|| index - stride),
                (c + 1 < per_axis).then(|| index + stride),
            ];
            for next in neighbours.into_iter().flatten() {
                if !queued[next] {
                    queued[next] = true;
                    let h = rates.h_d[next];
                    heap.push(Entry {
                        key: if h.is_nan() {
                            f64::INFINITY
                        } else {
                            key.max(h)
                        },
                        index: next,
                    });
                }
            }
        }
    }
    // A sublevel set: drop points that tie with the breaking one's key.
    let (stop_key, limited_by, limiting_index) = stop;
    // x* itself always stays (its key may tie when a neighbour is lower).
    while inside.len() > 1 && inside.last().is_some_and(|(_, key)| *key >= stop_key) {
        inside.pop();
    }
    let star_level = rates.h_d[start];
    Flood {
        level: inside.last().map_or(star_level, |(_, key)| *key),
        star_level,
        inside: inside.into_iter().map(|(index, _)| index).collect(),
        limited_by,
        limiting_index,
    }
}

enum Phase {
    Grid,
    Rises,
    Edge,
    Done,
}

/// The estimate for one controller as a job that advances in small
/// pieces (the explorer runs it within a frame budget);
/// [`region_estimate`] runs the same job to the end.
pub struct RegionJob<M: ClosedLoop> {
    model: M,
    config: RegionConfig,
    controller: Controller,
    law: Box<dyn BatchLaw>,
    grid: Vec<f64>,
    cursor: usize,
    rates: Rates,
    phase: Phase,
    flood: Option<Flood>,
    /// Short runs from the grid points where `Ḣ_d > 0`.
    rises: Option<(Vec<usize>, BatchSimulation)>,
    /// Per grid point: `Ḣ_d > 0` there, but `H_d` is lower again soon;
    /// and the rise of `H_d` on the way.
    rise_accepted: Vec<bool>,
    rise: Vec<f64>,
    edge: Option<BatchSimulation>,
}

impl<M: ClosedLoop> RegionJob<M> {
    pub fn new(model: M, config: RegionConfig, controller: Controller) -> Self {
        let per_axis = config.grid_per_axis.max(3);
        let config = RegionConfig {
            grid_per_axis: per_axis,
            ..config
        };
        let (lower, upper) = model.state_bounds();
        let grid = box_grid(&lower, &upper, per_axis);
        Self {
            law: model.law(controller),
            model,
            grid,
            cursor: 0,
            rates: Rates {
                h_d: vec![],
                h_d_dot: vec![],
                tolerance: vec![],
            },
            phase: Phase::Grid,
            flood: None,
            rises: None,
            rise_accepted: vec![],
            rise: vec![],
            edge: None,
            config,
            controller,
        }
    }

    fn dim(&self) -> usize {
        self.model.state_dim()
    }

    fn grid_points(&self) -> usize {
        self.grid.len() / self.dim()
    }

    fn advance_grid(&mut self) {
        let d = self.dim();
        let end = (self.cursor + GRID_PIECE_POINTS).min(self.grid_points());
        let chunk = &self.grid[self.cursor * d..end * d];
        let piece = rates(
            self.law.as_mut(),
            self.model.plant(),
            chunk,
            self.config.torque_limit,
        );
        self.rates.h_d.extend(piece.h_d);
        self.rates.h_d_dot.extend(piece.h_d_dot);
        self.rates.tolerance.extend(piece.tolerance);
        self.cursor = end;
        if self.cursor < self.grid_points() {
            return;
        }
        let rising: Vec<usize> = (0..self.grid_points())
            .filter(|&k| self.rates.h_d_dot[k] > self.rates.tolerance[k])
            .collect();
        let starts: Vec<Vec<f64>> = rising
            .iter()
            .map(|&k| self.grid[k * d..(k + 1) * d].to_vec())
            .collect();
        let sim = SimConfig {
            t_end_s: RISE_HORIZON_S,
            record_every: 1,
            torque_limit: self.config.torque_limit,
            ..self.config.sim.clone()
        };
        self.rises = Some((rising, BatchSimulation::new(&starts, &sim)));
        self.rise_accepted = vec![false; self.grid_points()];
        self.rise = vec![0.0; self.grid_points()];
        self.phase = Phase::Rises;
    }

    fn advance_rises(&mut self, max_steps: usize) {
        let Some((_, runs)) = self.rises.as_mut() else {
            self.phase = Phase::Edge;
            return;
        };
        if !closed_loop::advance(&self.model, self.controller, runs, max_steps) {
            return;
        }
        let Some((rising, runs)) = self.rises.take() else {
            return;
        };
        for (&k, trajectory) in rising.iter().zip(runs.into_trajectories()) {
            let (Some(first), Some(last)) = (trajectory.h_d.first(), trajectory.h_d.last()) else {
                continue;
            };
            if trajectory.failure.is_none() && last < first {
                self.rise_accepted[k] = true;
                self.rise[k] = trajectory
                    .h_d
                    .iter()
                    .fold(f64::NEG_INFINITY, |m, h| m.max(*h))
                    - first;
            }
        }
        self.start_edge();
    }

    /// The flood, then the runs from the region's edge.
    fn start_edge(&mut self) {
        let d = self.dim();
        let flood = flood(
            self.config.grid_per_axis,
            d,
            &self.rates,
            &self.rise_accepted,
            self.nearest_index(&self.model.x_star()),
        );
        let starts: Vec<Vec<f64>> = self
            .edge_indices(&flood)
            .into_iter()
            .map(|index| self.grid[index * d..(index + 1) * d].to_vec())
            .collect();
        let sim = SimConfig {
            torque_limit: self.config.torque_limit,
            ..self.config.sim.clone()
        };
        self.edge = Some(BatchSimulation::new(&starts, &sim));
        self.flood = Some(flood);
        self.phase = Phase::Edge;
    }

    fn advance_edge(&mut self, max_steps: usize) {
        let Some(edge) = self.edge.as_mut() else {
            self.phase = Phase::Done;
            return;
        };
        if closed_loop::advance(&self.model, self.controller, edge, max_steps) {
            self.phase = Phase::Done;
        }
    }

    /// The grid index nearest `x` (clamped into the grid).
    fn nearest_index(&self, x: &[f64]) -> usize {
        let per_axis = self.config.grid_per_axis;
        let (lo, hi) = self.model.state_bounds();
        let mut index = 0;
        for axis in (0..x.len()).rev() {
            let t = (x[axis] - lo[axis]) / (hi[axis] - lo[axis]);
            let c = (t * (per_axis - 1) as f64).round();
            let c = if c.is_finite() {
                c.clamp(0.0, (per_axis - 1) as f64) as usize
            } else {
                0
            };
            index = index * per_axis + c;
        }
        index
    }

    /// Up to `edge_runs` points of the region with a neighbour outside it,
    /// spread evenly over the edge in grid order (deterministic).
    fn edge_indices(&self, flood: &Flood) -> Vec<usize> {
        let per_axis = self.config.grid_per_axis;
        let d = self.dim();
        let mut inside = vec![false; self.grid_points()];
        flood.inside.iter().for_each(|&i| inside[i] = true);
        let mut edge: Vec<usize> = flood
            .inside
            .iter()
            .copied()
            .filter(|&index| {
                (0..d).any(|axis| {
                    let stride = per_axis.pow(axis as u32);
                    let c = (index / stride) % per_axis;
                    (c > 0 && !inside[index - stride])
                        || (c + 1 < per_axis && !inside[index + stride])
                })
            })
            .collect();
        edge.sort_unstable();
        let wanted = self.config.edge_runs.min(edge.len());
        (0..wanted)
            .map(|k| edge[k * edge.len() / wanted.max(1)])
            .collect()
    }
}

impl<M: ClosedLoop> Job for RegionJob<M> {
    type Output = RegionEstimate;

    /// Work done, in [0, 1] (the grid counts for 40 %, the runs for 60 %).
    fn progress(&self) -> f64 {
        match self.phase {
            Phase::Grid => 0.4 * self.cursor as f64 / self.grid_points().max(1) as f64,
            Phase::Rises => 0.4 + 0.1 * self.rises.as_ref().map_or(1.0, |(_, r)| r.progress()),
            Phase::Edge => 0.5 + 0.5 * self.edge.as_ref().map_or(1.0, |e| e.progress()),
            Phase::Done => 1.0,
        }
    }

    /// One piece: grid points, or up to `max_steps` steps of the runs.
    fn advance(&mut self, max_steps: usize) -> bool {
        match self.phase {
            Phase::Grid => self.advance_grid(),
            Phase::Rises => self.advance_rises(max_steps),
            Phase::Edge => self.advance_edge(max_steps),
            Phase::Done => {}
        }
        matches!(self.phase, Phase::Done)
    }

    /// The estimate (the job runs to its end first if it has not).
    fn finish(mut self) -> RegionEstimate {
        while !self.advance(SIM_PIECE_STEPS) {}
        let d = self.dim();
        let flood = self.flood.take().unwrap_or(Flood {
            inside: vec![],
            level: f64::NAN,
            star_level: f64::NAN,
            limited_by: RegionLimit::NotFinite,
            limiting_index: 0,
        });
        let mut inside = vec![false; self.grid_points()];
        flood.inside.iter().for_each(|&i| inside[i] = true);
        // An initial state is inside if H_d there is at most ℓ and its
        // nearest grid point is in the region.
        let x0s: Vec<f64> = self.config.initial_states.concat();
        let x0_energies = rates(self.law.as_mut(), self.model.plant(), &x0s, None).h_d;
        let initial_inside = x0s
            .chunks_exact(d)
            .zip(&x0_energies)
            .filter(|(x0, h)| **h <= flood.level && inside[self.nearest_index(x0)])
            .count();
        let rising_inside: Vec<usize> = flood
            .inside
            .iter()
            .copied()
            .filter(|&k| self.rise_accepted.get(k).copied().unwrap_or(false))
            .collect();
        let max_rise = rising_inside
            .iter()
            .map(|&k| self.rise[k])
            .fold(0.0, f64::max);
        let slack = LEVEL_SLACK * (flood.level - flood.star_level).abs().max(1e-12) + max_rise;
        let trajectories = self
            .edge
            .take()
            .map(BatchSimulation::into_trajectories)
            .unwrap_or_default();
        let edge_runs_stayed = trajectories
            .iter()
            .filter(|t| t.failure.is_none() && t.h_d.iter().all(|h| *h <= flood.level + slack))
            .count();
        let edge_runs_settled = trajectories
            .iter()
            .filter(|t| settling_time(&self.model, t, FINAL_STATE_TOLERANCE).is_some())
            .count();
        RegionEstimate {
            controller: self.controller,
            level: flood.level,
            star_level: flood.star_level,
            grid_per_axis: self.config.grid_per_axis,
            points_inside: flood.inside.len(),
            volume_fraction: flood.inside.len() as f64 / self.grid_points().max(1) as f64,
            limited_by: flood.limited_by,
            limiting_state: self.grid[flood.limiting_index * d..(flood.limiting_index + 1) * d]
                .to_vec(),
            rising_points: rising_inside.len(),
            max_rise,
            initial_inside,
            initial_states: x0_energies.len(),
            edge_runs: trajectories.len(),
            edge_runs_stayed,
            edge_runs_settled,
            torque_limit: self.config.torque_limit,
        }
    }
}
