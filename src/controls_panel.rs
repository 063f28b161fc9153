//! The left panel: training controls, system, presets, design sliders and
//! the advanced settings. Widgets edit copies; changes go through the
//! state's actions so that the trainer sees them.

use egui::{DragValue, RichText, Slider, Ui};

use nidapbc_core::design::ResidualPoints;
use nidapbc_core::limits;
use nidapbc_core::plant::System;
use nidapbc_core::train::config::{Optimizer, TrainConfig};

use super::driver::Place;
use super::files;
use super::lessons_panel;
use super::method_window;
use super::presets::{TrainingSize, PRESETS};
use super::state::{ExplorerState, MAX_WORKERS};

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
        .show(ui, |ui| advanced_ui(ui, state))
        .header_response
        .on_hover_text(
            "The rest of the design (x*, G_d, K_v, Ω, where two residuals are evaluated), the training settings and the plant's physical parameters",
        );
    ui.separator();
    files::files_ui(ui, state);
}

/// Where training runs and how fast: the frame's training time when the
/// frame trains, the worker count in the browser.
fn pace_ui(ui: &mut Ui, state: &mut ExplorerState) {
    match state.training_place() {
        Place::Frame => {
            let mut budget_ms = state.settings.train_budget_ms;
            ui.add(
                Slider::new(&mut budget_ms, 1.0..=50.0)
                    .logarithmic(true)
                    .text("speed (ms/frame)")
                    .fixed_decimals(0),
            )
            .on_hover_text(
                "Training time per frame, ms: more is faster training, fewer frames per second",
            );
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
        }
        Place::Thread => {
            ui.label("training on a background thread")
                .on_hover_text(
                    "Training runs beside the window on every core; the window only draws, so the frame rate does not depend on training",
                );
        }
        Place::Worker => {
            let mut workers = state.worker_count();
            let workers_now = state.session.engine_workers;
            ui.add(Slider::new(&mut workers, 1..=MAX_WORKERS).text("workers"))
                .on_hover_text(format!(
                    "Web Workers that train beside the page ({workers_now} now): each computes its share of every step's points, the first also adds the shares up and factors the Gauss-Newton system. The result is the same for any count; more workers than cores only slow down. The page itself only draws"
                ));
            if workers != state.worker_count() {
                state.set_worker_count(workers);
            }
        }
    }
}

fn training_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("Training");
    ui.horizontal_wrapped(|ui| {
        let running = state.settings.running;
        if running {
            if ui
                .button("Pause")
                .on_hover_text("Stops training; the model, the pendulums and the check stay as they are")
                .clicked()
            {
                state.set_running(false);
            }
        } else if ui
            .button("Train")
            .on_hover_text(
                "Trains the networks a few milliseconds every frame; the loss curves, the map and the pendulums follow the model as it learns",
            )
            .clicked()
        {
            state.set_running(true);
        }
        if ui
            .button("Step")
            .on_hover_text("One training step, then pause: see what a single step does to the loss")
            .clicked()
        {
            state.single_step();
        }
        if ui
            .button("Reset")
            .on_hover_text(
                "Starts the networks again from the seed, same design: training from scratch, the same start every time",
            )
            .clicked()
        {
            state.reset();
        }
        let after_adam = state.settings.config.schedule.optimizer.title();
        if ui
            .button(format!("Polish ({after_adam})"))
            .on_hover_text(format!(
                "Ends Adam's warm-up now and hands the H_a weights to {after_adam}, which converges faster near a solution (training switches by itself when Adam stalls)"
            ))
            .clicked()
        {
            state.polish();
        }
    });
    optimizer_ui(ui, state);
    pace_ui(ui, state);
    let meters = &state.session.meters;
    if let Some(trainer) = &state.session.trainer {
        let phase = trainer.phase_kind().title();
        ui.label(format!(
            "step {} ({phase}) · {:.1} s training · {:.0} steps/s · {:.0} fps",
            trainer.steps(),
            trainer.elapsed_s(),
            meters.steps_per_s,
            meters.fps
        ))
        .on_hover_text(
            "Training steps so far and the optimiser now at work, the training time, steps per second and frames per second",
        );
        let total = trainer.last_terms().total;
        let first = trainer.first_terms().total;
        ui.label(format!("loss {total:.3e} (from {first:.3e})"))
            .on_hover_text(
                "The total loss now, and when this run started: the sum of all residuals (Method, section 4), zero when every condition holds at the collocation points",
            );
    }
}

/// Which optimiser takes over the `H_a` weights after Adam.
fn optimizer_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let mut optimizer = state.settings.config.schedule.optimizer;
    ui.horizontal(|ui| {
        ui.label("after Adam:").on_hover_text(
            "Which optimiser takes over the H_a weights after Adam's warm-up (Adam keeps training R2)",
        );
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
    // 1 or 2 for the paper's plants, 0 for any other file.
    let current = match state.settings.system.paper_plant() {
        Some(_) => state.settings.system.dof(),
        None => 0,
    };
    if current == 0 {
        let plant = state.settings.system.file_plant();
        ui.label(format!(
            "Plant file: {} ({} coordinates)",
            plant.name(),
            plant.coordinates().len()
        ));
    }
    ui.horizontal_wrapped(|ui| {
        if ui
            .selectable_label(current == 1, "Pendulum")
            .on_hover_text(
                "One link, state (q, p). Switching loads its default design and trains from the seed",
            )
            .clicked()
            && current != 1
        {
            state.set_system(System::pendulum());
        }
        if ui
            .selectable_label(current == 2, "Double pendulum")
            .on_hover_text(
                "Two links, state (q1, q2, p1, p2): a coupled mass matrix M(q), slower to train. Switching loads its default design and trains from the seed",
            )
            .clicked()
            && current != 2
        {
            state.set_system(System::double_pendulum());
        }
        let triple = current == 0 && state.settings.system.file_plant().name() == "Triple pendulum";
        if ui
            .selectable_label(triple, "Triple pendulum")
            .on_hover_text(
                "Three links from plants/triple_pendulum.toml: state (q1, q2, q3, p1, p2, p3), six dimensions; the solved check samples Ω. Switching loads its default design and trains from the seed",
            )
            .clicked()
            && !triple
        {
            if let Some(plant) = nidapbc_core::plant_file::shipped("triple_pendulum") {
                // A shipped file is always taken (a refusal would be a notice).
                state.use_plant(plant).ok();
            }
        }
        if ui
            .button("Plant editor…")
            .on_hover_text(
                "Type a plant's inertia M(q), potential V(q), damping and domain (or load a plant file), check it as you type, and train on it",
            )
            .clicked()
        {
            state.open_plant_editor();
        }
    });
    ui.label("The paper's cases:").on_hover_text(
        "The four cases of the paper's results: system, J1 and c; the rest of the design at its defaults",
    );
    for preset in PRESETS {
        if ui
            .button(preset.label)
            .on_hover_text(format!(
                "Loads the paper's case \"{}\" and trains it from the seed",
                preset.label
            ))
            .clicked()
        {
            state.load_preset(&preset);
        }
    }
    crate::under::controls::preset_buttons_ui(
        ui,
        state,
        "Underactuated (beyond the paper):",
        "Two degrees of freedom and one motor: the matching equations become PDEs (Method, section 9). Opens their own view; a button there brings you back here as you left it",
        " (this session pauses meanwhile)",
    );
    size_ui(ui, state);
}

/// The networks' and point set's size: the shipped defaults or quick.
fn size_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let system = state.settings.system.clone();
    let current = TrainingSize::of(&system, &state.settings.config);
    let full = TrainConfig::for_optimizer(&system, state.settings.config.schedule.optimizer);
    ui.horizontal(|ui| {
        ui.label("Size:").on_hover_text(
            "How big the networks and the set of collocation points are: the shipped defaults, or small enough to watch it learn",
        );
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
    ui.heading("Design").on_hover_text(
        "The closed loop you ask for (Method, section 2). An edit retrains from the current weights; a design that cannot work is refused with a message in Diagnostics",
    );
    let n = state.dof();
    let mut design = state.settings.design.clone();
    if n == 1 {
        ui.add(
            Slider::new(&mut design.j1[(0, 0)], -2.0..=3.0)
                .text("J1")
                .step_by(0.05),
        )
        .on_hover_text(
            "J1 couples position and momentum differently from the plant. With a = 1 + J1, the kinetic energy in H_d is p²/(2 a m l²): the closed loop moves as if the inertia were m l²/a (J1 = −0.5 doubles it, J1 = 1 halves it). It also sets which c is reachable (the line below). I + J1 must be invertible: J1 = −1 is refused, and Diagnostics says why",
        );
    } else {
        for i in 0..n {
            ui.add(
                Slider::new(&mut design.j1[(i, i)], -2.0..=3.0)
                    .text(format!("J1[{},{}]", i + 1, i + 1))
                    .step_by(0.05),
            )
            .on_hover_text(format!(
                "Diagonal entry {} of J1: shapes how H_d depends on the momentum of joint {} (the matching equation fixes the p-Hessian of H_d to (I + J1)^-1 M(q)^-1). Unequal entries make that matrix non-symmetric, and then no H_d solves the matching equation exactly (Diagnostics warns). I + J1 must be invertible",
                i + 1,
                i + 1
            ));
        }
        ui.collapsing("Full J1 matrix", |ui| {
            egui::Grid::new("j1_matrix").show(ui, |ui| {
                for i in 0..n {
                    for j in 0..n {
                        ui.add(DragValue::new(&mut design.j1[(i, j)]).speed(0.01))
                            .on_hover_text(format!(
                                "J1[{},{}]: off the diagonal, J1 couples the momentum of one joint to the position of the other",
                                i + 1,
                                j + 1
                            ));
                    }
                    ui.end_row();
                }
            });
        })
        .header_response
        .on_hover_text("Every entry of J1, off-diagonal ones too");
    }
    ui.add(
        Slider::new(&mut design.c, 0.01..=2.0)
            .text("c")
            .logarithmic(true),
    )
    .on_hover_text(
        "c: the margin required on the closed-loop eigenvalues (every mode of F_d decays at least as fast as e^(−c t)) and on the Hessian of H_d (every eigenvalue ≥ c). Larger c = faster convergence, but a design can reach c only up to its bounds: see \"reachable c\" below and Diagnostics, Design feasibility",
    );
    ui.add(Slider::new(&mut design.lambda, 0.0..=5.0).text("λ"))
        .on_hover_text(
            "λ: the weight of the complementary residual, which asks H_d for the stiffness G_d around q* (the matching equation leaves the potential part of H_d free). Larger λ pulls ∂H_d/∂q towards G_d (q − q*); 0 leaves the potential to the other residuals",
        );
    rate_ui(ui, &mut design);
    ui.small(format!(
        "reachable c: transient ≤ {:.3}, Lyapunov ≤ {}",
        design.transient_bound(),
        design
            .lyapunov_bound(&state.settings.system)
            .map_or("—".to_string(), |b| format!("{b:.3}"))
    ))
    .on_hover_text(
        "The largest c each residual can meet with this J1. Transient: |det(I + J1)|^(1/n), the fastest decay any damping gives F_d. Lyapunov: the smallest eigenvalue of (I + J1)^-1 M(q)^-1, the p-curvature the matching equation fixes. Above either bound the residuals conflict, and Diagnostics warns",
    );
    if design != state.settings.design {
        state.set_design(design);
    }
}

/// The optional closed-loop rate residual (beyond the paper; off by
/// default): a checkbox and its `c_cl`.
fn rate_ui(ui: &mut Ui, design: &mut nidapbc_core::design::Design) {
    const HOVER: &str = "Closed-loop rate (beyond the paper, off by default): an extra residual max{0, c_cl + max Re σ(F_d(x*) Hess H_d(x*))} that asks the closed loop linearised at x* to decay at least as fast as e^(−c_cl t). The transient residual only bounds F_d, so a heavy mode can stay slow whatever G_d is; this asks for speed directly. Measured: neural settling within 1.5× of the baseline's on three of the paper's four cases (pendulum c_cl = 1.2, with c = 0.2 for J1 = −0.5; double pendulum c_cl = 0.8); on the double pendulum with J1 = diag(−0.5) it needs c = 0.1 and the solved check then failed on three of four seeds";
    ui.horizontal(|ui| {
        let mut on = design.rate.is_some();
        if ui
            .checkbox(&mut on, "closed-loop rate")
            .on_hover_text(HOVER)
            .changed()
        {
            design.rate = on.then_some(1.0);
        }
        if let Some(rate) = design.rate.as_mut() {
            ui.add(
                DragValue::new(rate)
                    .range(0.05..=5.0)
                    .speed(0.01)
                    .suffix(" 1/s"),
            )
            .on_hover_text(format!("c_cl: {HOVER}"));
        }
    });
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
    const Q_STAR: &str = "q*: the joint angle to hold, rad (π/2 = sideways). x* = (q*, 0) must lie inside Ω (the ranges below), else the design is refused";
    const G_D: &str = "G_d: the stiffness around q* that the complementary residual asks of H_d, and the baseline's spring. Larger = a steeper bowl: a faster return and larger torques";
    const K_V: &str = "K_v: the damping gain of the baseline only (the neural controller's damping R2 is learnt). Larger = slower but less oscillating baseline runs";
    const Q_RANGE: &str = "Ω along this angle, rad (min, max): where the collocation points are drawn and the solved check measures. A wider box asks the conditions of more states: harder to learn";
    const P_RANGE: &str = "Ω along this momentum, N·m·s (min, max): where the collocation points are drawn and the solved check measures";
    egui::Grid::new("advanced_design")
        .num_columns(2)
        .show(ui, |ui| {
            for i in 0..n {
                ui.label(format!("q*[{}] (rad)", i + 1))
                    .on_hover_text(Q_STAR);
                ui.add(DragValue::new(&mut design.q_star[i]).speed(0.01))
                    .on_hover_text(Q_STAR);
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("G_d[{},{}]", i + 1, i + 1))
                    .on_hover_text(G_D);
                ui.add(
                    DragValue::new(&mut design.g_d[(i, i)])
                        .speed(0.05)
                        .range(0.01..=100.0),
                )
                .on_hover_text(G_D);
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("K_v[{},{}]", i + 1, i + 1))
                    .on_hover_text(K_V);
                ui.add(
                    DragValue::new(&mut design.k_v[(i, i)])
                        .speed(0.05)
                        .range(0.0..=100.0),
                )
                .on_hover_text(K_V);
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("q{} range", i + 1)).on_hover_text(Q_RANGE);
                ui.horizontal(|ui| {
                    ui.add(DragValue::new(&mut design.domain.q_min[i]).speed(0.01))
                        .on_hover_text(Q_RANGE);
                    ui.add(DragValue::new(&mut design.domain.q_max[i]).speed(0.01))
                        .on_hover_text(Q_RANGE);
                });
                ui.end_row();
            }
            for i in 0..n {
                ui.label(format!("p{} range", i + 1)).on_hover_text(P_RANGE);
                ui.horizontal(|ui| {
                    ui.add(DragValue::new(&mut design.domain.p_min[i]).speed(0.01))
                        .on_hover_text(P_RANGE);
                    ui.add(DragValue::new(&mut design.domain.p_max[i]).speed(0.01))
                        .on_hover_text(P_RANGE);
                });
                ui.end_row();
            }
        });
    if ui
        .button("Default K_v (critically damped)")
        .on_hover_text(
            "K_v = 2 √(G_d M(q*)) per joint: each joint of the linearised baseline alone critically damped",
        )
        .clicked()
    {
        design.k_v = design.default_k_v(&state.settings.system);
    }
    let mut comp_zero = design.comp_points == ResidualPoints::ZeroMomentum;
    let mut lyap_zero = design.lyap_points == ResidualPoints::ZeroMomentum;
    ui.checkbox(&mut comp_zero, "f_comp at p = 0").on_hover_text(
        "Evaluate the complementary residual at (q_k, 0) instead of at the collocation points. Every exact solution of the matching equation on the double pendulum has a q-gradient growing like |p|², which f_comp at large |p| would forbid (so it is on there by default); off is the paper's literal loss",
    );
    ui.checkbox(&mut lyap_zero, "f_lyap at p = 0").on_hover_text(
        "Evaluate the Lyapunov residual at (q_k, 0). On the double pendulum the exact solutions of the matching equation are not convex at large |p|, which f_lyap there would forbid (so it is on by default); off is the paper's literal loss",
    );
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
    ui.label(RichText::new("Training").strong())
        .on_hover_text("How the networks are trained: where, how fast, how big, from which seed");
    let mut config = state.settings.config.clone();
    let dof = state.settings.system.dof();
    ui.add(
        Slider::new(&mut config.points, 32..=4096)
            .logarithmic(true)
            .text("points"),
    )
    .on_hover_text(format!(
        "Collocation points: the states in Ω where the residuals are evaluated, drawn from the seed. More points cover Ω better, each step costs more. At most {} ({} MB of memory with this network; see nidapbc_core::limits)",
        limits::MAX_POINTS,
        limits::MAX_TRAINING_BYTES >> 20
    ));
    ui.add(
        Slider::new(&mut config.adam.learning_rate, 1e-5..=1e-1)
            .logarithmic(true)
            .text("learning rate"),
    )
    .on_hover_text(
        "Adam's step size: larger learns faster at first but may oscillate or diverge; smaller is steadier and slower",
    );
    let mut width = config.net.hidden.first().copied().unwrap_or(20);
    let mut depth = config.net.hidden.len();
    let width_cap = limits::MAX_HIDDEN_WIDTH.min(64);
    let depth_cap = limits::MAX_HIDDEN_DEPTH.min(5);
    ui.add(Slider::new(&mut width, 4..=width_cap).text("width"))
        .on_hover_text(format!(
            "Neurons per hidden layer of both networks: wider can fit a more complicated H_d, each step costs more. Changing it restarts training. Up to {width_cap} here (weights files up to {})",
            limits::MAX_HIDDEN_WIDTH
        ));
    ui.add(Slider::new(&mut depth, 1..=depth_cap).text("depth"))
        .on_hover_text(format!(
            "Hidden layers of both networks; changing it restarts training. Up to {depth_cap} here (weights files up to {})",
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
        const SEED: &str = "The seed of the initial weights and of the collocation points: the same seed gives the same run. Changing it restarts training";
        ui.label("seed").on_hover_text(SEED);
        ui.add(DragValue::new(&mut config.seed)).on_hover_text(SEED);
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
    ui.label(RichText::new("Physical parameters").strong())
        .on_hover_text("The plant itself: what the controller must hold up");
    let n = state.dof();
    let mut system = state.settings.system.clone();
    egui::Grid::new("physical").num_columns(2).show(ui, |ui| {
        const MASS: &str = "A point mass at the end of the link, kg: changes the mass matrix M(q) and the weight U(q). Training goes on from the current weights, which must now fit the new plant";
        const LENGTH: &str = "The length of the link, m: changes M(q) and U(q). Training goes on from the current weights";
        const GRAVITY: &str = "Gravity, m/s²: how hard the pendulum is pulled down, which the controller must hold against at q*";
        const PARAMETER: &str = "A parameter of the plant file: changes the formulas of M(q), V(q) or D where it appears. Training goes on from the current weights";
        let paper = system.paper_plant().is_some();
        for (name, value) in system.params() {
            // The paper's plants name their masses m…, lengths l… and
            // gravity g: their rows say so, with units.
            let (label, hover) = match name.chars().next() {
                Some('m') if paper => (format!("{name} (kg)"), MASS),
                Some('l') if paper => (format!("{name} (m)"), LENGTH),
                Some('g') if paper => (format!("{name} (m/s²)"), GRAVITY),
                _ => (name.clone(), PARAMETER),
            };
            let mut edited = value;
            ui.label(label).on_hover_text(hover);
            let field = if paper {
                DragValue::new(&mut edited).speed(0.01).range(0.01..=100.0)
            } else {
                DragValue::new(&mut edited).speed(0.01 * value.abs().max(0.1))
            };
            ui.add(field).on_hover_text(hover);
            ui.end_row();
            if edited != value {
                match system.with_parameter(&name, edited) {
                    Ok(changed) => system = changed,
                    Err(e) => {
                        ui.label(
                            RichText::new(e.to_string())
                                .color(ui.visuals().error_fg_color)
                                .small(),
                        );
                        ui.end_row();
                    }
                }
            }
        }
        const FRICTION: &str = "D: the plant's natural friction at this joint, torque per unit of ∂H/∂p (the joint velocity), N·m·s. The controller u(x) accounts for it; the closed loop's damping is D + R2";
        let mut damping = system.damping().clone();
        for i in 0..n {
            ui.label(format!("D[{},{}]", i + 1, i + 1))
                .on_hover_text(FRICTION);
            ui.add(
                DragValue::new(&mut damping[(i, i)])
                    .speed(0.01)
                    .range(0.0..=10.0),
            )
            .on_hover_text(FRICTION);
            ui.end_row();
        }
        if &damping != system.damping() {
            // A diagonal D in [0, 10] is always symmetric PSD.
            let _: Result<(), _> = system.set_damping(damping);
        }
    });
    if system != state.settings.system {
        state.set_system(system);
    }
}
