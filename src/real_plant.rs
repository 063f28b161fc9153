//! The real plant the closed loop runs on when asked (issue 26): the
//! model's plant with every physical parameter drawn within ±δ, seen
//! through a digital controller (sample rate, encoders, a one-sample
//! delay). Both controllers keep the nominal model; only the plant they
//! drive is real (docs/METHOD.md §12).

use serde::{Deserialize, Serialize};

use nidapbc_core::plant::System;
use nidapbc_core::robust::config::{Digital, RobustConfig};
use nidapbc_core::robust::digital::LoopSetup;
use nidapbc_core::robust::real_plant::{draw_directions, NominalPlant, RealPlant};
use nidapbc_session::robustness::{RobustnessRequest, ROBUSTNESS_DRAWS};

/// The largest mismatch the slider offers.
pub const MAX_DELTA: f64 = 0.5;
/// The sample rates offered, Hz.
pub const RATE_HZ: std::ops::RangeInclusive<f64> = 10.0..=2000.0;

/// What the user chose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RealPlantSettings {
    /// Every parameter times `1 + δ ξ`, `ξ` in [−1, 1] by the draw.
    pub delta: f64,
    /// Which draw: the seed of the parameters' directions `ξ`.
    pub draw: u64,
    pub digital: Digital,
}

impl Default for RealPlantSettings {
    /// ±5 %, the first draw, 200 Hz, 4096 counts per revolution, no delay.
    fn default() -> Self {
        Self {
            delta: 0.05,
            draw: 1,
            digital: Digital::default(),
        }
    }
}

impl RealPlantSettings {
    /// The robustness sweep of these settings' loop (its draws are the
    /// sweep's own, seeded apart from the animation's draw).
    pub fn robustness_request(&self, torque_limit: Option<f64>) -> RobustnessRequest {
        RobustnessRequest {
            digital: self.digital.clone(),
            torque_limit,
            draws: ROBUSTNESS_DRAWS,
            seed: 1,
        }
    }
}

/// The keys of [`real_plant_from_json`].
const KEYS: &str = "delta, draw, rate_hz, encoder_cpr, delay";

/// A real plant from a script's JSON (`set_real_plant`): `null` (or an
/// empty text) for none, or an object of some of the keys `delta` (0 …
/// 0.5), `draw` (a whole number), `rate_hz` (10 … 2000), `encoder_cpr` (a
/// count, or `null`: exact angles) and `delay` (a boolean); the keys left
/// out keep `current`'s values (the defaults if there is none).
pub fn real_plant_from_json(
    current: Option<&RealPlantSettings>,
    json: &str,
) -> Result<Option<RealPlantSettings>, String> {
    if json.trim().is_empty() {
        return Ok(None);
    }
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| format!("not JSON: {e}"))?;
    if value.is_null() {
        return Ok(None);
    }
    let object = value
        .as_object()
        .ok_or_else(|| format!("a real plant is an object of {KEYS}, or null"))?;
    let mut real = current.cloned().unwrap_or_default();
    for (key, value) in object {
        let number = || {
            value
                .as_f64()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{key}: a number, not {value}"))
        };
        match key.as_str() {
            "delta" => {
                let delta = number()?;
                if !(0.0..=MAX_DELTA).contains(&delta) {
                    return Err(format!("delta: {delta} is not in [0, {MAX_DELTA}]"));
                }
                real.delta = delta;
            }
            "draw" => {
                real.draw = value
                    .as_u64()
                    .ok_or_else(|| format!("draw: a whole number, not {value}"))?;
            }
            "rate_hz" => {
                let rate = number()?;
                if !RATE_HZ.contains(&rate) {
                    return Err(format!(
                        "rate_hz: {rate} is not in [{}, {}]",
                        RATE_HZ.start(),
                        RATE_HZ.end()
                    ));
                }
                real.digital.rate_hz = rate;
            }
            "encoder_cpr" => {
                real.digital.encoder_cpr = match value {
                    serde_json::Value::Null => None,
                    _ => Some(
                        value
                            .as_u64()
                            .and_then(|c| u32::try_from(c).ok())
                            .filter(|c| *c > 0)
                            .ok_or_else(|| {
                                format!("encoder_cpr: a positive count or null, not {value}")
                            })?,
                    ),
                };
            }
            "delay" => {
                real.digital.delay = value
                    .as_bool()
                    .ok_or_else(|| format!("delay: true or false, not {value}"))?;
            }
            other => return Err(format!("'{other}' is not a real-plant key ({KEYS})")),
        }
    }
    Ok(Some(real))
}

/// The animation's real plant and loop, made for one system.
#[derive(Clone, Debug)]
pub struct RealLoop {
    /// The system it was made for (the nominal model).
    pub nominal: System,
    pub plant: RealPlant,
    pub setup: LoopSetup,
    /// Each parameter's factor, real over nominal.
    pub factors: Vec<(String, f64)>,
}

impl RealLoop {
    /// The real plant of `settings` for `system` at `q_star`, with the
    /// actuator's `torque_limit`; why not, in words.
    pub fn new(
        system: &System,
        q_star: &[f64],
        settings: &RealPlantSettings,
        torque_limit: Option<f64>,
    ) -> Result<Self, String> {
        let nominal = NominalPlant::Full(system);
        let mut config = RobustConfig::new(20.0, 0.01);
        config.digital = settings.digital.clone();
        config.mismatch.delta = settings.delta;
        config.mismatch.torque_limit = torque_limit;
        config.validate().map_err(|e| e.to_string())?;
        let params = nominal.params();
        let directions = draw_directions(settings.draw, 1, params.len())
            .pop()
            .unwrap_or_default();
        let factors: Vec<f64> = directions
            .iter()
            .map(|xi| 1.0 + settings.delta * xi)
            .collect();
        let plant = nominal
            .perturbed(&factors, None)
            .map_err(|e| e.to_string())?;
        Ok(Self {
            nominal: system.clone(),
            setup: LoopSetup::of(nominal, &config, q_star),
            factors: params
                .into_iter()
                .zip(factors)
                .map(|((name, _), factor)| (name, factor))
                .collect(),
            plant,
        })
    }

    /// "m × 1.031, l × 0.962, …".
    pub fn describe_factors(&self) -> String {
        self.factors
            .iter()
            .map(|(name, factor)| format!("{name} × {factor:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scripts_real_plant_keeps_what_it_leaves_out_and_names_what_it_refuses() {
        let real = real_plant_from_json(None, r#"{"delta": 0.1, "encoder_cpr": null}"#)
            .expect("valid")
            .expect("a real plant");
        assert_eq!(real.delta, 0.1);
        assert_eq!(real.digital.encoder_cpr, None);
        assert_eq!(
            real.digital.rate_hz,
            Digital::default().rate_hz,
            "the default rate"
        );
        let slower = real_plant_from_json(Some(&real), r#"{"rate_hz": 50, "delay": true}"#)
            .expect("valid")
            .expect("a real plant");
        assert_eq!(
            (slower.delta, slower.digital.rate_hz, slower.digital.delay),
            (0.1, 50.0, true)
        );
        assert_eq!(real_plant_from_json(Some(&real), "null"), Ok(None));
        assert_eq!(real_plant_from_json(Some(&real), ""), Ok(None));
        for (json, named) in [
            (r#"{"delta": 0.7}"#, "delta"),
            (r#"{"delta": "big"}"#, "delta"),
            (r#"{"rate_hz": 0}"#, "rate_hz"),
            (r#"{"encoder_cpr": -3}"#, "encoder_cpr"),
            (r#"{"delay": 1}"#, "delay"),
            (r#"{"draw": 1.5}"#, "draw"),
            (r#"{"mass": 2}"#, "'mass'"),
            ("[1, 2]", "object"),
            ("{", "not JSON"),
        ] {
            let error = real_plant_from_json(None, json).expect_err(json);
            assert!(error.contains(named), "{json}: {error}");
        }
    }

    #[test]
    fn the_real_loop_scales_every_parameter_within_delta() {
        let system = System::pendulum();
        let settings = RealPlantSettings {
            delta: 0.2,
            ..RealPlantSettings::default()
        };
        let real = RealLoop::new(&system, &[std::f64::consts::FRAC_PI_2], &settings, None)
            .expect("a real plant");
        assert_eq!(real.factors.len(), system.params().len());
        assert!(real
            .factors
            .iter()
            .all(|(_, f)| (f - 1.0).abs() <= 0.2 + 1e-12));
        assert!(
            real.factors.iter().any(|(_, f)| (f - 1.0).abs() > 1e-3),
            "a mismatch"
        );
        let again = RealLoop::new(&system, &[std::f64::consts::FRAC_PI_2], &settings, None)
            .expect("a real plant");
        assert_eq!(real.factors, again.factors, "the same draw");
        let next = RealPlantSettings {
            draw: settings.draw + 1,
            ..settings.clone()
        };
        let other = RealLoop::new(&system, &[std::f64::consts::FRAC_PI_2], &next, None)
            .expect("a real plant");
        assert_ne!(real.factors, other.factors, "another draw");
    }
}
