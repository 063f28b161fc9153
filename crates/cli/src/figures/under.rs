//! Figures of an underactuated model (SPEC §9), PNG and SVG:
//! - `v_d_maps`: the learned `V_d` and the analytic one over the q-domain
//!   on one colour scale, and `log10 |potential residual|` of the learned;
//! - `trajectories`: `q1(t)`, `q2(t)` and `u(t)` of the neural closed loop
//!   (solid) against the analytic baseline (dashed) from the check's
//!   initial states.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use nidapbc_core::check::under::{simulate, UnderCheckConfig};
use nidapbc_core::closed_loop::Controller;
use nidapbc_core::sim::Trajectory;
use nidapbc_core::under::model::UnderModel;

use super::plot::{
    contour_segments, draw_colour_bar, draw_error, ensure_font, finite_range, tick_label, viridis,
    FigureError, FAMILY, RUN_COLOURS,
};

const CELLS: usize = 121;

/// The three maps over the q-domain (row-major, `q1` fastest).
struct Maps {
    neural: Vec<f64>,
    analytic: Vec<f64>,
    log_residual: Vec<f64>,
}

fn cell_q(model: &UnderModel, ix: usize, iy: usize) -> [f64; 2] {
    let (lo, hi) = (&model.design.q_min, &model.design.q_max);
    let at = |i: usize, k: usize| lo[i] + (hi[i] - lo[i]) * (k as f64 + 0.5) / CELLS as f64;
    [at(0, ix), at(1, iy)]
}

fn maps(model: &UnderModel) -> Maps {
    let qs: Vec<f64> = (0..CELLS * CELLS)
        .flat_map(|k| cell_q(model, k % CELLS, k / CELLS))
        .collect();
    let landscape = model.landscape(&qs);
    Maps {
        neural: landscape.v_d,
        analytic: landscape.analytic_v_d,
        log_residual: landscape
            .residual
            .iter()
            .map(|r| r.max(1e-12).log10())
            .collect(),
    }
}

fn heat_map<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    model: &UnderModel,
    values: &[f64],
    (vmin, vmax): (f64, f64),
    title: &str,
    bar: &str,
) -> Result<(), FigureError> {
    let (map_area, bar_area) = area.split_horizontally(area.dim_in_pixel().0 - 110);
    let (x0, x1) = (model.design.q_min[0], model.design.q_max[0]);
    let (y0, y1) = (model.design.q_min[1], model.design.q_max[1]);
    let mut chart = ChartBuilder::on(&map_area)
        .caption(title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("q₁")
        .y_desc("q₂")
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .x_label_formatter(&|v| tick_label(*v, x1 - x0))
        .y_label_formatter(&|v| tick_label(*v, y1 - y0))
        .draw()
        .map_err(draw_error)?;
    let (dx, dy) = ((x1 - x0) / CELLS as f64, (y1 - y0) / CELLS as f64);
    let span = vmax - vmin;
    chart
        .draw_series((0..CELLS * CELLS).map(|k| {
            let corner = (x0 + (k % CELLS) as f64 * dx, y0 + (k / CELLS) as f64 * dy);
            let colour = viridis((values[k] - vmin) / span);
            Rectangle::new([corner, (corner.0 + dx, corner.1 + dy)], colour.filled())
        }))
        .map_err(draw_error)?;
    let centre = |ix: usize, iy: usize| (x0 + (ix as f64 + 0.5) * dx, y0 + (iy as f64 + 0.5) * dy);
    let mut segments = Vec::new();
    for level in 1..12 {
        contour_segments(
            values,
            CELLS,
            vmin + span * level as f64 / 12.0,
            &centre,
            &mut segments,
        );
    }
    chart
        .draw_series(
            segments
                .iter()
                .map(|&(a, b)| PathElement::new(vec![a, b], WHITE.mix(0.6).stroke_width(1))),
        )
        .map_err(draw_error)?;
    chart
        .draw_series([Cross::new((0.0, 0.0), 6, WHITE.stroke_width(2))])
        .map_err(draw_error)?;
    draw_colour_bar(&bar_area, vmin, vmax, bar)
}

fn draw_maps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    model: &UnderModel,
) -> Result<(), FigureError> {
    root.fill(&WHITE).map_err(draw_error)?;
    let body = root
        .titled(
            &format!("{}: desired potential V_d over q", model.plant.title()),
            (FAMILY, 26),
        )
        .map_err(draw_error)?;
    let maps = maps(model);
    let panels = body.split_evenly((1, 3));
    let shared = finite_range(maps.neural.iter().chain(&maps.analytic).copied());
    heat_map(
        &panels[0],
        model,
        &maps.neural,
        shared,
        "learned V_d",
        "V_d",
    )?;
    heat_map(
        &panels[1],
        model,
        &maps.analytic,
        shared,
        "analytic V_d (baseline)",
        "V_d",
    )?;
    let residual_range = finite_range(maps.log_residual.iter().copied());
    heat_map(
        &panels[2],
        model,
        &maps.log_residual,
        residual_range,
        "log₁₀ |G⊥(∇V − M_d M⁻¹∇V_d)|",
        "log₁₀",
    )
}

fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[(Trajectory, Trajectory)],
    value: impl Fn(&Trajectory, usize) -> f64,
    label: &str,
) -> Result<(), FigureError> {
    let t_max = runs
        .iter()
        .flat_map(|(n, a)| n.t_s.last().into_iter().chain(a.t_s.last()))
        .fold(1.0_f64, |m, t| m.max(*t));
    let (lo, hi) = finite_range(
        runs.iter()
            .flat_map(|(n, a)| [n, a])
            .flat_map(|t| (0..t.t_s.len()).map(|i| value(t, i)).collect::<Vec<_>>()),
    );
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(label)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .draw()
        .map_err(draw_error)?;
    for (k, (neural, analytic)) in runs.iter().enumerate() {
        let colour = RUN_COLOURS[k % RUN_COLOURS.len()];
        let points = |t: &Trajectory| -> Vec<(f64, f64)> {
            let step = (t.t_s.len() / 600).max(1);
            (0..t.t_s.len())
                .step_by(step)
                .map(|i| (t.t_s[i], value(t, i)))
                .filter(|p| p.1.is_finite())
                .collect()
        };
        chart
            .draw_series([PathElement::new(points(neural), colour.stroke_width(2))])
            .map_err(draw_error)?;
        chart
            .draw_series([DashedPathElement::new(
                points(analytic),
                6,
                4,
                colour.stroke_width(1),
            )])
            .map_err(draw_error)?;
    }
    Ok(())
}

fn draw_trajectories<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    model: &UnderModel,
) -> Result<(), FigureError> {
    root.fill(&WHITE).map_err(draw_error)?;
    let body = root
        .titled(
            &format!(
                "{}: neural IDA-PBC (solid) against the analytic baseline (dashed)",
                model.plant.title()
            ),
            (FAMILY, 24),
        )
        .map_err(draw_error)?;
    let config = UnderCheckConfig::default_for(&model.plant);
    let neural = simulate(
        model,
        Controller::Neural,
        &config.initial_states,
        &config.sim,
    );
    let analytic = simulate(
        model,
        Controller::Baseline,
        &config.initial_states,
        &config.sim,
    );
    let runs: Vec<(Trajectory, Trajectory)> = neural.into_iter().zip(analytic).collect();
    let panels = body.split_evenly((3, 1));
    time_panel(&panels[0], &runs, |t, i| t.x[i][0], "q₁")?;
    time_panel(&panels[1], &runs, |t, i| t.x[i][1], "q₂")?;
    time_panel(&panels[2], &runs, |t, i| t.u[i][0], "u")
}

/// Writes `v_d_maps` and `trajectories` (PNG and SVG) into `out_dir`.
pub fn write_figures(model: &UnderModel, out_dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    std::fs::create_dir_all(out_dir).map_err(|error| FigureError::CreateDir {
        path: out_dir.to_path_buf(),
        error,
    })?;
    ensure_font()?;
    let mut written = Vec::new();
    for (stem, size, maps) in [
        ("v_d_maps", (1800, 560), true),
        ("trajectories", (1200, 1000), false),
    ] {
        fn draw<DB: DrawingBackend>(
            root: &DrawingArea<DB, Shift>,
            model: &UnderModel,
            maps: bool,
        ) -> Result<(), FigureError> {
            if maps {
                draw_maps(root, model)
            } else {
                draw_trajectories(root, model)
            }
        }
        let png_path = out_dir.join(format!("{stem}.png"));
        {
            let root = BitMapBackend::new(&png_path, size).into_drawing_area();
            draw(&root, model, maps)?;
            root.present().map_err(|e| FigureError::Write {
                path: png_path.clone(),
                reason: e.to_string(),
            })?;
        }
        if !png_path.is_file() {
            return Err(FigureError::Missing(png_path));
        }
        written.push(png_path);
        let svg_path = out_dir.join(format!("{stem}.svg"));
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            draw(&root, model, maps)?;
            root.present().map_err(draw_error)?;
        }
        std::fs::write(&svg_path, svg).map_err(|e| FigureError::Write {
            path: svg_path.clone(),
            reason: e.to_string(),
        })?;
        written.push(svg_path);
    }
    Ok(written)
}
