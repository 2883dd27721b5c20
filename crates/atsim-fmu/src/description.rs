//! The FMU's variables and its `modelDescription.xml` (FMI 3.0, co-simulation).
//!
//! Value references are fixed: 0 is time, 1..=4 the inputs, 10..=28 the outputs, 40..=44 the
//! tunable parameters. Every quantity is SI (speeds in rad/s with rpm as display unit, fuel in
//! kg with g as display unit); throttle and grade are in %, a unit with base factor 0.01. The
//! structural parameters (engine, converter and shift tables, ratios) are fixed at export: they
//! are the vehicle file in `resources/vehicle.toml`.

use atsim::simulation::{BRAKE_RANGE, GRADE_RANGE, THROTTLE_RANGE};
use atsim::solver::SolverConfig;
use atsim::VehicleConfig;

/// The FMU's model identifier: the binary is `binaries/<platform>/atsim.<so|dylib|dll>`.
pub const MODEL_IDENTIFIER: &str = "atsim";

/// The vehicle file in the FMU's resources.
pub const VEHICLE_RESOURCE: &str = "vehicle.toml";

/// FMI 3.0 platform tuple of the host this library was built for, with its library suffix.
pub const PLATFORM: Option<(&str, &str)> = if cfg!(all(target_os = "linux", target_arch = "x86_64"))
{
    Some(("x86_64-linux", "so"))
} else if cfg!(all(target_os = "linux", target_arch = "aarch64")) {
    Some(("aarch64-linux", "so"))
} else if cfg!(all(target_os = "macos", target_arch = "x86_64")) {
    Some(("x86_64-darwin", "dylib"))
} else if cfg!(all(target_os = "macos", target_arch = "aarch64")) {
    Some(("aarch64-darwin", "dylib"))
} else if cfg!(all(target_os = "windows", target_arch = "x86_64")) {
    Some(("x86_64-windows", "dll"))
} else {
    None
};

/// FMI 2.0 platform folder of the host (`binaries/<it>/`), when FMI 2.0 knows it.
pub const PLATFORM_FMI2: Option<&str> = if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
    Some("linux64")
} else if cfg!(all(target_os = "macos", target_arch = "x86_64")) {
    Some("darwin64")
} else if cfg!(all(target_os = "windows", target_arch = "x86_64")) {
    Some("win64")
} else {
    None
};

/// A variable's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// `Float64`.
    Float64,
    /// `Int32`.
    Int32,
}

/// A variable's causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Time.
    Independent,
    /// Set by the master before each step.
    Input,
    /// Read after each step.
    Output,
    /// A tunable parameter.
    Parameter,
}

/// Value references.
pub mod vr {
    /// Time, s.
    pub const TIME: u32 = 0;
    /// Throttle, %.
    pub const THROTTLE: u32 = 1;
    /// Brake torque at the wheels, N m.
    pub const BRAKE: u32 = 2;
    /// Grade, %.
    pub const GRADE: u32 = 3;
    /// Commanded gear (0: the shift map).
    pub const GEAR_COMMAND: u32 = 4;
    /// Vehicle speed, m/s.
    pub const VEHICLE_SPEED: u32 = 10;
    /// Acceleration, m/s^2.
    pub const ACCELERATION: u32 = 11;
    /// Distance, m.
    pub const DISTANCE: u32 = 12;
    /// Engine speed, rad/s.
    pub const ENGINE_SPEED: u32 = 13;
    /// Turbine speed, rad/s.
    pub const TURBINE_SPEED: u32 = 14;
    /// Engine torque, N m.
    pub const ENGINE_TORQUE: u32 = 15;
    /// Impeller torque, N m.
    pub const IMPELLER_TORQUE: u32 = 16;
    /// Turbine torque, N m.
    pub const TURBINE_TORQUE: u32 = 17;
    /// Traction torque at the wheels, N m.
    pub const TRACTION_TORQUE: u32 = 18;
    /// Fuel rate, kg/s.
    pub const FUEL_RATE: u32 = 19;
    /// Fuel burnt, kg.
    pub const FUEL_MASS: u32 = 20;
    /// Converter speed ratio.
    pub const SPEED_RATIO: u32 = 21;
    /// Lock-up clutch torque, N m.
    pub const LOCKUP_TORQUE: u32 = 22;
    /// Engaged gear clutch torque, N m.
    pub const GEAR_CLUTCH_TORQUE: u32 = 23;
    /// On-coming clutch torque, N m.
    pub const ONCOMING_CLUTCH_TORQUE: u32 = 24;
    /// Gear engaged.
    pub const GEAR: u32 = 25;
    /// Shift phase (0 in gear, 1 torque phase, 2 inertia phase).
    pub const SHIFT_PHASE: u32 = 26;
    /// Gear changes so far.
    pub const SHIFT_COUNT: u32 = 27;
    /// When the last gear change started, s.
    pub const LAST_SHIFT_TIME: u32 = 28;
    /// Vehicle mass, kg.
    pub const MASS: u32 = 40;
    /// Road-load scale.
    pub const ROAD_LOAD_SCALE: u32 = 41;
    /// Final drive ratio.
    pub const FINAL_DRIVE: u32 = 42;
    /// Shift-map speed scale.
    pub const SHIFT_SPEED_SCALE: u32 = 43;
    /// The solver's relative tolerance (adaptive) or step (fixed-step), 1 or s.
    pub const SOLVER: u32 = 44;
}

/// One variable of the description.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Value reference.
    pub vr: u32,
    /// Name.
    pub name: &'static str,
    /// Type.
    pub ty: Type,
    /// Causality.
    pub causality: Causality,
    /// Unit (a `UnitDefinitions` entry), if any.
    pub unit: Option<&'static str>,
    /// Display unit, if any.
    pub display_unit: Option<&'static str>,
    /// What it is.
    pub description: String,
    /// Start value (inputs and parameters).
    pub start: Option<f64>,
    /// Range.
    pub min: Option<f64>,
    /// Range.
    pub max: Option<f64>,
}

/// The tunable parameters' values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tunables {
    /// Vehicle mass, kg.
    pub mass_kg: f64,
    /// Factor on the road load (drag and rolling resistance, or the coast-down coefficients).
    pub road_load_scale: f64,
    /// Final drive ratio.
    pub final_drive_ratio: f64,
    /// Factor on every speed of the shift map.
    pub shift_speed_scale: f64,
    /// `rtol` of an adaptive solver, or `step_s` of the fixed-step one.
    pub solver: f64,
}

impl Tunables {
    /// The values of `config` (scales 1).
    pub fn of(config: &VehicleConfig) -> Tunables {
        Tunables {
            mass_kg: config.vehicle.mass_kg,
            road_load_scale: 1.0,
            final_drive_ratio: config.gearbox.final_drive_ratio,
            shift_speed_scale: 1.0,
            solver: match config.solver {
                SolverConfig::FixedDormandPrince { step_s } => step_s,
                SolverConfig::AdaptiveDormandPrince { rtol, .. }
                | SolverConfig::Rosenbrock { rtol, .. } => rtol,
            },
        }
    }

    /// `base` with these values.
    pub fn apply(&self, base: &VehicleConfig) -> VehicleConfig {
        use atsim::vehicle::RoadLoad;
        let mut c = base.clone();
        c.vehicle.mass_kg = self.mass_kg;
        let k = self.road_load_scale;
        match &mut c.vehicle.road_load {
            RoadLoad::Physical {
                drag_area_m2,
                rolling_coefficient,
                ..
            } => {
                *drag_area_m2 *= k;
                *rolling_coefficient *= k;
            }
            RoadLoad::Coastdown {
                f0_n,
                f1_n_per_mps,
                f2_n_per_mps2,
            } => {
                *f0_n *= k;
                *f1_n_per_mps *= k;
                *f2_n_per_mps2 *= k;
            }
        }
        c.gearbox.final_drive_ratio = self.final_drive_ratio;
        let s = self.shift_speed_scale;
        for row in c
            .shift
            .upshift_speed_mps
            .iter_mut()
            .chain(c.shift.downshift_speed_mps.iter_mut())
        {
            for v in row {
                *v *= s;
            }
        }
        match &mut c.solver {
            SolverConfig::FixedDormandPrince { step_s } => *step_s = self.solver,
            SolverConfig::AdaptiveDormandPrince { rtol, .. }
            | SolverConfig::Rosenbrock { rtol, .. } => *rtol = self.solver,
        }
        c
    }

    /// The value of parameter `vr`.
    pub fn get(&self, vr: u32) -> Option<f64> {
        Some(match vr {
            vr::MASS => self.mass_kg,
            vr::ROAD_LOAD_SCALE => self.road_load_scale,
            vr::FINAL_DRIVE => self.final_drive_ratio,
            vr::SHIFT_SPEED_SCALE => self.shift_speed_scale,
            vr::SOLVER => self.solver,
            _ => return None,
        })
    }

    /// Sets parameter `vr`; false when `vr` is not a parameter.
    pub fn set(&mut self, vr: u32, v: f64) -> bool {
        match vr {
            vr::MASS => self.mass_kg = v,
            vr::ROAD_LOAD_SCALE => self.road_load_scale = v,
            vr::FINAL_DRIVE => self.final_drive_ratio = v,
            vr::SHIFT_SPEED_SCALE => self.shift_speed_scale = v,
            vr::SOLVER => self.solver = v,
            _ => return false,
        }
        true
    }
}

/// Every variable of the FMU of `config`.
pub fn variables(config: &VehicleConfig) -> Vec<Variable> {
    let gears = config.gearbox.gear_count();
    let t = Tunables::of(config);
    let v = |vr, name, ty, causality, unit: Option<&'static str>, description: &str| Variable {
        vr,
        name,
        ty,
        causality,
        unit,
        display_unit: None,
        description: description.to_string(),
        start: None,
        min: None,
        max: None,
    };
    use Causality::{Independent, Input, Output, Parameter};
    use Type::{Float64, Int32};
    let out = |vr, name, unit, d: &str| v(vr, name, Float64, Output, Some(unit), d);
    let range = |mut x: Variable, start: f64, min: Option<f64>, max: Option<f64>| {
        x.start = Some(start);
        x.min = min;
        x.max = max;
        x
    };
    let display = |mut x: Variable, d: &'static str| {
        x.display_unit = Some(d);
        x
    };
    let (solver_name, solver_unit, solver_desc, solver_range) = match config.solver {
        SolverConfig::FixedDormandPrince { .. } => (
            "solver_step_s",
            Some("s"),
            "Step of the fixed-step Dormand-Prince integrator inside each communication step",
            (atsim::solver::MIN_STEP_S, atsim::solver::MAX_FIXED_STEP_S),
        ),
        _ => (
            "solver_rtol",
            Some("1"),
            "Relative tolerance of the adaptive integrator inside each communication step",
            (1e-12, atsim::solver::MAX_TOLERANCE),
        ),
    };
    vec![
        v(vr::TIME, "time", Float64, Independent, Some("s"), "Simulation time"),
        range(
            v(vr::THROTTLE, "throttle_pct", Float64, Input, Some("%"), "Throttle (accelerator pedal), held over each communication step"),
            0.0,
            Some(THROTTLE_RANGE.min),
            Some(THROTTLE_RANGE.max),
        ),
        range(
            v(vr::BRAKE, "brake_nm", Float64, Input, Some("N.m"), "Brake torque demanded at the wheels"),
            0.0,
            Some(BRAKE_RANGE.min),
            Some(BRAKE_RANGE.max),
        ),
        range(
            v(vr::GRADE, "grade_pct", Float64, Input, Some("%"), "Road grade, + uphill"),
            0.0,
            Some(GRADE_RANGE.min),
            Some(GRADE_RANGE.max),
        ),
        range(
            v(vr::GEAR_COMMAND, "gear_command", Int32, Input, None, "Commanded gear for an external TCU: 0 lets atsim's shift map choose, 1..n selects that gear (changed at the next shift-controller tick)"),
            0.0,
            Some(0.0),
            Some(gears as f64),
        ),
        display(out(vr::VEHICLE_SPEED, "vehicle_speed_mps", "m/s", "Vehicle speed"), "km/h"),
        out(vr::ACCELERATION, "acceleration_mps2", "m/s2", "Vehicle acceleration"),
        out(vr::DISTANCE, "distance_m", "m", "Distance travelled"),
        display(out(vr::ENGINE_SPEED, "engine_speed_rad_s", "rad/s", "Engine (and pump) speed"), "rpm"),
        display(out(vr::TURBINE_SPEED, "turbine_speed_rad_s", "rad/s", "Turbine speed"), "rpm"),
        out(vr::ENGINE_TORQUE, "engine_torque_nm", "N.m", "Engine torque"),
        out(vr::IMPELLER_TORQUE, "impeller_torque_nm", "N.m", "Pump (impeller) torque of the converter"),
        out(vr::TURBINE_TORQUE, "turbine_torque_nm", "N.m", "Turbine torque of the converter"),
        out(vr::TRACTION_TORQUE, "traction_torque_nm", "N.m", "Torque delivered to the wheels by the driveline"),
        display(out(vr::FUEL_RATE, "fuel_rate_kg_s", "kg/s", "Fuel mass rate (0 without a fuel map)"), "g/s"),
        display(out(vr::FUEL_MASS, "fuel_mass_kg", "kg", "Fuel burnt since the start"), "g"),
        out(vr::SPEED_RATIO, "speed_ratio", "1", "Converter speed ratio (turbine / pump speed)"),
        out(vr::LOCKUP_TORQUE, "lockup_torque_nm", "N.m", "Torque carried by the lock-up clutch"),
        out(vr::GEAR_CLUTCH_TORQUE, "gear_clutch_nm", "N.m", "Torque of the engaged gear's clutch (the off-going one in a shift), at the turbine shaft"),
        out(vr::ONCOMING_CLUTCH_TORQUE, "oncoming_clutch_nm", "N.m", "Torque of the on-coming clutch during a clutch-to-clutch shift"),
        v(vr::GEAR, "gear", Int32, Output, None, "Gear engaged (the off-going one during a shift)"),
        v(vr::SHIFT_PHASE, "shift_phase", Int32, Output, None, "0 in gear, 1 torque phase (the off-going clutch still holds), 2 inertia phase"),
        v(vr::SHIFT_COUNT, "shift_count", Int32, Output, None, "Gear changes started since the start"),
        out(vr::LAST_SHIFT_TIME, "last_shift_time_s", "s", "When the last gear change was commanded (a shift-controller tick; 0 before the first)"),
        range(
            v(vr::MASS, "mass_kg", Float64, Parameter, Some("kg"), "Translating vehicle mass"),
            t.mass_kg,
            Some(atsim::vehicle::MASS_RANGE_KG.0),
            Some(atsim::vehicle::MASS_RANGE_KG.1),
        ),
        range(
            v(vr::ROAD_LOAD_SCALE, "road_load_scale", Float64, Parameter, Some("1"), "Factor on the vehicle file's road load (drag and rolling resistance, or the coast-down coefficients)"),
            1.0,
            Some(0.0),
            None,
        ),
        range(
            v(vr::FINAL_DRIVE, "final_drive_ratio", Float64, Parameter, Some("1"), "Final drive ratio"),
            t.final_drive_ratio,
            Some(atsim::powertrain::gearbox::MIN_RATIO),
            Some(atsim::powertrain::gearbox::MAX_RATIO),
        ),
        range(
            v(vr::SHIFT_SPEED_SCALE, "shift_speed_scale", Float64, Parameter, Some("1"), "Factor on every vehicle speed of the shift map (up- and downshift tables)"),
            1.0,
            Some(0.1),
            Some(10.0),
        ),
        range(
            v(vr::SOLVER, solver_name, Float64, Parameter, solver_unit, solver_desc),
            t.solver,
            Some(solver_range.0),
            Some(solver_range.1),
        ),
    ]
}

/// The instantiation token of the FMU of the vehicle file `vehicle_toml`: a digest of the file
/// and of this library's version, in GUID form.
pub fn instantiation_token(vehicle_toml: &str) -> String {
    // FNV-1a, two lanes (64 bits each) with different offsets.
    let fnv = |offset: u64| {
        let mut h = offset;
        for b in vehicle_toml
            .bytes()
            .chain(env!("CARGO_PKG_VERSION").bytes())
        {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    };
    let (a, b) = (fnv(0xcbf2_9ce4_8422_2325), fnv(0x6c62_272e_07bb_0142));
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            c if (c as u32) < 0x20 && c != '\t' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// A number as XML writes it (shortest round-trip form).
fn num(v: f64) -> String {
    format!("{v:?}")
}

/// A unit: name, base-unit exponents and factor (XML attributes), display units and factors.
type UnitDef = (&'static str, &'static str, &'static [(&'static str, f64)]);

/// The units used by the variables.
const UNITS: &[UnitDef] = &[
    ("s", r#"s="1""#, &[]),
    ("%", r#"factor="0.01""#, &[]),
    ("1", "", &[]),
    ("N.m", r#"kg="1" m="2" s="-2""#, &[]),
    ("m/s", r#"m="1" s="-1""#, &[("km/h", 3.6)]),
    ("m/s2", r#"m="1" s="-2""#, &[]),
    ("m", r#"m="1""#, &[]),
    (
        "rad/s",
        r#"s="-1" rad="1""#,
        &[("rpm", 30.0 / std::f64::consts::PI)],
    ),
    ("kg/s", r#"kg="1" s="-1""#, &[("g/s", 1000.0)]),
    ("kg", r#"kg="1""#, &[("g", 1000.0)]),
];

/// The model's description text (both FMI versions).
fn model_text(config: &VehicleConfig, source: &str) -> String {
    format!(
        "atsim automatic-transmission powertrain (engine, torque converter with lock-up, \
         gearbox and shift control, driveline, vehicle) of '{}': {}. Vehicle from {source}; \
         every parameter and where it comes from is in resources/{VEHICLE_RESOURCE}. \
         Each doStep integrates with atsim's own solver ({solver}), clutch events and \
         shift-controller ticks, inputs held over the step.",
        config.name,
        config.description,
        solver = match config.solver {
            SolverConfig::FixedDormandPrince { .. } => "fixed-step Dormand-Prince",
            SolverConfig::AdaptiveDormandPrince { .. } => "adaptive Dormand-Prince 5(4)",
            SolverConfig::Rosenbrock { .. } => "Rosenbrock ROS34PW2",
        }
    )
}

/// `UnitDefinitions` and `LogCategories` (the same in both versions) and the default
/// experiment.
fn units_and_categories(x: &mut String) {
    x.push_str("  <UnitDefinitions>\n");
    for (name, base, displays) in UNITS {
        x.push_str(&format!("    <Unit name=\"{}\">\n", xml_escape(name)));
        let sep = if base.is_empty() { "" } else { " " };
        x.push_str(&format!("      <BaseUnit{sep}{base}/>\n"));
        for (d, f) in *displays {
            x.push_str(&format!(
                "      <DisplayUnit name=\"{}\" factor=\"{}\"/>\n",
                xml_escape(d),
                num(*f)
            ));
        }
        x.push_str("    </Unit>\n");
    }
    x.push_str("  </UnitDefinitions>\n");
}

fn log_categories(x: &mut String) {
    x.push_str(
        "  <LogCategories>\n    <Category name=\"logStatusError\" description=\"Errors: bad \
         inputs or parameters, calls out of sequence, integration failures\"/>\n    \
         <Category name=\"logStatusWarning\" description=\"Warnings\"/>\n  </LogCategories>\n",
    );
    x.push_str("  <DefaultExperiment startTime=\"0\" stopTime=\"30\" stepSize=\"0.01\"/>\n");
}

/// `(causality, variability)` attribute values.
fn kinds(v: &Variable) -> (&'static str, &'static str) {
    match (v.causality, v.ty) {
        (Causality::Independent, _) => ("independent", "continuous"),
        (Causality::Parameter, _) => ("parameter", "tunable"),
        (Causality::Input, Type::Float64) => ("input", "continuous"),
        (Causality::Output, Type::Float64) => ("output", "continuous"),
        (Causality::Input, Type::Int32) => ("input", "discrete"),
        (Causality::Output, Type::Int32) => ("output", "discrete"),
    }
}

/// ` unit=".." displayUnit=".." min=".." max=".." start=".."` of a variable.
fn value_attributes(v: &Variable, with_unit: bool) -> String {
    let mut x = String::new();
    if with_unit {
        if let Some(u) = v.unit {
            x.push_str(&format!(" unit=\"{}\"", xml_escape(u)));
        }
        if let Some(u) = v.display_unit {
            x.push_str(&format!(" displayUnit=\"{}\"", xml_escape(u)));
        }
    }
    let fmt = |f: f64| match v.ty {
        Type::Float64 => num(f),
        Type::Int32 => format!("{}", f as i64),
    };
    if let Some(m) = v.min {
        x.push_str(&format!(" min=\"{}\"", fmt(m)));
    }
    if let Some(m) = v.max {
        x.push_str(&format!(" max=\"{}\"", fmt(m)));
    }
    if let Some(s) = v.start {
        x.push_str(&format!(" start=\"{}\"", fmt(s)));
    }
    x
}

/// `modelDescription.xml` (FMI 3.0) of the FMU of `config`, whose vehicle file (the FMU's
/// resource) is `vehicle_toml`; `source` says where the vehicle came from (a preset's name or a
/// file).
pub fn model_description(config: &VehicleConfig, vehicle_toml: &str, source: &str) -> String {
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(&format!(
        "<fmiModelDescription\n  fmiVersion=\"3.0\"\n  modelName=\"atsim {}\"\n  \
         instantiationToken=\"{}\"\n  description=\"{}\"\n  author=\"atsim\"\n  \
         version=\"{}\"\n  license=\"MIT\"\n  generationTool=\"atsim {} (atsim fmu)\"\n  \
         variableNamingConvention=\"flat\">\n",
        xml_escape(&config.name),
        instantiation_token(vehicle_toml),
        xml_escape(&model_text(config, source)),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    ));
    x.push_str(&format!(
        "  <CoSimulation\n    modelIdentifier=\"{MODEL_IDENTIFIER}\"\n    \
         canHandleVariableCommunicationStepSize=\"true\"\n    canGetAndSetFMUState=\"true\"\n    \
         canSerializeFMUState=\"false\"\n    canBeInstantiatedOnlyOncePerProcess=\"false\"\n    \
         hasEventMode=\"false\"/>\n"
    ));
    units_and_categories(&mut x);
    log_categories(&mut x);
    x.push_str("  <ModelVariables>\n");
    let vars = variables(config);
    for v in &vars {
        let ty = match v.ty {
            Type::Float64 => "Float64",
            Type::Int32 => "Int32",
        };
        let (causality, variability) = kinds(v);
        x.push_str(&format!(
            "    <{ty} name=\"{}\" valueReference=\"{}\" causality=\"{causality}\" \
             variability=\"{variability}\" description=\"{}\"{}/>\n",
            v.name,
            v.vr,
            xml_escape(&v.description),
            value_attributes(v, true)
        ));
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    for v in vars.iter().filter(|v| v.causality == Causality::Output) {
        x.push_str(&format!("    <Output valueReference=\"{}\"/>\n", v.vr));
    }
    for v in vars.iter().filter(|v| v.causality == Causality::Output) {
        x.push_str(&format!(
            "    <InitialUnknown valueReference=\"{}\"/>\n",
            v.vr
        ));
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

/// `modelDescription.xml` (FMI 2.0) of the same FMU: the same variables (time is implicit in
/// FMI 2.0), `Real` for `Float64` and `Integer` for `Int32`.
pub fn model_description_fmi2(config: &VehicleConfig, vehicle_toml: &str, source: &str) -> String {
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(&format!(
        "<fmiModelDescription\n  fmiVersion=\"2.0\"\n  modelName=\"atsim {}\"\n  \
         guid=\"{}\"\n  description=\"{}\"\n  author=\"atsim\"\n  version=\"{}\"\n  \
         license=\"MIT\"\n  generationTool=\"atsim {} (atsim fmu)\"\n  \
         variableNamingConvention=\"flat\"\n  numberOfEventIndicators=\"0\">\n",
        xml_escape(&config.name),
        instantiation_token(vehicle_toml),
        xml_escape(&model_text(config, source)),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    ));
    x.push_str(&format!(
        "  <CoSimulation\n    modelIdentifier=\"{MODEL_IDENTIFIER}\"\n    \
         canHandleVariableCommunicationStepSize=\"true\"\n    canGetAndSetFMUstate=\"true\"\n    \
         canSerializeFMUstate=\"false\"\n    canNotUseMemoryManagementFunctions=\"true\"/>\n"
    ));
    units_and_categories(&mut x);
    log_categories(&mut x);
    x.push_str("  <ModelVariables>\n");
    let vars: Vec<Variable> = variables(config)
        .into_iter()
        .filter(|v| v.causality != Causality::Independent)
        .collect();
    for v in &vars {
        let (causality, variability) = kinds(v);
        let (ty, with_unit) = match v.ty {
            Type::Float64 => ("Real", true),
            Type::Int32 => ("Integer", false),
        };
        x.push_str(&format!(
            "    <ScalarVariable name=\"{}\" valueReference=\"{}\" causality=\"{causality}\" \
             variability=\"{variability}\" description=\"{}\">\n      <{ty}{}/>\n    \
             </ScalarVariable>\n",
            v.name,
            v.vr,
            xml_escape(&v.description),
            value_attributes(v, with_unit)
        ));
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    let outputs: Vec<usize> = (0..vars.len())
        .filter(|&i| vars[i].causality == Causality::Output)
        .collect();
    for i in &outputs {
        x.push_str(&format!("      <Unknown index=\"{}\"/>\n", i + 1));
    }
    x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for i in &outputs {
        x.push_str(&format!("      <Unknown index=\"{}\"/>\n", i + 1));
    }
    x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use atsim::preset;

    #[test]
    fn value_references_are_unique_and_known_to_the_tunables() {
        let vars = variables(&preset::seed());
        let mut vrs: Vec<u32> = vars.iter().map(|v| v.vr).collect();
        vrs.sort_unstable();
        vrs.dedup();
        assert_eq!(vrs.len(), vars.len());
        let t = Tunables::of(&preset::seed());
        for v in vars.iter().filter(|v| v.causality == Causality::Parameter) {
            assert_eq!(t.get(v.vr), v.start, "{}", v.name);
        }
    }

    #[test]
    fn tunables_of_a_config_give_it_back() {
        for name in ["seed", "sldemo", "compact"] {
            let c = preset::by_name(name).unwrap();
            assert_eq!(Tunables::of(&c).apply(&c), c, "{name}");
        }
        let c = preset::seed();
        let mut t = Tunables::of(&c);
        t.set(vr::SHIFT_SPEED_SCALE, 2.0);
        t.set(vr::MASS, 2000.0);
        let d = t.apply(&c);
        assert_eq!(d.vehicle.mass_kg, 2000.0);
        assert_eq!(
            d.shift.upshift_speed_mps[0][0],
            2.0 * c.shift.upshift_speed_mps[0][0]
        );
    }

    #[test]
    fn the_description_names_every_variable_with_a_defined_unit() {
        let c = preset::seed();
        let toml = c.to_toml(&[]);
        let x = model_description(&c, &toml, "preset seed");
        for v in variables(&c) {
            assert!(x.contains(&format!("name=\"{}\"", v.name)), "{}", v.name);
            if let Some(u) = v.unit {
                assert!(
                    x.contains(&format!("<Unit name=\"{}\">", xml_escape(u))),
                    "{u}"
                );
            }
        }
        assert!(x.contains(&instantiation_token(&toml)));
        assert_ne!(instantiation_token(&toml), instantiation_token("other"));
        // Every input states the range the FMU accepts (the brake's is a scenario file's).
        for (name, range) in [
            ("throttle_pct", "min=\"0.0\" max=\"100.0\""),
            ("brake_nm", "min=\"0.0\" max=\"100000.0\""),
            ("grade_pct", "min=\"-100.0\" max=\"100.0\""),
        ] {
            let at = x.find(&format!("name=\"{name}\"")).unwrap();
            let line = &x[at..at + x[at..].find('>').unwrap()];
            assert!(line.contains(range), "{line}");
        }
    }
}
