//! Writing C: literals in the chosen precision, constant arrays, and the
//! networks' forward passes with their exact input derivatives.

use std::fmt::Write;

use crate::export::options::Precision;
use crate::nn::kernel::Mlp;

/// A C source being written, in one precision.
pub(crate) struct CText {
    pub precision: Precision,
    pub text: String,
}

/// Appends one formatted line (writing to a `String` cannot fail).
macro_rules! line {
    ($c:expr, $($arg:tt)*) => {{
        let _ = writeln!($c.text, $($arg)*);
    }};
}
pub(crate) use line;

impl CText {
    pub fn new(precision: Precision) -> Self {
        Self {
            precision,
            text: String::new(),
        }
    }

    /// A literal of `nreal` (shortest round-trip text; `f` suffix in f32).
    pub fn lit(&self, value: f64) -> String {
        let text = match self.precision {
            Precision::F64 => format!("{value:e}"),
            Precision::F32 => format!("{:e}f", value as f32),
        };
        if value < 0.0 {
            format!("({text})")
        } else {
            text
        }
    }

    /// A `<math.h>` function in this precision (`sin` or `sinf`).
    pub fn math(&self, name: &str) -> String {
        match self.precision {
            Precision::F64 => name.to_owned(),
            Precision::F32 => format!("{name}f"),
        }
    }

    pub fn push(&mut self, text: &str) {
        self.text.push_str(text);
    }

    /// `static const nreal name[rows][cols] = {…};`
    pub fn matrix(&mut self, name: &str, rows: &[Vec<f64>]) {
        let cols = rows.first().map_or(0, Vec::len);
        line!(
            self,
            "static const nreal {name}[{}][{cols}] = {{",
            rows.len()
        );
        for row in rows {
            let items: Vec<String> = row.iter().map(|v| self.lit(*v)).collect();
            line!(self, "    {{{}}},", items.join(", "));
        }
        line!(self, "}};");
    }

    /// `static const nreal name[len] = {…};`
    pub fn vector(&mut self, name: &str, values: &[f64]) {
        let items: Vec<String> = values.iter().map(|v| self.lit(*v)).collect();
        line!(
            self,
            "static const nreal {name}[{}] = {{{}}};",
            values.len(),
            items.join(", ")
        );
    }
}

/// What a network's routine computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum NetRoutine {
    /// `void name(const nreal *in, nreal *out)`.
    Value,
    /// `nreal name(const nreal *in, nreal *grad)`: a scalar output and its
    /// input gradient (the forward pass, then its adjoint).
    ValueGrad,
    /// `void name(const nreal *in, nreal *out, nreal jac[][inputs])`: every
    /// output and its input Jacobian (tangents carried forward: one per
    /// input, cheaper than one adjoint per output here).
    ValueJacobian,
}

/// A network in C: its name, sizes and output scale (a literal).
struct Net {
    prefix: String,
    inputs: usize,
    outputs: usize,
    widths: Vec<usize>,
    output_scale: String,
    routine: NetRoutine,
}

/// A network's weights as trained, its input scaling
/// `x̃ = (x − center) ⊙ scale` and output scale, and its routine: `tanh`
/// hidden layers, a linear output layer. The arithmetic is the Rust
/// kernel's (scaling not folded into the weights), so the two round alike.
pub(crate) fn network(c: &mut CText, prefix: &str, mlp: &Mlp, params: &[f64], routine: NetRoutine) {
    let layers = mlp.raw_layers(params);
    for (l, layer) in layers.iter().enumerate() {
        c.matrix(&format!("{prefix}_w{l}"), &layer.weight);
        c.vector(&format!("{prefix}_b{l}"), &layer.bias);
    }
    c.vector(&format!("{prefix}_center"), &mlp.input_center);
    c.vector(&format!("{prefix}_scale"), &mlp.input_scale);
    let net = Net {
        prefix: prefix.to_owned(),
        inputs: mlp.input_center.len(),
        outputs: layers[layers.len() - 1].bias.len(),
        widths: layers[..layers.len() - 1]
            .iter()
            .map(|layer| layer.bias.len())
            .collect(),
        output_scale: c.lit(mlp.output_scale),
        routine,
    };
    declarations(c, &net);
    forward(c, &net);
    match routine {
        NetRoutine::ValueGrad => scalar_output_and_adjoint(c, &net),
        NetRoutine::Value | NetRoutine::ValueJacobian => vector_output(c, &net),
    }
    line!(c, "}}");
    line!(c, "");
}

/// The signature and the locals.
fn declarations(c: &mut CText, net: &Net) {
    let (prefix, inputs) = (&net.prefix, net.inputs);
    match net.routine {
        NetRoutine::Value => line!(c, "static void {prefix}_value(const nreal *x, nreal *out)"),
        NetRoutine::ValueGrad => line!(
            c,
            "static nreal {prefix}_value_grad(const nreal *x, nreal *grad)"
        ),
        NetRoutine::ValueJacobian => line!(
            c,
            "static void {prefix}_value_jacobian(const nreal *x, nreal *out, nreal jac[][{inputs}])"
        ),
    }
    line!(c, "{{");
    line!(c, "    nreal in[{inputs}];");
    for (l, width) in net.widths.iter().enumerate() {
        line!(c, "    nreal a{l}[{width}];");
        match net.routine {
            NetRoutine::ValueJacobian => line!(c, "    nreal da{l}[{width}][{inputs}];"),
            NetRoutine::ValueGrad => line!(c, "    nreal s{l}[{width}];"),
            NetRoutine::Value => {}
        }
    }
    match net.routine {
        NetRoutine::Value => line!(c, "    int i, j;"),
        NetRoutine::ValueGrad => line!(c, "    nreal out;\n    int i, j, k;"),
        NetRoutine::ValueJacobian => line!(c, "    int i, j, k;"),
    }
}

/// The scaled input, then every hidden layer (with the tangents when the
/// Jacobian is asked: layer 0's are the weights times the input scale).
fn forward(c: &mut CText, net: &Net) {
    let (prefix, inputs) = (&net.prefix, net.inputs);
    let tanh = c.math("tanh");
    line!(
        c,
        "    for (j = 0; j < {inputs}; j++) in[j] = (x[j] - {prefix}_center[j]) * {prefix}_scale[j];"
    );
    for (l, width) in net.widths.iter().enumerate() {
        let (source, source_width) = if l == 0 {
            ("in".to_owned(), inputs)
        } else {
            (format!("a{}", l - 1), net.widths[l - 1])
        };
        line!(c, "    for (i = 0; i < {width}; i++) {{");
        line!(c, "        nreal z = {prefix}_b{l}[i];");
        line!(
            c,
            "        for (j = 0; j < {source_width}; j++) z += {prefix}_w{l}[i][j] * {source}[j];"
        );
        line!(c, "        a{l}[i] = {tanh}(z);");
        if net.routine == NetRoutine::ValueJacobian {
            line!(c, "        for (k = 0; k < {inputs}; k++) {{");
            if l == 0 {
                line!(
                    c,
                    "            nreal dz = {prefix}_w0[i][k] * {prefix}_scale[k];"
                );
            } else {
                line!(c, "            nreal dz = 0;");
                line!(
                    c,
                    "            for (j = 0; j < {source_width}; j++) dz += {prefix}_w{l}[i][j] * da{}[j][k];",
                    l - 1
                );
            }
            line!(c, "            da{l}[i][k] = (1 - a{l}[i] * a{l}[i]) * dz;");
            line!(c, "        }}");
        }
        line!(c, "    }}");
    }
}

/// A scalar output and its input gradient: the adjoint of the forward
/// pass, `s_l = ∂out/∂z_l` from the output down.
fn scalar_output_and_adjoint(c: &mut CText, net: &Net) {
    let (prefix, inputs, scale) = (&net.prefix, net.inputs, &net.output_scale);
    let last = net.widths.len();
    let top = last - 1;
    let top_width = net.widths[top];
    line!(c, "    out = {prefix}_b{last}[0];");
    line!(
        c,
        "    for (j = 0; j < {top_width}; j++) out += {prefix}_w{last}[0][j] * a{top}[j];"
    );
    line!(c, "    out *= {scale};");
    line!(
        c,
        "    for (j = 0; j < {top_width}; j++) s{top}[j] = {prefix}_w{last}[0][j] * (1 - a{top}[j] * a{top}[j]);"
    );
    for l in (0..top).rev() {
        line!(c, "    for (j = 0; j < {}; j++) {{", net.widths[l]);
        line!(c, "        nreal t = 0;");
        line!(
            c,
            "        for (i = 0; i < {}; i++) t += {prefix}_w{}[i][j] * s{}[i];",
            net.widths[l + 1],
            l + 1,
            l + 1
        );
        line!(c, "        s{l}[j] = t * (1 - a{l}[j] * a{l}[j]);");
        line!(c, "    }}");
    }
    line!(c, "    for (k = 0; k < {inputs}; k++) {{");
    line!(c, "        nreal t = 0;");
    line!(
        c,
        "        for (i = 0; i < {}; i++) t += {prefix}_w0[i][k] * s0[i];",
        net.widths[0]
    );
    line!(c, "        grad[k] = t * {prefix}_scale[k] * {scale};");
    line!(c, "    }}");
    line!(c, "    return out;");
}

/// Every output, with its input Jacobian when asked.
fn vector_output(c: &mut CText, net: &Net) {
    let (prefix, inputs, scale) = (&net.prefix, net.inputs, &net.output_scale);
    let last = net.widths.len();
    let top = last - 1;
    let top_width = net.widths[top];
    line!(c, "    for (i = 0; i < {}; i++) {{", net.outputs);
    line!(c, "        nreal z = {prefix}_b{last}[i];");
    line!(
        c,
        "        for (j = 0; j < {top_width}; j++) z += {prefix}_w{last}[i][j] * a{top}[j];"
    );
    line!(c, "        out[i] = z * {scale};");
    if net.routine == NetRoutine::ValueJacobian {
        line!(c, "        for (k = 0; k < {inputs}; k++) {{");
        line!(c, "            nreal dz = 0;");
        line!(
            c,
            "            for (j = 0; j < {top_width}; j++) dz += {prefix}_w{last}[i][j] * da{top}[j][k];"
        );
        line!(c, "            jac[i][k] = dz * {scale};");
        line!(c, "        }}");
    }
    line!(c, "    }}");
}
