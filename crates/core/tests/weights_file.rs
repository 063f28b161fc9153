//! The weights file: exact round trip, independent rebuild from the file
//! alone, and clear errors for malformed, foreign or inconsistent files.

mod common;

use nidapbc_core::nn::kernel::Layer;
use nidapbc_core::plant::System;
use nidapbc_core::weights::common::WeightsError;
use nidapbc_core::weights::full::{from_json, to_json};
use serde_json::Value;

/// `H_a` from the file's layers, evaluated the plain way (as numpy would).
fn h_a_from_file(doc: &Value, x: &[f64]) -> f64 {
    let layers: Vec<Layer> = serde_json::from_value(doc["h_a"]["layers"].clone()).expect("layers");
    let mut a = x.to_vec();
    for (l, layer) in layers.iter().enumerate() {
        let mut z: Vec<f64> = layer
            .weight
            .iter()
            .zip(&layer.bias)
            .map(|(row, b)| row.iter().zip(&a).map(|(w, v)| w * v).sum::<f64>() + b)
            .collect();
        if l + 1 < layers.len() {
            z.iter_mut().for_each(|v| *v = v.tanh());
        }
        a = z;
    }
    a[0]
}

#[test]
fn export_import_reproduces_every_bit_and_every_output() {
    for system in [System::pendulum(), System::double_pendulum()] {
        let model = common::trained_steps(system, 64, 20);
        let text = to_json(&model);
        let imported = from_json(&text).expect("own file imports");
        // Re-export is byte-identical: every f64 survived the round trip.
        assert_eq!(to_json(&imported), text);
        assert_eq!(imported.theta.len(), model.theta.len());

        // Outputs of the imported (plain) model match the trained (scaled)
        // one, and an independent plain evaluation of the file's layers.
        let doc: Value = serde_json::from_str(&text).expect("json");
        let mut original = model.evaluator();
        let mut reloaded = imported.evaluator();
        let d = 2 * model.dof();
        for k in 0..7 {
            let x: Vec<f64> = (0..d)
                .map(|i| 1.0 + 0.3 * k as f64 - 0.2 * i as f64)
                .collect();
            let a = original.h_a_values(&x)[0];
            let b = reloaded.h_a_values(&x)[0];
            let c = h_a_from_file(&doc, &x);
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "{a} vs {b}");
            assert!((b - c).abs() <= 1e-12 * b.abs().max(1.0), "{b} vs {c}");
            let ua = original.control(&x);
            let ub = reloaded.control(&x);
            assert!((&ua - &ub).amax() <= 1e-10 * ua.amax().max(1.0));
        }
        assert_eq!(doc["format"], "neural-ida-pbc");
        assert_eq!(doc["version"], 1);
        assert_eq!(doc["system"]["name"], model.system.name());
        assert_eq!(doc["training"]["steps"], 20);
    }
}

fn expect_error(text: &str, needle: &str) -> WeightsError {
    match from_json(text) {
        Ok(_) => panic!("accepted a bad file (expected an error about '{needle}')"),
        Err(e) => {
            let message = e.to_string();
            assert!(
                message.to_lowercase().contains(&needle.to_lowercase()),
                "error '{message}' does not mention '{needle}'"
            );
            e
        }
    }
}

#[test]
fn bad_files_give_clear_errors() {
    let model = common::trained_steps(System::pendulum(), 64, 3);
    let good = to_json(&model);
    let doc: Value = serde_json::from_str(&good).expect("json");
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut d = doc.clone();
        f(&mut d);
        serde_json::to_string(&d).expect("json")
    };

    expect_error("", "JSON");
    expect_error("this is not json", "JSON");
    expect_error(&good[..good.len() / 2], "JSON");
    expect_error("[1, 2, 3]", "not a neural-ida-pbc");
    expect_error(r#"{"name": "something else"}"#, "no \"format\"");
    expect_error(r#"{"format": "onnx", "version": 1}"#, "format is 'onnx'");
    expect_error(&edit(&|d| d["version"] = 2.into()), "version 2");
    expect_error(
        &edit(&|d| d["system"]["name"] = "cart_pole".into()),
        "cart_pole",
    );
    expect_error(
        &edit(&|d| {
            d["system"]["params"]
                .as_object_mut()
                .expect("obj")
                .remove("l");
        }),
        "system.params.l",
    );
    expect_error(
        &edit(&|d| d["system"]["params"]["m"] = (-1.0).into()),
        "system.params.m",
    );
    // A NaN cannot be written as JSON; an overflowing number is the closest.
    expect_error(&good.replacen("\"c\": 0.4", "\"c\": 1e999", 1), "JSON");
    expect_error(
        &edit(&|d| d["h_a"]["layers"][1]["bias"] = serde_json::json!([0.0])),
        "bias",
    );
    expect_error(
        &edit(&|d| {
            d["h_a"]["layers"][0]["weight"][0] = serde_json::json!([1.0, 2.0, 3.0]);
        }),
        "rows have different lengths",
    );
    expect_error(
        &edit(&|d| {
            let first = d["h_a"]["layers"][0].clone();
            d["h_a"]["layers"] = serde_json::json!([first]);
        }),
        "hidden layer",
    );
    expect_error(&edit(&|d| d["r_a"]["activation"] = "relu".into()), "relu");
    expect_error(
        &edit(&|d| d["design"]["j1"] = serde_json::json!([[-1.0]])),
        "singular",
    );
    expect_error(
        &edit(&|d| d["design"]["j1"] = serde_json::json!([[1.0, 0.0]])),
        "design.j1",
    );
    expect_error(
        &edit(&|d| d["training"]["steps"] = 999.into()),
        "training.steps",
    );
    expect_error(
        &edit(&|d| {
            d.as_object_mut().expect("obj").remove("r_a");
        }),
        "r_a",
    );
    // A double-pendulum network in a pendulum file.
    let double = to_json(&common::trained_steps(System::double_pendulum(), 64, 1));
    let double_doc: Value = serde_json::from_str(&double).expect("json");
    expect_error(&edit(&|d| d["h_a"] = double_doc["h_a"].clone()), "inputs");

    // Extra fields are allowed.
    let extra = edit(&|d| d["comment"] = "made by hand".into());
    assert!(from_json(&extra).is_ok());
}

/// The closed-loop rate `c_cl` is part of the design in the file: it
/// round-trips when set, and a file written before it existed (or with it
/// off) has no such field and loads with the rate off.
#[test]
fn the_rate_round_trips_and_is_off_when_absent() {
    let mut model = common::trained_steps(System::pendulum(), 64, 3);
    assert_eq!(model.design.rate, None);
    let off = to_json(&model);
    let doc: Value = serde_json::from_str(&off).expect("json");
    assert!(doc["design"].get("rate").is_none(), "no field when off");
    assert_eq!(from_json(&off).expect("imports").design.rate, None);

    model.design.rate = Some(0.8);
    let on = to_json(&model);
    let doc: Value = serde_json::from_str(&on).expect("json");
    assert_eq!(doc["design"]["rate"], 0.8);
    let imported = from_json(&on).expect("imports");
    assert_eq!(imported.design.rate, Some(0.8));
    assert_eq!(imported.design, model.design);
    assert_eq!(to_json(&imported), on);

    // Removing the field is the file of an earlier release.
    let mut old = doc.clone();
    old["design"].as_object_mut().expect("obj").remove("rate");
    let old = serde_json::to_string(&old).expect("json");
    assert_eq!(from_json(&old).expect("imports").design.rate, None);

    // A rate that is not positive is refused with a message naming it.
    let mut bad = doc;
    bad["design"]["rate"] = (-1.0).into();
    expect_error(&serde_json::to_string(&bad).expect("json"), "c_cl");
}
