//! The design as a shareable URL fragment (`#design=…`): system, design and
//! the training choices that make a run reproducible (points, seed, rate).

use serde::{Deserialize, Serialize};

use nidapbc_core::design::Design;
use nidapbc_core::plant::System;

use super::state::{default_initial_state, Settings};

/// What a shared link carries.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SharedDesign {
    pub system: System,
    pub design: Design,
    pub points: usize,
    pub seed: u64,
    pub learning_rate: f64,
}

const PREFIX: &str = "design=";

impl SharedDesign {
    pub fn from_settings(settings: &Settings) -> Self {
        Self {
            system: settings.system.clone(),
            design: settings.design.clone(),
            points: settings.config.points,
            seed: settings.config.seed,
            learning_rate: settings.config.adam.learning_rate,
        }
    }

    /// Writes these choices into `settings` (other settings unchanged).
    pub fn apply_to(&self, settings: &mut Settings) {
        if self.system.dof() != settings.system.dof() {
            *settings = Settings {
                running: settings.running,
                ..Settings::for_system(self.system.clone())
            };
        }
        settings.system = self.system.clone();
        settings.design = self.design.clone();
        settings.config.points = self.points.clamp(16, 8192);
        settings.config.seed = self.seed;
        settings.config.adam.learning_rate = self.learning_rate;
        settings.initial_state = default_initial_state(&self.design);
    }

    /// The URL fragment, without the leading `#`.
    pub fn to_fragment(&self) -> String {
        let json = serde_json::to_string(self).unwrap_or_default();
        format!("{PREFIX}{}", percent_encode(&json))
    }

    /// Parses a fragment (with or without `#`); `Ok(None)` if it carries no
    /// design, `Err` with a message if it does but is broken.
    pub fn from_fragment(fragment: &str) -> Result<Option<Self>, String> {
        let fragment = fragment.trim_start_matches('#');
        let Some(encoded) = fragment.strip_prefix(PREFIX) else {
            return Ok(None);
        };
        let json =
            percent_decode(encoded).ok_or("the shared link is not valid percent-encoding")?;
        let shared: SharedDesign = serde_json::from_str(&json)
            .map_err(|e| format!("the shared link does not hold a design: {e}"))?;
        if shared.design.dof() != shared.system.dof() {
            return Err("the shared design does not fit its system".into());
        }
        Ok(Some(shared))
    }
}

fn percent_encode(text: &str) -> String {
    let mut out = String::with_capacity(text.len() * 3);
    for byte in text.bytes() {
        if byte.is_ascii_alphanumeric() || b"-_.~".contains(&byte) {
            out.push(byte as char);
        } else {
            out.push_str(&format!("%{byte:02X}"));
        }
    }
    out
}

fn percent_decode(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = text.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragment_round_trips() {
        let mut settings = Settings::for_system(System::double_pendulum());
        settings.design.c = 0.15;
        settings.config.seed = 7;
        let shared = SharedDesign::from_settings(&settings);
        let fragment = shared.to_fragment();
        let back = SharedDesign::from_fragment(&format!("#{fragment}"));
        assert_eq!(back, Ok(Some(shared)));
    }

    #[test]
    fn broken_fragments_are_errors_not_panics() {
        assert_eq!(SharedDesign::from_fragment(""), Ok(None));
        assert!(SharedDesign::from_fragment("design=%7").is_err());
        assert!(SharedDesign::from_fragment("design=%7B%7D").is_err());
    }
}
