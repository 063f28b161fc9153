//! The frame-rate, training-rate and frame-cost meters shown in the
//! controls and the status, and read by the per-frame budget.

use web_time::Instant;

use super::budget::LastFrame;

/// Frame-rate and training-rate meters.
#[derive(Debug)]
pub struct Meters {
    last_frame: Option<Instant>,
    /// Frames per second (smoothed).
    pub fps: f64,
    window_start: Option<Instant>,
    window_steps: u64,
    /// Training steps per second of wall time (last second).
    pub steps_per_s: f64,
    /// Milliseconds spent training in the last frame.
    pub train_ms: f64,
    /// Milliseconds spent on background analyses in the last frame.
    pub analysis_ms: f64,
    /// Milliseconds the whole last frame's logic and layout took (training
    /// included; rendering not).
    pub ui_ms: f64,
    /// CPU milliseconds of the whole previous frame, rendering included,
    /// as eframe measures it (`None` before the first frame and in tests).
    pub frame_cpu_ms: Option<f64>,
}

impl Default for Meters {
    fn default() -> Self {
        Self {
            last_frame: None,
            fps: 0.0,
            window_start: None,
            window_steps: 0,
            steps_per_s: 0.0,
            train_ms: 0.0,
            analysis_ms: 0.0,
            ui_ms: 0.0,
            frame_cpu_ms: None,
        }
    }
}

impl Meters {
    /// Counts a frame in which `steps` training steps ran.
    pub fn frame(&mut self, steps: u64) {
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            let dt = now.duration_since(last).as_secs_f64();
            if dt > 0.0 {
                let instant_fps = 1.0 / dt;
                self.fps = if self.fps == 0.0 {
                    instant_fps
                } else {
                    0.9 * self.fps + 0.1 * instant_fps
                };
            }
        }
        self.last_frame = Some(now);
        let start = *self.window_start.get_or_insert(now);
        self.window_steps += steps;
        let window = now.duration_since(start).as_secs_f64();
        if window >= 1.0 {
            self.steps_per_s = self.window_steps as f64 / window;
            self.window_steps = 0;
            self.window_start = Some(now);
        }
    }

    /// What the last frame cost, for the budget rules; `frame_dt_s` is the
    /// wall time since the frame before.
    pub fn frame_cost(&self, frame_dt_s: f64) -> LastFrame {
        LastFrame {
            dt_s: frame_dt_s,
            train_ms: self.train_ms,
            cpu_ms: self.frame_cpu_ms,
        }
    }
}
