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

/// Outlines a plot drawn without its background fill (see
/// `ExplorerApp::ui_root`).
pub fn outline_plot(ui: &Ui, rect: egui::Rect) {
    ui.painter().rect_stroke(
        rect,
        2.0,
        ui.visuals().widgets.noninteractive.bg_stroke,
        egui::StrokeKind::Inside,
    );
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
