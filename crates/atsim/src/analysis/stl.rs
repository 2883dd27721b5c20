//! Signal temporal logic (STL) with quantitative ("space") robustness over
//! sampled signals.
//!
//! A [`Formula`] is parsed from text, evaluated against any [`SignalSource`]
//! (a time axis plus named sample vectors) and yields a real-valued
//! *robustness*: positive means the requirement holds with that margin,
//! negative means it is violated by that margin. The semantics are the
//! discrete-time Donzé–Maler space robustness, evaluated on the sample grid.
//!
//! # Syntax
//!
//! ```text
//! formula  := implies
//! implies  := or ( "->" implies )?                 right-associative, lowest precedence
//! or       := and ( ("or" | "||") and )*           flat n-ary chain
//! and      := until ( ("and" | "&&") until )*      flat n-ary chain
//! until    := unary ( ("until" | "U") interval? unary )*   left-associative
//! unary    := ("not" | "!") unary
//!           | ("always" | "G") interval? unary
//!           | ("eventually" | "F") interval? unary
//!           | "(" formula ")"
//!           | operand cmp operand                  at least one operand is a signal
//! interval := "[" number "," (number | "inf") "]"  0 <= lower <= upper
//! cmp      := "<" | "<=" | ">" | ">=" | "==" | "!="
//! operand  := signal | number                      number: -5, 0.001, 1e6, 2.5E-3, .5
//! signal   := [A-Za-z_][A-Za-z0-9_]*
//! ```
//!
//! Unary operators (`not`, `always`, `eventually`) bind tighter than `until`,
//! which binds tighter than `and`, then `or`, then `->`. So
//! `always[0,30] a < 3 -> always[0,4] b < 35` means
//! `(always[0,30] (a < 3)) -> (always[0,4] (b < 35))`.
//! An omitted interval means `[0, inf]`, i.e. up to the end of the trace.
//!
//! The words `not`, `and`, `or`, `always`, `eventually`, `until` and `inf` are
//! reserved and cannot be signal names. The short forms `G`, `F` and `U` are
//! contextual: `G`/`F` directly followed by a comparison operator (`G < 3`)
//! are signal names, otherwise operators; `U` is `until` where a binary
//! operator is expected and a signal name elsewhere.
//!
//! [`Formula`]'s `Display` prints a canonical form (long keywords, minimal
//! parentheses, intervals as `[lo,hi]`, omitted when `[0,inf]`) that parses
//! back to the identical formula.
//!
//! # Robustness semantics
//!
//! With samples `t_0 < t_1 < ... < t_{n-1}` and `rho(phi, i)` the robustness
//! of `phi` at sample `i`:
//!
//! * `l < r`, `l <= r`: `r_i - l_i`; `l > r`, `l >= r`: `l_i - r_i` (operands
//!   are signal samples or constants). Strict and non-strict comparisons have
//!   the same robustness; they differ only in the Boolean meaning of the
//!   boundary value 0, which quantitative semantics cannot express (see
//!   "holds" below).
//! * `l == r`: `0.5 - |l_i - r_i|`; `l != r`: `|l_i - r_i| - 0.5`.
//!   Equality is read as "closer than 0.5", the convention used for the
//!   integer-valued gear signal in the ARCH-COMP AT benchmark: `gear == 3` has
//!   robustness `+0.5` when the gear is 3 and `-0.5` when it is 2 or 4.
//! * `not phi`: `-rho(phi)`; `phi and psi`: `min`; `phi or psi`: `max`;
//!   `phi -> psi`: `max(-rho(phi), rho(psi))`.
//! * `always[a,b] phi` at `i`: `min` of `rho(phi, j)` over the window
//!   `W(i) = { j : t_i + a <= t_j <= t_i + b }`; `eventually[a,b]`: `max`.
//!   The window comparisons use a tolerance of `1e-9` times the smallest
//!   sample step (plus a few ulps of the time magnitude), so that on a grid
//!   `t = k * 0.01` the endpoints `t_i + a` and `t_i + b` are included.
//! * `phi until[a,b] psi` at `i`:
//!   `max over j in W(i) of min(rho(psi, j), min over k in [i, j] of rho(phi, k))`
//!   (the non-strict variant: `phi` must hold from `i` up to and including `j`).
//!
//! **Trace end.** A window that runs past the end of the trace uses the
//! samples that exist (the trace is not extended). If a window contains no
//! sample at all (e.g. `eventually[0.001,0.1]` at the last sample), the
//! result is the neutral element: `+inf` for `always`, `-inf` for
//! `eventually` and `until`. Infinite values propagate through the other
//! operators (`min`, `max`, negation) and may also be the final result, e.g.
//! `always[40,50] x < 1` on a 30 s trace is `+inf`.
//!
//! **Holds.** [`Robustness::holds`] is `value > 0`. A robustness of exactly
//! zero is a boundary case and counts as *not* holding (conservative: a
//! requirement met with zero margin, e.g. `x <= 3` at `x = 3`, is reported as
//! not holding; a falsifier that searches for `value < 0` is unaffected).
//!
//! **Decisive time.** [`Robustness::decisive_time_s`] is the time of the
//! atom sample whose value determines the final robustness: the argmin/argmax
//! is followed through `min`, `max`, negation and the temporal windows (ties
//! resolve to the earliest sample, and to the left operand of a binary
//! operator). For an infinite result from an empty window it is the time at
//! which the empty window was evaluated.
//!
//! # Algorithms
//!
//! Evaluation is bottom-up over the formula tree, one vector per node.
//! `always`/`eventually` use Lemire's monotone wedge (a deque of candidate
//! indices), so a window operator costs `O(n)` regardless of the window
//! length. `until` uses the exact decomposition
//! `rho = min( min_{k in [i, j0)} phi_k, U_{j0}, max_{j in W(i)} psi_j )`
//! where `j0` is the first sample of `W(i)` and
//! `U_k = min(phi_k, max(psi_k, U_{k+1}))` is the untimed until computed
//! backwards, so it is `O(n)` as well. When only the value at time 0 is
//! wanted ([`Formula::robustness`]), each node is evaluated only on the prefix
//! of samples its parent can look at.
//!
//! # Limits
//!
//! To keep parsing and evaluation within a small stack, at most 64 levels of
//! parentheses / prefix operators / `->` and a formula tree at most 128
//! levels deep are accepted (a parse error otherwise). Chains of `and` / `or`
//! are flat and do not count against the depth.
//!
//! # Errors
//!
//! Parse errors report the 0-based character position and what was
//! expected. Evaluation fails on an unknown signal (listing the valid
//! names), a signal whose length differs from the time axis, an empty or
//! non-increasing time axis, and non-finite samples in the evaluated part.

use std::fmt;
use std::str::FromStr;

mod online;
pub use online::Monitor;

/// A sampled trace: a common time axis and named signals sampled on it.
pub trait SignalSource {
    /// Sample times in seconds, strictly increasing, uniform grid in practice
    /// (uniformity is not required for correctness).
    fn time_s(&self) -> &[f64];
    /// The samples of a named signal, same length as `time_s`, or `None` if
    /// the name is unknown.
    fn signal(&self, name: &str) -> Option<&[f64]>;
    /// Names of all available signals (used in error messages).
    fn signal_names(&self) -> Vec<String>;
}

/// Errors from parsing or evaluating an STL formula.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StlError {
    /// The formula text is malformed.
    #[error("STL parse error at position {position}: expected {expected}, found {found}")]
    Parse {
        /// 0-based character offset into the formula text.
        position: usize,
        /// What the parser expected there.
        expected: String,
        /// What it found instead.
        found: String,
    },
    /// The formula uses a signal the source does not provide.
    #[error("unknown signal `{name}` (valid signals: {})", .valid.join(", "))]
    UnknownSignal {
        /// The unknown name.
        name: String,
        /// The signal names the source provides, sorted.
        valid: Vec<String>,
    },
    /// [`Formula::builtin`] was given an unknown requirement name.
    #[error("unknown built-in requirement `{name}` (valid: {})", .valid.join(", "))]
    UnknownBuiltin {
        /// The unknown name.
        name: String,
        /// The valid built-in names.
        valid: Vec<String>,
    },
    /// A signal's length differs from the time axis.
    #[error("signal `{name}` has {len} samples but the time axis has {expected}")]
    LengthMismatch {
        /// The signal name.
        name: String,
        /// Its number of samples.
        len: usize,
        /// The number of time samples.
        expected: usize,
    },
    /// The trace has no samples.
    #[error("the trace has no samples")]
    EmptyTrace,
    /// The time axis is not finite and strictly increasing.
    #[error("invalid time axis at sample {index}: {reason}")]
    InvalidTime {
        /// The offending sample index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A signal sample needed for the evaluation is NaN or infinite.
    #[error("signal `{name}` has a non-finite value at sample {index} (t = {time_s} s)")]
    NonFiniteSample {
        /// The signal name.
        name: String,
        /// The sample index.
        index: usize,
        /// The sample time.
        time_s: f64,
    },
}

/// Robustness of a formula at time 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robustness {
    /// The robustness value (may be `±inf`, see the module docs).
    pub value: f64,
    /// `value > 0`; a robustness of exactly 0 does not hold.
    pub holds: bool,
    /// Time of the atom sample that determines `value`.
    pub decisive_time_s: f64,
}

/// The longest formula an error echoes in full, characters.
pub const FORMULA_ECHO_CHARS: usize = 200;

/// The refusal of a verdict that rests on an empty window, `None` when `robustness` is finite:
/// an infinite robustness means `formula` looks past the end of `what` (which lasts
/// `duration_s`), so the trace says nothing about it (`eventually[31,40] rpm > 0` on a 30 s
/// run). `label` names the formula (`--spec`, `requirement AT1`); `lengthen` follows "shorten
/// its windows" (how to lengthen the run, or nothing). `atsim check`, `atsim falsify` and the
/// Python package share this rule and its message.
pub fn empty_window(
    label: &str,
    formula: &Formula,
    robustness: f64,
    what: &str,
    duration_s: f64,
    lengthen: &str,
) -> Option<String> {
    robustness.is_infinite().then(|| {
        format!(
            "{label} '{}': the formula looks {} s ahead but {what} lasts {duration_s} s, so its verdict rests on an empty window; shorten its windows{lengthen}",
            crate::error::shorten_to(formula.to_string(), FORMULA_ECHO_CHARS),
            formula.horizon_s(),
        )
    })
}

/// Names of the built-in ARCH-COMP AT requirements, see [`builtin`].
pub const BUILTIN_NAMES: &[&str] = &[
    "AT1", "AT2", "AT51", "AT52", "AT53", "AT54", "AT6a", "AT6b", "AT6c", "AT6abc",
];

const BUILTINS: &[(&str, &str)] = &[
    ("AT1", "always[0,20] speed_mph < 120"),
    ("AT2", "always[0,10] rpm < 4750"),
    (
        "AT51",
        "always[0,30] ((gear != 1 and eventually[0.001,0.1] gear == 1) -> eventually[0.001,0.1] always[0,2.5] gear == 1)",
    ),
    (
        "AT52",
        "always[0,30] ((gear != 2 and eventually[0.001,0.1] gear == 2) -> eventually[0.001,0.1] always[0,2.5] gear == 2)",
    ),
    (
        "AT53",
        "always[0,30] ((gear != 3 and eventually[0.001,0.1] gear == 3) -> eventually[0.001,0.1] always[0,2.5] gear == 3)",
    ),
    (
        "AT54",
        "always[0,30] ((gear != 4 and eventually[0.001,0.1] gear == 4) -> eventually[0.001,0.1] always[0,2.5] gear == 4)",
    ),
    (
        "AT6a",
        "(always[0,30] rpm < 3000) -> (always[0,4] speed_mph < 35)",
    ),
    (
        "AT6b",
        "(always[0,30] rpm < 3000) -> (always[0,8] speed_mph < 50)",
    ),
    (
        "AT6c",
        "(always[0,30] rpm < 3000) -> (always[0,20] speed_mph < 65)",
    ),
    (
        "AT6abc",
        "(always[0,30] rpm < 3000) -> ((always[0,4] speed_mph < 35) and (always[0,8] speed_mph < 50) and (always[0,20] speed_mph < 65))",
    ),
];

/// Formula text of a built-in ARCH-COMP requirement for the automatic
/// transmission benchmark (signals `speed_mph`, `rpm`, `gear`). The name is
/// matched case-insensitively against [`BUILTIN_NAMES`].
#[must_use]
pub fn builtin(name: &str) -> Option<&'static str> {
    BUILTINS
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case(name))
        .map(|(_, text)| *text)
}

/// Maximum nesting of parentheses and prefix/`->` operators the parser
/// recurses into.
const MAX_NESTING: usize = 64;
/// Maximum depth of the formula tree (e.g. the length of an `and` chain).
const MAX_DEPTH: usize = 128;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CmpOp {
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
}

impl CmpOp {
    fn as_str(self) -> &'static str {
        match self {
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
        }
    }

    /// Robustness of `l op r` for one pair of sample values.
    fn robustness(self, l: f64, r: f64) -> f64 {
        match self {
            CmpOp::Lt | CmpOp::Le => r - l,
            CmpOp::Gt | CmpOp::Ge => l - r,
            CmpOp::Eq => 0.5 - (l - r).abs(),
            CmpOp::Ne => (l - r).abs() - 0.5,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Operand {
    Signal(String),
    Const(f64),
}

#[derive(Debug, Clone, PartialEq)]
struct Atom {
    lhs: Operand,
    op: CmpOp,
    rhs: Operand,
}

/// A time interval `[lo, hi]` relative to the evaluation time; `hi = None`
/// means unbounded (to the end of the trace).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Interval {
    lo: f64,
    hi: Option<f64>,
}

impl Interval {
    const ALL: Interval = Interval { lo: 0.0, hi: None };
}

#[derive(Debug, Clone, PartialEq)]
enum Node {
    Cmp(Atom),
    Not(Box<Node>),
    /// Conjunction of two or more operands (a flat chain `a and b and c`).
    And(Vec<Node>),
    /// Disjunction of two or more operands.
    Or(Vec<Node>),
    Implies(Box<Node>, Box<Node>),
    Always(Interval, Box<Node>),
    Eventually(Interval, Box<Node>),
    Until(Interval, Box<Node>, Box<Node>),
}

/// A parsed STL formula.
#[derive(Debug, Clone, PartialEq)]
pub struct Formula {
    root: Node,
}

impl Formula {
    /// Parses formula text (see the module docs for the syntax).
    ///
    /// # Errors
    ///
    /// [`StlError::Parse`] with the 0-based character position, what was
    /// expected there and what was found.
    pub fn parse(text: &str) -> Result<Formula, StlError> {
        let toks = lex(text)?;
        let mut p = Parser {
            toks,
            pos: 0,
            nesting: 0,
        };
        let (root, _) = p.parse_implies()?;
        if !matches!(p.peek().tok, Tok::Eof) {
            return Err(p.error("end of input or one of 'and', 'or', '->', 'until'"));
        }
        Ok(Formula { root })
    }

    /// Parses the built-in requirement `name` (case-insensitive), see
    /// [`builtin`].
    ///
    /// # Errors
    ///
    /// [`StlError::UnknownBuiltin`] listing the valid names.
    pub fn builtin(name: &str) -> Result<Formula, StlError> {
        match builtin(name) {
            Some(text) => Formula::parse(text),
            None => Err(StlError::UnknownBuiltin {
                name: name.to_string(),
                valid: BUILTIN_NAMES.iter().map(ToString::to_string).collect(),
            }),
        }
    }

    /// Robustness at time 0 (the first sample).
    ///
    /// # Errors
    ///
    /// [`StlError::UnknownSignal`], [`StlError::LengthMismatch`],
    /// [`StlError::EmptyTrace`], [`StlError::InvalidTime`], or
    /// [`StlError::NonFiniteSample`] for a NaN/infinite sample that the value
    /// at time 0 depends on.
    pub fn robustness(&self, src: &dyn SignalSource) -> Result<Robustness, StlError> {
        let ctx = self.prepare(src)?;
        let vals = ctx.eval(&self.root, 1)?;
        let first = vals.first().copied().ok_or(StlError::EmptyTrace)?;
        Ok(Robustness {
            value: first.v,
            holds: first.v > 0.0,
            decisive_time_s: ctx.t.get(first.at).copied().unwrap_or(f64::NAN),
        })
    }

    /// Robustness at every sample of the trace (same length as
    /// [`SignalSource::time_s`]).
    ///
    /// # Errors
    ///
    /// As [`Formula::robustness`]; any non-finite sample of a used signal is
    /// an error here.
    pub fn robustness_signal(&self, src: &dyn SignalSource) -> Result<Vec<f64>, StlError> {
        let ctx = self.prepare(src)?;
        let vals = ctx.eval(&self.root, ctx.t.len())?;
        Ok(vals.into_iter().map(|v| v.v).collect())
    }

    /// Names of the signals the formula uses, in order of first appearance,
    /// without duplicates.
    #[must_use]
    pub fn signals(&self) -> Vec<String> {
        fn walk(node: &Node, out: &mut Vec<String>) {
            match node {
                Node::Cmp(a) => {
                    for op in [&a.lhs, &a.rhs] {
                        if let Operand::Signal(s) = op {
                            if !out.iter().any(|o| o == s) {
                                out.push(s.clone());
                            }
                        }
                    }
                }
                Node::Not(c) | Node::Always(_, c) | Node::Eventually(_, c) => walk(c, out),
                Node::And(cs) | Node::Or(cs) => cs.iter().for_each(|c| walk(c, out)),
                Node::Implies(l, r) | Node::Until(_, l, r) => {
                    walk(l, out);
                    walk(r, out);
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.root, &mut out);
        out
    }

    /// How far into the future (in seconds) the value at a time point looks:
    /// the sum of the interval upper bounds along the deepest path, `inf` if
    /// any interval on it is unbounded.
    #[must_use]
    pub fn horizon_s(&self) -> f64 {
        fn h(node: &Node) -> f64 {
            match node {
                Node::Cmp(_) => 0.0,
                Node::Not(c) => h(c),
                Node::And(cs) | Node::Or(cs) => cs.iter().map(h).fold(0.0, f64::max),
                Node::Implies(l, r) => h(l).max(h(r)),
                Node::Always(iv, c) | Node::Eventually(iv, c) => {
                    iv.hi.unwrap_or(f64::INFINITY) + h(c)
                }
                Node::Until(iv, l, r) => iv.hi.unwrap_or(f64::INFINITY) + h(l).max(h(r)),
            }
        }
        h(&self.root)
    }

    fn prepare<'a>(&self, src: &'a dyn SignalSource) -> Result<Ctx<'a>, StlError> {
        let t = src.time_s();
        let n = t.len();
        if n == 0 {
            return Err(StlError::EmptyTrace);
        }
        for (i, &ti) in t.iter().enumerate() {
            if !ti.is_finite() {
                return Err(StlError::InvalidTime {
                    index: i,
                    reason: format!("time {ti} is not finite"),
                });
            }
            if i > 0 && ti <= t[i - 1] {
                return Err(StlError::InvalidTime {
                    index: i,
                    reason: format!("time {ti} does not increase strictly after {}", t[i - 1]),
                });
            }
        }
        let tol = tol_for(t);
        for name in self.signals() {
            match src.signal(&name) {
                None => {
                    let mut valid = src.signal_names();
                    valid.sort();
                    valid.dedup();
                    return Err(StlError::UnknownSignal { name, valid });
                }
                Some(s) if s.len() != n => {
                    return Err(StlError::LengthMismatch {
                        name,
                        len: s.len(),
                        expected: n,
                    });
                }
                Some(_) => {}
            }
        }
        Ok(Ctx { src, t, tol })
    }
}

impl FromStr for Formula {
    type Err = StlError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Formula::parse(s)
    }
}

// ---------------------------------------------------------------------------
// Display
// ---------------------------------------------------------------------------

fn precedence(node: &Node) -> u8 {
    match node {
        Node::Implies(..) => 1,
        Node::Or(..) => 2,
        Node::And(..) => 3,
        Node::Until(..) => 4,
        Node::Not(_) | Node::Always(..) | Node::Eventually(..) => 5,
        Node::Cmp(_) => 6,
    }
}

fn write_interval(f: &mut fmt::Formatter<'_>, iv: &Interval) -> fmt::Result {
    if *iv == Interval::ALL {
        return Ok(());
    }
    match iv.hi {
        Some(hi) => write!(f, "[{},{}]", Num(iv.lo), Num(hi)),
        None => write!(f, "[{},inf]", Num(iv.lo)),
    }
}

/// A number as a formula shows it: as Rust prints it (shortest text that reads back) up to
/// 1e15, beyond that (and below 1e-6) in exponent notation, so `always[0,1e300]` is not shown
/// with 301 digits.
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && a.is_finite() && !(1e-6..1e15).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

fn write_operand(f: &mut fmt::Formatter<'_>, op: &Operand) -> fmt::Result {
    match op {
        Operand::Signal(s) => write!(f, "{s}"),
        Operand::Const(c) => write!(f, "{}", Num(*c)),
    }
}

fn write_node(f: &mut fmt::Formatter<'_>, node: &Node, min_prec: u8) -> fmt::Result {
    let paren = precedence(node) < min_prec;
    if paren {
        f.write_str("(")?;
    }
    match node {
        Node::Cmp(a) => {
            write_operand(f, &a.lhs)?;
            write!(f, " {} ", a.op.as_str())?;
            write_operand(f, &a.rhs)?;
        }
        Node::Not(c) => {
            f.write_str("not ")?;
            write_node(f, c, 5)?;
        }
        Node::Always(iv, c) => {
            f.write_str("always")?;
            write_interval(f, iv)?;
            f.write_str(" ")?;
            write_node(f, c, 5)?;
        }
        Node::Eventually(iv, c) => {
            f.write_str("eventually")?;
            write_interval(f, iv)?;
            f.write_str(" ")?;
            write_node(f, c, 5)?;
        }
        Node::Until(iv, l, r) => {
            write_node(f, l, 4)?;
            f.write_str(" until")?;
            write_interval(f, iv)?;
            f.write_str(" ")?;
            write_node(f, r, 5)?;
        }
        Node::And(cs) | Node::Or(cs) => {
            // Nested chains are parenthesised so that the tree is kept as is.
            let (sep, child_prec) = match node {
                Node::And(_) => (" and ", 4),
                _ => (" or ", 3),
            };
            for (k, c) in cs.iter().enumerate() {
                if k > 0 {
                    f.write_str(sep)?;
                }
                write_node(f, c, child_prec)?;
            }
        }
        Node::Implies(l, r) => {
            write_node(f, l, 2)?;
            f.write_str(" -> ")?;
            write_node(f, r, 1)?;
        }
    }
    if paren {
        f.write_str(")")?;
    }
    Ok(())
}

impl fmt::Display for Formula {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_node(f, &self.root, 0)
    }
}

// ---------------------------------------------------------------------------
// Lexer
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Num(f64),
    LParen,
    RParen,
    LBrack,
    RBrack,
    Comma,
    Cmp(CmpOp),
    Bang,
    AndAnd,
    OrOr,
    Arrow,
    Eof,
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    /// 0-based character offset.
    pos: usize,
}

fn describe(tok: &Tok) -> String {
    match tok {
        Tok::Ident(s) if is_keyword(s) => format!("keyword '{s}'"),
        Tok::Ident(s) => format!("'{s}'"),
        Tok::Num(x) => format!("number {}", Num(*x)),
        Tok::LParen => "'('".into(),
        Tok::RParen => "')'".into(),
        Tok::LBrack => "'['".into(),
        Tok::RBrack => "']'".into(),
        Tok::Comma => "','".into(),
        Tok::Cmp(op) => format!("'{}'", op.as_str()),
        Tok::Bang => "'!'".into(),
        Tok::AndAnd => "'&&'".into(),
        Tok::OrOr => "'||'".into(),
        Tok::Arrow => "'->'".into(),
        Tok::Eof => "end of input".into(),
    }
}

fn is_keyword(s: &str) -> bool {
    matches!(
        s,
        "not" | "and" | "or" | "always" | "eventually" | "until" | "inf"
    )
}

fn parse_error(position: usize, expected: &str, found: String) -> StlError {
    StlError::Parse {
        position,
        expected: expected.to_string(),
        found,
    }
}

fn lex(text: &str) -> Result<Vec<Token>, StlError> {
    let chars: Vec<char> = text.chars().collect();
    let at = |i: usize| chars.get(i).copied();
    let found_char = |i: usize| match at(i) {
        Some(c) => format!("'{c}'"),
        None => "end of input".to_string(),
    };
    let mut toks = Vec::new();
    let mut i = 0;
    while let Some(c) = at(i) {
        let start = i;
        let tok = match c {
            c if c.is_whitespace() => {
                i += 1;
                continue;
            }
            '(' => Tok::LParen,
            ')' => Tok::RParen,
            '[' => Tok::LBrack,
            ']' => Tok::RBrack,
            ',' => Tok::Comma,
            '<' | '>' | '=' | '!' => {
                let eq = at(i + 1) == Some('=');
                match (c, eq) {
                    ('<', true) => Tok::Cmp(CmpOp::Le),
                    ('<', false) => Tok::Cmp(CmpOp::Lt),
                    ('>', true) => Tok::Cmp(CmpOp::Ge),
                    ('>', false) => Tok::Cmp(CmpOp::Gt),
                    ('=', true) => Tok::Cmp(CmpOp::Eq),
                    ('!', true) => Tok::Cmp(CmpOp::Ne),
                    ('!', false) => Tok::Bang,
                    _ => {
                        return Err(parse_error(
                            i + 1,
                            "'=' (equality is '==')",
                            found_char(i + 1),
                        ))
                    }
                }
            }
            '&' | '|' => {
                if at(i + 1) != Some(c) {
                    let expected = if c == '&' { "'&' ('&&')" } else { "'|' ('||')" };
                    return Err(parse_error(i + 1, expected, found_char(i + 1)));
                }
                if c == '&' {
                    Tok::AndAnd
                } else {
                    Tok::OrOr
                }
            }
            '-' if at(i + 1) == Some('>') => Tok::Arrow,
            '-' | '.' | '0'..='9' => {
                let mut j = i;
                if c == '-' {
                    j += 1;
                }
                let mut digits = 0;
                while at(j).is_some_and(|d| d.is_ascii_digit()) {
                    j += 1;
                    digits += 1;
                }
                if at(j) == Some('.') {
                    j += 1;
                    while at(j).is_some_and(|d| d.is_ascii_digit()) {
                        j += 1;
                        digits += 1;
                    }
                }
                if digits == 0 {
                    let expected = if c == '-' {
                        "a digit or '>' after '-'"
                    } else {
                        "a digit"
                    };
                    return Err(parse_error(j, expected, found_char(j)));
                }
                if matches!(at(j), Some('e' | 'E')) {
                    let mut k = j + 1;
                    if matches!(at(k), Some('+' | '-')) {
                        k += 1;
                    }
                    if at(k).is_some_and(|d| d.is_ascii_digit()) {
                        while at(k).is_some_and(|d| d.is_ascii_digit()) {
                            k += 1;
                        }
                        j = k;
                    } else {
                        return Err(parse_error(k, "exponent digits", found_char(k)));
                    }
                }
                let lexeme: String = chars[i..j].iter().collect();
                let value = lexeme
                    .parse::<f64>()
                    .map_err(|_| parse_error(start, "a valid number", format!("'{lexeme}'")))?;
                if !value.is_finite() {
                    return Err(parse_error(
                        start,
                        "a number within the range of f64",
                        format!("'{lexeme}'"),
                    ));
                }
                toks.push(Token {
                    tok: Tok::Num(value),
                    pos: start,
                });
                i = j;
                continue;
            }
            c if c.is_ascii_alphabetic() || c == '_' => {
                let mut j = i;
                while at(j).is_some_and(|d| d.is_ascii_alphanumeric() || d == '_') {
                    j += 1;
                }
                let name: String = chars[i..j].iter().collect();
                toks.push(Token {
                    tok: Tok::Ident(name),
                    pos: start,
                });
                i = j;
                continue;
            }
            _ => {
                return Err(parse_error(
                    i,
                    "a signal name, number, operator or parenthesis",
                    found_char(i),
                ))
            }
        };
        i += match tok {
            Tok::Cmp(CmpOp::Lt | CmpOp::Gt) | Tok::Bang => 1,
            Tok::Cmp(_) | Tok::AndAnd | Tok::OrOr | Tok::Arrow => 2,
            _ => 1,
        };
        toks.push(Token { tok, pos: start });
    }
    toks.push(Token {
        tok: Tok::Eof,
        pos: chars.len(),
    });
    Ok(toks)
}

// ---------------------------------------------------------------------------
// Parser (recursive descent; every function returns the node and its depth)
// ---------------------------------------------------------------------------

type PResult = Result<(Node, usize), StlError>;

struct Parser {
    /// Always ends with `Tok::Eof`; `pos` never moves past it.
    toks: Vec<Token>,
    pos: usize,
    nesting: usize,
}

const EXPECT_FORMULA: &str = "a formula (a comparison, '(', 'not', 'always' or 'eventually')";
const TOO_NESTED: &str =
    "a less deeply nested formula (at most 64 levels of parentheses and prefix operators)";
const TOO_DEEP: &str = "a smaller formula (at most 128 levels of operators)";

impl Parser {
    fn peek(&self) -> &Token {
        let last = self.toks.len().saturating_sub(1);
        &self.toks[self.pos.min(last)]
    }

    fn peek2(&self) -> &Tok {
        let last = self.toks.len().saturating_sub(1);
        &self.toks[(self.pos + 1).min(last)].tok
    }

    fn bump(&mut self) -> Token {
        let t = self.peek().clone();
        if !matches!(t.tok, Tok::Eof) {
            self.pos += 1;
        }
        t
    }

    fn error(&self, expected: &str) -> StlError {
        let t = self.peek();
        parse_error(t.pos, expected, describe(&t.tok))
    }

    fn is_ident(&self, names: &[&str]) -> bool {
        matches!(&self.peek().tok, Tok::Ident(s) if names.contains(&s.as_str()))
    }

    fn enter(&mut self) -> Result<(), StlError> {
        self.nesting += 1;
        if self.nesting > MAX_NESTING {
            return Err(self.error(TOO_NESTED));
        }
        Ok(())
    }

    fn leave(&mut self) {
        self.nesting = self.nesting.saturating_sub(1);
    }

    fn node(&self, node: Node, depth: usize, op_pos: usize) -> PResult {
        if depth > MAX_DEPTH {
            return Err(parse_error(op_pos, TOO_DEEP, "a deeper formula".into()));
        }
        Ok((node, depth))
    }

    fn parse_implies(&mut self) -> PResult {
        self.enter()?;
        let (l, dl) = self.parse_or()?;
        let out = if matches!(self.peek().tok, Tok::Arrow) {
            let op = self.bump();
            let (r, dr) = self.parse_implies()?;
            self.node(
                Node::Implies(Box::new(l), Box::new(r)),
                dl.max(dr) + 1,
                op.pos,
            )?
        } else {
            (l, dl)
        };
        self.leave();
        Ok(out)
    }

    fn parse_or(&mut self) -> PResult {
        let (first, mut depth) = self.parse_and()?;
        let op_pos = self.peek().pos;
        let mut cs = vec![first];
        while matches!(self.peek().tok, Tok::OrOr) || self.is_ident(&["or"]) {
            self.bump();
            let (c, d) = self.parse_and()?;
            depth = depth.max(d);
            cs.push(c);
        }
        if cs.len() == 1 {
            return Ok((cs.remove(0), depth));
        }
        self.node(Node::Or(cs), depth + 1, op_pos)
    }

    fn parse_and(&mut self) -> PResult {
        let (first, mut depth) = self.parse_until()?;
        let op_pos = self.peek().pos;
        let mut cs = vec![first];
        while matches!(self.peek().tok, Tok::AndAnd) || self.is_ident(&["and"]) {
            self.bump();
            let (c, d) = self.parse_until()?;
            depth = depth.max(d);
            cs.push(c);
        }
        if cs.len() == 1 {
            return Ok((cs.remove(0), depth));
        }
        self.node(Node::And(cs), depth + 1, op_pos)
    }

    fn parse_until(&mut self) -> PResult {
        let (mut l, mut dl) = self.parse_unary()?;
        while self.is_ident(&["until", "U"]) {
            let op = self.bump();
            let iv = self.parse_interval()?;
            let (r, dr) = self.parse_unary()?;
            (l, dl) = self.node(
                Node::Until(iv, Box::new(l), Box::new(r)),
                dl.max(dr) + 1,
                op.pos,
            )?;
        }
        Ok((l, dl))
    }

    fn parse_unary(&mut self) -> PResult {
        #[derive(Clone, Copy)]
        enum Prefix {
            Not,
            Always,
            Eventually,
        }
        let next_is_cmp = matches!(self.peek2(), Tok::Cmp(_));
        let prefix = match &self.peek().tok {
            Tok::Bang => Some(Prefix::Not),
            Tok::Ident(s) => match s.as_str() {
                "not" => Some(Prefix::Not),
                "always" => Some(Prefix::Always),
                "eventually" => Some(Prefix::Eventually),
                "G" if !next_is_cmp => Some(Prefix::Always),
                "F" if !next_is_cmp => Some(Prefix::Eventually),
                _ => None,
            },
            _ => None,
        };
        let Some(prefix) = prefix else {
            return self.parse_primary();
        };
        let op = self.bump();
        let iv = match prefix {
            Prefix::Not => Interval::ALL,
            Prefix::Always | Prefix::Eventually => self.parse_interval()?,
        };
        self.enter()?;
        let (c, dc) = self.parse_unary()?;
        self.leave();
        let c = Box::new(c);
        let node = match prefix {
            Prefix::Not => Node::Not(c),
            Prefix::Always => Node::Always(iv, c),
            Prefix::Eventually => Node::Eventually(iv, c),
        };
        self.node(node, dc + 1, op.pos)
    }

    fn parse_primary(&mut self) -> PResult {
        if matches!(self.peek().tok, Tok::LParen) {
            self.bump();
            let inner = self.parse_implies()?;
            if !matches!(self.peek().tok, Tok::RParen) {
                return Err(self.error("')' or one of 'and', 'or', '->', 'until'"));
            }
            self.bump();
            return Ok(inner);
        }
        let start = self.peek().pos;
        let lhs = self.parse_operand(EXPECT_FORMULA)?;
        let op = match self.peek().tok {
            Tok::Cmp(op) => op,
            _ => return Err(self.error("a comparison operator (<, <=, >, >=, ==, !=)")),
        };
        self.bump();
        let rhs = self.parse_operand("a signal name or a number")?;
        if matches!((&lhs, &rhs), (Operand::Const(_), Operand::Const(_))) {
            return Err(parse_error(
                start,
                "a comparison involving at least one signal",
                "a comparison of two constants".into(),
            ));
        }
        Ok((Node::Cmp(Atom { lhs, op, rhs }), 1))
    }

    fn parse_operand(&mut self, expected: &str) -> Result<Operand, StlError> {
        match &self.peek().tok {
            Tok::Num(x) => {
                let x = *x;
                self.bump();
                Ok(Operand::Const(x))
            }
            Tok::Ident(s) if !is_keyword(s) => {
                let s = s.clone();
                self.bump();
                Ok(Operand::Signal(s))
            }
            _ => Err(self.error(expected)),
        }
    }

    fn parse_interval(&mut self) -> Result<Interval, StlError> {
        if !matches!(self.peek().tok, Tok::LBrack) {
            return Ok(Interval::ALL);
        }
        self.bump();
        let lo_tok = self.peek().clone();
        let lo = match lo_tok.tok {
            Tok::Num(x) if x >= 0.0 => x,
            Tok::Num(_) => return Err(self.error("a non-negative interval lower bound")),
            _ => return Err(self.error("a number (interval lower bound)")),
        };
        self.bump();
        if !matches!(self.peek().tok, Tok::Comma) {
            return Err(self.error("','"));
        }
        self.bump();
        let hi = match &self.peek().tok {
            Tok::Num(x) if *x >= lo => Some(*x),
            Tok::Num(_) => {
                return Err(self.error("an interval upper bound not smaller than the lower bound"))
            }
            Tok::Ident(s) if s == "inf" => None,
            _ => return Err(self.error("a number or 'inf' (interval upper bound)")),
        };
        self.bump();
        if !matches!(self.peek().tok, Tok::RBrack) {
            return Err(self.error("']'"));
        }
        self.bump();
        // `lo` is finite and non-negative; `-0` is normalised to `0`.
        Ok(Interval { lo: lo + 0.0, hi })
    }
}

// ---------------------------------------------------------------------------
// Evaluation
// ---------------------------------------------------------------------------

/// A robustness value and the index of the atom sample it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Val {
    v: f64,
    at: usize,
}

/// Minimum; ties go to `a`.
fn vmin(a: Val, b: Val) -> Val {
    if b.v < a.v {
        b
    } else {
        a
    }
}

/// Maximum; ties go to `a`.
fn vmax(a: Val, b: Val) -> Val {
    if b.v > a.v {
        b
    } else {
        a
    }
}

fn neg(a: Val) -> Val {
    Val { v: -a.v, at: a.at }
}

/// A value the wedge orders by its robustness: a bare `f64` (the online monitor) or a [`Val`]
/// with the sample it comes from (the offline evaluation).
trait Keyed: Copy {
    fn key(&self) -> f64;
}

impl Keyed for f64 {
    fn key(&self) -> f64 {
        *self
    }
}

impl Keyed for Val {
    fn key(&self) -> f64 {
        self.v
    }
}

/// Lemire's monotone wedge: extremum of `vals[lo..hi]` for a sequence of
/// windows whose `lo` and `hi` never decrease. Amortised O(1) per window.
/// The one wedge of the offline evaluation and the online monitor (`stl::online`).
#[derive(Debug, Clone)]
struct Wedge {
    /// Candidate indices in `buf[head..]`, increasing; their values are
    /// non-decreasing (min) or non-increasing (max), so `buf[head]` is the
    /// extremum and, among equal values, the earliest.
    buf: Vec<usize>,
    head: usize,
    /// Next index not yet pushed.
    next: usize,
    max: bool,
}

impl Wedge {
    fn new(max: bool) -> Wedge {
        Wedge {
            buf: Vec::new(),
            head: 0,
            next: 0,
            max,
        }
    }

    /// Forgets every value (a new trace).
    fn clear(&mut self) {
        self.buf.clear();
        self.head = 0;
        self.next = 0;
    }

    /// Extremum over `vals[lo..hi]` (`None` if empty). `lo` and `hi` must
    /// not decrease between calls.
    fn window<T: Keyed>(&mut self, vals: &[T], lo: usize, hi: usize) -> Option<T> {
        let hi = hi.min(vals.len());
        if self.next < lo {
            // Everything pushed so far is left of the window.
            self.buf.clear();
            self.head = 0;
            self.next = lo;
        }
        while self.next < hi {
            let v = vals[self.next].key();
            while self.buf.len() > self.head {
                let back = vals[self.buf[self.buf.len() - 1]].key();
                let dominated = if self.max { back < v } else { back > v };
                if !dominated {
                    break;
                }
                self.buf.pop();
            }
            self.buf.push(self.next);
            self.next += 1;
        }
        while self.head < self.buf.len() && self.buf[self.head] < lo {
            self.head += 1;
        }
        if self.head == self.buf.len() {
            self.buf.clear();
            self.head = 0;
            return None;
        }
        Some(vals[self.buf[self.head]])
    }
}

/// Computes the sample window `[lo, hi)` of `t_i + [a, b]` for increasing `i`
/// with two monotone pointers.
struct Cursor<'a> {
    t: &'a [f64],
    /// Number of child samples available.
    limit: usize,
    iv: Interval,
    tol: f64,
    lo: usize,
    hi: usize,
}

impl<'a> Cursor<'a> {
    fn new(t: &'a [f64], limit: usize, iv: Interval, tol: f64) -> Cursor<'a> {
        Cursor {
            t,
            limit: limit.min(t.len()),
            iv,
            tol,
            lo: 0,
            hi: 0,
        }
    }

    /// Window for sample `i`; `i` must not decrease between calls.
    fn window(&mut self, i: usize) -> (usize, usize) {
        let ti = self.t[i];
        let lo_t = ti + self.iv.lo - self.tol;
        self.lo = self.lo.max(i).min(self.limit);
        while self.lo < self.limit && self.t[self.lo] < lo_t {
            self.lo += 1;
        }
        match self.iv.hi {
            None => self.hi = self.limit,
            Some(b) => {
                let hi_t = ti + b + self.tol;
                self.hi = self.hi.max(self.lo);
                while self.hi < self.limit && self.t[self.hi] <= hi_t {
                    self.hi += 1;
                }
            }
        }
        (self.lo, self.hi.max(self.lo))
    }
}

fn tol_for(t: &[f64]) -> f64 {
    let mut min_step = f64::INFINITY;
    for w in t.windows(2) {
        min_step = min_step.min(w[1] - w[0]);
    }
    if !min_step.is_finite() {
        min_step = 1.0;
    }
    let scale = t
        .first()
        .map_or(0.0, |x| x.abs())
        .max(t.last().map_or(0.0, |x| x.abs()));
    1e-9 * min_step + 4.0 * f64::EPSILON * scale
}

/// One side of a comparison, resolved against the source.
enum Side<'a> {
    Signal(&'a [f64], &'a str),
    Const(f64),
}

struct Ctx<'a> {
    src: &'a dyn SignalSource,
    t: &'a [f64],
    tol: f64,
}

impl Ctx<'_> {
    /// Number of child samples needed to evaluate a temporal operator with
    /// interval `iv` on the first `m` samples.
    fn need(&self, m: usize, iv: &Interval) -> usize {
        let n = self.t.len();
        if m == 0 {
            return 0;
        }
        match iv.hi {
            None => n,
            Some(b) => {
                let bound = self.t[m - 1] + b + self.tol;
                self.t.partition_point(|&x| x <= bound).max(m).min(n)
            }
        }
    }

    /// Robustness with decisive indices on the first `m` samples.
    fn eval(&self, node: &Node, m: usize) -> Result<Vec<Val>, StlError> {
        Ok(match node {
            Node::Cmp(a) => self.atom(a, m)?,
            Node::Not(c) => {
                let mut v = self.eval(c, m)?;
                v.iter_mut().for_each(|x| *x = neg(*x));
                v
            }
            Node::And(cs) | Node::Or(cs) => {
                let is_and = matches!(node, Node::And(_));
                let mut acc: Option<Vec<Val>> = None;
                for c in cs {
                    let b = self.eval(c, m)?;
                    acc = Some(match acc {
                        None => b,
                        Some(mut a) => {
                            for (x, y) in a.iter_mut().zip(&b) {
                                *x = if is_and { vmin(*x, *y) } else { vmax(*x, *y) };
                            }
                            a
                        }
                    });
                }
                acc.unwrap_or_default()
            }
            Node::Implies(l, r) => {
                let mut a = self.eval(l, m)?;
                let b = self.eval(r, m)?;
                a.iter_mut()
                    .zip(&b)
                    .for_each(|(x, y)| *x = vmax(neg(*x), *y));
                a
            }
            Node::Always(iv, c) => {
                let v = self.eval(c, self.need(m, iv))?;
                self.sliding(&v, m, *iv, false)
            }
            Node::Eventually(iv, c) => {
                let v = self.eval(c, self.need(m, iv))?;
                self.sliding(&v, m, *iv, true)
            }
            Node::Until(iv, l, r) => {
                let mc = self.need(m, iv);
                let phi = self.eval(l, mc)?;
                let psi = self.eval(r, mc)?;
                self.until(&phi, &psi, m, *iv)
            }
        })
    }

    fn operand<'o>(&'o self, op: &'o Operand) -> Result<Side<'o>, StlError> {
        match op {
            Operand::Const(c) => Ok(Side::Const(*c)),
            Operand::Signal(name) => match self.src.signal(name) {
                Some(s) if s.len() == self.t.len() => Ok(Side::Signal(s, name)),
                Some(s) => Err(StlError::LengthMismatch {
                    name: name.clone(),
                    len: s.len(),
                    expected: self.t.len(),
                }),
                None => {
                    let mut valid = self.src.signal_names();
                    valid.sort();
                    valid.dedup();
                    Err(StlError::UnknownSignal {
                        name: name.clone(),
                        valid,
                    })
                }
            },
        }
    }

    fn sample(&self, side: &Side<'_>, i: usize) -> Result<f64, StlError> {
        match side {
            Side::Const(c) => Ok(*c),
            Side::Signal(s, name) => match s.get(i) {
                Some(x) if x.is_finite() => Ok(*x),
                _ => Err(StlError::NonFiniteSample {
                    name: (*name).to_string(),
                    index: i,
                    time_s: self.t.get(i).copied().unwrap_or(f64::NAN),
                }),
            },
        }
    }

    fn atom(&self, a: &Atom, m: usize) -> Result<Vec<Val>, StlError> {
        let lhs = self.operand(&a.lhs)?;
        let rhs = self.operand(&a.rhs)?;
        let mut out = Vec::with_capacity(m);
        for i in 0..m {
            let l = self.sample(&lhs, i)?;
            let r = self.sample(&rhs, i)?;
            out.push(Val {
                v: a.op.robustness(l, r),
                at: i,
            });
        }
        Ok(out)
    }

    /// `always` (`max = false`) or `eventually` (`max = true`) on the first
    /// `m` samples, given the child's values.
    fn sliding(&self, vals: &[Val], m: usize, iv: Interval, max: bool) -> Vec<Val> {
        let empty = if max {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        };
        let mut cursor = Cursor::new(self.t, vals.len(), iv, self.tol);
        let mut wedge = Wedge::new(max);
        (0..m)
            .map(|i| {
                let (lo, hi) = cursor.window(i);
                wedge
                    .window(vals, lo, hi)
                    .unwrap_or(Val { v: empty, at: i })
            })
            .collect()
    }

    /// `phi until[a,b] psi` on the first `m` samples.
    fn until(&self, phi: &[Val], psi: &[Val], m: usize, iv: Interval) -> Vec<Val> {
        let mc = phi.len().min(psi.len());
        // Untimed until, backwards: U_k = min(phi_k, max(psi_k, U_{k+1})).
        let mut untimed = vec![
            Val {
                v: f64::NEG_INFINITY,
                at: 0
            };
            mc
        ];
        let mut acc: Option<Val> = None;
        for k in (0..mc).rev() {
            let inner = match acc {
                Some(a) => vmax(psi[k], a),
                None => psi[k],
            };
            let u = vmin(phi[k], inner);
            untimed[k] = u;
            acc = Some(u);
        }
        let mut cursor = Cursor::new(self.t, mc, iv, self.tol);
        let mut psi_max = Wedge::new(true);
        let mut phi_min = Wedge::new(false);
        (0..m)
            .map(|i| {
                let (lo, hi) = cursor.window(i);
                let Some(f) = psi_max.window(psi, lo, hi) else {
                    return Val {
                        v: f64::NEG_INFINITY,
                        at: i,
                    };
                };
                let v = vmin(untimed[lo], f);
                match phi_min.window(phi, i, lo) {
                    Some(prefix) => vmin(prefix, v),
                    None => v,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::collection::vec as pvec;
    use proptest::prelude::*;

    /// A trace held in vectors.
    #[derive(Debug, Clone)]
    struct VecSource {
        t: Vec<f64>,
        sigs: Vec<(String, Vec<f64>)>,
    }

    impl VecSource {
        fn new(t: Vec<f64>) -> Self {
            VecSource {
                t,
                sigs: Vec::new(),
            }
        }
        fn with(mut self, name: &str, v: Vec<f64>) -> Self {
            self.sigs.push((name.to_string(), v));
            self
        }
        fn uniform(n: usize, dt: f64) -> Self {
            VecSource::new((0..n).map(|k| k as f64 * dt).collect())
        }
    }

    impl SignalSource for VecSource {
        fn time_s(&self) -> &[f64] {
            &self.t
        }
        fn signal(&self, name: &str) -> Option<&[f64]> {
            self.sigs
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.as_slice())
        }
        fn signal_names(&self) -> Vec<String> {
            self.sigs.iter().map(|(n, _)| n.clone()).collect()
        }
    }

    fn same(a: f64, b: f64) -> bool {
        a == b || (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    fn assert_seq(actual: &[f64], expected: &[f64]) {
        assert_eq!(actual.len(), expected.len(), "{actual:?} vs {expected:?}");
        for (a, e) in actual.iter().zip(expected) {
            assert!(same(*a, *e), "{actual:?} vs {expected:?}");
        }
    }

    /// t = 0..5 s, x = [1,3,2,5,4,0], y = 2.
    fn small() -> VecSource {
        VecSource::uniform(6, 1.0)
            .with("x", vec![1.0, 3.0, 2.0, 5.0, 4.0, 0.0])
            .with("y", vec![2.0; 6])
    }

    fn sig(text: &str, src: &VecSource) -> Vec<f64> {
        match Formula::parse(text) {
            Ok(f) => match f.robustness_signal(src) {
                Ok(v) => v,
                Err(e) => panic!("eval of {text}: {e}"),
            },
            Err(e) => panic!("parse of {text}: {e}"),
        }
    }

    fn rob(text: &str, src: &VecSource) -> Robustness {
        match Formula::parse(text).and_then(|f| f.robustness(src)) {
            Ok(r) => r,
            Err(e) => panic!("{text}: {e}"),
        }
    }

    const INF: f64 = f64::INFINITY;

    #[test]
    fn atoms_hand_computed() {
        let s = small();
        assert_seq(&sig("x < 4", &s), &[3.0, 1.0, 2.0, -1.0, 0.0, 4.0]);
        assert_seq(&sig("x <= 4", &s), &[3.0, 1.0, 2.0, -1.0, 0.0, 4.0]);
        assert_seq(&sig("x > 2", &s), &[-1.0, 1.0, 0.0, 3.0, 2.0, -2.0]);
        assert_seq(&sig("x >= 2", &s), &[-1.0, 1.0, 0.0, 3.0, 2.0, -2.0]);
        assert_seq(&sig("x == 2", &s), &[-0.5, -0.5, 0.5, -2.5, -1.5, -1.5]);
        assert_seq(&sig("x != 2", &s), &[0.5, 0.5, -0.5, 2.5, 1.5, 1.5]);
        assert_seq(&sig("3 > x", &s), &[2.0, 0.0, 1.0, -2.0, -1.0, 3.0]);
        assert_seq(&sig("-1 < x", &s), &[2.0, 4.0, 3.0, 6.0, 5.0, 1.0]);
        // signal vs signal
        assert_seq(&sig("x < y", &s), &[1.0, -1.0, 0.0, -3.0, -2.0, 2.0]);
        assert_seq(&sig("y >= x", &s), &[1.0, -1.0, 0.0, -3.0, -2.0, 2.0]);
        assert_seq(&sig("x == y", &s), &[-0.5, -0.5, 0.5, -2.5, -1.5, -1.5]);
        let r = rob("x < 4", &s);
        approx::assert_abs_diff_eq!(r.value, 3.0);
        assert!(r.holds);
        approx::assert_abs_diff_eq!(r.decisive_time_s, 0.0);
    }

    #[test]
    fn boolean_operators_hand_computed() {
        let s = small();
        assert_seq(&sig("not x < 4", &s), &[-3.0, -1.0, -2.0, 1.0, -0.0, -4.0]);
        assert_seq(&sig("!(x < 4)", &s), &[-3.0, -1.0, -2.0, 1.0, -0.0, -4.0]);
        assert_seq(
            &sig("x < 4 and x > 2", &s),
            &[-1.0, 1.0, 0.0, -1.0, 0.0, -2.0],
        );
        assert_seq(
            &sig("x < 4 && x > 2", &s),
            &[-1.0, 1.0, 0.0, -1.0, 0.0, -2.0],
        );
        assert_seq(&sig("x < 4 or x > 2", &s), &[3.0, 1.0, 2.0, 3.0, 2.0, 4.0]);
        assert_seq(&sig("x < 4 || x > 2", &s), &[3.0, 1.0, 2.0, 3.0, 2.0, 4.0]);
        assert_seq(&sig("x > 2 -> x < 4", &s), &[3.0, 1.0, 2.0, -1.0, 0.0, 4.0]);
        let r = rob("x > 2 -> x < 4", &s);
        assert_eq!(r.value, 3.0);
        assert_eq!(r.decisive_time_s, 0.0);
        // value 0 does not hold
        let z = rob("x < 1", &s);
        assert_eq!(z.value, 0.0);
        assert!(!z.holds);
    }

    #[test]
    fn temporal_operators_hand_computed() {
        let s = small();
        assert_seq(
            &sig("always[1,2] x < 4", &s),
            &[1.0, -1.0, -1.0, 0.0, 4.0, INF],
        );
        assert_seq(&sig("G[1,2] x < 4", &s), &[1.0, -1.0, -1.0, 0.0, 4.0, INF]);
        assert_seq(
            &sig("eventually[1,2] x > 2", &s),
            &[1.0, 3.0, 3.0, 2.0, -2.0, -INF],
        );
        assert_seq(&sig("F[1,2] x > 2", &s), &[1.0, 3.0, 3.0, 2.0, -2.0, -INF]);
        assert_seq(
            &sig("always x < 4", &s),
            &[-1.0, -1.0, -1.0, -1.0, 0.0, 4.0],
        );
        assert_seq(
            &sig("always[2,inf] x < 4", &s),
            &[-1.0, -1.0, 0.0, 4.0, INF, INF],
        );
        assert_seq(
            &sig("eventually x > 2", &s),
            &[3.0, 3.0, 3.0, 3.0, 2.0, -2.0],
        );
        // window past the trace end uses the existing samples
        assert_seq(
            &sig("always[0,10] x < 4", &s),
            &[-1.0, -1.0, -1.0, -1.0, 0.0, 4.0],
        );
        // nested intervals
        assert_seq(
            &sig("always[0,1] eventually[1,2] x > 2", &s),
            &[1.0, 3.0, 2.0, -2.0, -INF, -INF],
        );
        // inner always[0,1] x < 4 = [1, 1, -1, -1, 0, 4]
        assert_seq(
            &sig("eventually[1,3] always[0,1] x < 4", &s),
            &[1.0, 0.0, 4.0, 4.0, 4.0, -INF],
        );
        let r = rob("always[1,2] x < 4", &s);
        assert_eq!((r.value, r.decisive_time_s), (1.0, 1.0));
        let r = rob("always[0,1] eventually[1,2] x > 2", &s);
        // min(F@0 = 1 (x_1), F@1 = 3) = 1 from the sample at t = 1
        assert_eq!((r.value, r.decisive_time_s), (1.0, 1.0));
        let r = rob("always[40,50] x < 4", &s);
        assert_eq!((r.value, r.holds, r.decisive_time_s), (INF, true, 0.0));
    }

    #[test]
    fn until_hand_computed() {
        let s = small();
        assert_seq(
            &sig("x < 4 until[1,3] x > 2", &s),
            &[1.0, 0.0, -1.0, -1.0, -2.0, -INF],
        );
        assert_seq(
            &sig("x < 4 U[0,2] x > 2", &s),
            &[1.0, 1.0, 0.0, -1.0, 0.0, -2.0],
        );
        // unbounded until = untimed until
        assert_seq(
            &sig("x < 4 until x > 2", &s),
            &[1.0, 1.0, 0.0, -1.0, 0.0, -2.0],
        );
        let r = rob("x < 4 until[1,3] x > 2", &s);
        assert_eq!((r.value, r.decisive_time_s), (1.0, 1.0));
    }

    #[test]
    fn sample_grid_endpoints_included() {
        // 100 Hz grid: eventually[0.001,0.1] sees exactly the next 10 samples.
        let n = 50;
        let src = VecSource::uniform(n, 0.01);
        for hit in [1usize, 10, 11] {
            let mut x = vec![-1.0; n];
            x[20 + hit] = 1.0;
            let s = src.clone().with("x", x);
            let v = sig("eventually[0.001,0.1] x > 0", &s);
            assert_eq!(v[20], if hit <= 10 { 1.0 } else { -1.0 }, "hit {hit}");
        }
        let s = src.with("x", vec![0.0; n]);
        let v = sig("eventually[0.001,0.1] x > -1", &s);
        assert_eq!(v[n - 1], -INF);
        assert_eq!(v[n - 2], 1.0);
    }

    fn gear_trace(gear_at: impl Fn(f64) -> f64) -> VecSource {
        let src = VecSource::uniform(3001, 0.01);
        let g = src.t.iter().map(|&t| gear_at(t)).collect();
        src.with("gear", g)
    }

    #[test]
    fn at52_signs() {
        let f = match Formula::builtin("at52") {
            Ok(f) => f,
            Err(e) => panic!("{e}"),
        };
        let eval = |s: &VecSource| match f.robustness(s) {
            Ok(r) => r,
            Err(e) => panic!("{e}"),
        };
        let constant = eval(&gear_trace(|_| 4.0));
        assert!(constant.holds, "{constant:?}");
        assert_eq!(constant.value, 1.5);

        let blip = eval(&gear_trace(
            |t| {
                if (5.0..5.5).contains(&t) {
                    2.0
                } else {
                    1.0
                }
            },
        ));
        assert!(!blip.holds, "{blip:?}");
        assert_eq!(blip.value, -0.5);
        assert!((4.9..=8.0).contains(&blip.decisive_time_s), "{blip:?}");

        let stays = eval(&gear_trace(|t| if t < 5.0 { 1.0 } else { 2.0 }));
        assert!(stays.holds, "{stays:?}");
        assert_eq!(stays.value, 0.5);
    }

    #[test]
    fn huge_and_tiny_numbers_show_in_exponent_notation_and_read_back() {
        let f = Formula::parse("always[0,1e300] rpm < 1.5e20 and eventually[0,2] gear > -1e-9")
            .unwrap();
        let text = f.to_string();
        assert_eq!(
            text,
            "always[0,1e300] rpm < 1.5e20 and eventually[0,2] gear > -1e-9"
        );
        assert_eq!(Formula::parse(&text), Ok(f));
        let e = Formula::parse("always[0,30] (rpm < 1) 1e300")
            .unwrap_err()
            .to_string();
        assert!(e.contains("found number 1e300") && e.len() < 200, "{e}");
    }

    #[test]
    fn builtins_parse_and_round_trip() {
        assert_eq!(BUILTIN_NAMES.len(), BUILTINS.len());
        for name in BUILTIN_NAMES {
            let text = builtin(name).unwrap_or_default();
            assert!(!text.is_empty(), "{name}");
            assert_eq!(builtin(&name.to_lowercase()), Some(text));
            let f = Formula::parse(text);
            let Ok(f) = f else {
                panic!("{name}: {f:?}");
            };
            assert_eq!(Formula::parse(&f.to_string()), Ok(f.clone()), "{name}");
            let sigs = f.signals();
            assert!(sigs
                .iter()
                .all(|s| ["speed_mph", "rpm", "gear"].contains(&s.as_str())));
        }
        assert!(builtin("AT7").is_none());
        assert!(matches!(
            Formula::builtin("nope"),
            Err(StlError::UnknownBuiltin { .. })
        ));
        let f = Formula::builtin("AT6abc").map(|f| f.to_string());
        assert_eq!(
            f.as_deref(),
            Ok("always[0,30] rpm < 3000 -> always[0,4] speed_mph < 35 and always[0,8] speed_mph < 50 and always[0,20] speed_mph < 65")
        );
        assert_eq!(Formula::builtin("AT52").map(|f| f.horizon_s()), Ok(32.6));
    }

    #[test]
    fn builtins_at1_at2_at6_on_traces() {
        let base = VecSource::uniform(3001, 0.01);
        let ramp: Vec<f64> = base.t.iter().map(|t| 5.0 * t).collect(); // 100 mph at 20 s
        let s = base
            .clone()
            .with("speed_mph", ramp)
            .with("rpm", vec![2000.0; 3001])
            .with("gear", vec![1.0; 3001]);
        let at1 = Formula::builtin("AT1").and_then(|f| f.robustness(&s));
        let Ok(at1) = at1 else { panic!("{at1:?}") };
        assert!(same(at1.value, 20.0) && at1.holds);
        assert!(same(at1.decisive_time_s, 20.0));
        let at2 = Formula::builtin("AT2").and_then(|f| f.robustness(&s));
        assert!(matches!(at2, Ok(r) if r.value == 2750.0 && r.decisive_time_s == 0.0));
        // rpm < 3000 throughout, speed 5 t: at 4 s speed 20 < 35 ok, at 8 s 40 < 50,
        // at 20 s 100 > 65 -> AT6c and AT6abc violated.
        let r = |n: &str| match Formula::builtin(n).and_then(|f| f.robustness(&s)) {
            Ok(r) => r,
            Err(e) => panic!("{e}"),
        };
        assert!(same(r("AT6a").value, 15.0));
        assert!(same(r("AT6b").value, 10.0));
        assert!(same(r("AT6c").value, -35.0));
        let abc = r("AT6abc");
        assert!(same(abc.value, -35.0) && !abc.holds && same(abc.decisive_time_s, 20.0));
    }

    #[test]
    fn precedence() {
        let parse = |s: &str| Formula::parse(s).map(|f| f.to_string());
        let a = Formula::parse("always[0,30] a < 3 -> always[0,4] b < 35");
        let b = Formula::parse("(always[0,30] (a < 3)) -> (always[0,4] (b < 35))");
        assert!(a.is_ok());
        assert_eq!(a, b);
        assert_eq!(
            parse("a < 1 -> b < 1 -> c < 1").as_deref(),
            Ok("a < 1 -> b < 1 -> c < 1")
        );
        assert_eq!(
            Formula::parse("a < 1 -> b < 1 -> c < 1"),
            Formula::parse("a < 1 -> (b < 1 -> c < 1)")
        );
        assert_eq!(
            Formula::parse("a < 1 or b < 1 and c < 1"),
            Formula::parse("a < 1 or (b < 1 and c < 1)")
        );
        assert_eq!(
            Formula::parse("not a < 1 and b < 1"),
            Formula::parse("(not a < 1) and b < 1")
        );
        assert_eq!(
            Formula::parse("a < 1 until[0,2] b < 1 and c < 1"),
            Formula::parse("(a < 1 until[0,2] b < 1) and c < 1")
        );
        assert_eq!(
            parse("(a < 1 -> b < 1) -> c < 1").as_deref(),
            Ok("(a < 1 -> b < 1) -> c < 1")
        );
        assert_eq!(parse("a < (b < 1)").ok(), None);
        assert_eq!(parse("always[0,inf] x < 1").as_deref(), Ok("always x < 1"));
        assert_eq!(parse("G x<1e6").as_deref(), Ok("always x < 1000000"));
        assert_eq!(
            parse("F[0.5,inf] x>=-0.001").as_deref(),
            Ok("eventually[0.5,inf] x >= -0.001")
        );
        // contextual short forms as signal names
        assert_eq!(parse("G < 3 and F > U").as_deref(), Ok("G < 3 and F > U"));
        assert_eq!(parse("G G < 3").as_deref(), Ok("always G < 3"));
        assert_eq!(parse("x<1 U y>2").as_deref(), Ok("x < 1 until y > 2"));
        assert_eq!(parse("x<1->y>2").as_deref(), Ok("x < 1 -> y > 2"));
        assert_eq!(parse("x<-1").as_deref(), Ok("x < -1"));
    }

    fn parse_err(text: &str) -> (usize, String, String) {
        match Formula::parse(text) {
            Err(StlError::Parse {
                position,
                expected,
                found,
            }) => (position, expected, found),
            other => panic!("{text}: expected parse error, got {other:?}"),
        }
    }

    #[test]
    fn parse_errors_have_positions() {
        let (p, e, f) = parse_err("x <");
        assert_eq!((p, f.as_str()), (3, "end of input"));
        assert!(e.contains("signal name or a number"), "{e}");
        let (p, e, _) = parse_err("always[0,30 x < 3");
        assert_eq!(p, 12);
        assert!(e.contains("']'"), "{e}");
        let (p, e, f) = parse_err("x < 3 and");
        assert_eq!((p, f.as_str()), (9, "end of input"));
        assert!(e.contains("formula"), "{e}");
        let (p, e, _) = parse_err("(x < 3");
        assert_eq!(p, 6);
        assert!(e.contains("')'"), "{e}");
        let (p, _, f) = parse_err("x ? 3");
        assert_eq!((p, f.as_str()), (2, "'?'"));
        let (p, e, _) = parse_err("always[5,2] x < 1");
        assert_eq!(p, 9);
        assert!(e.contains("upper bound"), "{e}");
        let (p, e, _) = parse_err("always[-1,2] x < 1");
        assert_eq!(p, 7);
        assert!(e.contains("non-negative"), "{e}");
        let (p, e, _) = parse_err("3 < 4");
        assert_eq!(p, 0);
        assert!(e.contains("signal"), "{e}");
        let (p, _, _) = parse_err("x < 1e999");
        assert_eq!(p, 4);
        let (p, e, _) = parse_err("x = 3");
        assert_eq!(p, 3);
        assert!(e.contains("=="), "{e}");
        let (p, _, f) = parse_err("x < 3 y > 2");
        assert_eq!((p, f.as_str()), (6, "'y'"));
        let (p, _, f) = parse_err("and < 3");
        assert_eq!((p, f.as_str()), (0, "keyword 'and'"));
        let (p, _, _) = parse_err("");
        assert_eq!(p, 0);
        let (p, _, _) = parse_err("x < 3e");
        assert_eq!(p, 6);
        let (p, _, _) = parse_err("x & y");
        assert_eq!(p, 3);
        // positions count characters, not bytes
        let (p, _, f) = parse_err("x ≤ 3");
        assert_eq!((p, f.as_str()), (2, "'≤'"));
        let msg = Formula::parse("x <").map(|_| ()).unwrap_err().to_string();
        assert!(msg.contains("position 3"), "{msg}");
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_crash() {
        let is_parse_err = |t: &str| matches!(Formula::parse(t), Err(StlError::Parse { .. }));
        let deep = format!("{}x < 1{}", "(".repeat(100_000), ")".repeat(100_000));
        assert!(is_parse_err(&deep));
        assert!(is_parse_err(&format!("{}x < 1", "!".repeat(100_000))));
        assert!(is_parse_err(&vec!["x < 1"; 100_000].join(" -> ")));
        assert!(is_parse_err(&vec!["x < 1"; 100_000].join(" until ")));
        let ok = format!("{}x < 1{}", "(".repeat(60), ")".repeat(60));
        assert!(Formula::parse(&ok).is_ok());
        // long flat chains are fine and evaluate
        let chain = vec!["x < 4"; 10_000].join(" and ");
        let f = Formula::parse(&chain);
        assert!(f.is_ok());
        let r = f.and_then(|f| f.robustness(&small()));
        assert!(matches!(r, Ok(r) if r.value == 3.0));
        let nested = vec!["x < 1"; 100].join(" until ");
        assert!(Formula::parse(&nested).is_ok());
    }

    #[test]
    fn evaluation_errors() {
        let s = small();
        let e = Formula::parse("speed < 3 and x < 1").and_then(|f| f.robustness(&s));
        match e {
            Err(StlError::UnknownSignal { name, valid }) => {
                assert_eq!(name, "speed");
                assert_eq!(valid, vec!["x".to_string(), "y".to_string()]);
            }
            other => panic!("{other:?}"),
        }
        let msg = Formula::parse("speed < 3")
            .and_then(|f| f.robustness_signal(&s))
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("speed") && msg.contains("x, y"), "{msg}");
        let bad = small().with("z", vec![1.0; 3]);
        assert!(matches!(
            Formula::parse("z < 1").and_then(|f| f.robustness(&bad)),
            Err(StlError::LengthMismatch {
                len: 3,
                expected: 6,
                ..
            })
        ));
        let nan = small().with("z", vec![0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]);
        assert!(matches!(
            Formula::parse("always z < 1").and_then(|f| f.robustness(&nan)),
            Err(StlError::NonFiniteSample { index: 2, .. })
        ));
        // NaN outside what the value at time 0 depends on is not an error there
        assert!(Formula::parse("always[0,1] z < 1")
            .and_then(|f| f.robustness(&nan))
            .is_ok());
        let empty = VecSource::new(vec![]);
        assert!(matches!(
            Formula::parse("x < 1").and_then(|f| f.robustness(&empty)),
            Err(StlError::EmptyTrace)
        ));
        let unordered = VecSource::new(vec![0.0, 1.0, 1.0]).with("x", vec![0.0; 3]);
        assert!(matches!(
            Formula::parse("x < 1").and_then(|f| f.robustness(&unordered)),
            Err(StlError::InvalidTime { index: 2, .. })
        ));
    }

    #[test]
    fn signals_listed_once_in_order() {
        let f = Formula::parse("always (b < a and c > 2) -> eventually b == 1 until d < a");
        assert_eq!(
            f.map(|f| f.signals()),
            Ok(vec!["b".into(), "a".into(), "c".into(), "d".into()])
        );
    }

    #[test]
    fn display_round_trip_hand_picked() {
        let s = small();
        for text in [
            "x < 4 and (x > 2 or y == 2)",
            "not (x < 4 -> y > 1) or always[0.5,2.25] x != 3",
            "(x < 4 until[1,3] x > 2) until y < x",
            "x < 4 until[1,3] (x > 2 until y < x)",
            "(x < 1 or y < 1) and (x < 2 or y > 0)",
            "x < 1 and (y < 1 and x > 0)",
            "x < 1 or (y < 1 or x > 0)",
            "not not x < 1",
            "always (eventually[0,1] x > 2) -> -3 < y",
        ] {
            let f = Formula::parse(text);
            let Ok(f) = f else { panic!("{text}: {f:?}") };
            let printed = f.to_string();
            let g = Formula::parse(&printed);
            assert_eq!(g.as_ref(), Ok(&f), "{text} -> {printed}");
            assert_seq(&sig(&printed, &s), &sig(text, &s));
        }
    }

    #[test]
    fn long_trace_linear_time() {
        let n = 200_000;
        let x: Vec<f64> = (0..n).map(|k| ((k * 7919) % 1000) as f64).collect();
        let s = VecSource::uniform(n, 0.01).with("x", x);
        let v = sig(
            "always[0,500] eventually[0,300] x < 500 until[0,100] x > 10",
            &s,
        );
        assert_eq!(v.len(), n);
    }

    // ---------------------------------------------------------------------
    // Reference implementation and property tests
    // ---------------------------------------------------------------------

    fn naive_window(t: &[f64], tol: f64, i: usize, iv: &Interval) -> Vec<usize> {
        (i..t.len())
            .filter(|&j| t[j] >= t[i] + iv.lo - tol && iv.hi.is_none_or(|b| t[j] <= t[i] + b + tol))
            .collect()
    }

    /// Direct O(n^2) transcription of the definitions.
    fn naive(node: &Node, src: &VecSource) -> Vec<f64> {
        let t = &src.t;
        let n = t.len();
        let tol = tol_for(t);
        let val = |op: &Operand, i: usize| match op {
            Operand::Const(c) => *c,
            Operand::Signal(s) => src.signal(s).map_or(f64::NAN, |v| v[i]),
        };
        match node {
            Node::Cmp(a) => (0..n)
                .map(|i| a.op.robustness(val(&a.lhs, i), val(&a.rhs, i)))
                .collect(),
            Node::Not(c) => naive(c, src).into_iter().map(|x| -x).collect(),
            Node::And(cs) => (0..n)
                .map(|i| {
                    cs.iter()
                        .map(|c| naive(c, src)[i])
                        .fold(f64::INFINITY, f64::min)
                })
                .collect(),
            Node::Or(cs) => (0..n)
                .map(|i| {
                    cs.iter()
                        .map(|c| naive(c, src)[i])
                        .fold(f64::NEG_INFINITY, f64::max)
                })
                .collect(),
            Node::Implies(l, r) => {
                let (a, b) = (naive(l, src), naive(r, src));
                a.iter().zip(&b).map(|(&x, &y)| (-x).max(y)).collect()
            }
            Node::Always(iv, c) | Node::Eventually(iv, c) => {
                let v = naive(c, src);
                let is_max = matches!(node, Node::Eventually(..));
                (0..n)
                    .map(|i| {
                        let w = naive_window(t, tol, i, iv);
                        if is_max {
                            w.iter().map(|&j| v[j]).fold(f64::NEG_INFINITY, f64::max)
                        } else {
                            w.iter().map(|&j| v[j]).fold(f64::INFINITY, f64::min)
                        }
                    })
                    .collect()
            }
            Node::Until(iv, l, r) => {
                let (phi, psi) = (naive(l, src), naive(r, src));
                (0..n)
                    .map(|i| {
                        naive_window(t, tol, i, iv)
                            .into_iter()
                            .map(|j| {
                                let hold = phi[i..=j].iter().copied().fold(f64::INFINITY, f64::min);
                                psi[j].min(hold)
                            })
                            .fold(f64::NEG_INFINITY, f64::max)
                    })
                    .collect()
            }
        }
    }

    const OPS: [&str; 6] = ["<", "<=", ">", ">=", "==", "!="];

    fn interval() -> impl Strategy<Value = String> {
        prop_oneof![
            Just(String::new()),
            (0u32..8, 0u32..8).prop_map(|(a, w)| format!(
                "[{},{}]",
                f64::from(a) * 0.25,
                f64::from(a + w) * 0.25
            )),
            (0u32..8).prop_map(|a| format!("[{},inf]", f64::from(a) * 0.25)),
        ]
    }

    fn formula() -> impl Strategy<Value = String> {
        let leaf = prop_oneof![
            (-3i32..=3, 0usize..6).prop_map(|(c, k)| format!("x {} {c}", OPS[k])),
            (0usize..6).prop_map(|k| format!("x {} y", OPS[k])),
            (-3i32..=3, 0usize..6).prop_map(|(c, k)| format!("{c} {} y", OPS[k])),
        ];
        leaf.prop_recursive(4, 24, 2, |inner| {
            prop_oneof![
                inner.clone().prop_map(|a| format!("not ({a})")),
                (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) and ({b})")),
                (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) or ({b})")),
                (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) -> ({b})")),
                (interval(), inner.clone()).prop_map(|(iv, a)| format!("always{iv} ({a})")),
                (interval(), inner.clone()).prop_map(|(iv, a)| format!("eventually{iv} ({a})")),
                (interval(), inner.clone(), inner)
                    .prop_map(|(iv, a, b)| format!("({a}) until{iv} ({b})")),
            ]
        })
    }

    /// Random non-uniform grids (steps of 0.25 to 1 s) with small integer data.
    fn trace() -> impl Strategy<Value = VecSource> {
        (1usize..14)
            .prop_flat_map(|n| {
                (
                    pvec(1u32..=4, n),
                    pvec(-5i32..=5, n),
                    pvec(-5i32..=5, n),
                    0u32..3,
                )
            })
            .prop_map(|(steps, xs, ys, offset)| {
                let mut t = Vec::with_capacity(steps.len());
                let mut now = f64::from(offset) * 0.1;
                for s in steps {
                    t.push(now);
                    now += f64::from(s) * 0.25;
                }
                VecSource::new(t)
                    .with("x", xs.into_iter().map(f64::from).collect())
                    .with("y", ys.into_iter().map(|v| f64::from(v) * 0.5).collect())
            })
    }

    fn parsed(text: &str) -> Result<Formula, TestCaseError> {
        Formula::parse(text).map_err(|e| TestCaseError::fail(format!("{text}: {e}")))
    }

    fn signal_of(f: &Formula, s: &VecSource) -> Result<Vec<f64>, TestCaseError> {
        f.robustness_signal(s)
            .map_err(|e| TestCaseError::fail(format!("{f}: {e}")))
    }

    fn atoms(node: &Node, out: &mut Vec<Atom>) {
        match node {
            Node::Cmp(a) => out.push(a.clone()),
            Node::Not(c) | Node::Always(_, c) | Node::Eventually(_, c) => atoms(c, out),
            Node::And(cs) | Node::Or(cs) => cs.iter().for_each(|c| atoms(c, out)),
            Node::Implies(l, r) | Node::Until(_, l, r) => {
                atoms(l, out);
                atoms(r, out);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        #[test]
        fn matches_naive_semantics(text in formula(), s in trace()) {
            let f = parsed(&text)?;
            let fast = signal_of(&f, &s)?;
            let slow = naive(&f.root, &s);
            prop_assert_eq!(fast.len(), slow.len());
            for (a, b) in fast.iter().zip(&slow) {
                prop_assert!(same(*a, *b), "{}: {:?} vs {:?}", text, fast, slow);
            }
            // time-0 evaluation on the needed prefix agrees with the full one
            let r = f.robustness(&s).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!(same(r.value, fast[0]));
            prop_assert_eq!(r.holds, fast[0] > 0.0);
        }

        #[test]
        fn decisive_time_points_at_a_matching_atom_sample(text in formula(), s in trace()) {
            let f = parsed(&text)?;
            let r = f.robustness(&s).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let idx = s.t.iter().position(|&t| t == r.decisive_time_s);
            prop_assert!(idx.is_some(), "time {} not a sample", r.decisive_time_s);
            if r.value.is_finite() {
                let i = idx.unwrap_or_default();
                let mut all = Vec::new();
                atoms(&f.root, &mut all);
                let found = all.iter().any(|a| {
                    let v = |op: &Operand| match op {
                        Operand::Const(c) => *c,
                        Operand::Signal(n) => s.signal(n).map_or(f64::NAN, |v| v[i]),
                    };
                    same(a.op.robustness(v(&a.lhs), v(&a.rhs)).abs(), r.value.abs())
                });
                prop_assert!(found, "{}: {:?}", text, r);
            }
        }

        #[test]
        fn negation_flips_sign(text in formula(), s in trace()) {
            let f = parsed(&text)?;
            let g = parsed(&format!("not ({text})"))?;
            let a = signal_of(&f, &s)?;
            let b = signal_of(&g, &s)?;
            for (x, y) in a.iter().zip(&b) {
                prop_assert!(same(-*x, *y));
            }
        }

        #[test]
        fn display_round_trips(text in formula(), s in trace()) {
            let f = parsed(&text)?;
            let printed = f.to_string();
            let g = parsed(&printed)?;
            prop_assert_eq!(&g, &f, "{} printed as {}", text, printed);
            prop_assert_eq!(signal_of(&f, &s)?, signal_of(&g, &s)?);
        }

        #[test]
        fn interval_monotonicity(
            text in formula(),
            s in trace(),
            a in 0u32..8, w in 0u32..8, da in 0u32..8, dw in 0u32..8,
        ) {
            let da = da.min(w);
            let dw = dw.min(w - da);
            let q = |k: u32| f64::from(k) * 0.25;
            let (lo, hi, lo2, hi2) = (q(a), q(a + w), q(a + da), q(a + da + dw));
            let outer_g = signal_of(&parsed(&format!("always[{lo},{hi}] ({text})"))?, &s)?;
            let inner_g = signal_of(&parsed(&format!("always[{lo2},{hi2}] ({text})"))?, &s)?;
            let outer_f = signal_of(&parsed(&format!("eventually[{lo},{hi}] ({text})"))?, &s)?;
            let inner_f = signal_of(&parsed(&format!("eventually[{lo2},{hi2}] ({text})"))?, &s)?;
            for i in 0..s.t.len() {
                prop_assert!(outer_g[i] <= inner_g[i]);
                prop_assert!(outer_f[i] >= inner_f[i]);
            }
        }

        #[test]
        fn and_is_below_each_operand(a in formula(), b in formula(), s in trace()) {
            let both = signal_of(&parsed(&format!("({a}) and ({b})"))?, &s)?;
            let ra = signal_of(&parsed(&a)?, &s)?;
            let rb = signal_of(&parsed(&b)?, &s)?;
            for i in 0..s.t.len() {
                prop_assert!(both[i] <= ra[i] && both[i] <= rb[i]);
                prop_assert!(both[i] == ra[i] || both[i] == rb[i]);
            }
        }

        #[test]
        fn wedge_matches_naive(
            vals in pvec(-20i32..20, 0..60),
            steps in pvec((0usize..4, 0usize..4), 1..80),
            max in any::<bool>(),
        ) {
            let vals: Vec<Val> = vals
                .into_iter()
                .enumerate()
                .map(|(at, v)| Val { v: f64::from(v), at })
                .collect();
            let mut wedge = Wedge::new(max);
            let (mut lo, mut hi) = (0usize, 0usize);
            for (dlo, dhi) in steps {
                lo += dlo;
                hi = (hi + dhi).max(lo);
                let got = wedge.window(&vals, lo, hi);
                let end = hi.min(vals.len());
                let window = vals.get(lo.min(end)..end).unwrap_or(&[]);
                let want = window.iter().copied().reduce(|a, b| if max { vmax(a, b) } else { vmin(a, b) });
                prop_assert_eq!(got, want, "window [{}, {})", lo, hi);
            }
        }

        #[test]
        fn sliding_matches_naive_on_uniform_grid(
            vals in pvec(-1000.0f64..1000.0, 1..200),
            a in 0u32..50, w in 0u32..50,
            max in any::<bool>(),
        ) {
            let n = vals.len();
            let src = VecSource::uniform(n, 0.01).with("x", vals.clone());
            let iv = Interval { lo: f64::from(a) * 0.01, hi: Some(f64::from(a + w) * 0.01) };
            let op = if max { "eventually" } else { "always" };
            let f = parsed(&format!("{op}[{},{}] x > 0", iv.lo, iv.hi.unwrap_or(0.0)))?;
            let got = signal_of(&f, &src)?;
            for (i, &g) in got.iter().enumerate() {
                // exact index window on a uniform grid: j in [i + a, i + a + w]
                let lo = (i + a as usize).min(n);
                let hi = (i + (a + w) as usize + 1).min(n);
                let win = &vals[lo..hi];
                let want = if max {
                    win.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                } else {
                    win.iter().copied().fold(f64::INFINITY, f64::min)
                };
                prop_assert_eq!(g, want, "i = {}", i);
            }
        }
    }
}
