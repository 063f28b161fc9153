//! Small drawing helpers every panel uses.

use egui::Ui;

/// Text for the default egui fonts, which lack some mathematical signs
/// that the core's messages use.
pub fn plain(text: &str) -> String {
    text.replace("⁻¹", "^-1")
        .replace('∇', "grad ")
        .replace('⪰', ">=")
        .replace('‖', "|")
        .replace('⚠', "!")
        .replace('≈', "~")
}

/// Outlines a plot drawn without its background fill (see [`unfilled`]).
pub fn outline_plot(ui: &Ui, rect: egui::Rect) {
    ui.painter().rect_stroke(
        rect,
        2.0,
        ui.visuals().widgets.noninteractive.bg_stroke,
        egui::StrokeKind::Inside,
    );
}

/// A panel frame without its fill: the window is cleared to the panel
/// colour (`clear_color`). In software WebGL the frame rate follows the
/// pixels blended, and the fills were half of them.
pub fn unfilled(frame: egui::Frame) -> egui::Frame {
    frame.fill(egui::Color32::TRANSPARENT)
}

/// Draws `add` in a child of `ui` confined (and clipped) to `rect`: one
/// cell of a panel grid.
pub fn in_cell(ui: &mut Ui, rect: egui::Rect, id: &str, add: impl FnOnce(&mut Ui)) {
    let mut child_ui = ui.new_child(
        egui::UiBuilder::new()
            .max_rect(rect)
            .id_salt(id)
            .layout(egui::Layout::top_down(egui::Align::Min)),
    );
    child_ui.set_clip_rect(rect);
    add(&mut child_ui);
}

/// The stage of two animations side by side: the rest of `cell` below the
/// cursor (at least 120 points square), taking clicks and drags, outlined
/// (not filled, see [`unfilled`]); returns its response, its painter and
/// its left and right halves.
pub fn two_stage(
    ui: &mut Ui,
    cell: egui::Rect,
) -> (egui::Response, egui::Painter, [egui::Rect; 2]) {
    use egui::{Pos2, Rect, Vec2};
    let rect = Rect::from_min_max(ui.cursor().min, cell.max);
    let rect = Rect::from_min_size(rect.min, rect.size().max(Vec2::splat(120.0)));
    let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_stroke(
        rect,
        4.0,
        ui.visuals().widgets.noninteractive.bg_stroke,
        egui::StrokeKind::Inside,
    );
    let halves = [
        Rect::from_min_max(rect.min, Pos2::new(rect.center().x, rect.max.y)),
        Rect::from_min_max(Pos2::new(rect.center().x, rect.min.y), rect.max),
    ];
    (response, painter, halves)
}

/// For each character of `texts` (but spaces), the default fonts of
/// `family` that have a glyph for it, in the family's order: empty if none
/// can draw it (tests of the texts the panels show).
#[cfg(test)]
pub(crate) fn fonts_of_characters(
    texts: &[&str],
    family: &egui::FontFamily,
) -> std::collections::BTreeMap<char, Vec<String>> {
    let ctx = egui::Context::default();
    // The fonts load in the first pass; nothing renders its textures.
    ctx.run_ui(egui::RawInput::default(), |_| {})
        .textures_delta
        .clear();
    ctx.fonts_mut(|fonts| {
        let known = fonts.characters(family);
        texts
            .iter()
            .flat_map(|text| text.chars())
            .filter(|c| !c.is_whitespace())
            .map(|c| (c, known.get(&c).cloned().unwrap_or_default()))
            .collect()
    })
}

/// The characters of `texts` no default font of `font`'s family can draw.
#[cfg(test)]
pub(crate) fn missing_glyphs(texts: &[&str], font: &egui::FontId) -> Vec<char> {
    fonts_of_characters(texts, &font.family)
        .into_iter()
        .filter(|(_, fonts)| fonts.is_empty())
        .map(|(c, _)| c)
        .collect()
}

/// Frames per second of a recording.
#[cfg(target_arch = "wasm32")]
const RECORD_FPS: f64 = 30.0;

/// "Record" beside an animation (in the browser): a WebM of `stage`, the
/// animation's rectangle, until "Stop recording", at most 60 s (then it
/// stops by itself; about 19 MB at most). Returns an error to show.
/// Natively there is no button (`nidapbc animate` writes a GIF).
pub fn record_button_ui(ui: &mut Ui, stage: Option<egui::Rect>) -> Option<String> {
    #[cfg(target_arch = "wasm32")]
    {
        if let Some(seconds) = crate::web_record::recording_seconds() {
            let stop = ui
                .button(format!("Stop recording ({seconds:.0} s)"))
                .on_hover_text("Stops and downloads the WebM (nidapbc-closed-loop.webm)")
                .clicked();
            return stop
                .then(crate::web_record::record_stop)
                .and_then(Result::err);
        }
        let clicked = ui
            .button("Record")
            .on_hover_text(
                "Records the animation as a WebM video until you stop it (at most 60 s, 2.5 Mbit/s: about 19 MB at most), then downloads it",
            )
            .clicked();
        if !clicked {
            return None;
        }
        let Some(rect) = stage else {
            return Some("Nothing to record yet".into());
        };
        let ppp = f64::from(ui.ctx().pixels_per_point());
        let pixels = [
            f64::from(rect.min.x) * ppp,
            f64::from(rect.min.y) * ppp,
            f64::from(rect.width()) * ppp,
            f64::from(rect.height()) * ppp,
        ];
        crate::web_record::record_start(pixels, RECORD_FPS)
            .err()
            .map(|e| format!("Could not record: {e}"))
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        let _: (&mut Ui, Option<egui::Rect>) = (ui, stage);
        None
    }
}
