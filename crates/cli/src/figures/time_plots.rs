//! The time-plot figures: trajectories, and torque with desired energy,
//! as time panels beside a legend of controllers and initial states.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use nidapbc_core::sim::Trajectory;

use super::data::FigureData;
use super::plot::{
    draw_error, finite_range, joint_subscript, tick_label, FigureError, FAMILY, RUN_COLOURS,
};

/// At most this many samples per plotted line.
const MAX_LINE_POINTS: usize = 800;

/// One plotted line.
struct Line {
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    dashed: bool,
}

/// `(t, value)` samples of a trajectory up to `t_max`, thinned.
fn samples(t_s: &[f64], value: impl Fn(usize) -> f64, t_max: f64) -> Vec<(f64, f64)> {
    let last = t_s.iter().take_while(|&&t| t <= t_max + 1e-9).count();
    let every = last.div_ceil(MAX_LINE_POINTS).max(1);
    let mut points: Vec<(f64, f64)> = (0..last)
        .step_by(every)
        .map(|i| (t_s[i], value(i)))
        .filter(|(_, v)| v.is_finite())
        .collect();
    if last > 0 && (last - 1) % every != 0 {
        let v = value(last - 1);
        if v.is_finite() {
            points.push((t_s[last - 1], v));
        }
    }
    points
}

/// Solid neural and dashed baseline lines of one quantity for every run.
fn run_lines(data: &FigureData, value: impl Fn(&Trajectory, usize) -> f64 + Copy) -> Vec<Line> {
    let mut lines = Vec::new();
    for (r, run) in data.runs.iter().enumerate() {
        let colour = RUN_COLOURS[r % RUN_COLOURS.len()];
        for (traj, dashed) in [(&run.baseline, true), (&run.neural, false)] {
            lines.push(Line {
                points: samples(&traj.t_s, |i| value(traj, i), data.t_plot_s),
                colour,
                dashed,
            });
        }
    }
    lines
}

/// A time plot of several lines, with an optional dotted reference level.
fn draw_time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    lines: &[Line],
    t_max: f64,
    reference: Option<(f64, &str)>,
) -> Result<(), FigureError> {
    let (mut lo, mut hi) = finite_range(
        lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1))
            .chain(reference.map(|r| r.0)),
    );
    let pad = 0.06 * (hi - lo);
    lo -= pad;
    hi += pad;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 21))
        .margin(10)
        .margin_right(18)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .light_line_style(BLACK.mix(0.06))
        .bold_line_style(BLACK.mix(0.15))
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .x_label_formatter(&|v| tick_label(*v, t_max))
        .y_label_formatter(&|v| tick_label(*v, hi - lo))
        .draw()
        .map_err(draw_error)?;
    if let Some((level, label)) = reference {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, level), (t_max, level)],
                3,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(draw_error)?;
        chart
            .draw_series([Text::new(
                label.to_string(),
                (t_max, level),
                (FAMILY, 15)
                    .into_font()
                    .color(&BLACK.mix(0.75))
                    .pos(Pos::new(HPos::Right, VPos::Bottom)),
            )])
            .map_err(draw_error)?;
    }
    // Baselines first so the neural lines are on top.
    for line in lines.iter().filter(|l| l.dashed) {
        chart
            .draw_series(DashedLineSeries::new(
                line.points.iter().copied(),
                7,
                5,
                line.colour.mix(0.85).stroke_width(2),
            ))
            .map_err(draw_error)?;
    }
    for line in lines.iter().filter(|l| !l.dashed) {
        chart
            .draw_series(LineSeries::new(
                line.points.iter().copied(),
                line.colour.stroke_width(2),
            ))
            .map_err(draw_error)?;
    }
    Ok(())
}

/// The legend column: line styles, then one colour per initial condition.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &FigureData,
) -> Result<(), FigureError> {
    let font = (FAMILY, 16).into_font();
    let heading = (FAMILY, 17).into_font();
    let x = 10;
    let mut y = 60;
    let sample = |y: i32| [(x, y), (x + 44, y)];
    area.draw(&Text::new("Controllers", (x, y), heading.clone()))
        .map_err(draw_error)?;
    y += 30;
    area.draw(&PathElement::new(sample(y), BLACK.stroke_width(2)))
        .map_err(draw_error)?;
    area.draw(&Text::new("Neural IDA-PBC", (x + 54, y - 9), font.clone()))
        .map_err(draw_error)?;
    y += 26;
    area.draw(&DashedPathElement::new(
        sample(y),
        7,
        5,
        BLACK.stroke_width(2),
    ))
    .map_err(draw_error)?;
    area.draw(&Text::new(
        "baseline (potential compensation)",
        (x + 54, y - 9),
        font.clone(),
    ))
    .map_err(draw_error)?;
    y += 44;
    let coords = if data.n == 1 {
        "x₀ = (q, p)".to_string()
    } else {
        let q: Vec<String> = (0..data.n)
            .map(|i| format!("q{}", joint_subscript(data.n, i)))
            .collect();
        let p: Vec<String> = (0..data.n)
            .map(|i| format!("p{}", joint_subscript(data.n, i)))
            .collect();
        format!("x₀ = ({}, {})", q.join(", "), p.join(", "))
    };
    area.draw(&Text::new("Initial state", (x, y), heading.clone()))
        .map_err(draw_error)?;
    y += 22;
    area.draw(&Text::new(coords, (x, y), font.clone()))
        .map_err(draw_error)?;
    y += 32;
    for (r, run) in data.runs.iter().enumerate() {
        let colour = RUN_COLOURS[r % RUN_COLOURS.len()];
        area.draw(&PathElement::new(
            [(x, y), (x + 30, y)],
            colour.stroke_width(4),
        ))
        .map_err(draw_error)?;
        let entries: Vec<String> = run.x0.iter().map(|v| format!("{v:.2}")).collect();
        area.draw(&Text::new(
            format!("({})", entries.join(", ")),
            (x + 40, y - 9),
            font.clone(),
        ))
        .map_err(draw_error)?;
        y += 26;
    }
    Ok(())
}

fn legend_width(n: usize) -> u32 {
    match n {
        1 => 230,
        2 => 300,
        // Six or eight numbers per initial state.
        _ => 300 + 90 * (n as u32 - 2),
    }
}

pub(crate) fn draw_trajectories<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &FigureData,
) -> Result<(), FigureError> {
    let n = data.n;
    let body = root
        .titled(
            &format!("{}: closed-loop states", data.case_label),
            (FAMILY, 26),
        )
        .map_err(draw_error)?;
    let (plots, legend) = body.split_horizontally(body.dim_in_pixel().0 - legend_width(n));
    draw_legend(&legend, data)?;
    let panels = plots.split_evenly((2, n));
    let sub = |i: usize| joint_subscript(n, i);
    for i in 0..n {
        let q_star = data.q_star[i];
        draw_time_panel(
            &panels[i],
            &format!("Angle q{}(t)", sub(i)),
            &format!("q{} (rad)", sub(i)),
            &run_lines(data, |t, k| t.x[k][i]),
            data.t_plot_s,
            Some((q_star, &format!("q{}* = {q_star:.3}", sub(i)))),
        )?;
        draw_time_panel(
            &panels[n + i],
            &format!("Momentum p{}(t)", sub(i)),
            &format!("p{} (kg·m²/s)", sub(i)),
            &run_lines(data, |t, k| t.x[k][n + i]),
            data.t_plot_s,
            Some((0.0, "0")),
        )?;
    }
    Ok(())
}

pub(crate) fn draw_control_energy<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &FigureData,
) -> Result<(), FigureError> {
    let n = data.n;
    let body = root
        .titled(
            &format!("{}: torque and desired energy", data.case_label),
            (FAMILY, 26),
        )
        .map_err(draw_error)?;
    let (plots, legend) = body.split_horizontally(body.dim_in_pixel().0 - legend_width(n));
    draw_legend(&legend, data)?;
    let (top, bottom) = plots.split_vertically(plots.dim_in_pixel().1 / 2);
    let torque_panels = top.split_evenly((1, n));
    let sub = |i: usize| joint_subscript(n, i);
    for (i, panel) in torque_panels.iter().enumerate() {
        draw_time_panel(
            panel,
            &format!("Torque u{}(t)", sub(i)),
            &format!("u{} (N·m)", sub(i)),
            &run_lines(data, |t, k| t.u[k][i]),
            data.t_plot_s,
            Some((0.0, "0")),
        )?;
    }
    draw_time_panel(
        &bottom,
        "Desired energy along the runs: H_d (neural, solid), H_d⁰ (baseline, dashed)",
        "H_d (J)",
        &run_lines(data, |t, k| t.h_d[k]),
        data.t_plot_s,
        None,
    )
}
