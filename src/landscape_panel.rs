//! The energy landscape: `H_d` (or where matching / the Lyapunov condition
//! fail) over a 2-D slice, with `x*`, closed-loop trajectories and the
//! animated pendulums' current states drawn over it.

use egui::{Color32, ColorImage, TextureHandle, TextureOptions, Ui};
use egui_plot::{
    HoverPosition, Legend, Line, MarkerShape, Plot, PlotImage, PlotPoint, PlotPoints, Points,
};

use super::analysis::{LandscapeMap, LiveRegion, MAP_RESOLUTION};
use super::region_contour::component_contour;
use super::state::ExplorerState;
use super::widgets::outline_plot;
use nidapbc_session::slice::{MapKind, Slice};

/// The texture of the last map drawn, rebuilt when the map changes.
#[derive(Default)]
pub struct LandscapeView {
    texture: Option<TextureHandle>,
    drawn: Option<(u64, MapKind, (usize, usize), u64)>,
    /// Colour scale of the last image: (min, max) of what was mapped.
    scale: (f64, f64),
    /// The last image drawn (for "PNG").
    image: Option<ColorImage>,
}

pub fn landscape_ui(ui: &mut Ui, state: &mut ExplorerState, view: &mut LandscapeView) {
    let cell = ui.max_rect();
    choices_ui(ui, state);
    let Some(map) = state.session.analysis.map.as_ref() else {
        ui.label("Computing the landscape…");
        return;
    };
    let kind = state.settings.map_kind;
    view.update(ui.ctx(), map, kind);
    caption_ui(ui, state, map, kind, view.scale);
    let png_clicked = ui
        .small_button("PNG")
        .on_hover_text("Downloads the map shown (512 × 512 pixels or more, without the axes; nidapbc figures draws them with axes)")
        .clicked();
    map_plot_ui(ui, state, map, view, cell);
    if png_clicked {
        if let Some(image) = &view.image {
            crate::files::save_png(state, image);
        }
    }
}

/// The map kind and, for the double pendulum, the slice.
fn choices_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let n = state.dof();
    ui.horizontal_wrapped(|ui| {
        ui.strong("Landscape").on_hover_text(
            "A map of the current model over a 2-D slice of the state space through x*. Yellow cross: x*. White lines: closed-loop runs of the neural controller from the solved check's initial states. Dots: where the animated pendulums are now. Hover the map for the value under the pointer",
        );
        let kinds = [
            (
                MapKind::Energy,
                "H_d",
                "The desired energy H_d = H + H_a. The closed loop only ever goes downhill in it, so it should be a bowl with its bottom at x* (the yellow cross)",
            ),
            (
                MapKind::Matching,
                "matching residual",
                "log10 |(I + J1) ∂H_d/∂p − ∂H/∂p|: bright where the matching equation fails, and the controller does not produce the closed loop the design asked for",
            ),
            (
                MapKind::Lyapunov,
                "Lyapunov λ_min(Hess H_d)",
                "The smallest eigenvalue of the Hessian of H_d: red where it is negative (H_d not convex there); the Lyapunov residual asks it to be at least c on the collocation points",
            ),
            (
                MapKind::Basin,
                "basins",
                "Basins of attraction: from every cell of a grid over the slice, the real plant runs under the neural controller and under the baseline (with the torque limit, if set). Green: both bring it to x* (brighter: the neural one faster); blue: only the neural one; orange: only the baseline; dark: neither within the horizon. Computed in the background; it takes a few seconds",
            ),
        ];
        let mut chosen = state.settings.map_kind;
        for (kind, label, hover) in kinds {
            ui.selectable_value(&mut chosen, kind, label)
                .on_hover_text(hover);
        }
        if chosen != state.settings.map_kind {
            state.set_map_kind(chosen);
        }
        if n > 2 || (n == 2 && state.settings.system.paper_plant().is_none()) {
            // Any two of the 2n state coordinates, the others at x*.
            let names = state.settings.system.coordinate_names();
            let label = |i: usize| {
                if i < n {
                    names[i].clone()
                } else {
                    format!("p_{}", names[i - n])
                }
            };
            let (mut x, mut y) = state.settings.slice.axes(n);
            for (id, axis) in [("slice_x", &mut x), ("slice_y", &mut y)] {
                egui::ComboBox::from_id_salt(id)
                    .selected_text(label(*axis))
                    .width(70.0)
                    .show_ui(ui, |ui| {
                        for i in 0..2 * n {
                            ui.selectable_value(axis, i, label(i));
                        }
                    })
                    .response
                    .on_hover_text("The map's axes: any two state coordinates; the others are held at x*");
            }
            if x != y {
                state.set_slice(Slice::Axes(x, y));
            }
        } else if n > 1 {
            let mut chosen = state.settings.slice;
            egui::ComboBox::from_id_salt("slice")
                .selected_text(chosen.label())
                .show_ui(ui, |ui| {
                    for slice in [Slice::Q1Q2, Slice::Q1P1, Slice::Q2P2] {
                        ui.selectable_value(&mut chosen, slice, slice.label());
                    }
                })
                .response
                .on_hover_text(
                    "The state (q1, q2, p1, p2) has four coordinates; the map shows a 2-D slice through x*. (q1, q2) at p = 0: the potential part of H_d. (q1, p1) and (q2, p2): one joint's angle and momentum, where the kinetic part the matching equation fixes shows",
                );
            state.set_slice(chosen);
        }
    });
}

impl LandscapeView {
    /// Redraws the texture if the map or its kind changed.
    fn update(&mut self, ctx: &egui::Context, map: &LandscapeMap, kind: MapKind) {
        let key = (map.at_step, kind, map.axes, map_identity(map));
        if self.drawn == Some(key) && self.texture.is_some() {
            return;
        }
        let (image, scale) = match (kind, &map.basin) {
            (MapKind::Basin, Some(basin)) => basin_image(basin),
            // Until the basins arrive, the energy shows.
            (MapKind::Basin, None) => image_from_map(map, MapKind::Energy),
            _ => image_from_map(map, kind),
        };
        self.image = Some(image.clone());
        match self.texture.as_mut() {
            Some(texture) => texture.set(image, TextureOptions::LINEAR),
            None => {
                self.texture = Some(ctx.load_texture("landscape", image, TextureOptions::LINEAR));
            }
        }
        self.drawn = Some(key);
        self.scale = scale;
    }
}

/// What the colours mean, at which step, on which slice.
fn caption_ui(
    ui: &mut Ui,
    state: &ExplorerState,
    map: &LandscapeMap,
    kind: MapKind,
    scale: (f64, f64),
) {
    let n = state.dof();
    if kind == MapKind::Basin {
        basin_caption_ui(ui, state, map);
        return;
    }
    let scale_text = match kind {
        MapKind::Energy => "on a square-root scale, so that the bottom of the well shows",
        MapKind::Matching => "in decades (log10)",
        MapKind::Lyapunov => "dark to bright for positive values; red where negative",
        MapKind::Basin => "",
    };
    ui.small(format!(
        "{} at step {} · colour {:.3} (dark) … {:.3} (bright){}",
        match kind {
            MapKind::Energy | MapKind::Basin => "H_d",
            MapKind::Matching => "log10 |matching residual|",
            MapKind::Lyapunov => "λ_min(Hess H_d), red where < 0",
        },
        map.at_step,
        scale.0,
        scale.1,
        if n > 1 {
            format!(" · slice {}", state.settings.slice.label())
        } else {
            String::new()
        }
    ))
    .on_hover_text(format!(
        "What the colours mean: the smallest value on this slice is dark, the largest bright, {scale_text}. The map is from the model at the step shown and is recomputed as training goes on"
    ));
}

/// What the basin colours mean, and how much of the slice each basin is.
fn basin_caption_ui(ui: &mut Ui, state: &ExplorerState, map: &LandscapeMap) {
    let Some(basin) = &map.basin else {
        ui.small("Computing the basins of attraction (every cell of the grid, both controllers)…")
            .on_hover_text("The closed loop from every cell of the grid, neural and baseline, in the background; the energy map shows until it is done");
        return;
    };
    let (neural, baseline) = basin.fractions();
    let limit = state
        .settings
        .torque_limit
        .map_or("no torque limit".to_string(), |u| {
            format!("torque limit {u} N·m")
        });
    ui.small(format!(
        "Basins at step {} · reaches x*: neural {:.0} %, baseline {:.0} % of the slice · {}×{} cells, {:.0} s horizon, {limit}",
        map.at_step,
        100.0 * neural,
        100.0 * baseline,
        basin.per_axis,
        basin.per_axis,
        basin_horizon_s(state.dof()),
    ))
    .on_hover_text(
        "Green: both controllers bring the plant to x* from that cell (within 0.01, and staying there, by the end of the horizon), brighter where the neural controller settles sooner; blue: only the neural one; orange: only the baseline; dark: neither. It shows where the controllers work, not a proof: the cells are sampled, the horizon is finite",
    );
}

fn basin_horizon_s(n: usize) -> f64 {
    nidapbc_session::analysis::basin_config(n, (0, 1), None)
        .sim
        .t_end_s
}

/// The map as an image, with `x*`, the closed-loop trajectories and the
/// animated runs' current states over it.
fn map_plot_ui(
    ui: &mut Ui,
    state: &ExplorerState,
    map: &LandscapeMap,
    view: &LandscapeView,
    cell: egui::Rect,
) {
    let n = state.dof();
    let names = axis_names(n, map.axes);
    let center = PlotPoint::new(
        0.5 * (map.x_range.0 + map.x_range.1),
        0.5 * (map.y_range.0 + map.y_range.1),
    );
    let size = egui::vec2(
        (map.x_range.1 - map.x_range.0) as f32,
        (map.y_range.1 - map.y_range.0) as f32,
    );
    let texture_id = view.texture.as_ref().map(TextureHandle::id);
    let region = state.session.analysis.region.as_ref();
    let contours = region_contours(map, region);
    let animation = &state.session.animation;
    let (a, b) = map.axes;
    let live: Vec<(Vec<f64>, Color32, &str)> = [
        (
            &animation.neural.x,
            Color32::from_rgb(255, 80, 60),
            "neural (live)",
        ),
        (
            &animation.baseline.x,
            Color32::from_gray(230),
            "baseline (live)",
        ),
    ]
    .into_iter()
    .filter(|(x, _, _)| x.len() == 2 * n)
    .map(|(x, c, name)| (x.clone(), c, name))
    .collect();
    let plot = Plot::new("landscape_plot")
        .show_background(false)
        .width(cell.width())
        .height((cell.bottom() - ui.cursor().top()).max(80.0))
        // Seven entries over the map: small text on a see-through
        // background, so the map shows through it (at 1280×720 the body
        // text's legend hid a third of it).
        .legend(
            Legend::default()
                .position(egui_plot::Corner::LeftTop)
                .text_style(egui::TextStyle::Small)
                .background_alpha(0.45),
        )
        .x_axis_label(names.0.clone())
        .y_axis_label(names.1.clone())
        .allow_scroll(false)
        .default_x_bounds(map.x_range.0, map.x_range.1)
        .default_y_bounds(map.y_range.0, map.y_range.1)
        .label_formatter(|hover| Some(map_hover_text(map, state.settings.map_kind, &names, hover)))
        .show(ui, |plot_ui| {
            if let Some(id) = texture_id {
                plot_ui.image(PlotImage::new("map", id, center, size));
            }
            for (k, path) in map.trajectories.iter().enumerate() {
                let points: PlotPoints<'_> = path.iter().copied().collect();
                let name = if k == 0 { "closed loop (neural)" } else { "" };
                plot_ui.line(
                    Line::new(name, points)
                        .color(Color32::from_rgba_unmultiplied(255, 255, 255, 200))
                        .width(1.2),
                );
                if let Some(first) = path.first() {
                    plot_ui.points(
                        Points::new("", vec![*first])
                            .color(Color32::WHITE)
                            .radius(2.5),
                    );
                }
            }
            for (k, (path, neural)) in contours.iter().enumerate() {
                let first_of_kind = contours[..k].iter().all(|(_, other)| other != neural);
                let (name, color) = if *neural {
                    ("region estimate (neural)", Color32::from_rgb(255, 80, 60))
                } else {
                    ("region estimate (baseline)", Color32::from_gray(235))
                };
                let line = Line::new(if first_of_kind { name } else { "" }, path.clone())
                    .color(color)
                    .width(2.0);
                plot_ui.line(if *neural {
                    line
                } else {
                    line.style(egui_plot::LineStyle::dashed_loose())
                });
            }
            plot_ui.points(
                Points::new("x*", vec![map.x_star])
                    .shape(MarkerShape::Cross)
                    .radius(7.0)
                    .color(Color32::from_rgb(255, 220, 0)),
            );
            for (x, color, name) in &live {
                plot_ui.points(
                    Points::new(*name, vec![[x[a], x[b]]])
                        .radius(4.0)
                        .filled(true)
                        .color(*color),
                );
            }
        });
    outline_plot(ui, plot.response.rect);
}

/// The hover text over the map: what is under the pointer.
fn map_hover_text(
    map: &LandscapeMap,
    kind: MapKind,
    names: &(String, String),
    hover: &HoverPosition<'_>,
) -> String {
    let (position, item) = match hover {
        HoverPosition::NearDataPoint {
            plot_name,
            position,
            ..
        } => (position, *plot_name),
        HoverPosition::Elsewhere { position } => (position, ""),
    };
    let what = match item {
        "x*" => "x*: the state to stabilise, where H_d should have its minimum\n",
        "closed loop (neural)" => {
            "a closed-loop run of the neural controller, seen in this slice\n"
        }
        "neural (live)" => "the animated neural pendulum now\n",
        "region estimate (neural)" | "region estimate (baseline)" => {
            "the Lyapunov region estimate in this slice: inside it H_d never rises along the real closed loop (checked on a grid), so a run that starts inside stays inside\n"
        }
        "baseline (live)" => "the animated baseline pendulum now\n",
        _ => "",
    };
    let value = if kind == MapKind::Basin && map.basin.is_some() {
        basin_value_at(map, position.x, position.y)
    } else {
        map_value_at(map, kind, position.x, position.y).map_or(String::new(), |v| {
            let name = match kind {
                MapKind::Energy | MapKind::Basin => "H_d",
                MapKind::Matching => "|matching residual|",
                MapKind::Lyapunov => "λ_min(Hess H_d)",
            };
            format!("\n{name} = {v:.3e}")
        })
    };
    format!(
        "{what}{} = {:.2}, {} = {:.2}{value}",
        names.0, position.x, names.1, position.y
    )
}

/// The row-major index of the point nearest `(x, y)` on a `res × res`
/// grid spanning the ranges, if inside them.
fn grid_index(
    res: usize,
    x: f64,
    y: f64,
    x_range: (f64, f64),
    y_range: (f64, f64),
) -> Option<usize> {
    let index = |v: f64, (lo, hi): (f64, f64)| {
        let t = (v - lo) / (hi - lo);
        (0.0..=1.0)
            .contains(&t)
            .then(|| (t * (res - 1) as f64).round() as usize)
    };
    Some(index(y, y_range)? * res + index(x, x_range)?)
}

/// The map's value at the grid point nearest `(x, y)`, if inside it.
fn map_value_at(map: &LandscapeMap, kind: MapKind, x: f64, y: f64) -> Option<f64> {
    let k = grid_index(MAP_RESOLUTION, x, y, map.x_range, map.y_range)?;
    let values = match kind {
        MapKind::Energy | MapKind::Basin => &map.h_d,
        MapKind::Matching => &map.matching,
        MapKind::Lyapunov => &map.lyap_min_eig,
    };
    values.get(k).copied().filter(|v| v.is_finite())
}

/// A cheap fingerprint of the map's data (a new job with the same step,
/// e.g. after a slice change, must redraw).
fn map_identity(map: &LandscapeMap) -> u64 {
    let sum: f64 = map.h_d.iter().step_by(97).sum();
    let basin: f64 = map.basin.as_ref().map_or(0.0, |b| {
        b.neural
            .iter()
            .chain(&b.baseline)
            .map(|t| t.map_or(-1.0, |t| t))
            .sum()
    });
    sum.to_bits() ^ basin.to_bits().rotate_left(17) ^ (map.trajectories.len() as u64)
}

/// Settling times under the pointer, neural and baseline.
fn basin_value_at(map: &LandscapeMap, x: f64, y: f64) -> String {
    let Some(basin) = &map.basin else {
        return String::new();
    };
    let Some(k) = grid_index(basin.per_axis, x, y, basin.x_range, basin.y_range) else {
        return String::new();
    };
    let fmt = |t: Option<&Option<f64>>| match t.copied().flatten() {
        Some(t) => format!("reaches x* in {t:.1} s"),
        None => "does not reach x*".to_string(),
    };
    format!(
        "\nfrom this cell: neural {}; baseline {}",
        fmt(basin.neural.get(k)),
        fmt(basin.baseline.get(k))
    )
}

/// Contours of the region estimates in this slice: the edge of the slice's
/// component of `{H_d ≤ ℓ}` around `x*`, `(path, neural?)` per piece.
fn region_contours(map: &LandscapeMap, region: Option<&LiveRegion>) -> Vec<(Vec<[f64; 2]>, bool)> {
    let Some(region) = region else {
        return vec![];
    };
    let mut out = vec![];
    for (values, level, neural) in [
        (&map.h_d, region.report.neural.level, true),
        (&map.baseline_h_d, region.report.baseline.level, false),
    ] {
        if values.len() != MAP_RESOLUTION * MAP_RESOLUTION || !level.is_finite() {
            continue;
        }
        for path in component_contour(
            values,
            MAP_RESOLUTION,
            map.x_range,
            map.y_range,
            map.x_star,
            level,
        ) {
            out.push((path, neural));
        }
    }
    out
}

/// The colour of a basin cell, for every family's basin map: both
/// controllers reach `x*` (green), the neural only (blue), the baseline
/// only (orange), neither (dark). `neural_brightness` (0.4 to 1, `None`
/// where the neural run fails) dims the neural cells by settling time.
pub(crate) fn basin_cell_color(neural_brightness: Option<f64>, baseline: bool) -> Color32 {
    let shade = |s: f64, (r, g, b): (f64, f64, f64)| {
        Color32::from_rgb((r * s) as u8, (g * s) as u8, (b * s) as u8)
    };
    match (neural_brightness, baseline) {
        (Some(s), true) => shade(s, (40.0, 230.0, 90.0)),
        (Some(s), false) => shade(s, (60.0, 120.0, 255.0)),
        (None, true) => Color32::from_rgb(235, 140, 30),
        (None, false) => Color32::from_gray(35),
    }
}

/// The basins as an image (see [`MapKind::Basin`]'s hover text); the
/// scale is the neural settling time's range, s.
fn basin_image(basin: &nidapbc_core::basin::BasinMap) -> (ColorImage, (f64, f64)) {
    let res = basin.per_axis;
    let times = basin.neural.iter().flatten().copied();
    let slowest = times.clone().fold(0.0, f64::max).max(1e-9);
    let fastest = times.fold(f64::INFINITY, f64::min).min(slowest);
    let mut pixels = Vec::with_capacity(res * res * 4);
    for row in (0..res).rev() {
        for col in 0..res {
            let k = row * res + col;
            let neural = basin.neural.get(k).copied().flatten();
            let baseline = basin.baseline.get(k).copied().flatten();
            let brightness = neural.map(|t| 1.0 - 0.6 * (t / slowest).clamp(0.0, 1.0));
            let c = basin_cell_color(brightness, baseline.is_some());
            pixels.extend_from_slice(&[c.r(), c.g(), c.b(), 255]);
        }
    }
    (
        ColorImage::from_rgba_unmultiplied([res, res], &pixels),
        (fastest.min(slowest), slowest),
    )
}

fn axis_names(n: usize, axes: (usize, usize)) -> (String, String) {
    let name = |i: usize| {
        if n == 1 {
            if i == 0 {
                "q (rad)".to_string()
            } else {
                "p (N·m·s)".to_string()
            }
        } else if i < n {
            format!("q{} (rad)", i + 1)
        } else {
            format!("p{} (N·m·s)", i - n + 1)
        }
    };
    (name(axes.0), name(axes.1))
}

fn image_from_map(map: &LandscapeMap, kind: MapKind) -> (ColorImage, (f64, f64)) {
    let res = MAP_RESOLUTION;
    let (values, colour): (Vec<f64>, fn(f64) -> Color32) = match kind {
        MapKind::Energy | MapKind::Basin => {
            // Relative to H_d(x*) on a square-root scale so the well shows.
            (map.h_d.clone(), viridis)
        }
        MapKind::Matching => (
            map.matching.iter().map(|v| v.max(1e-12).log10()).collect(),
            magma,
        ),
        MapKind::Lyapunov => (map.lyap_min_eig.clone(), viridis),
    };
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let min = finite.clone().fold(f64::INFINITY, f64::min);
    let max = finite.fold(f64::NEG_INFINITY, f64::max);
    let span = (max - min).max(1e-12);
    let positive_max = max.max(1e-12);
    let mut pixels = Vec::with_capacity(res * res * 4);
    for row in (0..res).rev() {
        for col in 0..res {
            let v = values.get(row * res + col).copied().unwrap_or(f64::NAN);
            let c = if !v.is_finite() {
                Color32::from_gray(40)
            } else {
                match kind {
                    MapKind::Energy | MapKind::Basin => colour(((v - min) / span).sqrt()),
                    MapKind::Matching => colour((v - min) / span),
                    MapKind::Lyapunov if v < 0.0 => {
                        let t = (v / min.min(-1e-12)).clamp(0.0, 1.0);
                        Color32::from_rgb((150.0 + 105.0 * t) as u8, 40, 40)
                    }
                    MapKind::Lyapunov => colour((v / positive_max).clamp(0.0, 1.0)),
                }
            };
            pixels.extend_from_slice(&[c.r(), c.g(), c.b(), 255]);
        }
    }
    (
        ColorImage::from_rgba_unmultiplied([res, res], &pixels),
        (min, max),
    )
}

fn lerp_stops(stops: &[[f32; 3]], t: f64) -> Color32 {
    let t = t.clamp(0.0, 1.0) as f32 * (stops.len() - 1) as f32;
    let i = (t.floor() as usize).min(stops.len() - 2);
    let f = t - i as f32;
    let mix = |k: usize| stops[i][k] + (stops[i + 1][k] - stops[i][k]) * f;
    Color32::from_rgb(
        (mix(0) * 255.0) as u8,
        (mix(1) * 255.0) as u8,
        (mix(2) * 255.0) as u8,
    )
}

pub(crate) fn viridis(t: f64) -> Color32 {
    lerp_stops(
        &[
            [0.267, 0.005, 0.329],
            [0.229, 0.322, 0.546],
            [0.128, 0.567, 0.551],
            [0.369, 0.789, 0.383],
            [0.993, 0.906, 0.144],
        ],
        t,
    )
}

pub(crate) fn magma(t: f64) -> Color32 {
    lerp_stops(
        &[
            [0.001, 0.000, 0.014],
            [0.317, 0.071, 0.485],
            [0.716, 0.215, 0.475],
            [0.987, 0.536, 0.382],
            [0.987, 0.991, 0.750],
        ],
        t,
    )
}
