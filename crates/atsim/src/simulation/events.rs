//! Clutch and fast-mode events: the registry of the plant's root functions, which the solver
//! locates inside a step ([`StepEnd::Root`]), and the mode switches at them.
//!
//! Each friction clutch element ([`FrictionClutch`]) has two roots, its slip `w_1 - w_2`
//! (watched while slipping: a zero crossing is its sync) and its margin `C - |T_c|` (watched
//! while stuck: negative when it cannot hold). The lock-up clutch's margin is also negative when
//! the engine would leave its speed range, `min(w_e - w_min, w_max - w_e) <= 0`; its sync is
//! watched only while it has capacity. The reduced tyre's root is
//! `min(0.6 D - |mu(kappa_qs)|, |v| / v_min - 1)`, and its rim lead's
//! `4 mm/s - ||v| kappa_qs - (w_v r_w - v)|`.
//! [`ClutchEvent::ROOTS`] orders them (the lower index wins at equal times).

use super::plant::{Plant, EXPAND_AT_MU};

/// How far the reduced tyre's quasi-steady rim lead may move from the one the driveline holds
/// before it is renewed inside a step (an event), m/s.
const RIM_LEAD_EVENT_MPS: f64 = 4e-3;
use super::*;

/// A clutch mode change found inside a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum ClutchEvent {
    /// The lock-up slip crosses zero.
    LockupSync,
    /// The stuck lock-up clutch cannot hold (or the engine would leave its speed range).
    LockupBreak,
    /// The off-going shift clutch cannot hold.
    OffgoingBreak,
    /// The on-coming shift clutch's slip crosses zero: the shift ends.
    OncomingSync,
    /// The reduced tyre needs [`EXPAND_AT_MU`] of its peak friction, or the body slows to the
    /// tyre's `v_min`: back to the full states.
    Grip,
    /// The reduced tyre's quasi-steady rim lead has moved by [`RIM_LEAD_EVENT_MPS`] from the
    /// one the driveline holds: the lead is renewed.
    RimLead,
    /// The held car's body speed crosses zero: it comes to rest ([`Plant::come_to_rest`]); at
    /// rest, its wheels move by [`REST_BREAK_MPS`]: the brake lets go, back to the full states.
    Rest,
}

/// Rim speed at which the wheels of a car at rest have broken away from the brake's hold (the
/// drive exceeds the friction), m/s.
const REST_BREAK_MPS: f64 = 1e-3;

impl ClutchEvent {
    /// The plant's root functions in index order (the solver's [`StepEnd::Root`] index; the
    /// lower index wins at equal times). A component with events registers them here.
    pub(super) const ROOTS: [ClutchEvent; 7] = [
        ClutchEvent::LockupSync,
        ClutchEvent::LockupBreak,
        ClutchEvent::OffgoingBreak,
        ClutchEvent::OncomingSync,
        ClutchEvent::Grip,
        ClutchEvent::RimLead,
        ClutchEvent::Rest,
    ];
}

/// The plant's root functions (see [`OdeSystem::root_count`]): each clutch element's slip and
/// margin, and the reduced tyre's grip.
impl Plant<'_> {
    /// Whether the plant has any events (a lock-up clutch, shift clutches or the reduced tyre).
    #[inline]
    pub(super) fn has_events(&self) -> bool {
        self.m.lockup.is_some()
            || self.m.shift_clutches.is_some()
            || (self.reduced && self.m.tyre.is_some())
            || (self.hold && self.m.rest_reducible())
    }

    /// Whether and how the root of `event` is watched over the step ending at `t_end`.
    #[inline]
    pub(super) fn event_kind(&self, event: ClutchEvent, t_end: f64) -> Option<RootKind> {
        match event {
            ClutchEvent::LockupSync if self.lockup_ramp.at(t_end) > 0.0 => self
                .m
                .lockup
                .as_ref()
                .and(self.lockup_clutch.watch(ClutchRoot::Sync)),
            ClutchEvent::LockupSync => None,
            ClutchEvent::LockupBreak => self
                .m
                .lockup
                .as_ref()
                .and(self.lockup_clutch.watch(ClutchRoot::Break)),
            ClutchEvent::OffgoingBreak => self.shift.and_then(|sh| sh.off.watch(ClutchRoot::Break)),
            // The on-coming clutch's sync ends the shift (or, in a downshift, starts the
            // off-going clutch's release): it is watched until then.
            ClutchEvent::OncomingSync => match self.shift {
                Some(sh) if sh.released_from.is_none() => sh.on.watch(ClutchRoot::Sync),
                _ => None,
            },
            ClutchEvent::Grip if self.reduced && self.m.tyre.is_some() => Some(RootKind::Negative),
            ClutchEvent::Grip => None,
            ClutchEvent::RimLead if self.reduced && self.m.tyre.is_some() => {
                Some(RootKind::Negative)
            }
            ClutchEvent::RimLead => None,
            ClutchEvent::Rest if self.at_rest => Some(RootKind::Negative),
            ClutchEvent::Rest if self.rest_watched() => Some(RootKind::Crossing),
            ClutchEvent::Rest => None,
        }
    }

    /// The output sample at `(t, y)`, which the margins and the reduced tyre's roots read.
    /// With the fast modes reduced the grip and rim-lead roots are watched together (and the
    /// lock-up margin with them): the sample is kept for the other roots at the same point
    /// until the solver's next step ([`OdeSystem::begin_roots`]). With the full states one
    /// margin at most reads it (a shift opens the lock-up clutch).
    #[inline]
    fn root_sample(&mut self, t: f64, y: &[f64; NX]) -> Sample {
        if !self.reduced {
            return self.sample(t, y);
        }
        let mut key = [t.to_bits(); NX + 1];
        for (k, v) in key[1..].iter_mut().zip(y) {
            *k = v.to_bits();
        }
        match self.hints.root_sample {
            Some((k, s)) if k == key => s,
            _ => {
                let s = self.sample(t, y);
                self.hints.root_sample = Some((key, s));
                s
            }
        }
    }

    /// The root function of `event` at `(t, y)` (the solver's root evaluations call it: the
    /// sample it may keep is valid within one step's roots, see [`Plant::root_sample`]).
    #[inline]
    pub(super) fn event_root(&mut self, event: ClutchEvent, t: f64, y: &[f64; NX]) -> f64 {
        match event {
            ClutchEvent::LockupSync => self.lockup_slip(y),
            ClutchEvent::LockupBreak => {
                let w_e = y[idx::W_E];
                let e = &self.m.engine;
                let inside = (w_e - e.w_min).min(e.w_max - w_e);
                let held = FrictionClutch::margin(
                    self.lockup_ramp.at(t),
                    self.root_sample(t, y).lockup_torque_nm,
                );
                // Break free when the torque exceeds the capacity or the engine would leave
                // its speed range.
                if inside <= 0.0 {
                    inside
                } else {
                    held
                }
            }
            ClutchEvent::OffgoingBreak => {
                let s = self.root_sample(t, y);
                let c_off = match &self.shift {
                    Some(sh) => sh.plan.capacities(t, s.turbine_torque_nm).0,
                    None => 0.0,
                };
                FrictionClutch::margin(c_off, s.gear_clutch_nm)
            }
            ClutchEvent::OncomingSync => self.shift_slips(y).1,
            ClutchEvent::Grip => match &self.m.tyre {
                Some(_) if self.at_rest => 1.0,
                Some(ty) => {
                    let kappa = self.root_sample(t, y).wheel_slip;
                    let grip = EXPAND_AT_MU * ty.peak_mu - ty.mu(kappa).abs();
                    // (In grip units: `v_min` is about the slip's scale.)
                    grip.min(y[idx::V_B].abs() / ty.min_speed_mps - 1.0)
                }
                None => 1.0,
            },
            ClutchEvent::RimLead => {
                let lead = y[idx::V_B].abs() * self.root_sample(t, y).wheel_slip;
                RIM_LEAD_EVENT_MPS - (lead - self.rim_ahead_mps).abs()
            }
            ClutchEvent::Rest if self.at_rest => {
                REST_BREAK_MPS - (y[idx::W_V] * self.m.vehicle.params.wheel_radius_m).abs()
            }
            ClutchEvent::Rest => self.stop_speed(y),
        }
    }
}

/// Switches the clutch mode at the event `(t_star, event)` the solver located
/// ([`StepEnd::Root`]); true when the event excites the fast modes (the step size then
/// restarts, see [`Stepper::restart`]). A sync steps the clutch's torque (from its capacity to
/// what holds the sides together); a break leaves it continuous (the margin is zero there) but
/// starts the slip phase, which the restart resolves (without it US06 made 76-78 shifts
/// against 74 at rtol 5e-4: README, Speed, "Restarts examined one by one").
pub(super) fn apply_event(
    plant: &mut Plant,
    stepper: &mut Stepper<NX>,
    t_star: f64,
    event: ClutchEvent,
) -> bool {
    let mut y = *stepper.y();
    match event {
        ClutchEvent::RimLead => {
            // Not an excitation: the driveline moves to the new lead, the modes stay reduced
            // (and the step size goes on).
            if plant.renew_rim_ahead(t_star, &mut y) {
                stepper.set_state(y);
            }
            return false;
        }
        ClutchEvent::Grip => {}
        ClutchEvent::Rest if !plant.at_rest => {
            // Not an excitation: the car stops, the step size goes on.
            if plant.may_rest(&y) {
                plant.come_to_rest(&mut y);
                stepper.set_state(y);
            }
            return false;
        }
        // At rest the wheels break away: back to the full states (below).
        ClutchEvent::Rest => {}
        ClutchEvent::LockupSync => {
            // Stick if the clutch can hold what keeping the sides together needs.
            plant.lockup_clutch.stick();
            plant.limit(&mut y);
            let need = plant.sample(t_star, &y).lockup_torque_nm;
            if plant
                .lockup_clutch
                .hold_or_slip(need, plant.lockup_ramp.at(t_star))
            {
                stepper.set_state(y);
            }
        }
        ClutchEvent::LockupBreak => {
            let need = plant.sample(t_star, &y).lockup_torque_nm;
            plant.lockup_clutch.break_away(need);
        }
        ClutchEvent::OffgoingBreak => {
            let need = plant.sample(t_star, &y).gear_clutch_nm;
            if let Some(sh) = plant.shift.as_mut() {
                sh.off.break_away(need);
            }
        }
        ClutchEvent::OncomingSync => {
            let s = plant.sample(t_star, &y);
            let release = match plant.shift {
                Some(sh) if !sh.plan.up => sh.plan.capacities(t_star, s.turbine_torque_nm).0,
                _ => 0.0,
            };
            match plant.shift.as_mut() {
                Some(sh) if release > 0.0 => {
                    // A downshift: the on-coming clutch sticks and the off-going one hands its
                    // torque over within the torque-phase time.
                    sh.released_from = Some((t_star, release));
                    sh.off = FrictionClutch::slipping((sh.r_on - sh.r_off).signum());
                    plant.limit(&mut y);
                }
                _ => plant.complete_shift(t_star, &mut y),
            }
            stepper.set_state(y);
        }
    }
    // The new clutch mode excites the fast modes, as does the grip limit (in a shift they are
    // full already): back to their states, from the state after the mode change.
    let mut y = *stepper.y();
    plant.expand(t_star, &mut y);
    plant.excited_at = t_star;
    stepper.set_state(y);
    true
}
