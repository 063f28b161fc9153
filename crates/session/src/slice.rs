//! What the landscape view shows: which 2-D slice of the state space
//! ([`Slice`]) and which map over it ([`MapKind`]). Plain choices, shared by
//! the settings, the analyses and the landscape panel.

use serde::{Deserialize, Serialize};

/// What is drawn in the landscape view of a plant with two or more
/// coordinates: a 2-D slice through `x*`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Slice {
    /// `(q1, q2)` at `p = 0`.
    Q1Q2,
    /// `(q1, p1)` with `q2 = q2*`, `p2 = 0`.
    Q1P1,
    /// `(q2, p2)` with `q1 = q1*`, `p1 = 0`.
    Q2P2,
    /// Any two state coordinates (indices into `(q, p)`), the others at
    /// `x*`: what a plant with more coordinates picks.
    Axes(usize, usize),
}

impl Slice {
    /// Indices into the state `(q, p)` of the two axes shown (a pair out
    /// of range falls back to the first two coordinates' slice).
    pub fn axes(&self, n: usize) -> (usize, usize) {
        if n == 1 {
            return (0, 1);
        }
        match *self {
            Slice::Q1Q2 => (0, 1),
            Slice::Q1P1 => (0, n),
            Slice::Q2P2 => (1, n + 1),
            Slice::Axes(x, y) if x < 2 * n && y < 2 * n && x != y => (x, y),
            Slice::Axes(..) => (0, 1),
        }
    }

    /// The slice in words with the plant's coordinate names.
    pub fn describe(&self, names: &[String]) -> String {
        let n = names.len();
        let (x, y) = self.axes(n);
        let name = |i: usize| {
            if i < n {
                names[i].clone()
            } else {
                format!("p_{}", names[i - n])
            }
        };
        format!("({}, {}), the rest at x*", name(x), name(y))
    }
    pub fn label(&self) -> &'static str {
        match self {
            Slice::Q1Q2 => "(q1, q2) at p = 0",
            Slice::Q1P1 => "(q1, p1) at q2 = q2*, p2 = 0",
            Slice::Q2P2 => "(q2, p2) at q1 = q1*, p1 = 0",
            Slice::Axes(..) => "two axes, the rest at x*",
        }
    }
}

/// Which map the landscape view shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapKind {
    /// The desired energy `H_d`.
    Energy,
    /// `|(I + J1) ∂H_d/∂p - ∂H/∂p|`, where matching fails.
    Matching,
    /// `λ_min(∇²H_d)`, where the Lyapunov (convexity) condition fails.
    Lyapunov,
    /// Basins of attraction: which starting states the closed loop brings
    /// to `x*`, neural against baseline.
    Basin,
}
