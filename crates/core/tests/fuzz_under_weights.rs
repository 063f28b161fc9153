//! Mutated underactuated weights files (extreme numbers, removed keys,
//! wrong types, truncation) through `weights::from_json_any`: never a
//! panic; whatever is accepted is used (controls, a short closed loop, the
//! matching measure) without one either, and its export reads back to the
//! same file byte for byte. Seeded: the same 5,000 cases every run.

use std::panic::{catch_unwind, AssertUnwindSafe};

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use nidapbc_core::check::under::{matching_on, q_grid, simulate};
use nidapbc_core::closed_loop::Controller;
use nidapbc_core::sim::SimConfig;
use nidapbc_core::under::design::{InertiaDesign, UnderDesign};
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights::under as file;
use nidapbc_core::{family::AnyModel, weights::from_json_any};

/// Mutated files tried.
const CASES: usize = 5_000;

fn exported(plant: UnderPlant, learned: bool) -> String {
    let mut design = UnderDesign::default_for(&plant);
    if learned {
        design.inertia = InertiaDesign::Learned { m_d11_star: 7.0 };
    }
    let mut config = UnderTrainConfig::default_for(&design);
    config.points = 16;
    config.network.hidden = vec![4, 4];
    config.max_iterations = 2;
    let mut trainer = UnderTrainer::new(plant, design, config).expect("valid");
    trainer.run();
    file::to_json(&trainer.model())
}

fn pointers(value: &Value, prefix: &str, out: &mut Vec<String>) {
    out.push(prefix.to_string());
    match value {
        Value::Object(map) => {
            for (key, child) in map {
                pointers(child, &format!("{prefix}/{key}"), out);
            }
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                pointers(child, &format!("{prefix}/{i}"), out);
            }
        }
        _ => {}
    }
}

fn replacement(rng: &mut ChaCha8Rng) -> Value {
    let choices = [
        serde_json::json!(1e308),
        serde_json::json!(-1e308),
        serde_json::json!(0.0),
        serde_json::json!(-1.0),
        serde_json::json!(1e-300),
        serde_json::json!(null),
        serde_json::json!("text"),
        serde_json::json!([]),
        serde_json::json!({}),
        serde_json::json!([[1.0, 2.0], [3.0]]),
        serde_json::json!(u64::MAX),
        serde_json::json!({"kind": "learned", "m_d11_star": 1e308}),
        serde_json::json!({"kind": "constant", "a1": 1.0, "a2": -1e300, "a3": 1e308}),
    ];
    choices[(rng.next_u64() % choices.len() as u64) as usize].clone()
}

/// Uses an accepted model the way the tools do; whether it was accepted.
fn exercise(text: &str) -> bool {
    let Ok(AnyModel::Under(model)) = from_json_any(text) else {
        return false;
    };
    {
        let mut ev = model.evaluator();
        let states = [0.1, -0.2, 0.3, 0.0, 3.0, 10.0, -5.0, 2.0];
        let _: Vec<(f64, f64)> = model.controls(&mut ev, Controller::Neural, &states);
        let _: Vec<(f64, f64)> = model.controls(&mut ev, Controller::Baseline, &states);
        let config = SimConfig {
            t_end_s: 0.2,
            ..SimConfig::default()
        };
        let _: usize = simulate(&model, Controller::Neural, &[states[..4].to_vec()], &config).len();
        let _: f64 = matching_on(&model, &q_grid(&model, 5)).0;
        let again = file::to_json(&model);
        let back = file::from_json(&again).expect("an accepted file's export reads back");
        assert_eq!(
            file::to_json(&back),
            again,
            "the export round-trips byte for byte"
        );
    }
    true
}

#[test]
fn mutated_underactuated_files_never_panic() {
    let originals = [
        exported(UnderPlant::inertia_wheel(), false),
        exported(UnderPlant::ball_beam(), false),
        exported(UnderPlant::ball_beam(), true),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let mut cases = 0;
    let mut accepted = 0;
    while cases < CASES {
        let original = &originals[cases % originals.len()];
        let mut value: Value = serde_json::from_str(original).expect("JSON");
        let mut nodes = Vec::new();
        pointers(&value, "", &mut nodes);
        for _ in 0..1 + rng.next_u64() % 3 {
            let pointer = &nodes[(rng.next_u64() % nodes.len() as u64) as usize];
            if pointer.is_empty() {
                continue;
            }
            let remove = rng.next_u64() % 4 == 0;
            let (parent, key) = pointer.rsplit_once('/').expect("a parent");
            if remove {
                if let Some(Value::Object(map)) = value.pointer_mut(parent) {
                    map.remove(key);
                }
            } else if let Some(node) = value.pointer_mut(pointer) {
                *node = replacement(&mut rng);
            }
        }
        let mut text = value.to_string();
        if rng.next_u64() % 8 == 0 {
            text.truncate((rng.next_u64() % text.len().max(1) as u64) as usize);
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| exercise(&text)));
        assert!(outcome.is_ok(), "a panic on case {cases}: {text}");
        accepted += usize::from(outcome.unwrap_or(false));
        cases += 1;
    }
    // Some mutations leave a usable file (a changed weight, gain or
    // parameter): those were used above.
    assert!(accepted > 10, "{accepted} of {cases} accepted");
    println!("{accepted} of {cases} mutated files accepted and used");
}
