//! The practical floor of one `sldemo` passing run: the benchmark model's arithmetic (two
//! states, fixed-step ode5 with `h = 0.01 s`, the shift chart every 0.04 s, linear-scan table
//! lookups) as a plain C loop with no recording, compiled with `-O2`.
//!
//! Provenance: `c/floor_sldemo.c` is copied verbatim from the project's shared reference folder
//! (`shared/reference/floor_sldemo.c`, written for issue 11 as the speed target of the `sldemo`
//! run; MIT like the project); `c/shim.c` only exports its `run`. The crate exists so that
//! `cargo bench -p atsim --bench simulate -- floor` times the C loop and `atsim`'s run
//! interleaved in one process. It is not published and nothing else depends on it at run time.

extern "C" {
    fn atsim_floor_sldemo_run() -> f64;
}

/// One 30 s passing run of the C loop; returns the final speed, mph.
pub fn run() -> f64 {
    // SAFETY: the C function takes no arguments, touches only its own locals and the reference
    // file's constant tables, and returns a double.
    unsafe { atsim_floor_sldemo_run() }
}

#[cfg(test)]
mod tests {
    /// The C loop ends the passing run at the speed the reference program prints (123.051428
    /// mph), the same every time.
    #[test]
    fn the_c_loop_ends_at_the_reference_speed() {
        let v = super::run();
        assert!((v - 123.051428).abs() < 5e-7, "{v}");
        assert_eq!(v.to_bits(), super::run().to_bits());
    }
}
