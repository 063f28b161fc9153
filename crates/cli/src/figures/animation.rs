//! One frame of `nidapbc animate`: the closed loop drawn twice, neural on
//! the left and baseline on the right, each over a faint ghost of `x*`,
//! titled with its controller, with its torque and the time. The geometry
//! is the explorer's (`src/pendulum_panel.rs`, `src/under/animation.rs`);
//! frames are drawn with plotters into an RGB buffer, in the colours of
//! one small fixed palette (the GIF's global colour table).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use nidapbc_core::family::AnyModel;
use nidapbc_core::plant_file::{DrawingKind, FilePlant};
use nidapbc_core::under::model::{BaselineKind, UnderModel};

use super::plot::{draw_error, ensure_font, FigureError, FAMILY};

/// Every colour a frame is drawn in; anti-aliased text edges fall to the
/// nearest entry. Entry [`TRANSPARENT_INDEX`] is never drawn: the GIF
/// marks "unchanged since the last frame" with it.
pub const PALETTE: [RGBColor; 16] = [
    RGBColor(24, 24, 24),
    RGBColor(40, 40, 40),
    RGBColor(60, 60, 60),
    RGBColor(90, 90, 90),
    RGBColor(120, 120, 120),
    RGBColor(150, 150, 150),
    RGBColor(200, 200, 200),
    RGBColor(240, 240, 240),
    RGBColor(255, 110, 80),
    RGBColor(140, 67, 52),
    RGBColor(140, 180, 255),
    RGBColor(82, 102, 140),
    RGBColor(255, 160, 90),
    RGBColor(140, 92, 57),
    RGBColor(57, 57, 57),
    RGBColor(255, 0, 255),
];
/// The palette entry that stands for "as in the previous frame".
pub const TRANSPARENT_INDEX: u8 = 15;

const BACKGROUND: RGBColor = PALETTE[0];
const SEPARATOR: RGBColor = PALETTE[2];
const GHOST: RGBColor = PALETTE[3];
const STAND: RGBColor = PALETTE[4];
const LABEL: RGBColor = PALETTE[5];
const PIVOT: RGBColor = PALETTE[6];
const TEXT: RGBColor = PALETTE[7];
const NEURAL: RGBColor = PALETTE[8];
const BASELINE: RGBColor = PALETTE[10];
const WARNING: RGBColor = PALETTE[12];

/// Half the drawn beam, in units of the ball's `q1` (m), as the explorer.
const BEAM_HALF_LENGTH: f64 = 3.5;

/// How a plant is drawn.
#[derive(Clone, Debug, PartialEq)]
enum Shape {
    /// Links hanging from a pivot, 0 hanging down; `relative`: each angle
    /// from the previous link.
    Chain {
        links: Vec<f64>,
        relative: bool,
        /// 0 points up (the acrobot's links) instead of hanging down.
        upright: bool,
    },
    /// One track per coordinate over Ω's range, a marker at `q_i`.
    Bars {
        names: Vec<String>,
        lower: Vec<f64>,
        upper: Vec<f64>,
    },
    /// A cart at `q1` on a rail of half length `rail_m`, a pole of
    /// `pole_m` at `q2` from upright.
    CartPole { pole_m: f64, rail_m: f64 },
    /// The inertia-wheel pendulum: upright at `q1 = 0`, the wheel at `q2`.
    Wheel,
    /// The ball at `q1` along the beam tilted by `q2`.
    BallBeam,
}

impl Shape {
    fn of_file(plant: &FilePlant) -> Self {
        let (lower, upper) = plant.q_range();
        match plant.drawing() {
            (DrawingKind::AbsoluteChain, links) => Shape::Chain {
                links: links.to_vec(),
                relative: false,
                upright: false,
            },
            (DrawingKind::RelativeChain, links) => Shape::Chain {
                links: links.to_vec(),
                relative: true,
                upright: false,
            },
            (DrawingKind::UprightChain, links) => Shape::Chain {
                links: links.to_vec(),
                relative: true,
                upright: true,
            },
            (DrawingKind::BallBeam, _) => Shape::BallBeam,
            (DrawingKind::InertiaWheel, _) => Shape::Wheel,
            (DrawingKind::CartPole, links) => Shape::CartPole {
                pole_m: links.first().copied().unwrap_or(1.0),
                rail_m: lower[0].abs().max(upper[0].abs()).max(1e-3),
            },
            (DrawingKind::Bars, _) => Shape::Bars {
                names: plant.coordinates().to_vec(),
                lower: lower.to_vec(),
                upper: upper.to_vec(),
            },
        }
    }
}

/// What every frame of one animation shares: the plant's drawing, `q*`
/// (the ghost) and the titles.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    shape: Shape,
    q_star: Vec<f64>,
    /// The neural and the baseline panel's titles.
    titles: [String; 2],
    plant: String,
}

impl Scene {
    pub fn of(model: &AnyModel) -> Self {
        let n = model.state_dim() / 2;
        let (shape, baseline, plant) = match model {
            AnyModel::Full(model) => (
                Shape::of_file(model.system.file_plant()),
                "Baseline (J_a = 0)".to_string(),
                model.system.title(),
            ),
            AnyModel::Under(model) => (
                Shape::of_file(model.plant.file_plant()),
                under_baseline_title(model),
                model.plant.title(),
            ),
        };
        Self {
            shape,
            q_star: model.x_star()[..n].to_vec(),
            titles: ["Neural IDA-PBC".to_string(), baseline],
            plant,
        }
    }
}

/// An underactuated model's baseline by name: its analytic solution, the
/// file's known solution or its LQR.
fn under_baseline_title(model: &UnderModel) -> String {
    BaselineKind::of(&model.plant, &model.design)
        .title()
        .to_string()
}

/// One controller's run at a frame's time.
#[derive(Clone, Copy, Debug, Default)]
pub struct PanelState<'a> {
    /// `q` at this frame (the last finite one after a blow-up); none if
    /// the run has no finite state at all.
    pub q: Option<&'a [f64]>,
    /// The torque applied there.
    pub u: Option<&'a [f64]>,
    /// When the run blew up, once the frame's time is past it, s.
    pub blew_up_at_s: Option<f64>,
}

/// A panel's rectangle in pixels.
#[derive(Clone, Copy, Debug)]
struct Panel {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
}

impl Panel {
    fn center(&self) -> (f64, f64) {
        (self.left + 0.5 * self.width, self.top + 0.5 * self.height)
    }
    fn size(&self) -> f64 {
        self.width.min(self.height)
    }
    /// A point kept `inset` pixels inside the panel (a blown-up or
    /// out-of-range state never draws into the other panel).
    fn clamp(&self, (x, y): (f64, f64), inset: f64) -> (i32, i32) {
        let inset = inset.min(0.5 * self.size());
        let x = x.clamp(self.left + inset, self.left + self.width - 1.0 - inset);
        let y = y.clamp(self.top + inset, self.top + self.height - 1.0 - inset);
        (x.round() as i32, y.round() as i32)
    }
}

/// How one plant is painted: live in a controller's colour, or the ghost.
struct Pen<'a, DB: DrawingBackend> {
    area: &'a DrawingArea<DB, Shift>,
    panel: Panel,
    color: RGBColor,
    ghost: bool,
}

impl<DB: DrawingBackend> Pen<'_, DB> {
    /// The stroke of links and beams, px.
    fn width(&self) -> u32 {
        if self.ghost {
            1
        } else {
            (self.panel.size() / 80.0).clamp(2.0, 8.0).round() as u32
        }
    }
    fn line_in(
        &self,
        a: (f64, f64),
        b: (f64, f64),
        color: RGBColor,
        width: u32,
    ) -> Result<(), FigureError> {
        let points = vec![self.panel.clamp(a, 1.0), self.panel.clamp(b, 1.0)];
        self.area
            .draw(&PathElement::new(points, color.stroke_width(width)))
            .map_err(draw_error)
    }
    fn line(&self, a: (f64, f64), b: (f64, f64)) -> Result<(), FigureError> {
        self.line_in(a, b, self.color, self.width())
    }
    /// A disc (live) or a ring (ghost) of `radius` px.
    fn dot(&self, center: (f64, f64), radius: f64) -> Result<(), FigureError> {
        let at = self.panel.clamp(center, radius + 1.0);
        let radius = radius.max(1.0).round() as i32;
        let style = if self.ghost {
            self.color.stroke_width(1)
        } else {
            self.color.filled()
        };
        self.area
            .draw(&Circle::new(at, radius, style))
            .map_err(draw_error)
    }
    fn pivot(&self, at: (f64, f64)) -> Result<(), FigureError> {
        let at = self.panel.clamp(at, 4.0);
        self.area
            .draw(&Circle::new(at, 3, PIVOT.filled()))
            .map_err(draw_error)
    }
    /// The bob of a joint, px.
    fn bob(&self) -> f64 {
        let live = (0.03 * self.panel.size()).clamp(3.0, 14.0);
        if self.ghost {
            0.5 * live
        } else {
            live
        }
    }
}

/// Draws one frame into `buffer` (RGB, `size` pixels): both panels at
/// time `t_s`.
pub fn draw_frame(
    buffer: &mut [u8],
    size: (u32, u32),
    scene: &Scene,
    t_s: f64,
    panels: [PanelState<'_>; 2],
) -> Result<(), FigureError> {
    ensure_font()?;
    let root = BitMapBackend::with_buffer(buffer, size).into_drawing_area();
    root.fill(&BACKGROUND).map_err(draw_error)?;
    let (width, height) = (f64::from(size.0), f64::from(size.1));
    let half = (0.5 * width).floor();
    let rects = [
        Panel {
            left: 0.0,
            top: 0.0,
            width: half,
            height,
        },
        Panel {
            left: half,
            top: 0.0,
            width: width - half,
            height,
        },
    ];
    let separator = vec![(half as i32, 0), (half as i32, size.1 as i32)];
    root.draw(&PathElement::new(separator, SEPARATOR.stroke_width(1)))
        .map_err(draw_error)?;
    let font = (height / 22.0).clamp(10.0, 28.0).round();
    for ((panel, state), (title, color)) in rects
        .iter()
        .zip(panels)
        .zip(scene.titles.iter().zip([NEURAL, BASELINE]))
    {
        let ghost = Pen {
            area: &root,
            panel: *panel,
            color: GHOST,
            ghost: true,
        };
        draw_plant(&ghost, &scene.shape, &scene.q_star)?;
        if let Some(q) = state.q {
            let live = Pen {
                ghost: false,
                color,
                ..ghost
            };
            draw_plant(&live, &scene.shape, q)?;
        }
        panel_text(&root, panel, font, title, color, &state)?;
    }
    let right = &rects[1];
    let text = |s: String, x: f64, y: f64, pos: Pos, color: RGBColor| {
        let style = (FAMILY, font).into_font().color(&color).pos(pos);
        root.draw(&Text::new(s, (x as i32, y as i32), style))
            .map_err(draw_error)
    };
    let edge = right.left + right.width - 0.5 * font;
    text(
        format!("t = {t_s:.2} s"),
        edge,
        0.4 * font,
        Pos::new(HPos::Right, VPos::Top),
        TEXT,
    )?;
    text(
        scene.plant.clone(),
        edge,
        height - 0.4 * font,
        Pos::new(HPos::Right, VPos::Bottom),
        LABEL,
    )?;
    root.present().map_err(draw_error)
}

/// A panel's title (with the blow-up, once it happened) and its torque.
fn panel_text<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panel: &Panel,
    font: f64,
    title: &str,
    color: RGBColor,
    state: &PanelState<'_>,
) -> Result<(), FigureError> {
    let x = (panel.left + 0.5 * font) as i32;
    let style =
        |color: &RGBColor, size: f64, pos: Pos| (FAMILY, size).into_font().color(color).pos(pos);
    let top = Pos::new(HPos::Left, VPos::Top);
    root.draw(&Text::new(
        title.to_string(),
        (x, (0.4 * font) as i32),
        style(&color, font, top),
    ))
    .map_err(draw_error)?;
    if let Some(t_s) = state.blew_up_at_s {
        root.draw(&Text::new(
            format!("blew up at t = {t_s:.2} s"),
            (x, (1.7 * font) as i32),
            style(&WARNING, font, top),
        ))
        .map_err(draw_error)?;
    }
    if let Some(u) = state.u {
        let values: Vec<String> = u.iter().map(|v| format!("{v:+.2}")).collect();
        root.draw(&Text::new(
            format!("u = {}", values.join(", ")),
            (x, (panel.height - 0.4 * font) as i32),
            style(&PIVOT, 0.9 * font, Pos::new(HPos::Left, VPos::Bottom)),
        ))
        .map_err(draw_error)?;
    }
    Ok(())
}

fn draw_plant<DB: DrawingBackend>(
    pen: &Pen<'_, DB>,
    shape: &Shape,
    q: &[f64],
) -> Result<(), FigureError> {
    let at = |i: usize| q.get(i).copied().unwrap_or(0.0);
    match shape {
        Shape::Chain {
            links,
            relative,
            upright,
        } => draw_chain(pen, links, *relative, *upright, q),
        Shape::Bars {
            names,
            lower,
            upper,
        } => draw_bars(pen, names, lower, upper, q),
        Shape::CartPole { pole_m, rail_m } => draw_cart_pole(pen, *pole_m, *rail_m, [at(0), at(1)]),
        Shape::Wheel => draw_wheel_pendulum(pen, [at(0), at(1)]),
        Shape::BallBeam => draw_ball_beam(pen, [at(0), at(1)]),
    }
}

/// A chain of links from the panel's centre (screen y points down, so a
/// link at angle 0 hangs straight down).
fn draw_chain<DB: DrawingBackend>(
    pen: &Pen<'_, DB>,
    links: &[f64],
    relative: bool,
    upright: bool,
    q: &[f64],
) -> Result<(), FigureError> {
    let pivot = pen.panel.center();
    // Screen y grows downwards: a hanging chain adds cos, a standing one
    // subtracts it.
    let down = if upright { -1.0 } else { 1.0 };
    let reach: f64 = links.iter().map(|l| l.abs()).sum();
    let scale = 0.42 * pen.panel.size() / reach.max(1e-6);
    let mut joint = pivot;
    let mut angle = 0.0;
    for (l, q_i) in links.iter().zip(q) {
        angle = if relative { angle + q_i } else { *q_i };
        let next = (
            joint.0 + scale * l * angle.sin(),
            joint.1 + down * scale * l * angle.cos(),
        );
        pen.line(joint, next)?;
        pen.dot(next, pen.bob())?;
        joint = next;
    }
    pen.pivot(pivot)
}

/// One track per coordinate across the panel over Ω's range of it.
fn draw_bars<DB: DrawingBackend>(
    pen: &Pen<'_, DB>,
    names: &[String],
    lower: &[f64],
    upper: &[f64],
    q: &[f64],
) -> Result<(), FigureError> {
    let panel = pen.panel;
    let n = q.len().max(1) as f64;
    let margin = 0.1 * panel.width;
    let (left, right) = (panel.left + margin, panel.left + panel.width - margin);
    for (i, ((lo, hi), q_i)) in lower.iter().zip(upper).zip(q).enumerate() {
        let y = panel.top + panel.height * (0.2 + 0.6 * (i as f64 + 0.5) / n);
        let t = ((q_i - lo) / (hi - lo)).clamp(-0.05, 1.05);
        if pen.ghost {
            pen.line_in((left, y), (right, y), GHOST, 1)?;
            let name = names.get(i).cloned().unwrap_or_default();
            let size = (panel.height / 26.0).clamp(9.0, 22.0);
            let style = (FAMILY, size)
                .into_font()
                .color(&LABEL)
                .pos(Pos::new(HPos::Left, VPos::Bottom));
            pen.area
                .draw(&Text::new(name, (left as i32, (y - 4.0) as i32), style))
                .map_err(draw_error)?;
        }
        pen.dot((left + t * (right - left), y), pen.bob())?;
    }
    Ok(())
}

/// A cart on a rail through the panel (the rail spans Ω's range of `q1`),
/// the pole from the cart's top at `q[1]` from upright.
fn draw_cart_pole<DB: DrawingBackend>(
    pen: &Pen<'_, DB>,
    pole_m: f64,
    rail_m: f64,
    q: [f64; 2],
) -> Result<(), FigureError> {
    let panel = pen.panel;
    let (cx, cy) = panel.center();
    let rail_y = cy + 0.2 * panel.height;
    let scale = 0.42 * panel.width / rail_m;
    if pen.ghost {
        let half = 0.46 * panel.width;
        pen.line_in((cx - half, rail_y), (cx + half, rail_y), STAND, 2)?;
    }
    let cart_w = (0.12 * panel.width).clamp(16.0, 90.0);
    let cart_h = 0.5 * cart_w;
    let x = (cx + q[0] * scale).clamp(
        panel.left + 0.5 * cart_w + 1.0,
        panel.left + panel.width - 0.5 * cart_w - 2.0,
    );
    let corner = |dx: f64, dy: f64| ((x + dx) as i32, (rail_y + dy) as i32);
    let body = [corner(-0.5 * cart_w, -cart_h), corner(0.5 * cart_w, 0.0)];
    let style = if pen.ghost {
        pen.color.stroke_width(1)
    } else {
        pen.color.filled()
    };
    pen.area
        .draw(&Rectangle::new(body, style))
        .map_err(draw_error)?;
    let top = (x, rail_y - cart_h);
    let length = (pole_m * scale).clamp(0.2 * panel.height, 0.45 * panel.height);
    let tip = (top.0 + length * q[1].sin(), top.1 - length * q[1].cos());
    pen.line(top, tip)?;
    pen.dot(tip, 0.6 * pen.bob())
}

/// The pendulum (upright at `q1 = 0`) with its wheel; four spokes at `q2`
/// show the wheel's spin.
fn draw_wheel_pendulum<DB: DrawingBackend>(
    pen: &Pen<'_, DB>,
    q: [f64; 2],
) -> Result<(), FigureError> {
    let panel = pen.panel;
    let (cx, cy) = panel.center();
    let pivot = (cx, cy + 0.15 * panel.height);
    let length = 0.36 * panel.size();
    let end = (pivot.0 + length * q[0].sin(), pivot.1 - length * q[0].cos());
    pen.line(pivot, end)?;
    let radius = 0.3 * length;
    let at = panel.clamp(end, radius + 1.0);
    pen.area
        .draw(&Circle::new(
            at,
            radius.round() as i32,
            pen.color.stroke_width(pen.width()),
        ))
        .map_err(draw_error)?;
    if !pen.ghost {
        let hub = (f64::from(at.0), f64::from(at.1));
        for k in 0..4 {
            let angle = q[1] + f64::from(k) * std::f64::consts::FRAC_PI_2;
            let spoke = (hub.0 + radius * angle.cos(), hub.1 + radius * angle.sin());
            pen.line_in(hub, spoke, pen.color, 2)?;
        }
        pen.dot(hub, 3.0)?;
    }
    pen.pivot(pivot)
}

/// The beam tilted by `q2` about the panel's centre, the ball on it at
/// `q1` (m along the beam).
fn draw_ball_beam<DB: DrawingBackend>(pen: &Pen<'_, DB>, q: [f64; 2]) -> Result<(), FigureError> {
    let panel = pen.panel;
    let pivot = panel.center();
    let scale = 0.46 * panel.width / BEAM_HALF_LENGTH;
    let direction = (q[1].cos(), -q[1].sin());
    let up = (direction.1, -direction.0);
    let half = BEAM_HALF_LENGTH * scale;
    pen.line(
        (pivot.0 - half * direction.0, pivot.1 - half * direction.1),
        (pivot.0 + half * direction.0, pivot.1 + half * direction.1),
    )?;
    let radius = (0.18 * scale).clamp(4.0, 0.06 * panel.size().max(80.0));
    let along = q[0].clamp(-1.05 * BEAM_HALF_LENGTH, 1.05 * BEAM_HALF_LENGTH) * scale;
    let lift = radius + 0.5 * f64::from(pen.width()) + 1.0;
    let ball = (
        pivot.0 + along * direction.0 + lift * up.0,
        pivot.1 + along * direction.1 + lift * up.1,
    );
    pen.dot(ball, radius)?;
    if pen.ghost {
        let base = (pivot.0, pivot.1 + 0.4 * scale);
        pen.line_in(pivot, base, STAND, 2)?;
    }
    pen.pivot(pivot)
}
