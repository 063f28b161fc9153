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

mod data;
mod energy_maps;
mod time_plots;

pub mod animation;
pub mod basin;
pub mod plot;
pub mod robust;
pub mod under;

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use nidapbc_core::model::TrainedModel;

use data::{FigureData, MapResolution};
use energy_maps::draw_energy_maps;
use plot::{draw_error, ensure_font, FigureError};
use time_plots::{draw_control_energy, draw_trajectories};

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

#[derive(Clone, Copy)]
enum Figure {
    EnergyMaps,
    Trajectories,
    ControlEnergy,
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
