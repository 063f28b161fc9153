//! The "Method" window: the method on one page, for a control student, in
//! egui text (Unicode maths, equations in monospace). docs/METHOD.md,
//! shorter, in its sections and their numbers (the hover texts cite them);
//! keep the two consistent.

use egui::{Context, Id, RichText, Ui};

/// A piece of a section.
enum Block {
    /// Prose, wrapped (the proportional font).
    Text(&'static str),
    /// Equations, one per line, not wrapped (the monospace font).
    Math(&'static str),
    /// Residuals of the loss: (name, formula, why it is there).
    Residuals(&'static [(&'static str, &'static str, &'static str)]),
    /// A symbol (monospace) and what it is.
    Terms(&'static [(&'static str, &'static str)]),
}

struct Section {
    title: &'static str,
    blocks: &'static [Block],
}

const SECTIONS: &[Section] = &[
    Section {
        title: "1. The plant, in port-Hamiltonian form",
        blocks: &[
            Block::Text(
                "The state is x = (q, p): joint angles q and momenta p = M(q) dq/dt, with M(q) the mass \
                 matrix. H is the total energy, kinetic plus potential U(q). Every joint has a motor giving \
                 a torque u (fully actuated); D is the natural friction.",
            ),
            Block::Math(
                "H(q, p) = ½ p⊤ M(q)⁻¹ p + U(q)\n\
                 \n\
                 dq/dt =  ∂H/∂p\n\
                 dp/dt = −∂H/∂q − D ∂H/∂p + u\n\
                 \n\
                 dx/dt = (J − R) ∇H + g u\n\
                 \n\
                 J = ⎡  0  I ⎤   R = ⎡ 0  0 ⎤   g = ⎡ 0 ⎤\n    \
                     ⎣ −I  0 ⎦       ⎣ 0  D ⎦       ⎣ I ⎦",
            ),
            Block::Text("Pendulum: M = m l², U = m g l (1 − cos q). Double pendulum (absolute link angles):"),
            Block::Math(
                "M(q) = ⎡ (m1+m2) l1²          m2 l1 l2 cos(q1−q2) ⎤\n       \
                        ⎣ m2 l1 l2 cos(q1−q2)  m2 l2²              ⎦\n\
                 U(q) = (m1+m2) g l1 (1 − cos q1) + m2 g l2 (1 − cos q2)",
            ),
            Block::Text(
                "Left alone the plant rests hanging down (q = 0, where U is smallest). The goal: make it rest \
                 at a chosen x* = (q*, 0), for example sideways at q* = π/2.",
            ),
        ],
    },
    Section {
        title: "2. IDA-PBC: choose the closed loop, then find the controller",
        blocks: &[
            Block::Text(
                "Interconnection and Damping Assignment asks for a controller under which the closed loop is \
                 again port-Hamiltonian, with a desired energy H_d whose minimum is at x*:",
            ),
            Block::Math(
                "dx/dt = (J_d − R_d) ∇H_d = F_d ∇H_d\n\
                 \n\
                 J_d = ⎡ 0            I + J1 ⎤   R_d = ⎡ 0  0      ⎤\n      \
                       ⎣ −(I + J1)⊤   J2     ⎦         ⎣ 0  D + R2 ⎦\n\
                 \n\
                 dH_d/dt = −(∂H_d/∂p)⊤ (D + R2) ∂H_d/∂p ≤ 0",
            ),
            Block::Text(
                "So the desired energy can only fall, and x* is stable (asymptotically when the damping \
                 reaches every mode). F = J − R is the plant's own matrix. The design parameters, the \
                 sliders of the explorer:",
            ),
            Block::Terms(&[
                (
                    "J1 (n×n)",
                    "couples position and momentum differently from the plant: reshapes the kinetic part of \
                     H_d. I + J1 must be invertible (the design is refused otherwise).",
                ),
                ("J2 = −J2⊤", "exchanges energy between the joints without losing it."),
                ("R2(x) ≽ 0", "the damping the controller injects; learnt by a network (section 3)."),
                (
                    "c > 0",
                    "a margin: the eigenvalues of F_d must have real part ≤ −c (the transient condition), \
                     those of the Hessian of H_d must be ≥ c (the Lyapunov condition). Larger c asks for \
                     faster convergence, but a design can reach it only up to the bounds of section 4.",
                ),
                ("λ ≥ 0", "the weight of the complementary residual (section 4)."),
                (
                    "G_d ≻ 0",
                    "the stiffness the complementary residual asks of H_d around q*; also the baseline's \
                     spring.",
                ),
                ("K_v ≽ 0", "the damping gain of the analytical baseline (section 6)."),
                (
                    "Ω",
                    "the box of states where the conditions are imposed (the collocation points are drawn in \
                     it) and where the solved check measures.",
                ),
                ("x* = (q*, 0)", "the state to stabilise."),
            ]),
            Block::Text(
                "The matching equation. A controller exists exactly when the motors can produce the chosen \
                 closed loop. They act only on dp/dt; the equation for dq/dt cannot be changed, so the two \
                 must agree there:",
            ),
            Block::Math(
                "g⟂ F_d ∇H_d = g⟂ F ∇H,   g⟂ = (I  0)\n\
                 \n\
                 ⇔   (I + J1) ∂H_d/∂p = ∂H/∂p",
            ),
            Block::Text(
                "For a fully actuated plant this fixes only how H_d depends on p: its p-Hessian must be \
                 (I + J1)^-1 M(q)^-1. On the pendulum with J1 = a − 1, H_d has the momentum curvature \
                 1/(a m l²), as if the inertia were m l²/a. A solution exists only where (I + J1)^-1 M(q)^-1 \
                 can be the Hessian of one function (it must be symmetric); for other J1 the matching \
                 residual cannot reach zero, and the check shows it.",
            ),
        ],
    },
    Section {
        title: "3. The networks: H_d = H + H_a",
        blocks: &[
            Block::Math(
                "H_d(x) = H(x) + H_a(θ; x)\n\
                 H_a : 2n → 20 → 20 → 20 → 1   (tanh hidden layers)\n\
                 R2(x) = L(x) L(x)⊤ + εI,   ε = 10⁻³",
            ),
            Block::Text(
                "A network with weights θ learns the added energy H_a. A second network gives the injected \
                 damping R2 from its n(n+1)/2 outputs, filled into a lower-triangular L: positive definite by \
                 construction. All derivatives (of H_a in x, of everything in θ) are exact.",
            ),
        ],
    },
    Section {
        title: "4. The loss: one residual per condition",
        blocks: &[
            Block::Text(
                "Each mean is over the N collocation points x_k drawn in Ω. A residual is zero exactly when \
                 its condition holds there; training drives all of them down together.",
            ),
            Block::Residuals(&[
                (
                    "matching",
                    "f_matching = mean ‖(I + J1) ∂H_d/∂p − ∂H/∂p‖²",
                    "the controller must exist (the matching equation, section 2)",
                ),
                (
                    "equilibrium",
                    "f_eq = ‖∇H_d(x*)‖² + H_d(x*)² + mean max(0, −H_d(x_k))",
                    "x* must be a stationary point of H_d, with H_d(x*) = 0 and H_d ≥ 0 elsewhere",
                ),
                (
                    "Lyapunov",
                    "f_lyap = mean Σ_i max(0, c − μ_i(∇²H_d(x_k)))",
                    "every eigenvalue μ_i of the Hessian of H_d at least c: H_d convex with margin c, \
                     so x* is a strict minimum",
                ),
                (
                    "transient, damping",
                    "f_damping = mean Σ_i max(0, c + Re σ_i(F_d(x_k)))",
                    "every mode σ_i of F_d decays at least as fast as e^(−c t)",
                ),
                (
                    "transient, harmonic",
                    "f_harmonic = mean ‖Im σ(F_d(x_k))‖",
                    "no oscillation: drives R2 towards critical damping",
                ),
                (
                    "complementary",
                    "f_comp = mean ‖G_d (q_k − q*) − ∂H_d/∂q(x_k)‖²",
                    "a stiffness G_d around q*: the matching equation leaves the potential part of H_d free",
                ),
            ]),
            Block::Math("L = f_damping + f_harmonic + f_eq + f_lyap + f_matching + λ f_comp"),
            Block::Text(
                "On the double pendulum, f_comp and f_lyap are evaluated at p = 0 by default (Advanced): every \
                 exact solution of the matching equation has a q-gradient that grows like |p|² and is not \
                 convex at large |p|, which these two would forbid.",
            ),
            Block::Text("Which c a design can reach:"),
            Block::Math(
                "transient:  c ≤ |det(I + J1)|^(1/n)          (pendulum: c ≤ a = 1 + J1)\n\
                 Lyapunov:   c ≤ min_q λ_min((I + J1)⁻¹ M(q)⁻¹)",
            ),
            Block::Text(
                "The first is the fastest decay any damping can give F_d; the second is the p-curvature the \
                 matching equation fixes. Beyond these bounds the residuals conflict: training warns \
                 (Diagnostics, Design feasibility) and goes on. Both bounds are shown under the c slider. \
                 For the double pendulum with J1 = diag(1) the Lyapunov bound is 0.19, hence its c = 0.15.",
            ),
            Block::Text(
                "How it is minimised: the transient residuals depend only on the R2 network, which Adam \
                 trains throughout. H_a gets a short Adam warm-up, then Gauss-Newton (Levenberg-Marquardt) \
                 on the squared residuals; the paper's L-BFGS stays selectable.",
            ),
        ],
    },
    Section {
        title: "5. The controller u(x)",
        blocks: &[
            Block::Math(
                "u(x) = −(I + J1)⊤ ∂H_d/∂q + (J2 − D − R2) ∂H_d/∂p\n       \
                        + ∂H/∂q + D ∂H/∂p",
            ),
            Block::Text("Where the matching equation holds, the real plant under u follows the chosen closed loop:"),
            Block::Math("dx/dt = F_d ∇H_d"),
            Block::Text(
                "The explorer simulates the real plant under u (RK4, dt = 0.01 s), not the target system.",
            ),
        ],
    },
    Section {
        title: "6. The analytical baseline",
        blocks: &[
            Block::Text(
                "Pure potential-energy compensation (J_a = 0): cancel gravity, add a spring G_d around q* and \
                 a damper K_v, critically damped for each joint alone. The explorer shows it beside the \
                 neural controller (dashed in the plots).",
            ),
            Block::Math(
                "u⁰(x) = ∂U/∂q − G_d (q − q*) − K_v M(q)⁻¹ p\n\
                 K_v = 2 √(G_d M(q*))   per axis",
            ),
        ],
    },
    Section {
        title: "7. What \"solved\" means",
        blocks: &[
            Block::Text(
                "The solved check measures on a grid over Ω that is not the training set (61 × 61 states for \
                 the pendulum, 13 per axis in 4-D for the double pendulum), and in closed-loop runs of the \
                 real plant. It passes when all four criteria hold:",
            ),
            Block::Terms(&[
                (
                    "Matching",
                    "the RMS of (I + J1) ∂H_d/∂p − ∂H/∂p over the grid, relative to the RMS of ∂H/∂p, is \
                     below 1 %.",
                ),
                (
                    "Equilibrium",
                    "the gradient of H_d at x* is below 10^-3 in norm, and the grid point where H_d is \
                     smallest lies within one grid cell of x*.",
                ),
                (
                    "Lyapunov",
                    "H_d(x) > H_d(x*) at every other grid point, and the Hessian of H_d at x* is positive \
                     definite.",
                ),
                (
                    "Closed loop",
                    "from each initial state of a set spread over Ω, the real plant under u ends within 0.01 \
                     of x* after 20 s (pendulum) or 30 s (double pendulum).",
                ),
            ]),
            Block::Text(
                "The Diagnostics panel runs it live on snapshots of the model; nidapbc check runs it on a \
                 weights file. The same sections, with the reasons: docs/METHOD.md.",
            ),
        ],
    },
    Section {
        title: "8. How far it reaches: basins and the region estimate",
        blocks: &[
            Block::Text(
                "Basins of attraction (the \"basins\" map, nidapbc basin): from every cell of a grid over a \
                 slice of Ω the real plant runs under each controller, with the torque limit if set; a cell \
                 is in the basin if its run ends within 0.01 of x* and stays there. A measurement, cell by \
                 cell, over a finite horizon.",
            ),
            Block::Math("dH_d/dt = (∇H_d)^T dx/dt,   dx/dt = F ∇H + g u(x)   (the real plant)"),
            Block::Text(
                "The Lyapunov region estimate: the largest level l such that the part of {H_d ≤ l} around x* \
                 lies inside Ω and H_d does not rise along the real closed loop at any point of a grid finer \
                 than the check's (or, where it does, is lower again 0.5 s later); then tested by runs from \
                 its edge. A run that starts inside stays inside, and ends at x* when the damping acts on \
                 every momentum. It is an estimate: nothing is checked between grid points. For the neural \
                 controller the matching error makes dH_d/dt slightly positive near p = 0, and a torque \
                 limit makes it positive where the motor saturates; outside the region the controller may \
                 still work (the basins show where), H_d just does not prove it.",
            ),
        ],
    },
];

fn open_id() -> Id {
    Id::unique("method_window_open")
}

fn is_open(ctx: &Context) -> bool {
    ctx.data(|d| d.get_temp::<bool>(open_id()).unwrap_or(false))
}

fn set_open(ctx: &Context, open: bool) {
    ctx.data_mut(|d| d.insert_temp(open_id(), open));
}

/// The button that opens and closes the window.
pub fn method_button_ui(ui: &mut Ui) {
    let open = is_open(ui.ctx());
    if ui
        .selectable_label(open, "Method")
        .on_hover_text(
            "The method on one page: the plant, the matching equation, the desired energy H_d, the \
             controller u(x), every residual of the loss and why, the design parameters, and what \
             \"solved\" means",
        )
        .clicked()
    {
        set_open(ui.ctx(), !open);
    }
}

/// The window, when open.
pub fn method_window_ui(ctx: &Context) {
    let mut open = is_open(ctx);
    if !open {
        return;
    }
    // Beside the controls panel, so that its buttons stay in reach.
    let screen = ctx.content_rect();
    egui::Window::new("The method: Neural IDA-PBC")
        .id(Id::unique("method_window"))
        .open(&mut open)
        .default_pos(screen.left_top() + egui::vec2(330.0, 40.0))
        .default_width(600.0)
        .default_height(640.0)
        .scroll([true, true])
        .show(ctx, |ui| {
            ui.label(
                "Total energy shaping with Neural IDA-PBC (Sánchez-Escalonilla, Reyes-Báez, \
                 Jayawardhana, L4DC 2022), for a control student.",
            );
            for section in SECTIONS {
                egui::CollapsingHeader::new(RichText::new(section.title).strong())
                    .default_open(true)
                    .show(ui, |ui| {
                        for block in section.blocks {
                            block_ui(ui, block);
                        }
                    });
            }
        });
    set_open(ctx, open);
}

fn math_ui(ui: &mut Ui, text: &str) {
    ui.add(egui::Label::new(RichText::new(text).monospace()).wrap_mode(egui::TextWrapMode::Extend));
}

fn block_ui(ui: &mut Ui, block: &Block) {
    match block {
        Block::Text(text) => {
            ui.label(*text);
        }
        Block::Math(text) => {
            egui::Frame::group(ui.style()).show(ui, |ui| math_ui(ui, text));
        }
        Block::Residuals(rows) => {
            for (name, formula, why) in *rows {
                ui.label(RichText::new(*name).strong());
                ui.indent(*name, |ui| {
                    math_ui(ui, formula);
                    ui.label(format!("why: {why}"));
                });
            }
        }
        Block::Terms(rows) => {
            egui::Grid::new("method_terms")
                .num_columns(2)
                .striped(true)
                .show(ui, |ui| {
                    for (term, meaning) in *rows {
                        math_ui(ui, term);
                        ui.label(*meaning);
                        ui.end_row();
                    }
                });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::widgets::missing_glyphs;
    use egui::FontId;

    /// Every character has a glyph in the font it is drawn in (egui's
    /// default fonts lack e.g. the superscript T and ⪰).
    #[test]
    fn the_default_fonts_draw_every_character() {
        let (mut prose, mut maths): (Vec<&str>, Vec<&str>) = (vec![], vec![]);
        for section in SECTIONS {
            prose.push(section.title);
            for block in section.blocks {
                match block {
                    Block::Text(text) => prose.push(*text),
                    Block::Math(text) => maths.push(*text),
                    Block::Residuals(rows) => {
                        for (name, formula, why) in *rows {
                            prose.extend([*name, *why]);
                            maths.push(*formula);
                        }
                    }
                    Block::Terms(rows) => {
                        for (term, meaning) in *rows {
                            maths.push(*term);
                            prose.push(*meaning);
                        }
                    }
                }
            }
        }
        let prose_missing = missing_glyphs(&prose, &FontId::proportional(13.0));
        assert!(prose_missing.is_empty(), "prose: {prose_missing:?}");
        let maths_missing = missing_glyphs(&maths, &FontId::monospace(13.0));
        assert!(maths_missing.is_empty(), "maths: {maths_missing:?}");
    }

    /// The matrices line up: their lines use only glyphs of the monospace
    /// font itself (a fallback font's glyph has another width).
    #[test]
    fn matrices_use_monospace_glyphs_only() {
        let matrix_lines: Vec<&str> = SECTIONS
            .iter()
            .flat_map(|section| section.blocks)
            .filter_map(|block| match block {
                Block::Math(text) => Some(text.lines().filter(|l| l.contains(['⎡', '⎣']))),
                _ => None,
            })
            .flatten()
            .collect();
        assert!(matrix_lines.len() >= 6, "{matrix_lines:?}");
        let fonts =
            crate::widgets::fonts_of_characters(&matrix_lines, &egui::FontFamily::Monospace);
        let other: Vec<char> = fonts
            .into_iter()
            .filter(|(_, names)| names.first().map(String::as_str) != Some("Hack"))
            .map(|(c, _)| c)
            .collect();
        assert!(other.is_empty(), "not in the monospace font: {other:?}");
    }
}
