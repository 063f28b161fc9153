//! `nidapbc animate` end to end: the GIF of the closed loop, neural beside
//! baseline, for briefly trained models of both families and every drawing
//! kind. The file is decoded (the `gif` crate) and composited frame by
//! frame: its size, frame count and timing are the ones asked for, and the
//! plants move in both panels. Bad input gives exit status 2 and a message.

mod common;

use std::path::{Path, PathBuf};

use common::{nidapbc, path_str, text};
use nidapbc_core::plant::System;
use nidapbc_core::under::design::UnderDesign;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights;

/// The double pendulum after 200 Adam steps on 64 points: a controller of
/// some kind, not a solved one.
fn double_pendulum_file(dir: &Path) -> PathBuf {
    let model = common::core_common::trained_steps(System::double_pendulum(), 64, 200);
    let path = dir.join("double.json");
    std::fs::write(&path, weights::full::to_json(&model)).expect("write weights");
    path
}

/// The inertia-wheel pendulum after a few Gauss–Newton iterations.
fn wheel_file(dir: &Path) -> PathBuf {
    let plant = UnderPlant::inertia_wheel();
    let design = UnderDesign::default_for(&plant);
    let config = UnderTrainConfig::default_for(&design);
    let mut trainer = UnderTrainer::new(plant, design, config).expect("the default design");
    for _ in 0..5 {
        trainer.step();
    }
    let path = dir.join("wheel.json");
    std::fs::write(&path, weights::under::to_json(&trainer.model())).expect("write weights");
    path
}

/// A decoded GIF: the logical screen and every frame composited onto the
/// canvas as a viewer shows it (palette indices).
struct Decoded {
    width: usize,
    height: usize,
    global_colours: usize,
    canvases: Vec<Vec<u8>>,
    delays_cs: Vec<u16>,
}

fn decode(path: &Path) -> Decoded {
    let bytes = std::fs::read(path).expect("the GIF is there");
    assert_eq!(&bytes[..6], b"GIF89a", "{}: not a GIF89a", path.display());
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let mut decoder = options.read_info(&bytes[..]).expect("a GIF header");
    let (width, height) = (usize::from(decoder.width()), usize::from(decoder.height()));
    let global_colours = decoder.global_palette().map_or(0, |p| p.len() / 3);
    let mut canvas = vec![0u8; width * height];
    let mut canvases = Vec::new();
    let mut delays_cs = Vec::new();
    while let Some(frame) = decoder.read_next_frame().expect("a frame decodes") {
        assert!(
            frame.palette.is_none(),
            "every frame uses the global colour table"
        );
        let (left, top) = (usize::from(frame.left), usize::from(frame.top));
        let frame_width = usize::from(frame.width);
        assert!(
            left + frame_width <= width && top + usize::from(frame.height) <= height,
            "a frame inside the screen"
        );
        for (k, &index) in frame.buffer.iter().enumerate() {
            if Some(index) != frame.transparent {
                canvas[(top + k / frame_width) * width + left + k % frame_width] = index;
            }
        }
        canvases.push(canvas.clone());
        delays_cs.push(frame.delay);
    }
    Decoded {
        width,
        height,
        global_colours,
        canvases,
        delays_cs,
    }
}

impl Decoded {
    /// Pixels of the left (0) or right (1) panel that differ between
    /// frames `a` and `b`, the top and bottom text rows left out.
    fn changed_in_panel(&self, panel: usize, a: usize, b: usize) -> usize {
        let half = self.width / 2;
        let rows = self.height / 8..self.height * 7 / 8;
        let columns = if panel == 0 {
            0..half
        } else {
            half..self.width
        };
        rows.flat_map(|y| columns.clone().map(move |x| y * self.width + x))
            .filter(|&k| self.canvases[a][k] != self.canvases[b][k])
            .count()
    }
}

fn animate_ok(args: &[&str]) -> String {
    let run = nidapbc(&[&["animate"], args].concat());
    let stderr = text(&run.stderr);
    assert!(
        run.status.success(),
        "animate failed: {stderr}{}",
        text(&run.stdout)
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    text(&run.stdout) + &stderr
}

#[test]
fn double_pendulum_at_the_defaults_is_ten_seconds_of_both_controllers_under_5_mb() {
    let dir = common::scratch_dir("animate-double");
    let weights = double_pendulum_file(&dir);
    let out = dir.join("clip.gif");
    let said = animate_ok(&["--weights", path_str(&weights), "--out", path_str(&out)]);
    assert!(said.contains("251 frames, 640 × 320"), "{said}");
    let bytes = std::fs::metadata(&out).expect("the GIF").len();
    assert!(bytes <= 5_000_000, "{bytes} bytes: over 5 MB");
    assert!(said.contains(&format!("{bytes} bytes")), "{said}");
    let gif = decode(&out);
    assert_eq!((gif.width, gif.height), (640, 320), "the default size");
    assert_eq!(gif.global_colours, 16, "one small fixed palette");
    assert_eq!(
        gif.canvases.len(),
        251,
        "round(t_end · fps) + 1 frames at t = 0, 0.04, …, 10 s"
    );
    assert!(
        gif.delays_cs.iter().all(|&d| d == 4),
        "25 fps is 4 hundredths a frame: {:?}",
        &gif.delays_cs[..5]
    );
    // From the check's first state (3π/4, 3π/4) both double pendulums
    // swing: each panel changes within the first 0.2 s and over the run.
    for panel in [0, 1] {
        assert!(
            gif.changed_in_panel(panel, 0, 5) > 100,
            "panel {panel} does not move in the first 0.2 s"
        );
        assert!(
            gif.changed_in_panel(panel, 0, 250) > 100,
            "panel {panel} ends where it started"
        );
    }
}

#[test]
fn inertia_wheel_animates_from_a_chosen_state_at_a_chosen_size_and_rate() {
    let dir = common::scratch_dir("animate-wheel");
    let weights = wheel_file(&dir);
    let out = dir.join("wheel.gif");
    let said = animate_ok(&[
        "--weights",
        path_str(&weights),
        "--out",
        path_str(&out),
        "--x0",
        "[0.6, 0, 0, 0]",
        "--t-end",
        "2",
        "--fps",
        "30",
        "--width",
        "400",
        "--height",
        "240",
        "--torque-limit",
        "5",
    ]);
    assert!(said.contains("from x0 = [0.6, 0.0, 0.0, 0.0]"), "{said}");
    let gif = decode(&out);
    assert_eq!((gif.width, gif.height), (400, 240), "--width, --height");
    assert_eq!(gif.canvases.len(), 61, "2 s at 30 fps: 60 intervals");
    // 30 fps is not whole hundredths: the delays alternate so that the
    // 60 intervals take 2 s.
    let played: u32 = gif.delays_cs[..60].iter().map(|&d| u32::from(d)).sum();
    assert_eq!(played, 200, "the clip plays in real time");
    assert!(
        gif.delays_cs.iter().all(|&d| d == 3 || d == 4),
        "{:?}",
        gif.delays_cs
    );
    for panel in [0, 1] {
        assert!(
            gif.changed_in_panel(panel, 0, 30) > 50,
            "the wheel pendulum in panel {panel} does not move"
        );
    }
}

/// A plant file the test writes: a shipped one with its `[drawing]`
/// replaced.
fn plant_with_drawing(dir: &Path, shipped: &str, drawing: &str) -> PathBuf {
    let source = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../plants")
        .join(format!("{shipped}.toml"));
    let toml = std::fs::read_to_string(&source).expect("a shipped plant");
    let body = toml
        .split("[drawing]")
        .next()
        .expect("text before [drawing]");
    let path = dir.join(format!("{shipped}-{}.toml", drawing.len()));
    std::fs::write(&path, format!("{body}{drawing}")).expect("write plant");
    path
}

#[test]
fn every_drawing_kind_animates_and_a_blow_up_keeps_its_last_frame() {
    let dir = common::scratch_dir("animate-kinds");
    let relative = plant_with_drawing(
        &dir,
        "double_pendulum",
        "[drawing]\nkind = \"relative_chain\"\nlinks = [\"l1\", \"l2\"]\n",
    );
    let bars = plant_with_drawing(&dir, "torsion_pendulum", "");
    let cases: Vec<(&str, Vec<String>)> = vec![
        ("pendulum", vec!["--system".into(), "pendulum".into()]),
        (
            "relative",
            vec!["--plant".into(), relative.display().to_string()],
        ),
        ("bars", vec!["--plant".into(), bars.display().to_string()]),
        ("ball-beam", vec!["--system".into(), "ball-beam".into()]),
        (
            "cart-pole",
            vec![
                "--plant".into(),
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../../plants/cart_pole.toml")
                    .display()
                    .to_string(),
            ],
        ),
    ];
    for (name, plant) in &cases {
        let weights = dir.join(format!("{name}.json"));
        let mut args: Vec<&str> = vec!["train", "--max-steps", "2", "--out", path_str(&weights)];
        args.extend(plant.iter().map(String::as_str));
        if !matches!(*name, "ball-beam" | "cart-pole") {
            args.extend(["--points", "32", "--hidden", "4"]);
        }
        let trained = nidapbc(&args);
        assert!(
            trained.status.success(),
            "{name}: {}",
            text(&trained.stderr)
        );
        let out = dir.join(format!("{name}.gif"));
        animate_ok(&[
            "--weights",
            path_str(&weights),
            "--out",
            path_str(&out),
            "--t-end",
            "1",
            "--fps",
            "10",
            "--width",
            "320",
            "--height",
            "160",
        ]);
        let gif = decode(&out);
        assert_eq!(gif.canvases.len(), 11, "{name}: 1 s at 10 fps");
        assert_eq!((gif.width, gif.height), (320, 160), "{name}");
    }
    // A state far beyond Ω, near the blow-up bound of 10⁶: both runs
    // cross it within the first frames; the GIF still has every frame, frozen at the last finite
    // state, and says when.
    let weights = dir.join("pendulum.json");
    let out = dir.join("blow-up.gif");
    let said = animate_ok(&[
        "--weights",
        path_str(&weights),
        "--out",
        path_str(&out),
        "--x0",
        "[990000, 990000]",
        "--t-end",
        "2",
        "--fps",
        "10",
    ]);
    assert!(said.contains("the neural run blew up at t = "), "{said}");
    assert!(said.contains("the baseline run blew up at t = "), "{said}");
    let gif = decode(&out);
    assert_eq!(gif.canvases.len(), 21, "every frame is written");
    for panel in [0, 1] {
        assert_eq!(
            gif.changed_in_panel(panel, 15, 20),
            0,
            "panel {panel} moves after its run blew up"
        );
    }
}

#[test]
fn bad_input_exits_2_with_a_message_and_writes_no_gif() {
    let dir = common::scratch_dir("animate-bad");
    let weights = double_pendulum_file(&dir);
    let foreign = dir.join("foreign.json");
    std::fs::write(&foreign, r#"{"format": "something-else"}"#).expect("write");
    let out = dir.join("bad.gif");
    let (w, o) = (path_str(&weights), path_str(&out));
    let missing = dir.join("missing.json");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--weights", w, "--x0", "[1, 2, 3]"],
            "--x0: expected 4 entries, got 3",
        ),
        (vec!["--weights", w, "--x0", "[1e999, 0, 0, 0]"], "--x0"),
        (vec!["--weights", w, "--x0", "[NaN, 0, 0, 0]"], "--x0"),
        (vec!["--weights", w, "--fps", "0"], "--fps 0"),
        (vec!["--weights", w, "--t-end", "0"], "--t-end"),
        (vec!["--weights", w, "--t-end", "-3"], "--t-end"),
        (vec!["--weights", w, "--t-end", "1000"], "at most 3000"),
        (vec!["--weights", w, "--width", "4000"], "--width/--height"),
        (vec!["--weights", w, "--height", "10"], "--width/--height"),
        (
            vec!["--weights", w, "--torque-limit", "-1"],
            "--torque-limit",
        ),
        (vec!["--weights", path_str(&missing)], "cannot read"),
        (
            vec!["--weights", path_str(&foreign)],
            "is not a usable weights file",
        ),
    ];
    for (args, message) in cases {
        let run = nidapbc(&[&["animate", "--out", o], args.as_slice()].concat());
        let stderr = text(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote a GIF");
    }
    let nowhere = dir.join("no-such-folder").join("clip.gif");
    let run = nidapbc(&["animate", "--weights", w, "--out", path_str(&nowhere)]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run.stderr));
    assert!(text(&run.stderr).contains("--out"), "{}", text(&run.stderr));
}
