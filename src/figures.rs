//! Headless figures (plotters): the paper's Figures 2–4 for a trained file.

use std::path::{Path, PathBuf};

use crate::model::TrainedModel;

/// Writes PNG and SVG figures into `out_dir`; returns the files written.
pub fn write_figures(_model: &TrainedModel, _out_dir: &Path) -> Result<Vec<PathBuf>, String> {
    Err("figures are not available yet".into())
}
