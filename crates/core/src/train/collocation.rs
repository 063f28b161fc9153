//! Collocation points: where in (a widened) `Ω` the loss is evaluated,
//! drawn from the seed, and the plant's exact energies there.

use serde::{Deserialize, Serialize};

use crate::design::Design;
use crate::nn::rng::{seeded_rng, uniform01};
use crate::plant::System;

/// Points with the plant's exact energy at each, fixed between resamplings.
#[derive(Clone, Debug, Default)]
pub(crate) struct PointSet {
    /// `points × 2n`, row-major.
    pub x: Vec<f64>,
    pub h: Vec<f64>,
    /// `points × 2n`.
    pub h_grad: Vec<f64>,
    /// `points × 2n × 2n`.
    pub h_hess: Vec<f64>,
}

impl PointSet {
    pub fn new(system: &System, x: Vec<f64>) -> Self {
        let d = 2 * system.dof();
        let points = x.len() / d;
        let mut set = PointSet {
            h: Vec::with_capacity(points),
            h_grad: Vec::with_capacity(points * d),
            h_hess: Vec::with_capacity(points * d * d),
            x,
        };
        for k in 0..points {
            let e = system.plant().energy(&set.x[k * d..(k + 1) * d]);
            set.h.push(e.h);
            set.h_grad.extend(e.h_grad.iter());
            for i in 0..d {
                for j in 0..d {
                    set.h_hess.push(e.h_hess[(i, j)]);
                }
            }
        }
        set
    }
    pub fn len(&self) -> usize {
        self.h.len()
    }
}

/// Uniform random collocation points in `Ω` from a seed.
pub fn sample_domain(design: &Design, points: usize, seed: u64) -> Vec<f64> {
    sample_domain_with(design, points, seed, &Sampling::default())
}

/// Where collocation points are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Sampling {
    /// `Ω` is widened on every side by this fraction of its half-width.
    /// Training a little beyond `Ω` puts its faces inside the fitted
    /// region: measured on the double pendulum, 91 % of the §7 grid's
    /// matching residual sat on the faces of `Ω`, where a uniform sample
    /// of the interior is thin.
    pub margin: f64,
    /// Fraction of the points whose coordinates follow the arcsine
    /// (Chebyshev) density instead of the uniform one: more points near
    /// the faces, edges and corners of the box.
    pub edge_fraction: f64,
}

/// Random collocation points from a seed, drawn as `sampling` says.
pub fn sample_domain_with(
    design: &Design,
    points: usize,
    seed: u64,
    sampling: &Sampling,
) -> Vec<f64> {
    let mut rng = seeded_rng(seed ^ 0x9e37_79b9_7f4a_7c15);
    let (lo, hi) = (design.domain.lower(), design.domain.upper());
    let clean = |v: f64| {
        if v.is_finite() {
            v.clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    let margin = if sampling.margin.is_finite() {
        sampling.margin.max(0.0)
    } else {
        0.0
    };
    let edge_fraction = clean(sampling.edge_fraction);
    let mut x = Vec::with_capacity(points * lo.len());
    for _ in 0..points {
        // With no edge fraction no draw is spent, so the uniform stream
        // stays the one earlier versions drew.
        let arcsine = edge_fraction > 0.0 && uniform01(&mut rng) < edge_fraction;
        for i in 0..lo.len() {
            let widen = 0.5 * (hi[i] - lo[i]) * margin;
            let (lo, hi) = (lo[i] - widen, hi[i] + widen);
            let u = uniform01(&mut rng);
            let t = if arcsine {
                0.5 * (1.0 - (std::f64::consts::PI * u).cos())
            } else {
                u
            };
            x.push(lo + (hi - lo) * t);
        }
    }
    x
}
