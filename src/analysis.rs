//! What the UI knows of the background analyses (the landscape map and
//! the live solved check), which the engine computes
//! (`nidapbc_session::analysis`) and sends in its snapshots.

pub use nidapbc_session::analysis::{LandscapeMap, LiveCheck, LiveRegion, MAP_RESOLUTION};
use nidapbc_session::protocol::Snapshot;
pub use nidapbc_session::robustness::LiveRobustness;

pub struct AnalysisView {
    pub map: Option<LandscapeMap>,
    pub metrics: Option<LiveCheck>,
    /// The latest Lyapunov region estimates (neural, baseline).
    pub region: Option<LiveRegion>,
    region_progress: Option<f64>,
    /// The latest robustness sweep on the real plant's loop.
    pub robustness: Option<LiveRobustness>,
    robustness_progress: Option<f64>,
    /// Whether the live check runs (the engine is told so).
    pub metrics_enabled: bool,
    progress: Option<f64>,
    /// The step of the engine's last finished live check: past `metrics`'
    /// when a newer snapshot failed and the passing check stayed.
    pub checked_step: Option<u64>,
    /// A newer passing check's step, shown once its view is whole.
    pub pending_step: Option<u64>,
}

impl Default for AnalysisView {
    fn default() -> Self {
        Self {
            map: None,
            metrics: None,
            region: None,
            region_progress: None,
            robustness: None,
            robustness_progress: None,
            metrics_enabled: true,
            progress: None,
            checked_step: None,
            pending_step: None,
        }
    }
}

impl AnalysisView {
    /// Forgets the results of an outdated model.
    pub fn clear(&mut self) {
        self.map = None;
        self.metrics = None;
        self.progress = None;
        self.checked_step = None;
        self.pending_step = None;
        self.region = None;
        self.region_progress = None;
        self.robustness = None;
        self.robustness_progress = None;
    }

    /// Takes in what a snapshot brought.
    pub fn take(&mut self, snapshot: &Snapshot) {
        if let Some(map) = &snapshot.map {
            self.map = Some(map.clone());
        }
        if let Some(metrics) = &snapshot.metrics {
            self.metrics = Some(metrics.clone());
        }
        self.progress = snapshot.metrics_progress;
        self.checked_step = snapshot.checked_step;
        self.pending_step = snapshot.pending_step;
        if let Some(region) = &snapshot.region {
            self.region = Some(region.clone());
        }
        self.region_progress = snapshot.region_progress;
        if let Some(robustness) = &snapshot.robustness {
            self.robustness = Some(robustness.clone());
        }
        self.robustness_progress = snapshot.robustness_progress;
    }

    /// Progress of the robustness sweep in [0, 1], if one is running.
    pub fn robustness_progress(&self) -> Option<f64> {
        self.robustness_progress
    }

    /// Progress of the region estimate in [0, 1], if one is running.
    pub fn region_progress(&self) -> Option<f64> {
        self.region_progress
    }

    /// Progress of the live check in [0, 1], if one is running.
    pub fn metrics_progress(&self) -> Option<f64> {
        self.progress
    }
}
