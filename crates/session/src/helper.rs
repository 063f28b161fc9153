//! Data-parallel training: helpers that hold a copy of the trainer's loss
//! and compute the parts of its `Work` the engine hands them, so that a
//! step's heavy work is shared among workers. Every part is computed by
//! the same code on the same copy of the loss and added in part order by
//! the trainer, so the weights are bit-identical for any number of
//! helpers.

use nidapbc_core::train::loss::Loss;

use crate::protocol::{HelperCommand, HelperReply};

/// Helpers, wherever they run (Web Workers, threads in tests).
pub trait HelperPool {
    /// How many helpers there are.
    fn count(&self) -> usize;
    fn send(&mut self, helper: usize, command: &HelperCommand);
    /// The replies that came in since the last call, by helper.
    fn replies(&mut self) -> Vec<(usize, HelperReply)>;
    /// A helper has died or failed to start: why, in words.
    fn failure(&mut self) -> Option<String>;
}

/// A helper's side: its copy of the loss, and the orders it carries out.
#[derive(Default)]
pub struct Helper {
    loss: Option<(u64, Loss)>,
}

impl Helper {
    pub fn handle(&mut self, command: HelperCommand) -> Vec<HelperReply> {
        match command {
            HelperCommand::Setup { id, setup } => {
                self.loss = Some((id, setup.into_setup().build()));
                Vec::new()
            }
            HelperCommand::Compute {
                setup_id,
                work_id,
                work,
                parts,
            } => match self.loss.as_mut() {
                Some((id, loss)) if *id == setup_id => parts
                    .into_iter()
                    .flat_map(|part| {
                        work.compute(loss, part..part + 1)
                            .into_iter()
                            .map(move |result| HelperReply::Part {
                                work_id,
                                part,
                                result,
                            })
                    })
                    .collect(),
                _ => vec![HelperReply::Refused {
                    work_id,
                    reason: format!("no loss of setup {setup_id}"),
                }],
            },
        }
    }
}
