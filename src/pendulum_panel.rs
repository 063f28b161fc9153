//! The animated pendulums, neural and baseline side by side from the same
//! state, and their `q(t)`, `p(t)`, `u(t)`, `H_d(t)`. Drag a pendulum to set
//! a new initial state; both restart together when it is let go.

use egui::{Color32, DragValue, Painter, Pos2, Rect, Stroke, Ui, Vec2};
use egui_plot::{HLine, HoverPosition, Line, LineStyle, Plot, PlotPoints};

use super::animation::{Run, Sample};
use super::state::ExplorerState;
use super::widgets::outline_plot;
use nidapbc_core::plant::System;
use nidapbc_core::plant_file::DrawingKind;

const NEURAL_COLOR: Color32 = Color32::from_rgb(255, 110, 80);
const BASELINE_COLOR: Color32 = Color32::from_rgb(140, 180, 255);

/// The buttons and the speed above the pendulums, and the time.
fn pendulum_controls_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let loop_after_s = state.settings.loop_after_s;
    let restarts = if loop_after_s > 0.0 {
        format!("Both restart every {loop_after_s:.0} s, the neural one with the controller learnt so far")
    } else {
        "The neural one picks up the controller learnt so far".to_string()
    };
    ui.horizontal_wrapped(|ui| {
        ui.strong("Closed loop").on_hover_text(format!(
            "The real plant under each controller, simulated live (RK4, dt = 0.01 s) from the same state. Left: the neural IDA-PBC controller u(x), read off the learnt H_d. Right: the baseline, potential compensation with J_a = 0. The grey outline is q*. {restarts}"
        ));
        if ui
            .button("Restart")
            .on_hover_text("Starts both runs again from the initial state, the neural one with the current model")
            .clicked()
        {
            state.restart_animation();
        }
        if ui
            .button("Push")
            .on_hover_text(
                "Adds momentum (2 N·m·s per joint) to both: a kick, to see how each controller recovers",
            )
            .clicked()
        {
            let n = state.dof();
            state.push_animation(&vec![2.0; n]);
        }
        let mut rate = state.settings.playback_rate;
        ui.add(
            egui::Slider::new(&mut rate, 0.1..=4.0)
                .logarithmic(true)
                .text("× real time"),
        )
        .on_hover_text(
            "Animation speed against real time: below 1 slow motion, above 1 fast forward (the simulation's step stays 0.01 s)",
        );
        if rate != state.settings.playback_rate {
            state.set_playback_rate(rate);
        }
        if let Some(error) = crate::widgets::record_button_ui(ui, state.session.animation.stage) {
            state.notice(crate::notices::Level::Error, error);
        }
    });
    torque_limit_ui(ui, state);
    crate::real_plant_ui::real_plant_ui(ui, state);
    let animation = &state.session.animation;
    let t = animation.t_s;
    ui.small(format!(
        "t = {t:.1} s · drag a pendulum to set a new start, let go to release both"
    ))
    .on_hover_text("Simulated time since the runs last started");
    ui.small(which_model_text(state)).on_hover_text(
        "The neural pendulum is the model the live solved check judged, restarted when a newer check arrives, at the check's step (0.01 s); the diagnostics' verdict is about what moves here",
    );
}

/// Which model the neural pendulum is, and from where both start.
fn which_model_text(state: &ExplorerState) -> String {
    let animation = &state.session.animation;
    let start = animation
        .x0
        .iter()
        .map(|v| format!("{v:.2}"))
        .collect::<Vec<_>>()
        .join(", ");
    let verdict = state
        .session
        .analysis
        .metrics
        .as_ref()
        .filter(|m| Some(m.at_step) == animation.checked_at_step)
        .map(|m| {
            if m.report.passed {
                "passed"
            } else {
                "not passed"
            }
        });
    let text = match (animation.unchecked, animation.checked_at_step, verdict) {
        (true, _, _) => format!(
            "neural: the latest model, unchecked (the live check is off) · from x0 = ({start})"
        ),
        (false, Some(step), Some(verdict)) => format!(
            "neural: the checked model of step {step} (check {verdict}) · from x0 = ({start})"
        ),
        (false, Some(step), None) => {
            format!("neural: the checked model of step {step} · from x0 = ({start})")
        }
        (false, None, _) => {
            format!("neural: waits for the first live check of this design · from x0 = ({start})")
        }
    };
    if animation.real_plant.is_some() {
        // The check judged the model on its own plant; what moves is not.
        format!("{text} · the check is of the model's plant, this runs on the real one")
    } else {
        text
    }
}

/// The motors' torque limit: none, or a limit in N·m on every joint that
/// saturates both controllers in the animation and the map's runs.
fn torque_limit_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        let current = state.settings.torque_limit;
        let mut limited = current.is_some();
        let mut limit = current.unwrap_or(15.0);
        ui.checkbox(&mut limited, "torque limit").on_hover_text(
            "Real motors saturate: with a limit every torque is clipped to ±limit (N·m, each joint) in both runs and in the runs drawn over the landscape. The u(t) plot shows the limit and where a run sits on it; the energy-shaping guarantee holds only while no torque saturates",
        );
        if limited {
            ui.add(
                DragValue::new(&mut limit)
                    .range(0.1..=limits_max_torque())
                    .speed(0.2)
                    .suffix(" N·m"),
            )
            .on_hover_text("The limit on each joint's torque, N·m");
            let saturated = state.session.animation.saturated_share();
            ui.small(format!(
                "saturated {:.0} % (neural), {:.0} % (baseline) of this run",
                saturated.0 * 100.0,
                saturated.1 * 100.0
            ))
            .on_hover_text("Share of the recorded samples of each run where some torque sits on the limit");
        }
        let wanted = limited.then_some(limit);
        if wanted != current {
            state.set_torque_limit(wanted);
        }
    });
}

/// The torque limit, dotted at ±limit, in the u(t) plot.
fn torque_limit_lines(plot_ui: &mut egui_plot::PlotUi<'_>, limit: Option<f64>) {
    for bound in limit.into_iter().flat_map(|l| [l, -l]) {
        plot_ui.hline(
            HLine::new("torque limit", bound)
                .color(Color32::from_gray(150))
                .style(LineStyle::dotted_dense()),
        );
    }
}

/// The largest torque limit offered, N·m.
fn limits_max_torque() -> f64 {
    1000.0
}

pub fn pendulums_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let cell = ui.max_rect();
    pendulum_controls_ui(ui, state);
    let (response, painter, halves) = crate::widgets::two_stage(ui, cell);
    state.session.animation.stage = Some(response.rect);
    let response = response.on_hover_text(
        "Drag a pendulum to a new starting angle (at rest): both hold there, and start from it together when you let go",
    );
    let system = state.settings.system.clone();
    let q_star = state.settings.design.q_star.clone();
    let n = system.dof();
    let animation = &state.session.animation;
    let runs: [(&Run, &str, Color32); 2] = [
        (&animation.neural, "Neural IDA-PBC", NEURAL_COLOR),
        (&animation.baseline, "Baseline (J_a = 0)", BASELINE_COLOR),
    ];
    let mut geometry = None;
    for ((run, title, color), half) in runs.iter().zip(halves) {
        let g = Geometry::new(half, &system);
        draw_pendulum(&painter, &g, &system, &q_star, Color32::from_gray(90), true);
        if run.x.len() == 2 * n {
            draw_pendulum(&painter, &g, &system, &run.x[..n], *color, false);
        }
        painter.text(
            half.left_top() + Vec2::new(8.0, 6.0),
            egui::Align2::LEFT_TOP,
            if run.failed {
                format!("{title}: blew up")
            } else {
                title.to_string()
            },
            egui::FontId::proportional(13.0),
            *color,
        );
        if let Some(sample) = run.samples.last() {
            painter.text(
                half.left_bottom() + Vec2::new(8.0, -6.0),
                egui::Align2::LEFT_BOTTOM,
                format!("u = {}", format_vector(&sample.u)),
                egui::FontId::monospace(11.0),
                Color32::from_gray(200),
            );
        }
        geometry.get_or_insert(g);
    }
    // Dragging either half sets the state of both.
    if let Some(pointer) = response.interact_pointer_pos() {
        let half = if pointer.x < response.rect.center().x {
            halves[0]
        } else {
            halves[1]
        };
        let g = Geometry::new(half, &system);
        if response.dragged() || response.clicked() || response.drag_started() {
            let mut x = state.session.animation.neural.x.clone();
            if x.len() != 2 * n {
                x = state.settings.initial_state.clone();
            }
            g.set_from_pointer(&mut x, pointer, &system);
            x[n..].iter_mut().for_each(|p| *p = 0.0);
            state.hold_animation_at(x);
        }
    }
    if response.drag_stopped() || response.clicked() {
        state.release_animation();
    }
}

/// How a plant is drawn: a chain of links (lengths; absolute or relative
/// angles), or one bar per coordinate.
enum Shape {
    Chain { links: Vec<f64>, relative: bool },
    Bars,
}

impl Shape {
    fn of(system: &System) -> Self {
        match system.file_plant().drawing() {
            (DrawingKind::AbsoluteChain, links) => Shape::Chain {
                links: links.to_vec(),
                relative: false,
            },
            (DrawingKind::RelativeChain, links) => Shape::Chain {
                links: links.to_vec(),
                relative: true,
            },
            // A fully actuated cart-pole, upright chain, ball and beam or
            // wheel is drawn as its coordinates.
            (
                DrawingKind::Bars
                | DrawingKind::CartPole
                | DrawingKind::UprightChain
                | DrawingKind::BallBeam
                | DrawingKind::InertiaWheel,
                _,
            ) => Shape::Bars,
        }
    }

    /// Absolute angle of each link (0 hanging down).
    fn absolute_angles(relative: bool, q: &[f64]) -> Vec<f64> {
        let mut total = 0.0;
        q.iter()
            .map(|angle| {
                total = if relative { total + angle } else { *angle };
                total
            })
            .collect()
    }
}

/// Where the pivot is and how many pixels a metre is.
struct Geometry {
    pivot: Pos2,
    scale: f32,
    rect: Rect,
}

impl Geometry {
    fn new(rect: Rect, system: &System) -> Self {
        let reach: f64 = match Shape::of(system) {
            Shape::Chain { links, .. } => links.iter().map(|l| l.abs()).sum(),
            Shape::Bars => 1.0,
        };
        let radius = 0.42 * rect.width().min(rect.height());
        Self {
            pivot: rect.center(),
            scale: radius / reach.max(1e-6) as f32,
            rect,
        }
    }

    /// Screen position of the end of a link of length `l` at absolute
    /// angle `q` (0 hanging down) from `from`.
    fn link_end(&self, from: Pos2, l: f64, q: f64) -> Pos2 {
        let s = self.scale * l as f32;
        from + Vec2::new(s * q.sin() as f32, s * q.cos() as f32)
    }

    /// The joints of a chain, pivot first.
    fn joints(&self, links: &[f64], relative: bool, q: &[f64]) -> Vec<Pos2> {
        let mut joints = vec![self.pivot];
        for (l, angle) in links.iter().zip(Shape::absolute_angles(relative, q)) {
            let from = *joints.last().unwrap_or(&self.pivot);
            joints.push(self.link_end(from, *l, angle));
        }
        joints
    }

    /// Bar `i` of `n`: its track (left to right) across the rect.
    fn bar_track(&self, i: usize, n: usize) -> (Pos2, Pos2) {
        let inner = self.rect.shrink(24.0);
        let y = inner.top() + inner.height() * (i as f32 + 0.5) / n.max(1) as f32;
        (Pos2::new(inner.left(), y), Pos2::new(inner.right(), y))
    }

    fn set_from_pointer(&self, x: &mut [f64], pointer: Pos2, system: &System) {
        let angle = |from: Pos2| {
            let d = pointer - from;
            (d.x as f64).atan2(d.y as f64)
        };
        let n = system.dof();
        match Shape::of(system) {
            Shape::Chain { links, relative } => {
                // The link nearest the pointer turns to point at it.
                let joints = self.joints(&links, relative, &x[..n]);
                let nearest = (0..links.len())
                    .min_by(|&a, &b| {
                        let distance =
                            |k: usize| segment_distance(pointer, joints[k], joints[k + 1]);
                        distance(a).total_cmp(&distance(b))
                    })
                    .unwrap_or(0);
                let absolute = angle(joints[nearest]);
                x[nearest] = if relative && nearest > 0 {
                    absolute
                        - Shape::absolute_angles(true, &x[..nearest])
                            .last()
                            .copied()
                            .unwrap_or(0.0)
                } else {
                    absolute
                };
            }
            Shape::Bars => {
                let (lower, upper) = system.file_plant().q_range();
                let nearest = (0..n)
                    .min_by(|&a, &b| {
                        let distance = |k: usize| (self.bar_track(k, n).0.y - pointer.y).abs();
                        distance(a).total_cmp(&distance(b))
                    })
                    .unwrap_or(0);
                let (left, right) = self.bar_track(nearest, n);
                let t = ((pointer.x - left.x) / (right.x - left.x).max(1.0)).clamp(0.0, 1.0);
                if let (Some(lo), Some(hi)) = (lower.get(nearest), upper.get(nearest)) {
                    x[nearest] = lo + f64::from(t) * (hi - lo);
                }
            }
        }
    }
}

/// Distance from `p` to the segment `a b`.
fn segment_distance(p: Pos2, a: Pos2, b: Pos2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_sq().max(1e-6)).clamp(0.0, 1.0);
    (p - (a + ab * t)).length()
}

fn draw_pendulum(
    painter: &Painter,
    g: &Geometry,
    system: &System,
    q: &[f64],
    color: Color32,
    ghost: bool,
) {
    let width = if ghost { 1.5 } else { 4.0 };
    let stroke = Stroke::new(width, color);
    let bob = if ghost { 5.0 } else { 10.0 };
    let (links, relative) = match Shape::of(system) {
        Shape::Chain { links, relative } => (links, relative),
        Shape::Bars => {
            draw_bars(painter, g, system, q, color, ghost);
            return;
        }
    };
    let joints = g.joints(&links, relative, q);
    for pair in joints.windows(2) {
        painter.line_segment([pair[0], pair[1]], stroke);
    }
    for joint in &joints[1..] {
        if ghost {
            painter.circle_stroke(*joint, bob, stroke);
        } else {
            painter.circle_filled(*joint, bob, color);
        }
    }
    painter.circle_filled(g.pivot, 3.0, Color32::from_gray(200));
}

/// A plant with no chain to draw: one track per coordinate over Ω's range,
/// a marker at `q_i`.
fn draw_bars(
    painter: &Painter,
    g: &Geometry,
    system: &System,
    q: &[f64],
    color: Color32,
    ghost: bool,
) {
    let n = system.dof();
    let names = system.coordinate_names();
    let (lower, upper) = system.file_plant().q_range();
    for i in 0..n {
        let (left, right) = g.bar_track(i, n);
        let (Some(lo), Some(hi)) = (lower.get(i), upper.get(i)) else {
            continue;
        };
        let t = ((q[i] - lo) / (hi - lo)).clamp(-0.05, 1.05) as f32;
        let at = left + (right - left) * t;
        if ghost {
            painter.line_segment([left, right], Stroke::new(1.0, Color32::from_gray(70)));
            painter.text(
                left - Vec2::new(0.0, 12.0),
                egui::Align2::LEFT_BOTTOM,
                &names[i],
                egui::FontId::proportional(12.0),
                Color32::from_gray(150),
            );
            painter.circle_stroke(at, 5.0, Stroke::new(1.5, color));
        } else {
            painter.circle_filled(at, 8.0, color);
        }
    }
}

fn format_vector(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:+.2}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The unit in a plot title such as "q (rad)".
fn unit_of(title: &str) -> &str {
    title
        .split_once('(')
        .map_or("", |(_, rest)| rest.trim_end_matches(')'))
}

/// `q(t)`, `p(t)`, `u(t)` and `H_d(t)` of both runs.
pub fn time_plots_ui(ui: &mut Ui, state: &ExplorerState) {
    let n = state.dof();
    let torque_limit = state.settings.torque_limit;
    let animation = &state.session.animation;
    let height = ((ui.max_rect().height() - 8.0) / 2.0).max(60.0);
    let width = ((ui.max_rect().width() - 6.0) / 2.0).max(80.0);
    type Pick = fn(&Sample, usize, usize) -> f64;
    let plots: [(&str, Pick, usize, &str); 4] = [
        (
            "q (rad)",
            |s, _, i| s.x.get(i).copied().unwrap_or(f64::NAN),
            n,
            "Joint angles over time: both runs should settle at q*",
        ),
        (
            "p (N·m·s)",
            |s, n, i| s.x.get(n + i).copied().unwrap_or(f64::NAN),
            n,
            "Momenta p = M(q) dq/dt over time: they should settle at 0",
        ),
        (
            "u (N·m)",
            |s, _, i| s.u.get(i).copied().unwrap_or(f64::NAN),
            n,
            "Motor torques over time: what each controller asks of the motors (compare the peaks)",
        ),
        (
            "H_d (J)",
            |s, _, _| s.h_d,
            1,
            "Each controller's desired energy along its own run (neural: the learnt H_d; baseline: its quadratic H_d⁰). It should only fall: a rise shows where the matching equation is not met or the torque saturates",
        ),
    ];
    egui::Grid::new("time_plots")
        .num_columns(2)
        .spacing([6.0, 6.0])
        .show(ui, |ui| {
            for (k, (title, pick, channels, meaning)) in plots.iter().enumerate() {
                ui.vertical(|ui| {
                    ui.small(format!("{title}: neural solid, baseline dashed"))
                        .on_hover_text(*meaning);
                    let plot = Plot::new(("time_plot", k))
                        .show_background(false)
                        .width(width)
                        .height(height - 16.0)
                        .allow_scroll(false)
                        .allow_drag(false)
                        .allow_zoom(false)
                        .label_formatter(|hover| match hover {
                            HoverPosition::NearDataPoint {
                                plot_name,
                                position,
                                ..
                            } => Some(format!(
                                "{plot_name}, t = {:.2} s: {:.3} {}",
                                position.x,
                                position.y,
                                unit_of(title)
                            )),
                            HoverPosition::Elsewhere { .. } => None,
                        })
                        .show(ui, |plot_ui| {
                            if title.starts_with("u ") {
                                torque_limit_lines(plot_ui, torque_limit);
                            }
                            for channel in 0..*channels {
                                let suffix = if *channels > 1 {
                                    format!(" {}", channel + 1)
                                } else {
                                    String::new()
                                };
                                let series = |run: &Run| -> PlotPoints<'_> {
                                    run.samples
                                        .iter()
                                        .map(|s| [s.t_s, pick(s, n, channel)])
                                        .collect()
                                };
                                let shade = if channel == 0 { 255 } else { 170 };
                                plot_ui.line(
                                    Line::new(format!("neural{suffix}"), series(&animation.neural))
                                        .color(NEURAL_COLOR.gamma_multiply(shade as f32 / 255.0)),
                                );
                                plot_ui.line(
                                    Line::new(
                                        format!("baseline{suffix}"),
                                        series(&animation.baseline),
                                    )
                                    .color(BASELINE_COLOR.gamma_multiply(shade as f32 / 255.0))
                                    .style(LineStyle::dashed_loose()),
                                );
                            }
                        });
                    outline_plot(ui, plot.response.rect);
                });
                if k % 2 == 1 {
                    ui.end_row();
                }
            }
        });
}
