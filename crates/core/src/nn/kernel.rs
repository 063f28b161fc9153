//! Tanh multilayer perceptrons with exact input derivatives (SPEC §3).
//!
//! One batched forward pass propagates, for every point, the value, the
//! input Jacobian and the input Hessian ("channels") through the layers;
//! each layer is a single GEMM over all channels and points. The reverse
//! pass is its exact adjoint and yields the gradient of any loss of those
//! outputs with respect to every weight. No AD crate does this fast enough
//! on wasm32 (see ARCHITECTURE.md), hence the hand-derived kernel; it is
//! tested against num-dual and finite differences.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::nn::rng::uniform01;
use crate::nn::simd::{gemm, tanh_into};

/// How many input derivatives a forward pass carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// Value only.
    Value,
    /// Value and input gradient.
    Gradient,
    /// Value, input gradient and input Hessian.
    Hessian,
}

/// Number of channels (value, gradient components, Hessian pairs `j ≤ k`).
pub(crate) fn channel_count(order: Order, input_dim: usize) -> usize {
    match order {
        Order::Value => 1,
        Order::Gradient => 1 + input_dim,
        Order::Hessian => 1 + input_dim + input_dim * (input_dim + 1) / 2,
    }
}

/// Hessian pairs `(j, k)`, `j ≤ k`, in channel order.
pub(crate) fn hessian_pairs(input_dim: usize) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for j in 0..input_dim {
        for k in j..input_dim {
            pairs.push((j, k));
        }
    }
    pairs
}

/// The value channel (channel 0).
pub(crate) const VALUE_CHANNEL: usize = 0;

/// Channel index of the input-gradient component `j`.
pub(crate) fn gradient_channel(j: usize) -> usize {
    1 + j
}

/// Channel index of Hessian entry `(j, k)` (either order).
pub fn hessian_channel(input_dim: usize, j: usize, k: usize) -> usize {
    let (a, b) = if j <= k { (j, k) } else { (k, j) };
    // Rows before `a` hold d + (d-1) + … + (d-a+1) pairs.
    1 + input_dim + a * (2 * input_dim + 1 - a) / 2 + (b - a)
}

/// Layer sizes and the affine input/output scaling used in training.
///
/// The network computes `out = output_scale · N(θ; (x - input_center) ⊙ input_scale)`.
/// On export the scaling is folded into the first and last layers
/// ([`Mlp::folded_layers`]) so files hold plain weights on unscaled `x`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    /// `[input, hidden…, output]`.
    pub sizes: Vec<usize>,
    pub input_center: Vec<f64>,
    pub input_scale: Vec<f64>,
    pub output_scale: f64,
}

/// One dense layer, weight `out × in` row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layer {
    pub weight: Vec<Vec<f64>>,
    pub bias: Vec<f64>,
}

impl Mlp {
    /// A plain network (no scaling).
    pub fn new(sizes: Vec<usize>) -> Self {
        let d = sizes[0];
        Self {
            sizes,
            input_center: vec![0.0; d],
            input_scale: vec![1.0; d],
            output_scale: 1.0,
        }
    }
    pub(crate) fn input_dim(&self) -> usize {
        self.sizes[0]
    }
    pub(crate) fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }
    pub(crate) fn layer_count(&self) -> usize {
        self.sizes.len() - 1
    }
    /// Number of weights and biases.
    pub fn param_count(&self) -> usize {
        self.sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }
    /// Offset of layer `l`'s weight block in the flat parameter vector;
    /// its bias follows the weights.
    fn layer_offset(&self, layer: usize) -> usize {
        self.sizes[..=layer]
            .windows(2)
            .map(|w| w[0] * w[1] + w[1])
            .sum()
    }
    /// Layer `l`'s weight (`out × in`, row-major) and bias in the flat
    /// parameter vector, or in a gradient of the same layout.
    fn layer_params<'a>(&self, params: &'a [f64], layer: usize) -> (&'a [f64], &'a [f64]) {
        let weights = self.sizes[layer] * self.sizes[layer + 1];
        let off = self.layer_offset(layer);
        params[off..off + weights + self.sizes[layer + 1]].split_at(weights)
    }
    /// [`Mlp::layer_params`], mutable (to add a layer's gradient).
    fn layer_params_mut<'a>(
        &self,
        params: &'a mut [f64],
        layer: usize,
    ) -> (&'a mut [f64], &'a mut [f64]) {
        let weights = self.sizes[layer] * self.sizes[layer + 1];
        let off = self.layer_offset(layer);
        params[off..off + weights + self.sizes[layer + 1]].split_at_mut(weights)
    }

    /// Glorot-uniform weights, zero biases, from a seeded ChaCha8 stream
    /// (portable: the same numbers natively and on wasm32).
    pub fn glorot_init(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let mut params = Vec::with_capacity(self.param_count());
        for w in self.sizes.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
            for _ in 0..fan_in * fan_out {
                params.push(limit * (2.0 * uniform01(rng) - 1.0));
            }
            params.extend(std::iter::repeat_n(0.0, fan_out));
        }
        params
    }

    /// The layers as trained (without the scaling folded in): the C export
    /// repeats this network's arithmetic, scaling and all, so that it
    /// rounds as the Rust evaluation does.
    pub(crate) fn raw_layers(&self, params: &[f64]) -> Vec<Layer> {
        (0..self.layer_count())
            .map(|l| {
                let (weight, bias) = self.layer_params(params, l);
                Layer {
                    weight: weight
                        .chunks_exact(self.sizes[l])
                        .map(<[f64]>::to_vec)
                        .collect(),
                    bias: bias.to_vec(),
                }
            })
            .collect()
    }

    /// Layers with the input and output scaling folded in, so that they
    /// compute the same function of the unscaled input.
    pub fn folded_layers(&self, params: &[f64]) -> Vec<Layer> {
        let last = self.layer_count() - 1;
        (0..self.layer_count())
            .map(|l| {
                let (weight, bias) = self.layer_params(params, l);
                let mut weight: Vec<Vec<f64>> = weight
                    .chunks_exact(self.sizes[l])
                    .map(<[f64]>::to_vec)
                    .collect();
                let mut bias = bias.to_vec();
                if l == 0 {
                    for (row, b) in weight.iter_mut().zip(bias.iter_mut()) {
                        for (j, w) in row.iter_mut().enumerate() {
                            *w *= self.input_scale[j];
                            *b -= *w * self.input_center[j];
                        }
                    }
                }
                if l == last {
                    for (row, b) in weight.iter_mut().zip(bias.iter_mut()) {
                        row.iter_mut().for_each(|w| *w *= self.output_scale);
                        *b *= self.output_scale;
                    }
                }
                Layer { weight, bias }
            })
            .collect()
    }

    /// The parameters, in this network's scaling, that compute the same
    /// function as the plain `layers` (the inverse of
    /// [`Mlp::folded_layers`]: a file's weights continued in training);
    /// `None` if the shapes differ.
    pub fn params_for_layers(&self, layers: &[Layer]) -> Option<Vec<f64>> {
        let shapes_agree = layers.len() == self.layer_count()
            && layers.iter().enumerate().all(|(l, layer)| {
                layer.bias.len() == self.sizes[l + 1]
                    && layer.weight.len() == self.sizes[l + 1]
                    && layer.weight.iter().all(|row| row.len() == self.sizes[l])
            });
        if !shapes_agree {
            return None;
        }
        let last = self.layer_count() - 1;
        let mut params = Vec::with_capacity(self.param_count());
        for (l, layer) in layers.iter().enumerate() {
            let mut weight = layer.weight.clone();
            let mut bias = layer.bias.clone();
            if l == 0 {
                // W x + b = W' ((x − c) ⊙ s) + b' with W' = W / s, b' = b + W c.
                for (row, b) in weight.iter_mut().zip(bias.iter_mut()) {
                    for (j, w) in row.iter_mut().enumerate() {
                        *b += *w * self.input_center[j];
                        *w /= self.input_scale[j];
                    }
                }
            }
            if l == last {
                for (row, b) in weight.iter_mut().zip(bias.iter_mut()) {
                    row.iter_mut().for_each(|w| *w /= self.output_scale);
                    *b /= self.output_scale;
                }
            }
            params.extend(weight.into_iter().flatten());
            params.extend(bias);
        }
        Some(params)
    }

    /// The plain network and flat parameters that a list of layers defines.
    pub(crate) fn from_layers(layers: &[Layer]) -> Result<(Self, Vec<f64>), LayersError> {
        if layers.is_empty() {
            return Err(LayersError::Empty);
        }
        let mut sizes = vec![];
        let mut params = vec![];
        for (layer_index, layer) in layers.iter().enumerate() {
            let n_out = layer.weight.len();
            if n_out == 0 {
                return Err(LayersError::NoRows { layer: layer_index });
            }
            let n_in = layer.weight[0].len();
            if n_in == 0 {
                return Err(LayersError::NoColumns { layer: layer_index });
            }
            if let Some(prev) = sizes.last() {
                if *prev != n_in {
                    return Err(LayersError::Mismatch {
                        layer: layer_index,
                        columns: n_in,
                        previous: *prev,
                    });
                }
            } else {
                sizes.push(n_in);
            }
            if layer.weight.iter().any(|row| row.len() != n_in) {
                return Err(LayersError::RaggedRows { layer: layer_index });
            }
            if layer.bias.len() != n_out {
                return Err(LayersError::BiasLength {
                    layer: layer_index,
                    bias: layer.bias.len(),
                    rows: n_out,
                });
            }
            for row in &layer.weight {
                params.extend_from_slice(row);
            }
            params.extend_from_slice(&layer.bias);
            sizes.push(n_out);
        }
        if let Some(bad) = params.iter().find(|v| !v.is_finite()) {
            return Err(LayersError::NonFinite(*bad));
        }
        Ok((Mlp::new(sizes), params))
    }
}

/// A list of layers that is not a network ([`Mlp::from_layers`]).
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub(crate) enum LayersError {
    #[error("a network needs at least one layer")]
    Empty,
    #[error("layer {layer}: weight has no rows")]
    NoRows { layer: usize },
    #[error("layer {layer}: weight has no columns")]
    NoColumns { layer: usize },
    #[error(
        "layer {layer}: weight has {columns} columns but the previous layer has {previous} outputs"
    )]
    Mismatch {
        layer: usize,
        columns: usize,
        previous: usize,
    },
    #[error("layer {layer}: weight rows have different lengths")]
    RaggedRows { layer: usize },
    #[error("layer {layer}: bias has {bias} entries but weight has {rows} rows")]
    BiasLength {
        layer: usize,
        bias: usize,
        rows: usize,
    },
    #[error("a weight is not a finite number ({0})")]
    NonFinite(f64),
}

/// Buffers of one batched pass, reused across steps (no allocation inside
/// a training step once sized).
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    order_channels: usize,
    points: usize,
    /// Outputs per point and channel (the network's output width).
    outputs: usize,
    /// Scaled inputs, `points × d`.
    input: Vec<f64>,
    /// Per hidden layer: pre-activations, `(channels·points) × width`.
    pre: Vec<Vec<f64>>,
    /// Per hidden layer: activations and their derivative channels.
    act: Vec<Vec<f64>>,
    /// Network outputs, `(channels·points) × outputs`, output scale applied;
    /// read through [`Workspace::output`].
    pub out: Vec<f64>,
    /// Adjoint scratch, two buffers of the widest layer.
    adj_a: Vec<f64>,
    adj_b: Vec<f64>,
    /// Elementwise scratch (`s1`, `s2` and their adjoints), one block each.
    scratch: [Vec<f64>; 4],
}

impl Workspace {
    pub fn points(&self) -> usize {
        self.points
    }
    pub fn channels(&self) -> usize {
        self.order_channels
    }
    /// Where output `o` of `channel` at `point` lies in `out` (and in any
    /// adjoint of the same layout): the one place that knows the layout.
    pub(crate) fn output_index(&self, channel: usize, point: usize, o: usize) -> usize {
        (channel * self.points + point) * self.outputs + o
    }
    /// Output `o` of `channel` at `point`, after [`Mlp::forward`].
    pub fn output(&self, channel: usize, point: usize, o: usize) -> f64 {
        self.out[self.output_index(channel, point, o)]
    }
    /// Every output of `channel` at `point`.
    pub(crate) fn point_outputs(&self, channel: usize, point: usize) -> &[f64] {
        let start = self.output_index(channel, point, 0);
        &self.out[start..start + self.outputs]
    }
}

/// Zeroed buffer of `len` (for buffers that are accumulated into).
fn resize(buffer: &mut Vec<f64>, len: usize) {
    buffer.clear();
    buffer.resize(len, 0.0);
}

/// Buffer of `len` with stale contents, for buffers that are overwritten
/// whole: zeroing them was 35 % of the forward pass (perf).
fn set_len(buffer: &mut Vec<f64>, len: usize) {
    buffer.resize(len, 0.0);
    buffer.truncate(len);
}

impl Mlp {
    /// Forward pass over `x` (`points × d`, row-major, unscaled) carrying
    /// the channels of `order`. Results are in `ws.out`; read them with
    /// [`Workspace::output`].
    pub fn forward(&self, params: &[f64], x: &[f64], order: Order, ws: &mut Workspace) {
        let d = self.input_dim();
        let pairs = if order == Order::Hessian {
            hessian_pairs(d)
        } else {
            vec![]
        };
        let hidden = self.layer_count() - 1;
        ws.order_channels = channel_count(order, d);
        ws.points = x.len() / d;
        ws.outputs = self.output_dim();
        ws.pre.resize(hidden, Vec::new());
        ws.act.resize(hidden, Vec::new());
        self.scale_input(x, ws);
        for l in 0..hidden {
            self.hidden_layer_forward(params, l, &pairs, ws);
        }
        self.output_layer_forward(params, ws);
    }

    /// `x̃ = (x - input_center) ⊙ input_scale` into `ws.input`.
    fn scale_input(&self, x: &[f64], ws: &mut Workspace) {
        let d = self.input_dim();
        let points = ws.points;
        set_len(&mut ws.input, points * d);
        for k in 0..points {
            for j in 0..d {
                ws.input[k * d + j] = (x[k * d + j] - self.input_center[j]) * self.input_scale[j];
            }
        }
    }

    /// Hidden layer `l`: the pre-activations of every channel, then `tanh`
    /// and its derivative channels.
    fn hidden_layer_forward(
        &self,
        params: &[f64],
        l: usize,
        pairs: &[(usize, usize)],
        ws: &mut Workspace,
    ) {
        let d = self.input_dim();
        let (points, channels) = (ws.points, ws.order_channels);
        let rows = channels * points;
        let (n_in, width) = (self.sizes[l], self.sizes[l + 1]);
        let (weight, bias) = self.layer_params(params, l);
        let mut pre = std::mem::take(&mut ws.pre[l]);
        set_len(&mut pre, rows * width);
        if l == 0 {
            self.first_layer_pre(weight, &ws.input, points, channels, &mut pre);
        } else {
            gemm(
                rows,
                n_in,
                width,
                1.0,
                &ws.act[l - 1],
                (n_in, 1),
                weight,
                (1, n_in),
                0.0,
                &mut pre,
                (width, 1),
            );
        }
        // The bias is a constant: it shifts the value rows only.
        for k in 0..points {
            for u in 0..width {
                pre[k * width + u] += bias[u];
            }
        }
        let mut act = std::mem::take(&mut ws.act[l]);
        set_len(&mut act, rows * width);
        let [s1, s2, _, _] = &mut ws.scratch;
        tanh_channels(&pre, &mut act, points * width, d, channels, pairs, s1, s2);
        ws.pre[l] = pre;
        ws.act[l] = act;
    }

    /// The first layer's pre-activations without bias: value rows `x̃ Wᵀ`;
    /// derivative rows are constants of `W`.
    fn first_layer_pre(
        &self,
        weight: &[f64],
        input: &[f64],
        points: usize,
        channels: usize,
        pre: &mut [f64],
    ) {
        let (d, width) = (self.sizes[0], self.sizes[1]);
        gemm(
            points,
            d,
            width,
            1.0,
            input,
            (d, 1),
            weight,
            (1, d),
            0.0,
            &mut pre[..points * width],
            (width, 1),
        );
        // An affine layer's input Hessian is zero.
        if channels > 1 + d {
            pre[(1 + d) * points * width..].fill(0.0);
        }
        if channels > 1 {
            for j in 0..d {
                let block = &mut pre[(1 + j) * points * width..(2 + j) * points * width];
                for k in 0..points {
                    for u in 0..width {
                        block[k * width + u] = weight[u * d + j] * self.input_scale[j];
                    }
                }
            }
        }
    }

    /// The linear output layer, output scale applied, into `ws.out`.
    fn output_layer_forward(&self, params: &[f64], ws: &mut Workspace) {
        let hidden = self.layer_count() - 1;
        let (points, channels) = (ws.points, ws.order_channels);
        let rows = channels * points;
        let (n_in, n_out) = (self.sizes[hidden], self.sizes[hidden + 1]);
        let (weight, bias) = self.layer_params(params, hidden);
        set_len(&mut ws.out, rows * n_out);
        if hidden == 0 && channels > 1 {
            // A network without hidden layers is affine; not used by the
            // tool, refused here rather than given wrong derivatives.
            panic_free_fill_nan(&mut ws.out);
            return;
        }
        let last_input: &[f64] = if hidden == 0 {
            &ws.input
        } else {
            &ws.act[hidden - 1]
        };
        gemm(
            rows,
            n_in,
            n_out,
            self.output_scale,
            last_input,
            (n_in, 1),
            weight,
            (1, n_in),
            0.0,
            &mut ws.out,
            (n_out, 1),
        );
        for row in ws.out[..points * n_out].chunks_exact_mut(n_out) {
            for (v, b) in row.iter_mut().zip(bias) {
                *v += self.output_scale * b;
            }
        }
    }

    /// Reverse pass: given `out_adjoint` (same layout as `ws.out`, the
    /// derivative of the loss with respect to each output), adds the
    /// derivative with respect to every parameter into `param_grad`.
    pub fn backward(
        &self,
        params: &[f64],
        ws: &mut Workspace,
        out_adjoint: &[f64],
        param_grad: &mut [f64],
    ) {
        let d = self.input_dim();
        let pairs = if ws.order_channels > 1 + d {
            hessian_pairs(d)
        } else {
            vec![]
        };
        let hidden = self.layer_count() - 1;
        if hidden == 0 {
            return;
        }
        self.output_layer_backward(params, ws, out_adjoint, param_grad);
        for l in (0..hidden).rev() {
            self.hidden_layer_backward(params, l, &pairs, ws, param_grad);
        }
    }

    /// Output layer: `W̄ = s·Ōᵀ A`, `b̄ = s·Σ Ō_value`, and the last hidden
    /// layer's activation adjoint `Ā = s·Ō W` into `ws.adj_a`.
    fn output_layer_backward(
        &self,
        params: &[f64],
        ws: &mut Workspace,
        out_adjoint: &[f64],
        param_grad: &mut [f64],
    ) {
        let hidden = self.layer_count() - 1;
        let points = ws.points;
        let rows = ws.order_channels * points;
        let (n_in, n_out) = (self.sizes[hidden], self.sizes[hidden + 1]);
        let scale = self.output_scale;
        let (w_grad, b_grad) = self.layer_params_mut(param_grad, hidden);
        gemm(
            n_out,
            rows,
            n_in,
            scale,
            out_adjoint,
            (1, n_out),
            &ws.act[hidden - 1],
            (n_in, 1),
            1.0,
            w_grad,
            (n_in, 1),
        );
        for k in 0..points {
            for o in 0..n_out {
                b_grad[o] += scale * out_adjoint[k * n_out + o];
            }
        }
        let (weight, _) = self.layer_params(params, hidden);
        let act_adj = &mut ws.adj_a;
        set_len(act_adj, rows * n_in);
        gemm(
            rows,
            n_out,
            n_in,
            scale,
            out_adjoint,
            (n_out, 1),
            weight,
            (n_in, 1),
            0.0,
            act_adj,
            (n_in, 1),
        );
    }

    /// Hidden layer `l`: from its activations' adjoint (`ws.adj_a`) through
    /// `tanh` to its pre-activations' adjoint (`ws.adj_b`), the layer's
    /// parameter gradient, and (above the first layer) the previous
    /// layer's activation adjoint back into `ws.adj_a`.
    fn hidden_layer_backward(
        &self,
        params: &[f64],
        l: usize,
        pairs: &[(usize, usize)],
        ws: &mut Workspace,
        param_grad: &mut [f64],
    ) {
        let d = self.input_dim();
        let (points, channels) = (ws.points, ws.order_channels);
        let rows = channels * points;
        let (n_in, width) = (self.sizes[l], self.sizes[l + 1]);
        let mut act_adj = std::mem::take(&mut ws.adj_a);
        let mut pre_adj = std::mem::take(&mut ws.adj_b);
        set_len(&mut pre_adj, rows * width);
        tanh_channels_adjoint(
            &ws.pre[l],
            &ws.act[l],
            &act_adj,
            &mut pre_adj,
            points * width,
            d,
            channels,
            pairs,
            &mut ws.scratch,
        );
        let (w_grad, b_grad) = self.layer_params_mut(param_grad, l);
        for k in 0..points {
            for u in 0..width {
                b_grad[u] += pre_adj[k * width + u];
            }
        }
        if l == 0 {
            self.first_layer_weight_grad(&pre_adj, &ws.input, points, channels, w_grad);
        } else {
            gemm(
                width,
                rows,
                n_in,
                1.0,
                &pre_adj,
                (1, width),
                &ws.act[l - 1],
                (n_in, 1),
                1.0,
                w_grad,
                (n_in, 1),
            );
            let (weight, _) = self.layer_params(params, l);
            set_len(&mut act_adj, rows * n_in);
            gemm(
                rows,
                width,
                n_in,
                1.0,
                &pre_adj,
                (width, 1),
                weight,
                (n_in, 1),
                0.0,
                &mut act_adj,
                (n_in, 1),
            );
        }
        ws.adj_a = act_adj;
        ws.adj_b = pre_adj;
    }

    /// The first layer's weight gradient: value rows against `x̃`;
    /// derivative rows against the constant input Jacobian
    /// `diag(input_scale)`.
    fn first_layer_weight_grad(
        &self,
        pre_adj: &[f64],
        input: &[f64],
        points: usize,
        channels: usize,
        w_grad: &mut [f64],
    ) {
        let (d, width) = (self.sizes[0], self.sizes[1]);
        gemm(
            width,
            points,
            d,
            1.0,
            &pre_adj[..points * width],
            (1, width),
            input,
            (d, 1),
            1.0,
            w_grad,
            (d, 1),
        );
        if channels > 1 {
            let mut sums = vec![0.0; width];
            for j in 0..d {
                sums.iter_mut().for_each(|s| *s = 0.0);
                let block = &pre_adj[(1 + j) * points * width..(2 + j) * points * width];
                for row in block.chunks_exact(width) {
                    for (s, v) in sums.iter_mut().zip(row) {
                        *s += v;
                    }
                }
                for (u, s) in sums.iter().enumerate() {
                    w_grad[u * d + j] += self.input_scale[j] * s;
                }
            }
        }
    }
}

fn panic_free_fill_nan(buffer: &mut [f64]) {
    buffer.iter_mut().for_each(|v| *v = f64::NAN);
}

/// Applies `tanh` to the value rows and propagates the derivative channels:
/// `a_j = s1 z_j`, `a_jk = s1 z_jk + s2 z_j z_k` with `s1 = 1 - t²`,
/// `s2 = -2 t s1`. `block` is `points × width`, the size of one channel.
/// Each pass runs over contiguous channel blocks so the compiler vectorises.
#[expect(
    clippy::too_many_arguments,
    reason = "the layer's buffers and shapes, passed apart so they can be borrowed apart"
)]
fn tanh_channels(
    pre: &[f64],
    act: &mut [f64],
    block: usize,
    d: usize,
    channels: usize,
    pairs: &[(usize, usize)],
    s1: &mut Vec<f64>,
    s2: &mut Vec<f64>,
) {
    let (act_value, act_rest) = act.split_at_mut(block);
    tanh_into(&pre[..block], act_value);
    if channels == 1 {
        return;
    }
    set_len(s1, block);
    set_len(s2, block);
    for ((t, s1), s2) in act_value.iter().zip(s1.iter_mut()).zip(s2.iter_mut()) {
        *s1 = 1.0 - t * t;
        *s2 = -2.0 * t * *s1;
    }
    let pre_block = |c: usize| &pre[c * block..(c + 1) * block];
    let mut out_blocks = act_rest.chunks_exact_mut(block);
    for j in 0..d {
        if let Some(out) = out_blocks.next() {
            for ((o, s), z) in out.iter_mut().zip(s1.iter()).zip(pre_block(1 + j)) {
                *o = s * z;
            }
        }
    }
    for (p, &(a, b)) in pairs.iter().enumerate() {
        if let Some(out) = out_blocks.next() {
            let zp = pre_block(1 + d + p);
            let (za, zb) = (pre_block(1 + a), pre_block(1 + b));
            for ((out, (s1, s2)), (zp, (za, zb))) in out
                .iter_mut()
                .zip(s1.iter().zip(s2.iter()))
                .zip(zp.iter().zip(za.iter().zip(zb)))
            {
                *out = s1 * zp + s2 * za * zb;
            }
        }
    }
}

/// Channel blocks `i ≠ j` (each `block` long) of `buffer`, both mutable.
fn two_blocks(buffer: &mut [f64], block: usize, i: usize, j: usize) -> (&mut [f64], &mut [f64]) {
    let (lo, hi) = buffer.split_at_mut(i.max(j) * block);
    let (low, high) = (&mut lo[i.min(j) * block..][..block], &mut hi[..block]);
    if i < j {
        (low, high)
    } else {
        (high, low)
    }
}

/// Exact adjoint of [`tanh_channels`]: from the activations' adjoint to
/// the pre-activations' adjoint.
#[expect(
    clippy::too_many_arguments,
    reason = "the layer's buffers and shapes, passed apart so they can be borrowed apart"
)]
fn tanh_channels_adjoint(
    pre: &[f64],
    act: &[f64],
    act_adj: &[f64],
    pre_adj: &mut [f64],
    block: usize,
    d: usize,
    channels: usize,
    pairs: &[(usize, usize)],
    scratch: &mut [Vec<f64>; 4],
) {
    let t = &act[..block];
    if channels == 1 {
        for ((out, adj), t) in pre_adj[..block].iter_mut().zip(&act_adj[..block]).zip(t) {
            *out = (1.0 - t * t) * adj;
        }
        return;
    }
    let [s1, s2, s1_adj, s2_adj] = scratch;
    set_len(s1, block);
    set_len(s2, block);
    resize(s1_adj, block);
    resize(s2_adj, block);
    // Every loop below runs over slices of exactly `block`, written as
    // zips, so bounds checks vanish and the compiler vectorises them
    // (indexed through the scratch Vecs they stayed scalar: perf).
    let (s1, s2) = (&mut s1[..], &mut s2[..]);
    let (s1_adj, s2_adj) = (&mut s1_adj[..], &mut s2_adj[..]);
    for ((s1, s2), t) in s1.iter_mut().zip(s2.iter_mut()).zip(t) {
        *s1 = 1.0 - t * t;
        *s2 = -2.0 * t * *s1;
    }
    let pre_block = |c: usize| &pre[c * block..(c + 1) * block];
    let adj_block = |c: usize| &act_adj[c * block..(c + 1) * block];
    for j in 0..d {
        let out = &mut pre_adj[(1 + j) * block..(2 + j) * block];
        gradient_channel_adjoint(pre_block(1 + j), adj_block(1 + j), s1, s1_adj, out);
    }
    for (p, &(a, b)) in pairs.iter().enumerate() {
        let (zp, h) = (pre_block(1 + d + p), adj_block(1 + d + p));
        let (za, zb) = (pre_block(1 + a), pre_block(1 + b));
        let out = &mut pre_adj[(1 + d + p) * block..(2 + d + p) * block];
        for ((((out, s1_adj), s2_adj), s1), ((h, zp), (za, zb))) in out
            .iter_mut()
            .zip(s1_adj.iter_mut())
            .zip(s2_adj.iter_mut())
            .zip(s1.iter())
            .zip(h.iter().zip(zp).zip(za.iter().zip(zb)))
        {
            *s1_adj += h * zp;
            *s2_adj += h * za * zb;
            *out = s1 * h;
        }
        if a == b {
            let out = &mut pre_adj[(1 + a) * block..(2 + a) * block];
            for ((out, s2), (h, za)) in out.iter_mut().zip(s2.iter()).zip(h.iter().zip(za)) {
                *out += 2.0 * s2 * h * za;
            }
        } else {
            let (out_a, out_b) = two_blocks(pre_adj, block, 1 + a, 1 + b);
            for (((out_a, out_b), s2), (h, (za, zb))) in out_a
                .iter_mut()
                .zip(out_b.iter_mut())
                .zip(s2.iter())
                .zip(h.iter().zip(za.iter().zip(zb)))
            {
                let common = s2 * h;
                *out_a += common * zb;
                *out_b += common * za;
            }
        }
    }
    value_channel_adjoint(t, adj_block(0), s1, s1_adj, s2_adj, &mut pre_adj[..block]);
}

/// One gradient channel of [`tanh_channels_adjoint`]: from `a_j = s1 z_j`,
/// `z̄_j = s1 ā_j` and `s̄1 += ā_j z_j` (all slices one block long).
fn gradient_channel_adjoint(z: &[f64], h: &[f64], s1: &[f64], s1_adj: &mut [f64], out: &mut [f64]) {
    for (((out, s1_adj), s1), (h, z)) in out
        .iter_mut()
        .zip(s1_adj.iter_mut())
        .zip(s1.iter())
        .zip(h.iter().zip(z))
    {
        *s1_adj += h * z;
        *out = s1 * h;
    }
}

/// The value channel of [`tanh_channels_adjoint`], once `s̄1` and `s̄2`
/// hold every derivative channel's share: dt/dz = s1; ds1/dt = -2t;
/// ds2/dt = -2 + 6t².
fn value_channel_adjoint(
    t: &[f64],
    value_adj: &[f64],
    s1: &[f64],
    s1_adj: &[f64],
    s2_adj: &[f64],
    out: &mut [f64],
) {
    for ((out, (s1, t)), (value_adj, (s1_adj, s2_adj))) in out
        .iter_mut()
        .zip(s1.iter().zip(t))
        .zip(value_adj.iter().zip(s1_adj.iter().zip(s2_adj.iter())))
    {
        let t_adj = value_adj - 2.0 * t * s1_adj + (6.0 * t * t - 2.0) * s2_adj;
        *out = s1 * t_adj;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::simd::tanh_branch_free;

    #[test]
    fn branch_free_tanh_matches_std_to_a_few_ulp() {
        let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        let mut worst = 0;
        // Dense over where pre-activations live, and out to saturation.
        for i in -400_000..=400_000 {
            let z = i as f64 * 6.25e-5 + 1e-7;
            let (ours, reference) = (tanh_branch_free(z), z.tanh());
            assert!(
                (ours - reference).abs() <= 1e-15 * reference.abs().max(1e-300),
                "z = {z}: {ours} vs {reference}"
            );
            worst = worst.max(ulps(ours, reference));
        }
        for z in [
            1e-300, 1e-12, 1e-5, 0.3465, 0.3466, 0.7, 5.0, 19.9, 20.0, 25.0, 700.0, 1e300,
        ] {
            for z in [z, -z] {
                worst = worst.max(ulps(tanh_branch_free(z), z.tanh()));
            }
        }
        eprintln!("worst error {worst} ulp");
        assert!(worst <= 4, "worst error {worst} ulp");
        assert_eq!(tanh_branch_free(f64::INFINITY), 1.0);
        assert_eq!(tanh_branch_free(f64::NEG_INFINITY), -1.0);
        assert!(tanh_branch_free(f64::NAN).is_nan(), "a NaN must stay a NaN");
        assert!(tanh_branch_free(-0.0).is_sign_negative());
        let z: Vec<f64> = (0..37).map(|i| i as f64 * 0.37 - 6.0).collect();
        let mut t = vec![0.0; z.len()];
        tanh_into(&z, &mut t);
        assert!(t.iter().zip(&z).all(|(t, z)| *t == tanh_branch_free(*z)));
    }
}
