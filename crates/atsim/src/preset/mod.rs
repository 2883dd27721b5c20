//! Built-in cars.
//!
//! - [`sldemo`]: the classic benchmark (MathWorks' `sldemo_autotrans`, ARCH-COMP "AT") exactly:
//!   two states, imperial numbers converted to SI with exact factors, ode5 at 0.01 s, the chart at
//!   0.04 s with TWAIT = 2, linear extrapolation everywhere, `T_b >= 0`, `sgn(0) = 0`.
//! - [`seed`]: the seed paper's model (its Table 1, compliant driveline) with the benchmark's maps
//!   read as the paper read them. Every choice the paper leaves open is stated at its value.

mod compact;
pub use compact::{compact, compact_dormand_prince, COMPACT_NOTES};

use crate::config::VehicleConfig;
use crate::control::shift::ShiftParams;
use crate::powertrain::driveline::Driveline;
use crate::powertrain::engine::{EngineParams, IdleControl};
use crate::powertrain::gearbox::{GearboxInertia, GearboxParams};
use crate::powertrain::shift_clutch::ShiftClutchParams;
use crate::powertrain::torque_converter::{OverrunRule, TorqueConverterParams};
use crate::powertrain::tyre::{DrivenAxle, TyreParams};
use crate::solver::SolverConfig;
use crate::table::{Extrapolation, Table1d, Table2d};
use crate::units::{MPS_PER_MPH, M_PER_FT, NM_PER_LBF_FT, N_PER_LBF, RPM_PER_RAD_S};
use crate::vehicle::{RoadLoad, Standstill, VehicleParams};

/// A built-in preset.
#[derive(Debug, Clone, Copy)]
pub struct PresetInfo {
    /// Name on the command line.
    pub name: &'static str,
    /// One line for `atsim list`.
    pub description: &'static str,
}

/// The built-in presets, the default first.
pub const PRESETS: &[PresetInfo] = &[
    PresetInfo {
        name: "seed",
        description: "the seed paper's AT car: Table 1 inertias, compliant driveline, benchmark maps read as N m (default)",
    },
    PresetInfo {
        name: "sldemo",
        description: "the classic Simulink/ARCH-COMP AT benchmark exactly: rigid, 2 states, ode5 at 0.01 s",
    },
    PresetInfo {
        name: "compact",
        description: "1990s compact sedan from public data: Saturn 1.9 L map, 4L60E converter (drive + coast) and ratios, fuel model, losses, cold start",
    },
];

/// The preset `name`, or `None`.
pub fn by_name(name: &str) -> Option<VehicleConfig> {
    match name {
        "seed" => Some(seed()),
        "sldemo" => Some(sldemo()),
        "compact" => Some(compact()),
        _ => None,
    }
}

/// Benchmark engine map, rows throttle %, columns rpm, values lbf ft.
pub const ENGINE_THROTTLE_PCT: [f64; 10] =
    [0.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0];
/// Benchmark engine-map speed breakpoints, rpm.
pub const ENGINE_SPEED_RPM: [f64; 11] = [
    800.0, 1200.0, 1600.0, 2000.0, 2400.0, 2800.0, 3200.0, 3600.0, 4000.0, 4400.0, 4800.0,
];
/// Benchmark engine torque, lbf ft.
pub const ENGINE_TORQUE: [[f64; 11]; 10] = [
    [
        -40., -44., -49., -53., -57., -61., -65., -70., -74., -78., -82.,
    ],
    [215., 117., 85., 66., 44., 29., 10., -2., -13., -22., -32.],
    [245., 208., 178., 148., 122., 104., 85., 66., 48., 33., 18.],
    [
        264., 260., 241., 219., 193., 167., 152., 133., 119., 96., 85.,
    ],
    [
        264., 279., 282., 275., 260., 238., 223., 208., 189., 171., 152.,
    ],
    [
        267., 290., 293., 297., 290., 275., 260., 256., 234., 212., 193.,
    ],
    [
        267., 297., 305., 305., 305., 301., 293., 282., 267., 249., 226.,
    ],
    [
        267., 301., 308., 312., 319., 323., 319., 316., 297., 279., 253.,
    ],
    [
        267., 301., 312., 319., 327., 327., 327., 327., 312., 293., 267.,
    ],
    [
        267., 301., 312., 319., 327., 334., 334., 334., 319., 305., 275.,
    ],
];
/// Benchmark converter speed-ratio breakpoints.
pub const CONVERTER_SR: [f64; 21] = [
    0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.81, 0.82, 0.83, 0.84, 0.85, 0.86, 0.87, 0.88,
    0.89, 0.90, 0.92, 0.94,
];
/// Benchmark capacity factor K, rpm / sqrt(lbf ft) (digits as published).
#[allow(clippy::excessive_precision)]
pub const CONVERTER_K: [f64; 21] = [
    137.4652089938063,
    137.06501915685197,
    135.86444964598905,
    135.66435472751189,
    137.56525645304487,
    140.36658531172509,
    145.26891081441539,
    152.87251771654735,
    162.97731109964374,
    164.2779280697452,
    166.17882979527823,
    167.97968406157264,
    170.08068070558275,
    172.78196210502438,
    175.38319604522741,
    179.58518933324765,
    183.58708770279083,
    189.89007763482121,
    197.69377945543027,
    215.90241703685155,
    244.51599037908485,
];
/// Benchmark torque ratio.
pub const CONVERTER_TR: [f64; 21] = [
    2.232, 2.075, 1.975, 1.846, 1.720, 1.564, 1.409, 1.254, 1.096, 1.080, 1.061, 1.043, 1.028,
    1.012, 1.002, 1.002, 1.001, 0.998, 0.999, 1.001, 1.002,
];
/// Benchmark upshift throttle breakpoints, %.
pub const UPSHIFT_THROTTLE_PCT: [f64; 6] = [0.0, 25.0, 35.0, 50.0, 90.0, 100.0];
/// Benchmark upshift speeds, mph (column g: g -> g+1).
pub const UPSHIFT_MPH: [[f64; 4]; 6] = [
    [10., 30., 50., 1e6],
    [10., 30., 50., 1e6],
    [15., 30., 50., 1e6],
    [23., 41., 60., 1e6],
    [40., 70., 100., 1e6],
    [40., 70., 100., 1e6],
];
/// Benchmark downshift throttle breakpoints, %.
pub const DOWNSHIFT_THROTTLE_PCT: [f64; 6] = [0.0, 5.0, 40.0, 50.0, 90.0, 100.0];
/// Benchmark downshift speeds, mph (column g: g -> g-1).
pub const DOWNSHIFT_MPH: [[f64; 4]; 6] = [
    [0., 5., 20., 35.],
    [0., 5., 20., 35.],
    [0., 5., 25., 40.],
    [0., 5., 30., 50.],
    [0., 30., 50., 80.],
    [0., 30., 50., 80.],
];

fn engine_map(scale: f64) -> Table2d {
    // Built from constants that satisfy every table rule.
    Table2d::new(
        ENGINE_THROTTLE_PCT.to_vec(),
        ENGINE_SPEED_RPM.to_vec(),
        ENGINE_TORQUE
            .iter()
            .map(|r| r.iter().map(|v| v * scale).collect())
            .collect(),
        Extrapolation::Linear,
    )
    .unwrap_or_else(|e| unreachable!("benchmark engine map: {e}"))
}

fn table1(x: &[f64], y: &[f64], e: Extrapolation) -> Table1d {
    Table1d::new(x.to_vec(), y.to_vec(), e).unwrap_or_else(|e| unreachable!("preset table: {e}"))
}

fn shift_map(period_s: f64) -> ShiftParams {
    let conv = |t: &[[f64; 4]; 6]| {
        t.iter()
            .map(|r| r.iter().map(|v| v * MPS_PER_MPH).collect())
            .collect()
    };
    ShiftParams {
        upshift_throttle_pct: UPSHIFT_THROTTLE_PCT.to_vec(),
        upshift_speed_mps: conv(&UPSHIFT_MPH),
        downshift_throttle_pct: DOWNSHIFT_THROTTLE_PCT.to_vec(),
        downshift_speed_mps: conv(&DOWNSHIFT_MPH),
        sample_period_s: period_s,
        confirm_ticks: 2,
        reversal_delay_s: 0.0,
        initial_gear: 1,
    }
}

/// Benchmark inertia `I` in lbf ft / (rpm/s) as kg m^2.
fn inertia_si(i_lbf_ft_per_rpm_s: f64) -> f64 {
    i_lbf_ft_per_rpm_s * NM_PER_LBF_FT * RPM_PER_RAD_S
}

/// The benchmark model exactly (see the module docs).
pub fn sldemo() -> VehicleConfig {
    let wheel_radius = M_PER_FT; // Rw = 1 ft
    let iv = inertia_si(12.094_147_857_312_473);
    VehicleConfig {
        name: "sldemo".into(),
        description: "MathWorks sldemo_autotrans / ARCH-COMP AT benchmark, imperial numbers converted to SI exactly".into(),
        engine: EngineParams {
            // Iei = 0.021991488283555904 lbf ft / (rpm/s)
            inertia_kgm2: inertia_si(0.021_991_488_283_555_904),
            torque_map_nm: engine_map(NM_PER_LBF_FT),
            speed_min_rpm: 600.0,
            speed_max_rpm: 6000.0,
            initial_speed_rpm: 1000.0,
            idle: None,
            rev_limiter: None,
            fuel: None,
            thermal: None,
        },
        converter: TorqueConverterParams {
            // K in rpm/sqrt(lbf ft) -> rpm/sqrt(N m): T[N m] = NM_PER_LBF_FT (n/K)^2.
            capacity_factor_rpm_per_sqrt_nm: table1(
                &CONVERTER_SR,
                &CONVERTER_K.map(|k| k / NM_PER_LBF_FT.sqrt()),
                Extrapolation::Linear,
            ),
            torque_ratio: table1(&CONVERTER_SR, &CONVERTER_TR, Extrapolation::Linear),
            overrun: OverrunRule::Benchmark,
        },
        gearbox: GearboxParams {
            ratios: vec![2.393, 1.450, 1.000, 0.677],
            final_drive_ratio: 3.23,
            inertia: GearboxInertia::Lumped {
                reflected_inertia_kgm2: 0.0,
            },
        },
        driveline: Driveline::Rigid,
        vehicle: VehicleParams {
            // The benchmark has one wheel-side inertia Iv; expressed as an equivalent mass so
            // that a grade (which the benchmark lacks) acts on a plausible weight.
            mass_kg: iv / (wheel_radius * wheel_radius),
            wheel_radius_m: wheel_radius,
            wheel_inertia_kgm2: 0.0,
            road_load: RoadLoad::Coastdown {
                // Load torque 40 + 0.02 mph^2 lbf ft at Rw = 1 ft.
                f0_n: 40.0 * N_PER_LBF,
                f1_n_per_mps: 0.0,
                f2_n_per_mps2: 0.02 * N_PER_LBF / (MPS_PER_MPH * MPS_PER_MPH),
            },
            standstill: Standstill::BenchmarkSign,
            gravity_mps2: crate::units::STANDARD_GRAVITY,
        },
        shift: shift_map(0.04),
        solver: SolverConfig::FixedDormandPrince { step_s: 0.01 },
        driver: Default::default(),
        lockup: None,
        tyre: None,
        shift_clutches: None,
        losses: None,
    }
}

/// The seed paper's car (see the module docs and the comments at each value).
pub fn seed() -> VehicleConfig {
    // Table 1: J_v = 163.601 kg m^2 at r_w = 0.32 m. With J_5 neglected, m_v = J_v / r_w^2.
    let wheel_radius = 0.32;
    // J_v = J_5 + m r_w^2 of Table 1, with our estimate of J_5 (the tyre model needs one).
    let wheel_inertia = 2.6;
    let mass = (163.601 - wheel_inertia) / (wheel_radius * wheel_radius);
    // Converter: the benchmark's K values read directly as rpm/sqrt(N m), as the paper did. The
    // torque ratio gains the coupling point (SR 1, TR 1) so that the mirrored overrun rule is
    // lossless-consistent up to SR = 1; measured curves are held, not extrapolated.
    let mut sr = CONVERTER_SR.to_vec();
    let mut tr = CONVERTER_TR.to_vec();
    sr.push(1.0);
    tr.push(1.0);
    VehicleConfig {
        name: "seed".into(),
        description: "seed paper (AT shift control): Table 1 parameters, compliant driveline, benchmark maps read as N m".into(),
        engine: EngineParams {
            inertia_kgm2: 0.1106,                 // Table 1, J_e
            torque_map_nm: engine_map(1.0),       // benchmark map, numbers read as N m (paper)
            speed_min_rpm: 600.0,                 // benchmark's limited integrator
            speed_max_rpm: 6000.0,
            initial_speed_rpm: 1000.0,            // benchmark's initial condition
            // Not in the paper or the benchmark (ours): an idle-speed controller, so that the
            // engine itself holds idle instead of the 600 rpm clamp supplying the energy.
            idle: Some(IdleControl {
                target_speed_rpm: 800.0,
                gain_pct_per_rpm: 0.1,
                max_throttle_pct: 20.0,
            }),
            rev_limiter: None,
            fuel: None,
            thermal: None,
        },
        converter: TorqueConverterParams {
            capacity_factor_rpm_per_sqrt_nm: table1(&CONVERTER_SR, &CONVERTER_K, Extrapolation::Clamp),
            torque_ratio: table1(&sr, &tr, Extrapolation::Clamp),
            overrun: OverrunRule::MirroredCoupling,
        },
        gearbox: GearboxParams {
            // Table 1 gives i_g min 0.67 and max 3.0; the middle ratios are a geometric
            // progression 3.0 -> 1.0 over gears 1..3 (3.0, sqrt 3, 1.0).
            ratios: vec![3.0, 1.732, 1.0, 0.67],
            final_drive_ratio: 3.07,               // Table 1, i_0
            inertia: GearboxInertia::Lumped {
                reflected_inertia_kgm2: 19.086,    // Table 1, J_g (parts not given)
            },
        },
        driveline: Driveline::Compliant {
            stiffness_nm_per_rad: 45234.443,       // Table 1 "C_d" (its unit is N m/rad)
            damping_nms_per_rad: 4558.458,         // Table 1 "K_d" (its unit is N m s/rad)
        },
        vehicle: VehicleParams {
            mass_kg: mass,
            wheel_radius_m: wheel_radius,          // Table 1, r_w
            wheel_inertia_kgm2: wheel_inertia,     // J_5, ours (Table 1 lumps it into J_v)
            road_load: RoadLoad::Physical {
                drag_area_m2: 0.7,                 // typical C_a A_f of a mid-size car (not in the paper)
                air_density_kg_per_m3: 1.2,
                rolling_coefficient: 0.013,        // typical passenger-car tyre (not in the paper)
            },
            standstill: Standstill::StickSlip {
                band_mps: 0.05,
                time_constant_s: 0.02,
            },
            gravity_mps2: crate::units::STANDARD_GRAVITY,
        },
        shift: shift_map(0.04),                    // Fig. 9 = the benchmark's tables in m/s
        solver: SolverConfig::Rosenbrock {
            rtol: 3e-5,
            atol: 3e-5,
            initial_step_s: 1e-2,
            max_step_s: 1.0,
            min_step_s: 1e-9,
        },
        driver: Default::default(),
        lockup: None,
        tyre: Some(TyreParams::dry(DrivenAxle::Front, 0.6, 0.21)),
        shift_clutches: Some(ShiftClutchParams {
            torque_phase_s: 0.15,                  // clutch-to-clutch shift (not in the paper)
            inertia_phase_s: 0.35,
            capacity_margin: 0.2,
            min_torque_nm: 20.0,
            capacity_nm: 1000.0,
            max_shift_s: 1.5,
            turbine_inertia_kgm2: Some(0.05),      // turbine and input shaft (not in the paper)
        }),
        losses: None,
    }
}

/// Where each number of preset `name` comes from: `(key path, comment)` for
/// [`VehicleConfig::to_toml`].
pub fn notes(name: &str) -> &'static [(&'static str, &'static str)] {
    match name {
        "seed" => SEED_NOTES,
        "sldemo" => SLDEMO_NOTES,
        "compact" => COMPACT_NOTES,
        _ => &[],
    }
}

const SEED_NOTES: &[(&str, &str)] = &[
    ("", "atsim vehicle file: the seed paper's AT car (preset `seed`).\nUnits are in the key names. Edit, then run with `atsim run --vehicle FILE`.\nSources: the paper's Table 1; the benchmark's maps (MathWorks sldemo_autotrans) read as the paper did."),
    ("engine.inertia_kgm2", "Table 1: J_e, engine plus converter pump"),
    ("engine", "Engine: torque map, inertia, limited engine-speed integrator"),
    ("engine.speed_min_rpm", "the benchmark's limited integrator clamps the engine speed to [600, 6000] rpm"),
    ("engine.initial_speed_rpm", "the benchmark's initial condition"),
    ("engine.idle", "ours (not in the paper or the benchmark, whose closed-throttle torque is negative at every speed, so that only the\n600 rpm clamp kept the engine turning and supplied the energy of the creep): proportional idle-speed control, 800 rpm target\n(the map's lowest speed), 0.1 %/rpm (idle-loop eigenvalue ~ -110 1/s with J_e, not stiff for the 0.02 s step), at most 20 %"),
    ("engine.torque_map_nm", "the benchmark's engine map, its lbf ft numbers read directly as N m, as the paper did\n(converting them, x 1.3558, gives a car 25 % stronger that shifts far earlier than the paper reports)\nrows: throttle_pct; columns: speed_rpm; extrapolation linear as in the benchmark"),
    ("converter", "Torque converter: T_b = (n_e / K(SR))^2, T_t = TR(SR) T_b.\nK read directly as rpm/sqrt(N m) (the paper's reading of the benchmark's rpm/sqrt(lbf ft)).\noverrun = mirrored_coupling: T_b tapers to 0 at SR = 1, beyond it the turbine drives the pump (engine braking)."),
    ("converter.torque_ratio", "the benchmark's torque ratio plus the coupling point (SR 1, TR 1); measured curves are held (clamp), not extrapolated"),
    ("gearbox.ratios", "Table 1 gives i_g max 3.0 and min 0.67; the middle gears are a geometric progression 3.0 -> 1.0 (3.0, sqrt 3, 1.0)"),
    ("gearbox.final_drive_ratio", "Table 1: i_0"),
    ("gearbox.inertia", "Table 1: J_g, reflected to the wheel side (the parts J_2, J_3, J_4 are not given, so it is one value for every gear)"),
    ("driveline", "Table 1: driveline stiffness (printed C_d, unit N m/rad) and damping (printed K_d, unit N m s/rad); the units decide which is which"),
    ("vehicle.mass_kg", "(J_v - J_5) / r_w^2 with Table 1's J_v = 163.601 kg m^2"),
    ("vehicle.wheel_inertia_kgm2", "J_5: not in Table 1 (it lumps the wheels into J_v); ours, four wheels of ~0.65 kg m^2"),
    ("vehicle.wheel_radius_m", "Table 1: r_w"),
    ("vehicle.road_load", "not in the paper: typical passenger-car values (C_a A_f 0.7 m^2, air 1.2 kg/m^3, tyre rolling coefficient 0.013)"),
    ("vehicle.standstill", "rolling resistance and brake are friction: stick-slip at standstill, a braked car at rest stays at rest"),
    ("shift", "Shift map = the paper's Fig. 9 = the benchmark's tables, mph converted to m/s (x 0.44704).\nRows: throttle breakpoints; columns: the current gear 1..4. The chart ticks every sample_period_s and confirms a crossing after confirm_ticks ticks (TWAIT)."),
    ("shift.upshift_speed_mps", "column g: the speed above which gear g shifts up; 447040 m/s (1e6 mph) = never"),
    ("shift.downshift_speed_mps", "column g: the speed below which gear g shifts down; 0 = never"),
    ("solver", "ROS34PW2, the L-stable Rosenbrock-W method (the tyre's and driveline's fast modes do not bound its steps):\nrtol 3e-5 keeps every 0.01 s sample within 50 N m traction torque, 10 rpm and 0.02 m/s^2 of Dormand-Prince at 1e-7;\nevery restart after a shift, clutch event or input jump starts at initial_step_s.\nThe alternatives: method = \"adaptive_dormand_prince\" (rtol 1e-7, max_step_s 0.02: 18 037 steps), \"fixed_dormand_prince\" with step_s"),
    ("tyre", "Driven axle's tyre (not in the paper; ours): F_x = mu(kappa) F_z, simplified Pacejka mu = D sin(C atan(B kappa - E (B kappa - atan(B kappa)))),\nkappa = (w r_w - v) / max(|v|, min_speed_mps), F_z = static_load_share m g - m a cg_height_over_wheelbase (front-wheel drive).\nDry asphalt: peak_mu = D = 1.0 near 10 % slip; a front-drive car of the size, 60 % on the front axle, h_cg 0.55 m over a 2.6 m wheelbase.\nRemove this table for wheels that never slip."),
    ("shift_clutches", "clutch-to-clutch shifts (not in the paper; typical values): the on-coming clutch takes the torque over in\ntorque_phase_s, then slows the turbine to the new gear in about inertia_phase_s; remove this table for instant ratio changes.\nThe lumped J_g is split into a turbine side J_in = turbine_inertia_kgm2 and an output side J_g - J_in r^2 per gear"),
];

const SLDEMO_NOTES: &[(&str, &str)] = &[
    ("", "atsim vehicle file: the classic Simulink automatic-transmission benchmark (sldemo_autotrans, ARCH-COMP AT), preset `sldemo`.\nUnits are in the key names; the benchmark's imperial numbers are converted with exact factors\n(1 lbf ft = 1.3558179483314004 N m, 1 mph = 0.44704 m/s, 1 ft = 0.3048 m)."),
    ("engine.inertia_kgm2", "Iei = 0.021991488283555904 lbf ft/(rpm/s) x 1.3558179483314004 x 30/pi"),
    ("engine.speed_min_rpm", "limited integrator: [600, 6000] rpm"),
    ("engine.torque_map_nm", "the benchmark's engine map in lbf ft x 1.3558179483314004; linear interpolation and extrapolation"),
    ("converter", "the benchmark's converter: K in rpm/sqrt(lbf ft) / sqrt(1.3558179483314004); T_b = (n/K)^2 >= 0 for every SR (overrun = benchmark)"),
    ("gearbox.ratios", "the benchmark's ratios (a 0.667 in one public port is a typo for 0.677)"),
    ("gearbox.final_drive_ratio", "Rfd"),
    ("gearbox.inertia", "no gearbox inertia in the benchmark"),
    ("driveline", "rigid: no compliance in the benchmark"),
    ("vehicle.mass_kg", "Iv = 12.094147857312473 lbf ft/(rpm/s) in kg m^2, divided by Rw^2 (Rw = 1 ft)"),
    ("vehicle.road_load", "load torque 40 + 0.02 mph^2 lbf ft at Rw = 1 ft, as forces: 40 lbf and 0.02 lbf/mph^2"),
    ("vehicle.standstill", "the benchmark's sgn(v) with sgn(0) = 0: the car creeps at zero throttle, the speed chatters at rest under braking"),
    ("shift", "the benchmark's Stateflow chart: 0.04 s ticks, TWAIT = 2; tables in mph x 0.44704 = m/s; columns are the current gear"),
    ("shift.upshift_speed_mps", "447040 m/s (1e6 mph) = never"),
    ("solver", "Simulink's ode5: fixed-step Dormand-Prince, h = 0.01 s"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_files_read_back_bit_for_bit() {
        for p in PRESETS {
            let c = by_name(p.name).unwrap();
            let text = c.to_toml(notes(p.name));
            let back = VehicleConfig::from_toml_str(&text, "x.toml").unwrap();
            assert_eq!(back, c, "{}", p.name);
            assert!(text.starts_with("# atsim vehicle file"));
            assert!(text.contains("# Table 1: r_w") || p.name != "seed");
        }
    }

    #[test]
    fn presets_validate() {
        for p in PRESETS {
            by_name(p.name).unwrap().validate().unwrap();
        }
        assert!(by_name("nope").is_none());
    }

    /// `seed` at closed throttle: its idle controller, not the 600 rpm clamp, keeps the engine
    /// turning, so the limiter does (almost) no work, and the car creeps at walking pace on the
    /// converter's stall torque from the engine's idle torque.
    #[test]
    fn seed_idles_on_its_own_torque() {
        use crate::scenario::{Scenario, Signal};
        use crate::simulation::{simulate, MemoryRecorder, Model, RunOptions};
        let model = Model::new(seed()).unwrap();
        let scenario = Scenario {
            duration_s: 60.0,
            throttle_pct: Signal::constant(0.0),
            brake_nm: Signal::constant(0.0),
            grade_pct: Signal::constant(0.0),
            gear: None,
        };
        let mut rec = MemoryRecorder::default();
        let r = simulate(&model, &scenario, &RunOptions::default(), &mut rec).unwrap();
        let e = r.energy;
        assert!(e.limiter_j.abs() < 10.0, "limiter work {} J", e.limiter_j);
        assert!(e.limiter_warning().is_none());
        assert!(e.engine_work_j > 0.0, "engine work {} J", e.engine_work_j);
        let last = rec.samples.last().unwrap();
        let creep_kmh = last.vehicle_speed_kmh;
        assert!((3.0..10.0).contains(&creep_kmh), "creep {creep_kmh} km/h");
        // Settled: the engine near (below) its idle target, delivering positive torque.
        assert!(
            (700.0..800.0).contains(&last.engine_speed_rpm),
            "{} rpm",
            last.engine_speed_rpm
        );
        assert!(last.engine_torque_nm > 0.0, "{} N m", last.engine_torque_nm);
        assert!(last.acceleration_mps2.abs() < 0.01);
        assert!(rec.samples.iter().all(|s| s.engine_speed_rpm > 650.0));
    }

    /// Without the idle controller (the paper's engine alone) the clamp supplies the creep's
    /// energy, and the audit says so.
    #[test]
    fn seed_without_idle_control_warns_of_limiter_work() {
        use crate::scenario::{Scenario, Signal};
        use crate::simulation::{simulate, MemoryRecorder, Model, RunOptions};
        let mut c = seed();
        c.engine.idle = None;
        let model = Model::new(c).unwrap();
        let scenario = Scenario {
            duration_s: 60.0,
            throttle_pct: Signal::constant(0.0),
            brake_nm: Signal::constant(0.0),
            grade_pct: Signal::constant(0.0),
            gear: None,
        };
        let mut rec = MemoryRecorder::default();
        let r = simulate(&model, &scenario, &RunOptions::default(), &mut rec).unwrap();
        assert!(r.energy.limiter_j < -100e3, "{}", r.energy.limiter_j);
        let w = r.energy.limiter_warning().unwrap();
        assert!(w.contains("limiter supplied") && w.contains("kJ"), "{w}");
    }

    #[test]
    fn sldemo_conversions_are_exact_factors() {
        let s = sldemo();
        // 1000 rpm engine map at 100 % throttle, 800 rpm: 267 lbf ft.
        let t = s.engine.torque_map_nm.eval(100.0, 800.0);
        assert!((t - 267.0 * NM_PER_LBF_FT).abs() < 1e-12);
        // Iv -> kg m^2
        let j = s.vehicle.inertia();
        assert!(
            (j - 12.094_147_857_312_473 * NM_PER_LBF_FT * 30.0 / std::f64::consts::PI).abs() < 1e-9
        );
    }
}
