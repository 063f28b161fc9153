//! Headless figures (plotters): the paper's Figures 2–4 for a trained file.
//!
//! Three figures, each written as PNG and SVG:
//! - `energy_maps`: heat maps of the learned added energy `H_a` and of the
//!   desired energy `H_d = H + H_a` (pendulum over `(q, p)`, double
//!   pendulum over `(q1, q2)` at `p = 0`), with contour lines, a colour bar
//!   and `x*` marked;
//! - `trajectories`: `q(t)` and `p(t)` of the Neural IDA-PBC closed loop
//!   (solid) against the analytical baseline of SPEC §6 (dashed) from the
//!   SPEC §7 initial conditions;
//! - `control_energy`: the torques `u(t)` and the desired energy along the
//!   same runs.
//!
//! Text is drawn with the DejaVu Sans font bundled in `assets/fonts/`
//! (through ab_glyph), so the figures carry labels on a machine without
//! system fonts, in CI as on a desktop.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::DMatrix;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};

use nidapbc_core::check::CheckConfig;
use nidapbc_core::design::spec_initial_offsets;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::sim::{simulate_baseline, simulate_neural, SimConfig, Trajectory};

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/fonts/`).
static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

/// Heat-map cells per axis: fine for the PNG, coarser for the SVG so the
/// vector file stays a few hundred kilobytes.
const PNG_MAP_CELLS: usize = 160;
const SVG_MAP_CELLS: usize = 70;
/// Contour levels drawn over each heat map.
const CONTOUR_LEVELS: usize = 12;
/// At most this many samples per plotted line.
const MAX_LINE_POINTS: usize = 800;
/// Settling tolerance used to choose the plotted time window (SPEC §7).
const SETTLE_TOLERANCE: f64 = 1e-2;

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

/// Writes PNG and SVG figures into `out_dir` (created if missing); returns
/// the files written.
pub fn write_figures(model: &TrainedModel, out_dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    std::fs::create_dir_all(out_dir).map_err(|error| FigureError::CreateDir {
        path: out_dir.to_path_buf(),
        error,
    })?;
    if !out_dir.is_dir() {
        return Err(FigureError::NotADirectory(out_dir.to_path_buf()));
    }
    ensure_font()?;
    let data = FigureData::compute(model);
    let mut written = Vec::new();
    for figure in [
        Figure::EnergyMaps,
        Figure::Trajectories,
        Figure::ControlEnergy,
    ] {
        let size = figure.size(data.n);
        let png_path = out_dir.join(format!("{}.png", figure.file_stem()));
        {
            let backend = BitMapBackend::new(&png_path, size);
            let root = backend.into_drawing_area();
            figure.draw(&root, &data, MapResolution::Png)?;
            root.present().map_err(|e| FigureError::Write {
                path: png_path.clone(),
                reason: e.to_string(),
            })?;
        }
        // The bitmap backend reports a failed save through `present`; make
        // sure the file is really there before listing it.
        if !png_path.is_file() {
            return Err(FigureError::Missing(png_path));
        }
        written.push(png_path);

        let svg_path = out_dir.join(format!("{}.svg", figure.file_stem()));
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            figure.draw(&root, &data, MapResolution::Svg)?;
            root.present().map_err(draw_error)?;
        }
        std::fs::write(&svg_path, svg).map_err(|e| FigureError::Write {
            path: svg_path.clone(),
            reason: e.to_string(),
        })?;
        written.push(svg_path);
    }
    Ok(written)
}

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

#[derive(Clone, Copy)]
enum Figure {
    EnergyMaps,
    Trajectories,
    ControlEnergy,
}

#[derive(Clone, Copy)]
enum MapResolution {
    Png,
    Svg,
}

impl Figure {
    fn file_stem(self) -> &'static str {
        match self {
            Figure::EnergyMaps => "energy_maps",
            Figure::Trajectories => "trajectories",
            Figure::ControlEnergy => "control_energy",
        }
    }
    /// Pixel size (also the SVG's nominal size).
    fn size(self, n: usize) -> (u32, u32) {
        match (self, n) {
            (Figure::EnergyMaps, _) => (1500, 640),
            (_, 1) => (1300, 820),
            _ => (1500, 860),
        }
    }
    fn draw<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, Shift>,
        data: &FigureData,
        resolution: MapResolution,
    ) -> Result<(), FigureError> {
        root.fill(&WHITE).map_err(draw_error)?;
        match self {
            Figure::EnergyMaps => draw_energy_maps(root, data, resolution),
            Figure::Trajectories => draw_trajectories(root, data),
            Figure::ControlEnergy => draw_control_energy(root, data),
        }
    }
}

/// One closed-loop run from one initial condition, neural and baseline.
struct Run {
    x0: Vec<f64>,
    neural: Trajectory,
    baseline: Trajectory,
}

/// `H_a` and `H_d` at the centres of a `cells × cells` grid of the map
/// plane, row-major with the first axis fastest.
struct EnergyMap {
    cells: usize,
    h_a: Vec<f64>,
    h_d: Vec<f64>,
}

/// Everything the figures show, computed once.
struct FigureData {
    n: usize,
    /// "Pendulum, J1 = 1.0" and the like.
    case_label: String,
    /// Map plane: ranges of its two axes and their labels.
    x_range: (f64, f64),
    y_range: (f64, f64),
    x_desc: String,
    y_desc: String,
    /// `x*` in the map plane.
    star_on_map: (f64, f64),
    map_png: EnergyMap,
    map_svg: EnergyMap,
    q_star: Vec<f64>,
    runs: Vec<Run>,
    /// End of the plotted time window, s.
    t_plot_s: f64,
}

impl FigureData {
    fn compute(model: &TrainedModel) -> Self {
        let n = model.dof();
        let design = &model.design;
        let domain = &design.domain;
        let system_label = match n {
            1 => "Pendulum",
            _ => "Double pendulum",
        };
        let mut case_label = format!(
            "{system_label}, J₁ = {}, c = {}, λ = {}",
            matrix_label(&design.j1),
            design.c,
            design.lambda
        );
        if let Some(rate) = design.rate {
            case_label.push_str(&format!(", c_cl = {rate} s⁻¹"));
        }
        let (x_range, y_range, x_desc, y_desc, star_on_map) = if n == 1 {
            (
                (domain.q_min[0], domain.q_max[0]),
                (domain.p_min[0], domain.p_max[0]),
                "q (rad)".to_string(),
                "p (kg·m²/s)".to_string(),
                (design.q_star[0], 0.0),
            )
        } else {
            (
                (domain.q_min[0], domain.q_max[0]),
                (domain.q_min[1], domain.q_max[1]),
                "q₁ (rad)".to_string(),
                "q₂ (rad)".to_string(),
                (design.q_star[0], design.q_star[1]),
            )
        };
        let mut evaluator = model.evaluator();
        let mut map = |cells: usize| {
            let d = 2 * n;
            let mut x = Vec::with_capacity(cells * cells * d);
            for iy in 0..cells {
                for ix in 0..cells {
                    let u = x_range.0 + (ix as f64 + 0.5) / cells as f64 * (x_range.1 - x_range.0);
                    let v = y_range.0 + (iy as f64 + 0.5) / cells as f64 * (y_range.1 - y_range.0);
                    let mut state = design.x_star();
                    if n == 1 {
                        state[0] = u;
                        state[1] = v;
                    } else {
                        // (q1, q2) with every momentum at zero.
                        state[0] = u;
                        state[1] = v;
                        state[n..].iter_mut().for_each(|p| *p = 0.0);
                    }
                    x.extend(state);
                }
            }
            let h_a = evaluator.h_a_values(&x);
            let h_d = evaluator.h_d_values(&x);
            EnergyMap { cells, h_a, h_d }
        };
        let map_png = map(PNG_MAP_CELLS);
        let map_svg = map(SVG_MAP_CELLS);

        let sim = SimConfig {
            record_every: 1,
            ..CheckConfig::default_for(n).sim
        };
        let x_star = design.x_star();
        let runs: Vec<Run> = spec_initial_offsets(n)
            .iter()
            .map(|offset| {
                let x0 = design.state_from_offset(offset);
                let neural = simulate_neural(&mut evaluator, &x0, &sim);
                let baseline = simulate_baseline(&model.system, design, &x0, &sim);
                Run {
                    x0,
                    neural,
                    baseline,
                }
            })
            .collect();
        // Show the runs until the slowest has settled (with a margin), not
        // the long flat tail of the check's horizon.
        let slowest = runs
            .iter()
            .flat_map(|r| [&r.neural, &r.baseline])
            .map(|t| {
                t.settling_time(&x_star, SETTLE_TOLERANCE)
                    .unwrap_or(sim.t_end_s)
            })
            .fold(0.0, f64::max);
        let t_plot_s = (slowest * 1.2 + 0.5).ceil().clamp(2.0, sim.t_end_s);
        Self {
            n,
            case_label,
            x_range,
            y_range,
            x_desc,
            y_desc,
            star_on_map,
            map_png,
            map_svg,
            q_star: design.q_star.clone(),
            runs,
            t_plot_s,
        }
    }
}

/// `1.0`, `diag(-0.5)`, `diag(1, 2)` or the full rows of a matrix.
fn matrix_label(m: &DMatrix<f64>) -> String {
    let n = m.nrows();
    if n == 1 {
        return format!("{:?}", m[(0, 0)]);
    }
    let diagonal = (0..n).all(|i| (0..n).all(|j| i == j || m[(i, j)] == 0.0));
    if diagonal {
        let first = m[(0, 0)];
        if (0..n).all(|i| m[(i, i)] == first) {
            return format!("diag({first:?})");
        }
        let entries: Vec<String> = (0..n).map(|i| format!("{:?}", m[(i, i)])).collect();
        return format!("diag({})", entries.join(", "));
    }
    let rows: Vec<String> = (0..n)
        .map(|i| {
            let row: Vec<String> = (0..n).map(|j| format!("{:?}", m[(i, j)])).collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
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

fn draw_energy_maps<DB: DrawingBackend>(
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
/// Heat-map layout shared by the map and its colour bar (so they align).
const CAPTION: u32 = 24;
const MARGIN: u32 = 12;
const X_LABELS: u32 = 55;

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

/// One plotted line.
struct Line {
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    dashed: bool,
}

/// `(t, value)` samples of a trajectory up to `t_max`, thinned.
fn samples(t_s: &[f64], value: impl Fn(usize) -> f64, t_max: f64) -> Vec<(f64, f64)> {
    let last = t_s.iter().take_while(|&&t| t <= t_max + 1e-9).count();
    let every = last.div_ceil(MAX_LINE_POINTS).max(1);
    let mut points: Vec<(f64, f64)> = (0..last)
        .step_by(every)
        .map(|i| (t_s[i], value(i)))
        .filter(|(_, v)| v.is_finite())
        .collect();
    if last > 0 && (last - 1) % every != 0 {
        let v = value(last - 1);
        if v.is_finite() {
            points.push((t_s[last - 1], v));
        }
    }
    points
}

/// Solid neural and dashed baseline lines of one quantity for every run.
fn run_lines(data: &FigureData, value: impl Fn(&Trajectory, usize) -> f64 + Copy) -> Vec<Line> {
    let mut lines = Vec::new();
    for (r, run) in data.runs.iter().enumerate() {
        let colour = RUN_COLOURS[r % RUN_COLOURS.len()];
        for (traj, dashed) in [(&run.baseline, true), (&run.neural, false)] {
            lines.push(Line {
                points: samples(&traj.t_s, |i| value(traj, i), data.t_plot_s),
                colour,
                dashed,
            });
        }
    }
    lines
}

/// A time plot of several lines, with an optional dotted reference level.
fn draw_time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    lines: &[Line],
    t_max: f64,
    reference: Option<(f64, &str)>,
) -> Result<(), FigureError> {
    let (mut lo, mut hi) = finite_range(
        lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1))
            .chain(reference.map(|r| r.0)),
    );
    let pad = 0.06 * (hi - lo);
    lo -= pad;
    hi += pad;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 21))
        .margin(10)
        .margin_right(18)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .light_line_style(BLACK.mix(0.06))
        .bold_line_style(BLACK.mix(0.15))
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .x_label_formatter(&|v| tick_label(*v, t_max))
        .y_label_formatter(&|v| tick_label(*v, hi - lo))
        .draw()
        .map_err(draw_error)?;
    if let Some((level, label)) = reference {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, level), (t_max, level)],
                3,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(draw_error)?;
        chart
            .draw_series([Text::new(
                label.to_string(),
                (t_max, level),
                (FAMILY, 15)
                    .into_font()
                    .color(&BLACK.mix(0.75))
                    .pos(Pos::new(HPos::Right, VPos::Bottom)),
            )])
            .map_err(draw_error)?;
    }
    // Baselines first so the neural lines are on top.
    for line in lines.iter().filter(|l| l.dashed) {
        chart
            .draw_series(DashedLineSeries::new(
                line.points.iter().copied(),
                7,
                5,
                line.colour.mix(0.85).stroke_width(2),
            ))
            .map_err(draw_error)?;
    }
    for line in lines.iter().filter(|l| !l.dashed) {
        chart
            .draw_series(LineSeries::new(
                line.points.iter().copied(),
                line.colour.stroke_width(2),
            ))
            .map_err(draw_error)?;
    }
    Ok(())
}

/// The legend column: line styles, then one colour per initial condition.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &FigureData,
) -> Result<(), FigureError> {
    let font = (FAMILY, 16).into_font();
    let heading = (FAMILY, 17).into_font();
    let x = 10;
    let mut y = 60;
    let sample = |y: i32| [(x, y), (x + 44, y)];
    area.draw(&Text::new("Controllers", (x, y), heading.clone()))
        .map_err(draw_error)?;
    y += 30;
    area.draw(&PathElement::new(sample(y), BLACK.stroke_width(2)))
        .map_err(draw_error)?;
    area.draw(&Text::new("Neural IDA-PBC", (x + 54, y - 9), font.clone()))
        .map_err(draw_error)?;
    y += 26;
    area.draw(&DashedPathElement::new(
        sample(y),
        7,
        5,
        BLACK.stroke_width(2),
    ))
    .map_err(draw_error)?;
    area.draw(&Text::new(
        "baseline (potential compensation)",
        (x + 54, y - 9),
        font.clone(),
    ))
    .map_err(draw_error)?;
    y += 44;
    let coords = if data.n == 1 {
        "x₀ = (q, p)"
    } else {
        "x₀ = (q₁, q₂, p₁, p₂)"
    };
    area.draw(&Text::new("Initial state", (x, y), heading.clone()))
        .map_err(draw_error)?;
    y += 22;
    area.draw(&Text::new(coords, (x, y), font.clone()))
        .map_err(draw_error)?;
    y += 32;
    for (r, run) in data.runs.iter().enumerate() {
        let colour = RUN_COLOURS[r % RUN_COLOURS.len()];
        area.draw(&PathElement::new(
            [(x, y), (x + 30, y)],
            colour.stroke_width(4),
        ))
        .map_err(draw_error)?;
        let entries: Vec<String> = run.x0.iter().map(|v| format!("{v:.2}")).collect();
        area.draw(&Text::new(
            format!("({})", entries.join(", ")),
            (x + 40, y - 9),
            font.clone(),
        ))
        .map_err(draw_error)?;
        y += 26;
    }
    Ok(())
}

/// The subscript of joint `i` in labels (`q₁`), none for one joint (`q`).
fn joint_subscript(n: usize, i: usize) -> String {
    if n == 1 {
        String::new()
    } else {
        subscript(i + 1)
    }
}

fn legend_width(n: usize) -> u32 {
    if n == 1 {
        230
    } else {
        300
    }
}

fn draw_trajectories<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &FigureData,
) -> Result<(), FigureError> {
    let n = data.n;
    let body = root
        .titled(
            &format!("{}: closed-loop states", data.case_label),
            (FAMILY, 26),
        )
        .map_err(draw_error)?;
    let (plots, legend) = body.split_horizontally(body.dim_in_pixel().0 - legend_width(n));
    draw_legend(&legend, data)?;
    let panels = plots.split_evenly((2, n));
    let sub = |i: usize| joint_subscript(n, i);
    for i in 0..n {
        let q_star = data.q_star[i];
        draw_time_panel(
            &panels[i],
            &format!("Angle q{}(t)", sub(i)),
            &format!("q{} (rad)", sub(i)),
            &run_lines(data, |t, k| t.x[k][i]),
            data.t_plot_s,
            Some((q_star, &format!("q{}* = {q_star:.3}", sub(i)))),
        )?;
        draw_time_panel(
            &panels[n + i],
            &format!("Momentum p{}(t)", sub(i)),
            &format!("p{} (kg·m²/s)", sub(i)),
            &run_lines(data, |t, k| t.x[k][n + i]),
            data.t_plot_s,
            Some((0.0, "0")),
        )?;
    }
    Ok(())
}

fn draw_control_energy<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &FigureData,
) -> Result<(), FigureError> {
    let n = data.n;
    let body = root
        .titled(
            &format!("{}: torque and desired energy", data.case_label),
            (FAMILY, 26),
        )
        .map_err(draw_error)?;
    let (plots, legend) = body.split_horizontally(body.dim_in_pixel().0 - legend_width(n));
    draw_legend(&legend, data)?;
    let (top, bottom) = plots.split_vertically(plots.dim_in_pixel().1 / 2);
    let torque_panels = top.split_evenly((1, n));
    let sub = |i: usize| joint_subscript(n, i);
    for (i, panel) in torque_panels.iter().enumerate() {
        draw_time_panel(
            panel,
            &format!("Torque u{}(t)", sub(i)),
            &format!("u{} (N·m)", sub(i)),
            &run_lines(data, |t, k| t.u[k][i]),
            data.t_plot_s,
            Some((0.0, "0")),
        )?;
    }
    draw_time_panel(
        &bottom,
        "Desired energy along the runs: H_d (neural, solid), H_d⁰ (baseline, dashed)",
        "H_d (J)",
        &run_lines(data, |t, k| t.h_d[k]),
        data.t_plot_s,
        None,
    )
}

fn subscript(i: usize) -> String {
    const DIGITS: [char; 10] = ['₀', '₁', '₂', '₃', '₄', '₅', '₆', '₇', '₈', '₉'];
    i.to_string()
        .chars()
        .map(|c| c.to_digit(10).map_or(c, |d| DIGITS[d as usize]))
        .collect()
}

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
