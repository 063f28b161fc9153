//! Benchmarks of the training step, forward pass, control and time to a
//! working controller.

/// Runs the benchmarks and prints the table (and JSON rows if asked).
pub fn run(_json: bool, _quick: bool) -> Result<(), String> {
    Err("bench is not available yet".into())
}
