//! Files and sharing: export the weights (a download in the browser, a save
//! dialog natively), import them (file picker, drag and drop), and the
//! design as a link. A bad file leaves the current model as it was.

use egui::{Context, Ui};

use super::inbox::IncomingFile;
use super::notices::Level;
use super::share::SharedDesign;
use super::state::ExplorerState;

/// Default file name of an export.
pub const EXPORT_FILE_NAME: &str = "nidapbc-weights.json";
/// Default file names of the C controller.
pub const EXPORT_C_FILE_NAME: &str = "nidapbc_controller.c";
pub const EXPORT_H_FILE_NAME: &str = "nidapbc_controller.h";

pub fn files_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("Files");
    ui.horizontal_wrapped(|ui| {
        export_buttons_ui(ui, state);
        if ui
            .button("Import weights…")
            .on_hover_text(
                "Loads a weights file: its system, design and weights replace the current ones. A bad file is refused with a message and the current model kept",
            )
            .clicked()
        {
            open_picker(state);
        }
        if ui
            .button("Share link")
            .on_hover_text(
                "Copies a link to this design (system, design, points, seed, learning rate): opening it trains the same run",
            )
            .clicked()
        {
            share(ui.ctx(), state);
        }
    });
    ui.small("Or drop a weights file (.json) anywhere on the window.");
}

fn export(state: &mut ExplorerState) {
    let Some(text) = state.export_weights() else {
        state.notice(Level::Error, "Nothing to export: no model yet".into());
        return;
    };
    #[cfg(target_arch = "wasm32")]
    match super::web::download(EXPORT_FILE_NAME, &text) {
        Ok(()) => state.notice(Level::Info, format!("Downloaded {EXPORT_FILE_NAME}")),
        Err(e) => state.notice(Level::Error, format!("Download failed: {e}")),
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        let _: &str = &text;
        state.set_save_dialog(Some(EXPORT_FILE_NAME.to_string()));
    }
}

/// "Export weights" and "Export C" for the model on screen (either mode).
pub fn export_buttons_ui(ui: &mut Ui, state: &mut ExplorerState) {
    if ui
        .button("Export weights")
        .on_hover_text(
            "Saves the trained networks (H_a and R2, or V_d and the shape network) with the plant and the design as a JSON file (the weights file of the README), which nidapbc and Python can load",
        )
        .clicked()
    {
        export(state);
    }
    export_c_button_ui(ui, state);
}

/// "Export C": the model on screen as a C99 controller for a
/// microcontroller (both plant families).
fn export_c_button_ui(ui: &mut Ui, state: &mut ExplorerState) {
    if ui
        .button("Export C")
        .on_hover_text(
            "The controller as self-contained C99 for a microcontroller: nidapbc_control(x, u), nidapbc_desired_energy(x) and nidapbc_momenta(q, q_dot, p); <math.h> only, no allocation. Downloads the .c (which carries its interface) and the .h",
        )
        .clicked()
    {
        export_c(state);
    }
}

fn export_c(state: &mut ExplorerState) {
    let export = match state.export_c() {
        Ok(export) => export,
        Err(e) => {
            state.notice(Level::Error, e);
            return;
        }
    };
    #[cfg(target_arch = "wasm32")]
    {
        let downloads = super::web::download_as(EXPORT_C_FILE_NAME, &export.source, "text/x-csrc")
            .and_then(|()| {
                super::web::download_as(EXPORT_H_FILE_NAME, &export.header, "text/x-chdr")
            });
        match downloads {
            Ok(()) => state.notice(
                Level::Info,
                format!("Downloaded {EXPORT_C_FILE_NAME} and {EXPORT_H_FILE_NAME}"),
            ),
            Err(e) => state.notice(Level::Error, format!("Download failed: {e}")),
        }
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        let _: &nidapbc_core::export::CExport = &export;
        state.session.dialogs.save_c_path = Some(EXPORT_C_FILE_NAME.to_string());
    }
}

/// Default file name of a map picture.
pub const MAP_PNG_FILE_NAME: &str = "nidapbc-map.png";

/// "PNG" on a map: the picture as a download (browser) or into a file
/// named in a dialog (natively).
pub fn save_png(state: &mut ExplorerState, image: &egui::ColorImage) {
    let bytes = match super::image_export::png_bytes(image, 512) {
        Ok(bytes) => bytes,
        Err(e) => {
            state.notice(Level::Error, format!("Could not make the PNG: {e}"));
            return;
        }
    };
    state.session.last_png = Some(bytes.clone());
    #[cfg(target_arch = "wasm32")]
    match super::web::download_bytes(MAP_PNG_FILE_NAME, &bytes, "image/png") {
        Ok(()) => state.notice(Level::Info, format!("Downloaded {MAP_PNG_FILE_NAME}")),
        Err(e) => state.notice(Level::Error, format!("Download failed: {e}")),
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        let _: &[u8] = &bytes;
        state.session.dialogs.save_png_path = Some(MAP_PNG_FILE_NAME.to_string());
    }
}

/// Writes the last C export to `path` and its header beside it.
#[cfg(not(target_arch = "wasm32"))]
fn save_c(state: &mut ExplorerState, path: &str) {
    let Some(export) = state.session.last_c_export.clone() else {
        return;
    };
    let source = std::path::Path::new(path);
    let header = source.with_extension("h");
    if header == source {
        state.notice(
            Level::Error,
            format!("{path}: name the .c file (the header goes beside it as .h)"),
        );
        return;
    }
    match std::fs::write(source, &export.source)
        .and_then(|()| std::fs::write(&header, &export.header))
    {
        Ok(()) => state.notice(
            Level::Info,
            format!("Saved {path} and {}", header.display()),
        ),
        Err(e) => state.notice(Level::Error, format!("Could not write {path}: {e}")),
    }
}

/// Asks for a file (the browser's picker, a path natively): weights or a
/// plant file, which arrive through the inbox.
pub(crate) fn open_picker(state: &mut ExplorerState) {
    #[cfg(target_arch = "wasm32")]
    if let Err(e) = super::web::pick_file(state.session.inbox.clone()) {
        state.notice(Level::Error, format!("Could not open the file picker: {e}"));
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        state.set_import_dialog(Some(String::new()));
    }
}

fn share(ctx: &Context, state: &mut ExplorerState) {
    let fragment = SharedDesign::from_settings(&state.settings).to_fragment();
    copy_link(ctx, state, &fragment, "this design");
}

/// Puts `#fragment` in the address bar (in the browser) and the link on
/// the clipboard, and says so: "Link to {what} copied …".
pub fn copy_link(ctx: &Context, state: &mut ExplorerState, fragment: &str, what: &str) {
    #[cfg(target_arch = "wasm32")]
    let link = super::web::set_fragment(fragment).unwrap_or_else(|_| format!("#{fragment}"));
    #[cfg(not(target_arch = "wasm32"))]
    let link = format!("#{fragment}");
    ctx.copy_text(link);
    state.notice(
        Level::Info,
        format!("Link to {what} copied to the clipboard (and set in the address bar)"),
    );
}

/// A small window with a path field and one button; returns (still open,
/// button clicked).
fn path_dialog_ui(
    ctx: &Context,
    title: &str,
    label: &str,
    button: &str,
    path: &mut String,
) -> (bool, bool) {
    let mut open = true;
    let mut done = false;
    egui::Window::new(title)
        .collapsible(false)
        .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
        .open(&mut open)
        .show(ctx, |ui| {
            ui.label(label);
            ui.text_edit_singleline(path);
            if ui.button(button).clicked() {
                done = true;
            }
        });
    (open, done)
}

/// Native save/open dialogs (paths typed in), and dropped files.
pub fn dialogs_ui(ctx: &Context, state: &mut ExplorerState) {
    take_dropped_files(ctx, state);
    if let Some(mut path) = state.session.dialogs.save_path.clone() {
        let (open, done) = path_dialog_ui(
            ctx,
            "Save weights",
            "File to write (neural-ida-pbc weights JSON):",
            "Save",
            &mut path,
        );
        // Open until saved or closed.
        state.set_save_dialog((open && !done).then(|| path.clone()));
        if done {
            let text = state.session.last_export.clone().unwrap_or_default();
            match std::fs::write(&path, text) {
                Ok(()) => state.notice(Level::Info, format!("Saved {path}")),
                Err(e) => state.notice(Level::Error, format!("Could not write {path}: {e}")),
            }
        }
    }
    #[cfg(not(target_arch = "wasm32"))]
    if let Some(mut path) = state.session.dialogs.save_c_path.clone() {
        let (open, done) = path_dialog_ui(
            ctx,
            "Save C controller",
            "The .c file to write (the .h goes beside it):",
            "Save",
            &mut path,
        );
        state.session.dialogs.save_c_path = (open && !done).then(|| path.clone());
        if done {
            save_c(state, &path);
        }
    }
    #[cfg(not(target_arch = "wasm32"))]
    if let Some(mut path) = state.session.dialogs.save_png_path.clone() {
        let (open, done) =
            path_dialog_ui(ctx, "Save map", "The PNG file to write:", "Save", &mut path);
        state.session.dialogs.save_png_path = (open && !done).then(|| path.clone());
        if done {
            let bytes = state.session.last_png.clone().unwrap_or_default();
            match std::fs::write(&path, bytes) {
                Ok(()) => state.notice(Level::Info, format!("Saved {path}")),
                Err(e) => state.notice(Level::Error, format!("Could not write {path}: {e}")),
            }
        }
    }
    if let Some(mut path) = state.session.dialogs.open_path.clone() {
        let (open, done) = path_dialog_ui(
            ctx,
            "Import weights",
            "Weights file to read:",
            "Open",
            &mut path,
        );
        state.set_import_dialog((open && !done).then(|| path.clone()));
        if done {
            let contents = std::fs::read_to_string(&path).map_err(|e| e.to_string());
            state.receive_file(IncomingFile {
                name: path,
                contents,
            });
        }
    }
}

fn take_dropped_files(ctx: &Context, state: &mut ExplorerState) {
    let dropped = ctx.input(|i| i.raw.dropped_files.clone());
    for file in dropped {
        let name = file.path().file_name().map_or_else(
            || "the dropped file".to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        #[cfg(not(target_arch = "wasm32"))]
        {
            let contents = file
                .bytes()
                .and_then(|b| String::from_utf8(b).map_err(|e| e.to_string()));
            state.receive_file(IncomingFile { name, contents });
        }
        #[cfg(target_arch = "wasm32")]
        {
            let inbox = state.session.inbox.clone();
            wasm_bindgen_futures::spawn_local(async move {
                let contents = file
                    .bytes_async()
                    .await
                    .and_then(|b| String::from_utf8(b).map_err(|e| e.to_string()));
                inbox.borrow_mut().push(IncomingFile { name, contents });
            });
        }
    }
}
