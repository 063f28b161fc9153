//! The guided lessons (issue 14): a short sequence, each a design to load
//! and run and a caption on what to look at. Data and progress only, no
//! drawing: `ExplorerState::start_lesson` applies a lesson through the
//! state's actions, `lessons_panel` draws it, `share` makes it a link.

use nidapbc_core::design::Design;
use nidapbc_core::plant::System;
use nidapbc_core::plant_file::FilePlant;

use super::presets::{Preset, UnderPreset, PRESETS, UNDER_PRESETS};
use nidapbc_session::slice::{MapKind, Slice};

/// What a lesson changes in its preset's design (`None`: the preset's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignChange {
    /// The diagonal of `J1`, one entry per joint (the rest of `J1` zero).
    pub j1_diagonal: Option<&'static [f64]>,
    pub c: Option<f64>,
}

impl DesignChange {
    pub const NONE: Self = Self {
        j1_diagonal: None,
        c: None,
    };

    /// `design` with this change.
    pub fn applied_to(&self, design: &Design) -> Design {
        let mut changed = design.clone();
        if let Some(diagonal) = self.j1_diagonal {
            let n = changed.dof().min(diagonal.len());
            changed.j1.fill(0.0);
            for (i, value) in diagonal.iter().enumerate().take(n) {
                changed.j1[(i, i)] = *value;
            }
        }
        if let Some(c) = self.c {
            changed.c = c;
        }
        changed
    }

    /// The change in words, e.g. "J1 = -1, c = 1" (empty for none).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        match self.j1_diagonal {
            Some([value]) => parts.push(format!("J1 = {value}")),
            Some(diagonal) => {
                let entries: Vec<String> = diagonal.iter().map(f64::to_string).collect();
                parts.push(format!("J1 = diag({})", entries.join(", ")));
            }
            None => {}
        }
        if let Some(c) = self.c {
            parts.push(format!("c = {c}"));
        }
        parts.join(", ")
    }
}

/// One lesson: where it starts, what it changes, what the caption says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lesson {
    pub title: &'static str,
    /// What the lesson shows and why, in a few sentences.
    pub caption: &'static str,
    /// Where to look on the screen, and what to try.
    pub look_at: &'static str,
    /// The paper's case the lesson loads first.
    pub preset: Preset,
    /// Applied after the preset, through the design action: a design the
    /// explorer refuses is refused here too (lesson 4).
    pub change: DesignChange,
    pub slice: Slice,
    pub map_kind: MapKind,
    /// A plant file the lesson trains instead of the preset's plant (and
    /// opens in the plant editor).
    pub plant: Option<&'static str>,
    /// An underactuated plant the lesson opens (the underactuated mode,
    /// training from the seed); the paper's session keeps `preset`.
    pub under: Option<UnderPreset>,
    /// The closed loop on a real plant of this mismatch δ, the digital
    /// loop at its defaults (`None`: on the model's plant).
    pub real_plant: Option<f64>,
}

impl Lesson {
    /// The lesson's own plant, if it has one.
    pub fn plant_system(&self) -> Option<System> {
        let plant = FilePlant::from_toml(self.plant?).ok()?;
        System::from_file(plant).ok()
    }

    /// The design the lesson asks for.
    pub fn design(&self) -> Design {
        let design = match self.plant_system() {
            Some(system) => Design::default_for(&system),
            None => self.preset.settings().1,
        };
        self.change.applied_to(&design)
    }

    /// What the lesson loads, in words.
    pub fn loads(&self) -> String {
        if let Some(under) = self.under {
            return format!(
                "the {} in the underactuated mode",
                under.label.to_lowercase()
            );
        }
        if let Some(system) = self.plant_system() {
            return format!("the plant file \"{}\" in the plant editor", system.title());
        }
        let change = self.change.describe();
        if change.is_empty() {
            self.preset.label.to_string()
        } else {
            format!("{}, then {change}", self.preset.label)
        }
    }
}

const PENDULUM_J1_NEG_HALF: Preset = PRESETS[0];
const PENDULUM_J1_ONE: Preset = PRESETS[1];
const DOUBLE_PENDULUM_J1_ONE: Preset = PRESETS[3];
const ACROBOT: UnderPreset = UNDER_PRESETS[3];

/// The lessons in order. Text in the proportional font's glyphs (a test
/// checks): `^T` and `^-1` rather than superscripts it lacks.
pub const LESSONS: [Lesson; 10] = [
    Lesson {
        title: "The neural controller against the baseline",
        caption: "The paper's first case: a pendulum to be held sideways at q* = π/2 (90°), with J1 = −0.5. \
            A network learns the added energy H_a, so that the desired energy H_d = H + H_a has its minimum \
            at x* = (q*, 0); the controller u(x) is read off H_d. Beside it runs the analytical baseline: \
            it cancels gravity and adds a spring G_d and a damper K_v (potential compensation, J_a = 0). \
            Both start from the same state, at rest, 144° from q*.",
        look_at: "Loss (top right): the white total falls as each residual falls; matching (red) is the one \
            that makes the controller exist. Closed loop (bottom left): the neural pendulum (left) and the \
            baseline (right) should come to rest on the grey outline at q*; both restart every 12 s, the neural \
            one with the controller learnt so far. Diagnostics (right): the solved check turns its criteria \
            to PASS one by one as training goes on.",
        preset: PENDULUM_J1_NEG_HALF,
        change: DesignChange::NONE,
        slice: Slice::Q1Q2,
        map_kind: MapKind::Energy,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "What J1 does to the kinetic energy",
        caption: "The same pendulum with J1 = 1.0. The matching equation (1 + J1) ∂H_d/∂p = ∂H/∂p fixes how \
            H_d depends on the momentum: with a = 1 + J1, the kinetic part of H_d is p²/(2 a m l²). The closed \
            loop moves like a pendulum of inertia m l²/a: a = 2 halves the inertia, lesson 1's a = 0.5 doubled \
            it (the paper: \"changing the closed-loop inertia by a factor of two\"). The potential part of H_d \
            is left to the network.",
        look_at: "The H_d map (top left, q across, p up): the well is flatter along p than in lesson 1 \
            (curvature 1/(a m l²) = 0.5 instead of 2). q(t) and p(t) (bottom right) and the settling table in \
            Diagnostics: how fast the neural loop settles against the baseline; Back shows lesson 1 again. \
            Under the c slider: \"reachable c\" changed too (Lyapunov ≤ 0.5, it was 2). Try it: drag J1 \
            between −0.5 and 1; training goes on from the current weights.",
        preset: PENDULUM_J1_ONE,
        change: DesignChange::NONE,
        slice: Slice::Q1Q2,
        map_kind: MapKind::Energy,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "A c the design cannot reach",
        caption: "J1 = 1.0 as in lesson 2, but c = 1.0. c is a margin: the Lyapunov residual asks every \
            eigenvalue of the Hessian of H_d to be at least c, the transient residual asks every mode of F_d \
            to decay at least as fast as e^(−c t). The matching equation already fixes ∂²H_d/∂p² = 1/(a m l²) \
            = 0.5, below c: no H_d makes both the Lyapunov and the matching residual zero, so training settles \
            on a compromise between them.",
        look_at: "Diagnostics, Design feasibility: the warning that c exceeds the p-curvature the matching \
            equation fixes. Under the c slider: \"reachable c: … Lyapunov ≤ 0.500\". Loss: lyap (purple) and \
            matching (red) stop falling and stay far above zero. Solved check: the matching error stays above \
            1 %: even if the pendulum reaches x*, it is not the closed loop the design asked for. Move c below \
            0.5 and both residuals fall again.",
        preset: PENDULUM_J1_ONE,
        change: DesignChange {
            j1_diagonal: None,
            c: Some(1.0),
        },
        slice: Slice::Q1Q2,
        map_kind: MapKind::Lyapunov,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "A singular I + J1 is refused",
        caption: "The lesson loads J1 = −0.5, then asks for J1 = −1. Then I + J1 = 0, and the matching \
            equation (I + J1) ∂H_d/∂p = ∂H/∂p reads 0 = p/(m l²): no H_d satisfies it, so no controller \
            exists for this design, whatever the network learns. The explorer refuses such a design before \
            training on it.",
        look_at: "Diagnostics (right): \"Refused: infeasible design: I + J1 is singular …\" in red. The J1 \
            slider shows −1, but the trainer keeps the last feasible design (J1 = −0.5) and its weights, and \
            training pauses; the pendulums go on under that model. Drag J1 back to −0.5 and training resumes \
            where it stopped.",
        preset: PENDULUM_J1_NEG_HALF,
        change: DesignChange {
            j1_diagonal: Some(&[-1.0]),
            c: None,
        },
        slice: Slice::Q1Q2,
        map_kind: MapKind::Energy,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "The double pendulum's energy slices",
        caption: "Two links: the state (q1, q2, p1, p2) has four dimensions, and the map shows a 2-D slice \
            of H_d through x*. This is the paper's case J1 = diag(1.0) with c = 0.15: the matching equation \
            fixes the p-Hessian of H_d to (I + J1)^-1 M(q)^-1, whose smallest eigenvalue over Ω is 0.19, so c \
            must stay below it. Shown: the slice (q1, p1) with q2 = q2*, p2 = 0, the bowl along the first \
            joint and its momentum.",
        look_at: "Landscape (top left): the menu after the map kinds picks the slice. (q1, p1) shows the \
            kinetic part: its curvature along p1 is the one the matching equation fixed. (q1, q2) at p = 0 \
            shows the potential part, close to ½ (q − q*)^T G_d (q − q*), the stiffness the complementary \
            residual asks for. White lines: closed-loop runs seen in the slice; dots: the animated pendulums.",
        preset: DOUBLE_PENDULUM_J1_ONE,
        change: DesignChange::NONE,
        slice: Slice::Q1P1,
        map_kind: MapKind::Energy,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "A J1 the matching equation cannot solve",
        caption: "The double pendulum with J1 = diag(−0.5, 1.0): each joint gets a different factor. The \
            links are coupled (M(q) has off-diagonal terms), so (I + J1)^-1 M(q)^-1 is not symmetric, and a \
            matrix that is not symmetric is the Hessian of no function: no H_d solves the matching equation \
            exactly, whatever the network. c = 0.15 stays reachable; it is J1 that fails.",
        look_at: "Diagnostics, Design feasibility: the warning that (I + J1)^-1 M(q)^-1 is not symmetric. \
            Landscape, matching residual map on the (q1, p1) slice: bright where matching fails, away from \
            p = 0. Loss: matching (red) stalls far above the other cases. Solved check: the matching error \
            stays above 1 %. Equal diagonal entries (lesson 5) make it symmetric again.",
        preset: DOUBLE_PENDULUM_J1_ONE,
        change: DesignChange {
            j1_diagonal: Some(&[-0.5, 1.0]),
            c: Some(0.15),
        },
        slice: Slice::Q1P1,
        map_kind: MapKind::Matching,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "How far does it reach? Basins and the region H_d proves",
        caption: "The solved check tries eight initial states. The basins map tries every cell of a grid over             Ω: from each, the real plant runs under the neural controller and under the baseline, and the cell             is coloured by which of them bring it to x*. The Lyapunov region estimate asks what H_d itself             guarantees: the largest part of {H_d ≤ l} around x* in which H_d does not rise along the closed             loop. A run that starts inside it cannot leave it.",
        look_at: "The basins map (top left): green where both controllers reach x*, blue only the neural one,             orange only the baseline. The red contour is the neural region estimate, the dashed white one the             baseline's; Diagnostics, at the bottom, gives their size. Then set a torque limit of a few N·m             under the closed loop (gravity needs 9.81 N·m at q*): the basins shrink, and the region stops             where the motors cannot hold the pendulum.",
        preset: PENDULUM_J1_ONE,
        change: DesignChange::NONE,
        slice: Slice::Q1Q2,
        map_kind: MapKind::Basin,
        plant: None,
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "A plant of your own: a pendulum on a torsion spring",
        caption: "Any mechanical plant is three things: its inertia M(q), its potential energy V(q) and \
            where the motors act. The plant editor takes them as formulas. This lesson's plant is the \
            pendulum of lesson 1 with a torsion spring at the pivot: the same M = m l^2, and a potential \
            with a second term, k/2 (q - q0)^2, the spring's energy. Held at q* = π/2 the motor now fights \
            gravity and the spring. Nothing else changes: the method reads M and V, and the network \
            learns H_a for this plant.",
        look_at: "The plant editor (the window with the formulas): the potential has the spring term; k and \
            q0 are parameters like m, l and g. Break a formula (delete a parenthesis, type a name that is \
            not a parameter) and the error appears under it, with its column; Use this plant stays off \
            until it is fixed. Drag k: training goes on from the current weights. The closed loop and the \
            solved check work as for the paper's pendulum.",
        preset: PENDULUM_J1_NEG_HALF,
        change: DesignChange::NONE,
        slice: Slice::Q1Q2,
        map_kind: MapKind::Energy,
        plant: Some(include_str!("../plants/torsion_pendulum.toml")),
        under: None,
        real_plant: None,
    },
    Lesson {
        title: "What does the network buy over LQR?",
        caption: "The acrobot: two links, a motor at the elbow only, both links to be held upright. With one \
            input for two joints the controller cannot add just any energy: the closed-loop energy \
            H_d = ½ p^T M_d(q)^-1 p + V_d(q) must solve the matching PDEs along the direction the motor \
            cannot push, and nobody writes their solution down for the acrobot. The network learns M_d(q) \
            and V_d(q). The baseline is LQR on the plant linearised at x*. Training starts from the one \
            constant M_d, curvature of V_d at x* and damping K_v whose law linearises to LQR's closed loop, \
            and holds them there: near x* the two controllers are the same, and both settle from small \
            offsets in about 2 s. Away from it they differ. Measured (docs/MEASUREMENTS.md): the neural law \
            brings 10 to 11 % of the q-plane at rest to x*, LQR 6 %. That is what the network buys: H_d is \
            a Lyapunov function of the nonlinear plant (it falls along every run, and its sublevel sets \
            bound where a run can go), the law is passive with a damping K_v an engineer can read, and the \
            design does not rest on the linearisation alone.",
        look_at: "Training (Gauss-Newton) takes one to four minutes natively, longer in the browser; the \
            check runs when it stops. Solved check (right): the linearised closed loop's slowest mode, max \
            Re λ, neural against LQR, and each run's settling time for both. The maps: V_d over q (left), \
            the smallest eigenvalue of the learned M_d (middle: it must stay positive), and with \"basins\" \
            ticked, the basins of the last check, neural against LQR. Closed loop: both arms from the same \
            offset.",
        preset: PENDULUM_J1_NEG_HALF,
        change: DesignChange::NONE,
        slice: Slice::Q1Q2,
        map_kind: MapKind::Energy,
        plant: None,
        under: Some(ACROBOT),
        real_plant: None,
    },
    Lesson {
        title: "The model is not the machine",
        caption: "Every lesson so far ran the controller on the very plant it was designed for, with exact, \
            continuous state feedback. A rig differs: its masses and lengths are known to a few per cent, \
            the controller runs at a sample rate on encoder readings, and its velocities are differences of \
            those readings. Here both pendulums run on a real plant whose parameters are the model's within \
            ±5 %, through a digital controller at 200 Hz with 4096-count encoders; both laws keep the \
            nominal model. Neither has integral action: H_d's minimum is where the model's gravity is \
            balanced, not the real plant's, so the mismatch moves the rest point off x*, for both. The \
            robustness sweep asks the engineer's question over many draws: at what mismatch does every \
            run still end within the solved check's tolerance of x*, and what do the runs cost?",
        look_at: "The closed loop (bottom): the rest points sit off the grey outline of q*. Raise the \
            mismatch, press New draw, lower the rate to 50 Hz or tick the delay. Diagnostics (right), \
            Robustness: the share of runs that reach x* against δ and their median cost, neural against \
            baseline, and the margin read off those points (nidapbc robust bisects it with 200 draws: a \
            few tenths of a per cent for both, docs/MEASUREMENTS.md). Try a torque limit too.",
        preset: PENDULUM_J1_ONE,
        change: DesignChange::NONE,
        slice: Slice::Q1Q2,
        map_kind: MapKind::Energy,
        plant: None,
        under: None,
        real_plant: Some(0.05),
    },
];

/// Which lesson is open (`Session::lesson`; `None`: no lesson started).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LessonProgress {
    /// Into [`LESSONS`], from 0.
    pub index: usize,
}

impl LessonProgress {
    pub fn lesson(&self) -> Option<&'static Lesson> {
        LESSONS.get(self.index)
    }

    /// The number shown, from 1.
    pub fn number(&self) -> usize {
        self.index + 1
    }

    /// The lesson before this one, if any.
    pub fn previous(&self) -> Option<usize> {
        self.index.checked_sub(1)
    }

    /// The lesson after this one, if any.
    pub fn next(&self) -> Option<usize> {
        (self.index + 1 < LESSONS.len()).then_some(self.index + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nidapbc_core::design::DesignError;

    #[test]
    fn every_lesson_fits_its_system() {
        for lesson in &LESSONS {
            let (system, _, _) = lesson.preset.settings();
            let design = lesson.design();
            assert_eq!(design.dof(), system.dof(), "{}", lesson.title);
            if let Some(diagonal) = lesson.change.j1_diagonal {
                assert_eq!(diagonal.len(), system.dof(), "{}", lesson.title);
            }
        }
    }

    /// Each lesson shows what its caption says: lesson 3 is past the
    /// Lyapunov bound, lesson 4 refused, lesson 6 has no matching solution,
    /// the others are clean.
    #[test]
    fn the_lessons_designs_are_what_their_captions_say() {
        for (index, lesson) in LESSONS.iter().enumerate() {
            let (system, _, _) = lesson.preset.settings();
            let design = lesson.design();
            let warnings: Vec<String> = design
                .warnings(&system)
                .into_iter()
                .map(|w| w.message)
                .collect();
            match index {
                2 => {
                    assert_eq!(warnings.len(), 1, "{warnings:?}");
                    assert!(warnings[0].contains("f_lyap and f_matching conflict"));
                }
                3 => assert!(matches!(
                    design.validate(&system),
                    Err(DesignError::SingularInterconnection { .. })
                )),
                5 => {
                    assert_eq!(warnings.len(), 1, "{warnings:?}");
                    assert!(warnings[0].contains("not symmetric"));
                }
                _ => {
                    assert_eq!(design.validate(&system), Ok(()), "{}", lesson.title);
                    assert!(warnings.is_empty(), "{}: {warnings:?}", lesson.title);
                }
            }
        }
    }

    #[test]
    fn progress_steps_through_the_lessons() {
        let first = LessonProgress { index: 0 };
        assert_eq!((first.previous(), first.next()), (None, Some(1)));
        assert_eq!(first.number(), 1);
        let last = LessonProgress {
            index: LESSONS.len() - 1,
        };
        assert_eq!(last.next(), None);
        assert_eq!(last.previous(), Some(LESSONS.len() - 2));
        assert!(LessonProgress {
            index: LESSONS.len()
        }
        .lesson()
        .is_none());
    }

    #[test]
    fn changes_are_described() {
        assert_eq!(LESSONS[0].loads(), "Pendulum, J1 = -0.5");
        assert_eq!(LESSONS[3].loads(), "Pendulum, J1 = -0.5, then J1 = -1");
        assert_eq!(LESSONS[5].change.describe(), "J1 = diag(-0.5, 1), c = 0.15");
        assert_eq!(LESSONS[8].loads(), "the acrobot in the underactuated mode");
        assert_eq!(
            LESSONS[8].under.map(|p| p.plant().title()),
            Some("Acrobot".into())
        );
    }

    /// The default fonts draw every character of the lessons' text.
    #[test]
    fn the_lessons_text_has_glyphs() {
        let texts = LESSONS
            .iter()
            .flat_map(|l| [l.title, l.caption, l.look_at])
            .collect::<Vec<_>>();
        let missing = crate::widgets::missing_glyphs(&texts, &egui::FontId::proportional(13.0));
        assert!(missing.is_empty(), "no glyph for {missing:?}");
    }
}
