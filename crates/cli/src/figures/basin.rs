//! The basin-of-attraction PNG: settling times of the neural and the
//! baseline controller over a slice of the state space, side by side.

use std::path::Path;

use plotters::prelude::*;

use super::plot::{
    draw_error, ensure_font, tick_label, viridis, FigureError, CAPTION, FAMILY, MARGIN, X_LABELS,
};

/// The basins of attraction side by side (neural, baseline) as a PNG: a
/// cell is coloured by its settling time (viridis, 0 to the horizon) if
/// its run reaches `x*`, dark grey if not.
pub fn write_basin_png(
    map: &nidapbc_core::basin::BasinMap,
    axis_names: (&str, &str),
    horizon_s: f64,
    x_star: (f64, f64),
    path: &Path,
) -> Result<(), FigureError> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (1400, 660)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_error)?;
    let body = root
        .titled(
            &format!("Basins of attraction · bright: settles fast, dark: slow (up to {horizon_s:.0} s), grey: does not reach x*"),
            (FAMILY, 18),
        )
        .map_err(draw_error)?;
    let (neural_share, baseline_share) = map.fractions();
    let (left, right) = body.split_horizontally(700);
    for (area, cells, title) in [
        (
            &left,
            &map.neural,
            format!("Neural IDA-PBC: {:.0} % reach x*", neural_share * 100.0),
        ),
        (
            &right,
            &map.baseline,
            format!("Baseline: {:.0} % reach x*", baseline_share * 100.0),
        ),
    ] {
        let (x0, x1) = map.x_range;
        let (y0, y1) = map.y_range;
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FAMILY, CAPTION))
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(75)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(axis_names.0)
            .y_desc(axis_names.1)
            .label_style((FAMILY, 17))
            .axis_desc_style((FAMILY, 19))
            .x_label_formatter(&|v| tick_label(*v, x1 - x0))
            .y_label_formatter(&|v| tick_label(*v, y1 - y0))
            .draw()
            .map_err(draw_error)?;
        let per_axis = map.per_axis;
        let dx = (x1 - x0) / (per_axis - 1).max(1) as f64;
        let dy = (y1 - y0) / (per_axis - 1).max(1) as f64;
        chart
            .draw_series(cells.iter().enumerate().map(|(k, cell)| {
                let (ix, iy) = (k % per_axis, k / per_axis);
                let centre = (x0 + ix as f64 * dx, y0 + iy as f64 * dy);
                let colour = match cell {
                    Some(t) => viridis(1.0 - (t / horizon_s.max(1e-9)).clamp(0.0, 1.0)),
                    None => RGBColor(60, 60, 60),
                };
                Rectangle::new(
                    [
                        (centre.0 - dx / 2.0, centre.1 - dy / 2.0),
                        (centre.0 + dx / 2.0, centre.1 + dy / 2.0),
                    ],
                    colour.filled(),
                )
            }))
            .map_err(draw_error)?;
        chart
            .draw_series([
                Circle::new(x_star, 9, WHITE.stroke_width(3)),
                Circle::new(x_star, 9, BLACK.stroke_width(1)),
            ])
            .map_err(draw_error)?;
    }
    root.present().map_err(draw_error)
}
