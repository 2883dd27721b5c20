//! The partition point of a strictly falling array `v` at `x`, `v.partition_point(|&p| p >
//! x)` (the first index with `v[j] <= x`), found by the bits of `x`.
//!
//! A positive `f64`'s bit pattern rises with its value, so `bits(|x|) >> (52 - M)` (its
//! exponent and first `M` mantissa bits) is a bucket number that rises with `|x|`: buckets of
//! `2^-M` of an octave. For each bucket between the smallest and the largest of `v`'s (the
//! positive values, and the negative ones by their magnitude) a table holds the first index
//! of `v` at or past the bucket; every value of `v` before it is above `x`, and from it on the
//! values above `x` are the bucket's own, at most [`WINDOW`] of them (`M` is chosen so), so
//! one count over the next [`WINDOW`] values (`v` padded with `-inf`; they compare
//! independently, vectorised) finishes the partition:
//!
//! ```text
//! x >= 0:  b = bits(x) >> s,   j0 = #{j: v[j] > 0, bucket(v[j]) > b}
//! x < 0:   b = bits(-x) >> s,  j0 = #{j: v[j] >= 0} + #{j: v[j] < 0, bucket(-v[j]) < b}
//! partition = j0 + #{k < WINDOW: v[j0 + k] > x}
//! ```
//!
//! (`x` outside the buckets: all or none of that side.) One table load, where the blocked
//! search it replaces counted the 32 block keys and then the 32 values of one block, and a
//! binary search over the 1000 points of a grid waits on ten loads one after the other. When
//! no `M <= MAX_BITS` keeps every bucket within [`WINDOW`] values (or a table would exceed
//! [`MAX_ENTRIES`]), the blocked search is kept.

/// Values one bucket may hold at most (the final count's width).
const WINDOW: usize = 8;
/// Mantissa bits a bucket number keeps at most.
const MAX_BITS: u32 = 12;
/// Entries of the two bucket tables at most.
const MAX_ENTRIES: usize = 1 << 14;
/// Block length of the blocked search.
const BLOCK: usize = 32;

/// The partition points of one strictly falling array (module docs).
#[derive(Debug, Clone, Default)]
pub(super) struct Falling {
    /// Every block's first value (the blocked search, without buckets).
    keys: Vec<f64>,
    buckets: Option<Buckets>,
}

/// The bucket tables of a [`Falling`].
#[derive(Debug, Clone)]
struct Buckets {
    /// `v` followed by [`WINDOW`] values of `-inf`.
    padded: Vec<f64>,
    shift: u32,
    /// The positive values: the first bucket number and per bucket its first index.
    pos: Side,
    /// The negative values, by magnitude.
    neg: Side,
    /// `#{j: v[j] > 0}`, `#{j: v[j] >= 0}`, `v.len()`.
    positive: usize,
    non_negative: usize,
    len: usize,
}

#[derive(Debug, Clone, Default)]
struct Side {
    base: u64,
    first: Vec<u16>,
}

/// The bucket number of `|x|`.
#[inline(always)]
fn bucket(x: f64, shift: u32) -> u64 {
    x.abs().to_bits() >> shift
}

impl Buckets {
    /// The tables with `bits` mantissa bits per bucket number, if every bucket holds at most
    /// [`WINDOW`] values and the tables stay within [`MAX_ENTRIES`].
    fn with_bits(v: &[f64], bits: u32) -> Option<Self> {
        let shift = 52 - bits;
        let positive = v.iter().filter(|&&p| p > 0.0).count();
        let non_negative = v.iter().filter(|&&p| p >= 0.0).count();
        // Positive values: buckets fall with j; negative ones: rise with j.
        let pos_b: Vec<u64> = v[..positive].iter().map(|&p| bucket(p, shift)).collect();
        let neg_b: Vec<u64> = v[non_negative..]
            .iter()
            .map(|&p| bucket(p, shift))
            .collect();
        let most = |b: &[u64]| {
            let mut n = 0;
            let mut run = 0;
            for (i, x) in b.iter().enumerate() {
                run = if i > 0 && b[i - 1] == *x { run + 1 } else { 1 };
                n = n.max(run);
            }
            n
        };
        if most(&pos_b) > WINDOW || most(&neg_b) > WINDOW {
            return None;
        }
        let pos = match (pos_b.last(), pos_b.first()) {
            (Some(&lo), Some(&hi)) => {
                let n = usize::try_from(hi - lo + 1).ok()?;
                if n > MAX_ENTRIES {
                    return None;
                }
                Side {
                    base: lo,
                    first: (0..n as u64)
                        .map(|k| pos_b.partition_point(|&b| b > lo + k) as u16)
                        .collect(),
                }
            }
            _ => Side::default(),
        };
        let neg = match (neg_b.first(), neg_b.last()) {
            (Some(&lo), Some(&hi)) => {
                let n = usize::try_from(hi - lo + 1).ok()?;
                if n + pos.first.len() > MAX_ENTRIES {
                    return None;
                }
                Side {
                    base: lo,
                    first: (0..n as u64)
                        .map(|k| (non_negative + neg_b.partition_point(|&b| b < lo + k)) as u16)
                        .collect(),
                }
            }
            _ => Side::default(),
        };
        let mut padded = v.to_vec();
        padded.extend([f64::NEG_INFINITY; WINDOW]);
        Some(Buckets {
            padded,
            shift,
            pos,
            neg,
            positive,
            non_negative,
            len: v.len(),
        })
    }

    #[inline(always)]
    fn partition(&self, x: f64) -> usize {
        let b = bucket(x, self.shift);
        let start = if x >= 0.0 {
            let s = &self.pos;
            if s.first.is_empty() || b < s.base {
                return self.positive;
            }
            match s.first.get((b - s.base) as usize) {
                Some(&j) => j as usize,
                None => return 0,
            }
        } else if x < 0.0 {
            let s = &self.neg;
            if s.first.is_empty() || b < s.base {
                return self.non_negative;
            }
            match s.first.get((b - s.base) as usize) {
                Some(&j) => j as usize,
                None => return self.len,
            }
        } else {
            // NaN: no value is above it.
            return 0;
        };
        let w = &self.padded[start..start + WINDOW];
        start + w.iter().map(|&p| usize::from(p > x)).sum::<usize>()
    }
}

impl Falling {
    /// The search of the strictly falling `v`.
    pub(super) fn new(v: &[f64]) -> Self {
        let finite = v.iter().all(|p| p.is_finite()) && v.len() < usize::from(u16::MAX);
        Falling {
            keys: v.iter().step_by(BLOCK).copied().collect(),
            buckets: if finite {
                (2..=MAX_BITS).find_map(|bits| Buckets::with_bits(v, bits))
            } else {
                None
            },
        }
    }

    /// `v.partition_point(|&p| p > x)` for the `v` it was built from.
    #[inline]
    pub(super) fn partition(&self, v: &[f64], x: f64) -> usize {
        if let Some(b) = &self.buckets {
            return b.partition(x);
        }
        let above = |s: &[f64]| s.iter().map(|&p| usize::from(p > x)).sum::<usize>();
        let b = above(&self.keys);
        if b == 0 {
            return 0;
        }
        let start = (b - 1) * BLOCK;
        start + above(&v[start..(start + BLOCK).min(v.len())])
    }

    /// Whether the bucket tables serve the searches (else the blocked search).
    #[cfg(test)]
    pub(super) fn bucketed(&self) -> bool {
        self.buckets.is_some()
    }
}
