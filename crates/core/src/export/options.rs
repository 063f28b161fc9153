//! What the C export takes and gives: the precision, the caller's
//! options, the two files, the errors.

use thiserror::Error;

/// The arithmetic of the generated code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// `double` throughout: the Rust controller to rounding.
    F64,
    /// `float` inside (for microcontrollers without a double FPU); the
    /// interface stays `double`.
    F32,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}

/// What the caller knows that the model does not.
#[derive(Clone, Debug, PartialEq)]
pub struct CExportOptions {
    pub precision: Precision,
    /// The generator's name and version, for the header comment.
    pub generator: String,
    /// The weights file's bytes (hashed into the header comment).
    pub weights_file: Vec<u8>,
    /// The input limit to apply on the rig (recorded, not applied: `u` is
    /// returned unsaturated, as the check's `u(x)`); `None` takes the plant
    /// file's `[check] input_limit`, if any.
    pub input_limit: Option<f64>,
    /// A measured statement of the f32 code's error, for its header.
    pub f32_error: Option<String>,
}

/// The two files: `controller.h` (the interface) and `controller.c`
/// (which repeats the interface under the same include guard, so it
/// compiles alone).
#[derive(Clone, Debug, PartialEq)]
pub struct CExport {
    pub header: String,
    pub source: String,
}

/// A model the C export cannot write.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ExportError {
    #[error("the C export cannot write the controller of {plant}: {why}")]
    Formulas { plant: String, why: String },
    #[error("the C export needs networks with at least one hidden layer")]
    NoHiddenLayer,
}
