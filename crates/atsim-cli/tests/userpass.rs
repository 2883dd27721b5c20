//! End-to-end tests of the fragile corners a second new-user pass found: options that make a
//! result meaningless, huge values echoed in full, base files that name themselves, sample
//! periods longer than the run, vehicle parameters beyond what a car does.

mod common;
use common::*;

#[test]
fn optimize_gears_refuses_a_min_engine_speed_at_or_above_the_max() {
    let d = tmp("og-min-rpm");
    // 1e9 rpm, and 6050 rpm (compact's overspeed limit): no gear above 1st is feasible, the
    // "bound" is no bound.
    for v in ["1e9", "6050"] {
        let e = fails(
            &[
                "optimize-gears",
                "--preset",
                "compact",
                "--cycle",
                "hwfet",
                "--min-engine-speed",
                v,
            ],
            &d,
        );
        assert!(
            e.contains("--min-engine-speed") && e.contains("6050"),
            "{v}: {e}"
        );
    }
}

#[test]
fn optimize_gears_bounds_the_shift_penalty_and_shortens_its_echo() {
    let d = tmp("og-penalty");
    let e = fails(
        &[
            "optimize-gears",
            "--preset",
            "compact",
            "--cycle",
            "hwfet",
            "--shift-penalty",
            "1e300",
        ],
        &d,
    );
    assert!(e.contains("--shift-penalty = 1e300"), "{e}");
    assert!(e.len() < 200, "{e}");
}
