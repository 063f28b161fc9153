//! The formulas of a plant file (`crate::plant_file`): parsed once, compiled
//! to a flat stack program, evaluated over `f64` or over num-dual's dual
//! numbers, which gives exact first and second derivatives with respect to
//! the coordinates (never finite differences).
//!
//! Parameters are folded in as constants when a formula is compiled (a
//! slider moved recompiles the plant, a few microseconds), so a program
//! only reads the coordinates, and a formula constant in `q` costs nothing
//! to evaluate.

mod parse;
mod vocabulary;

use num_dual::DualNum;

use parse::{BinaryOp, Node};
pub use vocabulary::{ExprError, Func};

/// Names reserved by the language (not usable as parameters or coordinates).
pub fn is_reserved(name: &str) -> bool {
    name == "pi" || Func::from_name(name).is_some()
}

/// A parsed formula and its text.
#[derive(Clone, Debug, PartialEq)]
pub struct Formula {
    text: String,
    tree: Node,
}

/// What a name in a formula stands for when it is compiled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Binding {
    /// Coordinate `q_i` (read at evaluation).
    Coordinate(usize),
    /// A known value (a parameter).
    Value(f64),
}

impl Formula {
    pub fn parse(text: &str) -> Result<Self, ExprError> {
        Ok(Self {
            text: text.to_owned(),
            tree: parse::parse(text)?,
        })
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    /// The names the formula uses, with the column of their first use.
    pub fn names(&self) -> Vec<(String, usize)> {
        fn walk(node: &Node, out: &mut Vec<(String, usize)>) {
            match node {
                Node::Number(_) => {}
                Node::Name(name, column) => {
                    if !out.iter().any(|(seen, _)| seen == name) {
                        out.push((name.clone(), *column));
                    }
                }
                Node::Neg(inner) | Node::Call(_, inner) => walk(inner, out),
                Node::Binary(_, left, right) => {
                    walk(left, out);
                    walk(right, out);
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.tree, &mut out);
        out
    }

    /// Compiles with `bind` resolving every name but `pi`; an unresolved
    /// name is an error at its column (`known` lists the names allowed).
    pub fn compile(
        &self,
        bind: &dyn Fn(&str) -> Option<Binding>,
        known: &[&str],
    ) -> Result<Program, ExprError> {
        let mut ops = Vec::new();
        let folded = compile_node(&self.tree, bind, known, &mut ops)?;
        if let Folded::Constant(value) = folded {
            ops.push(Op::Const(value));
        }
        Ok(Program::new(ops))
    }
}

/// One instruction of a [`Program`] (read by the C export, which turns
/// the stack program into straight-line code).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Op {
    Const(f64),
    Coord(usize),
    Add,
    Sub,
    Mul,
    Div,
    Neg,
    /// `x^k` for a constant integer `k`.
    PowInt(i32),
    /// `x^c` for a constant real `c`.
    PowConst(f64),
    /// `x^y` for a `y` that depends on `q`: `exp(y ln x)`.
    Pow,
    Call(Func),
}

/// A compiled subtree: either a constant (not yet emitted) or code already
/// pushed onto the op list.
enum Folded {
    Constant(f64),
    Emitted,
}

fn emit(folded: Folded, ops: &mut Vec<Op>) {
    if let Folded::Constant(value) = folded {
        ops.push(Op::Const(value));
    }
}

fn compile_node(
    node: &Node,
    bind: &dyn Fn(&str) -> Option<Binding>,
    known: &[&str],
    ops: &mut Vec<Op>,
) -> Result<Folded, ExprError> {
    Ok(match node {
        Node::Number(value) => Folded::Constant(*value),
        Node::Name(name, column) => {
            if name == "pi" {
                Folded::Constant(std::f64::consts::PI)
            } else {
                match bind(name) {
                    Some(Binding::Value(value)) => Folded::Constant(value),
                    Some(Binding::Coordinate(i)) => {
                        ops.push(Op::Coord(i));
                        Folded::Emitted
                    }
                    None => {
                        return Err(ExprError::new(
                            *column,
                            format!("unknown name `{name}` (known: pi, {})", known.join(", ")),
                        ))
                    }
                }
            }
        }
        Node::Neg(inner) => match compile_node(inner, bind, known, ops)? {
            Folded::Constant(value) => Folded::Constant(-value),
            Folded::Emitted => {
                ops.push(Op::Neg);
                Folded::Emitted
            }
        },
        Node::Call(func, inner) => match compile_node(inner, bind, known, ops)? {
            Folded::Constant(value) => Folded::Constant(func.apply(value)),
            Folded::Emitted => {
                ops.push(Op::Call(*func));
                Folded::Emitted
            }
        },
        Node::Binary(op, left, right) => {
            // The left operand's code must precede the right's: a constant
            // left operand is emitted (before the right's code) only once
            // the right turns out not to be constant.
            let left_folded = compile_node(left, bind, known, ops)?;
            let right_start = ops.len();
            let right_folded = compile_node(right, bind, known, ops)?;
            match (left_folded, right_folded) {
                (Folded::Constant(a), Folded::Constant(b)) => Folded::Constant(binary(*op, a, b)),
                (left_folded, Folded::Constant(b)) if *op == BinaryOp::Pow => {
                    emit(left_folded, ops);
                    let integer = b.fract() == 0.0 && b.abs() <= 64.0;
                    ops.push(if integer {
                        Op::PowInt(b as i32)
                    } else {
                        Op::PowConst(b)
                    });
                    Folded::Emitted
                }
                (left_folded, right_folded) => {
                    if let Folded::Constant(a) = left_folded {
                        ops.insert(right_start, Op::Const(a));
                    }
                    emit(right_folded, ops);
                    ops.push(match op {
                        BinaryOp::Add => Op::Add,
                        BinaryOp::Sub => Op::Sub,
                        BinaryOp::Mul => Op::Mul,
                        BinaryOp::Div => Op::Div,
                        BinaryOp::Pow => Op::Pow,
                    });
                    Folded::Emitted
                }
            }
        }
    })
}

fn binary(op: BinaryOp, a: f64, b: f64) -> f64 {
    match op {
        BinaryOp::Add => a + b,
        BinaryOp::Sub => a - b,
        BinaryOp::Mul => a * b,
        BinaryOp::Div => a / b,
        BinaryOp::Pow => a.powf(b),
    }
}

/// A compiled formula: a flat stack program over the coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    ops: Vec<Op>,
    /// Its value when it does not depend on `q`.
    constant: Option<f64>,
    /// Which coordinates it reads (bit `i` for `q_i`).
    reads: u64,
    /// Stack slots it needs.
    stack_depth: usize,
}

impl Program {
    fn new(ops: Vec<Op>) -> Self {
        let mut depth: usize = 0;
        let mut stack_depth = 0;
        let mut reads = 0_u64;
        for op in &ops {
            match op {
                Op::Const(_) => depth += 1,
                Op::Coord(i) => {
                    depth += 1;
                    reads |= 1 << i;
                }
                Op::Add | Op::Sub | Op::Mul | Op::Div | Op::Pow => depth -= 1,
                Op::Neg | Op::PowInt(_) | Op::PowConst(_) | Op::Call(_) => {}
            }
            stack_depth = stack_depth.max(depth);
        }
        let constant = match ops.as_slice() {
            [Op::Const(value)] => Some(*value),
            _ => None,
        };
        Self {
            ops,
            constant,
            reads,
            stack_depth,
        }
    }

    /// The instructions, in order (the C export translates them).
    pub(crate) fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// Stack slots the program needs.
    pub(crate) fn stack_depth(&self) -> usize {
        self.stack_depth
    }

    /// The value of a formula that does not depend on `q`.
    pub fn constant(&self) -> Option<f64> {
        self.constant
    }

    /// Whether the formula reads coordinate `i`.
    pub fn reads(&self, i: usize) -> bool {
        self.reads & (1 << i) != 0
    }

    /// Whether it reads any coordinate.
    pub fn reads_any(&self) -> bool {
        self.reads != 0
    }

    /// Evaluates at `coords` (`q` as `f64` or as dual numbers seeded by the
    /// caller); `stack` is scratch, reused between calls.
    pub fn eval<D: DualNum<f64> + Copy>(&self, coords: &[D], stack: &mut Vec<D>) -> D {
        if let Some(value) = self.constant {
            return D::from(value);
        }
        stack.clear();
        stack.reserve(self.stack_depth);
        for op in &self.ops {
            match *op {
                Op::Const(value) => stack.push(D::from(value)),
                Op::Coord(i) => stack.push(coords[i]),
                Op::Neg => {
                    let top = stack.len() - 1;
                    stack[top] = -stack[top];
                }
                Op::PowInt(k) => {
                    let top = stack.len() - 1;
                    stack[top] = stack[top].powi(k);
                }
                Op::PowConst(c) => {
                    let top = stack.len() - 1;
                    stack[top] = stack[top].powf(c);
                }
                Op::Call(func) => {
                    let top = stack.len() - 1;
                    stack[top] = func.apply(stack[top]);
                }
                Op::Add | Op::Sub | Op::Mul | Op::Div | Op::Pow => {
                    let b = stack.pop().unwrap_or_else(|| D::from(f64::NAN));
                    let top = stack.len() - 1;
                    let a = stack[top];
                    stack[top] = match op {
                        Op::Add => a + b,
                        Op::Sub => a - b,
                        Op::Mul => a * b,
                        Op::Div => a / b,
                        _ => (b * a.ln()).exp(),
                    };
                }
            }
        }
        stack.pop().unwrap_or_else(|| D::from(f64::NAN))
    }

    /// `f64` evaluation with a scratch stack of its own.
    pub fn value(&self, q: &[f64]) -> f64 {
        self.eval(q, &mut Vec::new())
    }
}
