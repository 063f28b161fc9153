//! The energy-map figure: heat maps of `H_a` and `H_d` with contours,
//! `x*` marked and colour bars.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::data::{FigureData, MapResolution};
use super::plot::{
    contour_segments, draw_colour_bar, draw_error, finite_range, tick_label, viridis, FigureError,
    CAPTION, FAMILY, MARGIN, X_LABELS,
};

/// Contour levels drawn over each heat map.
const CONTOUR_LEVELS: usize = 12;

pub(crate) fn draw_energy_maps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &FigureData,
    resolution: MapResolution,
) -> Result<(), FigureError> {
    let body = root
        .titled(&data.case_label, (FAMILY, 28))
        .map_err(draw_error)?;
    let map = match resolution {
        MapResolution::Png => &data.map_png,
        MapResolution::Svg => &data.map_svg,
    };
    let (left, right) = body.split_horizontally(body.dim_in_pixel().0 / 2);
    let plane = if data.n == 1 {
        "(q, p)"
    } else {
        "(q₁, q₂) at p = 0"
    };
    draw_heat_map(
        &left,
        data,
        map.cells,
        &map.h_a,
        &format!("Added energy H_a over {plane}"),
        "H_a (J)",
    )?;
    draw_heat_map(
        &right,
        data,
        map.cells,
        &map.h_d,
        &format!("Desired energy H_d = H + H_a over {plane}"),
        "H_d (J)",
    )
}

/// One heat map with contour lines, `x*` marked and a colour bar.
fn draw_heat_map<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &FigureData,
    cells: usize,
    values: &[f64],
    title: &str,
    bar_desc: &str,
) -> Result<(), FigureError> {
    let (vmin, vmax) = finite_range(values.iter().copied());
    let bar_width = 125;
    let (map_area, bar_area) = area.split_horizontally(area.dim_in_pixel().0 - bar_width);
    let (x0, x1) = data.x_range;
    let (y0, y1) = data.y_range;
    let mut chart = ChartBuilder::on(&map_area)
        .caption(title, (FAMILY, CAPTION))
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(data.x_desc.as_str())
        .y_desc(data.y_desc.as_str())
        .label_style((FAMILY, 17))
        .axis_desc_style((FAMILY, 19))
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|v| tick_label(*v, x1 - x0))
        .y_label_formatter(&|v| tick_label(*v, y1 - y0))
        .draw()
        .map_err(draw_error)?;
    let dx = (x1 - x0) / cells as f64;
    let dy = (y1 - y0) / cells as f64;
    let span = vmax - vmin;
    chart
        .draw_series((0..cells * cells).map(|k| {
            let (ix, iy) = (k % cells, k / cells);
            let corner = (x0 + ix as f64 * dx, y0 + iy as f64 * dy);
            let colour = viridis((values[k] - vmin) / span);
            Rectangle::new([corner, (corner.0 + dx, corner.1 + dy)], colour.filled())
        }))
        .map_err(draw_error)?;
    // Contours on the lattice of cell centres.
    let centre = |ix: usize, iy: usize| (x0 + (ix as f64 + 0.5) * dx, y0 + (iy as f64 + 0.5) * dy);
    let mut segments = Vec::new();
    for level in 1..CONTOUR_LEVELS {
        let v = vmin + span * level as f64 / CONTOUR_LEVELS as f64;
        contour_segments(values, cells, v, &centre, &mut segments);
    }
    chart
        .draw_series(
            segments
                .iter()
                .map(|&(a, b)| PathElement::new(vec![a, b], WHITE.mix(0.7).stroke_width(1))),
        )
        .map_err(draw_error)?;
    // x*: a white ring around a black cross, labelled.
    let star = data.star_on_map;
    chart
        .draw_series([
            Circle::new(star, 9, WHITE.stroke_width(3)),
            Circle::new(star, 9, BLACK.stroke_width(1)),
        ])
        .map_err(draw_error)?;
    chart
        .draw_series([Cross::new(star, 5, BLACK.stroke_width(2))])
        .map_err(draw_error)?;
    // The label sits up-right of the marker, offset in pixels.
    chart
        .draw_series([EmptyElement::at(star)
            + Text::new(
                "x*",
                (11, -11),
                (FAMILY, 20)
                    .into_font()
                    .color(&WHITE)
                    .pos(Pos::new(HPos::Left, VPos::Bottom)),
            )])
        .map_err(draw_error)?;
    draw_colour_bar(&bar_area, vmin, vmax, bar_desc)
}
