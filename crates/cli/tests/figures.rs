//! `nidapbc figures`: every figure is written as a non-trivial PNG and SVG,
//! the PNGs are well-formed with the expected size, and an unwritable
//! output directory is an error, not a panic.

mod common;

use common::png_dimensions;
use nidapbc::figures::write_figures;
use nidapbc_core::plant::System;

#[test]
fn figures_are_written_as_png_and_svg() {
    let model = common::core_common::trained_steps(System::pendulum(), 64, 30);
    let dir = common::scratch_dir("figures");
    let written = write_figures(&model, &dir).expect("figures written");
    let names: Vec<String> = written
        .iter()
        .map(|p| {
            p.file_name()
                .expect("a file name")
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    for stem in ["energy_maps", "trajectories", "control_energy"] {
        for ext in ["png", "svg"] {
            let name = format!("{stem}.{ext}");
            assert!(names.contains(&name), "{name} missing from {names:?}");
        }
    }
    for path in &written {
        let len = std::fs::metadata(path).expect("file exists").len();
        assert!(len > 20_000, "{} is only {len} bytes", path.display());
        match path.extension().and_then(|e| e.to_str()) {
            Some("png") => {
                let (w, h) = png_dimensions(path);
                let expected = if path.file_stem().expect("a file stem") == "energy_maps" {
                    (1500, 640)
                } else {
                    (1300, 820)
                };
                assert_eq!((w, h), expected, "{}", path.display());
            }
            Some("svg") => {
                let text = std::fs::read_to_string(path).expect("SVG is text");
                assert!(text.trim_start().starts_with("<svg"));
                assert!(text.trim_end().ends_with("</svg>"));
                // Axis labels with units are real text.
                assert!(text.contains("t (s)") || text.contains("q (rad)"));
            }
            other => panic!("unexpected file type {other:?}"),
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unwritable_directory_is_an_error() {
    let model = common::core_common::trained_steps(System::pendulum(), 64, 30);
    let dir = common::scratch_dir("blocked");
    // A directory cannot be made under a regular file (even as root).
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, b"not a directory").expect("blocker written");
    let below = blocker.join("figures");
    let err = write_figures(&model, &below)
        .expect_err("must fail")
        .to_string();
    assert!(err.contains("cannot create"), "unhelpful message: {err}");
    assert!(
        err.contains(&below.display().to_string()),
        "the message does not name the directory: {err}"
    );
    // A file where the directory should be: named, and left as it was.
    let err = write_figures(&model, &blocker)
        .expect_err("must fail")
        .to_string();
    assert!(
        err.contains(&blocker.display().to_string()),
        "the message does not name the path: {err}"
    );
    assert_eq!(
        std::fs::read(&blocker).expect("still there"),
        b"not a directory",
        "the file in the way was changed"
    );
    let entries: Vec<_> = std::fs::read_dir(&dir)
        .expect("scratch dir")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(
        entries.len(),
        1,
        "figures were written somewhere: {entries:?}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
