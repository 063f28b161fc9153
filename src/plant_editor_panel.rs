//! The plant editor: a plant file's fields (`plant_draft`), each error
//! shown under its field as you type, the parameters as numbers to drag,
//! a shipped plant or a file to start from, and "Use this plant", which
//! trains the explorer on it.

use egui::{Color32, Context, DragValue, RichText, Ui};
use nidapbc_core::plant::MechanicalSystem;
use nidapbc_core::plant_file::{shipped, DrawingKind, PlantFileError};

use super::plant_draft::PlantDraft;
use super::state::ExplorerState;

/// Shipped plants the editor can start from.
const STARTS: [(&str, &str); 5] = [
    ("pendulum", "Pendulum"),
    ("double_pendulum", "Double pendulum"),
    ("triple_pendulum", "Triple pendulum"),
    ("cart_pole", "Cart-pole"),
    ("acrobot", "Acrobot"),
];

pub fn plant_editor_ui(ctx: &Context, state: &mut ExplorerState) {
    let Some(mut draft) = state.session.plant_editor.take() else {
        return;
    };
    let mut open = true;
    let mut apply = false;
    let mut pick = false;
    egui::Window::new("Plant editor")
        .open(&mut open)
        .default_width(520.0)
        .default_height(560.0)
        .show(ctx, |ui| {
            (apply, pick) = editor_ui(ui, &mut draft);
        });
    if pick {
        super::files::open_picker(state);
    }
    if apply {
        // Out of the way of the training it started (on a phone the window
        // covers the page); the button reopens it on the plant. A plant
        // the method refuses keeps the editor open on it.
        if let Ok(plant) = &draft.checked {
            if state.use_plant(plant.clone()).is_ok() {
                open = false;
            }
        }
    }
    if open {
        // A file read meanwhile (picker, drop) replaced the draft: keep it.
        if state.session.plant_editor.is_none() {
            state.session.plant_editor = Some(draft);
        }
    }
}

/// The fields; returns (use this plant clicked, load a file clicked).
fn editor_ui(ui: &mut Ui, draft: &mut PlantDraft) -> (bool, bool) {
    let pick = start_ui(ui, draft);
    // The verdict and "Use this plant" stay in view above the fields.
    let apply = verdict_ui(ui, draft);
    ui.separator();
    egui::ScrollArea::vertical().show(ui, |ui| {
        // Every key a field shows its error under; the rest go at the bottom.
        let mut placed: Vec<String> = Vec::new();
        let mut changed = header_ui(ui, draft, &mut placed);
        changed |= parameters_ui(ui, draft, &mut placed);
        changed |= energy_ui(ui, draft, &mut placed);
        changed |= domain_ui(ui, draft, &mut placed);
        changed |= drawing_ui(ui, draft, &mut placed);
        if changed {
            draft.check();
        }
        if let Some(error) = draft.unplaced_error(&placed) {
            ui.separator();
            ui.colored_label(error_color(ui), error.to_string());
        }
    });
    (apply, pick)
}

/// The shipped plants and a file to start from; returns "load a file" clicked.
fn start_ui(ui: &mut Ui, draft: &mut PlantDraft) -> bool {
    let mut pick = false;
    ui.horizontal_wrapped(|ui| {
        ui.label("Start from:");
        for (short, label) in STARTS {
            if ui
                .button(label)
                .on_hover_text("Replaces the fields with this shipped plant (plants/ in the repository)")
                .clicked()
            {
                if let Some(plant) = shipped(short) {
                    *draft = PlantDraft::of(plant.file());
                }
            }
        }
        if ui
            .button("Load a plant file…")
            .on_hover_text("A plant file (TOML, as in plants/): its fields replace these; a bad file is refused with a message")
            .clicked()
        {
            pick = true;
        }
    });
    pick
}

fn header_ui(ui: &mut Ui, draft: &mut PlantDraft, placed: &mut Vec<String>) -> bool {
    let mut changed = false;
    egui::Grid::new("plant_header").num_columns(2).show(ui, |ui| {
        ui.label("Name");
        changed |= ui.text_edit_singleline(&mut draft.name).changed();
        ui.end_row();
        ui.label("Coordinates")
            .on_hover_text("The generalised coordinates' names, separated by commas (1 to 4): the formulas use them");
        if ui.text_edit_singleline(&mut draft.coordinates).changed() {
            draft.fit_to_coordinates();
            changed = true;
        }
        ui.end_row();
    });
    let n = draft.mass_matrix.len();
    let coordinate_keys: Vec<String> = std::iter::once("coordinates".to_owned())
        .chain((0..n + 1).map(|i| format!("coordinates[{i}]")))
        .collect();
    for key in &coordinate_keys {
        error_line(ui, draft, key);
    }
    placed.extend(coordinate_keys);
    placed.push("name".into());
    error_line(ui, draft, "name");

    changed
}

fn parameters_ui(ui: &mut Ui, draft: &mut PlantDraft, placed: &mut Vec<String>) -> bool {
    let mut changed = false;
    ui.label(RichText::new("Parameters").strong())
        .on_hover_text(
            "Named numbers in SI units, used by the formulas; drag a value to change the plant",
        );
    let mut remove = None;
    egui::Grid::new("plant_parameters")
        .num_columns(3)
        .show(ui, |ui| {
            for (index, (name, value)) in draft.parameters.iter_mut().enumerate() {
                changed |= ui
                    .add(egui::TextEdit::singleline(name).desired_width(80.0))
                    .changed();
                let mut number: f64 = value.trim().parse().unwrap_or(f64::NAN);
                if number.is_finite() {
                    let speed = 0.01 * number.abs().max(0.1);
                    if ui.add(DragValue::new(&mut number).speed(speed)).changed() {
                        *value = format!("{number}");
                        changed = true;
                    }
                } else {
                    changed |= ui
                        .add(egui::TextEdit::singleline(value).desired_width(80.0))
                        .changed();
                }
                if ui
                    .small_button("remove")
                    .on_hover_text("Remove this parameter")
                    .clicked()
                {
                    remove = Some(index);
                }
                ui.end_row();
            }
        });
    if let Some(index) = remove {
        draft.parameters.remove(index);
        changed = true;
    }
    if ui.small_button("+ parameter").clicked() {
        draft
            .parameters
            .push((format!("k{}", draft.parameters.len() + 1), "1".into()));
        changed = true;
    }
    for (name, _) in &draft.parameters {
        let key = format!("parameters.{}", name.trim());
        error_line(ui, draft, &key);
        placed.push(key);
    }

    changed
}

fn energy_ui(ui: &mut Ui, draft: &mut PlantDraft, placed: &mut Vec<String>) -> bool {
    ui.label(RichText::new("Mass matrix M(q)").strong())
        .on_hover_text(
        "n × n formulas of the coordinates and parameters; symmetric and positive definite over Ω",
    );
    let mut changed = matrix_ui(ui, draft, "energy.mass_matrix", Matrix::Mass, placed);
    ui.label(RichText::new("Potential V(q)").strong())
        .on_hover_text("Joules, a formula of the coordinates and parameters");
    changed |= ui
        .add(
            egui::TextEdit::singleline(&mut draft.potential)
                .desired_width(f32::INFINITY)
                .code_editor(),
        )
        .changed();
    error_line(ui, draft, "energy.potential");
    placed.push("energy.potential".into());
    ui.label(RichText::new("Damping D").strong()).on_hover_text(
        "n × n, constant in q (parameters and numbers only), symmetric positive semidefinite",
    );
    changed |= matrix_ui(ui, draft, "energy.damping", Matrix::Damping, placed);
    changed |= inputs_ui(ui, draft, placed);
    changed
}

/// Which coordinates the motors drive: all (`G = I`) or `m < n` inputs
/// through a constant `G` (an underactuated plant, for the underactuated
/// method).
fn inputs_ui(ui: &mut Ui, draft: &mut PlantDraft, placed: &mut Vec<String>) -> bool {
    let n = draft.mass_matrix.len();
    let inputs = draft.inputs();
    ui.label(RichText::new("Inputs G").strong()).on_hover_text(
        "Where the motors act: u enters the momentum equations as G u. Every coordinate actuated is G = I (the paper's method); fewer inputs make the plant underactuated, trained by the underactuated method (two coordinates, one input, q* = 0)",
    );
    let mut chosen = inputs;
    ui.horizontal_wrapped(|ui| {
        ui.radio_value(&mut chosen, None, "every coordinate (G = I)");
        for m in 1..n {
            ui.radio_value(
                &mut chosen,
                Some(m),
                format!("{m} input{}", if m == 1 { "" } else { "s" }),
            );
        }
    });
    if chosen != inputs {
        draft.set_inputs(chosen);
        return false;
    }
    if draft.input_matrix.is_none() {
        return false;
    }
    matrix_ui(ui, draft, "energy.input_matrix", Matrix::Input, placed)
}

fn domain_ui(ui: &mut Ui, draft: &mut PlantDraft, placed: &mut Vec<String>) -> bool {
    let mut changed = false;
    let n = draft.mass_matrix.len();
    ui.label(RichText::new("Equilibrium and domain Ω").strong())
        .on_hover_text("q* to stabilise, and the box the controller is designed on: q ranges and the momentum half-range");
    let names = draft.coordinate_names();
    egui::Grid::new("plant_domain")
        .num_columns(5)
        .show(ui, |ui| {
            ui.label("");
            ui.label("q*");
            ui.label("q low");
            ui.label("q high");
            ui.label("p max");
            ui.end_row();
            for i in 0..n {
                ui.label(names.get(i).map_or("?", String::as_str));
                // Wide enough for "pi/2 - pi" (the pendulum's Ω).
                for field in [&mut draft.q_star[i], &mut draft.q_range[i][0]] {
                    changed |= ui
                        .add(egui::TextEdit::singleline(field).desired_width(88.0))
                        .changed();
                }
                changed |= ui
                    .add(egui::TextEdit::singleline(&mut draft.q_range[i][1]).desired_width(88.0))
                    .changed();
                changed |= ui
                    .add(egui::TextEdit::singleline(&mut draft.p_max[i]).desired_width(50.0))
                    .changed();
                ui.end_row();
            }
        });
    for i in 0..n {
        for key in [
            format!("domain.q_star[{i}]"),
            format!("domain.q_range[{i}]"),
            format!("domain.q_range[{i}][0]"),
            format!("domain.q_range[{i}][1]"),
            format!("domain.p_max[{i}]"),
        ] {
            error_line(ui, draft, &key);
            placed.push(key);
        }
    }
    for key in ["domain.q_star", "domain.q_range", "domain.p_max"] {
        error_line(ui, draft, key);
        placed.push(key.into());
    }

    changed
}

fn drawing_ui(ui: &mut Ui, draft: &mut PlantDraft, placed: &mut Vec<String>) -> bool {
    let mut changed = false;
    let n = draft.mass_matrix.len();
    ui.horizontal(|ui| {
        ui.label("Drawn as")
            .on_hover_text("How the closed-loop view draws the plant");
        for (kind, label) in [
            (DrawingKind::AbsoluteChain, "chain (absolute angles)"),
            (DrawingKind::RelativeChain, "chain (relative angles)"),
            (DrawingKind::Bars, "bars"),
        ] {
            if ui.selectable_label(draft.drawing == kind, label).clicked() && draft.drawing != kind
            {
                draft.drawing = kind;
                draft.fit_to_coordinates();
                changed = true;
            }
        }
    });
    let has_links = !matches!(
        draft.drawing,
        DrawingKind::Bars | DrawingKind::BallBeam | DrawingKind::InertiaWheel
    );
    if has_links {
        ui.horizontal(|ui| {
            ui.label("link lengths");
            for link in &mut draft.links {
                changed |= ui
                    .add(egui::TextEdit::singleline(link).desired_width(60.0))
                    .changed();
            }
        });
        for i in 0..n {
            let key = format!("drawing.links[{i}]");
            error_line(ui, draft, &key);
            placed.push(key);
        }
        error_line(ui, draft, "drawing.links");
        placed.push("drawing.links".into());
    }
    changed
}

/// "Valid: …" or the disabled button; returns "Use this plant" clicked.
fn verdict_ui(ui: &mut Ui, draft: &PlantDraft) -> bool {
    let mut apply = false;
    match &draft.checked {
        Ok(plant) => {
            ui.colored_label(
                Color32::from_rgb(120, 200, 120),
                format!(
                    "Valid: n = {}, {} input{}, M(q) positive definite over Ω{}",
                    plant.dof(),
                    plant.input_count(),
                    if plant.input_count() == 1 { "" } else { "s" },
                    if plant.is_underactuated() {
                        " (underactuated)"
                    } else {
                        ""
                    }
                ),
            );
            apply = ui
                .button("Use this plant")
                .on_hover_text("Trains the explorer on this plant from the seed, with its q* and Ω and the default design; an underactuated plant opens the underactuated mode (or says why its method cannot take it)")
                .clicked();
        }
        Err(_) => {
            ui.add_enabled(false, egui::Button::new("Use this plant"))
                .on_disabled_hover_text("Fix the errors shown in red first");
        }
    }
    apply
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Matrix {
    Mass,
    Damping,
    Input,
}

/// An n × n grid of formula fields with each entry's error under the grid.
fn matrix_ui(
    ui: &mut Ui,
    draft: &mut PlantDraft,
    key: &str,
    which: Matrix,
    placed: &mut Vec<String>,
) -> bool {
    let mut changed = false;
    let mut no_input = Vec::new();
    let rows = match which {
        Matrix::Mass => &mut draft.mass_matrix,
        Matrix::Damping => &mut draft.damping,
        Matrix::Input => draft.input_matrix.as_mut().unwrap_or(&mut no_input),
    };
    let (n, columns) = (rows.len(), rows.first().map_or(0, Vec::len));
    egui::Grid::new(key).num_columns(columns).show(ui, |ui| {
        for row in rows.iter_mut() {
            for entry in row.iter_mut() {
                changed |= ui
                    .add(
                        egui::TextEdit::singleline(entry)
                            .desired_width(140.0)
                            .code_editor(),
                    )
                    .changed();
            }
            ui.end_row();
        }
    });
    error_line(ui, draft, key);
    placed.push(key.to_owned());
    for i in 0..n {
        for j in 0..columns {
            let entry_key = format!("{key}[{i}][{j}]");
            error_line(ui, draft, &entry_key);
            placed.push(entry_key);
        }
    }
    changed
}

fn error_color(ui: &Ui) -> Color32 {
    ui.visuals().error_fg_color
}

/// The error of field `key`, in red under it, if there is one.
fn error_line(ui: &mut Ui, draft: &PlantDraft, key: &str) {
    if let Some(error) = draft.error_at(key) {
        ui.colored_label(error_color(ui), describe(error));
    }
}

fn describe(error: &PlantFileError) -> String {
    error.to_string()
}
