//! The FMI 2.0 co-simulation C API over [`Instance`] (the same library as FMI 3.0: the
//! `fmi2*` symbols serve an FMU whose description is FMI 2.0).
//!
//! As in `fmi3`: pointers are checked, every call runs inside `catch_unwind` (a panic is
//! `fmi2Fatal`), and an error is `fmi2Error` with a message through the importer's logger
//! (the logger's message is a printf format: `%` is written `%%`, and no argument follows).
//! Errors and warnings always reach the logger (categories `logStatusError` and
//! `logStatusWarning` of `modelDescription.xml`); `loggingOn` switches debug messages only.
#![allow(non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::fmi3::{arrays, category, load, none_of, string, Vr};
use crate::instance::{Instance, Snapshot};

type Status = c_int;
const OK: Status = 0;
const WARNING: Status = 1;
const ERROR: Status = 3;
const FATAL: Status = 4;
type Comp = *mut c_void;
type Logger = Option<
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...),
>;

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    logger: Logger,
    allocate_memory: *const c_void,
    free_memory: *const c_void,
    step_finished: *const c_void,
    component_environment: *mut c_void,
}

struct Fmu2 {
    inst: Instance,
    name: CString,
    logger: Logger,
    env: *mut c_void,
    logging: bool,
    start_s: f64,
    /// `fmi2SetupExperiment`'s stop time, when defined.
    stop_s: Option<f64>,
}

/// Sends `m` to the importer's logger: always for a warning or an error, a debug message
/// (status OK) only when `debug` logging is on.
unsafe fn log_to(
    logger: Logger,
    env: *mut c_void,
    name: &CString,
    debug: bool,
    s: Status,
    m: &str,
) {
    if let (Some(f), true) = (logger, debug || s >= WARNING) {
        let m = CString::new(m.replace('\0', " ").replace('%', "%%")).unwrap_or_default();
        f(env, name.as_ptr(), s, category(s).as_ptr(), m.as_ptr());
    }
}

unsafe fn with(c: Comp, f: impl FnOnce(&mut Fmu2) -> Result<(), String>) -> Status {
    if c.is_null() {
        return ERROR;
    }
    let fmu = &mut *(c as *mut Fmu2);
    match catch_unwind(AssertUnwindSafe(|| f(fmu))) {
        Ok(Ok(())) => OK,
        Ok(Err(m)) => {
            log_to(fmu.logger, fmu.env, &fmu.name, fmu.logging, ERROR, &m);
            ERROR
        }
        Err(_) => {
            log_to(
                fmu.logger,
                fmu.env,
                &fmu.name,
                fmu.logging,
                FATAL,
                "internal error (panic)",
            );
            FATAL
        }
    }
}

unsafe fn unsupported(c: Comp, what: &str) -> Status {
    with(c, |_| {
        Err(format!("{what} is not supported by this co-simulation FMU"))
    })
}

/// The folder of a `file:` URI (`file:///a/b%20c` -> `/a/b c`).
fn uri_path(uri: &str) -> String {
    let rest = uri
        .strip_prefix("file://")
        .or_else(|| uri.strip_prefix("file:"))
        .unwrap_or(uri);
    let rest = match rest.strip_prefix("localhost") {
        Some(r) if r.starts_with('/') => r,
        _ => rest,
    };
    // A Windows drive letter: file:///C:/x -> C:/x.
    let rest = match rest.as_bytes() {
        [b'/', _, b':', ..] => &rest[1..],
        _ => rest,
    };
    let b = rest.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match (
            b[i],
            b.get(i + 1).and_then(|&c| hex(c)),
            b.get(i + 2).and_then(|&c| hex(c)),
        ) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, _, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Comp,
    logging_on: c_int,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    with(c, |f| {
        f.logging = logging_on != 0;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> Comp {
    let (logger, env) = match functions.as_ref() {
        Some(f) => (f.logger, f.component_environment),
        None => (None, std::ptr::null_mut()),
    };
    let name = CString::new(string(instance_name).unwrap_or_default()).unwrap_or_default();
    let on = logging_on != 0;
    let r = catch_unwind(AssertUnwindSafe(|| {
        if fmu_type != 1 {
            return Err("model exchange is not supported: this is a co-simulation FMU".into());
        }
        load(
            string(resource_location).map(|u| uri_path(&u)),
            string(guid),
        )
    }));
    match r {
        Ok(Ok(inst)) => Box::into_raw(Box::new(Fmu2 {
            inst,
            name,
            logger,
            env,
            logging: on,
            start_s: 0.0,
            stop_s: None,
        })) as Comp,
        Ok(Err(m)) => {
            log_to(logger, env, &name, on, ERROR, &m);
            std::ptr::null_mut()
        }
        Err(_) => std::ptr::null_mut(),
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Comp) {
    if !c.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(c as *mut Fmu2))));
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Comp,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: c_int,
    stop_time: f64,
) -> Status {
    with(c, |f| {
        if !start_time.is_finite() {
            return Err(format!("startTime {start_time} must be a finite number"));
        }
        f.start_s = start_time;
        f.stop_s = (stop_time_defined != 0).then_some(stop_time);
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Comp) -> Status {
    with(c, |f| f.inst.enter_initialization(f.start_s, f.stop_s))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Comp) -> Status {
    with(c, |f| f.inst.exit_initialization())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Comp) -> Status {
    with(c, |f| f.inst.terminate())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Comp) -> Status {
    with(c, |f| {
        f.start_s = 0.0;
        f.stop_s = None;
        f.inst.reset()
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Comp,
    vrs: *const Vr,
    n: usize,
    values: *mut f64,
) -> Status {
    with(c, |f| {
        let (vrs, values) = arrays(vrs, n, values, n)?;
        for (r, v) in vrs.iter().zip(values) {
            *v = f.inst.get_f64(*r)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Comp,
    vrs: *const Vr,
    n: usize,
    values: *const f64,
) -> Status {
    with(c, |f| {
        let (vrs, values) = arrays(vrs, n, values as *mut f64, n)?;
        for (r, v) in vrs.iter().zip(values.iter()) {
            f.inst.set_f64(*r, *v)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Comp,
    vrs: *const Vr,
    n: usize,
    values: *mut c_int,
) -> Status {
    with(c, |f| {
        let (vrs, values) = arrays(vrs, n, values, n)?;
        for (r, v) in vrs.iter().zip(values) {
            *v = f.inst.get_i32(*r)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Comp,
    vrs: *const Vr,
    n: usize,
    values: *const c_int,
) -> Status {
    with(c, |f| {
        let (vrs, values) = arrays(vrs, n, values as *mut c_int, n)?;
        for (r, v) in vrs.iter().zip(values.iter()) {
            f.inst.set_i32(*r, *v)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Comp,
    _vrs: *const Vr,
    n: usize,
    _values: *mut c_int,
) -> Status {
    with(c, |_| none_of(n, "Boolean variables"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Comp,
    _vrs: *const Vr,
    n: usize,
    _values: *const c_int,
) -> Status {
    with(c, |_| none_of(n, "Boolean variables"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Comp,
    _vrs: *const Vr,
    n: usize,
    _values: *mut *const c_char,
) -> Status {
    with(c, |_| none_of(n, "String variables"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Comp,
    _vrs: *const Vr,
    n: usize,
    _values: *const *const c_char,
) -> Status {
    with(c, |_| none_of(n, "String variables"))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Comp, state: *mut *mut c_void) -> Status {
    with(c, |f| {
        if state.is_null() {
            return Err("GetFMUstate: null FMUstate pointer".into());
        }
        if (*state).is_null() {
            *state = Box::into_raw(Box::new((f.inst.snapshot(), f.start_s))) as *mut c_void;
        } else {
            let s = &mut *(*state as *mut (Snapshot, f64));
            f.inst.snapshot_into(&mut s.0);
            s.1 = f.start_s;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Comp, state: *mut c_void) -> Status {
    with(c, |f| {
        if state.is_null() {
            return Err("SetFMUstate: null FMUstate".into());
        }
        let s = &*(state as *const (Snapshot, f64));
        f.start_s = s.1;
        f.inst.restore(&s.0)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Comp, state: *mut *mut c_void) -> Status {
    with(c, |_| {
        if !state.is_null() && !(*state).is_null() {
            drop(Box::from_raw(*state as *mut (Snapshot, f64)));
            *state = std::ptr::null_mut();
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Comp,
    _s: *mut c_void,
    _size: *mut usize,
) -> Status {
    unsupported(c, "serializing the FMU state (canSerializeFMUstate=false)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Comp,
    _s: *mut c_void,
    _b: *mut u8,
    _size: usize,
) -> Status {
    unsupported(c, "serializing the FMU state (canSerializeFMUstate=false)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Comp,
    _b: *const u8,
    _size: usize,
    _s: *mut *mut c_void,
) -> Status {
    unsupported(c, "serializing the FMU state (canSerializeFMUstate=false)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Comp,
    _unknowns: *const Vr,
    _n_unknowns: usize,
    _knowns: *const Vr,
    _n_knowns: usize,
    _dv_known: *const f64,
    _dv_unknown: *mut f64,
) -> Status {
    unsupported(c, "GetDirectionalDerivative")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Comp,
    _vrs: *const Vr,
    _n: usize,
    _order: *const c_int,
    _values: *const f64,
) -> Status {
    unsupported(c, "SetRealInputDerivatives (inputs are held over a step)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Comp,
    _vrs: *const Vr,
    _n: usize,
    _order: *const c_int,
    _values: *mut f64,
) -> Status {
    unsupported(c, "GetRealOutputDerivatives (maxOutputDerivativeOrder=0)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: Comp, t: f64, h: f64, _no_set_prior: c_int) -> Status {
    with(c, |f| f.inst.do_step(t, h))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Comp) -> Status {
    unsupported(c, "CancelStep (doStep never runs asynchronously)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: Comp, _kind: c_int, _value: *mut c_int) -> Status {
    unsupported(c, "GetStatus (doStep never runs asynchronously)")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: Comp, kind: c_int, value: *mut f64) -> Status {
    with(c, |f| match (kind, value.is_null()) {
        // fmi2LastSuccessfulTime
        (2, false) => {
            *value = f.inst.time_s();
            Ok(())
        }
        _ => Err(format!("GetRealStatus: status kind {kind} is not provided")),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: Comp, _kind: c_int, _value: *mut c_int) -> Status {
    unsupported(c, "GetIntegerStatus")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: Comp, kind: c_int, value: *mut c_int) -> Status {
    with(c, |_| match (kind, value.is_null()) {
        // fmi2Terminated: the FMU never asks to stop.
        (3, false) => {
            *value = 0;
            Ok(())
        }
        _ => Err(format!(
            "GetBooleanStatus: status kind {kind} is not provided"
        )),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Comp,
    _kind: c_int,
    _value: *mut *const c_char,
) -> Status {
    unsupported(c, "GetStringStatus")
}

#[cfg(test)]
mod tests {
    use super::uri_path;

    #[test]
    fn resource_uris_become_paths() {
        assert_eq!(
            uri_path("file:///tmp/a%20b/resources"),
            "/tmp/a b/resources"
        );
        assert_eq!(uri_path("file:/tmp/x"), "/tmp/x");
        assert_eq!(uri_path("file://localhost/tmp/x"), "/tmp/x");
        assert_eq!(uri_path("file:///C:/x/resources"), "C:/x/resources");
    }
}
