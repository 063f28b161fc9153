//! The animated underactuated plants, neural beside analytic from the
//! same state: the pendulum with its spinning wheel (spokes show `q2`),
//! the ball rolling on the tilting beam. Dragging sets the state (at
//! rest) of both; they start together when let go. Below: `q(t)`, `u(t)`
//! and `H_d(t)` of both runs.

use egui::{Color32, Painter, Pos2, Rect, Stroke, Ui, Vec2};
use egui_plot::{Line, LineStyle, Plot, PlotPoints};

use nidapbc_core::closed_loop::Controller;
use nidapbc_core::under::model::{controller_label, BaselineKind};
use nidapbc_core::under::plant::UnderPlant;

use super::super::widgets::outline_plot;
use super::closed_loop::{UnderRun, UnderSample};
use super::UnderExplorer;

const NEURAL_COLOR: Color32 = Color32::from_rgb(255, 110, 80);
const ANALYTIC_COLOR: Color32 = Color32::from_rgb(140, 180, 255);
/// Half the drawn beam, in units of `q1` (m); the domain is ±3.
const BEAM_HALF_LENGTH: f64 = 3.5;
/// The steepest tilt a drag sets, rad.
const MAX_DRAG_TILT: f64 = 1.2;

/// What a drag on the ball and beam moves, chosen when it starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Grab {
    #[default]
    Beam,
    Ball,
}

/// What the animation panel remembers between frames (drawing state).
#[derive(Default)]
pub struct UnderAnimationView {
    grab: Grab,
    /// Where the animation was drawn last frame ("Record" crops to it).
    stage: Option<egui::Rect>,
    /// Why the last recording could not start.
    record_error: Option<String>,
}

/// Where the plant sits in one half of the panel and its scale.
struct Geometry {
    pivot: Pos2,
    /// Pendulum length, px (wheel); pixels per metre along the beam.
    scale: f32,
}

impl Geometry {
    fn new(rect: Rect, plant: &UnderPlant) -> Self {
        let size = rect.width().min(rect.height());
        match UnderDrawing::of(plant) {
            UnderDrawing::Wheel => Self {
                pivot: rect.center() + Vec2::new(0.0, 0.15 * rect.height()),
                scale: 0.36 * size,
            },
            UnderDrawing::BallBeam => Self {
                pivot: rect.center(),
                scale: 0.46 * rect.width() / BEAM_HALF_LENGTH as f32,
            },
            // A cart on a rail: the rail spans the domain's q1.
            UnderDrawing::CartPole { .. } => {
                let (q_min, q_max) = plant.file_plant().q_range();
                let reach = q_min[0].abs().max(q_max[0].abs()).max(1e-3);
                Self {
                    pivot: rect.center() + Vec2::new(0.0, 0.2 * rect.height()),
                    scale: 0.42 * rect.width() / reach as f32,
                }
            }
            // An arm standing on a pivot below the centre; `scale` is
            // pixels per metre of link: the arm stretched out reaches the
            // half's side or 0.7 of its height above the pivot.
            UnderDrawing::Arm { links } => {
                let reach = (0.46 * rect.width()).min(0.7 * rect.height());
                Self {
                    pivot: rect.center() + Vec2::new(0.0, 0.3 * rect.height()),
                    scale: reach / links.iter().map(|l| l.abs()).sum::<f64>().max(1e-6) as f32,
                }
            }
            // Bars across the middle; `scale` is the half bar.
            UnderDrawing::Bars => Self {
                pivot: rect.center(),
                scale: 0.4 * rect.width(),
            },
        }
    }

    fn pendulum_end(&self, q1: f64) -> Pos2 {
        self.pivot + self.scale * Vec2::new(q1.sin() as f32, -(q1.cos() as f32))
    }

    /// The beam's direction on screen (screen y points down).
    fn beam_direction(q2: f64) -> Vec2 {
        Vec2::new(q2.cos() as f32, -(q2.sin() as f32))
    }

    fn ball_radius(&self) -> f32 {
        (0.18 * self.scale).clamp(5.0, 16.0)
    }

    fn ball_center(&self, q1: f64, q2: f64) -> Pos2 {
        let dir = Self::beam_direction(q2);
        let up = Vec2::new(dir.y, -dir.x);
        self.pivot + dir * (q1 as f32 * self.scale) + up * (self.ball_radius() + 2.0)
    }
}

fn draw_wheel_pendulum(painter: &Painter, g: &Geometry, q: [f64; 2], color: Color32, ghost: bool) {
    let stroke = Stroke::new(if ghost { 1.5 } else { 4.0 }, color);
    let end = g.pendulum_end(q[0]);
    painter.line_segment([g.pivot, end], stroke);
    let radius = 0.3 * g.scale;
    painter.circle_stroke(end, radius, stroke);
    if !ghost {
        // Four spokes at the wheel angle: its spin shows.
        for k in 0..4 {
            let angle = q[1] + f64::from(k) * std::f64::consts::FRAC_PI_2;
            let spoke = Vec2::new(angle.cos() as f32, angle.sin() as f32) * radius;
            painter.line_segment([end, end + spoke], Stroke::new(2.0, color));
        }
        painter.circle_filled(end, 4.0, color);
    }
    painter.circle_filled(g.pivot, 3.0, Color32::from_gray(200));
}

fn draw_ball_beam(painter: &Painter, g: &Geometry, q: [f64; 2], color: Color32, ghost: bool) {
    let stroke = Stroke::new(if ghost { 1.5 } else { 4.0 }, color);
    let half = Geometry::beam_direction(q[1]) * (BEAM_HALF_LENGTH as f32 * g.scale);
    painter.line_segment([g.pivot - half, g.pivot + half], stroke);
    let ball = g.ball_center(q[0], q[1]);
    if ghost {
        painter.circle_stroke(ball, g.ball_radius(), stroke);
    } else {
        painter.circle_filled(ball, g.ball_radius(), color);
    }
    // The pivot's stand.
    let base = g.pivot + Vec2::new(0.0, 0.4 * g.scale);
    painter.line_segment([g.pivot, base], Stroke::new(2.0, Color32::from_gray(120)));
    painter.circle_filled(g.pivot, 3.0, Color32::from_gray(200));
}

/// A cart at `q1` on a rail with a pole at `q2` from upright (a plant
/// file's first link length, else 1 m).
fn draw_cart_pole(
    painter: &Painter,
    g: &Geometry,
    pole_m: f64,
    q: [f64; 2],
    color: Color32,
    ghost: bool,
) {
    let stroke = Stroke::new(if ghost { 1.5 } else { 4.0 }, color);
    let rail = Stroke::new(2.0, Color32::from_gray(120));
    let half_rail = Vec2::new(0.48 * g.scale * 4.0, 0.0);
    painter.line_segment([g.pivot - half_rail, g.pivot + half_rail], rail);
    let cart = g.pivot + Vec2::new(q[0] as f32 * g.scale, 0.0);
    let cart_size = Vec2::new(36.0, 18.0);
    let body = Rect::from_center_size(cart - Vec2::new(0.0, 9.0), cart_size);
    if ghost {
        painter.rect_stroke(body, 2.0, stroke, egui::StrokeKind::Middle);
    } else {
        painter.rect_filled(body, 2.0, color);
    }
    let top = cart - Vec2::new(0.0, 18.0);
    let length = (pole_m as f32 * g.scale).clamp(30.0, 0.45 * g.scale * 4.0);
    let tip = top + length * Vec2::new(q[1].sin() as f32, -(q[1].cos() as f32));
    painter.line_segment([top, tip], stroke);
    if !ghost {
        painter.circle_filled(tip, 5.0, color);
    }
}

fn draw(
    painter: &Painter,
    g: &Geometry,
    plant: &UnderPlant,
    q: [f64; 2],
    color: Color32,
    ghost: bool,
) {
    match UnderDrawing::of(plant) {
        UnderDrawing::Wheel => draw_wheel_pendulum(painter, g, q, color, ghost),
        UnderDrawing::BallBeam => draw_ball_beam(painter, g, q, color, ghost),
        UnderDrawing::CartPole { pole_m } => draw_cart_pole(painter, g, pole_m, q, color, ghost),
        UnderDrawing::Arm { links } => draw_arm(painter, g, &links, q, color, ghost),
        UnderDrawing::Bars => draw_bars(painter, g, plant.file_plant(), q, color, ghost),
    }
}

/// How an underactuated plant is drawn (a plant file by its `[drawing]`).
enum UnderDrawing {
    Wheel,
    BallBeam,
    CartPole { pole_m: f64 },
    Arm { links: Vec<f64> },
    Bars,
}

impl UnderDrawing {
    fn of(plant: &UnderPlant) -> Self {
        use nidapbc_core::plant_file::DrawingKind;
        match plant.file_plant().drawing() {
            (DrawingKind::InertiaWheel, _) => UnderDrawing::Wheel,
            (DrawingKind::BallBeam, _) => UnderDrawing::BallBeam,
            (DrawingKind::CartPole, links) => UnderDrawing::CartPole {
                pole_m: links.first().copied().unwrap_or(1.0),
            },
            (DrawingKind::UprightChain, links) => UnderDrawing::Arm {
                links: links.to_vec(),
            },
            // Hanging chains and the rest: one bar per coordinate.
            _ => UnderDrawing::Bars,
        }
    }
}

/// The joints of an arm standing on the pivot (link 1 at `q1` from
/// upright, link 2 at `q2` relative to it).
fn arm_joints(g: &Geometry, links: &[f64], q: [f64; 2]) -> Vec<Pos2> {
    let mut joints = vec![g.pivot];
    let mut angle = 0.0;
    for (l, q_i) in links.iter().zip(q) {
        angle += q_i;
        let last = joints[joints.len() - 1];
        let step = (*l * f64::from(g.scale)) as f32;
        joints.push(last + step * Vec2::new(angle.sin() as f32, -(angle.cos() as f32)));
    }
    joints
}

fn draw_arm(
    painter: &Painter,
    g: &Geometry,
    links: &[f64],
    q: [f64; 2],
    color: Color32,
    ghost: bool,
) {
    let stroke = Stroke::new(if ghost { 1.5 } else { 5.0 }, color);
    let joints = arm_joints(g, links, q);
    for pair in joints.windows(2) {
        painter.line_segment([pair[0], pair[1]], stroke);
    }
    if !ghost {
        for joint in &joints[1..] {
            painter.circle_filled(*joint, 4.0, color);
        }
    }
    let base = g.pivot + Vec2::new(0.0, 14.0);
    painter.line_segment([g.pivot, base], Stroke::new(2.0, Color32::from_gray(120)));
    painter.circle_filled(g.pivot, 3.0, Color32::from_gray(200));
}

/// One bar per coordinate, over Ω's range of it.
fn draw_bars(
    painter: &Painter,
    g: &Geometry,
    file: &nidapbc_core::plant_file::FilePlant,
    q: [f64; 2],
    color: Color32,
    ghost: bool,
) {
    let (q_min, q_max) = file.q_range();
    for (i, (value, name)) in q.iter().zip(file.coordinates()).enumerate() {
        let reach = q_min[i].abs().max(q_max[i].abs()).max(1e-9);
        let y = g.pivot.y + (i as f32 - 0.5) * 40.0;
        let center = Pos2::new(g.pivot.x, y);
        let half = Vec2::new(g.scale, 0.0);
        if ghost {
            painter.line_segment([center - half, center + half], Stroke::new(1.0, color));
            painter.text(
                center - half - Vec2::new(6.0, 0.0),
                egui::Align2::RIGHT_CENTER,
                name,
                egui::FontId::monospace(11.0),
                color,
            );
        } else {
            let end = center + half * (*value / reach).clamp(-1.0, 1.0) as f32;
            painter.line_segment([center, end], Stroke::new(8.0, color));
        }
    }
}

/// The state a drag at `pointer` sets (at rest), from the state `x`.
fn state_from_pointer(
    g: &Geometry,
    plant: &UnderPlant,
    grab: Grab,
    x: &[f64],
    pointer: Pos2,
) -> Vec<f64> {
    let d = pointer - g.pivot;
    let (mut q1, mut q2) = (x[0], x[1]);
    match (UnderDrawing::of(plant), grab) {
        (UnderDrawing::Wheel | UnderDrawing::Arm { .. }, _) => {
            q1 = f64::from(d.x).atan2(f64::from(-d.y));
        }
        (UnderDrawing::BallBeam, Grab::Ball) => {
            let along = d.dot(Geometry::beam_direction(q2)) / g.scale;
            q1 = f64::from(along).clamp(-BEAM_HALF_LENGTH, BEAM_HALF_LENGTH);
        }
        (UnderDrawing::CartPole { .. } | UnderDrawing::Bars, _) => q1 = f64::from(d.x / g.scale),
        (UnderDrawing::BallBeam, Grab::Beam) => {
            // Either end of the beam can be grabbed.
            let (dx, dy) = (f64::from(d.x), f64::from(d.y));
            let tilt = if dx >= 0.0 {
                (-dy).atan2(dx)
            } else {
                dy.atan2(-dx)
            };
            q2 = tilt.clamp(-MAX_DRAG_TILT, MAX_DRAG_TILT);
        }
    }
    vec![q1, q2, 0.0, 0.0]
}

/// The title, Restart and Record.
fn header_ui(ui: &mut Ui, under: &mut UnderExplorer, view: &mut UnderAnimationView) {
    ui.horizontal_wrapped(|ui| {
        let baseline = controller_label(&under.plant, &under.design, Controller::Baseline);
        ui.strong(format!("Closed loop: neural against {baseline}")).on_hover_text(
            format!("The real plant under each controller, simulated live (the core's RK4, dt = 0.01 s) from the same state. Left: the IDA-PBC controller of the learnt V_d; right: the {baseline} baseline. Grey: q* = 0"),
        );
        if ui.button("Restart").on_hover_text("Both from the start again").clicked() {
            under.closed_loop.restart();
        }
        if let Some(error) = crate::widgets::record_button_ui(ui, view.stage) {
            view.record_error = Some(error);
        }
    });
    if let Some(error) = &view.record_error {
        ui.colored_label(Color32::from_rgb(255, 160, 90), error);
    }
}

pub fn animation_ui(ui: &mut Ui, under: &mut UnderExplorer, view: &mut UnderAnimationView) {
    let cell = ui.max_rect();
    header_ui(ui, under, view);
    let loop_state = &under.closed_loop;
    let drag = match UnderDrawing::of(&under.plant) {
        UnderDrawing::BallBeam => "tilt the beam, or move the ball".to_owned(),
        UnderDrawing::Wheel => "swing the pendulum".to_owned(),
        UnderDrawing::Arm { .. } => "swing the first link".to_owned(),
        UnderDrawing::CartPole { .. } | UnderDrawing::Bars => format!(
            "move {} sideways",
            super::landscape::coordinate_names(under).0
        ),
    };
    ui.small(format!(
        "t = {:.1} s · drag to set a start at rest ({drag})",
        loop_state.t_s
    ));
    let start = loop_state
        .x0
        .iter()
        .map(|v| format!("{v:.2}"))
        .collect::<Vec<_>>()
        .join(", ");
    let which = match (loop_state.checked, under.check_passed()) {
        (true, Some(true)) => "neural: the checked model (check passed)",
        (true, _) => "neural: the checked model (check not passed)",
        (false, _) => "neural: waits for the solved check of the trained model",
    };
    ui.small(format!(
        "{which} · from x0 = ({start}) · loops after {:.0} s, the check's horizon",
        loop_state.loop_after_s
    ))
    .on_hover_text(
        "The neural plant is the model the solved check judged, at the check's step (0.01 s): what the diagnostics say holds for what moves here",
    );
    if let Some(message) = &loop_state.message {
        ui.colored_label(Color32::from_rgb(255, 160, 90), message);
    }
    let (response, painter, halves) = crate::widgets::two_stage(ui, cell);
    view.stage = Some(response.rect);
    let plant = under.plant.clone();
    let runs: [(&UnderRun, &str, Color32); 2] = [
        (&loop_state.neural, "Neural IDA-PBC", NEURAL_COLOR),
        (
            &loop_state.analytic,
            BaselineKind::of(&plant, &under.design).title(),
            ANALYTIC_COLOR,
        ),
    ];
    for ((run, title, color), half) in runs.iter().zip(halves) {
        let g = Geometry::new(half, &plant);
        draw(
            &painter,
            &g,
            &plant,
            [0.0, 0.0],
            Color32::from_gray(90),
            true,
        );
        if run.x.len() == 4 {
            draw(&painter, &g, &plant, [run.x[0], run.x[1]], *color, false);
        }
        painter.text(
            half.left_top() + Vec2::new(8.0, 6.0),
            egui::Align2::LEFT_TOP,
            *title,
            egui::FontId::proportional(13.0),
            *color,
        );
        painter.text(
            half.left_bottom() + Vec2::new(8.0, -6.0),
            egui::Align2::LEFT_BOTTOM,
            format!("u = {:+.2}", run.u),
            egui::FontId::monospace(11.0),
            Color32::from_gray(200),
        );
    }
    let Some(pointer) = response.interact_pointer_pos() else {
        return;
    };
    let half = if pointer.x < response.rect.center().x {
        halves[0]
    } else {
        halves[1]
    };
    let g = Geometry::new(half, &plant);
    let x = under.closed_loop.neural.x.clone();
    if x.len() != 4 {
        return;
    }
    if response.drag_started() || response.clicked() {
        let near_ball = (pointer - g.ball_center(x[0], x[1])).length() < 2.0 * g.ball_radius();
        view.grab = if near_ball { Grab::Ball } else { Grab::Beam };
    }
    if response.dragged() || response.clicked() || response.drag_started() {
        let held = state_from_pointer(&g, &plant, view.grab, &x, pointer);
        under.closed_loop.hold_at(held);
    }
    if response.drag_stopped() || response.clicked() {
        under.closed_loop.release();
    }
}

/// `q1(t)`, `q2(t)`, `u(t)` and `H_d(t)` of both runs.
pub fn time_plots_ui(ui: &mut Ui, under: &UnderExplorer) {
    type Pick = fn(&UnderSample) -> f64;
    let (q1_name, q2_name) = super::landscape::coordinate_names(under);
    let plots: [(String, Pick); 4] = [
        (q1_name, |s| s.x[0]),
        (q2_name, |s| s.x[1]),
        ("u".to_owned(), |s| s.u),
        ("H_d".to_owned(), |s| s.h_d),
    ];
    let height = ((ui.max_rect().height() - 8.0) / 2.0).max(60.0);
    let width = ((ui.max_rect().width() - 6.0) / 2.0).max(80.0);
    egui::Grid::new("under_time_plots")
        .num_columns(2)
        .spacing([6.0, 6.0])
        .show(ui, |ui| {
            for (k, (title, pick)) in plots.iter().enumerate() {
                ui.vertical(|ui| {
                    let baseline =
                        controller_label(&under.plant, &under.design, Controller::Baseline);
                    ui.small(format!("{title}: neural solid, {baseline} dashed"));
                    let plot = Plot::new(("under_time_plot", k))
                        .show_background(false)
                        .width(width)
                        .height(height - 16.0)
                        .allow_scroll(false)
                        .allow_drag(false)
                        .allow_zoom(false)
                        .show(ui, |plot_ui| {
                            for controller in [Controller::Neural, Controller::Baseline] {
                                let run = under.closed_loop.run(controller);
                                let points: PlotPoints<'_> =
                                    run.samples.iter().map(|s| [s.t_s, pick(s)]).collect();
                                let line = Line::new(
                                    controller_label(&under.plant, &under.design, controller),
                                    points,
                                );
                                plot_ui.line(match controller {
                                    Controller::Neural => line.color(NEURAL_COLOR),
                                    Controller::Baseline => {
                                        line.color(ANALYTIC_COLOR).style(LineStyle::dashed_loose())
                                    }
                                });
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
