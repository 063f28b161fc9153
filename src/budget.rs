//! How much of each frame training and the background analyses get: the
//! constants, and the rules that adapt them to what the last frame cost.
//! Plain numbers in, milliseconds out; `ExplorerState::train_budget_ms`
//! and `ExplorerState::analysis_budget_ms` feed them the settings and the
//! meters.

/// Frames slower than this (below 40 fps) count as slow.
pub const SLOW_FRAME_S: f64 = 0.025;
/// Training time per frame at most on slow frames, ms.
pub const SLOW_FRAME_BUDGET_MS: f64 = 40.0;
/// On fast frames, training gets what the rest of the frame leaves of this
/// (60 fps with room for the browser's compositing), ms.
pub const FRAME_TARGET_MS: f64 = 15.0;
/// Training time per frame at least, ms.
pub const MIN_TRAIN_MS: f64 = 1.0;
/// Background analysis (maps, live check) per frame, ms.
pub const ANALYSIS_MS: f64 = 3.0;
/// The same on slow frames and when nothing trains, ms.
pub const SLOW_FRAME_ANALYSIS_MS: f64 = 10.0;

/// What the last frame cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LastFrame {
    /// Wall time since the frame before, s.
    pub dt_s: f64,
    /// Of which training, ms.
    pub train_ms: f64,
    /// CPU time of the whole frame, rendering included, where eframe
    /// measured it, ms.
    pub cpu_ms: Option<f64>,
}

impl LastFrame {
    /// The frame without its training: wall time, and CPU time where
    /// eframe measured it, ms.
    pub fn rest_ms(&self) -> (f64, Option<f64>) {
        let wall_rest_ms = (self.dt_s * 1000.0 - self.train_ms).max(0.0);
        let cpu_rest_ms = self.cpu_ms.map(|cpu| (cpu - self.train_ms).max(0.0));
        (wall_rest_ms, cpu_rest_ms)
    }

    /// Whether the frame was slow for reasons other than training and
    /// waiting for the display (see [`train_budget_ms`]).
    pub fn drawing_is_slow(&self) -> bool {
        let slow_ms = SLOW_FRAME_S * 1000.0;
        let (wall_rest_ms, cpu_rest_ms) = self.rest_ms();
        wall_rest_ms >= slow_ms
            && cpu_rest_ms.is_none_or(|cpu| cpu >= slow_ms || wall_rest_ms - cpu >= slow_ms)
    }
}

/// This frame's training time, ms: the speed setting `setting_ms`, adapted
/// (unless `adapt_to_slow_frames` is off) to how long the rest of the last
/// frame took.
///
/// - Fast frames: training gets what the rest of the frame's CPU time
///   leaves of [`FRAME_TARGET_MS`] (at most the setting), so the frame
///   rate holds at 60 fps wherever drawing fits in a frame.
/// - Slow frames, where drawing itself is slow (software WebGL: 150 ms
///   a frame measured in headless Chromium): a fixed 8 ms would leave
///   training 5 % of the wall time, so training may take as long as
///   the rest of the frame took, up to [`SLOW_FRAME_BUDGET_MS`]. A frame
///   that is long only because it waited for the display (vsync) does
///   not count as slow: that would lock the app at 30 fps.
pub fn train_budget_ms(setting_ms: f64, adapt_to_slow_frames: bool, last: &LastFrame) -> f64 {
    let base = setting_ms.clamp(0.5, 100.0);
    if !adapt_to_slow_frames {
        return base;
    }
    let (wall_rest_ms, cpu_rest_ms) = last.rest_ms();
    if last.drawing_is_slow() {
        return base.max(wall_rest_ms.min(SLOW_FRAME_BUDGET_MS));
    }
    match cpu_rest_ms {
        Some(cpu) => base.min((FRAME_TARGET_MS - cpu).max(MIN_TRAIN_MS)),
        None => base,
    }
}

/// Background analysis time this frame, ms: more where frames are slow
/// anyway, so that the live check stays a few seconds behind training.
/// Also more when nothing trains (`training` false: paused or finished):
/// the training time is free then, and the verdict on the final model is
/// what the user waits for.
pub fn analysis_budget_ms(training: bool, adapt_to_slow_frames: bool, last: &LastFrame) -> f64 {
    let slow = adapt_to_slow_frames && last.drawing_is_slow();
    if slow || !training {
        SLOW_FRAME_ANALYSIS_MS
    } else {
        ANALYSIS_MS
    }
}
