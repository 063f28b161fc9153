//! UI tests of export and import: a round trip gives identical outputs and
//! a bad file shows an error and leaves the model intact.

use std::path::{Path, PathBuf};
use std::sync::Arc;

mod common;

use common::{harness, steps};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_core::weights;
use nidapbc_explorer::{ExplorerApp, Settings};

/// A dropped file, as the window system hands it over.
#[derive(Debug)]
struct Dropped {
    path: PathBuf,
    bytes: Vec<u8>,
}

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &Path {
        &self.path
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        Ok(self.bytes.clone())
    }
}

fn drop_file(harness: &mut Harness<'_, ExplorerApp>, name: &str, text: &str) {
    harness.input_mut().dropped_files.push(Arc::new(Dropped {
        path: PathBuf::from(name),
        bytes: text.as_bytes().to_vec(),
    }));
    harness.run_steps(2);
}

fn probe_points() -> Vec<f64> {
    vec![0.3, -1.0, 1.5, 0.0, 2.0, 2.5, -0.7, 4.0]
}

fn outputs(app: &ExplorerApp) -> (Vec<f64>, Vec<f64>) {
    let model = app.state.model().expect("model");
    let mut evaluator = model.evaluator();
    let x = probe_points();
    let h_d = evaluator.h_d_values(&x);
    let u: Vec<f64> = x
        .chunks(2)
        .flat_map(|s| evaluator.control(s).as_slice().to_vec())
        .collect();
    (h_d, u)
}

#[test]
fn export_then_import_gives_identical_outputs() {
    let settings = Settings {
        running: true,
        train_budget_ms: 3.0,
        ..Settings::default()
    };
    let mut harness = harness(settings);
    harness.run_steps(15);
    harness.get_by_label("Pause").click();
    harness.run_steps(1);
    // The live check of the paused model arrives (and the layout with it)
    // before the click: on a loaded machine it came between finding the
    // button and clicking it, and the click missed.
    let start = std::time::Instant::now();
    loop {
        harness.run_steps(2);
        let state = &harness.state().state;
        let at_step = state.session.analysis.metrics.as_ref().map(|m| m.at_step);
        if at_step == Some(steps(&harness)) {
            break;
        }
        assert!(
            start.elapsed() < std::time::Duration::from_secs(120),
            "the paused model is checked"
        );
    }
    harness.run_steps(2);
    let before = outputs(harness.state());

    harness.get_by_label("Export weights").click();
    harness.run_steps(3);
    let exported = harness
        .state()
        .state
        .session
        .last_export
        .clone()
        .expect("export produced a document");
    let model = weights::full::from_json(&exported).expect("the export is a valid SPEC §8 file");
    assert_eq!(model.system.name(), "pendulum");
    // The native save dialog opened with a default file name.
    assert!(harness.query_by_label("Save").is_some());

    // Import it back (into a freshly reset app) by dropping the file.
    harness.get_by_label("Reset").click();
    harness.run_steps(1);
    assert_ne!(
        outputs(harness.state()).0,
        before.0,
        "reset changed the model"
    );
    drop_file(&mut harness, "nidapbc-weights.json", &exported);
    let state = &harness.state().state;
    assert!(
        state
            .session
            .notices
            .iter()
            .any(|n| n.text.contains("Imported")),
        "{:?}",
        state.session.notices
    );
    let after = outputs(harness.state());
    for (a, b) in before
        .0
        .iter()
        .zip(&after.0)
        .chain(before.1.iter().zip(&after.1))
    {
        assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
    }
    // Exporting the imported model writes the same weights again.
    harness.get_by_label("Export weights").click();
    harness.run_steps(1);
    let again = harness
        .state()
        .state
        .session
        .last_export
        .clone()
        .expect("export");
    let reimported = weights::full::from_json(&again).expect("valid");
    assert_eq!(
        reimported.theta,
        weights::full::from_json(&exported).expect("valid").theta
    );
}

#[test]
fn a_bad_file_shows_an_error_and_keeps_the_model() {
    let mut harness = harness(Settings {
        running: false,
        ..Settings::default()
    });
    harness.get_by_label("Step").click();
    harness.run_steps(2);
    let before = outputs(harness.state());
    let steps_before = steps(&harness);

    drop_file(&mut harness, "broken.json", "{ this is not json");
    let state = &harness.state().state;
    let last = state.session.notices.last().expect("a message");
    assert!(
        last.text.contains("Could not import broken.json"),
        "{}",
        last.text
    );
    assert!(last.text.contains("not valid JSON"), "{}", last.text);
    assert_eq!(outputs(harness.state()), before, "model intact");
    assert_eq!(steps(&harness), steps_before);
    assert!(harness
        .query_by_label_contains("Could not import broken.json")
        .is_some());

    drop_file(
        &mut harness,
        "other.json",
        r#"{"format": "something-else", "version": 1}"#,
    );
    let last = harness
        .state()
        .state
        .session
        .notices
        .last()
        .expect("a message");
    assert!(
        last.text.contains("not a neural-ida-pbc weights file"),
        "{}",
        last.text
    );
    assert_eq!(outputs(harness.state()), before, "model intact");
}
