//! The plot primitives every figure shares: the bundled font, the error
//! type, viridis, the colour bar, tick labels, contours and run colours.
//!
//! Text is drawn with the DejaVu Sans font bundled in `assets/fonts/`
//! (through ab_glyph), so the figures carry labels on a machine without
//! system fonts, in CI as on a desktop.

use std::path::PathBuf;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/fonts/`).
static FONT_BYTES: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

/// Tableau-10 colours, one per initial condition.
pub(crate) const RUN_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Viridis, sampled at nine stops and interpolated linearly.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// Heat-map layout shared by the map and its colour bar (so they align).
pub(crate) const CAPTION: u32 = 24;
pub(crate) const MARGIN: u32 = 12;
pub(crate) const X_LABELS: u32 = 55;

/// Why the figures could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error("cannot create the output directory {}: {error}", path.display())]
    CreateDir {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{} is not a directory", .0.display())]
    NotADirectory(PathBuf),
    #[error("the bundled font DejaVuSans.ttf could not be loaded")]
    Font,
    #[error("cannot write {}: {reason}", path.display())]
    Write { path: PathBuf, reason: String },
    /// The bitmap backend reported success but no file is there.
    #[error("cannot write {}", .0.display())]
    Missing(PathBuf),
    #[error("drawing failed: {0}")]
    Draw(String),
}

/// Registers the bundled font once per process.
pub(crate) fn ensure_font() -> Result<(), FigureError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered =
        *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT_BYTES).is_ok());
    if registered {
        Ok(())
    } else {
        Err(FigureError::Font)
    }
}

pub(crate) fn draw_error(e: impl std::fmt::Display) -> FigureError {
    FigureError::Draw(e.to_string())
}

pub(crate) fn viridis(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let scaled = t * (VIRIDIS.len() - 1) as f64;
    let i = (scaled.floor() as usize).min(VIRIDIS.len() - 2);
    let f = scaled - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + f * (y as f64 - x as f64)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Smallest and largest finite value (a unit range if there is none or
/// all are equal).
pub(crate) fn finite_range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        return (lo - 0.5, hi + 0.5);
    }
    (lo, hi)
}

/// The colour bar beside a heat map, with the same vertical layout as the
/// map so they align.
pub(crate) fn draw_colour_bar<DB: DrawingBackend>(
    bar_area: &DrawingArea<DB, Shift>,
    vmin: f64,
    vmax: f64,
    bar_desc: &str,
) -> Result<(), FigureError> {
    let span = vmax - vmin;
    let mut bar = ChartBuilder::on(bar_area)
        .caption(" ", (FAMILY, CAPTION))
        .margin(MARGIN)
        .margin_left(4)
        .x_label_area_size(X_LABELS)
        .right_y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, vmin..vmax)
        .map_err(draw_error)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(bar_desc)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .y_labels(8)
        .y_label_formatter(&|v| tick_label(*v, span))
        .draw()
        .map_err(draw_error)?;
    let steps = 200;
    bar.draw_series((0..steps).map(|i| {
        let a = vmin + span * i as f64 / steps as f64;
        let b = vmin + span * (i + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            viridis((i as f64 + 0.5) / steps as f64).filled(),
        )
    }))
    .map_err(draw_error)?;
    bar.draw_series([Rectangle::new(
        [(0.0, vmin), (1.0, vmax)],
        BLACK.stroke_width(1),
    )])
    .map_err(draw_error)?;
    Ok(())
}

/// Tick labels with as many decimals as the axis span needs (the same for
/// every tick of an axis), in scientific notation for extreme magnitudes.
pub(crate) fn tick_label(v: f64, span: f64) -> String {
    let magnitude = v.abs().max(span.abs());
    if magnitude != 0.0 && !(1e-3..1e5).contains(&magnitude) {
        return format!("{v:.1e}");
    }
    // About eight ticks: one decimal more than the tick step's exponent.
    let step = (span.abs() / 8.0).max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 6.0) as usize;
    let text = format!("{v:.decimals$}");
    // "-0.0" reads as a sign error.
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// A straight piece of a contour line, in map coordinates.
type Segment = ((f64, f64), (f64, f64));

/// Marching squares: line segments of the level set `values = level` over
/// the lattice of cell centres (`values` row-major, first axis fastest).
pub(crate) fn contour_segments(
    values: &[f64],
    cells: usize,
    level: f64,
    position: &dyn Fn(usize, usize) -> (f64, f64),
    segments: &mut Vec<Segment>,
) {
    let at = |ix: usize, iy: usize| values[iy * cells + ix];
    let lerp = |a: (f64, f64), b: (f64, f64), va: f64, vb: f64| {
        let t = ((level - va) / (vb - va)).clamp(0.0, 1.0);
        (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
    };
    for iy in 0..cells.saturating_sub(1) {
        for ix in 0..cells.saturating_sub(1) {
            // Corners counter-clockwise from the lower left.
            let corners = [(ix, iy), (ix + 1, iy), (ix + 1, iy + 1), (ix, iy + 1)];
            let v: Vec<f64> = corners.iter().map(|&(i, j)| at(i, j)).collect();
            if v.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let mut crossings = Vec::with_capacity(4);
            for e in 0..4 {
                let (a, b) = (e, (e + 1) % 4);
                if (v[a] < level) != (v[b] < level) {
                    let pa = position(corners[a].0, corners[a].1);
                    let pb = position(corners[b].0, corners[b].1);
                    crossings.push(lerp(pa, pb, v[a], v[b]));
                }
            }
            match crossings.len() {
                2 => segments.push((crossings[0], crossings[1])),
                // Saddle cell: pair the crossings by the centre's side.
                4 => {
                    let mean = v.iter().sum::<f64>() / 4.0;
                    if (mean < level) == (v[0] < level) {
                        segments.push((crossings[0], crossings[3]));
                        segments.push((crossings[1], crossings[2]));
                    } else {
                        segments.push((crossings[0], crossings[1]));
                        segments.push((crossings[2], crossings[3]));
                    }
                }
                _ => {}
            }
        }
    }
}

/// The subscript of joint `i` in labels (`q₁`), none for one joint (`q`).
pub(crate) fn joint_subscript(n: usize, i: usize) -> String {
    if n == 1 {
        String::new()
    } else {
        subscript(i + 1)
    }
}

fn subscript(i: usize) -> String {
    const DIGITS: [char; 10] = ['₀', '₁', '₂', '₃', '₄', '₅', '₆', '₇', '₈', '₉'];
    i.to_string()
        .chars()
        .map(|c| c.to_digit(10).map_or(c, |d| DIGITS[d as usize]))
        .collect()
}
