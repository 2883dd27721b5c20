//! Fixed-step Dormand-Prince, Simulink's `ode5` ([`super::SolverConfig::FixedDormandPrince`]):
//! the fifth-order weights of [`super::DORMAND_PRINCE`] with a fixed step `h` and no error
//! control, `y1 = y0 + h sum_j b_j k_j` over six stages. The grid is `t = t0 + k h`: a limit
//! before the next grid point shortens one step to it (within `1e-7 h` of the grid point it
//! counts as on the grid) and the grid goes on from where it was. The end derivative is
//! formed only when an output or a controller tick needs it (then it is the next step's first
//! stage), and a system may do the stages itself ([`OdeSystem::fixed_stages`]).

use super::state::State;
use super::{Method, OdeSystem, SolverError, StepEnd};

/// Fixed-step Dormand-Prince on its grid.
#[derive(Debug, Clone)]
pub(super) struct Ode5 {
    pub(super) step_s: f64,
    pub(super) grid_origin: f64,
    pub(super) grid_k: u64,
    /// The last step ended on the grid.
    pub(super) last_on_grid: bool,
}

impl Ode5 {
    /// Step `step_s` on the grid from `t0`.
    pub(super) fn new(step_s: f64, t0: f64) -> Self {
        Ode5 {
            step_s,
            grid_origin: t0,
            grid_k: 0,
            last_on_grid: false,
        }
    }
}

impl<const N: usize> Method<N> for Ode5 {
    /// One fixed step of `ode5` on the grid `t = t0 + k step_s`, not beyond `t_limit`.
    fn step<S: OdeSystem<N>>(
        &mut self,
        s: &mut State<N>,
        sys: &mut S,
        t_limit: f64,
    ) -> Result<StepEnd, SolverError> {
        let step_s = self.step_s;
        let tol = 1e-7 * step_s;
        let next_grid = self.grid_origin + (self.grid_k + 1) as f64 * step_s;
        let (t_new, on_grid) = if t_limit < next_grid - tol {
            (t_limit, false)
        } else if t_limit <= next_grid + tol {
            (t_limit, true)
        } else {
            (next_grid, true)
        };
        let h = t_new - s.t;
        if s.k7_supplied && s.at_end {
            // The caller's derivative at the step's start (see `with_end_derivative`).
            s.k7_supplied = false;
            s.fsal = true;
            s.stats.rhs_evals += 1;
        }
        if s.fsal {
            s.k[0] = s.k[6];
            s.fsal = false;
            s.k1_valid = true;
        }
        // The step's start moves to `y_prev` and the system writes the new state over `y` in
        // place (it holds the start on entry, as `fixed_stages` requires); the last step's end
        // is not needed any more.
        s.end_in_y = false;
        s.y_prev = s.y;
        if sys.fixed_stages(s.t, h, &s.y_prev, &mut s.k, s.k1_valid, &mut s.y) {
            s.stats.rhs_evals += if s.k1_valid { 5 } else { 6 };
            s.accept_in_place(t_new, h)?;
        } else {
            let mut y1 = s.y;
            s.dp_stages(sys, h, &mut y1, false);
            s.y = y1;
            sys.on_accept(&s.y_raw, &s.y);
            s.accept_in_place(t_new, h)?;
        }
        s.k1_valid = false;
        s.fsal = false;
        s.k7_valid = false;
        s.k7_supplied = false;
        if on_grid {
            self.grid_k += 1;
        }
        self.last_on_grid = on_grid;
        Ok(if t_new == t_limit {
            StepEnd::ReachedLimit
        } else {
            StepEnd::Advanced
        })
    }

    /// A step cut short ends off the grid: the grid point it was to reach is still ahead.
    fn truncated(&mut self) {
        if self.last_on_grid && self.grid_k > 0 {
            self.grid_k -= 1;
        }
        self.last_on_grid = false;
    }
}
