//! What the paper's figures show, computed once: the closed-loop runs
//! from the check's initial states and the energy maps.

use nalgebra::DMatrix;

use nidapbc_core::check::full::CheckConfig;
// The plotted time window ends once both runs settle as the check counts it.
use nidapbc_core::check::verdict::FINAL_STATE_TOLERANCE;
use nidapbc_core::design::spec_initial_offsets;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::model::{simulate_baseline, simulate_neural};
use nidapbc_core::sim::{SimConfig, Trajectory};

/// Heat-map cells per axis: fine for the PNG, coarser for the SVG so the
/// vector file stays a few hundred kilobytes.
const PNG_MAP_CELLS: usize = 160;
const SVG_MAP_CELLS: usize = 70;

/// Which of the two energy maps a file shows (see `FigureData`).
#[derive(Clone, Copy)]
pub(crate) enum MapResolution {
    Png,
    Svg,
}

/// One closed-loop run from one initial condition, neural and baseline.
pub(crate) struct Run {
    pub(crate) x0: Vec<f64>,
    pub(crate) neural: Trajectory,
    pub(crate) baseline: Trajectory,
}

/// `H_a` and `H_d` at the centres of a `cells × cells` grid of the map
/// plane, row-major with the first axis fastest.
pub(crate) struct EnergyMap {
    pub(crate) cells: usize,
    pub(crate) h_a: Vec<f64>,
    pub(crate) h_d: Vec<f64>,
}

/// Everything the figures show, computed once.
pub(crate) struct FigureData {
    pub(crate) n: usize,
    /// "Pendulum, J1 = 1.0" and the like.
    pub(crate) case_label: String,
    /// Map plane: ranges of its two axes and their labels.
    pub(crate) x_range: (f64, f64),
    pub(crate) y_range: (f64, f64),
    pub(crate) x_desc: String,
    pub(crate) y_desc: String,
    /// `x*` in the map plane.
    pub(crate) star_on_map: (f64, f64),
    pub(crate) map_png: EnergyMap,
    pub(crate) map_svg: EnergyMap,
    pub(crate) q_star: Vec<f64>,
    pub(crate) runs: Vec<Run>,
    /// End of the plotted time window, s.
    pub(crate) t_plot_s: f64,
}

impl FigureData {
    pub(crate) fn compute(model: &TrainedModel) -> Self {
        let n = model.dof();
        let design = &model.design;
        let domain = &design.domain;
        let system_label = match model.system.paper_plant() {
            Some(nidapbc_core::plant::PaperPlant::Pendulum) => "Pendulum".to_string(),
            _ => model.system.title(),
        };
        let mut case_label = format!(
            "{system_label}, J₁ = {}, c = {}, λ = {}",
            matrix_label(&design.j1),
            design.c,
            design.lambda
        );
        if let Some(rate) = design.rate {
            case_label.push_str(&format!(", c_cl = {rate} s⁻¹"));
        }
        let (x_range, y_range, x_desc, y_desc, star_on_map) = if n == 1 {
            (
                (domain.q_min[0], domain.q_max[0]),
                (domain.p_min[0], domain.p_max[0]),
                "q (rad)".to_string(),
                "p (kg·m²/s)".to_string(),
                (design.q_star[0], 0.0),
            )
        } else {
            (
                (domain.q_min[0], domain.q_max[0]),
                (domain.q_min[1], domain.q_max[1]),
                "q₁ (rad)".to_string(),
                "q₂ (rad)".to_string(),
                (design.q_star[0], design.q_star[1]),
            )
        };
        let mut evaluator = model.evaluator();
        let mut map = |cells: usize| {
            let d = 2 * n;
            let mut x = Vec::with_capacity(cells * cells * d);
            for iy in 0..cells {
                for ix in 0..cells {
                    let u = x_range.0 + (ix as f64 + 0.5) / cells as f64 * (x_range.1 - x_range.0);
                    let v = y_range.0 + (iy as f64 + 0.5) / cells as f64 * (y_range.1 - y_range.0);
                    let mut state = design.x_star();
                    if n == 1 {
                        state[0] = u;
                        state[1] = v;
                    } else {
                        // (q1, q2) with every momentum at zero.
                        state[0] = u;
                        state[1] = v;
                        state[n..].iter_mut().for_each(|p| *p = 0.0);
                    }
                    x.extend(state);
                }
            }
            let h_a = evaluator.h_a_values(&x);
            let h_d = evaluator.h_d_values(&x);
            EnergyMap { cells, h_a, h_d }
        };
        let map_png = map(PNG_MAP_CELLS);
        let map_svg = map(SVG_MAP_CELLS);

        let sim = SimConfig {
            record_every: 1,
            ..CheckConfig::default_for(n).sim
        };
        let x_star = design.x_star();
        let runs: Vec<Run> = spec_initial_offsets(n)
            .iter()
            .map(|offset| {
                let x0 = design.state_from_offset(offset);
                let neural = simulate_neural(&mut evaluator, &x0, &sim);
                let baseline = simulate_baseline(&model.system, design, &x0, &sim);
                Run {
                    x0,
                    neural,
                    baseline,
                }
            })
            .collect();
        // Show the runs until the slowest has settled (with a margin), not
        // the long flat tail of the check's horizon.
        let slowest = runs
            .iter()
            .flat_map(|r| [&r.neural, &r.baseline])
            .map(|t| {
                t.settling_time(&x_star, FINAL_STATE_TOLERANCE)
                    .unwrap_or(sim.t_end_s)
            })
            .fold(0.0, f64::max);
        let t_plot_s = (slowest * 1.2 + 0.5).ceil().clamp(2.0, sim.t_end_s);
        Self {
            n,
            case_label,
            x_range,
            y_range,
            x_desc,
            y_desc,
            star_on_map,
            map_png,
            map_svg,
            q_star: design.q_star.clone(),
            runs,
            t_plot_s,
        }
    }
}

/// `1.0`, `diag(-0.5)`, `diag(1, 2)` or the full rows of a matrix.
fn matrix_label(m: &DMatrix<f64>) -> String {
    let n = m.nrows();
    if n == 1 {
        return format!("{:?}", m[(0, 0)]);
    }
    let diagonal = (0..n).all(|i| (0..n).all(|j| i == j || m[(i, j)] == 0.0));
    if diagonal {
        let first = m[(0, 0)];
        if (0..n).all(|i| m[(i, i)] == first) {
            return format!("diag({first:?})");
        }
        let entries: Vec<String> = (0..n).map(|i| format!("{:?}", m[(i, i)])).collect();
        return format!("diag({})", entries.join(", "));
    }
    let rows: Vec<String> = (0..n)
        .map(|i| {
            let row: Vec<String> = (0..n).map(|j| format!("{:?}", m[(i, j)])).collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}
