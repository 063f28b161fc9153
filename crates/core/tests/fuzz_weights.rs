//! Structure-aware fuzzing of the weights import (issue 16): real exported
//! files of both plants, mutated (extreme values, removed keys, duplicated
//! or truncated arrays, subtrees grafted from the other plant's file,
//! flipped bytes, truncation), go through `weights::from_json`; whatever is
//! accepted is then used (control, a short simulation, a small check).
//! Seeded, the same 10,000 cases every run: it never panics, no import
//! takes over 0.5 s, and an accepted file's export reads back to the same
//! file byte for byte.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use nidapbc_core::check::full::{check, CheckConfig};
use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::limits;
use nidapbc_core::model::simulate_neural;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::sim::SimConfig;
use nidapbc_core::train::config::TrainConfig;
use nidapbc_core::train::trainer::Trainer;
use nidapbc_core::weights::common::WeightsError;
use nidapbc_core::weights::full::{from_json, to_json};

/// Mutated files tried.
const CASES: usize = 10_000;
const SLOWEST_IMPORT: Duration = Duration::from_millis(500);

fn exported(system: System) -> String {
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = 32;
    config.net.hidden = vec![5, 5];
    let mut trainer = Trainer::new(
        ValidDesign::new(system, design).expect("valid design"),
        config,
    );
    trainer.run_steps(3);
    to_json(&trainer.model())
}

fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// Every node of a document, as JSON pointers (RFC 6901), so the mutation
/// can use serde_json's own `pointer`/`pointer_mut`.
fn pointers(value: &Value, prefix: &str, out: &mut Vec<String>) {
    out.push(prefix.to_string());
    match value {
        Value::Object(map) => {
            for (key, child) in map {
                let escaped = key.replace('~', "~0").replace('/', "~1");
                pointers(child, &format!("{prefix}/{escaped}"), out);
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

fn extreme(rng: &mut ChaCha8Rng) -> Value {
    let options: [fn() -> Value; 18] = [
        || Value::from(0),
        || Value::from(-1),
        || Value::from(1e308),
        || Value::from(-1e308),
        || Value::from(5e-324),
        || Value::from(u64::MAX),
        || Value::from(i64::MIN),
        || Value::from(usize::MAX as f64 * 4.0),
        || Value::from("NaN"),
        || Value::from("Infinity"),
        || Value::from("-inf"),
        || Value::from(""),
        || Value::Null,
        || Value::Bool(true),
        || Value::Object(Default::default()),
        || Value::Array(vec![]),
        || Value::Array(vec![Value::from(1e308); 3000]),
        || Value::Array(vec![Value::Array(vec![Value::from(0.5); 40]); 40]),
    ];
    options[below(rng, options.len())]()
}

/// One structure-aware mutation of `doc` (`other`: the other plant's file).
fn mutate(rng: &mut ChaCha8Rng, doc: &mut Value, other: &Value) {
    let mut all = vec![];
    pointers(doc, "", &mut all);
    let path = all[below(rng, all.len())].clone();
    let kind = below(rng, 6);
    let Some(node) = doc.pointer_mut(&path) else {
        return;
    };
    match kind {
        0 | 1 => *node = extreme(rng),
        2 => {
            // Remove a key (of this object, or of the parent's).
            if let Value::Object(map) = node {
                let keys: Vec<String> = map.keys().cloned().collect();
                if !keys.is_empty() {
                    map.remove(&keys[below(rng, keys.len())]);
                }
            } else {
                *node = Value::Null;
            }
        }
        3 => {
            // Duplicate or truncate an array.
            if let Value::Array(items) = node {
                if items.is_empty() || rng.next_u64().is_multiple_of(2) {
                    let copy = items.clone();
                    items.extend(copy);
                    if items.is_empty() {
                        items.push(Value::from(1.0));
                    }
                } else {
                    items.truncate(below(rng, items.len()));
                }
            } else {
                *node = Value::Array(vec![node.clone(), node.clone()]);
            }
        }
        4 => {
            // Graft the other plant's subtree at the same place, if any.
            if let Some(graft) = other.pointer(&path) {
                *node = graft.clone();
            }
        }
        _ => {
            // A number nudged to an edge of its type.
            if let Some(x) = node.as_f64() {
                let edges = [x * 1e300, -x, x + 1.0, x.trunc(), f64::MAX];
                *node = Value::from(edges[below(rng, edges.len())]);
            }
        }
    }
}

/// A text-level mutation: flipped bytes, truncation or inserted junk.
fn mutate_text(rng: &mut ChaCha8Rng, text: &str) -> String {
    let mut bytes = text.as_bytes().to_vec();
    match below(rng, 3) {
        0 => {
            for _ in 0..1 + below(rng, 4) {
                let i = below(rng, bytes.len());
                bytes[i] ^= 1 << below(rng, 8);
            }
        }
        1 => bytes.truncate(below(rng, bytes.len())),
        _ => {
            let i = below(rng, bytes.len());
            let junk: &[&[u8]] = &[b"[", b"]", b"{", b"\"", b"1e999", b"-", b",", b"\\u0000"];
            bytes.splice(i..i, junk[below(rng, junk.len())].iter().copied());
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Uses an accepted model the way the faces do.
fn exercise(model: &TrainedModel) {
    let mut evaluator = model.evaluator();
    let x_star = model.design.x_star();
    let mut x = x_star.clone();
    for v in &mut x {
        *v += 0.1;
    }
    let _: Vec<f64> = evaluator.control(&x).iter().copied().collect();
    let config = SimConfig {
        dt_s: 0.01,
        t_end_s: 0.1,
        ..SimConfig::default()
    };
    let _: usize = simulate_neural(&mut evaluator, &x, &config).t_s.len();
    let n = model.dof();
    let mut check_config = CheckConfig::default_for(n);
    check_config.grid_per_axis = 3;
    check_config.sim.t_end_s = 0.1;
    check_config.initial_offsets.truncate(1);
    let _: bool = check(model, &check_config).passed;
}

#[test]
fn mutated_weights_files_never_panic_and_import_fast() {
    let base = [
        exported(System::pendulum()),
        exported(System::double_pendulum()),
    ];
    let docs: Vec<Value> = base
        .iter()
        .map(|t| serde_json::from_str(t).expect("own export is JSON"))
        .collect();
    for text in &base {
        exercise(&from_json(text).expect("own export imports"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let start = Instant::now();
    let (mut cases, mut accepted) = (0usize, 0usize);
    let mut slowest = Duration::ZERO;
    while cases < CASES {
        let which = below(&mut rng, 2);
        let mut doc = docs[which].clone();
        for _ in 0..1 + below(&mut rng, 3) {
            mutate(&mut rng, &mut doc, &docs[1 - which]);
        }
        let mut text = serde_json::to_string_pretty(&doc).expect("serialises");
        if below(&mut rng, 4) == 0 {
            text = mutate_text(&mut rng, &text);
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let t0 = Instant::now();
            let result = from_json(&text);
            let took = t0.elapsed();
            if let Ok(model) = &result {
                exercise(model);
                let again = to_json(model);
                let back = from_json(&again).expect("an accepted file's export reads back");
                assert_eq!(
                    to_json(&back),
                    again,
                    "the export round-trips byte for byte"
                );
            }
            (result.is_ok(), took)
        }));
        let Ok((ok, took)) = outcome else {
            panic!("case {cases} panicked on this input:\n{text}");
        };
        assert!(
            took < SLOWEST_IMPORT,
            "case {cases}: import took {took:?} on this input:\n{text}"
        );
        slowest = slowest.max(took);
        accepted += usize::from(ok);
        cases += 1;
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "fuzz_weights: {cases} cases in {secs:.2} s ({:.0} cases/s), {accepted} accepted, slowest import {slowest:?}",
        cases as f64 / secs
    );
    assert!(
        accepted > 100,
        "{accepted} of {cases} mutated files were accepted and used"
    );
}

fn expect_invalid(text: &str, field: &str) {
    match from_json(text) {
        Err(WeightsError::Invalid { field: f, message }) => {
            assert!(
                f.starts_with(field),
                "field {f} ({message}), expected {field}"
            );
        }
        other => panic!("expected an invalid {field}, got {other:?}"),
    }
}

#[test]
fn step_counts_that_overflow_name_the_field() {
    let mut doc: Value = serde_json::from_str(&exported(System::pendulum())).expect("json");
    doc["training"]["adam_steps"] = Value::from(200);
    doc["training"]["lbfgs_iterations"] = Value::from(u64::MAX);
    doc["training"]["steps"] = Value::from(200);
    expect_invalid(&doc.to_string(), "training.lbfgs_iterations");
    doc["training"]["lbfgs_iterations"] = Value::from(limits::MAX_STEP_COUNT);
    doc["training"]["adam_steps"] = Value::from(limits::MAX_STEP_COUNT);
    doc["training"]["steps"] = Value::from(limits::MAX_STEP_COUNT * 2);
    expect_invalid(&doc.to_string(), "training.steps");
}

#[test]
fn layers_beyond_the_limits_are_refused_by_name() {
    let mut doc: Value = serde_json::from_str(&exported(System::pendulum())).expect("json");
    // One hidden layer wider than allowed.
    let wide = limits::MAX_HIDDEN_WIDTH + 1;
    let layers = serde_json::json!([
        {"weight": vec![vec![0.1; 2]; wide], "bias": vec![0.0; wide]},
        {"weight": vec![vec![0.1; wide]; 1], "bias": vec![0.0]},
    ]);
    doc["h_a"]["layers"] = layers;
    expect_invalid(&doc.to_string(), "h_a.layers[0]");
    // Deeper than allowed.
    let mut deep = vec![serde_json::json!({"weight": vec![vec![0.1; 2]; 3], "bias": vec![0.0; 3]})];
    for _ in 0..limits::MAX_HIDDEN_DEPTH {
        deep.push(serde_json::json!({"weight": vec![vec![0.1; 3]; 3], "bias": vec![0.0; 3]}));
    }
    deep.push(serde_json::json!({"weight": vec![vec![0.1; 3]; 1], "bias": vec![0.0]}));
    doc["h_a"]["layers"] = Value::Array(deep);
    expect_invalid(&doc.to_string(), "h_a.layers");
}
