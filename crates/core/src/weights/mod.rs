//! The exported weights file, JSON format `neural-ida-pbc` version 1
//! (SPEC §8, docs/METHOD.md §8): plain weights on unscaled states, so any
//! other tool can rebuild `H_d` and `u(x)` from the file alone. One header
//! and training record for every family ([`common`]), one part per family
//! ([`full`]: the paper's plants; [`under`]: the underactuated ones),
//! chosen by `system.name`. Import checks everything and names what is
//! wrong; it never panics.

pub mod common;
pub mod full;
pub mod under;

use crate::family::{AnyModel, Family};

use self::common::{family_of, read_header, WeightsError};

/// Writes a model of either family.
pub fn to_json_any(model: &AnyModel) -> String {
    match model {
        AnyModel::Full(model) => full::to_json(model),
        AnyModel::Under(model) => under::to_json(model),
    }
}

/// Reads a `neural-ida-pbc` v1 document of either family (its
/// `system.name` decides).
pub fn from_json_any(text: &str) -> Result<AnyModel, WeightsError> {
    let (value, name) = read_header(text)?;
    match family_of(&value, &name) {
        Some(Family::Underactuated) => {
            under::from_value(value).map(|m| AnyModel::Under(Box::new(m)))
        }
        Some(Family::FullyActuated) => full::from_value(value).map(|m| AnyModel::Full(Box::new(m))),
        None => Err(WeightsError::UnknownSystem(name)),
    }
}
