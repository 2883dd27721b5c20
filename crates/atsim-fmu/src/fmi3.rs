//! The FMI 3.0 C API (co-simulation) over [`Instance`]: every function of `fmi3Functions.h`
//! is exported; those of model exchange, scheduled execution, clocks and serialization return
//! `fmi3Error` with a logged message.
//!
//! Every function checks its pointers, runs inside `catch_unwind` (a panic becomes
//! `fmi3Fatal`, never an unwinding into the host) and reports an error through the importer's
//! `logMessage` callback. Errors and warnings always reach it (categories `logStatusError` and
//! `logStatusWarning` of `modelDescription.xml`, as FMPy's default `debug_logging=False` would
//! otherwise show a bare status 3); `loggingOn` switches debug messages only.
#![allow(non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]
// The functions' contract is the FMI 3.0 standard's: valid pointers to arrays of the lengths
// given, and an instance from `fmi3InstantiateCoSimulation`.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use atsim::VehicleConfig;

use crate::description::{instantiation_token, VEHICLE_RESOURCE};
use crate::instance::{Instance, Snapshot};

type Status = c_int;
const OK: Status = 0;
const WARNING: Status = 1;
const ERROR: Status = 3;
const FATAL: Status = 4;

type Inst = *mut c_void;
pub(crate) type Vr = u32;
type LogFn = Option<unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char)>;

/// What the importer gets as `fmi3Instance`.
struct Fmu {
    inst: Instance,
    log: LogFn,
    env: *mut c_void,
    logging: bool,
}

/// The log category of a message of `status` (those `modelDescription.xml` declares; a debug
/// message goes with the warnings').
pub(crate) fn category(status: Status) -> &'static CStr {
    if status >= ERROR {
        c"logStatusError"
    } else {
        c"logStatusWarning"
    }
}

/// Sends `message` to the importer's logger: always for a warning or an error, a debug
/// message (status OK) only when `debug` logging is on.
unsafe fn log_to(log: LogFn, env: *mut c_void, debug: bool, status: Status, message: &str) {
    if let (Some(f), true) = (log, debug || status >= WARNING) {
        let m = CString::new(message.replace('\0', " ")).unwrap_or_default();
        f(env, status, category(status).as_ptr(), m.as_ptr());
    }
}

/// Runs `f` on the instance; an error is logged and returned as `fmi3Error`, a panic as
/// `fmi3Fatal`.
/// The access to a kind of variable the FMU does not have: empty is fine, anything else is
/// an error naming `what` ("the FMU has no `what`").
pub(crate) fn none_of(n: usize, what: &str) -> Result<(), String> {
    match n {
        0 => Ok(()),
        _ => Err(format!("the FMU has no {what}")),
    }
}

unsafe fn with(inst: Inst, f: impl FnOnce(&mut Instance) -> Result<(), String>) -> Status {
    if inst.is_null() {
        return ERROR;
    }
    let fmu = &mut *(inst as *mut Fmu);
    let (log, env, logging) = (fmu.log, fmu.env, fmu.logging);
    match catch_unwind(AssertUnwindSafe(|| f(&mut fmu.inst))) {
        Ok(Ok(())) => OK,
        Ok(Err(m)) => {
            log_to(log, env, logging, ERROR, &m);
            ERROR
        }
        Err(_) => {
            log_to(log, env, logging, FATAL, "internal error (panic)");
            FATAL
        }
    }
}

/// The slices behind `(ptr, n)` pairs, checked for null and for `n_values == n_vr`.
pub(crate) unsafe fn arrays<'a, T>(
    vrs: *const Vr,
    n_vr: usize,
    values: *mut T,
    n_values: usize,
) -> Result<(&'a [Vr], &'a mut [T]), String> {
    if n_vr == 0 {
        return Ok((&[], &mut []));
    }
    if vrs.is_null() || values.is_null() {
        return Err("null valueReferences or values".into());
    }
    if n_values != n_vr {
        return Err(format!(
            "nValues {n_values} differs from nValueReferences {n_vr} (every variable is a scalar)"
        ));
    }
    Ok((
        std::slice::from_raw_parts(vrs, n_vr),
        std::slice::from_raw_parts_mut(values, n_values),
    ))
}

pub(crate) unsafe fn string(s: *const c_char) -> Option<String> {
    (!s.is_null()).then(|| CStr::from_ptr(s).to_string_lossy().into_owned())
}

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: Inst,
    logging_on: bool,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Status {
    if instance.is_null() {
        return ERROR;
    }
    (*(instance as *mut Fmu)).logging = logging_on;
    OK
}

/// Reads the vehicle from the resources and checks the token.
pub(crate) fn load(
    resource_path: Option<String>,
    token: Option<String>,
) -> Result<Instance, String> {
    let dir = resource_path.ok_or("the resource path is null: the FMU needs its resources")?;
    let path = std::path::Path::new(&dir).join(VEHICLE_RESOURCE);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read the vehicle {}: {e}", path.display()))?;
    let expected = instantiation_token(&text);
    match token {
        Some(t) if t == expected => {}
        t => {
            return Err(format!(
                "instantiationToken {:?} does not match this FMU's {expected} (a model \
                 description from another export?)",
                t.unwrap_or_default()
            ))
        }
    }
    let config = VehicleConfig::from_toml_str(&text, &path.display().to_string())
        .map_err(|e| e.to_string())?;
    Instance::new(config)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    _instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const Vr,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: LogFn,
    _intermediate_update: *const c_void,
) -> Inst {
    let r = catch_unwind(AssertUnwindSafe(|| {
        if event_mode_used {
            return Err("eventModeUsed: this FMU has no event mode (hasEventMode=false)".into());
        }
        load(string(resource_path), string(instantiation_token))
    }));
    match r {
        Ok(Ok(inst)) => Box::into_raw(Box::new(Fmu {
            inst,
            log: log_message,
            env: instance_environment,
            logging: logging_on,
        })) as Inst,
        Ok(Err(m)) => {
            log_to(log_message, instance_environment, logging_on, ERROR, &m);
            std::ptr::null_mut()
        }
        Err(_) => std::ptr::null_mut(),
    }
}

/// Logs `what` as not provided by this FMU (when an instance is given) and returns an error.
unsafe fn unsupported(instance: Inst, what: &str) -> Status {
    with(instance, |_| {
        Err(format!("{what} is not supported by this co-simulation FMU"))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    instance_environment: *mut c_void,
    log_message: LogFn,
) -> Inst {
    log_to(
        log_message,
        instance_environment,
        logging_on,
        ERROR,
        "model exchange is not supported: this is a co-simulation FMU",
    );
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    instance_environment: *mut c_void,
    log_message: LogFn,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> Inst {
    log_to(
        log_message,
        instance_environment,
        logging_on,
        ERROR,
        "scheduled execution is not supported: this is a co-simulation FMU",
    );
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(instance: Inst) {
    if !instance.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            drop(Box::from_raw(instance as *mut Fmu));
        }));
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: Inst,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> Status {
    with(instance, |i| {
        i.enter_initialization(start_time, stop_time_defined.then_some(stop_time))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: Inst) -> Status {
    with(instance, |i| i.exit_initialization())
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterEventMode(instance: Inst) -> Status {
    unsupported(instance, "EnterEventMode (hasEventMode=false)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(instance: Inst) -> Status {
    with(instance, |i| i.terminate())
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(instance: Inst) -> Status {
    with(instance, |i| i.reset())
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: Inst,
    vrs: *const Vr,
    n_vr: usize,
    values: *mut f64,
    n_values: usize,
) -> Status {
    with(instance, |i| {
        let (vrs, values) = arrays(vrs, n_vr, values, n_values)?;
        for (r, v) in vrs.iter().zip(values) {
            *v = i.get_f64(*r)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: Inst,
    vrs: *const Vr,
    n_vr: usize,
    values: *const f64,
    n_values: usize,
) -> Status {
    with(instance, |i| {
        let (vrs, values) = arrays(vrs, n_vr, values as *mut f64, n_values)?;
        for (r, v) in vrs.iter().zip(values.iter()) {
            i.set_f64(*r, *v)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt32(
    instance: Inst,
    vrs: *const Vr,
    n_vr: usize,
    values: *mut i32,
    n_values: usize,
) -> Status {
    with(instance, |i| {
        let (vrs, values) = arrays(vrs, n_vr, values, n_values)?;
        for (r, v) in vrs.iter().zip(values) {
            *v = i.get_i32(*r)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt32(
    instance: Inst,
    vrs: *const Vr,
    n_vr: usize,
    values: *const i32,
    n_values: usize,
) -> Status {
    with(instance, |i| {
        let (vrs, values) = arrays(vrs, n_vr, values as *mut i32, n_values)?;
        for (r, v) in vrs.iter().zip(values.iter()) {
            i.set_i32(*r, *v)?;
        }
        Ok(())
    })
}

/// Getters and setters of types the FMU has no variable of: fine for no variable, an error
/// for any value reference.
macro_rules! no_variables {
    ($($get:ident, $set:ident, $t:ty, $name:literal;)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            instance: Inst,
            _vrs: *const Vr,
            n_vr: usize,
            _values: *mut $t,
            _n_values: usize,
        ) -> Status {
            with(instance, |_| none_of(n_vr, &format!("{} variables", $name)))
        }

        #[no_mangle]
        pub unsafe extern "C" fn $set(
            instance: Inst,
            _vrs: *const Vr,
            n_vr: usize,
            _values: *const $t,
            _n_values: usize,
        ) -> Status {
            with(instance, |_| none_of(n_vr, &format!("{} variables", $name)))
        }
    )*};
}

no_variables! {
    fmi3GetFloat32, fmi3SetFloat32, f32, "Float32";
    fmi3GetInt8, fmi3SetInt8, i8, "Int8";
    fmi3GetUInt8, fmi3SetUInt8, u8, "UInt8";
    fmi3GetInt16, fmi3SetInt16, i16, "Int16";
    fmi3GetUInt16, fmi3SetUInt16, u16, "UInt16";
    fmi3GetUInt32, fmi3SetUInt32, u32, "UInt32";
    fmi3GetInt64, fmi3SetInt64, i64, "Int64";
    fmi3GetUInt64, fmi3SetUInt64, u64, "UInt64";
    fmi3GetBoolean, fmi3SetBoolean, bool, "Boolean";
    fmi3GetString, fmi3SetString, *const c_char, "String";
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    instance: Inst,
    _vrs: *const Vr,
    n_vr: usize,
    _value_sizes: *mut usize,
    _values: *mut *const u8,
    _n_values: usize,
) -> Status {
    with(instance, |_| none_of(n_vr, "Binary variables"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    instance: Inst,
    _vrs: *const Vr,
    n_vr: usize,
    _value_sizes: *const usize,
    _values: *const *const u8,
    _n_values: usize,
) -> Status {
    with(instance, |_| none_of(n_vr, "Binary variables"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetClock(
    instance: Inst,
    _vrs: *const Vr,
    n_vr: usize,
    _values: *mut bool,
) -> Status {
    with(instance, |_| none_of(n_vr, "clocks"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetClock(
    instance: Inst,
    _vrs: *const Vr,
    n_vr: usize,
    _values: *const bool,
) -> Status {
    with(instance, |_| none_of(n_vr, "clocks"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(
    instance: Inst,
    _vr: Vr,
    _n: *mut usize,
) -> Status {
    unsupported(instance, "GetNumberOfVariableDependencies")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetVariableDependencies(
    instance: Inst,
    _dependent: Vr,
    _element_indices_of_dependent: *mut usize,
    _independents: *mut Vr,
    _element_indices_of_independents: *mut usize,
    _dependency_kinds: *mut c_int,
    _n_dependencies: usize,
) -> Status {
    unsupported(instance, "GetVariableDependencies")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(instance: Inst, state: *mut *mut c_void) -> Status {
    with(instance, |i| {
        if state.is_null() {
            return Err("GetFMUState: null FMUState pointer".into());
        }
        if (*state).is_null() {
            *state = Box::into_raw(Box::new(i.snapshot())) as *mut c_void;
        } else {
            i.snapshot_into(&mut *(*state as *mut Snapshot));
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(instance: Inst, state: *mut c_void) -> Status {
    with(instance, |i| {
        if state.is_null() {
            return Err("SetFMUState: null FMUState".into());
        }
        i.restore(&*(state as *const Snapshot))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(instance: Inst, state: *mut *mut c_void) -> Status {
    with(instance, |_| {
        if !state.is_null() && !(*state).is_null() {
            drop(Box::from_raw(*state as *mut Snapshot));
            *state = std::ptr::null_mut();
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    instance: Inst,
    _state: *mut c_void,
    _size: *mut usize,
) -> Status {
    unsupported(
        instance,
        "serializing the FMU state (canSerializeFMUState=false)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    instance: Inst,
    _state: *mut c_void,
    _bytes: *mut u8,
    _size: usize,
) -> Status {
    unsupported(
        instance,
        "serializing the FMU state (canSerializeFMUState=false)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    instance: Inst,
    _bytes: *const u8,
    _size: usize,
    _state: *mut *mut c_void,
) -> Status {
    unsupported(
        instance,
        "serializing the FMU state (canSerializeFMUState=false)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetDirectionalDerivative(
    instance: Inst,
    _unknowns: *const Vr,
    _n_unknowns: usize,
    _knowns: *const Vr,
    _n_knowns: usize,
    _seed: *const f64,
    _n_seed: usize,
    _sensitivity: *mut f64,
    _n_sensitivity: usize,
) -> Status {
    unsupported(instance, "GetDirectionalDerivative")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetAdjointDerivative(
    instance: Inst,
    _unknowns: *const Vr,
    _n_unknowns: usize,
    _knowns: *const Vr,
    _n_knowns: usize,
    _seed: *const f64,
    _n_seed: usize,
    _sensitivity: *mut f64,
    _n_sensitivity: usize,
) -> Status {
    unsupported(instance, "GetAdjointDerivative")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterConfigurationMode(instance: Inst) -> Status {
    unsupported(
        instance,
        "EnterConfigurationMode (no structural parameters)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3ExitConfigurationMode(instance: Inst) -> Status {
    unsupported(instance, "ExitConfigurationMode (no structural parameters)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetIntervalDecimal(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _intervals: *mut f64,
    _qualifiers: *mut c_int,
) -> Status {
    unsupported(instance, "GetIntervalDecimal (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetIntervalFraction(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _counters: *mut u64,
    _resolutions: *mut u64,
    _qualifiers: *mut c_int,
) -> Status {
    unsupported(instance, "GetIntervalFraction (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetShiftDecimal(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _shifts: *mut f64,
) -> Status {
    unsupported(instance, "GetShiftDecimal (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetShiftFraction(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _counters: *mut u64,
    _resolutions: *mut u64,
) -> Status {
    unsupported(instance, "GetShiftFraction (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetIntervalDecimal(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _intervals: *const f64,
) -> Status {
    unsupported(instance, "SetIntervalDecimal (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetIntervalFraction(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _counters: *const u64,
    _resolutions: *const u64,
) -> Status {
    unsupported(instance, "SetIntervalFraction (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetShiftDecimal(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _shifts: *const f64,
) -> Status {
    unsupported(instance, "SetShiftDecimal (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetShiftFraction(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _counters: *const u64,
    _resolutions: *const u64,
) -> Status {
    unsupported(instance, "SetShiftFraction (no clocks)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(instance: Inst) -> Status {
    unsupported(instance, "EvaluateDiscreteStates")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
    instance: Inst,
    _discrete_states_need_update: *mut bool,
    _terminate_simulation: *mut bool,
    _nominals_changed: *mut bool,
    _values_changed: *mut bool,
    _next_event_time_defined: *mut bool,
    _next_event_time: *mut f64,
) -> Status {
    unsupported(instance, "UpdateDiscreteStates (hasEventMode=false)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(instance: Inst) -> Status {
    unsupported(instance, "model exchange (EnterContinuousTimeMode)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
    instance: Inst,
    _no_set_fmu_state_prior: bool,
    _enter_event_mode: *mut bool,
    _terminate_simulation: *mut bool,
) -> Status {
    unsupported(instance, "model exchange (CompletedIntegratorStep)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetTime(instance: Inst, _time: f64) -> Status {
    unsupported(instance, "model exchange (SetTime)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetContinuousStates(
    instance: Inst,
    _x: *const f64,
    _nx: usize,
) -> Status {
    unsupported(instance, "model exchange (SetContinuousStates)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
    instance: Inst,
    _dx: *mut f64,
    _nx: usize,
) -> Status {
    unsupported(instance, "model exchange (GetContinuousStateDerivatives)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetEventIndicators(
    instance: Inst,
    _indicators: *mut f64,
    _ni: usize,
) -> Status {
    unsupported(instance, "model exchange (GetEventIndicators)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStates(
    instance: Inst,
    _x: *mut f64,
    _nx: usize,
) -> Status {
    unsupported(instance, "model exchange (GetContinuousStates)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
    instance: Inst,
    _nominals: *mut f64,
    _nx: usize,
) -> Status {
    unsupported(instance, "model exchange (GetNominalsOfContinuousStates)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(instance: Inst, _n: *mut usize) -> Status {
    unsupported(instance, "model exchange (GetNumberOfEventIndicators)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(instance: Inst, _n: *mut usize) -> Status {
    unsupported(instance, "model exchange (GetNumberOfContinuousStates)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(instance: Inst) -> Status {
    with(instance, |i| match i.mode() {
        crate::instance::Mode::Step => Ok(()),
        m => Err(format!("EnterStepMode in mode {m:?}")),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetOutputDerivatives(
    instance: Inst,
    _vrs: *const Vr,
    _n_vr: usize,
    _orders: *const i32,
    _values: *mut f64,
    _n_values: usize,
) -> Status {
    unsupported(
        instance,
        "GetOutputDerivatives (maxOutputDerivativeOrder=0)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: Inst,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    let mut t_done = f64::NAN;
    let s = with(instance, |i| {
        let r = i.do_step(current_communication_point, communication_step_size);
        t_done = i.time_s();
        r
    });
    for p in [event_handling_needed, terminate_simulation, early_return] {
        if !p.is_null() {
            *p = false;
        }
    }
    if !last_successful_time.is_null() && t_done.is_finite() {
        *last_successful_time = t_done;
    }
    s
}

#[no_mangle]
pub unsafe extern "C" fn fmi3ActivateModelPartition(
    instance: Inst,
    _clock_reference: Vr,
    _activation_time: f64,
) -> Status {
    unsupported(instance, "scheduled execution (ActivateModelPartition)")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::vr;
    use std::sync::Mutex;

    static LOG: Mutex<Vec<String>> = Mutex::new(Vec::new());

    unsafe extern "C" fn logger(_env: *mut c_void, s: Status, _c: *const c_char, m: *const c_char) {
        let m = CStr::from_ptr(m).to_string_lossy().into_owned();
        LOG.lock().unwrap().push(format!("{s}: {m}"));
    }

    #[test]
    fn the_c_api_runs_steps_refuses_bad_inputs_and_rolls_back() {
        let dir = std::env::temp_dir().join(format!("atsim-fmu-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = atsim::preset::seed().to_toml(&[]);
        std::fs::write(dir.join(VEHICLE_RESOURCE), &text).unwrap();
        let token = CString::new(instantiation_token(&text)).unwrap();
        let res = CString::new(format!("{}/", dir.display())).unwrap();
        unsafe {
            let bad = fmi3InstantiateCoSimulation(
                c"x".as_ptr(),
                c"{wrong}".as_ptr(),
                res.as_ptr(),
                false,
                true,
                false,
                false,
                std::ptr::null(),
                0,
                std::ptr::null_mut(),
                Some(logger),
                std::ptr::null(),
            );
            assert!(bad.is_null());
            let i = fmi3InstantiateCoSimulation(
                c"x".as_ptr(),
                token.as_ptr(),
                res.as_ptr(),
                false,
                true,
                false,
                false,
                std::ptr::null(),
                0,
                std::ptr::null_mut(),
                Some(logger),
                std::ptr::null(),
            );
            assert!(!i.is_null());
            assert_eq!(
                fmi3EnterInitializationMode(i, false, 0.0, 0.0, false, 0.0),
                OK
            );
            assert_eq!(fmi3SetFloat64(i, &vr::THROTTLE, 1, &100.0, 1), OK);
            assert_eq!(fmi3ExitInitializationMode(i), OK);
            let mut flags = [false; 3];
            let mut last = 0.0;
            let step = |t: f64, flags: &mut [bool; 3], last: &mut f64| {
                let [a, b, c] = flags;
                fmi3DoStep(i, t, 0.5, false, a, b, c, last)
            };
            assert_eq!(step(0.0, &mut flags, &mut last), OK);
            assert_eq!(last, 0.5);
            let mut state = std::ptr::null_mut();
            assert_eq!(fmi3GetFMUState(i, &mut state), OK);
            assert_eq!(step(0.5, &mut flags, &mut last), OK);
            let mut v = [0.0; 2];
            assert_eq!(
                fmi3GetFloat64(
                    i,
                    [vr::VEHICLE_SPEED, vr::TIME].as_ptr(),
                    2,
                    v.as_mut_ptr(),
                    2
                ),
                OK
            );
            assert_eq!(v[1], 1.0);
            assert_eq!(fmi3SetFMUState(i, state), OK);
            assert_eq!(step(0.5, &mut flags, &mut last), OK);
            let mut w = [0.0; 2];
            fmi3GetFloat64(
                i,
                [vr::VEHICLE_SPEED, vr::TIME].as_ptr(),
                2,
                w.as_mut_ptr(),
                2,
            );
            assert_eq!(v, w);
            assert_eq!(fmi3FreeFMUState(i, &mut state), OK);
            assert!(state.is_null());
            LOG.lock().unwrap().clear();
            assert_eq!(fmi3SetFloat64(i, &vr::THROTTLE, 1, &f64::NAN, 1), ERROR);
            assert_eq!(fmi3SetFloat64(i, &vr::BRAKE, 1, &-3.0, 1), ERROR);
            assert_eq!(fmi3SetInt32(i, &vr::GEAR_COMMAND, 1, &7, 1), ERROR);
            let log = LOG.lock().unwrap().clone();
            assert_eq!(log.len(), 3, "{log:?}");
            assert!(log[0].contains("throttle_pct = NaN"), "{log:?}");
            assert!(log[1].contains("brake_nm = -3"), "{log:?}");
            assert_eq!(
                fmi3DoStep(
                    i,
                    1.0,
                    0.5,
                    false,
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut()
                ),
                OK
            );
            assert_eq!(
                fmi3GetFloat64(std::ptr::null_mut(), &vr::TIME, 1, v.as_mut_ptr(), 1),
                ERROR
            );
            assert_eq!(fmi3Terminate(i), OK);
            fmi3FreeInstance(i);
        }
        std::fs::remove_dir_all(dir).ok();
    }
}
