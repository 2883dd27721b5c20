//! Online monitoring: a formula's robustness at time 0 while the samples arrive, with bounds
//! on it before it is decided, so that a run can stop as soon as its samples cannot change
//! the answer.
//!
//! The semantics are exactly those of [`Formula::robustness`] (module [`super`]) on the trace
//! that ends after the number of samples given to [`Monitor::begin`]: every node's robustness
//! at sample `i` is emitted once it is *final*, i.e. every sample it depends on has arrived,
//! and it is then the offline value to the last bit (same window tolerance, same `min`/`max`
//! order, the same truncation of windows at the end of the trace).
//!
//! * An atom is final at its sample; `not`, `and`, `or`, `->` as soon as their operands are.
//! * `always[a,b] phi` / `eventually[a,b] phi` at `i` over the window
//!   `W(i) = { j : t_i + a <= t_j <= t_i + b }` is final once a sample after `t_i + b` has
//!   arrived (or the trace is complete) and `phi` is final on all of `W(i)`. The window's
//!   extremum is Lemire's monotone wedge over the child's emitted values (D. Lemire,
//!   "Streaming maximum-minimum filter using no more than three comparisons per element",
//!   2006), as Donzé, Ferrère and Maler use it for the efficient robust monitoring of STL
//!   ("Efficient robust monitoring for STL", CAV 2013): amortised `O(1)` per sample and node,
//!   whatever the window's length.
//! * Before the value at time 0 is final it lies in `[lo, hi]` (robust satisfaction
//!   intervals, after Deshmukh et al., "Robust online monitoring of signal temporal logic",
//!   FMSD 2017, with every sample not yet final unknown in `[-inf, +inf]`): a final value
//!   `v` gives `[v, v]`; `not` gives `[-hi, -lo]`; `and`/`or` the `min`/`max` of the bounds;
//!   `always[a,b] phi` at 0 is at most the running minimum `m` of the final values of `phi`
//!   on `W(0)`, so `[-inf, m]`; `eventually[a,b] phi` at 0 at least the running maximum `M`,
//!   `[M, +inf]`. The bounds are sound (the final value always lies within them) and exact
//!   for a window operator at the root over atoms (`always[0,20] speed_mph < 120` is known to
//!   be violated at the first sample above 120 mph); below a window operator the bound waits
//!   for the operand to be final (at most the operand's own horizon later).
//!
//! `until` is not monitored online ([`Monitor::new`] returns `None`); a non-finite sample makes
//! the monitor give up bounds (the offline evaluation then reports it).

use super::{CmpOp, Formula, Interval, Node, Operand, Wedge};

/// One side of an atom: a signal (its index in [`Monitor::signals`]) or a constant.
#[derive(Debug, Clone, Copy)]
enum Side {
    Signal(usize),
    Const(f64),
}

/// A node of the compiled formula (children before parents).
#[derive(Debug, Clone)]
enum Kind {
    Atom(Side, CmpOp, Side),
    Not(usize),
    And(Vec<usize>),
    Or(Vec<usize>),
    Implies(usize, usize),
    Window {
        iv: Interval,
        child: usize,
        /// `eventually` (else `always`).
        max: bool,
        wedge: Wedge,
        /// The window `[lo, hi)` of the next sample to emit.
        lo: usize,
        hi: usize,
        /// Running extremum of the child's final values in `W(0)`, and the next child sample
        /// to fold into it.
        first: f64,
        first_next: usize,
    },
}

#[derive(Debug, Clone)]
struct Slot {
    kind: Kind,
    /// Final robustness values at samples `0..out.len()`.
    out: Vec<f64>,
}

/// The online monitor of one formula (see the module docs).
#[derive(Debug, Clone)]
pub struct Monitor {
    nodes: Vec<Slot>,
    signals: Vec<String>,
    t: Vec<f64>,
    total: usize,
    tol: f64,
    finite: bool,
}

impl Monitor {
    /// The monitor of `formula` with the window tolerance `tol_s` (see
    /// [`Monitor::grid_tolerance`]); `None` for a formula with `until`.
    #[must_use]
    pub fn new(formula: &Formula, tol_s: f64) -> Option<Monitor> {
        let signals = formula.signals();
        let mut nodes = Vec::new();
        compile(&formula.root, &signals, &mut nodes)?;
        Some(Monitor {
            nodes,
            signals,
            t: Vec::new(),
            total: 0,
            tol: tol_s,
            finite: true,
        })
    }

    /// The window tolerance [`Formula::robustness`] uses on a trace from `start_s` to `end_s`
    /// whose shortest sample step is `min_step_s`.
    #[must_use]
    pub fn grid_tolerance(start_s: f64, end_s: f64, min_step_s: f64) -> f64 {
        1e-9 * min_step_s + 4.0 * f64::EPSILON * start_s.abs().max(end_s.abs())
    }

    /// The signals [`Monitor::push`] takes, in order.
    #[must_use]
    pub fn signals(&self) -> &[String] {
        &self.signals
    }

    /// Starts a trace that will have `samples` samples (memory for them is reserved here, so
    /// [`Monitor::push`] does not allocate).
    pub fn begin(&mut self, samples: usize) {
        self.t.clear();
        self.t.reserve_exact(samples);
        self.total = samples;
        self.finite = true;
        for s in &mut self.nodes {
            s.out.clear();
            s.out.reserve_exact(samples);
            if let Kind::Window {
                wedge,
                lo,
                hi,
                first,
                first_next,
                max,
                ..
            } = &mut s.kind
            {
                wedge.clear();
                *lo = 0;
                *hi = 0;
                *first = if *max {
                    f64::NEG_INFINITY
                } else {
                    f64::INFINITY
                };
                *first_next = 0;
            }
        }
    }

    /// The next sample: its time (increasing) and the values of [`Monitor::signals`]; the
    /// same as [`Monitor::record`] then [`Monitor::update`].
    pub fn push(&mut self, t: f64, values: &[f64]) {
        self.record(t, values);
        self.update();
    }

    /// Takes the next sample (its atoms' robustness) without updating the operators: a caller
    /// that checks the answer only every few samples calls [`Monitor::update`] then, which
    /// gives the same values at a fraction of the cost. Whether the trace is now complete.
    pub fn record(&mut self, t: f64, values: &[f64]) -> bool {
        if !t.is_finite() || values.iter().any(|v| !v.is_finite()) {
            self.finite = false;
        }
        self.t.push(t);
        let get = |s: &Side| match s {
            Side::Signal(i) => values[*i],
            Side::Const(c) => *c,
        };
        for slot in &mut self.nodes {
            if let Kind::Atom(l, op, r) = &slot.kind {
                slot.out.push(op.robustness(get(l), get(r)));
            }
        }
        self.t.len() >= self.total
    }

    /// Emits every operator value that the samples recorded so far make final.
    pub fn update(&mut self) {
        let complete = self.t.len() >= self.total;
        for k in 0..self.nodes.len() {
            let (done, rest) = self.nodes.split_at_mut(k);
            advance(&mut rest[0], done, &self.t, complete, self.tol);
        }
    }

    /// The robustness at time 0 once it is final (never after a non-finite sample).
    #[must_use]
    pub fn value(&self) -> Option<f64> {
        if !self.finite {
            return None;
        }
        self.root().out.first().copied()
    }

    /// Bounds `[lo, hi]` of the robustness at time 0 from the samples so far (`[v, v]` once
    /// final; `[-inf, inf]` after a non-finite sample).
    #[must_use]
    pub fn bounds(&self) -> (f64, f64) {
        if !self.finite {
            return (f64::NEG_INFINITY, f64::INFINITY);
        }
        self.bound0(self.nodes.len() - 1)
    }

    /// The samples so far decide that the robustness at time 0 is negative.
    #[must_use]
    pub fn violated(&self) -> bool {
        self.bounds().1 < 0.0
    }

    fn root(&self) -> &Slot {
        &self.nodes[self.nodes.len() - 1]
    }

    fn bound0(&self, k: usize) -> (f64, f64) {
        let s = &self.nodes[k];
        if let Some(&v) = s.out.first() {
            return (v, v);
        }
        match &s.kind {
            Kind::Atom(..) => (f64::NEG_INFINITY, f64::INFINITY),
            Kind::Not(c) => {
                let (l, h) = self.bound0(*c);
                (-h, -l)
            }
            Kind::And(cs) | Kind::Or(cs) => {
                let and = matches!(s.kind, Kind::And(_));
                let mut acc: Option<(f64, f64)> = None;
                for &c in cs {
                    let (l, h) = self.bound0(c);
                    acc = Some(match acc {
                        None => (l, h),
                        Some((al, ah)) if and => (al.min(l), ah.min(h)),
                        Some((al, ah)) => (al.max(l), ah.max(h)),
                    });
                }
                acc.unwrap_or((f64::NEG_INFINITY, f64::INFINITY))
            }
            Kind::Implies(l, r) => {
                let (ll, lh) = self.bound0(*l);
                let (rl, rh) = self.bound0(*r);
                ((-lh).max(rl), (-ll).max(rh))
            }
            Kind::Window { max, first, .. } => {
                if *max {
                    (*first, f64::INFINITY)
                } else {
                    (f64::NEG_INFINITY, *first)
                }
            }
        }
    }
}

/// Compiles `node` into `nodes` (children first); the index of its slot, `None` for `until`.
fn compile(node: &Node, signals: &[String], nodes: &mut Vec<Slot>) -> Option<usize> {
    let side = |o: &Operand| match o {
        Operand::Const(c) => Side::Const(*c),
        Operand::Signal(s) => Side::Signal(signals.iter().position(|n| n == s).unwrap_or(0)),
    };
    let kind = match node {
        Node::Cmp(a) => Kind::Atom(side(&a.lhs), a.op, side(&a.rhs)),
        Node::Not(c) => Kind::Not(compile(c, signals, nodes)?),
        Node::And(cs) | Node::Or(cs) => {
            let mut ks = Vec::with_capacity(cs.len());
            for c in cs {
                ks.push(compile(c, signals, nodes)?);
            }
            if matches!(node, Node::And(_)) {
                Kind::And(ks)
            } else {
                Kind::Or(ks)
            }
        }
        Node::Implies(l, r) => {
            let l = compile(l, signals, nodes)?;
            Kind::Implies(l, compile(r, signals, nodes)?)
        }
        Node::Always(iv, c) | Node::Eventually(iv, c) => {
            let max = matches!(node, Node::Eventually(..));
            Kind::Window {
                iv: *iv,
                child: compile(c, signals, nodes)?,
                max,
                wedge: Wedge::new(max),
                lo: 0,
                hi: 0,
                first: if max {
                    f64::NEG_INFINITY
                } else {
                    f64::INFINITY
                },
                first_next: 0,
            }
        }
        Node::Until(..) => return None,
    };
    nodes.push(Slot {
        kind,
        out: Vec::new(),
    });
    Some(nodes.len() - 1)
}

/// Minimum, ties to `a` (as the offline evaluation's).
fn vmin(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// Maximum, ties to `a`.
fn vmax(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// Emits the `and` / `or` (`op`: `vmin` / `vmax`) of the children `cs` wherever all are final,
/// folded left to right.
fn combine(out: &mut Vec<f64>, cs: &[usize], done: &[Slot], op: fn(f64, f64) -> f64) {
    let ready = cs.iter().map(|&c| done[c].out.len()).min().unwrap_or(0);
    while out.len() < ready {
        let i = out.len();
        let mut acc = done[cs[0]].out[i];
        for &c in &cs[1..] {
            acc = op(acc, done[c].out[i]);
        }
        out.push(acc);
    }
}

/// Emits every value of `slot` that has become final.
fn advance(slot: &mut Slot, done: &[Slot], t: &[f64], complete: bool, tol: f64) {
    let out = &mut slot.out;
    match &mut slot.kind {
        // Emitted by `Monitor::record`.
        Kind::Atom(..) => {}
        Kind::Not(c) => {
            let c = &done[*c].out;
            while out.len() < c.len() {
                out.push(-c[out.len()]);
            }
        }
        Kind::And(cs) => combine(out, cs, done, vmin),
        Kind::Or(cs) => combine(out, cs, done, vmax),
        Kind::Implies(l, r) => {
            let (l, r) = (&done[*l].out, &done[*r].out);
            while out.len() < l.len().min(r.len()) {
                let i = out.len();
                out.push(vmax(-l[i], r[i]));
            }
        }
        Kind::Window {
            iv,
            child,
            max,
            wedge,
            lo,
            hi,
            first,
            first_next,
        } => {
            let c = &done[*child].out;
            // The running extremum over W(0), for the bound before the value is final.
            if let Some(&t0) = t.first() {
                while *first_next < c.len() {
                    let tj = t[*first_next];
                    if iv.hi.is_some_and(|b| tj > t0 + b + tol) {
                        break;
                    }
                    if tj >= t0 + iv.lo - tol {
                        let v = c[*first_next];
                        *first = if *max {
                            vmax(*first, v)
                        } else {
                            vmin(*first, v)
                        };
                    }
                    *first_next += 1;
                }
            }
            let empty = if *max {
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            };
            while out.len() < t.len() {
                let i = out.len();
                let ti = t[i];
                let lo_t = ti + iv.lo - tol;
                let mut l = (*lo).max(i);
                while l < t.len() && t[l] < lo_t {
                    l += 1;
                }
                // Progress is kept for this `i` while it waits (so no sample is scanned twice).
                *lo = l;
                if l == t.len() && !complete {
                    break;
                }
                let h = match iv.hi {
                    None => {
                        if !complete {
                            break;
                        }
                        t.len()
                    }
                    Some(b) => {
                        let hi_t = ti + b + tol;
                        let mut h = (*hi).max(l);
                        while h < t.len() && t[h] <= hi_t {
                            h += 1;
                        }
                        *hi = h;
                        if h == t.len() && !complete {
                            break;
                        }
                        h
                    }
                };
                if c.len() < h {
                    break;
                }
                out.push(wedge.window(c, l, h).unwrap_or(empty));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{tol_for, SignalSource};
    use super::*;
    use proptest::prelude::*;

    struct Trace {
        t: Vec<f64>,
        x: Vec<f64>,
        y: Vec<f64>,
    }

    impl SignalSource for Trace {
        fn time_s(&self) -> &[f64] {
            &self.t
        }
        fn signal(&self, name: &str) -> Option<&[f64]> {
            match name {
                "x" => Some(&self.x),
                "y" => Some(&self.y),
                _ => None,
            }
        }
        fn signal_names(&self) -> Vec<String> {
            vec!["x".into(), "y".into()]
        }
    }

    /// Streams `tr` through a monitor of `f`: the final value, and whether every bound on the
    /// way contained it.
    fn stream(f: &Formula, tr: &Trace) -> (f64, bool, Option<usize>) {
        let mut m = Monitor::new(f, tol_for(&tr.t)).unwrap();
        m.begin(tr.t.len());
        // The same trace recorded and updated only every 7 samples gives the same value.
        let mut batched = m.clone();
        for k in 0..tr.t.len() {
            let vals: Vec<f64> = m
                .signals()
                .iter()
                .map(|s| tr.signal(s).unwrap()[k])
                .collect();
            if batched.record(tr.t[k], &vals) || k % 7 == 6 {
                batched.update();
            }
        }
        let mut sound = true;
        let mut decided_at = None;
        let mut bounds = Vec::new();
        for k in 0..tr.t.len() {
            let vals: Vec<f64> = m
                .signals()
                .iter()
                .map(|s| tr.signal(s).unwrap()[k])
                .collect();
            m.push(tr.t[k], &vals);
            bounds.push(m.bounds());
            if decided_at.is_none() && m.value().is_some() {
                decided_at = Some(k);
            }
        }
        let v = m.value().expect("final at the end");
        assert_eq!(batched.value().map(f64::to_bits), Some(v.to_bits()));
        for (l, h) in bounds {
            sound &= l <= v && v <= h;
        }
        (v, sound, decided_at)
    }

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a == b && a.is_infinite())
    }

    #[test]
    fn a_violation_at_the_root_is_known_at_its_sample() {
        let f = Formula::parse("always[0,2] x < 1").unwrap();
        let t: Vec<f64> = (0..40).map(|k| k as f64 * 0.1).collect();
        let x: Vec<f64> = t
            .iter()
            .map(|&t| if t > 0.95 { 3.0 } else { 0.0 })
            .collect();
        let tr = Trace { y: x.clone(), t, x };
        let mut m = Monitor::new(&f, tol_for(&tr.t)).unwrap();
        m.begin(tr.t.len());
        let mut first = None;
        for k in 0..tr.t.len() {
            m.push(tr.t[k], &[tr.x[k]]);
            if first.is_none() && m.violated() {
                first = Some(k);
            }
            // Final one sample after the window's end (t = 2.1 s).
            assert_eq!(m.value().is_some(), k >= 21, "{k}");
        }
        assert_eq!(first, Some(10));
        assert_eq!(m.value(), Some(-2.0));
        assert_eq!(m.value(), Some(f.robustness(&tr).unwrap().value));
    }

    #[test]
    fn until_is_not_monitored_online() {
        let f = Formula::parse("x < 1 until[0,2] y > 0").unwrap();
        assert!(Monitor::new(&f, 1e-9).is_none());
    }

    /// A random formula over `x` and `y` without `until`, as text.
    fn formula() -> impl Strategy<Value = String> {
        let atom = (
            prop_oneof![Just("x"), Just("y")],
            prop_oneof![
                Just("<"),
                Just("<="),
                Just(">"),
                Just(">="),
                Just("=="),
                Just("!=")
            ],
            prop_oneof![
                (-2i32..3).prop_map(|c| c.to_string()),
                Just("y".to_string())
            ],
        )
            .prop_map(|(l, op, r)| format!("{l} {op} {r}"));
        let interval = (0u32..12, 0u32..15, any::<bool>()).prop_map(|(a, w, inf)| {
            let a = a as f64 * 0.1;
            if inf {
                format!("[{a},inf]")
            } else {
                format!("[{a},{}]", a + w as f64 * 0.1)
            }
        });
        atom.prop_recursive(4, 24, 3, move |inner| {
            prop_oneof![
                inner.clone().prop_map(|f| format!("not ({f})")),
                (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) and ({b})")),
                (inner.clone(), inner.clone(), inner.clone())
                    .prop_map(|(a, b, c)| format!("({a}) or ({b}) or ({c})")),
                (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) -> ({b})")),
                (interval.clone(), inner.clone()).prop_map(|(i, f)| format!("always{i} ({f})")),
                (interval.clone(), inner.clone()).prop_map(|(i, f)| format!("eventually{i} ({f})")),
            ]
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(600))]

        /// On random formulas and random traces (uniform 0.1 s grids, and jittered ones), the
        /// monitor's final value is the offline robustness to the last bit, and every bound on
        /// the way contains it.
        #[test]
        fn online_equals_offline(
            text in formula(),
            xs in proptest::collection::vec(-3.0f64..3.0, 1..60),
            ys in proptest::collection::vec(-3.0f64..3.0, 60),
            jitter in proptest::collection::vec(0.0f64..0.09, 60),
            uniform in any::<bool>(),
        ) {
            let f = Formula::parse(&text).unwrap();
            let n = xs.len();
            let mut t = Vec::with_capacity(n);
            let mut acc = 0.0;
            for (k, j) in jitter.iter().take(n).enumerate() {
                t.push(if uniform { k as f64 * 0.1 } else { acc });
                acc += 0.01 + j;
            }
            let tr = Trace { t, x: xs, y: ys[..n].to_vec() };
            let offline = f.robustness(&tr).unwrap().value;
            let (online, sound, _) = stream(&f, &tr);
            prop_assert!(same(online, offline), "{text}: online {online} offline {offline}");
            prop_assert!(sound, "{text}: a bound excluded the final value");
        }
    }
}
