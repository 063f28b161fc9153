//! The two networks of Neural IDA-PBC: `H_a` (added energy) and `R2`
//! (damping, through `R2 = L Lᵀ + ε I`), their shapes and the layout of the
//! flat parameter vector `θ = [θ_Ha | θ_R2]`.

use nalgebra::DMatrix;

use crate::train::eig::Block;
use serde::{Deserialize, Serialize};

use crate::design::Design;
use crate::nn::kernel::Mlp;
use crate::nn::rng::seeded_rng;

/// `ε` in `R2 = L Lᵀ + ε I`.
pub(crate) const R2_EPSILON: f64 = 1e-3;
/// Shape and scaling of the two networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkConfig {
    /// Hidden layer widths (the paper: 3 × 20).
    pub hidden: Vec<usize>,
    /// Scale inputs from `Ω` to `[-1, 1]` in training (folded on export).
    pub scale_inputs: bool,
    /// Output scale of `H_a` in training (folded on export).
    pub h_a_output_scale: f64,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            hidden: vec![20, 20, 20],
            scale_inputs: true,
            h_a_output_scale: 10.0,
        }
    }
}

/// The `H_a` and `R2` networks and the layout of `θ`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Networks {
    pub h_a: Mlp,
    pub r2: Mlp,
}

impl Networks {
    pub fn new(n: usize, config: &NetworkConfig, design: &Design) -> Self {
        let d = 2 * n;
        let mut sizes = vec![d];
        sizes.extend(&config.hidden);
        let mut h_a_sizes = sizes.clone();
        h_a_sizes.push(1);
        let mut r2_sizes = sizes;
        r2_sizes.push(n * (n + 1) / 2);
        let mut h_a = Mlp::new(h_a_sizes);
        let mut r2 = Mlp::new(r2_sizes);
        if config.scale_inputs {
            let center = design.domain.center();
            let scale: Vec<f64> = design.domain.half_width().iter().map(|h| 1.0 / h).collect();
            for net in [&mut h_a, &mut r2] {
                net.input_center = center.clone();
                net.input_scale = scale.clone();
            }
        }
        h_a.output_scale = config.h_a_output_scale;
        Self { h_a, r2 }
    }
    pub fn dof(&self) -> usize {
        self.h_a.input_dim() / 2
    }
    pub fn param_count(&self) -> usize {
        self.h_a.param_count() + self.r2.param_count()
    }
    /// The weights, in these networks' scaling, of the same functions as
    /// `other`'s with `theta` (a file's networks continued on a design of
    /// its own `Ω`); `None` if the shapes differ.
    pub fn params_from(&self, other: &Networks, theta: &[f64]) -> Option<Vec<f64>> {
        let (theta_h, theta_r) = other.split(theta);
        let mut params = self
            .h_a
            .params_for_layers(&other.h_a.folded_layers(theta_h))?;
        params.extend(
            self.r2
                .params_for_layers(&other.r2.folded_layers(theta_r))?,
        );
        Some(params)
    }
    /// `(θ_Ha, θ_R2)`.
    pub fn split<'a>(&self, theta: &'a [f64]) -> (&'a [f64], &'a [f64]) {
        theta.split_at(self.h_a.param_count())
    }
    pub(crate) fn split_mut<'a>(&self, theta: &'a mut [f64]) -> (&'a mut [f64], &'a mut [f64]) {
        theta.split_at_mut(self.h_a.param_count())
    }
    /// Glorot initialisation of both networks from one seed.
    pub fn init(&self, seed: u64) -> Vec<f64> {
        let mut rng = seeded_rng(seed);
        let mut theta = self.h_a.glorot_init(&mut rng);
        theta.extend(self.r2.glorot_init(&mut rng));
        theta
    }
}

/// `R2 = L Lᵀ + ε I` from the network output `o` (L filled row by row).
pub(crate) fn r2_from_output(o: &[f64], n: usize) -> DMatrix<f64> {
    let r2 = r2_from_lower(&lower_fixed(o, n), n);
    DMatrix::from_fn(n, n, |i, j| r2[(i, j)])
}

/// `L Lᵀ + ε I` on the top-left `n × n` block.
pub(crate) fn r2_from_lower(lower: &Block, n: usize) -> Block {
    let mut r2 = lower * lower.transpose();
    for i in 0..n {
        r2[(i, i)] += R2_EPSILON;
    }
    r2
}

pub(crate) fn lower_fixed(o: &[f64], n: usize) -> Block {
    let mut l = Block::zeros();
    let mut idx = 0;
    for i in 0..n {
        for j in 0..=i {
            l[(i, j)] = o[idx];
            idx += 1;
        }
    }
    l
}

/// Adjoint of [`lower_fixed`]: adds `L̄` (row by row, `j ≤ i`) into the
/// network output's adjoint `o_adj`.
pub(crate) fn add_lower_adjoint(o_adj: &mut [f64], l_adj: &Block, n: usize) {
    let mut idx = 0;
    for i in 0..n {
        for j in 0..=i {
            o_adj[idx] += l_adj[(i, j)];
            idx += 1;
        }
    }
}
