//! Text to syntax tree: a tokenizer and a precedence-climbing parser.
//!
//! The grammar is five binary operators, unary minus, parentheses and
//! one-argument calls; a hand-written descent gives every error its exact
//! column, which a combinator crate would not make shorter.

use super::vocabulary::{ExprError, Func};
use crate::limits::{MAX_FORMULA_CHARS, MAX_FORMULA_DEPTH};

/// A parsed formula before its names are resolved.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Node {
    Number(f64),
    /// A name and the column where it starts (1-based, in characters).
    Name(String, usize),
    Neg(Box<Node>),
    Binary(BinaryOp, Box<Node>, Box<Node>),
    Call(Func, Box<Node>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

#[derive(Clone, Debug, PartialEq)]
enum Token {
    Number(f64),
    Name(String),
    Op(char),
    Open,
    Close,
    End,
}

/// A token and its 1-based column.
#[derive(Clone, Debug, PartialEq)]
struct Spanned {
    token: Token,
    column: usize,
}

fn tokenize(text: &str) -> Result<Vec<Spanned>, ExprError> {
    let chars: Vec<char> = text.chars().collect();
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let column = i + 1;
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        if c.is_ascii_digit() || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit)) {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            // An exponent only when digits follow (`2e-3`), so `2e` is an error below.
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let literal: String = chars[start..i].iter().collect();
            let value: f64 = literal
                .parse()
                .map_err(|_| ExprError::new(column, format!("`{literal}` is not a number")))?;
            tokens.push(Spanned {
                token: Token::Number(value),
                column,
            });
            continue;
        }
        if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            tokens.push(Spanned {
                token: Token::Name(chars[start..i].iter().collect()),
                column,
            });
            continue;
        }
        let token = match c {
            '+' | '-' | '*' | '/' | '^' => Token::Op(c),
            '(' => Token::Open,
            ')' => Token::Close,
            _ => {
                return Err(ExprError::new(
                    column,
                    format!("unexpected character `{c}` (formulas use numbers, names, + - * / ^ and parentheses)"),
                ))
            }
        };
        tokens.push(Spanned { token, column });
        i += 1;
    }
    tokens.push(Spanned {
        token: Token::End,
        column: chars.len() + 1,
    });
    Ok(tokens)
}

struct Parser {
    tokens: Vec<Spanned>,
    at: usize,
    depth: usize,
}

impl Parser {
    fn peek(&self) -> &Spanned {
        &self.tokens[self.at]
    }

    fn next(&mut self) -> Spanned {
        let token = self.tokens[self.at].clone();
        if self.at + 1 < self.tokens.len() {
            self.at += 1;
        }
        token
    }

    fn enter(&mut self, column: usize) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_FORMULA_DEPTH {
            return Err(ExprError::new(
                column,
                format!("the formula nests more than {MAX_FORMULA_DEPTH} levels deep"),
            ));
        }
        Ok(())
    }

    /// Binary operators at or above `min_precedence` (precedence climbing):
    /// `+ -` 1, `* /` 2, `^` 4 (right-associative); unary minus sits at 3,
    /// so `-q^2` is `-(q^2)` and `2^-1` is allowed.
    fn expression(&mut self, min_precedence: u8) -> Result<Node, ExprError> {
        let column = self.peek().column;
        self.enter(column)?;
        let mut left = self.unary()?;
        loop {
            let (op, precedence, right_assoc) = match self.peek().token {
                Token::Op('+') => (BinaryOp::Add, 1, false),
                Token::Op('-') => (BinaryOp::Sub, 1, false),
                Token::Op('*') => (BinaryOp::Mul, 2, false),
                Token::Op('/') => (BinaryOp::Div, 2, false),
                Token::Op('^') => (BinaryOp::Pow, 4, true),
                _ => break,
            };
            if precedence < min_precedence {
                break;
            }
            self.next();
            let next_min = if right_assoc {
                precedence
            } else {
                precedence + 1
            };
            let right = self.expression(next_min)?;
            left = Node::Binary(op, Box::new(left), Box::new(right));
        }
        self.depth -= 1;
        Ok(left)
    }

    fn unary(&mut self) -> Result<Node, ExprError> {
        if self.peek().token == Token::Op('-') {
            let column = self.next().column;
            self.enter(column)?;
            // Binds tighter than * and looser than ^.
            let operand = self.expression(3)?;
            self.depth -= 1;
            return Ok(Node::Neg(Box::new(operand)));
        }
        if self.peek().token == Token::Op('+') {
            self.next();
            return self.expression(3);
        }
        self.primary()
    }

    fn primary(&mut self) -> Result<Node, ExprError> {
        let Spanned { token, column } = self.next();
        match token {
            Token::Number(value) => Ok(Node::Number(value)),
            Token::Name(name) => {
                if let Some(func) = Func::from_name(&name) {
                    if self.peek().token != Token::Open {
                        return Err(ExprError::new(
                            self.peek().column,
                            format!("`{name}` is a function: write {name}(…)"),
                        ));
                    }
                    self.next();
                    let argument = self.expression(1)?;
                    self.close(column)?;
                    Ok(Node::Call(func, Box::new(argument)))
                } else {
                    if self.peek().token == Token::Open {
                        return Err(ExprError::new(
                            column,
                            format!(
                                "unknown function `{name}` (known: {})",
                                Func::ALL
                                    .iter()
                                    .map(|f| f.name())
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        ));
                    }
                    Ok(Node::Name(name, column))
                }
            }
            Token::Open => {
                let inner = self.expression(1)?;
                self.close(column)?;
                Ok(inner)
            }
            Token::Close => Err(ExprError::new(column, "unexpected `)`".into())),
            Token::Op(op) => Err(ExprError::new(
                column,
                format!("`{op}` needs a value before it"),
            )),
            Token::End => Err(ExprError::new(
                column,
                "the formula ends where a value is expected".into(),
            )),
        }
    }

    /// Expects the `)` matching the `(` opened at `open_column`.
    fn close(&mut self, open_column: usize) -> Result<(), ExprError> {
        let Spanned { token, column } = self.next();
        if token == Token::Close {
            Ok(())
        } else {
            Err(ExprError::new(
                column,
                format!("expected `)` to close the `(` at column {open_column}"),
            ))
        }
    }
}

/// Parses one formula.
pub(crate) fn parse(text: &str) -> Result<Node, ExprError> {
    let length = text.chars().count();
    if length > MAX_FORMULA_CHARS {
        return Err(ExprError::new(
            MAX_FORMULA_CHARS + 1,
            format!(
                "the formula is {length} characters long; at most {MAX_FORMULA_CHARS} are allowed"
            ),
        ));
    }
    if text.trim().is_empty() {
        return Err(ExprError::new(1, "the formula is empty".into()));
    }
    let mut parser = Parser {
        tokens: tokenize(text)?,
        at: 0,
        depth: 0,
    };
    let node = parser.expression(1)?;
    let Spanned { token, column } = parser.next();
    match token {
        Token::End => Ok(node),
        Token::Close => Err(ExprError::new(column, "unmatched `)`".into())),
        _ => Err(ExprError::new(
            column,
            "expected an operator (+ - * / ^) or the end of the formula".into(),
        )),
    }
}
