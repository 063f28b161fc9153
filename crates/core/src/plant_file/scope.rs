//! The names a plant file's formulas may use, their compilation with errors
//! that name the key (and the column), and the shape checks of matrices.

use std::fmt;

use nalgebra::DMatrix;

use crate::expr::{Binding, Formula, Program};
use crate::plant_file::description::{Entry, Parameters};

/// A plant file refused: the key (`energy.mass_matrix[0][1]`), the column
/// within that key's formula when the formula is at fault, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlantFileError {
    pub key: String,
    pub column: Option<usize>,
    pub message: String,
}

impl PlantFileError {
    pub(crate) fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            column: None,
            message: message.into(),
        }
    }
}

impl fmt::Display for PlantFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.key.is_empty(), self.column) {
            (true, _) => write!(f, "{}", self.message),
            (false, Some(column)) => write!(f, "{}, column {column}: {}", self.key, self.message),
            (false, None) => write!(f, "{}: {}", self.key, self.message),
        }
    }
}

impl std::error::Error for PlantFileError {}

/// The names a formula may use and what they stand for.
pub(crate) struct Scope<'a> {
    pub(crate) coordinates: &'a [String],
    pub(crate) parameters: &'a Parameters,
}

impl Scope<'_> {
    pub(crate) fn known(&self) -> Vec<&str> {
        self.coordinates
            .iter()
            .map(String::as_str)
            .chain(self.parameters.names())
            .collect()
    }

    pub(crate) fn compile(&self, key: &str, entry: &Entry) -> Result<Program, PlantFileError> {
        let text = entry.text();
        let with_key = |e: crate::expr::ExprError| PlantFileError {
            key: key.to_owned(),
            column: Some(e.column),
            message: e.message,
        };
        let formula = Formula::parse(&text).map_err(with_key)?;
        let bind = |name: &str| {
            if let Some(i) = self.coordinates.iter().position(|c| c == name) {
                Some(Binding::Coordinate(i))
            } else {
                self.parameters.get(name).map(Binding::Value)
            }
        };
        formula.compile(&bind, &self.known()).map_err(with_key)
    }

    /// A formula of the parameters only (a constant), finite.
    pub(crate) fn constant(
        &self,
        key: &str,
        entry: &Entry,
        what: &str,
    ) -> Result<f64, PlantFileError> {
        let program = self.compile(key, entry)?;
        if program.reads_any() {
            let used: Vec<&str> = self
                .coordinates
                .iter()
                .enumerate()
                .filter(|(i, _)| program.reads(*i))
                .map(|(_, c)| c.as_str())
                .collect();
            return Err(PlantFileError::new(
                key,
                format!("{what} must be constant in q (it uses {})", used.join(", ")),
            ));
        }
        let value = program.value(&[]);
        if !value.is_finite() {
            return Err(PlantFileError::new(
                key,
                format!("is {value}, not a finite number"),
            ));
        }
        Ok(value)
    }

    pub(crate) fn constant_matrix(
        &self,
        key: &str,
        rows: &[Vec<Entry>],
        shape: (usize, Option<usize>),
        what: &str,
    ) -> Result<DMatrix<f64>, PlantFileError> {
        let (nrows, ncols) = shape;
        check_rows(key, rows, nrows, ncols)?;
        let ncols = rows.first().map_or(0, Vec::len);
        let mut out = DMatrix::zeros(nrows, ncols);
        for (i, row) in rows.iter().enumerate() {
            for (j, entry) in row.iter().enumerate() {
                out[(i, j)] = self.constant(&format!("{key}[{i}][{j}]"), entry, what)?;
            }
        }
        Ok(out)
    }
}

/// `rows` is `nrows × ncols` (`ncols` free when `None`, but the same for
/// every row and at least 1).
pub(crate) fn check_rows(
    key: &str,
    rows: &[Vec<Entry>],
    nrows: usize,
    ncols: Option<usize>,
) -> Result<(), PlantFileError> {
    let width = rows.first().map_or(0, Vec::len);
    let wanted = ncols.unwrap_or(width.max(1));
    let shape_text = match ncols {
        Some(c) => format!("{nrows}×{c}"),
        None => format!("{nrows} rows of the same length"),
    };
    if rows.len() != nrows || rows.iter().any(|row| row.len() != wanted) || wanted == 0 {
        let got: Vec<String> = rows.iter().map(|r| r.len().to_string()).collect();
        return Err(PlantFileError::new(
            key,
            format!(
                "must be {shape_text} (one row per coordinate), got {} rows of lengths [{}]",
                rows.len(),
                got.join(", ")
            ),
        ));
    }
    Ok(())
}
