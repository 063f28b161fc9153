//! The sweep of `nidapbc robust` as a PNG: the share of runs that succeed
//! and the median cost against the mismatch δ, the neural controller
//! (solid) beside the baseline (dashed).

use std::path::Path;

use plotters::prelude::*;

use nidapbc_core::robust::monte_carlo::{ControllerSummary, RobustReport};

use super::plot::{
    draw_error, ensure_font, finite_range, tick_label, FigureError, FAMILY, RUN_COLOURS,
};

/// Two panels side by side: success (%) and median cost (log scale)
/// against δ (%).
pub fn write_sweep_png(report: &RobustReport, title: &str, path: &Path) -> Result<(), FigureError> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (1200, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_error)?;
    let c = &report.config;
    let body = root
        .titled(
            &format!(
                "{title}: {} draws × {} states, {} Hz{}",
                c.samples,
                report.initial_states.len(),
                c.digital.rate_hz,
                c.digital
                    .encoder_cpr
                    .map_or(", exact angles".into(), |cpr| format!(", {cpr} counts/rev"))
            ),
            (FAMILY, 20),
        )
        .map_err(draw_error)?;
    let (left, right) = body.split_horizontally(600);
    let deltas: Vec<f64> = report.sweep.iter().map(|e| 100.0 * e.delta).collect();
    let x_max = deltas.iter().copied().fold(1.0, f64::max);
    let series = |pick: fn(&ControllerSummary) -> f64| -> [Vec<(f64, f64)>; 2] {
        [
            report
                .sweep
                .iter()
                .map(|e| (100.0 * e.delta, pick(&e.neural)))
                .collect(),
            report
                .sweep
                .iter()
                .map(|e| (100.0 * e.delta, pick(&e.baseline)))
                .collect(),
        ]
    };
    let success = series(|s| 100.0 * s.success_fraction());
    let cost = series(|s| s.cost_median);
    // Success, linear 0–100 %.
    let mut chart = ChartBuilder::on(&left)
        .caption("runs that succeed (%)", (FAMILY, 19))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, -2.0..102.0)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .light_line_style(BLACK.mix(0.06))
        .x_desc("mismatch δ (%)")
        .y_desc("success (%)")
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .x_label_formatter(&|v| tick_label(*v, x_max))
        .draw()
        .map_err(draw_error)?;
    draw_pair(&mut chart, &success, SeriesLabelPosition::UpperRight)?;
    // Median cost, log scale over its finite range.
    let (lo, hi) = finite_range(cost.iter().flatten().map(|p| p.1).filter(|v| *v > 0.0));
    let (lo, hi) = (lo.max(1e-12) / 1.5, hi.max(lo * 10.0).max(1e-11) * 1.5);
    let mut chart = ChartBuilder::on(&right)
        .caption("median cost ∫ ‖x − x*‖² + ρ ‖u − u*‖² dt", (FAMILY, 19))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_max, (lo..hi).log_scale())
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .light_line_style(BLACK.mix(0.06))
        .x_desc("mismatch δ (%)")
        .y_desc("cost")
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .x_label_formatter(&|v| tick_label(*v, x_max))
        .y_label_formatter(&|v| cost_label(*v))
        .draw()
        .map_err(draw_error)?;
    let finite: [Vec<(f64, f64)>; 2] = cost.map(|line| {
        line.into_iter()
            .filter(|p| p.1.is_finite() && p.1 > 0.0)
            .collect()
    });
    draw_pair(&mut chart, &finite, SeriesLabelPosition::UpperLeft)?;
    root.present().map_err(draw_error)
}

/// A cost tick: plain between 0.01 and 1000, else in powers of ten.
fn cost_label(v: f64) -> String {
    if (0.01..1000.0).contains(&v.abs()) {
        format!("{}", (v * 100.0).round() / 100.0)
    } else {
        format!("{v:.1e}")
    }
}

/// The neural line (solid, with points) and the baseline's (dashed), with
/// their legend.
fn draw_pair<'a, DB: DrawingBackend + 'a, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    lines: &[Vec<(f64, f64)>; 2],
    legend: SeriesLabelPosition,
) -> Result<(), FigureError>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let (neural, baseline) = (RUN_COLOURS[0], RUN_COLOURS[1]);
    chart
        .draw_series(DashedLineSeries::new(
            lines[1].iter().copied(),
            7,
            5,
            baseline.stroke_width(2),
        ))
        .map_err(draw_error)?
        .label("baseline")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], baseline.stroke_width(2)));
    chart
        .draw_series(
            lines[1]
                .iter()
                .map(|p| Circle::new(*p, 4, baseline.filled())),
        )
        .map_err(draw_error)?;
    chart
        .draw_series(LineSeries::new(
            lines[0].iter().copied(),
            neural.stroke_width(2),
        ))
        .map_err(draw_error)?
        .label("neural")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], neural.stroke_width(2)));
    chart
        .draw_series(lines[0].iter().map(|p| Circle::new(*p, 4, neural.filled())))
        .map_err(draw_error)?;
    chart
        .configure_series_labels()
        .position(legend)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font((FAMILY, 15))
        .draw()
        .map_err(draw_error)?;
    Ok(())
}
