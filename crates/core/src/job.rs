//! Work done in pieces: the solved check, the basins, the region estimate
//! and the underactuated check are each a [`Job`], so the explorer can
//! spread any of them over frames or worker slices within a time budget,
//! and the CLI runs the same job to its end ([`run_to_end`]): both report
//! identical numbers.

/// A computation that advances one small piece at a time.
pub trait Job {
    type Output;

    /// Does one piece of work: at most `max_steps` integration steps of its
    /// closed-loop runs, or one piece of its grid work. Returns whether the
    /// job is finished.
    fn advance(&mut self, max_steps: usize) -> bool;

    /// Work done, in [0, 1].
    fn progress(&self) -> f64;

    /// The result; call once [`Job::advance`] has returned `true` (earlier,
    /// the unfinished parts count as failed).
    fn finish(self) -> Self::Output;
}

/// Runs `job` to its end.
pub fn run_to_end<J: Job>(mut job: J) -> J::Output {
    while !job.advance(usize::MAX) {}
    job.finish()
}
