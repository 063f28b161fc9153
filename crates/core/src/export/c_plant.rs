//! The plant in C: `M(q)`, `U(q)` and their q-derivatives from the plant's
//! formulas (each compiled stack program becomes straight-line code over
//! forward-mode dual numbers with one partial per coordinate), then `H`,
//! `∇H` and the momenta `p = M(q) q̇`; and, through the same code, a plant
//! file's known `M_d(q)`, `J2(q, p)` (`[baseline]`) for the design that keeps
//! them.

use std::collections::BTreeSet;
use std::fmt::Write;

use crate::export::c_text::{line, CText};
use crate::expr::{Func, Op, Program};
use crate::plant_file::{FileBaseline, FilePlant};

/// The dual-number functions, each with the ones it calls.
fn dual_function(c: &CText, name: &str) -> (String, &'static [&'static str]) {
    let m = |f: &str| c.math(f);
    let chain =
        |value: String, slope: String| format!("{{ return d_chain(a, {value}, {slope}); }}");
    let unary =
        |f: &str, body: String| (format!("static dual {f}(dual a) {body}"), &["d_chain"][..]);
    match name {
        "d_c" => (
            "static dual d_c(nreal c) { dual r; int k; r.v = c; for (k = 0; k < NIDAPBC_N; k++) r.d[k] = 0; return r; }".into(),
            &[],
        ),
        "d_q" => (
            "static dual d_q(const nreal *q, int i) { dual r = d_c(q[i]); r.d[i] = 1; return r; }".into(),
            &["d_c"],
        ),
        "d_add" => (
            "static dual d_add(dual a, dual b) { int k; a.v += b.v; for (k = 0; k < NIDAPBC_N; k++) a.d[k] += b.d[k]; return a; }".into(),
            &[],
        ),
        "d_sub" => (
            "static dual d_sub(dual a, dual b) { int k; a.v -= b.v; for (k = 0; k < NIDAPBC_N; k++) a.d[k] -= b.d[k]; return a; }".into(),
            &[],
        ),
        "d_mul" => (
            "static dual d_mul(dual a, dual b) { dual r; int k; r.v = a.v * b.v; for (k = 0; k < NIDAPBC_N; k++) r.d[k] = a.d[k] * b.v + a.v * b.d[k]; return r; }".into(),
            &[],
        ),
        "d_div" => (
            "static dual d_div(dual a, dual b) { dual r; int k; nreal inv = 1 / b.v; r.v = a.v * inv; for (k = 0; k < NIDAPBC_N; k++) r.d[k] = (a.d[k] - r.v * b.d[k]) * inv; return r; }".into(),
            &[],
        ),
        "d_neg" => (
            "static dual d_neg(dual a) { int k; a.v = -a.v; for (k = 0; k < NIDAPBC_N; k++) a.d[k] = -a.d[k]; return a; }".into(),
            &[],
        ),
        "d_chain" => (
            "static dual d_chain(dual a, nreal value, nreal slope) { int k; a.v = value; for (k = 0; k < NIDAPBC_N; k++) a.d[k] *= slope; return a; }".into(),
            &[],
        ),
        // Binary powering, as Rust's `powi` (compiler-rt's __powidf2).
        "powi_r" => (
            "static nreal powi_r(nreal a, int b) { int recip = b < 0; nreal r = 1; for (;;) { if (b & 1) r *= a; b /= 2; if (b == 0) break; a *= a; } return recip ? 1 / r : r; }".into(),
            &[],
        ),
        "d_powi" => (
            "static dual d_powi(dual a, int k) { if (k == 0) return d_c(1); return d_chain(a, powi_r(a.v, k), k * powi_r(a.v, k - 1)); }".into(),
            &["d_c", "d_chain", "powi_r"],
        ),
        "d_powc" => (
            format!(
                "static dual d_powc(dual a, nreal c) {{ return d_chain(a, {pow}(a.v, c), c * {pow}(a.v, c - 1)); }}",
                pow = m("pow")
            ),
            &["d_chain"],
        ),
        "d_pow" => (
            "static dual d_pow(dual a, dual b) { return d_exp(d_mul(b, d_log(a))); }".into(),
            &["d_exp", "d_mul", "d_log"],
        ),
        "d_sin" => unary("d_sin", chain(format!("{}(a.v)", m("sin")), format!("{}(a.v)", m("cos")))),
        "d_cos" => unary("d_cos", chain(format!("{}(a.v)", m("cos")), format!("-{}(a.v)", m("sin")))),
        "d_tan" => (
            format!("static dual d_tan(dual a) {{ nreal t = {}(a.v); return d_chain(a, t, 1 + t * t); }}", m("tan")),
            &["d_chain"],
        ),
        "d_exp" => (
            format!("static dual d_exp(dual a) {{ nreal e = {}(a.v); return d_chain(a, e, e); }}", m("exp")),
            &["d_chain"],
        ),
        "d_log" => unary("d_log", chain(format!("{}(a.v)", m("log")), "1 / a.v".into())),
        "d_sqrt" => (
            format!("static dual d_sqrt(dual a) {{ nreal s = {}(a.v); return d_chain(a, s, (nreal)0.5 / s); }}", m("sqrt")),
            &["d_chain"],
        ),
        "d_sinh" => unary("d_sinh", chain(format!("{}(a.v)", m("sinh")), format!("{}(a.v)", m("cosh")))),
        "d_cosh" => unary("d_cosh", chain(format!("{}(a.v)", m("cosh")), format!("{}(a.v)", m("sinh")))),
        "d_tanh" => (
            format!("static dual d_tanh(dual a) {{ nreal t = {}(a.v); return d_chain(a, t, 1 - t * t); }}", m("tanh")),
            &["d_chain"],
        ),
        "d_asinh" => unary(
            "d_asinh",
            chain(format!("{}(a.v)", m("asinh")), format!("1 / {}(1 + a.v * a.v)", m("sqrt"))),
        ),
        // |x| = x·sign(x): derivative 0 at 0, as the Rust evaluation.
        _ => (
            "static dual d_abs(dual a) { nreal sign = a.v > 0 ? 1 : (a.v < 0 ? -1 : 0); return d_chain(a, sign * a.v, sign); }".into(),
            &["d_chain"],
        ),
    }
}

fn func_name(func: Func) -> &'static str {
    match func {
        Func::Sin => "d_sin",
        Func::Cos => "d_cos",
        Func::Tan => "d_tan",
        Func::Exp => "d_exp",
        Func::Log => "d_log",
        Func::Sqrt => "d_sqrt",
        Func::Sinh => "d_sinh",
        Func::Cosh => "d_cosh",
        Func::Tanh => "d_tanh",
        Func::Asinh => "d_asinh",
        Func::Abs => "d_abs",
    }
}

/// What a program's variable `Coord(i)` reads in C.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Vars {
    /// `q[i]`, seeded as the `i`-th partial: the value and its
    /// q-derivatives (the programs over the coordinates).
    Seeded,
    /// `<array>[i]` without partials: the value alone (a program over more
    /// variables than `q`, such as `J2`'s over `(q, p)`).
    Values(&'static str),
}

/// The dual-number code of a controller's programs: the dual functions the
/// code written so far calls, which [`Duals::prelude`] then defines, once,
/// ahead of all of it.
#[derive(Debug, Default)]
pub(crate) struct Duals {
    used: BTreeSet<&'static str>,
}

impl Duals {
    /// Straight-line code of one program over the dual stack `st`, leaving
    /// its value in `st[0]`.
    fn program(&mut self, c: &CText, program: &Program, vars: Vars) -> String {
        let mut code = String::new();
        let mut depth = 0_usize;
        for op in program.ops() {
            let mut call = |name: &'static str, args: String, target: usize| {
                self.used.insert(name);
                let _ = writeln!(code, "    st[{target}] = {name}({args});");
            };
            match *op {
                Op::Const(value) => {
                    call("d_c", c.lit(value), depth);
                    depth += 1;
                }
                Op::Coord(i) => {
                    match vars {
                        Vars::Seeded => call("d_q", format!("q, {i}"), depth),
                        Vars::Values(array) => call("d_c", format!("{array}[{i}]"), depth),
                    }
                    depth += 1;
                }
                Op::Neg => call("d_neg", format!("st[{}]", depth - 1), depth - 1),
                Op::PowInt(k) => call("d_powi", format!("st[{}], {k}", depth - 1), depth - 1),
                Op::PowConst(e) => call(
                    "d_powc",
                    format!("st[{}], {}", depth - 1, c.lit(e)),
                    depth - 1,
                ),
                Op::Call(func) => call(func_name(func), format!("st[{}]", depth - 1), depth - 1),
                Op::Add | Op::Sub | Op::Mul | Op::Div | Op::Pow => {
                    let name = match op {
                        Op::Add => "d_add",
                        Op::Sub => "d_sub",
                        Op::Mul => "d_mul",
                        Op::Div => "d_div",
                        _ => "d_pow",
                    };
                    call(
                        name,
                        format!("st[{}], st[{}]", depth - 2, depth - 1),
                        depth - 2,
                    );
                    depth -= 1;
                }
            }
        }
        code
    }

    /// `value = program(q)` and `grad` (indexed by `k`) its q-derivatives,
    /// appended to `body`; a constant program without the dual stack.
    fn value_grad(
        &mut self,
        c: &CText,
        body: &mut String,
        program: &Program,
        value: &str,
        grad: &str,
    ) {
        match program.constant() {
            Some(v) => {
                let _ = writeln!(body, "    {value} = {};", c.lit(v));
                let _ = writeln!(body, "    for (k = 0; k < NIDAPBC_N; k++) {grad} = 0;");
            }
            None => {
                body.push_str(&self.program(c, program, Vars::Seeded));
                let _ = writeln!(body, "    {value} = st[0].v;");
                let _ = writeln!(
                    body,
                    "    for (k = 0; k < NIDAPBC_N; k++) {grad} = st[0].d[k];"
                );
            }
        }
    }

    /// `value[i][j]` and `grad[k][i][j]` (`∂/∂q_k`) of a symmetric `n × n`
    /// matrix from its upper triangle `upper` (row-major, `i ≤ j`), mirrored
    /// below; `label` names the entries in comments.
    fn symmetric(
        &mut self,
        c: &CText,
        body: &mut String,
        upper: &[Program],
        n: usize,
        (label, value, grad): (&str, &str, &str),
    ) {
        let mut entry = 0;
        for i in 0..n {
            for j in i..n {
                let _ = writeln!(body, "    /* {label}[{i}][{j}] */");
                self.value_grad(
                    c,
                    body,
                    &upper[entry],
                    &format!("{value}[{i}][{j}]"),
                    &format!("{grad}[k][{i}][{j}]"),
                );
                if i != j {
                    let _ = writeln!(body, "    {value}[{j}][{i}] = {value}[{i}][{j}];");
                    let _ = writeln!(
                        body,
                        "    for (k = 0; k < NIDAPBC_N; k++) {grad}[k][{j}][{i}] = {grad}[k][{i}][{j}];"
                    );
                }
                entry += 1;
            }
        }
    }

    /// The dual type and the functions called so far (dependencies first);
    /// nothing if no code calls any.
    fn prelude(&self, c: &mut CText) {
        fn visit(c: &CText, name: &'static str, all: &mut Vec<&'static str>) {
            if all.contains(&name) {
                return;
            }
            let (_, deps) = dual_function(c, name);
            for dep in deps {
                visit(c, dep, all);
            }
            all.push(name);
        }
        if self.used.is_empty() {
            return;
        }
        let mut all: Vec<&'static str> = Vec::new();
        for name in &self.used {
            visit(c, name, &mut all);
        }
        line!(
            c,
            "/* Forward-mode dual numbers: a value and its q-derivatives. */"
        );
        line!(c, "typedef struct {{ nreal v; nreal d[NIDAPBC_N]; }} dual;");
        for name in all {
            let (code, _) = dual_function(c, name);
            line!(c, "{code}");
        }
        line!(c, "");
    }
}

/// The dual stack of a function that evaluates `programs` (`None` when
/// every one is a constant, written without it).
fn stack_declaration<'a>(programs: impl Iterator<Item = &'a Program>) -> Option<String> {
    programs
        .filter(|p| p.constant().is_none())
        .map(Program::stack_depth)
        .max()
        .map(|depth| format!("    dual st[{}];", depth.max(1)))
}

/// The dual prelude, then `plant_terms`, `solve_spd`, `plant_energy` and
/// `nidapbc_momenta` of a plant. The prelude defines the dual functions of
/// all the code `duals` has written so far (the law's, written before this)
/// and of the plant's.
pub(crate) fn plant_code(c: &mut CText, plant: &FilePlant, duals: &mut Duals) {
    let n = plant.coordinates().len();
    let (mass, potential) = plant.programs();
    let mut body = String::new();
    duals.symmetric(c, &mut body, mass, n, ("M", "mass", "mass_grad"));
    let _ = writeln!(body, "    /* U */");
    duals.value_grad(c, &mut body, potential, "*potential", "potential_grad[k]");
    duals.prelude(c);
    line!(
        c,
        "/* M(q), dM/dq_k (mass_grad[k]), U(q) and dU/dq_k from the plant's formulas. */"
    );
    line!(
        c,
        "static void plant_terms(const nreal *q, nreal mass[NIDAPBC_N][NIDAPBC_N], nreal mass_grad[NIDAPBC_N][NIDAPBC_N][NIDAPBC_N], nreal *potential, nreal *potential_grad)"
    );
    function_body(
        c,
        &body,
        mass.iter().chain(std::iter::once(potential)),
        None,
    );
    c.push(&spd_and_energy(c));
}

/// The `shaping` function (`signature`) of a plant file's known solution:
/// `M_d(q)` and `∂M_d/∂q_k` from its formulas over dual numbers, and the
/// `J2` coefficients from its `J2[0][1]`.
pub(crate) fn baseline_shaping(
    c: &mut CText,
    duals: &mut Duals,
    baseline: &FileBaseline,
    signature: &str,
) {
    let (inertia, j2) = baseline.programs();
    // A constant J2[0][1] is 0 (validated linear in p): J2 = 0, as None.
    let j2 = j2.filter(|p| p.constant().is_none());
    let mut body = String::new();
    duals.symmetric(c, &mut body, inertia, 2, ("M_d", "m_d", "m_d_grad"));
    match j2 {
        Some(j2) => {
            // J2[0][1] reads z = (q1, q2, p1, p2). It is validated linear in
            // p, so j2_coef[k] is its value at p = e_k (as the Rust baseline
            // takes it, rather than its derivative in p_k): the values alone,
            // no partials seeded.
            let code = duals.program(c, j2, Vars::Values("z"));
            body.push_str(
                "    /* J2[0][1] = j2_coef . p: its value at p = e_k */
    z[0] = q[0];
    z[1] = q[1];
    for (k = 0; k < 2; k++) {
        z[2] = (nreal)(k == 0);
        z[3] = (nreal)(k == 1);
",
            );
            for line in code.lines() {
                let _ = writeln!(body, "    {line}");
            }
            body.push_str("        j2_coef[k] = st[0].v;\n    }\n");
        }
        None => body.push_str("    j2_coef[0] = 0;\n    j2_coef[1] = 0;\n"),
    }
    line!(
        c,
        "/* The plant file's known M_d(q) and J2(q, p) ([baseline]), from its formulas. */"
    );
    line!(c, "{signature}");
    function_body(
        c,
        &body,
        inertia.iter().chain(j2),
        j2.is_some().then_some("    nreal z[4];"),
    );
}

/// `{ declarations; body }` of a function over `q` whose body evaluates
/// `programs` (the dual stack they need, `extra` declarations, `k`; `q`
/// marked used when no program reads it).
fn function_body<'a>(
    c: &mut CText,
    body: &str,
    programs: impl Iterator<Item = &'a Program>,
    extra: Option<&str>,
) {
    line!(c, "{{");
    let stack = stack_declaration(programs);
    if let Some(stack) = &stack {
        line!(c, "{stack}");
    }
    if let Some(extra) = extra {
        line!(c, "{extra}");
    }
    line!(c, "    int k;");
    if stack.is_none() {
        line!(c, "    (void)q;");
    }
    c.push(body);
    line!(c, "}}");
    line!(c, "");
}

/// The Cholesky solve, `H` and `∇H`, and the momenta.
fn spd_and_energy(c: &CText) -> String {
    let sqrt = c.math("sqrt");
    format!(
        r"/* x = A^-1 b for the symmetric positive definite A (Cholesky). */
static void solve_spd(nreal a[NIDAPBC_N][NIDAPBC_N], const nreal *b, nreal *x)
{{
    nreal l[NIDAPBC_N][NIDAPBC_N], y[NIDAPBC_N];
    int i, j, k;
    for (i = 0; i < NIDAPBC_N; i++) {{
        for (j = 0; j <= i; j++) {{
            nreal s = a[i][j];
            for (k = 0; k < j; k++) s -= l[i][k] * l[j][k];
            if (i == j) l[i][i] = {sqrt}(s); else l[i][j] = s / l[j][j];
        }}
    }}
    for (i = 0; i < NIDAPBC_N; i++) {{
        nreal s = b[i];
        for (k = 0; k < i; k++) s -= l[i][k] * y[k];
        y[i] = s / l[i][i];
    }}
    for (i = NIDAPBC_N - 1; i >= 0; i--) {{
        nreal s = y[i];
        for (k = i + 1; k < NIDAPBC_N; k++) s -= l[k][i] * x[k];
        x[i] = s / l[i][i];
    }}
}}

/* H = p^T M^-1 p / 2 + U and its gradient (dH/dq_k = dU/dq_k - v^T dM/dq_k v / 2,
   dH/dp = v = M^-1 p); M(q) is returned for the law. */
static nreal plant_energy(const nreal *x, nreal *h_grad, nreal mass[NIDAPBC_N][NIDAPBC_N])
{{
    nreal mass_grad[NIDAPBC_N][NIDAPBC_N][NIDAPBC_N], potential, potential_grad[NIDAPBC_N], v[NIDAPBC_N];
    nreal kinetic = 0;
    int i, j, k;
    plant_terms(x, mass, mass_grad, &potential, potential_grad);
    solve_spd(mass, x + NIDAPBC_N, v);
    for (i = 0; i < NIDAPBC_N; i++) kinetic += x[NIDAPBC_N + i] * v[i];
    for (k = 0; k < NIDAPBC_N; k++) {{
        nreal quad = 0;
        for (i = 0; i < NIDAPBC_N; i++)
            for (j = 0; j < NIDAPBC_N; j++) quad += v[i] * mass_grad[k][i][j] * v[j];
        h_grad[k] = potential_grad[k] - (nreal)0.5 * quad;
        h_grad[NIDAPBC_N + k] = v[k];
    }}
    return (nreal)0.5 * kinetic + potential;
}}

void nidapbc_momenta(const double *q, const double *q_dot, double *p)
{{
    nreal qs[NIDAPBC_N], mass[NIDAPBC_N][NIDAPBC_N], mass_grad[NIDAPBC_N][NIDAPBC_N][NIDAPBC_N], potential, potential_grad[NIDAPBC_N];
    int i, j;
    for (i = 0; i < NIDAPBC_N; i++) qs[i] = (nreal)q[i];
    plant_terms(qs, mass, mass_grad, &potential, potential_grad);
    for (i = 0; i < NIDAPBC_N; i++) {{
        nreal s = 0;
        for (j = 0; j < NIDAPBC_N; j++) s += mass[i][j] * (nreal)q_dot[j];
        p[i] = (double)s;
    }}
}}

"
    )
}
