//! The left panel: training controls, system, presets, design sliders and
//! the advanced settings. Widgets edit copies; changes go through the
//! state's actions so that the trainer sees them.

use egui::{DragValue, RichText, Slider, Ui};

use nidapbc_core::design::ResidualPoints;
use nidapbc_core::limits;
use nidapbc_core::plant::System;
use nidapbc_core::train::trainer::{Optimizer, TrainConfig};

use super::files;
use super::lessons_panel;
use super::method_window;
use super::presets::{TrainingSize, PRESETS};
use super::state::ExplorerState;

pub fn controls_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        method_window::method_button_ui(ui);
        lessons_panel::lessons_button_ui(ui, state);
    });
    ui.separator();
    training_ui(ui, state);
    ui.separator();
    system_ui(ui, state);
    ui.separator();
    design_ui(ui, state);
    ui.separator();
    egui::CollapsingHeader::new("Advanced")
        .default_open(false)
        .show(ui, |ui| advanced_ui(ui, state));
    ui.separator();
    files::files_ui(ui, state);
}

fn training_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("Training");
    ui.horizontal_wrapped(|ui| {
        let running = state.settings.running;
        if running {
            if ui.button("Pause").clicked() {
                state.set_running(false);
            }
        } else if ui.button("Train").clicked() {
            state.set_running(true);
        }
        if ui.button("Step").clicked() {
            state.single_step();
        }
        if ui.button("Reset").clicked() {
            state.reset();
        }
        let after_adam = state.settings.config.schedule.optimizer.title();
        if ui
            .button(format!("Polish ({after_adam})"))
            .on_hover_text(format!("Switch from Adam to {after_adam} now"))
            .clicked()
        {
            state.polish();
        }
    });
    optimizer_ui(ui, state);
    let mut budget_ms = state.settings.train_budget_ms;
    ui.add(
        Slider::new(&mut budget_ms, 1.0..=50.0)
            .logarithmic(true)
            .text("speed (ms/frame)")
            .fixed_decimals(0),
    )
    .on_hover_text("Training time per frame: more is faster training, fewer frames per second");
    if budget_ms != state.settings.train_budget_ms {
        state.set_train_budget_ms(budget_ms);
    }
    let mut adapt = state.settings.adapt_to_slow_frames;
    ui.checkbox(&mut adapt, "adapt training time to the frame rate")
        .on_hover_text(
            "Fast frames: train only as long as keeps 60 fps. Below 40 fps because drawing is slow (e.g. software rendering): train as long as the rest of the frame, up to 40 ms",
        );
    if adapt != state.settings.adapt_to_slow_frames {
        state.set_adapt_to_slow_frames(adapt);
    }
    let meters = &state.session.meters;
    if let Some(trainer) = &state.session.trainer {
        let phase = trainer.phase_kind().title();
        ui.label(format!(
            "step {} ({phase}) · {:.1} s training · {:.0} steps/s · {:.0} fps",
            trainer.steps(),
            trainer.elapsed_s(),
            meters.steps_per_s,
            meters.fps
        ));
        let total = trainer.last_terms().total;
        let first = state.session.first_terms.map_or(total, |t| t.total);
        ui.label(format!("loss {total:.3e} (from {first:.3e})"));
    }
}

/// Which optimiser takes over the `H_a` weights after Adam.
fn optimizer_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let mut optimizer = state.settings.config.schedule.optimizer;
    ui.horizontal(|ui| {
        ui.label("after Adam:");
        ui.radio_value(
            &mut optimizer,
            Optimizer::GaussNewton,
            Optimizer::GaussNewton.title(),
        )
        .on_hover_text(
            "Levenberg-Marquardt on the squared residuals (matching, comp, equilibrium) with their exact Jacobian: tens of iterations, each a dense solve spread over a few frames (the default)",
        );
        ui.radio_value(
            &mut optimizer,
            Optimizer::AdamLbfgs,
            Optimizer::AdamLbfgs.title(),
        )
        .on_hover_text("The paper's: L-BFGS after Adam, thousands of cheap iterations");
    });
    if optimizer != state.settings.config.schedule.optimizer {
        state.set_optimizer(optimizer);
    }
}

fn system_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("System");
    let current = state.settings.system.dof();
    ui.horizontal(|ui| {
        if ui.selectable_label(current == 1, "Pendulum").clicked() && current != 1 {
            state.set_system(System::pendulum());
        }
        if ui
            .selectable_label(current == 2, "Double pendulum")
            .clicked()
            && current != 2
        {
            state.set_system(System::double_pendulum());
        }
    });
    ui.label("The paper's cases:");
    for preset in PRESETS {
        if ui.button(preset.label).clicked() {
            state.load_preset(&preset);
        }
    }
    let system = state.settings.system.clone();
    let current = TrainingSize::of(&system, &state.settings.config);
    let full = TrainConfig::for_optimizer(&system, state.settings.config.schedule.optimizer);
    ui.horizontal(|ui| {
        ui.label("Size:");
        let full_text = format!(
            "full ({}x{}, {} points)",
            full.net.hidden.len(),
            full.net.hidden.first().copied().unwrap_or(0),
            full.points
        );
        let quick_text = format!(
            "quick ({}x{}, {} points)",
            TrainingSize::QUICK_HIDDEN.len(),
            TrainingSize::QUICK_HIDDEN[0],
            TrainingSize::QUICK_POINTS
        );
        for (size, text, hover) in [
            (
                TrainingSize::Full,
                full_text,
                "The shipped defaults, which pass the solved check (docs/METHOD.md §7)",
            ),
            (
                TrainingSize::Quick,
                quick_text,
                "Small networks and few points: a step takes a few ms, so you can watch it learn; the double pendulum does not pass the solved check this way",
            ),
        ] {
            if ui
                .selectable_label(current == Some(size), text)
                .on_hover_text(hover)
                .clicked()
                && current != Some(size)
            {
                let config = size.apply(&system, &state.settings.config);
                state.set_config(config);
            }
        }
    });
}

fn design_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("Design");
    let n = state.dof();
    let mut design = state.settings.design.clone();
    if n == 1 {
        ui.add(
            Slider::new(&mut design.j1[(0, 0)], -2.0..=3.0)
                .text("J1")
                .step_by(0.05),
        )
        .on_hover_text("Added interconnection; I + J1 must be invertible (J1 = -1 is refused)");
    } else {
        for i in 0..n {
            ui.add(
                Slider::new(&mut design.j1[(i, i)], -2.0..=3.0)
                    .text(format!("J1[{},{}]", i + 1, i + 1))
                    .step_by(0.05),
            );
        }
        ui.collapsing("Full J1 matrix", |ui| {
            egui::Grid::new("j1_matrix").show(ui, |ui| {
                for i in 0..n {
                    for j in 0..n {
                        ui.add(DragValue::new(&mut design.j1[(i, j)]).speed(0.01));
                    }
                    ui.end_row();
                }
            });
        });
    }
    ui.add(
        Slider::new(&mut design.c, 0.01..=2.0)
            .text("c")
            .logarithmic(true),
    )
    .on_hover_text("Margin on σ(F_d) and on the eigenvalues of the Hessian of H_d");
    ui.add(Slider::new(&mut design.lambda, 0.0..=5.0).text("λ"))
        .on_hover_text("Weight of the complementary residual (the paper's pendulum: 0)");
    if let Some(trainer) = &state.session.trainer {
        ui.small(format!(
            "reachable c: transient ≤ {:.3}, Lyapunov ≤ {}",
            design.transient_bound(),
            design
                .lyapunov_bound(trainer.system())
                .map_or("—".to_string(), |b| format!("{b:.3}"))
        ));
    }
    if design != state.settings.design {
        state.set_design(design);
    }
}

fn advanced_ui(ui: &mut Ui, state: &mut ExplorerState) {
    advanced_design_ui(ui, state);
    ui.separator();
    advanced_training_ui(ui, state);
    ui.separator();
    physical_ui(ui, state);
}

/// `x*`, `G_d`, `K_v`, the domain and where residuals are evaluated.
fn advanced_design_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let n = state.dof();
    let mut design = state.settings.design.clone();
    egui::Grid::new("advanced_design")
        .num_columns(2)
        .show(ui, |ui| {
            for i in 0..n {
                ui.label(format!("q*[{}] (rad)", i + 1));
                ui.add(DragValue::new(&mut design.q_star[i]).speed(0.01));
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("G_d[{},{}]", i + 1, i + 1));
                ui.add(
                    DragValue::new(&mut design.g_d[(i, i)])
                        .speed(0.05)
                        .range(0.01..=100.0),
                );
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("K_v[{},{}]", i + 1, i + 1));
                ui.add(
                    DragValue::new(&mut design.k_v[(i, i)])
                        .speed(0.05)
                        .range(0.0..=100.0),
                );
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("q{} range", i + 1));
                ui.horizontal(|ui| {
                    ui.add(DragValue::new(&mut design.domain.q_min[i]).speed(0.01));
                    ui.add(DragValue::new(&mut design.domain.q_max[i]).speed(0.01));
                });
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("p{} range", i + 1));
                ui.horizontal(|ui| {
                    ui.add(DragValue::new(&mut design.domain.p_min[i]).speed(0.01));
                    ui.add(DragValue::new(&mut design.domain.p_max[i]).speed(0.01));
                });
                ui.end_row();
            }
        });
    if ui.button("Default K_v (critically damped)").clicked() {
        if let Some(trainer) = &state.session.trainer {
            design.k_v = design.default_k_v(trainer.system());
        }
    }
    let mut comp_zero = design.comp_points == ResidualPoints::ZeroMomentum;
    let mut lyap_zero = design.lyap_points == ResidualPoints::ZeroMomentum;
    ui.checkbox(&mut comp_zero, "f_comp at p = 0");
    ui.checkbox(&mut lyap_zero, "f_lyap at p = 0");
    design.comp_points = if comp_zero {
        ResidualPoints::ZeroMomentum
    } else {
        ResidualPoints::Collocation
    };
    design.lyap_points = if lyap_zero {
        ResidualPoints::ZeroMomentum
    } else {
        ResidualPoints::Collocation
    };
    if design != state.settings.design {
        state.set_design(design);
    }
}

/// Points, learning rate, network size and seed.
fn advanced_training_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.label(RichText::new("Training").strong());
    let mut config = state.settings.config.clone();
    let dof = state.settings.system.dof();
    ui.add(
        Slider::new(&mut config.points, 32..=4096)
            .logarithmic(true)
            .text("points"),
    )
    .on_hover_text(format!(
        "Collocation points: at most {} ({} MB of memory with this network; see nidapbc_core::limits)",
        limits::MAX_POINTS,
        limits::MAX_TRAINING_BYTES >> 20
    ));
    ui.add(
        Slider::new(&mut config.adam.learning_rate, 1e-5..=1e-1)
            .logarithmic(true)
            .text("learning rate"),
    );
    let mut width = config.net.hidden.first().copied().unwrap_or(20);
    let mut depth = config.net.hidden.len();
    let width_cap = limits::MAX_HIDDEN_WIDTH.min(64);
    let depth_cap = limits::MAX_HIDDEN_DEPTH.min(5);
    ui.add(Slider::new(&mut width, 4..=width_cap).text("width"))
        .on_hover_text(format!(
            "Hidden width, up to {width_cap} here (weights files up to {})",
            limits::MAX_HIDDEN_WIDTH
        ));
    ui.add(Slider::new(&mut depth, 1..=depth_cap).text("depth"))
        .on_hover_text(format!(
            "Hidden layers, up to {depth_cap} here (weights files up to {})",
            limits::MAX_HIDDEN_DEPTH
        ));
    config.net.hidden = vec![width.clamp(1, width_cap); depth.clamp(1, depth_cap)];
    let points_cap = limits::max_points_for(dof, &config.net.hidden, config.schedule.lbfgs_memory);
    if config.points > points_cap {
        config.points = points_cap.max(1);
        ui.label(
            RichText::new(format!(
                "points limited to {points_cap}: more would not fit in {} MB with this network",
                limits::MAX_TRAINING_BYTES >> 20
            ))
            .small(),
        );
    }
    ui.horizontal(|ui| {
        ui.label("seed");
        ui.add(DragValue::new(&mut config.seed));
    });
    if config != state.settings.config {
        let reinit = config.seed != state.settings.config.seed;
        state.set_config(config);
        if reinit {
            state.reset();
        }
    }
}

/// Masses, lengths, gravity and damping.
fn physical_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.label(RichText::new("Physical parameters").strong());
    let n = state.dof();
    let mut system = state.settings.system.clone();
    egui::Grid::new("physical").num_columns(2).show(ui, |ui| {
        let row = |ui: &mut Ui, name: &str, value: &mut f64| {
            ui.label(name);
            ui.add(DragValue::new(value).speed(0.01).range(0.01..=100.0));
            ui.end_row();
        };
        match &mut system {
            System::Pendulum(p) => {
                row(ui, "m (kg)", &mut p.m);
                row(ui, "l (m)", &mut p.l);
                row(ui, "g (m/s²)", &mut p.g);
            }
            System::DoublePendulum(p) => {
                row(ui, "m1 (kg)", &mut p.m1);
                row(ui, "m2 (kg)", &mut p.m2);
                row(ui, "l1 (m)", &mut p.l1);
                row(ui, "l2 (m)", &mut p.l2);
                row(ui, "g (m/s²)", &mut p.g);
            }
        }
        let damping = system.damping_mut();
        for i in 0..n {
            ui.label(format!("D[{},{}]", i + 1, i + 1));
            ui.add(
                DragValue::new(&mut damping[(i, i)])
                    .speed(0.01)
                    .range(0.0..=10.0),
            );
            ui.end_row();
        }
    });
    if system != state.settings.system {
        state.set_system(system);
    }
}
