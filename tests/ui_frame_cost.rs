//! What one explorer frame asks of the GPU. In software WebGL (headless
//! Chromium) the frame rate follows the pixels blended; the panels and
//! plots used to fill 2.2 Mpx of a 1.3 Mpx screen. Driven through
//! `Context::run_ui`, as eframe drives the app (no test harness frame).

use egui::epaint::Primitive;
use nidapbc_explorer::{ExplorerApp, Settings};

const WIDTH: f32 = 1440.0;
const HEIGHT: f32 = 900.0;

struct FrameCost {
    draw_calls: usize,
    triangles: usize,
    /// Area of the non-transparent triangles, pixels (clipping ignored, so
    /// an upper bound of what is rasterised).
    blended_px: f64,
}

/// The cost of a frame once the landscape map is drawn.
fn frame_cost(settings: Settings) -> FrameCost {
    let ctx = egui::Context::default();
    let mut app = ExplorerApp::from_settings(settings);
    let input = || egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(WIDTH, HEIGHT),
        )),
        ..Default::default()
    };
    let run = |app: &mut ExplorerApp| {
        let mut output = ctx.run_ui(input(), |ui| app.ui_root(ui));
        // No renderer here to upload textures to.
        output.textures_delta.clear();
        output
    };
    for _ in 0..3000 {
        if app.state.session.analysis.map.is_some() {
            break;
        }
        run(&mut app);
    }
    assert!(app.state.session.analysis.map.is_some(), "the map is drawn");
    let output = run(&mut app);
    let primitives = ctx.tessellate(output.shapes, output.pixels_per_point);
    let mut cost = FrameCost {
        draw_calls: 0,
        triangles: 0,
        blended_px: 0.0,
    };
    for primitive in &primitives {
        let Primitive::Mesh(mesh) = &primitive.primitive else {
            continue;
        };
        cost.draw_calls += 1;
        for triangle in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| mesh.vertices[triangle[k] as usize]);
            if [a, b, c].iter().all(|v| v.color.a() == 0) {
                continue;
            }
            let doubled =
                (b.pos - a.pos).x * (c.pos - a.pos).y - (c.pos - a.pos).x * (b.pos - a.pos).y;
            cost.blended_px += f64::from(doubled.abs()) * 0.5;
            cost.triangles += 1;
        }
    }
    cost
}

#[test]
fn a_frame_blends_less_than_half_the_screen() {
    for system in [
        nidapbc_core::plant::System::pendulum(),
        nidapbc_core::plant::System::double_pendulum(),
    ] {
        let settings = Settings {
            running: true,
            train_budget_ms: 2.0,
            ..Settings::for_system(system.clone())
        };
        let cost = frame_cost(settings);
        let screen = f64::from(WIDTH * HEIGHT);
        println!(
            "{}: {} draw calls, {} triangles, {:.2} Mpx blended ({:.2}x the screen)",
            system.name(),
            cost.draw_calls,
            cost.triangles,
            cost.blended_px / 1e6,
            cost.blended_px / screen
        );
        // The frame really draws: panels, plots, text.
        assert!(cost.triangles > 2000, "{} triangles", cost.triangles);
        assert!(
            cost.blended_px < 0.5 * screen,
            "{}: {:.2} Mpx blended on a {:.2} Mpx screen",
            system.name(),
            cost.blended_px / 1e6,
            screen / 1e6
        );
    }
}
