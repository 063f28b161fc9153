//! The lessons window: the open lesson's caption, what to look at, and
//! Back / Next (each starts that lesson through `ExplorerState::start_lesson`).
//! Also the entry for the windows that teach (this one and the method).

use egui::{Context, Id, RichText, Ui};

use super::lessons::{LessonProgress, LESSONS};
use super::method_window;
use super::share;
use super::state::ExplorerState;

/// The windows over the panels that explain: the method and the lessons.
pub fn teaching_windows_ui(ctx: &Context, state: &mut ExplorerState) {
    method_window::method_window_ui(ctx);
    lessons_window_ui(ctx, state);
}

fn open_id() -> Id {
    Id::unique("lessons_window_open")
}

/// Open unless closed by hand: a lesson started from a link shows at once.
fn is_open(ctx: &Context, state: &ExplorerState) -> bool {
    ctx.data(|d| d.get_temp::<bool>(open_id()))
        .unwrap_or(state.session.lesson.is_some())
}

fn set_open(ctx: &Context, open: bool) {
    ctx.data_mut(|d| d.insert_temp(open_id(), open));
}

/// The button that opens the lessons (from the first, or where they were
/// left).
pub fn lessons_button_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let open = is_open(ui.ctx(), state) && state.session.lesson.is_some();
    let response = ui.selectable_label(open, "Lessons").on_hover_text(format!(
        "{} guided lessons: each loads a design, trains it and says what to look at. Opens where you left off",
        LESSONS.len()
    ));
    if response.clicked() {
        if open {
            set_open(ui.ctx(), false);
        } else {
            if state.session.lesson.is_none() {
                state.start_lesson(0);
            }
            set_open(ui.ctx(), true);
        }
    }
}

fn lessons_window_ui(ctx: &Context, state: &mut ExplorerState) {
    let Some(progress) = state.session.lesson else {
        return;
    };
    let mut open = is_open(ctx, state);
    if !open {
        return;
    }
    // Over the lower part of the diagnostics panel: the sliders and the
    // plots the lessons point to stay in view.
    let screen = ctx.content_rect();
    egui::Window::new("Guided lessons")
        .id(Id::unique("lessons_window"))
        .open(&mut open)
        .default_width(330.0)
        .default_pos(screen.right_bottom() + egui::vec2(-344.0, -400.0))
        .show(ctx, |ui| lesson_ui(ui, state, progress));
    set_open(ctx, open);
}

fn lesson_ui(ui: &mut Ui, state: &mut ExplorerState, progress: LessonProgress) {
    let Some(lesson) = progress.lesson() else {
        return;
    };
    ui.label(
        RichText::new(format!(
            "Lesson {} of {}: {}",
            progress.number(),
            LESSONS.len(),
            lesson.title
        ))
        .strong(),
    );
    ui.small(format!("Loads: {}", lesson.loads()));
    ui.separator();
    ui.label(lesson.caption);
    ui.add_space(4.0);
    ui.label(RichText::new("What to look at").strong());
    ui.label(lesson.look_at);
    ui.separator();
    ui.horizontal_wrapped(|ui| {
        let back = ui
            .add_enabled(progress.previous().is_some(), egui::Button::new("Back"))
            .on_hover_text("The lesson before this one (it loads again, training from the seed)");
        if let (true, Some(index)) = (back.clicked(), progress.previous()) {
            state.start_lesson(index);
        }
        let next = ui
            .add_enabled(progress.next().is_some(), egui::Button::new("Next"))
            .on_hover_text("The next lesson: loads its design and trains it")
            .on_disabled_hover_text("This was the last lesson");
        if let (true, Some(index)) = (next.clicked(), progress.next()) {
            state.start_lesson(index);
        }
        if ui
            .button("Restart lesson")
            .on_hover_text(
                "Loads this lesson's design again (undoes your changes) and trains from the seed",
            )
            .clicked()
        {
            state.start_lesson(progress.index);
        }
        if ui
            .button("Copy link")
            .on_hover_text("Copies a link that opens the explorer at this lesson")
            .clicked()
        {
            copy_link(ui.ctx(), state, progress);
        }
    });
}

fn copy_link(ctx: &Context, state: &mut ExplorerState, progress: LessonProgress) {
    let fragment = share::lesson_fragment(progress.index);
    let what = format!("lesson {}", progress.number());
    super::files::copy_link(ctx, state, &fragment, &what);
}
