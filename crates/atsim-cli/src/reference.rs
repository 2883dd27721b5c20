//! The drive cycle's reference for the outputs of a cycle run: the target speed at each sample
//! and the EPA tolerance band around it.
//!
//! ```text
//! target(t) = linear interpolation of the trace (held at its ends)
//! band(t)   = [min v_trace(τ) - 2 mph, max v_trace(τ) + 2 mph] over τ in [t - 1 s, t + 1 s]
//! ```
//!
//! The band is the one the library's trace metrics use (`TraceMetrics::time_outside_band_s`):
//! the extremes of the trace over the window are its values at `t - 1`, `t`, `t + 1` and at
//! every trace point inside the window.

use atsim::scenario::cycle::Cycle;
use atsim::scenario::{Interpolation, Signal};
use atsim::units::MPS_PER_MPH;

/// Half-width of the EPA band's speed tolerance, m/s (2 mph).
pub const BAND_SPEED_MPS: f64 = 2.0 * MPS_PER_MPH;
/// Half-width of the EPA band's time tolerance, s.
pub const BAND_TIME_S: f64 = 1.0;

/// A cycle's speed trace, ready to evaluate at sample times.
#[derive(Debug, Clone)]
pub struct Reference {
    speed: Signal,
}

impl Reference {
    /// The reference of `cycle`.
    pub fn new(cycle: &Cycle) -> Self {
        let points = cycle
            .time_s
            .iter()
            .zip(&cycle.speed_mps)
            .map(|(&t, &v)| [t, v])
            .collect();
        Reference {
            speed: Signal::new(Interpolation::Linear, points),
        }
    }

    /// Target speed at `t`, m/s.
    pub fn target_mps(&self, t: f64) -> f64 {
        let mut hint = 0;
        self.speed.eval(t, false, &mut hint)
    }

    /// [`Reference::target_mps`] starting its search at segment `hint` (and leaving it at `t`'s):
    /// the same value, found in a few comparisons when the times come in order.
    pub fn target_mps_from(&self, t: f64, hint: &mut usize) -> f64 {
        self.speed.eval(t, false, hint)
    }

    /// The EPA band `(low, high)` at `t`, m/s.
    pub fn band_mps(&self, t: f64) -> (f64, f64) {
        let mut hint = 0;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for tt in [t - BAND_TIME_S, t, t + BAND_TIME_S] {
            let v = self.speed.eval(tt, false, &mut hint);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let pts = &self.speed.points;
        let start = pts.partition_point(|p| p[0] <= t - BAND_TIME_S);
        for p in pts[start..].iter().take_while(|p| p[0] < t + BAND_TIME_S) {
            lo = lo.min(p[1]);
            hi = hi.max(p[1]);
        }
        (lo - BAND_SPEED_MPS, hi + BAND_SPEED_MPS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_and_band_of_a_ramp() {
        let c = Cycle::from_csv_str("time_s,speed_mps\n0,0\n10,10\n20,10\n", "ramp").unwrap();
        let r = Reference::new(&c);
        assert_eq!(r.target_mps(5.0), 5.0);
        assert_eq!(r.target_mps(15.0), 10.0);
        assert_eq!(r.target_mps(-1.0), 0.0);
        assert_eq!(r.target_mps(99.0), 10.0);
        // On the ramp the window spans 4..6 m/s; at the corner it holds the point at 10 s.
        let (lo, hi) = r.band_mps(5.0);
        assert!((lo - (4.0 - BAND_SPEED_MPS)).abs() < 1e-12);
        assert!((hi - (6.0 + BAND_SPEED_MPS)).abs() < 1e-12);
        let (lo, hi) = r.band_mps(10.5);
        assert!((lo - (9.5 - BAND_SPEED_MPS)).abs() < 1e-12);
        assert!((hi - (10.0 + BAND_SPEED_MPS)).abs() < 1e-12);
        assert!((BAND_SPEED_MPS - 0.89408).abs() < 1e-12);
    }
}
