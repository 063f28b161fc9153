//! The underactuated landscape: the neural `V_d` beside the analytic one
//! (one colour scale for both) and where the neural `V_d` misses the
//! potential matching PDE, over the q-domain, with both animated states.

use egui::{Color32, ColorImage, TextureHandle, TextureOptions, Ui};
use egui_plot::{HoverPosition, MarkerShape, Plot, PlotImage, PlotPoint, Points};

use super::super::landscape_panel::{basin_cell_color, magma, viridis};
use super::super::widgets::outline_plot;
use nidapbc_core::check::under::UnderCheckReport;
use nidapbc_core::under::model::BaselineKind;

use super::maps::UnderMaps;
use super::UnderExplorer;

/// The textures of the last maps drawn, rebuilt when the maps change.
#[derive(Default)]
pub struct UnderLandscapeView {
    textures: [Option<TextureHandle>; 3],
    drawn: Option<u64>,
    /// Colour scales: `V_d` (both) and log10 of the residual.
    v_d_scale: (f64, f64),
    residual_scale: (f64, f64),
    /// Colour scale of `λ_min M_d` (when `M_d` is learned).
    m_d_scale: (f64, f64),
    /// Whether the third map shows the basins of the last check instead of
    /// the matching residual.
    pub show_basins: bool,
    basin_texture: Option<TextureHandle>,
    /// The check (run and iteration) the basin texture shows.
    basin_drawn: Option<(u64, u64)>,
}

/// The basin cells of a report as an image (`q1` across, `q2` up).
fn basin_image(report: &UnderCheckReport) -> Option<ColorImage> {
    let n = report.basin_grid;
    if n < 2 || report.basin_neural.len() != n * n || report.basin_analytic.len() != n * n {
        return None;
    }
    let mut pixels = Vec::with_capacity(n * n * 4);
    for row in 0..n {
        for col in 0..n {
            let k = col * n + (n - 1 - row);
            // The report keeps whether each run arrived, not how fast: the
            // neural cells at full brightness.
            let neural = report.basin_neural[k].then_some(1.0);
            let c = basin_cell_color(neural, report.basin_analytic[k]);
            pixels.extend_from_slice(&[c.r(), c.g(), c.b(), 255]);
        }
    }
    Some(ColorImage::from_rgba_unmultiplied([n, n], &pixels))
}

fn finite_range<'a>(values: impl Iterator<Item = &'a f64>) -> (f64, f64) {
    values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        })
}

/// `values` (`q1` outer) as an image with `q1` across and `q2` up.
fn image(maps: &UnderMaps, values: &[f64], colour: impl Fn(f64) -> Color32) -> ColorImage {
    let n = maps.per_axis;
    let mut pixels = Vec::with_capacity(n * n * 4);
    for row in 0..n {
        for col in 0..n {
            let v = values
                .get(col * n + (n - 1 - row))
                .copied()
                .unwrap_or(f64::NAN);
            let c = if v.is_finite() {
                colour(v)
            } else {
                Color32::from_gray(40)
            };
            pixels.extend_from_slice(&[c.r(), c.g(), c.b(), 255]);
        }
    }
    ColorImage::from_rgba_unmultiplied([n, n], &pixels)
}

impl UnderLandscapeView {
    fn update(&mut self, ctx: &egui::Context, maps: &UnderMaps) {
        if self.drawn == Some(maps.version) && self.textures.iter().all(Option::is_some) {
            return;
        }
        let second = second_values(maps);
        let (lo, hi) = if maps.learned_m_d {
            finite_range(maps.neural_v_d.iter())
        } else {
            finite_range(maps.neural_v_d.iter().chain(&maps.analytic_v_d))
        };
        let span = (hi - lo).max(1e-12);
        // A square-root scale, so that the well around q* shows.
        let v_d_colour = |v: f64| viridis(((v - lo) / span).clamp(0.0, 1.0).sqrt());
        let log_residual: Vec<f64> = maps.residual.iter().map(|r| r.max(1e-12).log10()).collect();
        let (r_lo, r_hi) = finite_range(log_residual.iter());
        let r_span = (r_hi - r_lo).max(1e-12);
        let (m_lo, m_hi) = finite_range(maps.m_d_min_eig.iter());
        let m_span = (m_hi - m_lo).max(1e-12);
        let second_image = if maps.learned_m_d {
            image(maps, second, |v| {
                viridis(((v - m_lo) / m_span).clamp(0.0, 1.0))
            })
        } else {
            image(maps, second, v_d_colour)
        };
        let images = [
            image(maps, &maps.neural_v_d, v_d_colour),
            second_image,
            image(maps, &log_residual, |v| magma((v - r_lo) / r_span)),
        ];
        for (k, (slot, image)) in self.textures.iter_mut().zip(images).enumerate() {
            match slot {
                Some(texture) => texture.set(image, TextureOptions::LINEAR),
                None => {
                    *slot = Some(ctx.load_texture(
                        format!("under_landscape_{k}"),
                        image,
                        TextureOptions::LINEAR,
                    ));
                }
            }
        }
        self.v_d_scale = (lo, hi);
        self.residual_scale = (r_lo, r_hi);
        self.m_d_scale = (m_lo, m_hi);
        self.drawn = Some(maps.version);
    }

    /// The basin texture of the last check, rebuilt when a new one lands.
    fn update_basins(&mut self, ctx: &egui::Context, under: &UnderExplorer) {
        let Some(checked) = &under.report else {
            self.basin_texture = None;
            self.basin_drawn = None;
            return;
        };
        let key = (under.generation, checked.at_iteration);
        if self.basin_drawn == Some(key) && self.basin_texture.is_some() {
            return;
        }
        self.basin_texture = basin_image(&checked.report)
            .map(|image| ctx.load_texture("under_basins", image, TextureOptions::NEAREST));
        self.basin_drawn = Some(key);
    }
}

fn header_ui(ui: &mut Ui, view: &mut UnderLandscapeView) {
    ui.horizontal_wrapped(|ui| {
        ui.strong("V_d over q").on_hover_text(
            "The desired potential V_d(q1, q2): learnt (left) and the analytic solution (middle), on one colour scale (square root, yellow high). V_d is not unique: any Φ(z) may be added on the wheel, so the two may differ and both be right. Right: |G_perp(grad V − M_d M^-1grad V_d)|, where the learnt V_d misses the potential matching PDE (log scale). Dots: the animated states (neural red, analytic white)",
        );
        ui.small(format!(
            "V_d from {:.2} to {:.2} · residual 1e{:.1} to 1e{:.1}",
            view.v_d_scale.0, view.v_d_scale.1, view.residual_scale.0, view.residual_scale.1
        ));
        ui.checkbox(&mut view.show_basins, "basins").on_hover_text(
            "The third map shows the basins of the last check instead: from each state of a grid over q at p = 0, whether the real plant reaches x* (or, on the wheel, a member of its family) within the check's horizon. Green both controllers, blue the neural only, orange the analytic only, dark neither",
        );
    });
}

/// The second map: the analytic `V_d`, or `λ_min M_d` when `M_d` is
/// learned.
fn second_values(maps: &UnderMaps) -> &[f64] {
    if maps.learned_m_d {
        &maps.m_d_min_eig
    } else {
        &maps.analytic_v_d
    }
}

/// The three maps' captions (the third: the residual or the basins).
fn titles(under: &UnderExplorer, view: &UnderLandscapeView) -> [String; 3] {
    let basin_caption = under
        .report
        .as_ref()
        .and_then(|c| {
            let fractions = (c.report.basin_fraction?, c.report.analytic_basin_fraction?);
            Some((fractions, &c.report.baseline, c.report.lqr_basin_fraction))
        })
        .map_or(
            "basins (after the first check)".to_string(),
            |((n, a), baseline, lqr)| {
                // Beside a known solution the LQR's share too (the map's
                // colours stay neural against the known solution).
                let lqr = lqr.map_or(String::new(), |l| format!(", LQR {:.0} %", 100.0 * l));
                format!(
                    "basins: neural {:.0} %, {baseline} {:.0} %{lqr}",
                    100.0 * n,
                    100.0 * a
                )
            },
        );
    let second = match under.maps.as_ref() {
        Some(maps) if maps.learned_m_d => format!(
            "λ_min M_d (learned): {:.3} to {:.3}",
            view.m_d_scale.0, view.m_d_scale.1
        ),
        // The baseline's own V_d (a closed form or the file's known
        // solution), named as the check names it; an LQR has none.
        _ => match BaselineKind::of(&under.plant, &under.design) {
            BaselineKind::Lqr => "no V_d of the baseline (LQR)".to_string(),
            kind => format!("{} V_d", kind.label()),
        },
    };
    [
        "neural V_d".to_string(),
        second,
        if view.show_basins {
            basin_caption
        } else {
            "|matching residual|".to_string()
        },
    ]
}

/// The plant file's names of its two coordinates (`q1`, `q2` if it has
/// fewer).
pub fn coordinate_names(under: &UnderExplorer) -> (String, String) {
    let names = under.plant.file_plant().coordinates();
    let name = |k: usize| {
        names
            .get(k)
            .cloned()
            .unwrap_or_else(|| format!("q{}", k + 1))
    };
    (name(0), name(1))
}

pub fn landscape_ui(ui: &mut Ui, under: &UnderExplorer, view: &mut UnderLandscapeView) {
    let Some(maps) = under.maps.as_ref() else {
        ui.label("Computing the landscape…");
        return;
    };
    view.update(ui.ctx(), maps);
    view.update_basins(ui.ctx(), under);
    header_ui(ui, view);
    // The axes carry the plant file's names of its coordinates.
    let (q1_name, q2_name) = coordinate_names(under);
    let cell = ui.max_rect();
    let gap = 6.0;
    let width = ((cell.width() - 2.0 * gap) / 3.0).max(60.0);
    let height = (cell.bottom() - ui.cursor().top() - 18.0).max(60.0);
    let center = PlotPoint::new(
        0.5 * (maps.q1_range.0 + maps.q1_range.1),
        0.5 * (maps.q2_range.0 + maps.q2_range.1),
    );
    let size = egui::vec2(
        (maps.q1_range.1 - maps.q1_range.0) as f32,
        (maps.q2_range.1 - maps.q2_range.0) as f32,
    );
    let basins = view
        .basin_texture
        .as_ref()
        .filter(|_| view.show_basins)
        .map(TextureHandle::id);
    let titles = titles(under, view);
    let values = [
        &maps.neural_v_d[..],
        second_values(maps),
        &maps.residual[..],
    ];
    let live = [
        (&under.closed_loop.neural.x, Color32::from_rgb(255, 80, 60)),
        (&under.closed_loop.analytic.x, Color32::from_gray(230)),
    ];
    ui.horizontal(|ui| {
        ui.spacing_mut().item_spacing.x = gap;
        for (k, title) in titles.iter().enumerate() {
            let texture_id = match (k, basins) {
                (2, Some(id)) => Some(id),
                _ => view.textures[k].as_ref().map(TextureHandle::id),
            };
            ui.vertical(|ui| {
                ui.small(title.as_str());
                let plot = Plot::new(("under_landscape", k))
                    .show_background(false)
                    .width(width)
                    .height(height)
                    .x_axis_label(q1_name.as_str())
                    .y_axis_label(q2_name.as_str())
                    .allow_scroll(false)
                    .default_x_bounds(maps.q1_range.0, maps.q1_range.1)
                    .default_y_bounds(maps.q2_range.0, maps.q2_range.1)
                    .label_formatter(|hover| {
                        let p = match hover {
                            HoverPosition::NearDataPoint { position, .. }
                            | HoverPosition::Elsewhere { position } => position,
                        };
                        if k == 2 && basins.is_some() {
                            return None;
                        }
                        let v = maps.at(values[k], p.x, p.y)?;
                        Some(format!(
                            "{q1_name} = {:.2}, {q2_name} = {:.2}\n{title} = {v:.3e}",
                            p.x, p.y
                        ))
                    })
                    .show(ui, |plot_ui| {
                        if let Some(id) = texture_id {
                            plot_ui.image(PlotImage::new("map", id, center, size));
                        }
                        plot_ui.points(
                            Points::new("q*", vec![[0.0, 0.0]])
                                .shape(MarkerShape::Cross)
                                .radius(5.0)
                                .color(Color32::WHITE),
                        );
                        for (x, color) in live {
                            if x.len() == 4 {
                                plot_ui.points(
                                    Points::new("", vec![[x[0], x[1]]]).radius(3.5).color(color),
                                );
                            }
                        }
                    });
                outline_plot(ui, plot.response.rect);
            });
        }
    });
}
