//! UI test of "Export C": in the paper's mode and in the underactuated
//! mode the button gives the model on screen as C99 that compiles with
//! `-std=c99 -Wall -Wextra -Werror` and computes that model's `u(x)`.

mod common;

use std::process::Command;

use common::{harness, paused};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_core::export::{c_harness, CExport};
use nidapbc_core::family::AnyModel;
use nidapbc_explorer::ExplorerApp;

fn c_export_of(harness: &Harness<'_, ExplorerApp>) -> CExport {
    harness
        .state()
        .state
        .session
        .last_c_export
        .clone()
        .expect("Export C produced a controller")
}

/// Compiles the export with the harness and returns `u` at `x`.
fn u_from_c(export: &CExport, name: &str, x: &[f64]) -> Vec<f64> {
    let dir =
        std::env::temp_dir().join(format!("nidapbc-ui-export-c-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(dir.join("controller.c"), &export.source).expect("write");
    std::fs::write(dir.join("controller.h"), &export.header).expect("write");
    std::fs::write(dir.join("harness.c"), c_harness()).expect("write");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let built = Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-I"])
        .arg(&dir)
        .arg(dir.join("harness.c"))
        .arg(dir.join("controller.c"))
        .arg("-o")
        .arg(dir.join("harness"))
        .arg("-lm")
        .output()
        .expect("run the C compiler");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let mut child = Command::new(dir.join("harness"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("harness");
    {
        use std::io::Write;
        let line: Vec<String> = x.iter().map(|v| format!("{v:?}")).collect();
        let mut stdin = child.stdin.take().expect("stdin");
        writeln!(stdin, "{}", line.join(",")).expect("state");
    }
    let output = child.wait_with_output().expect("output");
    std::fs::remove_dir_all(&dir).ok();
    let text = String::from_utf8_lossy(&output.stdout);
    let values: Vec<f64> = text
        .trim()
        .split(',')
        .map(|v| v.parse().expect("a number"))
        .collect();
    assert_eq!(values[0], 0.0, "status 0");
    values[2..].to_vec()
}

fn assert_same_law(harness: &Harness<'_, ExplorerApp>, name: &str, x: &[f64]) {
    let export = c_export_of(harness);
    let model = harness
        .state()
        .state
        .export_model()
        .expect("a model on screen");
    let rust = model.evaluate(x).u;
    let c = u_from_c(&export, name, x);
    assert_eq!(c.len(), rust.len(), "{name}: one value per input");
    for (a, b) in c.iter().zip(rust.iter()) {
        assert!(
            (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
            "{name}: C {a} against Rust {b}"
        );
    }
    assert!(
        export
            .source
            .contains(&format!("#define NIDAPBC_INPUTS {}", rust.len())),
        "{name}"
    );
}

#[test]
fn export_c_gives_the_model_on_screen_in_both_modes() {
    let mut harness = harness(paused());
    harness.run_steps(2);
    harness.get_by_label("Export C").click();
    harness.run_steps(2);
    assert!(
        matches!(harness.state().state.any_model(), Some(AnyModel::Full(_))),
        "the paper's pendulum"
    );
    assert_same_law(&harness, "pendulum", &[1.2, 0.4]);
    // Natively a save dialog asks where to write it (a window shows
    // from its second frame).
    harness.run_steps(2);
    assert!(harness
        .query_by_label("The .c file to write (the .h goes beside it):")
        .is_some());

    harness.get_by_label("Inertia-wheel pendulum").click();
    harness.run_steps(2);
    // Until training ends: a model that still changes could be replaced
    // between the export and the evaluation it is compared with.
    let start = std::time::Instant::now();
    while harness
        .state()
        .state
        .session
        .mode
        .under()
        .is_none_or(|under| under.model.is_none() || !under.is_done())
    {
        harness.run_steps(2);
        assert!(start.elapsed().as_secs() < 180, "the wheel is trained");
    }
    harness.get_by_label("Export C").click();
    harness.run_steps(2);
    assert!(
        matches!(harness.state().state.any_model(), Some(AnyModel::Under(_))),
        "the wheel"
    );
    assert_same_law(&harness, "wheel", &[0.5, -1.0, 0.2, 0.1]);
}

#[test]
fn png_gives_the_map_shown() {
    let mut harness = harness(paused());
    let start = std::time::Instant::now();
    while harness.state().state.session.analysis.map.is_none() {
        harness.run_steps(2);
        assert!(start.elapsed().as_secs() < 60, "a map is computed");
    }
    harness.run_steps(2);
    harness.get_by_label("PNG").click();
    harness.run_steps(3);
    let bytes = harness
        .state()
        .state
        .session
        .last_png
        .clone()
        .expect("PNG produced a picture");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("a valid PNG");
    let mut pixels = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut pixels).expect("decodes");
    assert!(
        info.width >= 512 && info.height >= 512,
        "{}×{}",
        info.width,
        info.height
    );
    // Not one flat colour: the map has a range.
    let first = &pixels[..4];
    assert!(pixels.chunks(4).any(|p| p != first), "the map varies");
    assert!(harness.query_by_label("The PNG file to write:").is_some());
}
