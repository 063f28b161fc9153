//! Analyses of the current model that are too slow for one frame: the
//! landscape maps, closed-loop trajectories over them and the live solved
//! check. Each is a job over a snapshot of the model that advances in
//! small pieces within a time budget, so that the engine running them
//! (in a worker, a thread or the frame) stays responsive.

use serde::{Deserialize, Serialize};
use web_time::{Duration, Instant};

use nidapbc_core::basin::{BasinConfig, BasinJob, BasinMap};
use nidapbc_core::check::full::{grid_values, CheckConfig, CheckJob, CheckReport};
use nidapbc_core::closed_loop::Controller;
use nidapbc_core::design::spec_initial_offsets;
use nidapbc_core::job::Job;
use nidapbc_core::model::{baseline_energy, TrainedModel};
use nidapbc_core::region::{RegionConfig, RegionEstimate, RegionJob, RegionReport};
use nidapbc_core::sim::{SimConfig, Simulation};

use crate::robustness::Robustness;
use crate::slice::Slice;

/// Grid points per axis of the landscape maps.
pub const MAP_RESOLUTION: usize = 48;
/// Points evaluated per piece of a grid job.
const GRID_CHUNK: usize = 96;
/// Integration steps per piece of a trajectory job, of the live check and
/// of the region estimate.
const SIM_PIECE_STEPS: usize = 10;
/// Integration steps per piece of the basin map's runs (all cells at once).
const BASIN_PIECE_STEPS: usize = 2;

/// The explorer's basin map: coarser and shorter than `nidapbc basin`'s
/// defaults (17² cells for the pendulum, 13² for a slice of the double
/// pendulum, 15 s at 0.02 s steps), so that it is ready within seconds in
/// a browser (measured natively in the note of issue 13).
pub fn basin_config(n: usize, axes: (usize, usize), torque_limit: Option<f64>) -> BasinConfig {
    let mut config = BasinConfig::new(if n == 1 { 17 } else { 13 });
    config.axes = axes;
    config.sim.t_end_s = 15.0;
    config.sim.dt_s = 0.02;
    config.sim.record_every = 5;
    config.sim.torque_limit = torque_limit;
    config
}

/// The landscape over one 2-D slice of the state space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LandscapeMap {
    pub at_step: u64,
    pub axes: (usize, usize),
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// Row-major, row 0 at `y_range.0`; `MAP_RESOLUTION²` values.
    pub h_d: Vec<f64>,
    /// `|(I + J1) ∂H_d/∂p - ∂H/∂p|` per point.
    pub matching: Vec<f64>,
    /// `λ_min(∇²H_d)` per point.
    pub lyap_min_eig: Vec<f64>,
    /// The baseline's `H_d⁰` per point (its region is drawn over the map).
    #[serde(default)]
    pub baseline_h_d: Vec<f64>,
    /// Basins of attraction over the slice (computed when asked for).
    #[serde(default)]
    pub basin: Option<BasinMap>,
    /// Closed-loop trajectories from SPEC §7's initial conditions,
    /// projected onto the slice.
    pub trajectories: Vec<Vec<[f64; 2]>>,
    pub x_star: [f64; 2],
}

struct MapJob {
    model: TrainedModel,
    at_step: u64,
    axes: (usize, usize),
    x_range: (f64, f64),
    y_range: (f64, f64),
    points: Vec<f64>,
    cursor: usize,
    h_d: Vec<f64>,
    matching: Vec<f64>,
    lyap_min_eig: Vec<f64>,
    baseline_h_d: Vec<f64>,
    basin: Option<BasinJob<TrainedModel>>,
    /// Neural closed-loop runs drawn over the map, under this job's own
    /// model (a job outlives a change of system or design).
    runs: Vec<Simulation>,
    evaluator: nidapbc_core::model::Evaluator,
}

/// The latest live solved check: `check::check` run in pieces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LiveCheck {
    pub at_step: u64,
    /// The weights it checked (of the design and networks on screen: a
    /// change of either drops the check), so that what the explorer
    /// animates is the model the check judged.
    pub theta: Vec<f64>,
    pub report: CheckReport,
    /// Wall time the whole computation took, s.
    pub took_s: f64,
}

struct RunningCheck {
    job: CheckJob,
    at_step: u64,
    started: Instant,
}

/// The latest Lyapunov region estimates, neural and baseline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LiveRegion {
    pub at_step: u64,
    pub report: RegionReport,
    /// Torque limit of its closed loop, N·m.
    pub torque_limit: Option<f64>,
    pub took_s: f64,
}

struct RunningRegion {
    /// The neural estimate's job, then the baseline's.
    jobs: Vec<RegionJob<TrainedModel>>,
    done: Vec<RegionEstimate>,
    at_step: u64,
    torque_limit: Option<f64>,
    started: Instant,
}

impl RunningRegion {
    fn new(model: &TrainedModel, at_step: u64, torque_limit: Option<f64>) -> Self {
        let config = RegionConfig::default_for(model, torque_limit);
        Self {
            jobs: [Controller::Neural, Controller::Baseline]
                .into_iter()
                .map(|controller| RegionJob::new(model.clone(), config.clone(), controller))
                .collect(),
            done: vec![],
            at_step,
            torque_limit,
            started: Instant::now(),
        }
    }

    /// One piece of work; the result once both estimates are done.
    fn advance(&mut self) -> Option<LiveRegion> {
        if let Some(job) = self.jobs.first_mut() {
            if job.advance(SIM_PIECE_STEPS) {
                let job = self.jobs.remove(0);
                self.done.push(job.finish());
            }
        }
        if !self.jobs.is_empty() || self.done.len() < 2 {
            return None;
        }
        let baseline = self.done.pop()?;
        let neural = self.done.pop()?;
        Some(LiveRegion {
            at_step: self.at_step,
            report: RegionReport { neural, baseline },
            torque_limit: self.torque_limit,
            took_s: self.started.elapsed().as_secs_f64(),
        })
    }

    fn progress(&self) -> f64 {
        let running = self.jobs.first().map_or(0.0, Job::progress);
        (self.done.len() as f64 + running) / 2.0
    }
}

/// Every background analysis and its latest results.
pub struct Analysis {
    pub map: Option<LandscapeMap>,
    map_job: Option<MapJob>,
    map_started: Option<Instant>,
    pub metrics: Option<LiveCheck>,
    /// A newer passing check while the view is of an older one: it
    /// replaces `metrics` once its own view (map, basins, region estimate)
    /// is whole, so that the check, the animation, the exports and the view
    /// on screen are of one model.
    pending: Option<LiveCheck>,
    metrics_job: Option<RunningCheck>,
    /// Whether the live check runs (it costs a little every frame).
    pub metrics_enabled: bool,
    /// The map must be computed again though its step has not changed.
    map_outdated: bool,
    /// Maps finished so far (which one `map` is).
    pub maps_finished: u64,
    /// Torque limit of the map's closed-loop runs and of the region
    /// estimate, N·m (the live check runs without: it checks the design,
    /// not the motors).
    pub torque_limit: Option<f64>,
    /// Whether maps include the basins of attraction (costly: asked for
    /// only while the basin view is shown).
    pub basin_wanted: bool,
    pub region: Option<LiveRegion>,
    region_job: Option<RunningRegion>,
    /// When the last region estimate started or finished.
    region_at: Option<Instant>,
    /// Region estimates finished so far.
    pub regions_finished: u64,
    /// The view on screen (the map, its basins, the region estimate drawn
    /// on it) before the live check: set once the check has passed and
    /// training only polishes.
    pub view_first: bool,
    /// The robustness sweep on the real plant's loop, when asked for.
    pub robustness: Robustness,
    /// A live check starts only for a model past this step (after a design
    /// change while training: the weights at it are the old design's, and
    /// their check would fail and hold the next one back).
    pub check_from_step: Option<u64>,
    /// The step of the last live check finished (kept or not).
    checked_step: Option<u64>,
    /// Whether the model is training (set by the engine): a passing check
    /// then stays until a newer one passes; paused, the check of the
    /// step there is replaces it whatever it says.
    pub training: bool,
    /// Whether a region estimate can be made for the checked model's
    /// system (set as a live check starts).
    region_affordable: bool,
}

impl Default for Analysis {
    fn default() -> Self {
        Self {
            map: None,
            map_job: None,
            map_started: None,
            metrics: None,
            pending: None,
            metrics_job: None,
            metrics_enabled: true,
            torque_limit: None,
            map_outdated: false,
            maps_finished: 0,
            basin_wanted: false,
            region: None,
            region_job: None,
            region_at: None,
            regions_finished: 0,
            view_first: false,
            robustness: Robustness::default(),
            check_from_step: None,
            checked_step: None,
            training: false,
            region_affordable: true,
        }
    }
}

/// Time between map refreshes while training, s.
const MAP_REFRESH_S: f64 = 0.6;
/// Least time from a region estimate's start to the next one's, and from
/// its end, s.
const REGION_REFRESH_S: f64 = 3.0;

impl Analysis {
    /// Drops work on an outdated model (the design or system changed).
    pub fn invalidate(&mut self) {
        self.map_job = None;
        self.metrics_job = None;
        self.map = None;
        self.metrics = None;
        self.pending = None;
        self.map_started = None;
        self.region_job = None;
        self.region = None;
        self.robustness.invalidate();
        self.check_from_step = None;
        self.checked_step = None;
    }

    /// The design is solved and the view comes first from now on: a map,
    /// its basins or a region estimate under way of an older model (they
    /// take seconds in the browser) start again with the solved model, at
    /// once.
    pub fn view_solved(&mut self) {
        if !self.view_first {
            self.view_first = true;
            self.refresh_map();
            self.region_job = None;
            self.region_at = None;
        }
    }

    /// Forces the map to be recomputed soon (a new slice was chosen, a
    /// torque limit set), even of the same step.
    pub fn refresh_map(&mut self) {
        self.map_job = None;
        self.map_started = None;
        self.map_outdated = true;
    }

    /// Does up to `budget` of work; a new map is of `slice`. `model` is
    /// called only to start a job.
    pub fn advance(
        &mut self,
        model: impl Fn() -> TrainedModel,
        step: u64,
        slice: Slice,
        budget: Duration,
    ) {
        let start = Instant::now();
        let deciding = self.check_deciding();
        self.promote_pending();
        // Solved while training polishes on, the view (map, basins, region
        // estimate, robustness sweep) is of the model the passing check
        // judged, which the explorer animates and exports (or of a newer
        // pass, until its view is whole); the live check goes on with the
        // latest step.
        let judged = self.judged_view().map(|m| (m.at_step, m.theta.clone()));
        let view_step = judged.as_ref().map_or(step, |(at_step, _)| *at_step);
        let view_model = || {
            let mut view = model();
            if let Some((_, theta)) = &judged {
                view.theta.clone_from(theta);
            }
            view
        };
        // The robustness sweep takes a quarter first, and what the others
        // leave at the end (once the live check has passed).
        if !deciding {
            self.robustness
                .advance(&view_model, view_step, budget / 4, self.check_passed());
        }
        let due = self
            .map_started
            .is_none_or(|t| t.elapsed().as_secs_f64() >= MAP_REFRESH_S);
        let stale = self.map_outdated || self.map.as_ref().is_none_or(|m| m.at_step != view_step);
        // Solved, a map of a newer polish step waits for the region
        // estimate under way (both take seconds in the browser; the map on
        // screen is of the solved model already).
        let region_first = self.view_first && self.region_job.is_some() && !self.map_outdated;
        if self.map_job.is_none() && due && stale && !region_first {
            self.map_outdated = false;
            self.map_job = Some(MapJob::new(
                view_model(),
                view_step,
                slice,
                self.torque_limit,
                self.basin_wanted,
            ));
            self.map_started = Some(Instant::now());
        }
        // The region estimate follows a live check (it runs with it), at
        // most every REGION_REFRESH_S while the model changes: it costs
        // several checks (a grid finer than the check's). When the view
        // comes first, it starts before the next check: a solved model
        // polished on would otherwise start a check at every new step and
        // never leave the region its turn.
        if self.view_first {
            self.start_region(&view_model, view_step);
        }
        self.start_check(&model, step);
        self.start_region(&view_model, view_step);
        // Until solved the live check comes first (three quarters of the
        // time: it says when the design is solved), then the view (three
        // quarters to the map); measured in time rather than pieces (a map
        // piece costs several check pieces); what one leaves, the other
        // gets.
        // A deciding check takes it all.
        let map_until = match (
            self.metrics_job.is_some() || self.region_job.is_some(),
            self.view_first,
        ) {
            _ if deciding => Duration::ZERO,
            (false, _) => budget,
            (true, false) => budget / 4,
            (true, true) => budget * 3 / 4,
        };
        self.advance_map_until(start, map_until);
        // Until solved, the check gets at least one piece per slice, even
        // when a map piece outlasted the map's share.
        let mut check_pieces = 0;
        while start.elapsed() < budget || (check_pieces == 0 && !self.view_first) {
            check_pieces += 1;
            let Some(running) = self.metrics_job.as_mut() else {
                break;
            };
            if running.job.advance(SIM_PIECE_STEPS) {
                if let Some(running) = self.metrics_job.take() {
                    self.checked_step = Some(running.at_step);
                    let check = LiveCheck {
                        at_step: running.at_step,
                        took_s: running.started.elapsed().as_secs_f64(),
                        theta: running.job.model().theta.clone(),
                        report: running.job.finish(),
                    };
                    // While training, a passing check stays until a newer
                    // one passes: the polish after it may cross a bound
                    // back and forth (|∇H_d(x*)| near 1e-3), and the design
                    // is solved by the model it judged, which the explorer
                    // animates and exports. Paused, the model there is is
                    // the one to judge. A newer pass after the first waits
                    // for its view (`pending`).
                    if check.report.passed && self.judged_view().is_some() {
                        self.pending = Some(check);
                    } else if check.report.passed || !self.check_passed() || !self.training {
                        self.metrics = Some(check);
                    }
                }
            }
        }
        while self.metrics_job.is_none() && start.elapsed() < budget {
            let Some(running) = self.region_job.as_mut() else {
                break;
            };
            if let Some(region) = running.advance() {
                self.region = Some(region);
                self.region_job = None;
                // The next waits from here: an estimate longer than the
                // refresh time would otherwise follow another at once,
                // and a solved model's live check (which waits for it)
                // would never run again.
                self.region_at = Some(Instant::now());
                self.regions_finished += 1;
            }
        }
        // A finished check leaves time the map can use.
        self.advance_map_until(start, budget);
        self.promote_pending();
        let left = budget.saturating_sub(start.elapsed());
        if !left.is_zero() {
            self.robustness
                .advance(&view_model, view_step, left, self.check_passed());
        }
    }

    /// Whether a live check is past its grid with every criterion there
    /// passing: its closed-loop runs decide whether the design is solved,
    /// so they come before training and the view (a second or so).
    pub fn check_deciding(&self) -> bool {
        self.metrics_job
            .as_ref()
            .is_some_and(|running| running.job.passed_on_grid())
    }

    /// The step of the last live check finished, kept or not.
    pub fn checked_step(&self) -> Option<u64> {
        self.checked_step
    }

    /// The step of a newer passing check waiting for its view.
    pub fn pending_step(&self) -> Option<u64> {
        self.pending.as_ref().map(|pending| pending.at_step)
    }

    /// The passing check whose model the view is of: set once solved
    /// while training polishes on (paused, the view is of the model there
    /// is, as the check is).
    fn judged_view(&self) -> Option<&LiveCheck> {
        let judged = self.view_first && self.training;
        let shown = self.metrics.as_ref().filter(|m| m.report.passed);
        self.pending.as_ref().or(shown).filter(|_| judged)
    }

    /// A pending pass replaces the check shown once its view is whole, or
    /// at once when training stops or the view no longer comes first.
    fn promote_pending(&mut self) {
        let ready = self.pending.as_ref().is_some_and(|pending| {
            !self.training || !self.view_first || self.view_whole(pending.at_step)
        });
        if ready {
            self.metrics = self.pending.take();
        }
    }

    /// Whether the map and, where one can be estimated, the region
    /// estimate are of the model at `step` (of the current torque limit).
    fn view_whole(&self, step: u64) -> bool {
        let map_current =
            !self.map_outdated && self.map.as_ref().is_some_and(|m| m.at_step == step);
        map_current && (self.region_current(step) || !self.region_affordable)
    }

    /// Whether the latest live check passed.
    fn check_passed(&self) -> bool {
        self.metrics.as_ref().is_some_and(|m| m.report.passed)
    }

    /// Starts a live check of the model at `step` if none runs and the last
    /// is of an older step. Until solved, a region estimate under way
    /// waits for it (the check says when the design is solved, and a
    /// failing one ends after its grid); once the view comes first, the
    /// check waits for the estimate, and while the view is of a judged
    /// model, for that view to be whole: a newer pass
    /// would otherwise restart the map and the estimate before they
    /// reached the screen (lesson 7 chased passes for 31 s in one run).
    fn start_check(&mut self, model: &impl Fn() -> TrainedModel, step: u64) {
        let region_first = self.view_first && self.region_job.is_some();
        if !self.metrics_enabled || self.metrics_job.is_some() || region_first {
            return;
        }
        if self.pending.is_some() {
            return;
        }
        if let Some(judged_step) = self.judged_view().map(|m| m.at_step) {
            if !self.view_whole(judged_step) {
                return;
            }
        }
        if self.check_from_step.is_some_and(|from| step <= from) {
            return;
        }
        self.check_from_step = None;
        if self.checked_step != Some(step) {
            let model = model();
            self.region_affordable = nidapbc_core::region::affordable(2 * model.dof()).is_ok();
            let config = CheckConfig::default_for(model.dof());
            self.metrics_job = Some(RunningCheck {
                job: CheckJob::live(model, config),
                at_step: step,
                started: Instant::now(),
            });
        }
    }

    /// Starts a region estimate of the model at `step` if the design is
    /// solved or training paused, no job of the check's runs nor waits
    /// (`check_from_step`: the check comes first),
    /// the last estimate is of another step or torque limit,
    /// and `REGION_REFRESH_S` has passed since the last one started or
    /// finished (at once for a new torque limit).
    fn start_region(&mut self, model: &impl Fn() -> TrainedModel, step: u64) {
        let region_due = self.region.as_ref().is_none_or(|r| {
            r.torque_limit != self.torque_limit
                || self
                    .region_at
                    .is_none_or(|t| t.elapsed().as_secs_f64() >= REGION_REFRESH_S)
        });
        // While unsolved training goes on, no estimate: it is of a model
        // that will not stay, and its pieces of an untrained model (the
        // runs from every point where H_d rises, thousands) took seconds
        // each in wasm and stalled the training beside them.
        let wanted = self.view_first || !self.training;
        if self.metrics_enabled
            && wanted
            && self.metrics_job.is_none()
            && self.region_job.is_none()
            && self.check_from_step.is_none()
            && !self.region_current(step)
            && region_due
            && nidapbc_core::region::affordable(2 * model().dof()).is_ok()
        {
            self.region_at = Some(Instant::now());
            self.region_job = Some(RunningRegion::new(&model(), step, self.torque_limit));
        }
    }

    /// Advances the map job until `start + until` or until it finishes.
    fn advance_map_until(&mut self, start: Instant, until: Duration) {
        while start.elapsed() < until {
            let Some(job) = self.map_job.as_mut() else {
                break;
            };
            if job.advance() {
                self.map = self.map_job.take().map(MapJob::finish);
                self.maps_finished += 1;
            }
        }
    }

    /// Whether the region estimate is of the model at `step` and of the
    /// current torque limit.
    fn region_current(&self, step: u64) -> bool {
        self.region
            .as_ref()
            .is_some_and(|r| r.at_step == step && r.torque_limit == self.torque_limit)
    }

    /// Whether nothing is left to do for the model at `step`: no job runs
    /// and the map (and the check and region estimate, if enabled) are of
    /// that step.
    pub fn is_idle(&self, step: u64) -> bool {
        let map_current =
            !self.map_outdated && self.map.as_ref().is_some_and(|m| m.at_step == step);
        let metrics_current =
            !self.metrics_enabled || (self.checked_step == Some(step) && self.region_current(step));
        self.map_job.is_none()
            && self.metrics_job.is_none()
            && self.pending.is_none()
            && self.region_job.is_none()
            && map_current
            && metrics_current
            && self.robustness.is_idle(step, self.check_passed())
    }

    /// Progress of the region estimate in [0, 1], if one is running.
    pub fn region_progress(&self) -> Option<f64> {
        self.region_job.as_ref().map(RunningRegion::progress)
    }

    /// Progress of the live check in [0, 1], if one is running.
    pub fn metrics_progress(&self) -> Option<f64> {
        self.metrics_job
            .as_ref()
            .map(|running| running.job.progress())
    }
}

impl MapJob {
    fn new(
        model: TrainedModel,
        at_step: u64,
        slice: Slice,
        torque_limit: Option<f64>,
        with_basin: bool,
    ) -> Self {
        let n = model.dof();
        let axes = slice.axes(n);
        let lo = model.design.domain.lower();
        let hi = model.design.domain.upper();
        let base = model.design.x_star();
        let x_range = (lo[axes.0], hi[axes.0]);
        let y_range = (lo[axes.1], hi[axes.1]);
        let res = MAP_RESOLUTION;
        let mut points = Vec::with_capacity(res * res * 2 * n);
        for row in 0..res {
            for col in 0..res {
                let mut x = base.clone();
                x[axes.0] = x_range.0 + (x_range.1 - x_range.0) * col as f64 / (res - 1) as f64;
                x[axes.1] = y_range.0 + (y_range.1 - y_range.0) * row as f64 / (res - 1) as f64;
                points.extend(x);
            }
        }
        // Trajectories start on the slice so that they are drawn where they
        // begin: SPEC §7 offsets for the pendulum, slice-plane offsets else.
        let t_end_s = if n == 1 { 5.0 } else { 8.0 };
        let offsets: Vec<Vec<f64>> = if n == 1 {
            spec_initial_offsets(1).into_iter().take(4).collect()
        } else {
            [
                (0.6, 0.6),
                (-0.6, -0.6),
                (0.6, -0.6),
                (-0.6, 0.6),
                (0.0, 0.7),
            ]
            .iter()
            .map(|(a, b)| {
                let mut o = vec![0.0; 2 * n];
                o[axes.0] = *a;
                o[axes.1] = *b;
                o
            })
            .collect()
        };
        let sim = SimConfig {
            t_end_s,
            record_every: 5,
            torque_limit,
            ..SimConfig::default()
        };
        let runs = offsets
            .iter()
            .map(|o| Simulation::new(&model.design.state_from_offset(o), &sim))
            .collect();
        let basin =
            with_basin.then(|| BasinJob::new(model.clone(), basin_config(n, axes, torque_limit)));
        Self {
            at_step,
            axes,
            x_range,
            y_range,
            points,
            cursor: 0,
            h_d: vec![],
            matching: vec![],
            lyap_min_eig: vec![],
            baseline_h_d: vec![],
            basin,
            runs,
            evaluator: model.evaluator(),
            model,
        }
    }

    /// One piece of work; `true` when finished.
    fn advance(&mut self) -> bool {
        let n = self.model.dof();
        let d = 2 * n;
        let total = self.points.len() / d;
        if self.cursor < total {
            let end = (self.cursor + GRID_CHUNK).min(total);
            let chunk = &self.points[self.cursor * d..end * d];
            let values = grid_values(&self.model, chunk, true);
            let a = self.model.design.interconnection();
            for k in 0..end - self.cursor {
                let norm_sq: f64 = (0..n)
                    .map(|i| values.matching_residual(&a, k, i).powi(2))
                    .sum();
                self.matching.push(norm_sq.sqrt());
            }
            self.h_d.extend(values.h_d);
            self.lyap_min_eig.extend(values.hess_min_eig);
            let (system, design) = (&self.model.system, &self.model.design);
            self.baseline_h_d.extend(
                chunk
                    .chunks_exact(d)
                    .map(|x| baseline_energy(system, design, x)),
            );
            self.cursor = end;
            return false;
        }
        let evaluator = &mut self.evaluator;
        if let Some(run) = self.runs.iter_mut().find(|run| !run.is_finished()) {
            run.advance(
                &self.model.system,
                SIM_PIECE_STEPS,
                |x| evaluator.control(x),
                |_| 0.0,
            );
            return false;
        }
        match self.basin.as_mut() {
            Some(basin) => basin.advance(BASIN_PIECE_STEPS),
            None => true,
        }
    }

    fn finish(self) -> LandscapeMap {
        let (a, b) = self.axes;
        let x_star = self.model.design.x_star();
        LandscapeMap {
            at_step: self.at_step,
            axes: self.axes,
            x_range: self.x_range,
            y_range: self.y_range,
            h_d: self.h_d,
            matching: self.matching,
            lyap_min_eig: self.lyap_min_eig,
            baseline_h_d: self.baseline_h_d,
            basin: self.basin.map(Job::finish),
            trajectories: self
                .runs
                .iter()
                .map(|run| run.trajectory().x.iter().map(|x| [x[a], x[b]]).collect())
                .collect(),
            x_star: [x_star[a], x_star[b]],
        }
    }
}
