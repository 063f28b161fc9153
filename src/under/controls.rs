//! The underactuated mode's left panel: back to the paper's plants, the
//! two plants, training, the design and the plant's parameters. Widgets
//! edit a copy of the draft; a change goes through
//! `UnderExplorer::set_draft`, which validates it and restarts training.

use egui::{DragValue, RichText, Ui};

use nidapbc_core::under::design::{InertiaDesign, UnderDesign};
use nidapbc_core::under::plant::UnderPlant;

use super::super::presets::UNDER_PRESETS;
use super::super::state::ExplorerState;
use super::{display_text, UnderExplorer};

/// The underactuated presets' buttons, under `heading` (with `about` on
/// hover); each button's hover ends in `suffix`. The paper's controls
/// show them too.
pub fn preset_buttons_ui(
    ui: &mut Ui,
    state: &mut ExplorerState,
    heading: &str,
    about: &str,
    suffix: &str,
) {
    ui.label(heading).on_hover_text(about);
    ui.horizontal_wrapped(|ui| {
        for preset in UNDER_PRESETS {
            if ui
                .button(preset.label)
                .on_hover_text(format!(
                    "Opens the {} with its default design and trains it from the seed{suffix}",
                    preset.label.to_lowercase()
                ))
                .clicked()
            {
                state.open_underactuated(&preset);
            }
        }
    });
}

pub fn controls_ui(ui: &mut Ui, state: &mut ExplorerState) {
    if ui
        .button("Back to the paper's plants")
        .on_hover_text(
            "Leaves the underactuated plants: the pendulum and double pendulum of the paper, as you left them",
        )
        .clicked()
    {
        state.close_underactuated();
        return;
    }
    preset_buttons_ui(
        ui,
        state,
        "Underactuated plants (beyond the paper):",
        "Two degrees of freedom, one motor: the matching equations become PDEs (Method, section 9)",
        "",
    );
    if ui
        .button("Plant editor…")
        .on_hover_text(
            "This plant's file in the plant editor: change its formulas, its inputs G or its domain, check it as you type, and train on it (a fully actuated plant goes back to the paper's mode)",
        )
        .clicked()
    {
        state.open_plant_editor();
    }
    let Some(under) = state.session.mode.under_mut() else {
        return;
    };
    ui.separator();
    training_ui(ui, under);
    ui.separator();
    design_ui(ui, under);
    ui.separator();
    plant_ui(ui, under);
    ui.separator();
    ui.heading("Files");
    ui.horizontal_wrapped(|ui| crate::files::export_buttons_ui(ui, state));
}

fn training_ui(ui: &mut Ui, under: &mut UnderExplorer) {
    ui.heading("Training");
    ui.horizontal_wrapped(|ui| {
        if under.running {
            if ui.button("Pause").on_hover_text("Stops training").clicked() {
                under.set_running(false);
            }
        } else if ui
            .button("Train")
            .on_hover_text("Gauss-Newton iterations, in the worker (or a few milliseconds every frame on the main thread)")
            .clicked()
        {
            under.set_running(true);
        }
        if ui
            .button("Step")
            .on_hover_text("One Gauss-Newton iteration, then pause")
            .clicked()
        {
            under.single_step();
        }
        if ui
            .button("Reset")
            .on_hover_text("Trains again from the seed, same design")
            .clicked()
        {
            under.restart_training();
        }
    });
    let state = if under.is_done() {
        "done"
    } else if under.running {
        "training"
    } else {
        "paused"
    };
    ui.label(format!(
        "iteration {} ({state}) · loss {:.3e} (from {:.3e})",
        under.iterations(),
        under.loss(),
        under.first_loss()
    ))
    .on_hover_text(
        "Gauss-Newton iterations so far, the loss now and at the start; training runs off the page's main thread (a Web Worker in the browser, a thread natively) when the paper's does",
    );
}

/// A labelled number: the prefix names the widget.
fn number_ui(ui: &mut Ui, name: &str, value: &mut f64, speed: f64, hover: &str) {
    ui.add(
        DragValue::new(value)
            .prefix(format!("{name} "))
            .speed(speed)
            .max_decimals(4),
    )
    .on_hover_text(hover);
}

fn design_ui(ui: &mut Ui, under: &mut UnderExplorer) {
    ui.heading("Design").on_hover_text(
        "The closed loop asked for. A change retrains from the seed; a design that cannot work is refused with the reason, and the last valid one keeps training",
    );
    let mut design = under.draft_design.clone();
    let plant = under.draft_plant.clone();
    inertia_ui(ui, &plant, &mut design.inertia);
    if design.learns_inertia() && plant.file_plant().baseline().is_none() {
        ui.label("M_d(q) = L L^T + εI and J2 learned, from the linearised start M_d0")
            .on_hover_text("The baseline is the LQR at x* (Q = I, R = 1)");
    }
    let closed_form = design.closed_form(&plant);
    ui.horizontal_wrapped(|ui| {
        number_ui(
            ui,
            "K_v",
            &mut design.k_v,
            0.1,
            "Damping injection u_di = −K_v G^T M_d^-1 p: more damps faster along the actuated direction",
        );
        number_ui(
            ui,
            "c",
            &mut design.c,
            0.005,
            "Required smallest eigenvalue of Hess V_d(q*): how strict the minimum must be",
        );
        // Only a closed-form V_d has a free gain in the design; a plant
        // file's known V_d takes its gains from the file's parameters.
        if closed_form.is_some() {
            number_ui(
                ui,
                "k",
                &mut design.baseline_gain,
                0.01,
                "The analytic baseline's free gain: the stiffness of (k/2) z²",
            );
        }
    });
    if let Some(closed_form) = &closed_form {
        let names = plant.file_plant().coordinates();
        let i = closed_form.coordinate;
        ui.small(format!(
            "γ = {:.3}: the analytic V_d depends on z = {} + γ {}",
            closed_form.z_grad[i],
            names[1 - i],
            names[i]
        ))
        .on_hover_text(
            "V is of one coordinate and M, M_d are constant, so the potential PDE has the closed-form solution V_d = s (V − V(q*)) + (k/2) z², the baseline (docs/METHOD.md §9)",
        );
    }
    if let Some(error) = &under.design_error {
        ui.label(
            RichText::new(display_text(&format!("Refused: {error}")))
                .color(egui::Color32::from_rgb(255, 120, 100)),
        )
        .on_hover_text("The last valid design keeps training");
    }
    if design != under.draft_design {
        under.set_draft(plant, design);
    }
}

/// How `M_d` is obtained, as the plant file allows: a constant `M_d` (the
/// file's suggested one, as the wheel's), the file's known `M_d(q)`, `J2`
/// (the ball and beam's), or a learned one; a choice only where there is
/// more than one.
fn inertia_ui(ui: &mut Ui, plant: &UnderPlant, inertia: &mut InertiaDesign) {
    let file = plant.file_plant();
    let constant = file.design_inertia().map(|m_d| InertiaDesign::Constant {
        a1: m_d[(0, 0)],
        a2: m_d[(0, 1)],
        a3: m_d[(1, 1)],
    });
    let learned = InertiaDesign::learned_for(plant);
    let start = if file.baseline().is_some() {
        "the file's M_d at q*"
    } else {
        "the start whose law linearises to LQR's loop"
    };
    let learned_hover = format!(
        "M_d = L L^T + εI and J2 learned too, from both PDEs, starting from {start} with M_d11(q*) held there (the scale matching leaves free). Slower: for the ball and beam an iteration takes ~70 ms natively and it passed the check after 240 of them (about 17 s natively, minutes in the browser)"
    );
    let choices: Vec<(bool, &str, String, InertiaDesign)> = [
        constant.map(|c| {
            (
                matches!(inertia, InertiaDesign::Constant { .. }),
                "constant M_d",
                "A constant M_d with J2 = 0 (the file's [design]): the kinetic PDE holds identically and the network learns V_d from the potential PDE".to_owned(),
                c,
            )
        }),
        file.baseline().map(|_| {
            (
                matches!(inertia, InertiaDesign::FileBaseline),
                "the file's M_d, J2",
                "The known solution the plant file gives ([baseline]): its M_d(q) and J2(q, p); the network learns V_d from the potential PDE. The file's V_d is the baseline".to_owned(),
                InertiaDesign::FileBaseline,
            )
        }),
        learned.map(|l| {
            (
                matches!(inertia, InertiaDesign::Learned { .. }),
                "learned M_d, J2",
                learned_hover,
                l,
            )
        }),
    ]
    .into_iter()
    .flatten()
    .collect();
    if choices.len() > 1 {
        ui.horizontal_wrapped(|ui| {
            for (selected, label, hover, choice) in choices {
                if ui.radio(selected, label).on_hover_text(hover).clicked() && !selected {
                    *inertia = choice;
                }
            }
        });
    }
    if let InertiaDesign::Constant { a1, a2, a3 } = inertia {
        ui.label("M_d = [[a1, a2], [a2, a3]] (constant, J2 = 0)").on_hover_text(
            "The desired inertia: the closed loop moves as if its mass matrix were M_d. Needs a1 > 0, a1·a3 > a2² (positive definite) and G_perp M_d M^-1 Hess V G_perp^T > 0 at q* (else no V_d has a minimum there; for the wheel: a1 + a2 < 0)",
        );
        ui.horizontal(|ui| {
            number_ui(ui, "a1", a1, 0.01, "M_d[1,1]: must be > 0");
            number_ui(ui, "a2", a2, 0.01, "M_d[1,2]: for the wheel a1 + a2 < 0");
            number_ui(ui, "a3", a3, 0.01, "M_d[2,2]: a1·a3 > a2²");
        });
    }
}

fn plant_ui(ui: &mut Ui, under: &mut UnderExplorer) {
    ui.label(RichText::new("Physical parameters").strong())
        .on_hover_text("The plant itself; a change retrains from the seed");
    let mut plant = under.draft_plant.clone();
    // The plant's own parameters first, then the known solution's gains
    // (parameters no formula of the plant names).
    let (own, gains): (Vec<_>, Vec<_>) = plant
        .file_plant()
        .parameters()
        .iter()
        .map(|(name, value)| (name.clone(), *value, plant.file_plant().enters_plant(name)))
        .partition(|(_, _, enters)| *enters);
    ui.horizontal_wrapped(|ui| {
        for (name, value, enters) in own.into_iter().chain(gains) {
            let mut edited = value;
            let (label, hover) = if enters {
                (name.clone(), "A parameter of the plant file")
            } else {
                (
                    format!("{name} (known solution)"),
                    "A gain of the file's known solution ([baseline]): it changes the baseline's V_d, not the plant",
                )
            };
            number_ui(ui, &label, &mut edited, 0.01, hover);
            // A value the file refuses is not taken.
            if edited != value {
                plant.set_param(&name, edited);
            }
        }
    });
    if plant != under.draft_plant {
        let mut design: UnderDesign = under.draft_design.clone();
        // The learned M_d keeps the analytic scale of the new beam.
        if let Some(learned) =
            InertiaDesign::learned_for(&plant).filter(|_| design.learns_inertia())
        {
            design.inertia = learned;
        }
        under.set_draft(plant, design);
    }
}
