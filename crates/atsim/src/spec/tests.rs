use super::*;
use crate::scenario::cycle::Cycle;
use crate::simulation::{simulate_cycle, Model, NullRecorder, RunOptions};

/// A 2022 Mazda3 2.5 L 6-speed-like spec (numbers of the kind EPA's Test Car List gives).
pub(crate) fn mazda3() -> CarSpec {
    CarSpec {
        name: "mazda3".into(),
        description: String::new(),
        test_weight_lb: Some(3375.0),
        test_mass_kg: None,
        road_load: RoadLoadSpec::Epa {
            a_lbf: 27.5,
            b_lbf_per_mph: 0.12,
            c_lbf_per_mph2: 0.0175,
        },
        displacement_l: 2.5,
        cylinders: Some(4),
        rated_power_hp: Some(186.0),
        rated_power_kw: None,
        rated_speed_rpm: None,
        rated_torque_nm: None,
        turbo: None,
        gears: 6,
        ratios: None,
        axle_ratio: 3.2,
        nv_ratio: 26.0,
        drive: Drive::Front,
        lockup: true,
    }
}

#[test]
fn builds_a_valid_car_that_keeps_its_ratings() {
    let b = build(&mazda3()).unwrap();
    let c = &b.config;
    Model::new(c.clone()).unwrap();
    // Peak power of the full-load curve is the rated power.
    let m = &c.engine.torque_map_nm;
    let p = m
        .cols()
        .iter()
        .filter(|&&n| n <= 1.08 * 6000.0)
        .map(|&n| m.eval(100.0, n) * n * std::f64::consts::PI / 30.0)
        .fold(0.0, f64::max);
    assert!((p / (186.0 * W_PER_HP) - 1.0).abs() < 0.01, "{p}");
    // Tyre radius from N/V: 60 x 0.746 x 3.2 / (2 pi 26) x 0.44704.
    let r = 60.0 * 0.746 * 3.2 / (2.0 * std::f64::consts::PI * 26.0) * 0.44704;
    assert!((c.vehicle.wheel_radius_m - r).abs() < 1e-12);
    // Every derived section has a comment.
    for k in [
        "engine.torque_map_nm",
        "engine.fuel.rate_map_gps",
        "vehicle.wheel_radius_m",
        "gearbox.ratios",
        "converter",
        "shift",
        "losses",
        "engine.thermal",
    ] {
        assert!(b.notes.iter().any(|n| n.0 == k), "{k}");
    }
    // The written file reads back to the same car.
    let text = c.to_toml(&b.note_refs());
    let back = VehicleConfig::from_toml_str(&text, "car.toml").unwrap();
    assert_eq!(&back, c);
}

#[test]
fn ftp_bag1_costs_more_than_bag3_and_the_audit_closes() {
    let b = build(&mazda3()).unwrap();
    let model = Model::new(b.config).unwrap();
    let cycle = Cycle::builtin("ftp75").unwrap();
    let r = simulate_cycle(&model, &cycle, &RunOptions::default(), &mut NullRecorder).unwrap();
    let f = r.fuel.as_ref().unwrap();
    let bag = |n: &str| f.phases.iter().find(|p| p.name == n).unwrap().l_per_100km;
    let ratio = bag("bag3") / bag("bag1");
    assert!((0.75..0.97).contains(&ratio), "bag1/bag3 fe {ratio}");
    assert!(r.energy.accessory_j > 0.0 && r.energy.transmission_j > 0.0);
    assert!(r.energy.residual_rel < 1e-3, "{:?}", r.energy);
    let t = r.trace.as_ref().unwrap();
    assert!(t.speed_rmse_kmh < 1.0, "{t:?}");
}

#[test]
fn bad_specs_name_the_field() {
    type Mutate = fn(&mut CarSpec);
    let cases: Vec<(Mutate, &str)> = vec![
        (|s| s.test_weight_lb = Some(0.0), "test_weight_lb"),
        (|s| s.displacement_l = -2.0, "displacement_l"),
        (|s| s.gears = 4, "gears"),
        (|s| s.test_weight_lb = None, "test_weight_lb"),
        (|s| s.ratios = Some(vec![3.0, 2.0]), "ratios"),
        (|s| s.nv_ratio = f64::NAN, "nv_ratio"),
        (
            |s| {
                s.road_load = RoadLoadSpec::Epa {
                    a_lbf: 20.0,
                    b_lbf_per_mph: -1.5,
                    c_lbf_per_mph2: 0.01,
                }
            },
            "road_load.b_lbf_per_mph",
        ),
        (
            |s| {
                s.road_load = RoadLoadSpec::Epa {
                    a_lbf: 20.0,
                    b_lbf_per_mph: 0.1,
                    c_lbf_per_mph2: -0.01,
                }
            },
            "road_load.c_lbf_per_mph2",
        ),
        (
            |s| {
                s.road_load = RoadLoadSpec::Si {
                    f0_n: -1.0,
                    f1_n_per_mps: 0.0,
                    f2_n_per_mps2: 0.4,
                }
            },
            "road_load.f0_n",
        ),
    ];
    for (f, field) in cases {
        let mut s = mazda3();
        f(&mut s);
        let e = build(&s).unwrap_err();
        assert_eq!(e.field, field, "{e}");
    }
    // A negative B with a road load positive everywhere is legal.
    let mut s = mazda3();
    s.road_load = RoadLoadSpec::Epa {
        a_lbf: 45.1,
        b_lbf_per_mph: -0.19,
        c_lbf_per_mph2: 0.02006,
    };
    build(&s).unwrap();
}

#[test]
fn spec_files_parse_with_either_units() {
    let text = r#"
name = "x"
test_mass_kg = 1500
displacement_l = 2.0
rated_power_kw = 120
gears = 8
axle_ratio = 3.5
nv_ratio = 25
drive = "all"
[road_load]
units = "si"
f0_n = 120
f1_n_per_mps = 1.0
f2_n_per_mps2 = 0.4
"#;
    let s = from_toml_str(text, "x.toml").unwrap();
    assert_eq!(s.drive, Drive::All);
    build(&s).unwrap();
    let e = from_toml_str("name = 1", "x.toml").unwrap_err();
    assert!(e.to_string().contains("x.toml"), "{e}");
}

#[test]
fn idle_fuel_is_proportional_to_the_displacement() {
    let rate = |vd_l: f64, hp: f64| {
        let spec = CarSpec {
            displacement_l: vd_l,
            rated_power_hp: Some(hp),
            ..mazda3()
        };
        let b = build(&spec).unwrap();
        b.config.engine.fuel.as_ref().unwrap().idle_rate_gps
    };
    let small = rate(2.0, 160.0);
    let large = rate(5.3, 355.0);
    assert!((small - IDLE_FUEL_GPS_PER_L * 2.0).abs() < 1e-12, "{small}");
    assert!(
        (large / small - 5.3 / 2.0).abs() < 1e-9,
        "{large} / {small}"
    );
    // Within the sources' and Argonne's range at 700 rpm (0.035 .. 0.070 g/s per litre).
    assert!((0.035..=0.070).contains(&IDLE_FUEL_GPS_PER_L));
}

#[test]
fn a_car_short_of_power_reserve_locks_up_later_in_town_and_a_strong_one_keeps_the_schedule() {
    let engage = |hp: f64, rules: &Rules| {
        let spec = CarSpec {
            rated_power_hp: Some(hp),
            ..mazda3()
        };
        let l = build_with(&spec, rules).unwrap().config.lockup.unwrap();
        (l.min_gear, l.engage_speed_mps, l.release_speed_mps)
    };
    let off = Rules {
        lockup_reserve_exponent: 0.0,
        ..Rules::default()
    };
    // R = P_rated / (F(50 mph) 50 mph) of the mazda3 spec: F = 27.5 + 50 x 0.12 + 2500 x 0.0175 lbf.
    let reserve = |hp: f64| {
        let v = 50.0 * MPS_PER_MPH;
        hp * W_PER_HP / ((27.5 + 50.0 * 0.12 + 2500.0 * 0.0175) * N_PER_LBF * v)
    };
    for hp in [80.0, 120.0, 186.0] {
        let r = reserve(hp);
        assert!(r < LOCKUP_REFERENCE_RESERVE, "{hp} hp: R {r}");
        let s = LOCKUP_REFERENCE_RESERVE / r;
        let (min_gear, on, on_rel) = engage(hp, &Rules::default());
        let (_, gen, _) = engage(hp, &off);
        let top = on.len() - 1;
        let mut raised = false;
        for g in min_gear - 1..=top {
            // v' = max(v, min(s v, v_top)): later, never above the generic top-gear speed.
            let want = gen[g].max((s * gen[g]).min(gen[top]));
            assert!(
                (on[g] - want).abs() < 1e-9,
                "{hp} hp gear {g}: {} vs {want}",
                on[g]
            );
            assert!((on_rel[g] - 0.8 * on[g]).abs() < 1e-9);
            raised |= on[g] > gen[g] + 1e-6;
        }
        assert!(raised, "{hp} hp");
        assert!(
            (on[top] - gen[top]).abs() < 1e-12,
            "{} / {}",
            on[top],
            gen[top]
        );
    }
    // More reserve than the reference: the generic schedule.
    assert!(reserve(300.0) > LOCKUP_REFERENCE_RESERVE);
    assert_eq!(engage(300.0, &Rules::default()), engage(300.0, &off));
}

#[test]
fn an_engine_small_for_its_road_load_gets_the_duty_factor_and_a_large_one_keeps_the_map() {
    let fuel = |vd: f64, rules: &Rules| {
        let spec = CarSpec {
            displacement_l: vd,
            turbo: Some(true),
            ..mazda3()
        };
        let built = build_with(&spec, rules).unwrap().config;
        built.engine.fuel.unwrap().rate_map_gps
    };
    let off = Rules {
        load_fuel_coefficient: 0.0,
        ..Rules::default()
    };
    // L = F(50 mph) / V_d of the mazda3 spec: F = 27.5 + 50 x 0.12 + 2500 x 0.0175 lbf.
    let f_50 = (27.5 + 50.0 * 0.12 + 2500.0 * 0.0175) * N_PER_LBF;
    for vd in [1.0, 1.5] {
        let l = f_50 / vd;
        assert!(l > LOAD_REFERENCE_N_PER_L, "{vd} L: L {l}");
        let want = 1.0 + LOAD_FUEL_COEFFICIENT * (l / LOAD_REFERENCE_N_PER_L - 1.0);
        let (on, gen) = (fuel(vd, &Rules::default()), fuel(vd, &off));
        for i in 0..on.rows().len() {
            for j in 0..on.cols().len() {
                let (a, b) = (on.at(i, j), gen.at(i, j));
                assert!(
                    (a - want * b).abs() <= 1e-12 * b.abs().max(1.0),
                    "{vd} L ({i}, {j}): {a} vs {want} x {b}"
                );
            }
        }
    }
    // A larger engine for the same car (L below the reference): the generic map.
    assert!(f_50 / 2.5 < LOAD_REFERENCE_N_PER_L);
    let (on, gen) = (fuel(2.5, &Rules::default()), fuel(2.5, &off));
    assert_eq!(on, gen);
}

/// The axle ratio only sets the tyre radius with the N/V (the radius is then held within
/// 0.28..0.42 m and the ratios scaled to keep N/V), so a transaxle whose listed ratio is below
/// the training file's lowest (1.56, the 948TE's) builds the car its N/V says.
#[test]
fn a_low_listed_axle_ratio_builds_the_car_of_its_nv() {
    let overall = |axle: f64| {
        let mut s = mazda3();
        s.axle_ratio = axle;
        let c = build(&s).unwrap().config;
        Model::new(c.clone()).unwrap();
        let r = c.vehicle.wheel_radius_m;
        assert_eq!(r, 0.28, "{axle}");
        c.gearbox
            .ratios
            .iter()
            .map(|g| g * c.gearbox.final_drive_ratio / r)
            .collect::<Vec<f64>>()
    };
    let (a, b) = (overall(1.56), overall(1.1));
    for (x, y) in a.iter().zip(&b) {
        assert!((x / y - 1.0).abs() < 1e-12, "{a:?} {b:?}");
    }
    let mut s = mazda3();
    s.axle_ratio = 0.9;
    assert_eq!(build(&s).unwrap_err().field, "axle_ratio");
}

/// An engine rated high up (8500 rpm: its torque curve, in n / n_rated, lies higher) is not
/// upshifted to the floor of a 6000 rpm engine, where it has no torque and the driver's demand
/// kicks it straight back down: UDDS takes no more shifts than with the generic rated speed
/// (before: 484 against 208 of the same car rated at 6000 rpm, 132 shifts undone within 3 s).
#[test]
fn an_engine_rated_high_up_does_not_hunt() {
    let udds_shifts = |rated: f64| {
        let mut s = mazda3();
        s.displacement_l = 2.0;
        s.rated_power_hp = Some(200.0);
        s.gears = 8;
        s.rated_speed_rpm = Some(rated);
        let b = build(&s).unwrap();
        let model = Model::new(b.config).unwrap();
        let cycle = Cycle::builtin("udds").unwrap();
        let opts = RunOptions {
            sample_period_s: 1.0,
            duration_s: None,
        };
        let r = simulate_cycle(&model, &cycle, &opts, &mut NullRecorder).unwrap();
        assert!(r.energy.residual_rel < 1e-3, "{:?}", r.energy);
        r.shift_count
    };
    let (generic, high) = (udds_shifts(6000.0), udds_shifts(8500.0));
    assert!(
        high as f64 <= 1.2 * generic as f64,
        "{high} shifts against {generic}"
    );
}
