//! The underactuated landscape: the neural `V_d` beside the analytic one
//! (one colour scale for both) and where the neural `V_d` misses the
//! potential matching PDE, over the q-domain, with both animated states.

use egui::{Color32, ColorImage, TextureHandle, TextureOptions, Ui};
use egui_plot::{HoverPosition, MarkerShape, Plot, PlotImage, PlotPoint, Points};

use super::super::landscape_panel::{magma, viridis};
use super::super::widgets::outline_plot;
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
        let (lo, hi) = finite_range(maps.neural_v_d.iter().chain(&maps.analytic_v_d));
        let span = (hi - lo).max(1e-12);
        // A square-root scale, so that the well around q* shows.
        let v_d_colour = |v: f64| viridis(((v - lo) / span).clamp(0.0, 1.0).sqrt());
        let log_residual: Vec<f64> = maps.residual.iter().map(|r| r.max(1e-12).log10()).collect();
        let (r_lo, r_hi) = finite_range(log_residual.iter());
        let r_span = (r_hi - r_lo).max(1e-12);
        let images = [
            image(maps, &maps.neural_v_d, v_d_colour),
            image(maps, &maps.analytic_v_d, v_d_colour),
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
        self.drawn = Some(maps.version);
    }
}

pub fn landscape_ui(ui: &mut Ui, under: &UnderExplorer, view: &mut UnderLandscapeView) {
    let Some(maps) = under.maps.as_ref() else {
        ui.label("Computing the landscape…");
        return;
    };
    view.update(ui.ctx(), maps);
    ui.horizontal_wrapped(|ui| {
        ui.strong("V_d over q").on_hover_text(
            "The desired potential V_d(q1, q2): learnt (left) and the analytic solution (middle), on one colour scale (square root, yellow high). V_d is not unique: any Φ(z) may be added on the wheel, so the two may differ and both be right. Right: |G_perp(grad V − M_d M^-1grad V_d)|, where the learnt V_d misses the potential matching PDE (log scale). Dots: the animated states (neural red, analytic white)",
        );
        ui.small(format!(
            "V_d from {:.2} to {:.2} · residual 1e{:.1} to 1e{:.1}",
            view.v_d_scale.0, view.v_d_scale.1, view.residual_scale.0, view.residual_scale.1
        ));
    });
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
    let titles = ["neural V_d", "analytic V_d", "|matching residual|"];
    let values = [&maps.neural_v_d, &maps.analytic_v_d, &maps.residual];
    let live = [
        (&under.closed_loop.neural.x, Color32::from_rgb(255, 80, 60)),
        (&under.closed_loop.analytic.x, Color32::from_gray(230)),
    ];
    ui.horizontal(|ui| {
        ui.spacing_mut().item_spacing.x = gap;
        for (k, title) in titles.iter().enumerate() {
            let texture_id = view.textures[k].as_ref().map(TextureHandle::id);
            ui.vertical(|ui| {
                ui.small(*title);
                let plot = Plot::new(("under_landscape", k))
                    .show_background(false)
                    .width(width)
                    .height(height)
                    .x_axis_label("q1")
                    .y_axis_label("q2")
                    .allow_scroll(false)
                    .default_x_bounds(maps.q1_range.0, maps.q1_range.1)
                    .default_y_bounds(maps.q2_range.0, maps.q2_range.1)
                    .label_formatter(|hover| {
                        let p = match hover {
                            HoverPosition::NearDataPoint { position, .. }
                            | HoverPosition::Elsewhere { position } => position,
                        };
                        let v = maps.at(values[k], p.x, p.y)?;
                        Some(format!("q = ({:.2}, {:.2})\n{title} = {v:.3e}", p.x, p.y))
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
