//! Gauss–Newton / Levenberg–Marquardt on the `H_a` weights (issue 11).
//!
//! The squared part of the loss is a sum of squared residual rows, each
//! linear in `∇ₓH_d` (and `H_d(x*)`), so each row's derivative with
//! respect to `θ_Ha` is one adjoint of the network:
//!
//! - matching, per collocation point, `n` rows
//!   `√(w_m/N) ((I + J1) ∂H_d/∂p − ∂H/∂p)`;
//! - comp, per point, `n` rows `√(w_c λ/N) (G_d (q − q*) − ∂H_d/∂q)` at the
//!   point or at its `p = 0` copy (`design.comp_points`);
//! - eq at `x*`: `√w_e ∇H_d(x*)` (`2n` rows) and `√w_e H_d(x*)` (one row);
//! - with robust training's `K` copies, `n` rows `√(w_r/K) Δq_k` each at
//!   `x*` (their rest-point shifts, [`crate::train::rest`]; the derivative
//!   through `∇²H_a(x*)`, so that pass is at Hessian order).
//!
//! With these scalings `Σ r² = w_m f_matching + w_c λ f_comp +
//! w_e (H_d(x*)² + ‖∇H_d(x*)‖²) + w_r f_rest`, exactly the squared part of
//! [`Loss::evaluate`]'s total. The hinge terms (`f_lyap`, the
//! `max{0, −H_d}` part of `f_eq` and, when the design sets it, the
//! closed-loop rate `max{0, c_cl + max Re σ(F_d ∇²H_d)(x*)}`) are not
//! squares and have no rows: they are handled to first order, the
//! Gauss–Newton model of a term linear in its argument (their own
//! curvature is zero but at the kink). The step uses the loss's exact
//! gradient `g` (which is `2Jᵀr` plus the hinges' exact gradient; the
//! transient residual does not depend on `θ_Ha`) with the Gauss–Newton
//! curvature `2JᵀJ`, and the gain ratio compares the whole energy part,
//! hinges included, with that model (the rate depends on `R2` too, which
//! Adam moves at every trial: after a rejected one the trainer takes the
//! loss and `g` again before the retry, keeping `JᵀJ`). A square-root row
//! `√(w f_rate)` would
//! give the same `2Jᵀr` but a curvature `w ∇f ∇fᵀ / (4 f)` that grows
//! without bound as the hinge closes, a barrier the residual does not have.
//!
//! The Jacobian is exact: each point is run forward at gradient order once
//! (batch 1), and each of its rows is one reverse pass of the kernel seeded
//! on that row's output channels. Points run in parallel natively (rayon),
//! each writing its own rows, so `J` is bit-identical for any thread count;
//! `JᵀJ` is formed by column blocks, each block's product independent.
//!
//! The step solves `(JᵀJ + μ s I) δ = −g/2` by dense Cholesky (`faer`),
//! `s` the mean of `diag(JᵀJ)` (see [`damping_scale`] for why not
//! Marquardt's `diag(JᵀJ)`), and is accepted by the gain ratio of the actual to the
//! predicted reduction of the loss; `μ` follows Nielsen's schedule. A
//! failed factorisation raises `μ`; nothing here panics.
//!
//! The `2n` rows of `∇H_d(x*)` are held at zero besides being in the sum
//! ([`solve_step`]; not in a robust run, which weighs them against its
//! rest-point rows): the step is the one of least model value with
//! `r_e + A δ = 0` (KKT, through the same Cholesky factor and a `2n × 2n`
//! system), then corrected at the trial weights until those rows stop
//! shrinking (`corrected`, at most six forward passes at `x*`). The
//! check's `|∇H_d(x*)| < 1e-3` then holds at every accepted step instead
//! of wandering between 1e-3 and 1e-2 while the matching error falls.

use faer::linalg::solvers::Solve;
use faer::{Col, ColRef, Mat, MatRef, Side};
use nalgebra::DMatrix;

use crate::nn::kernel::{gradient_channel, Mlp, Order, Workspace, VALUE_CHANNEL};
use crate::train::collocation::PointSet;
use crate::train::loss::{add_hessian_adjoint, star_h_d_qq, Loss, CHUNK_POINTS};
use crate::train::rest::{RestShift, RestTarget};
use serde::{Deserialize, Serialize};

/// The residual rows and their Jacobian with respect to `θ_Ha`.
#[derive(Clone, Debug, Default)]
pub struct Rows {
    /// `m` residuals.
    pub residuals: Vec<f64>,
    /// `m × params`, row-major.
    pub jacobian: Vec<f64>,
    pub params: usize,
}

impl Rows {
    pub fn count(&self) -> usize {
        self.residuals.len()
    }
    /// `Σ r²`: the squared part of the loss.
    pub fn sum_of_squares(&self) -> f64 {
        self.residuals.iter().map(|r| r * r).sum()
    }
    /// `Jᵀ r`.
    pub fn jt_r(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.params];
        for (row, r) in self
            .jacobian
            .chunks(self.params.max(1))
            .zip(&self.residuals)
        {
            for (o, j) in out.iter_mut().zip(row) {
                *o += j * r;
            }
        }
        out
    }
}

/// One collocation point: where the matching rows and the comp rows are
/// taken (the same point unless comp is taken at `p = 0`).
struct PointRef<'a> {
    x: &'a [f64],
    h_grad: &'a [f64],
    comp: Option<(&'a [f64], &'a [f64])>,
}

/// What every row needs besides its point.
struct RowContext<'a> {
    net: &'a Mlp,
    n: usize,
    a: DMatrix<f64>,
    g_d: &'a DMatrix<f64>,
    q_star: &'a [f64],
    matching_scale: f64,
    comp_scale: f64,
    eq_scale: f64,
    /// Robust training's copies, their rows' scale `√(w_r/K)` and the
    /// damping `c` of their shifts.
    rest: &'a [RestTarget],
    rest_scale: f64,
    rest_damping: f64,
}

/// Batch-1 buffers of one thread.
#[derive(Default)]
struct PointBuffers {
    ws: Workspace,
    ws_comp: Workspace,
    adj: Vec<f64>,
}

/// Rows per collocation point (`n` matching, `n` comp).
pub fn rows_per_point(n: usize) -> usize {
    2 * n
}

/// The rows at `x*` (`∇H_d(x*)`, then `H_d(x*)`, then `n` per copy of
/// robust training).
pub(crate) fn star_rows(loss: &Loss) -> usize {
    let n = loss.system().dof();
    2 * n + 1 + loss.rest_targets().len() * n
}

/// Every residual row at `theta_h` and its exact Jacobian, in the order:
/// per collocation point (block order) `n` matching then `n` comp rows,
/// then the `2n + 1` rows at `x*`.
pub fn residual_rows(loss: &Loss, theta_h: &[f64]) -> Rows {
    let mut build = RowsBuild::new(loss);
    build.advance(loss, theta_h, usize::MAX);
    build.finish()
}

/// [`residual_rows`] a slice of points at a time, so that a caller with a
/// frame budget can spread it over frames. The rows of a point do not
/// depend on the slicing: the result is bit-identical to one call.
#[derive(Clone, Debug)]
pub struct RowsBuild {
    rows: Rows,
    /// The first point (in the loss's point sequence) of these rows.
    first_point: usize,
    points_done: usize,
    points: usize,
    star_done: bool,
}

impl RowsBuild {
    /// Room for every row of `loss` at its current points.
    pub fn new(loss: &Loss) -> Self {
        let has_star = loss.residual_sets().1.is_some();
        Self::of_points(loss, 0..loss.point_count(), has_star)
    }

    /// Room for the rows of points `points` (and those at `x*` if `star`).
    fn of_points(loss: &Loss, points: std::ops::Range<usize>, star: bool) -> Self {
        let n = loss.system().dof();
        let first_point = points.start.min(points.end);
        let count = points.end - first_point;
        let m = count * rows_per_point(n) + if star { star_rows(loss) } else { 0 };
        let p = loss.nets().h_a.param_count();
        Self {
            rows: Rows {
                residuals: vec![0.0; m],
                jacobian: vec![0.0; m * p],
                params: p,
            },
            first_point,
            points_done: 0,
            points: count,
            star_done: !star,
        }
    }

    pub fn is_done(&self) -> bool {
        self.points_done >= self.points && self.star_done
    }

    /// The rows of up to `count` more points, and those at `x*` once every
    /// point is done. `loss` and `theta_h` must be the ones of [`Self::new`].
    pub fn advance(&mut self, loss: &Loss, theta_h: &[f64], count: usize) {
        let n = loss.system().dof();
        let d = 2 * n;
        let design = loss.design();
        let w = loss.term_weights;
        let inv_n = 1.0 / loss.point_count().max(1) as f64;
        let ctx = RowContext {
            net: &loss.nets().h_a,
            n,
            a: design.interconnection(),
            g_d: &design.g_d,
            q_star: &design.q_star,
            matching_scale: (w.matching * inv_n).max(0.0).sqrt(),
            comp_scale: (w.comp * design.lambda * inv_n).max(0.0).sqrt(),
            eq_scale: w.eq.max(0.0).sqrt(),
            rest: loss.rest_targets(),
            rest_scale: (w.rest / loss.rest_targets().len().max(1) as f64)
                .max(0.0)
                .sqrt(),
            rest_damping: design.c,
        };
        let (sets, star) = loss.residual_sets();
        let comp_at_zero_p = design.comp_points == crate::design::ResidualPoints::ZeroMomentum;
        let end = self.points_done.saturating_add(count).min(self.points);
        let points: Vec<PointRef<'_>> = sets
            .iter()
            .flat_map(|&(colloc, zero_p)| (0..colloc.len()).map(move |k| (colloc, zero_p, k)))
            .skip(self.first_point + self.points_done)
            .take(end - self.points_done)
            .map(|(colloc, zero_p, k)| {
                let (x, h_grad) = point_of(colloc, k, d);
                let comp = match zero_p {
                    Some(set) if comp_at_zero_p => Some(point_of(set, k, d)),
                    _ => None,
                };
                PointRef { x, h_grad, comp }
            })
            .collect();
        let p = self.rows.params;
        let rpp = rows_per_point(n);
        let (first, last) = (self.points_done * rpp, end * rpp);
        let jac_points = &mut self.rows.jacobian[first * p..last * p];
        let res_points = &mut self.rows.residuals[first..last];
        let work =
            |buffers: &mut PointBuffers,
             ((jac, res), point): ((&mut [f64], &mut [f64]), &PointRef<'_>)| {
                point_rows(&ctx, theta_h, point, buffers, res, jac);
            };
        #[cfg(not(target_arch = "wasm32"))]
        {
            use rayon::prelude::*;
            jac_points
                .par_chunks_mut((rpp * p).max(1))
                .zip(res_points.par_chunks_mut(rpp.max(1)))
                .zip(points.par_iter())
                .for_each_init(PointBuffers::default, work);
        }
        #[cfg(target_arch = "wasm32")]
        {
            let mut buffers = PointBuffers::default();
            jac_points
                .chunks_mut((rpp * p).max(1))
                .zip(res_points.chunks_mut(rpp.max(1)))
                .zip(points.iter())
                .for_each(|item| work(&mut buffers, item));
        }
        self.points_done = end;
        if end >= self.points && !self.star_done {
            if let Some(star) = star {
                let point_part = self.points * rpp;
                star_point_rows(
                    &ctx,
                    theta_h,
                    star,
                    &mut self.rows.residuals[point_part..],
                    &mut self.rows.jacobian[point_part * p..],
                );
            }
            self.star_done = true;
        }
    }

    pub fn finish(self) -> Rows {
        self.rows
    }
}

/// Point `k` of a set: its state and the plant's energy gradient there.
fn point_of(set: &PointSet, k: usize, d: usize) -> (&[f64], &[f64]) {
    (&set.x[k * d..(k + 1) * d], &set.h_grad[k * d..(k + 1) * d])
}

/// One reverse pass: `jac_row = ∂(seedᵀ out)/∂θ`.
fn adjoint_row(net: &Mlp, theta_h: &[f64], ws: &mut Workspace, adj: &[f64], jac_row: &mut [f64]) {
    jac_row.iter_mut().for_each(|v| *v = 0.0);
    net.backward(theta_h, ws, adj, jac_row);
}

fn clear(adj: &mut Vec<f64>, len: usize) {
    adj.clear();
    adj.resize(len, 0.0);
}

/// The matching and comp rows of one point.
fn point_rows(
    ctx: &RowContext<'_>,
    theta_h: &[f64],
    point: &PointRef<'_>,
    buffers: &mut PointBuffers,
    res: &mut [f64],
    jac: &mut [f64],
) {
    let n = ctx.n;
    let p = ctx.net.param_count();
    let PointBuffers { ws, ws_comp, adj } = buffers;
    ctx.net.forward(theta_h, point.x, Order::Gradient, ws);
    for i in 0..n {
        let mut r = -point.h_grad[n + i];
        clear(adj, ws.out.len());
        for j in 0..n {
            let channel = gradient_channel(n + j);
            r += ctx.a[(i, j)] * (point.h_grad[n + j] + ws.output(channel, 0, 0));
            adj[ws.output_index(channel, 0, 0)] = ctx.matching_scale * ctx.a[(i, j)];
        }
        res[i] = ctx.matching_scale * r;
        adjoint_row(ctx.net, theta_h, ws, adj, &mut jac[i * p..(i + 1) * p]);
    }
    let (x, h_grad, ws) = match point.comp {
        Some((x, h_grad)) => {
            ctx.net.forward(theta_h, x, Order::Gradient, ws_comp);
            (x, h_grad, ws_comp)
        }
        None => (point.x, point.h_grad, ws),
    };
    for i in 0..n {
        let target: f64 = (0..n)
            .map(|j| ctx.g_d[(i, j)] * (x[j] - ctx.q_star[j]))
            .sum();
        let channel = gradient_channel(i);
        let r = target - (h_grad[i] + ws.output(channel, 0, 0));
        res[n + i] = ctx.comp_scale * r;
        clear(adj, ws.out.len());
        adj[ws.output_index(channel, 0, 0)] = -ctx.comp_scale;
        let row = n + i;
        adjoint_row(ctx.net, theta_h, ws, adj, &mut jac[row * p..(row + 1) * p]);
    }
}

/// The network output of equilibrium row `row` at `x*` (`d = 2n`
/// states): `∂H_d/∂x_row` for `row < d`, then `H_d(x*)`.
fn equilibrium_channel(row: usize, d: usize) -> usize {
    if row < d {
        gradient_channel(row)
    } else {
        VALUE_CHANNEL
    }
}

/// Equilibrium row `row` at `x*` (the one point of `star`) from a forward
/// pass there: `√w_e ∂H_d/∂x_row` for `row < d`, then `√w_e H_d(x*)`.
fn equilibrium_row(eq_scale: f64, star: &PointSet, d: usize, ws: &Workspace, row: usize) -> f64 {
    let plant = if row < d { star.h_grad[row] } else { star.h[0] };
    eq_scale * (plant + ws.output(equilibrium_channel(row, d), 0, 0))
}

/// The `2n + 1` rows at `x*`.
fn star_point_rows(
    ctx: &RowContext<'_>,
    theta_h: &[f64],
    star: &PointSet,
    res: &mut [f64],
    jac: &mut [f64],
) {
    let d = 2 * ctx.n;
    let p = ctx.net.param_count();
    let mut ws = Workspace::default();
    let mut adj = Vec::new();
    let order = if ctx.rest.is_empty() {
        Order::Gradient
    } else {
        Order::Hessian
    };
    ctx.net.forward(theta_h, &star.x[..d], order, &mut ws);
    for row in 0..=d {
        res[row] = equilibrium_row(ctx.eq_scale, star, d, &ws, row);
        clear(&mut adj, ws.out.len());
        adj[ws.output_index(equilibrium_channel(row, d), 0, 0)] = ctx.eq_scale;
        adjoint_row(
            ctx.net,
            theta_h,
            &mut ws,
            &adj,
            &mut jac[row * p..(row + 1) * p],
        );
    }
    if ctx.rest.is_empty() {
        return;
    }
    let n = ctx.n;
    let h_d_qq = star_h_d_qq(star, &ws, n);
    let pairs = crate::nn::kernel::hessian_pairs(d);
    let mut row = d + 1;
    for target in ctx.rest {
        let shift = RestShift::of(&ctx.a, &h_d_qq, target, ctx.rest_damping);
        for i in 0..n {
            let jac_row = &mut jac[row * p..(row + 1) * p];
            let Some(shift) = &shift else {
                // A NaN row: the step is refused, as for a NaN loss.
                res[row] = f64::NAN;
                jac_row.iter_mut().for_each(|v| *v = 0.0);
                row += 1;
                continue;
            };
            res[row] = ctx.rest_scale * shift.shift[i];
            let mut seed = nalgebra::DVector::zeros(n);
            seed[i] = ctx.rest_scale;
            clear(&mut adj, ws.out.len());
            add_hessian_adjoint(&mut adj, &ws, &shift.hessian_coefficients(&seed), &pairs, d);
            adjoint_row(ctx.net, theta_h, &mut ws, &adj, jac_row);
            row += 1;
        }
    }
}

/// `JᵀJ` (`params × params`, symmetric, both triangles filled).
pub struct Gram {
    matrix: Mat<f64>,
    /// The rows `∇H_d(x*)` (residuals, and their Jacobian row-major), which
    /// [`solve`] satisfies to first order; empty: an unconstrained step.
    equilibrium: EquilibriumRows,
}

/// The `2n` rows `√w_e ∇H_d(x*)` of a [`Gram`]: the step keeps them at
/// zero to first order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EquilibriumRows {
    pub residuals: Vec<f64>,
    /// `residuals.len() × params`, row-major.
    pub jacobian: Vec<f64>,
}

impl Gram {
    pub fn dim(&self) -> usize {
        self.matrix.nrows()
    }
    /// Entry `(i, j)`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.matrix[(i, j)]
    }
    /// `JᵀJ v`.
    pub fn times(&self, v: &[f64]) -> Vec<f64> {
        let col = ColRef::from_slice(v);
        let product: Col<f64> = &self.matrix * col;
        product.iter().copied().collect()
    }
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.dim() * self.dim() * std::mem::size_of::<f64>()
    }
}

/// Columns of `JᵀJ` per block: one block is one task natively, and one
/// slice of a [`GramBuild`] in the browser.
pub(crate) const GRAM_BLOCK: usize = 32;

/// `JᵀJ` by column blocks of its lower triangle (half the flops of the
/// full product). Each block is one sequential product of `faer`, so a
/// block's entries have one reduction order; natively the blocks run in
/// parallel, and the result does not depend on the threads.
pub fn gram(rows: &Rows) -> Gram {
    let mut build = GramBuild::new(rows.params);
    build.advance(rows, usize::MAX);
    build.finish()
}

/// [`gram`] a few column blocks at a time (bit-identical to one call).
#[derive(Clone, Debug)]
pub struct GramBuild {
    params: usize,
    starts: Vec<usize>,
    blocks: Vec<Mat<f64>>,
}

impl GramBuild {
    pub fn new(params: usize) -> Self {
        Self {
            params,
            starts: (0..params).step_by(GRAM_BLOCK).collect(),
            blocks: Vec::new(),
        }
    }

    pub fn is_done(&self) -> bool {
        self.blocks.len() >= self.starts.len()
    }

    /// Up to `count` more column blocks of `rows` (the rows of [`Self::new`]).
    pub fn advance(&mut self, rows: &Rows, count: usize) {
        let p = self.params;
        let done = self.blocks.len();
        let end = done.saturating_add(count).min(self.starts.len());
        let block = |&c0: &usize| gram_block(rows, p, c0);
        let todo = &self.starts[done..end];
        #[cfg(not(target_arch = "wasm32"))]
        let blocks: Vec<Mat<f64>> = {
            use rayon::prelude::*;
            todo.par_iter().map(block).collect()
        };
        #[cfg(target_arch = "wasm32")]
        let blocks: Vec<Mat<f64>> = todo.iter().map(block).collect();
        self.blocks.extend(blocks);
    }

    /// The lower triangle from the blocks, packed column by column (all
    /// of them: see [`Self::is_done`]).
    pub(crate) fn packed_lower(&self) -> GramPart {
        let p = self.params;
        let mut lower = vec![0.0; p * (p + 1) / 2];
        for (&c0, b) in self.starts.iter().zip(&self.blocks) {
            for jj in 0..b.ncols() {
                let j = c0 + jj;
                let offset = packed_offset(p, j);
                for i in j..p {
                    lower[offset + (i - j)] = b[(i - c0, jj)];
                }
            }
        }
        GramPart {
            params: p,
            lower,
            equilibrium: EquilibriumRows::default(),
        }
    }

    /// The symmetric matrix from the blocks (all of them: see [`Self::is_done`]).
    pub fn finish(self) -> Gram {
        let p = self.params;
        let mut matrix = Mat::<f64>::zeros(p, p);
        for (&c0, b) in self.starts.iter().zip(&self.blocks) {
            for j in 0..b.ncols() {
                for i in j..b.nrows() {
                    let v = b[(i, j)];
                    matrix[(c0 + i, c0 + j)] = v;
                    matrix[(c0 + j, c0 + i)] = v;
                }
            }
        }
        Gram {
            matrix,
            equilibrium: EquilibriumRows::default(),
        }
    }
}

/// One share of `JᵀJ`: the lower triangle, packed column by column, of the
/// product of one block's rows (or of the rows at `x*`). `JᵀJ` is the sum
/// of every part in part order (`GramSum`), whoever computed them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GramPart {
    pub params: usize,
    pub lower: Vec<f64>,
    /// The part at `x*`: its `∇H_d(x*)` rows (empty in the others).
    pub equilibrium: EquilibriumRows,
}

/// Column block `c0` of `JᵀJ`: rows `c0..p`, columns `c0..c0 + width`.
#[cfg(not(target_arch = "wasm32"))]
fn gram_block(rows: &Rows, p: usize, c0: usize) -> Mat<f64> {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatRef, Par};
    // Row-major `m × p` read column-major is `Jᵀ` (`p × m`).
    let jt = MatRef::from_column_major_slice(&rows.jacobian, p, rows.count());
    let width = GRAM_BLOCK.min(p - c0);
    let mut out = Mat::<f64>::zeros(p - c0, width);
    matmul(
        out.as_mut(),
        Accum::Replace,
        jt.subrows(c0, p - c0),
        jt.subrows(c0, width).transpose(),
        1.0,
        Par::Seq,
    );
    out
}

/// [`gram_block`] on wasm32, where faer's matmul has no SIMD kernel (`JᵀJ`
/// took 11–17× the native single-thread time in Chromium): the kernel's
/// GEMM (matrixmultiply, simd128). `Jᵀ[c0.., :]` is the row-major Jacobian
/// from column `c0` read with strides `(1, p)`, the columns
/// `J[:, c0..c0 + width]` with `(p, 1)`.
#[cfg(target_arch = "wasm32")]
fn gram_block(rows: &Rows, p: usize, c0: usize) -> Mat<f64> {
    gram_block_strided(rows, p, c0)
}

/// The strided GEMM of the wasm32 [`gram_block`] (built natively for its
/// test against faer's).
#[cfg(any(target_arch = "wasm32", test))]
fn gram_block_strided(rows: &Rows, p: usize, c0: usize) -> Mat<f64> {
    let (height, width) = (p - c0, GRAM_BLOCK.min(p - c0));
    let mut out = vec![0.0; height * width];
    let from_c0 = &rows.jacobian[c0..];
    crate::nn::simd::gemm(
        height,
        rows.count(),
        width,
        1.0,
        from_c0,
        (1, p),
        from_c0,
        (p, 1),
        0.0,
        &mut out,
        (1, height),
    );
    Mat::from_fn(height, width, |i, j| out[i + j * height])
}

/// Parts of `JᵀJ` for `loss`: one per block of points
/// ([`Loss::block_count`]), then one of the rows at `x*`.
pub(crate) fn gram_part_count(loss: &Loss) -> usize {
    loss.block_count() + 1
}

/// Part `part` of `JᵀJ` at `theta_h` (see [`gram_part_count`]): the rows
/// of that block's points, or for the last part those at `x*`, and their
/// product. Natively in parallel over points and column blocks.
pub(crate) fn gram_part(loss: &Loss, theta_h: &[f64], part: usize) -> GramPart {
    let blocks = loss.block_count();
    let mut build = if part < blocks {
        let start = (part * CHUNK_POINTS).min(loss.point_count());
        let end = ((part + 1) * CHUNK_POINTS).min(loss.point_count());
        RowsBuild::of_points(loss, start..end, false)
    } else {
        RowsBuild::of_points(loss, 0..0, loss.residual_sets().1.is_some())
    };
    build.advance(loss, theta_h, usize::MAX);
    let rows = build.finish();
    let mut gram = GramBuild::new(rows.params);
    gram.advance(&rows, usize::MAX);
    let mut part_out = gram.packed_lower();
    if part >= blocks && rows.count() > 0 && loss.rest_targets().is_empty() {
        // The star part's rows start with the 2n of ∇H_d(x*). Not for a
        // robust run: it trades them against the rest-point rows (the
        // equilibrium weighed 10, docs/METHOD.md §12), and held at zero its
        // pendulum rested only 1.16× closer to x* than the nominal law
        // (tests/robust_training.rs asks 1.5×).
        let d = 2 * loss.system().dof();
        part_out.equilibrium = EquilibriumRows {
            residuals: rows.residuals[..d].to_vec(),
            jacobian: rows.jacobian[..d * rows.params].to_vec(),
        };
    }
    part_out
}

/// Offset of column `j`'s diagonal entry in a packed lower triangle.
fn packed_offset(p: usize, j: usize) -> usize {
    j * p - j * j.saturating_sub(1) / 2
}

/// Adds [`GramPart`]s, in the order given, into `JᵀJ`.
#[derive(Clone, Debug)]
pub(crate) struct GramSum {
    params: usize,
    lower: Vec<f64>,
    equilibrium: EquilibriumRows,
}

impl GramSum {
    pub fn new(params: usize) -> Self {
        Self {
            params,
            lower: vec![0.0; params * (params + 1) / 2],
            equilibrium: EquilibriumRows::default(),
        }
    }

    /// Adds one part (of the same size).
    pub fn add(&mut self, part: &GramPart) {
        for (sum, v) in self.lower.iter_mut().zip(&part.lower) {
            *sum += v;
        }
        if !part.equilibrium.residuals.is_empty() {
            self.equilibrium = part.equilibrium.clone();
        }
    }

    /// The symmetric matrix.
    pub fn finish(self) -> Gram {
        let p = self.params;
        let mut matrix = Mat::<f64>::zeros(p, p);
        for j in 0..p {
            let column = &self.lower[packed_offset(p, j)..packed_offset(p, j) + (p - j)];
            for (k, &v) in column.iter().enumerate() {
                matrix[(j + k, j)] = v;
                matrix[(j, j + k)] = v;
            }
        }
        Gram {
            matrix,
            equilibrium: self.equilibrium,
        }
    }
}

/// Levenberg–Marquardt damping state (Nielsen's schedule).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Damping {
    pub mu: f64,
    pub nu: f64,
}

/// `μ` never falls below this after a rejection (so `μ = 0` recovers).
pub(crate) const MU_FLOOR: f64 = 1e-12;

impl Default for Damping {
    fn default() -> Self {
        Self { mu: 1e-3, nu: 2.0 }
    }
}

impl Damping {
    /// A step with gain ratio `rho > 0` was taken.
    pub fn accept(&mut self, rho: f64) {
        let t = 2.0 * rho - 1.0;
        self.mu *= (1.0 / 3.0_f64).max(1.0 - t * t * t);
        self.mu = self.mu.max(MU_FLOOR);
        self.nu = 2.0;
    }
    /// The step was rejected or could not be computed.
    pub fn reject(&mut self) {
        self.mu = (self.mu * self.nu).max(MU_FLOOR);
        self.nu *= 2.0;
    }
}

/// The scale of the damping term: the mean of `diag(JᵀJ)`, so that `μ` is
/// dimensionless. The damping is `μ·scale·I` (Levenberg's), not
/// Marquardt's `μ diag(JᵀJ)`: measured on the pendulum (`J1 = -0.5`,
/// seeds 0–3), Marquardt's scaling lets weights whose column of `J` is
/// nearly zero (saturated units) take steps of norm ~10³, the gain ratio
/// collapses, `μ` climbs to 10²–10⁵ and the run stalls at a matching
/// error of 4 % (three seeds of four needed L-BFGS after it, one failed);
/// with `μ·scale·I` all four passed SPEC §7 in 25–46 iterations.
pub fn damping_scale(gram: &Gram) -> f64 {
    let p = gram.dim().max(1);
    let mean = (0..gram.dim()).map(|i| gram.get(i, i)).sum::<f64>() / p as f64;
    if mean.is_finite() && mean > 0.0 {
        mean
    } else {
        1.0
    }
}

/// `δ` solving `(JᵀJ + μ·scale·I) δ = −g/2` (`g` the loss gradient) by
/// dense Cholesky, or `None` if the factorisation fails or the step is not
/// finite. No constraint (see [`solve_step`]).
pub fn solve(gram: &Gram, scale: f64, grad: &[f64], mu: f64) -> Option<Vec<f64>> {
    let (_, unconstrained) = factor_and_solve(gram, scale, grad, mu)?;
    finite(unconstrained)
}

/// A Gauss–Newton step: the one constrained to the equilibrium rows where
/// the [`Gram`] carries them, and the unconstrained one.
pub struct Step {
    pub delta: Vec<f64>,
    pub unconstrained: Vec<f64>,
    /// `None` without equilibrium rows, or if `A K⁻¹ Aᵀ` is singular.
    pub projection: Option<Projection>,
}

/// `r ↦ −Y (A Y)⁻¹ r`, `Y = K⁻¹Aᵀ` (`K = JᵀJ + μ s I`, `A` the equilibrium
/// rows' Jacobian): the change of the weights that moves those rows by
/// `−r` to first order at the least cost in the step's model.
pub struct Projection {
    y: Mat<f64>,
    s_llt: faer::linalg::solvers::Llt<f64>,
}

impl Projection {
    /// The change that cancels the rows' residuals `r` to first order.
    pub fn correction(&self, r: &[f64]) -> Vec<f64> {
        let nu = self.s_llt.solve(Col::<f64>::from_fn(r.len(), |i| r[i]));
        let change = &self.y * &nu;
        change.iter().map(|v| -v).collect()
    }
}

fn finite(delta: Vec<f64>) -> Option<Vec<f64>> {
    delta.iter().all(|v| v.is_finite()).then_some(delta)
}

fn factor_and_solve(
    gram: &Gram,
    scale: f64,
    grad: &[f64],
    mu: f64,
) -> Option<(faer::linalg::solvers::Llt<f64>, Vec<f64>)> {
    let mut system = gram.matrix.clone();
    for i in 0..system.nrows() {
        system[(i, i)] += mu * scale;
    }
    let llt = system.llt(Side::Lower).ok()?;
    let rhs = Col::<f64>::from_fn(grad.len(), |i| -0.5 * grad[i]);
    let delta = llt.solve(&rhs).iter().copied().collect();
    Some((llt, delta))
}

/// The step of least model value `gᵀδ + δᵀJᵀJδ + μ s |δ|²` with the
/// equilibrium rows held at zero to first order, `r_e + A δ = 0` (KKT:
/// `δ = δ₀ − Y ν`, `(A Y) ν = A δ₀ + r_e`), and the unconstrained `δ₀`;
/// `None` if the factorisation fails or `δ₀` is not finite.
///
/// Why: the check asks `|∇H_d(x*)| < 1e-3` while the loss only weighs it
/// against the matching error, so the unconstrained steps let it wander
/// between 1e-3 and 1e-2 long after matching passes (the pendulum `J1 =
/// 1`, seed 0: 48 iterations to the check, 25 with the constraint).
pub fn solve_step(gram: &Gram, scale: f64, grad: &[f64], mu: f64) -> Option<Step> {
    let (llt, unconstrained) = factor_and_solve(gram, scale, grad, mu)?;
    let unconstrained = finite(unconstrained)?;
    let eq = &gram.equilibrium;
    let (k, p) = (eq.residuals.len(), grad.len());
    let a = (k > 0 && eq.jacobian.len() == k * p)
        .then(|| MatRef::from_row_major_slice(&eq.jacobian, k, p));
    let projection = a.and_then(|a| {
        let y = llt.solve(a.transpose().to_owned());
        let s = a * &y;
        s.llt(Side::Lower).ok().map(|s_llt| Projection { y, s_llt })
    });
    let delta = match (&projection, a) {
        (Some(projection), Some(a)) => {
            let a_delta = a * ColRef::from_slice(&unconstrained);
            let r: Vec<f64> = (0..k).map(|i| a_delta[i] + eq.residuals[i]).collect();
            let change = projection.correction(&r);
            unconstrained
                .iter()
                .zip(&change)
                .map(|(d, c)| d + c)
                .collect()
        }
        _ => unconstrained.clone(),
    };
    Some(Step {
        delta: finite(delta).unwrap_or_else(|| unconstrained.clone()),
        unconstrained,
        projection,
    })
}

/// Second-order corrections of a constrained step at most: each takes
/// the equilibrium rows at the trial weights (one forward pass at `x*`)
/// and cancels them again with the step's [`Projection`].
const SECOND_ORDER_CORRECTIONS: usize = 6;

/// The step to try from `theta_h`: the constrained one with second-order
/// corrections (kept while they shrink the equilibrium rows at the trial
/// weights, which the linearisation alone leaves at 1e-3–1e-2 after a
/// large step), or the unconstrained one where the constrained one's
/// model predicts no reduction.
pub(crate) fn corrected(
    loss: &Loss,
    theta_h: &[f64],
    step: Step,
    gram: &Gram,
    grad: &[f64],
) -> Vec<f64> {
    let Some(projection) = &step.projection else {
        return step.delta;
    };
    let norm = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let at = |delta: &[f64]| -> Vec<f64> {
        let trial: Vec<f64> = theta_h.iter().zip(delta).map(|(t, d)| t + d).collect();
        equilibrium_residuals(loss, &trial)
    };
    let mut delta = step.delta;
    let mut r = at(&delta);
    for _ in 0..SECOND_ORDER_CORRECTIONS {
        let r_norm = norm(&r);
        if !r_norm.is_finite() || r_norm < 1e-12 {
            break;
        }
        let candidate: Vec<f64> = delta
            .iter()
            .zip(projection.correction(&r))
            .map(|(d, c)| d + c)
            .collect();
        let r_candidate = at(&candidate);
        // Kept only while the rows shrink (a NaN norm stops too).
        let shrinks = norm(&r_candidate) < r_norm;
        if !shrinks {
            break;
        }
        delta = candidate;
        r = r_candidate;
    }
    if predicted_reduction(gram, grad, &delta) > 0.0 {
        delta
    } else {
        step.unconstrained
    }
}

/// `√w_e ∇H_d(x*)` at `theta_h`: the residuals of the equilibrium rows
/// (one forward pass at `x*`; empty without them).
pub(crate) fn equilibrium_residuals(loss: &Loss, theta_h: &[f64]) -> Vec<f64> {
    let Some(star) = loss.residual_sets().1 else {
        return Vec::new();
    };
    let d = 2 * loss.system().dof();
    let eq_scale = loss.term_weights.eq.max(0.0).sqrt();
    let mut ws = Workspace::default();
    loss.nets()
        .h_a
        .forward(theta_h, &star.x[..d], Order::Gradient, &mut ws);
    (0..d)
        .map(|row| equilibrium_row(eq_scale, star, d, &ws, row))
        .collect()
}

/// The model's predicted reduction `−(gᵀδ + δᵀJᵀJδ)`.
pub fn predicted_reduction(gram: &Gram, grad: &[f64], delta: &[f64]) -> f64 {
    let curvature: f64 = gram
        .times(delta)
        .iter()
        .zip(delta)
        .map(|(a, b)| a * b)
        .sum();
    let slope: f64 = grad.iter().zip(delta).map(|(a, b)| a * b).sum();
    -(slope + curvature)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The constrained step is the KKT solution of the damped model with
    /// the equilibrium rows held, `[K Aᵀ; A 0] [δ; ν] = [−g/2; −r_e]`
    /// (solved here by nalgebra's LU, an independent route), and it moves
    /// those rows to zero to first order.
    #[test]
    fn the_constrained_step_solves_the_kkt_system() {
        let (m, p, k) = (40, 9, 2);
        let value = |i: usize| ((i * 7919 + 17) % 1013) as f64 / 1013.0 - 0.5;
        let rows = Rows {
            residuals: (0..m).map(|i| value(3 * i + 1)).collect(),
            jacobian: (0..m * p).map(value).collect(),
            params: p,
        };
        let mut jtj = gram(&rows);
        let residuals: Vec<f64> = (0..k).map(|i| value(5 * i + 2)).collect();
        let a_rows: Vec<f64> = (0..k * p).map(|i| value(11 * i + 3)).collect();
        jtj.equilibrium = EquilibriumRows {
            residuals: residuals.clone(),
            jacobian: a_rows.clone(),
        };
        let grad: Vec<f64> = rows.jt_r().iter().map(|v| 2.0 * v).collect();
        let (scale, mu) = (damping_scale(&jtj), 0.3);
        let step = solve_step(&jtj, scale, &grad, mu).expect("a step");
        let unconstrained = solve(&jtj, scale, &grad, mu).expect("a step");
        assert_eq!(step.unconstrained, unconstrained);
        let mut kkt = DMatrix::<f64>::zeros(p + k, p + k);
        let mut rhs = nalgebra::DVector::<f64>::zeros(p + k);
        for i in 0..p {
            for j in 0..p {
                kkt[(i, j)] = jtj.get(i, j) + if i == j { mu * scale } else { 0.0 };
            }
            rhs[i] = -0.5 * grad[i];
        }
        for r in 0..k {
            for j in 0..p {
                kkt[(p + r, j)] = a_rows[r * p + j];
                kkt[(j, p + r)] = a_rows[r * p + j];
            }
            rhs[p + r] = -residuals[r];
        }
        let reference = kkt.lu().solve(&rhs).expect("KKT solvable");
        for i in 0..p {
            assert!(
                (step.delta[i] - reference[i]).abs() <= 1e-10 * (1.0 + reference[i].abs()),
                "δ[{i}]: {} against {}",
                step.delta[i],
                reference[i]
            );
        }
        for r in 0..k {
            let moved: f64 = (0..p).map(|j| a_rows[r * p + j] * step.delta[j]).sum();
            assert!((residuals[r] + moved).abs() < 1e-12, "row {r}");
        }
        // The projection cancels any residuals of the rows to first order.
        let projection = step.projection.expect("A K⁻¹ Aᵀ is regular here");
        let change = projection.correction(&[0.25, -0.5]);
        for (r, want) in [-0.25, 0.5].iter().enumerate() {
            let moved: f64 = (0..p).map(|j| a_rows[r * p + j] * change[j]).sum();
            assert!((moved - want).abs() < 1e-12, "row {r}: {moved}");
        }
    }

    /// The wasm32 block (strided GEMM over the row-major Jacobian) is the
    /// native one (faer's matmul) to rounding, for every block of a
    /// Jacobian whose width is not a multiple of the block.
    #[test]
    fn the_wasm_gram_block_is_the_native_one() {
        let (m, p) = (37, 2 * GRAM_BLOCK + 5);
        let jacobian: Vec<f64> = (0..m * p)
            .map(|k| ((k * 7919) % 1013) as f64 / 1013.0 - 0.5)
            .collect();
        let rows = Rows {
            residuals: vec![0.0; m],
            jacobian,
            params: p,
        };
        for c0 in (0..p).step_by(GRAM_BLOCK) {
            let native = gram_block(&rows, p, c0);
            let strided = gram_block_strided(&rows, p, c0);
            assert_eq!(
                (native.nrows(), native.ncols()),
                (strided.nrows(), strided.ncols()),
                "block {c0}: shape"
            );
            for j in 0..native.ncols() {
                for i in 0..native.nrows() {
                    let (a, b) = (native[(i, j)], strided[(i, j)]);
                    assert!(
                        (a - b).abs() <= 1e-12 * (1.0 + a.abs()),
                        "block {c0} ({i}, {j}): {a} against {b}"
                    );
                }
            }
        }
    }
}
