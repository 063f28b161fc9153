//! `nidapbc animate`: the closed loop of a trained file of either family
//! as an animated GIF, neural beside baseline from one initial state,
//! drawn headless (`figures::animation`) and written frame by frame.
//!
//! Frame `j` shows both runs at `t = j / fps`, `j = 0 … round(t_end·fps)`:
//! `round(t_end·fps) + 1` frames. Every frame uses the one fixed global
//! palette of 16 colours, and after the first only the rectangle that
//! changed is stored, its unchanged pixels transparent; that is what keeps
//! a 10 s clip small (docs/MEASUREMENTS.md, "Animation GIFs").

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use nidapbc_core::closed_loop::Controller;
use nidapbc_core::family::AnyModel;
use nidapbc_core::limits;
use nidapbc_core::sim::{SimConfig, SimFailure, Trajectory};

use crate::args::vector_from_text;
use crate::figures::animation::{draw_frame, PanelState, Scene, PALETTE, TRANSPARENT_INDEX};

/// The most frames a GIF gets (2 minutes at 25 fps).
pub const MAX_FRAMES: usize = 3000;
/// The largest frame, px.
pub const MAX_WIDTH: u32 = 1920;
pub const MAX_HEIGHT: u32 = 1080;
/// The smallest frame, px (two panels with their titles).
pub const MIN_WIDTH: u32 = 160;
pub const MIN_HEIGHT: u32 = 100;
/// GIF delays are in hundredths of a second, and browsers slow any delay
/// under 2 of them down to 10: 50 frames a second is the most a GIF plays.
pub const MAX_FPS: u32 = 50;
/// The most pixels drawn over all frames (3000 frames of 640 × 320 are
/// 614 million; 578 frames of 1920 × 1080, 23 s at 25 fps, reach it):
/// bounds the time a run takes, about 12 s in a release build.
pub const MAX_TOTAL_PIXELS: u64 = 1_200_000_000;

/// The flags of `nidapbc animate`.
#[derive(Clone, Debug, PartialEq, clap::Args)]
pub struct AnimateArgs {
    /// The weights file (neural-ida-pbc JSON) to animate.
    #[arg(long)]
    pub weights: PathBuf,
    /// The GIF to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Initial state (q…, p…) as a list, e.g. "[0.5, 0, 0, 0]"; default:
    /// the first of the solved check's initial states.
    #[arg(long, allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// Simulated time, s: frames at t = 0, 1/fps, …, round(t_end · fps)
    /// / fps, at most 3000.
    #[arg(long, allow_negative_numbers = true, default_value_t = 10.0)]
    pub t_end: f64,
    /// Frames per second of simulated time, 1 to 50 (the GIF plays in
    /// real time).
    #[arg(long, default_value_t = 25)]
    pub fps: u32,
    /// Width of the GIF, px, 160 to 1920 (two panels side by side).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Height of the GIF, px, 100 to 1080.
    #[arg(long, default_value_t = 320)]
    pub height: u32,
    /// Symmetric limit on every input, N·m (N for a force), both
    /// controllers (default: none).
    #[arg(long, allow_negative_numbers = true)]
    pub torque_limit: Option<f64>,
}

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimationSummary {
    pub frames: usize,
    pub bytes: u64,
    /// The simulated time the frames span, s (`(frames − 1) / fps`).
    pub t_end_s: f64,
    pub x0: Vec<f64>,
    /// Each controller whose run blew up, and when, s.
    pub blow_ups: Vec<(Controller, f64)>,
}

/// The frames and the integration step they ask for.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Timing {
    /// Frame intervals: `frames − 1`.
    intervals: usize,
    /// RK4 steps per frame interval.
    substeps: usize,
    dt_s: f64,
    fps: u32,
}

impl Timing {
    /// Checks the flags; the step is the check's (0.01 s) or the largest
    /// below it that divides a frame interval.
    fn new(options: &AnimateArgs, check_dt_s: f64) -> Result<Self> {
        let (fps, width, height) = (options.fps, options.width, options.height);
        if !(1..=MAX_FPS).contains(&fps) {
            bail!("--fps {fps}: between 1 and {MAX_FPS} frames a second (a GIF plays no faster)");
        }
        if !(MIN_WIDTH..=MAX_WIDTH).contains(&width) || !(MIN_HEIGHT..=MAX_HEIGHT).contains(&height)
        {
            bail!(
                "--width/--height {width} × {height}: from {MIN_WIDTH} × {MIN_HEIGHT} to {MAX_WIDTH} × {MAX_HEIGHT} pixels"
            );
        }
        let t_end_s = options.t_end;
        if !(t_end_s.is_finite() && t_end_s > 0.0) {
            bail!("--t-end must be a positive number of seconds (got {t_end_s})");
        }
        let intervals = (t_end_s * f64::from(fps)).round();
        if intervals < 1.0 {
            bail!("--t-end {t_end_s}: shorter than one frame at {fps} frames a second");
        }
        if intervals >= MAX_FRAMES as f64 {
            bail!(
                "--t-end {t_end_s} at --fps {fps} makes {} frames; at most {MAX_FRAMES}",
                intervals + 1.0
            );
        }
        let intervals = intervals as usize;
        let pixels = (intervals as u64 + 1) * u64::from(width) * u64::from(height);
        if pixels > MAX_TOTAL_PIXELS {
            bail!(
                "{} frames of {width} × {height} are {pixels} pixels; at most {MAX_TOTAL_PIXELS} (fewer frames, or smaller ones)",
                intervals + 1
            );
        }
        let frame_s = 1.0 / f64::from(fps);
        let substeps = (frame_s / check_dt_s - 1e-9).ceil().max(1.0) as usize;
        let dt_s = frame_s / substeps as f64;
        limits::check_sim(dt_s, intervals as f64 * frame_s)
            .map_err(|e| anyhow::anyhow!("--t-end/--fps: {e}"))?;
        Ok(Self {
            intervals,
            substeps,
            dt_s,
            fps,
        })
    }

    fn frames(&self) -> usize {
        self.intervals + 1
    }

    fn t_end_s(&self) -> f64 {
        self.intervals as f64 / f64::from(self.fps)
    }

    /// Hundredths of a second frame `j` stays: the rounding of the frame
    /// times, so the clip keeps real time on average at any fps.
    fn delay_cs(&self, j: usize) -> u16 {
        let at = |j: usize| (100.0 * j as f64 / f64::from(self.fps)).round();
        (at(j + 1) - at(j)).clamp(1.0, 100.0) as u16
    }
}

/// Simulates both controllers from the chosen state and writes the GIF.
pub fn animate_to_gif(model: &AnyModel, options: &AnimateArgs) -> Result<AnimationSummary> {
    let out = &options.out;
    let d = model.state_dim();
    let check = model.check_sim();
    let timing = Timing::new(options, check.dt_s)?;
    if let Some(limit) = options.torque_limit {
        if limit.is_nan() || limit < 0.0 {
            bail!("--torque-limit must be a non-negative number (got {limit})");
        }
    }
    let x0 = match options.x0.as_deref() {
        Some(text) => vector_from_text(text, d).map_err(|e| anyhow::anyhow!("--x0: {e}"))?,
        None => model
            .initial_states()
            .into_iter()
            .next()
            .unwrap_or_else(|| model.x_star()),
    };
    if x0.iter().any(|v| !v.is_finite()) {
        bail!("--x0: every entry must be a finite number (got {x0:?})");
    }
    let config = SimConfig {
        dt_s: timing.dt_s,
        t_end_s: timing.t_end_s(),
        torque_limit: options.torque_limit,
        record_every: timing.substeps,
    };
    let runs = [Controller::Neural, Controller::Baseline].map(|controller| {
        model
            .simulate(controller, std::slice::from_ref(&x0), &config)
            .into_iter()
            .next()
            .unwrap_or_default()
    });
    let file =
        std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?;
    let mut writer = GifWriter::new(std::io::BufWriter::new(file), options.width, options.height)
        .with_context(|| format!("cannot write {}", out.display()))?;
    let scene = Scene::of(model);
    let size = (options.width, options.height);
    let mut rgb = vec![0u8; 3 * options.width as usize * options.height as usize];
    let n = d / 2;
    for j in 0..timing.frames() {
        let t_s = j as f64 / f64::from(timing.fps);
        let panels = runs.each_ref().map(|run| panel_at(run, j, n));
        draw_frame(&mut rgb, size, &scene, t_s, panels)?;
        writer
            .frame(&rgb, timing.delay_cs(j))
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    writer
        .finish()
        .with_context(|| format!("cannot write {}", out.display()))?;
    let bytes = std::fs::metadata(out)
        .with_context(|| format!("cannot read back {}", out.display()))?
        .len();
    let blow_ups = [Controller::Neural, Controller::Baseline]
        .into_iter()
        .zip(&runs)
        .filter_map(|(controller, run)| {
            run.failure
                .as_ref()
                .map(|SimFailure::BlewUp { t_s }| (controller, *t_s))
        })
        .collect();
    Ok(AnimationSummary {
        frames: timing.frames(),
        bytes,
        t_end_s: timing.t_end_s(),
        x0,
        blow_ups,
    })
}

/// A run at frame `j`: its recorded sample, or after a blow-up its last
/// finite one and when it blew up.
fn panel_at(run: &Trajectory, j: usize, n: usize) -> PanelState<'_> {
    let k = j.min(run.x.len().saturating_sub(1));
    let blew_up_at_s = match run.failure {
        Some(SimFailure::BlewUp { t_s }) if j >= run.x.len() => Some(t_s),
        _ => None,
    };
    PanelState {
        q: run.x.get(k).map(|x| &x[..n.min(x.len())]),
        u: run.u.get(k).map(Vec::as_slice),
        blew_up_at_s,
    }
}

/// RGB to the palette: a table over 5 bits per channel (32 768 entries),
/// each the nearest drawable entry.
struct Quantiser {
    table: Vec<u8>,
}

impl Quantiser {
    fn new() -> Self {
        let nearest = |r: i32, g: i32, b: i32| {
            let mut best = (i32::MAX, 0u8);
            for (i, c) in PALETTE.iter().enumerate() {
                if i == usize::from(TRANSPARENT_INDEX) {
                    continue;
                }
                let (dr, dg, db) = (r - i32::from(c.0), g - i32::from(c.1), b - i32::from(c.2));
                let distance = 3 * dr * dr + 4 * dg * dg + 2 * db * db;
                if distance < best.0 {
                    best = (distance, i as u8);
                }
            }
            best.1
        };
        let centre = |v: usize| (v as i32) * 8 + 4;
        let table = (0..32 * 32 * 32)
            .map(|k| nearest(centre(k >> 10), centre((k >> 5) & 31), centre(k & 31)))
            .collect();
        Self { table }
    }

    fn index(&self, rgb: &[u8]) -> u8 {
        let key = (usize::from(rgb[0] >> 3) << 10)
            | (usize::from(rgb[1] >> 3) << 5)
            | usize::from(rgb[2] >> 3);
        self.table[key]
    }
}

/// The GIF: one global palette, looping; each frame after the first
/// stored as the rectangle that changed, unchanged pixels transparent.
struct GifWriter<W: std::io::Write> {
    encoder: gif::Encoder<W>,
    quantiser: Quantiser,
    width: u16,
    height: u16,
    /// The canvas as shown after the last frame (palette indices).
    shown: Option<Vec<u8>>,
}

impl<W: std::io::Write> GifWriter<W> {
    fn new(w: W, width: u32, height: u32) -> Result<Self> {
        let palette: Vec<u8> = PALETTE.iter().flat_map(|c| [c.0, c.1, c.2]).collect();
        // Timing::new bounds the size far below u16::MAX.
        let (width, height) = (u16::try_from(width)?, u16::try_from(height)?);
        let mut encoder = gif::Encoder::new(w, width, height, &palette)?;
        encoder.set_repeat(gif::Repeat::Infinite)?;
        Ok(Self {
            encoder,
            quantiser: Quantiser::new(),
            width,
            height,
            shown: None,
        })
    }

    fn frame(&mut self, rgb: &[u8], delay_cs: u16) -> Result<()> {
        let indices: Vec<u8> = rgb
            .chunks_exact(3)
            .map(|p| self.quantiser.index(p))
            .collect();
        let mut frame = match &self.shown {
            None => gif::Frame::from_indexed_pixels(self.width, self.height, indices.clone(), None),
            Some(shown) => self.changed_rectangle(shown, &indices),
        };
        frame.delay = delay_cs;
        frame.dispose = gif::DisposalMethod::Keep;
        self.encoder.write_frame(&frame)?;
        self.shown = Some(indices);
        Ok(())
    }

    /// The smallest rectangle holding every changed pixel (one transparent
    /// pixel if none changed), unchanged pixels in it transparent.
    fn changed_rectangle(&self, shown: &[u8], indices: &[u8]) -> gif::Frame<'static> {
        let w = usize::from(self.width);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (k, (a, b)) in shown.iter().zip(indices).enumerate() {
            if a != b {
                let (x, y) = (k % w, k / w);
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if x0 == usize::MAX {
            return gif::Frame::from_indexed_pixels(
                1,
                1,
                vec![TRANSPARENT_INDEX],
                Some(TRANSPARENT_INDEX),
            );
        }
        let mut pixels = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
        for y in y0..=y1 {
            let row = y * w;
            pixels.extend((x0..=x1).map(|x| {
                let k = row + x;
                if shown[k] == indices[k] {
                    TRANSPARENT_INDEX
                } else {
                    indices[k]
                }
            }));
        }
        // Inside the canvas, whose sides Timing::new bounds below u16::MAX.
        let side = |v: usize| u16::try_from(v).unwrap_or(u16::MAX);
        let mut frame = gif::Frame::from_indexed_pixels(
            side(x1 - x0 + 1),
            side(y1 - y0 + 1),
            pixels,
            Some(TRANSPARENT_INDEX),
        );
        frame.left = side(x0);
        frame.top = side(y0);
        frame
    }

    fn finish(self) -> Result<()> {
        let mut inner = self.encoder.into_inner()?;
        std::io::Write::flush(&mut inner)?;
        Ok(())
    }
}
