//! One- and two-dimensional lookup tables with linear interpolation.
//!
//! For breakpoints `x_0 < x_1 < ... < x_{n-1}` and values `y_i`, a lookup at `u` finds the segment
//! `i` with `x_i <= u <= x_{i+1}` and returns
//!
//! ```text
//! lambda = (u - x_i) / (x_{i+1} - x_i)
//! y(u)   = y_i + lambda * (y_{i+1} - y_i)
//! ```
//!
//! (the same arithmetic as Simulink's lookup blocks, so the benchmark reproduces to the last bits
//! the arithmetic allows). Outside the breakpoints the [`Extrapolation`] policy decides: `linear`
//! continues the end segment's line (the benchmark's choice), `clamp` holds the end value.
//!
//! A two-dimensional table interpolates bilinearly: first along the column breakpoints in the two
//! bracketing rows, then between the rows.
//!
//! Lookups in the simulation's inner loop pass a segment *hint* (`&mut usize`) kept in the
//! simulation's state: successive lookups are close to each other, so the segment is usually the
//! same or a neighbour and is found without a binary search. Tables themselves are immutable and
//! `Sync`, so one parameter set can be shared by many simulations on many threads.

use serde::{Deserialize, Serialize};

/// What a lookup returns outside the breakpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Extrapolation {
    /// Continue the first/last segment's straight line.
    #[default]
    Linear,
    /// Hold the first/last value.
    Clamp,
}

/// Why a table was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// Fewer than two breakpoints.
    #[error("needs at least 2 breakpoints, got {0}")]
    TooFewBreakpoints(usize),
    /// Breakpoints not strictly increasing.
    #[error("breakpoints must be strictly increasing, but entry {index} ({value}) is not greater than the one before ({previous})")]
    NotIncreasing {
        /// Index of the offending breakpoint.
        index: usize,
        /// Its value.
        value: f64,
        /// The breakpoint before it.
        previous: f64,
    },
    /// Values do not match the breakpoints in number.
    #[error("{what} has {got} entries but the breakpoints need {expected}")]
    DimensionMismatch {
        /// Which part of the table.
        what: &'static str,
        /// Number found.
        got: usize,
        /// Number expected.
        expected: usize,
    },
    /// A NaN or infinite entry.
    #[error("{what}[{index}] is {value}, but every entry must be a finite number")]
    NotFinite {
        /// Which part of the table.
        what: &'static str,
        /// Flat index of the offending entry.
        index: usize,
        /// The value.
        value: f64,
    },
}

fn check_breakpoints(x: &[f64], what: &'static str) -> Result<(), TableError> {
    if x.len() < 2 {
        return Err(TableError::TooFewBreakpoints(x.len()));
    }
    check_finite(x, what)?;
    for i in 1..x.len() {
        if x[i] <= x[i - 1] {
            return Err(TableError::NotIncreasing {
                index: i,
                value: x[i],
                previous: x[i - 1],
            });
        }
    }
    Ok(())
}

fn check_finite(v: &[f64], what: &'static str) -> Result<(), TableError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(TableError::NotFinite {
            what,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Segment index `i` in `0..=n-2` for `u`: `x[i] <= u < x[i+1]` inside the range, the end
/// segments outside it. `hint` is tried first and then updated.
#[inline(always)]
fn segment(x: &[f64], u: f64, hint: &mut usize) -> usize {
    let last = x.len() - 2;
    let h = (*hint).min(last);
    // Fast paths: same segment, or one of its neighbours.
    if u >= x[h] && u < x[h + 1] {
        return h;
    }
    let i = if h < last && u >= x[h + 1] && (h + 1 == last || u < x[h + 2]) {
        h + 1
    } else if h > 0 && u < x[h] && u >= x[h - 1] {
        h - 1
    } else if u < x[1] {
        0
    } else if u >= x[last] {
        last
    } else {
        // Binary search: first breakpoint greater than u, minus one.
        x.partition_point(|&b| b <= u).saturating_sub(1).min(last)
    };
    *hint = i;
    i
}

/// One segment of an axis: `[x0, x1)` and `1 / (x1 - x0)` (lookups multiply instead of
/// dividing), kept together so that a hinted lookup reads one record.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    x0: f64,
    x1: f64,
    inv_dx: f64,
}

fn spans(x: &[f64]) -> Vec<Span> {
    x.windows(2)
        .map(|w| Span {
            x0: w[0],
            x1: w[1],
            inv_dx: 1.0 / (w[1] - w[0]),
        })
        .collect()
}

/// [`segment`], with the hinted segment tried first from its record.
#[inline(always)]
fn locate(spans: &[Span], x: &[f64], u: f64, hint: &mut usize) -> usize {
    let h = *hint;
    if let Some(s) = spans.get(h) {
        if u >= s.x0 && u < s.x1 {
            return h;
        }
    }
    segment(x, u, hint)
}

#[inline(always)]
fn interp(x0: f64, inv_dx: f64, y0: f64, y1: f64, u: f64) -> f64 {
    let lambda = (u - x0) * inv_dx;
    y0 + lambda * (y1 - y0)
}

/// `u` limited to the breakpoint range when the policy clamps.
#[inline]
fn apply_policy(x: &[f64], u: f64, policy: Extrapolation) -> f64 {
    match policy {
        Extrapolation::Linear => u,
        Extrapolation::Clamp => u.clamp(x[0], x[x.len() - 1]),
    }
}

/// A 1-D lookup table `y(x)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Table1dSpec", into = "Table1dSpec")]
pub struct Table1d {
    x: Vec<f64>,
    y: Vec<f64>,
    extrapolation: Extrapolation,
    spans: Vec<Span>,
    /// `(y[i], y[i+1])` of every segment.
    pairs: Vec<[f64; 2]>,
}

/// The serialised form of a [`Table1d`]: breakpoints, values and policy.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table1dSpec {
    /// Breakpoints, strictly increasing.
    pub x: Vec<f64>,
    /// Values, one per breakpoint.
    pub y: Vec<f64>,
    /// Behaviour outside the breakpoints.
    #[serde(default)]
    pub extrapolation: Extrapolation,
}

impl TryFrom<Table1dSpec> for Table1d {
    type Error = TableError;
    fn try_from(s: Table1dSpec) -> Result<Self, TableError> {
        Table1d::new(s.x, s.y, s.extrapolation)
    }
}

impl From<Table1d> for Table1dSpec {
    fn from(t: Table1d) -> Self {
        Table1dSpec {
            x: t.x,
            y: t.y,
            extrapolation: t.extrapolation,
        }
    }
}

impl Table1d {
    /// A validated table: at least two strictly increasing finite breakpoints, one finite value each.
    pub fn new(x: Vec<f64>, y: Vec<f64>, extrapolation: Extrapolation) -> Result<Self, TableError> {
        check_breakpoints(&x, "breakpoints")?;
        if y.len() != x.len() {
            return Err(TableError::DimensionMismatch {
                what: "values",
                got: y.len(),
                expected: x.len(),
            });
        }
        check_finite(&y, "values")?;
        Ok(Table1d {
            spans: spans(&x),
            pairs: y.windows(2).map(|w| [w[0], w[1]]).collect(),
            x,
            y,
            extrapolation,
        })
    }

    /// Breakpoints.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Values.
    pub fn y(&self) -> &[f64] {
        &self.y
    }

    /// Extrapolation policy.
    pub fn extrapolation(&self) -> Extrapolation {
        self.extrapolation
    }

    /// Lookup with a segment hint (see the module docs).
    #[inline(always)]
    pub fn eval_hint(&self, u: f64, hint: &mut usize) -> f64 {
        let u = apply_policy(&self.x, u, self.extrapolation);
        let i = locate(&self.spans, &self.x, u, hint);
        let (s, [y0, y1]) = (&self.spans[i], self.pairs[i]);
        interp(s.x0, s.inv_dx, y0, y1, u)
    }

    /// Whether `other` has the same breakpoints and policy, so that its lookups find the
    /// same segments ([`Table1d::eval_pair_hint`]).
    pub fn same_axis(&self, other: &Table1d) -> bool {
        self.x == other.x && self.extrapolation == other.extrapolation
    }

    /// `(self(u), other(u))` with one segment lookup for both, bit for bit the two
    /// [`Table1d::eval_hint`]s; `other` must have the same axis ([`Table1d::same_axis`]).
    #[inline(always)]
    pub fn eval_pair_hint(&self, other: &Table1d, u: f64, hint: &mut usize) -> (f64, f64) {
        debug_assert!(self.same_axis(other));
        let u = apply_policy(&self.x, u, self.extrapolation);
        let i = locate(&self.spans, &self.x, u, hint);
        let (s, [a0, a1], [b0, b1]) = (&self.spans[i], self.pairs[i], other.pairs[i]);
        (
            interp(s.x0, s.inv_dx, a0, a1, u),
            interp(s.x0, s.inv_dx, b0, b1, u),
        )
    }

    /// Whether `other`'s breakpoints begin with all of `self`'s (or are the same) and the two
    /// have the same policy: below `self`'s last breakpoint both find the same segment
    /// ([`Table1d::eval_prefix_pair_hint`]).
    pub fn axis_prefix_of(&self, other: &Table1d) -> bool {
        other.x.starts_with(&self.x) && self.extrapolation == other.extrapolation
    }

    /// `(self(u), other(u))` with one segment lookup for both, bit for bit the two
    /// [`Table1d::eval_hint`]s, for `u` below `self`'s last breakpoint and an `other` whose
    /// axis `self`'s begins ([`Table1d::axis_prefix_of`]): the policy of either maps such a `u`
    /// to the same value, and the segment found in `self` is the same segment of `other`.
    #[inline(always)]
    pub fn eval_prefix_pair_hint(&self, other: &Table1d, u: f64, hint: &mut usize) -> (f64, f64) {
        debug_assert!(self.axis_prefix_of(other) && u < self.x[self.x.len() - 1]);
        let u = apply_policy(&self.x, u, self.extrapolation);
        let i = locate(&self.spans, &self.x, u, hint);
        let (s, [a0, a1], [b0, b1]) = (&self.spans[i], self.pairs[i], other.pairs[i]);
        (
            interp(s.x0, s.inv_dx, a0, a1, u),
            interp(s.x0, s.inv_dx, b0, b1, u),
        )
    }

    /// Lookup without a hint.
    pub fn eval(&self, u: f64) -> f64 {
        let mut h = 0;
        self.eval_hint(u, &mut h)
    }

    /// The same table with every value mapped by `f` (unit conversions of presets).
    pub fn map_values(&self, f: impl Fn(f64) -> f64) -> Result<Self, TableError> {
        Table1d::new(
            self.x.clone(),
            self.y.iter().map(|&v| f(v)).collect(),
            self.extrapolation,
        )
    }
}

/// A 2-D lookup table `z(r, c)`: rows at breakpoints `r`, columns at breakpoints `c`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Table2dSpec", into = "Table2dSpec")]
pub struct Table2d {
    rows: Vec<f64>,
    cols: Vec<f64>,
    /// Row-major, `rows.len() * cols.len()` values.
    z: Vec<f64>,
    extrapolation: Extrapolation,
    row_spans: Vec<Span>,
    col_spans: Vec<Span>,
    /// `[z(i, j), z(i, j+1), z(i+1, j), z(i+1, j+1)]` of every cell, row-major.
    cells: Vec<[f64; 4]>,
}

/// The serialised form of a [`Table2d`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table2dSpec {
    /// Row breakpoints, strictly increasing.
    pub rows: Vec<f64>,
    /// Column breakpoints, strictly increasing.
    pub cols: Vec<f64>,
    /// One row of values per row breakpoint, each with one value per column breakpoint.
    pub values: Vec<Vec<f64>>,
    /// Behaviour outside the breakpoints (both axes).
    #[serde(default)]
    pub extrapolation: Extrapolation,
}

impl TryFrom<Table2dSpec> for Table2d {
    type Error = TableError;
    fn try_from(s: Table2dSpec) -> Result<Self, TableError> {
        Table2d::new(s.rows, s.cols, s.values, s.extrapolation)
    }
}

impl From<Table2d> for Table2dSpec {
    fn from(t: Table2d) -> Self {
        let values = t.z.chunks(t.cols.len()).map(|c| c.to_vec()).collect();
        Table2dSpec {
            rows: t.rows,
            cols: t.cols,
            values,
            extrapolation: t.extrapolation,
        }
    }
}

/// Segment hints for a [`Table2d`] lookup.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Hint2d {
    /// Row segment.
    pub row: usize,
    /// Column segment.
    pub col: usize,
}

impl Table2d {
    /// A validated table; `values[i][j]` belongs to `rows[i]`, `cols[j]`.
    pub fn new(
        rows: Vec<f64>,
        cols: Vec<f64>,
        values: Vec<Vec<f64>>,
        extrapolation: Extrapolation,
    ) -> Result<Self, TableError> {
        check_breakpoints(&rows, "row breakpoints")?;
        check_breakpoints(&cols, "column breakpoints")?;
        if values.len() != rows.len() {
            return Err(TableError::DimensionMismatch {
                what: "values (rows)",
                got: values.len(),
                expected: rows.len(),
            });
        }
        for r in &values {
            if r.len() != cols.len() {
                return Err(TableError::DimensionMismatch {
                    what: "values (columns in a row)",
                    got: r.len(),
                    expected: cols.len(),
                });
            }
        }
        let z: Vec<f64> = values.into_iter().flatten().collect();
        check_finite(&z, "values")?;
        Ok(Table2d::build(rows, cols, z, extrapolation))
    }

    /// The table over checked breakpoints and values, with its lookup records.
    fn build(rows: Vec<f64>, cols: Vec<f64>, z: Vec<f64>, extrapolation: Extrapolation) -> Self {
        let n = cols.len();
        let cells = (0..rows.len() - 1)
            .flat_map(|i| (0..n - 1).map(move |j| (i, j)))
            .map(|(i, j)| {
                [
                    z[i * n + j],
                    z[i * n + j + 1],
                    z[(i + 1) * n + j],
                    z[(i + 1) * n + j + 1],
                ]
            })
            .collect();
        Table2d {
            row_spans: spans(&rows),
            col_spans: spans(&cols),
            cells,
            rows,
            cols,
            z,
            extrapolation,
        }
    }

    /// Row breakpoints.
    pub fn rows(&self) -> &[f64] {
        &self.rows
    }

    /// Column breakpoints.
    pub fn cols(&self) -> &[f64] {
        &self.cols
    }

    /// Value at row `i`, column `j`.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.z[i * self.cols.len() + j]
    }

    /// Extrapolation policy.
    pub fn extrapolation(&self) -> Extrapolation {
        self.extrapolation
    }

    /// Bilinear lookup with segment hints.
    #[inline(always)]
    pub fn eval_hint(&self, r: f64, c: f64, hint: &mut Hint2d) -> f64 {
        let r = apply_policy(&self.rows, r, self.extrapolation);
        let c = apply_policy(&self.cols, c, self.extrapolation);
        let i = locate(&self.row_spans, &self.rows, r, &mut hint.row);
        let j = locate(&self.col_spans, &self.cols, c, &mut hint.col);
        let (ri, cj) = (&self.row_spans[i], &self.col_spans[j]);
        let z = &self.cells[i * self.col_spans.len() + j];
        let lo = interp(cj.x0, cj.inv_dx, z[0], z[1], c);
        let hi = interp(cj.x0, cj.inv_dx, z[2], z[3], c);
        interp(ri.x0, ri.inv_dx, lo, hi, r)
    }

    /// Lookup without hints.
    pub fn eval(&self, r: f64, c: f64) -> f64 {
        let mut h = Hint2d::default();
        self.eval_hint(r, c, &mut h)
    }

    /// The same table with every value mapped by `f`.
    pub fn map_values(&self, f: impl Fn(f64) -> f64) -> Self {
        Table2d::build(
            self.rows.clone(),
            self.cols.clone(),
            self.z.iter().map(|&v| f(v)).collect(),
            self.extrapolation,
        )
    }

    /// The same table with the column breakpoints mapped by `f` (must stay increasing).
    pub fn map_cols(&self, f: impl Fn(f64) -> f64) -> Result<Self, TableError> {
        let cols: Vec<f64> = self.cols.iter().map(|&v| f(v)).collect();
        check_breakpoints(&cols, "column breakpoints")?;
        Ok(Table2d::build(
            self.rows.clone(),
            cols,
            self.z.clone(),
            self.extrapolation,
        ))
    }
}

/// How a lookup finds its segment on one axis when the hinted one does not hold the point: on
/// evenly spaced breakpoints (to 1e-9 of the spacing) by arithmetic, `i = floor((u - x_0) /
/// h)` corrected by one segment where the rounding put it next door, else by [`segment`]'s
/// search. Either way the segment of [`segment`], so the lookups are bit for bit those of
/// `eval_hint`; the arithmetic takes no branch that depends on how far the point jumped.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Spacing {
    x0: f64,
    /// `1 / h`, or 0 when the breakpoints are not evenly spaced.
    inv_h: f64,
}

impl Spacing {
    fn of(x: &[f64]) -> Self {
        let n = x.len();
        let h = (x[n - 1] - x[0]) / (n - 1) as f64;
        let even = x
            .iter()
            .enumerate()
            .all(|(i, &b)| (b - (x[0] + i as f64 * h)).abs() <= 1e-9 * h);
        Spacing {
            x0: x[0],
            inv_h: if even && h > 0.0 { 1.0 / h } else { 0.0 },
        }
    }

    /// The hinted segment when it holds `u`, else the arithmetic (or [`segment`]).
    #[inline(always)]
    fn locate(&self, spans: &[Span], x: &[f64], u: f64, hint: &mut usize) -> usize {
        let h = *hint;
        if let Some(s) = spans.get(h) {
            if u >= s.x0 && u < s.x1 {
                return h;
            }
        }
        if self.inv_h == 0.0 {
            return segment(x, u, hint);
        }
        let last = x.len() - 2;
        let t = (u - self.x0) * self.inv_h;
        // `as` saturates (and takes NaN to 0, where `segment` puts it too).
        let i = if t > 0.0 { (t as usize).min(last) } else { 0 };
        let i = if i > 0 && u < x[i] {
            i - 1
        } else if i < last && u >= x[i + 1] {
            i + 1
        } else {
            i
        };
        *hint = i;
        i
    }
}

/// A [`Table1d`] whose lookups find the segment by arithmetic where the breakpoints are
/// evenly spaced (the rule of `Spacing`): the same values as [`Table1d::eval_hint`], bit for bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Spaced1d {
    table: Table1d,
    x: Spacing,
}

impl Spaced1d {
    /// `t` with its axis' spacing.
    pub fn new(t: &Table1d) -> Self {
        Spaced1d {
            x: Spacing::of(&t.x),
            table: t.clone(),
        }
    }

    /// The table.
    pub fn table(&self) -> &Table1d {
        &self.table
    }

    /// [`Table1d::eval_hint`]; the hint serves an unevenly spaced axis only.
    #[inline(always)]
    pub fn eval_hint(&self, u: f64, hint: &mut usize) -> f64 {
        let t = &self.table;
        let u = apply_policy(&t.x, u, t.extrapolation);
        let i = self.x.locate(&t.spans, &t.x, u, hint);
        let (s, [y0, y1]) = (&t.spans[i], t.pairs[i]);
        interp(s.x0, s.inv_dx, y0, y1, u)
    }
}

/// A [`Table2d`] whose lookups find the segments by arithmetic where the breakpoints are
/// evenly spaced (the rule of `Spacing`): the same values as [`Table2d::eval_hint`], bit for bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Spaced2d {
    table: Table2d,
    rows: Spacing,
    cols: Spacing,
}

impl Spaced2d {
    /// `t` with its axes' spacings.
    pub fn new(t: &Table2d) -> Self {
        Spaced2d {
            rows: Spacing::of(&t.rows),
            cols: Spacing::of(&t.cols),
            table: t.clone(),
        }
    }

    /// The table.
    pub fn table(&self) -> &Table2d {
        &self.table
    }

    /// [`Table2d::eval_hint`]; the hints serve unevenly spaced axes only.
    #[inline(always)]
    pub fn eval_hint(&self, r: f64, c: f64, hint: &mut Hint2d) -> f64 {
        let t = &self.table;
        let r = apply_policy(&t.rows, r, t.extrapolation);
        let c = apply_policy(&t.cols, c, t.extrapolation);
        let i = self.rows.locate(&t.row_spans, &t.rows, r, &mut hint.row);
        let j = self.cols.locate(&t.col_spans, &t.cols, c, &mut hint.col);
        let (ri, cj) = (&t.row_spans[i], &t.col_spans[j]);
        let z = &t.cells[i * t.col_spans.len() + j];
        let lo = interp(cj.x0, cj.inv_dx, z[0], z[1], c);
        let hi = interp(cj.x0, cj.inv_dx, z[2], z[3], c);
        interp(ri.x0, ri.inv_dx, lo, hi, r)
    }
}

/// Where a [`RowInverse`] lookup found the value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RowHit {
    /// At or below the first row's value: `z <= z(r_0, c)`.
    Below,
    /// Above the last row's value.
    Above,
    /// Between two rows: the row coordinate `r` where `z(r, c) = z`.
    Inside(f64),
}

/// A [`Table2d`] read backwards along its rows: at a column coordinate `c`, the row coordinate
/// `r` where the table, interpolated along the columns, reaches a value `z`:
///
/// ```text
/// lambda = (c - c_j) / (c_j+1 - c_j)                    column segment j holding c
/// z_i    = z(i, j) + lambda (z(i, j+1) - z(i, j))       every row i at c
/// i      = the first row with z <= z_i (scanning up from row 0)
/// r      = r_i-1 + (z - z_i-1) / (z_i - z_i-1) (r_i - r_i-1)   (r_i when z_i = z_i-1)
/// ```
///
/// The values of each column segment are stored row after row so that the scan reads one
/// contiguous run, and the column segment is kept in a hint. (The engine's throttle for a
/// torque: [`crate::simulation::invert_throttle`], the driver, the quasi-static model.)
#[derive(Debug, Clone, PartialEq)]
pub struct RowInverse {
    rows: Vec<f64>,
    cols: Vec<f64>,
    extrapolation: Extrapolation,
    /// `pairs[j * rows + i] = (z(i, j), z(i, j+1))`.
    pairs: Vec<[f64; 2]>,
}

impl RowInverse {
    /// The inverse of `t` along its rows.
    pub fn new(t: &Table2d) -> Self {
        let (nr, nc) = (t.rows.len(), t.cols.len());
        let pairs = (0..nc - 1)
            .flat_map(|j| (0..nr).map(move |i| (i, j)))
            .map(|(i, j)| [t.at(i, j), t.at(i, j + 1)])
            .collect();
        RowInverse {
            rows: t.rows.clone(),
            cols: t.cols.clone(),
            extrapolation: t.extrapolation,
            pairs,
        }
    }

    /// The row coordinate at column `c` where the table reaches `z` (type docs); `col_hint`
    /// remembers the column segment (any value is valid).
    #[inline(always)]
    pub fn solve(&self, c: f64, z: f64, col_hint: &mut usize) -> RowHit {
        let cols = &self.cols[..];
        let last = cols.len() - 2;
        let c = apply_policy(cols, c, self.extrapolation);
        let mut j = (*col_hint).min(last);
        if !(c >= cols[j] && c < cols[j + 1]) {
            j = cols
                .partition_point(|&b| b <= c)
                .saturating_sub(1)
                .min(last);
            *col_hint = j;
        }
        let lam = (c - cols[j]) / (cols[j + 1] - cols[j]);
        let nr = self.rows.len();
        let column = &self.pairs[j * nr..(j + 1) * nr];
        let at = |[a, b]: [f64; 2]| a + lam * (b - a);
        let mut prev = (self.rows[0], at(column[0]));
        if z <= prev.1 {
            return RowHit::Below;
        }
        for (&u, &p) in self.rows[1..].iter().zip(&column[1..]) {
            let tq = at(p);
            if z <= tq {
                let f = if tq > prev.1 {
                    (z - prev.1) / (tq - prev.1)
                } else {
                    1.0
                };
                return RowHit::Inside(prev.0 + f * (u - prev.0));
            }
            prev = (u, tq);
        }
        RowHit::Above
    }

    /// First row breakpoint.
    pub fn first_row(&self) -> f64 {
        self.rows[0]
    }

    /// Last row breakpoint.
    pub fn last_row(&self) -> f64 {
        self.rows[self.rows.len() - 1]
    }
}

/// Checks for tables that arrive with named axes (vehicle files): errors read
/// `name[i] = value: rule`.
pub mod named {
    use super::Extrapolation;
    use super::{Table1d, Table2d};

    /// Strictly increasing finite breakpoints, at least two.
    pub fn check_axis(name: &str, x: &[f64]) -> Result<(), String> {
        if x.len() < 2 {
            return Err(format!("{name} = {x:?}: needs at least 2 breakpoints"));
        }
        check_values(name, x)?;
        for i in 1..x.len() {
            if x[i] <= x[i - 1] {
                return Err(format!(
                    "{name}[{i}] = {}: breakpoints must be strictly increasing (the one before is {})",
                    x[i],
                    x[i - 1]
                ));
            }
        }
        Ok(())
    }

    /// Finite values.
    pub fn check_values(name: &str, v: &[f64]) -> Result<(), String> {
        match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(format!("{name}[{i}] = {}: must be a finite number", v[i])),
            None => Ok(()),
        }
    }

    /// A 1-D table from named parts.
    pub fn table1d(
        x_name: &str,
        x: Vec<f64>,
        y_name: &str,
        y: Vec<f64>,
        e: Extrapolation,
    ) -> Result<Table1d, String> {
        check_axis(x_name, &x)?;
        check_values(y_name, &y)?;
        if y.len() != x.len() {
            return Err(format!(
                "{y_name} has {} values: needs one per {x_name} breakpoint ({})",
                y.len(),
                x.len()
            ));
        }
        Table1d::new(x, y, e).map_err(|e| e.to_string())
    }

    /// A 2-D table from named parts.
    pub fn table2d(
        r_name: &str,
        rows: Vec<f64>,
        c_name: &str,
        cols: Vec<f64>,
        z_name: &str,
        z: Vec<Vec<f64>>,
        e: Extrapolation,
    ) -> Result<Table2d, String> {
        check_axis(r_name, &rows)?;
        check_axis(c_name, &cols)?;
        if z.len() != rows.len() {
            return Err(format!(
                "{z_name} has {} rows: needs one per {r_name} breakpoint ({})",
                z.len(),
                rows.len()
            ));
        }
        for (i, r) in z.iter().enumerate() {
            if r.len() != cols.len() {
                return Err(format!(
                    "{z_name}[{i}] has {} values: needs one per {c_name} breakpoint ({})",
                    r.len(),
                    cols.len()
                ));
            }
            check_values(&format!("{z_name}[{i}]"), r)?;
        }
        Table2d::new(rows, cols, z, e).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn t1(policy: Extrapolation) -> Table1d {
        Table1d::new(vec![0.0, 1.0, 3.0], vec![1.0, 3.0, 2.0], policy).unwrap()
    }

    #[test]
    fn interpolates_and_hits_breakpoints() {
        let t = t1(Extrapolation::Linear);
        assert_eq!(t.eval(0.0), 1.0);
        assert_eq!(t.eval(1.0), 3.0);
        assert_eq!(t.eval(3.0), 2.0);
        assert_relative_eq!(t.eval(0.5), 2.0);
        assert_relative_eq!(t.eval(2.0), 2.5);
    }

    #[test]
    fn linear_extrapolation_continues_end_segments() {
        let t = t1(Extrapolation::Linear);
        assert_relative_eq!(t.eval(-1.0), -1.0);
        assert_relative_eq!(t.eval(5.0), 1.0);
    }

    #[test]
    fn clamp_extrapolation_holds_end_values() {
        let t = t1(Extrapolation::Clamp);
        assert_eq!(t.eval(-1.0), 1.0);
        assert_eq!(t.eval(50.0), 2.0);
    }

    #[test]
    fn refuses_bad_tables() {
        use Extrapolation::Linear;
        assert!(matches!(
            Table1d::new(vec![0.0], vec![1.0], Linear),
            Err(TableError::TooFewBreakpoints(1))
        ));
        assert!(matches!(
            Table1d::new(vec![0.0, 0.0], vec![1.0, 2.0], Linear),
            Err(TableError::NotIncreasing { index: 1, .. })
        ));
        assert!(matches!(
            Table1d::new(vec![0.0, 1.0], vec![1.0], Linear),
            Err(TableError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            Table1d::new(vec![0.0, 1.0], vec![1.0, f64::NAN], Linear),
            Err(TableError::NotFinite { index: 1, .. })
        ));
        assert!(matches!(
            Table2d::new(vec![0.0, 1.0], vec![0.0, 1.0], vec![vec![1.0, 2.0]], Linear),
            Err(TableError::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn bilinear_is_exact_on_a_plane() {
        // z = 2 r + 3 c + 1 is reproduced exactly by bilinear interpolation and extrapolation.
        let rows = vec![0.0, 1.0, 2.5];
        let cols = vec![-1.0, 0.0, 4.0, 5.0];
        let values = rows
            .iter()
            .map(|r| cols.iter().map(|c| 2.0 * r + 3.0 * c + 1.0).collect())
            .collect();
        let t = Table2d::new(rows, cols, values, Extrapolation::Linear).unwrap();
        for &(r, c) in &[(0.3, 2.0), (2.5, 5.0), (-1.0, 7.0), (1.7, -3.0)] {
            assert_relative_eq!(t.eval(r, c), 2.0 * r + 3.0 * c + 1.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn spec_round_trip() {
        let t = Table2d::new(
            vec![0.0, 1.0],
            vec![0.0, 1.0, 2.0],
            vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]],
            Extrapolation::Clamp,
        )
        .unwrap();
        let s: Table2dSpec = t.clone().into();
        assert_eq!(Table2d::try_from(s).unwrap(), t);
    }

    #[test]
    fn spaced_lookups_are_the_hinted_ones_bit_for_bit() {
        // Evenly spaced (with the rounding of 15.6 k), uneven, and both policies.
        let even: Vec<f64> = (0..11).map(|k| 15.6 * k as f64).collect();
        let uneven = vec![0.0, 0.01, 0.5, 0.9, 2.0, 7.5];
        for policy in [Extrapolation::Linear, Extrapolation::Clamp] {
            for x in [&even, &uneven] {
                let y: Vec<f64> = x.iter().map(|v| (v * 0.37).sin() * 40.0).collect();
                let t = Table1d::new(x.clone(), y, policy).unwrap();
                let sp = Spaced1d::new(&t);
                let rows = vec![0.0, 10.0, 20.0, 35.0, 100.0];
                let z = rows
                    .iter()
                    .map(|r| x.iter().map(|c| r * 0.3 + c * c * 0.01).collect())
                    .collect();
                let t2 = Table2d::new(rows, x.clone(), z, policy).unwrap();
                let sp2 = Spaced2d::new(&t2);
                let (mut h, mut h2) = (0, Hint2d::default());
                let top = x[x.len() - 1];
                let mut us: Vec<f64> = x.clone();
                us.extend((0..400).map(|k| -0.2 * top + 1.4 * top * k as f64 / 399.0));
                us.extend([f64::NAN, -1e300, 1e300]);
                for (k, &u) in us.iter().enumerate() {
                    let a = sp.eval_hint(u, &mut h);
                    let b = t.eval(u);
                    assert!(a == b || (a.is_nan() && b.is_nan()), "{u}: {a} {b}");
                    let r = -5.0 + 110.0 * (k as f64 * 0.618).fract();
                    let a = sp2.eval_hint(r, u, &mut h2);
                    let b = t2.eval(r, u);
                    assert!(a == b || (a.is_nan() && b.is_nan()), "{r} {u}: {a} {b}");
                }
            }
        }
    }

    #[test]
    fn the_row_inverse_gives_back_the_row() {
        let rows = vec![0.0, 10.0, 50.0, 100.0];
        let cols = vec![500.0, 1000.0, 2000.0];
        let z = rows
            .iter()
            .map(|r| cols.iter().map(|c| r * 2.0 + c * 0.01 - 20.0).collect())
            .collect();
        let t = Table2d::new(rows, cols, z, Extrapolation::Clamp).unwrap();
        let inv = RowInverse::new(&t);
        let mut h = 0;
        for &(r, c) in &[(3.0, 700.0), (42.0, 1999.0), (99.0, 1000.0), (10.0, 600.0)] {
            match inv.solve(c, t.eval(r, c), &mut h) {
                RowHit::Inside(x) => assert_relative_eq!(x, r, epsilon = 1e-9),
                other => panic!("{r} {c}: {other:?}"),
            }
        }
        assert_eq!(inv.solve(800.0, -100.0, &mut h), RowHit::Below);
        assert_eq!(inv.solve(800.0, 1e4, &mut h), RowHit::Above);
    }

    fn table_strategy() -> impl Strategy<Value = Table1d> {
        (2usize..12)
            .prop_flat_map(|n| {
                (
                    proptest::collection::vec(0.01f64..10.0, n),
                    proptest::collection::vec(-100.0f64..100.0, n),
                )
            })
            .prop_map(|(dx, y)| {
                let mut x = Vec::with_capacity(dx.len());
                let mut acc = -5.0;
                for d in dx {
                    acc += d;
                    x.push(acc);
                }
                Table1d::new(x, y, Extrapolation::Linear).unwrap()
            })
    }

    proptest! {
        #[test]
        fn hinted_lookup_equals_plain_lookup(t in table_strategy(), us in proptest::collection::vec(-20.0f64..80.0, 1..50)) {
            let mut hint = 0;
            for u in us {
                prop_assert_eq!(t.eval_hint(u, &mut hint), t.eval(u));
            }
        }

        #[test]
        fn interpolation_stays_within_segment_values(t in table_strategy(), frac in 0.0f64..1.0, seg in 0usize..11) {
            let seg = seg % (t.x().len() - 1);
            let u = t.x()[seg] + frac * (t.x()[seg + 1] - t.x()[seg]);
            let (a, b) = (t.y()[seg], t.y()[seg + 1]);
            let v = t.eval(u);
            prop_assert!(v >= a.min(b) - 1e-9 && v <= a.max(b) + 1e-9);
        }

        #[test]
        fn clamp_never_leaves_value_range(t in table_strategy(), u in -1e6f64..1e6) {
            let t = Table1d::new(t.x().to_vec(), t.y().to_vec(), Extrapolation::Clamp).unwrap();
            let lo = t.y().iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = t.y().iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let v = t.eval(u);
            prop_assert!(v >= lo - 1e-9 && v <= hi + 1e-9);
        }
    }
}
