//! EPA Test Car List files: reading them, one car per test vehicle and configuration, and
//! driving each car through FTP-75 and HWFET.
//!
//! The file is EPA's CSV as published (a UTF-8 byte-order mark, quoted fields with `""` for a
//! quote, CRLF or LF; the columns by EPA's names in any case and spacing, in any order, other
//! columns ignored; the codes `FTP`, `HWY`, `A`, `SA`, `F`, `R`, `N`, ... in any case). Rows of
//! one (`Test Vehicle ID`, `Test Veh Configuration #`) are one car; its FTP rows (`Test
//! Category` FTP, `Federal fuel ...` procedures) and HWFE rows (`Test Category` HWY) on
//! gasoline ([`is_gasoline_test_fuel`]: not a flexible-fuel car's E85 tests, not the cold-CO
//! tests) give the measured figures, the mean of `RND_ADJ_FE` (unadjusted mpg) and of `FE Bag
//! 1..3` where a car has several, and its specs; rows of other tests (US06, SC03, cold CO, ...)
//! are ignored. A car is modelled only with a torque-converter automatic (transmission codes
//! `A`, `SA`) with a gasoline test and tested as a conventional car (a car with a test on
//! `Electricity` beside them is a plug-in hybrid): a car whose FTP has a fourth bag (`FE Bag
//! 4`, the four-bag FTP of a hybrid-electric vehicle: [`is_hybrid_test`]) is a hybrid, which the
//! model is not, and so is any car of the same `Actual Tested Testgroup` (an analytically derived
//! configuration of that hybrid, which has no bags of its own). Any other car, a malformed row or a missing or nonsensical field is skipped
//! with the field and the rule. Repeats of one cycle that disagree by more than
//! [`MAX_REPEAT_SPREAD`] (15 %) are no reference: that figure is left empty, with a note.
//!
//! ```text
//! city    = FTP-75 composite per 40 CFR 600: 1 / (0.43 / FE_ct + 0.57 / FE_ht),   FE_ct over bags 1+2, FE_ht over bags 3+2
//! highway = HWFET
//! measured = mean of the repeats, none when max / min - 1 > MAX_REPEAT_SPREAD = 0.15
//! error   = 100 (predicted - measured) / measured  %
//! MAE     = sum |error| / n,   bias = sum error / n,   max_abs = max |error|   (over the cars with a measurement)
//! ```

use std::collections::BTreeMap;

use serde::Serialize;

use crate::config::VehicleConfig;
use crate::error::ParamError;
use crate::quasi::{simulate_cycle_quasi_static, CycleModel, QuasiCar};
use crate::scenario::cycle::Cycle;
use crate::simulation::{simulate_cycle, Model, NullRecorder, RunOptions};
use crate::spec::{build_with, CarSpec, Drive, RoadLoadSpec, Rules};

/// The columns the reader needs, exactly as EPA names them.
pub const REQUIRED_COLUMNS: [&str; 20] = [
    "Test Vehicle ID",
    "Test Veh Configuration #",
    "Represented Test Veh Make",
    "Represented Test Veh Model",
    "Test Veh Displacement (L)",
    "Vehicle Type",
    "Rated Horsepower",
    "Tested Transmission Type Code",
    "# of Gears",
    "Transmission Lockup?",
    "Drive System Code",
    "Equivalent Test Weight (lbs.)",
    "Axle Ratio",
    "N/V Ratio",
    "Test Category",
    "Test Fuel Type Description",
    "RND_ADJ_FE",
    "Target Coef A (lbf)",
    "Target Coef B (lbf/mph)",
    "Target Coef C (lbf/mph**2)",
];

pub use crate::csv_text::split_csv;

/// The measured figures of one car, mpg (unadjusted).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Measured {
    /// FTP composite (`RND_ADJ_FE` of the FTP rows), mean over the tests.
    pub city_mpg: Option<f64>,
    /// HWFET (`RND_ADJ_FE` of the HWFE rows), mean over the tests.
    pub highway_mpg: Option<f64>,
    /// `FE Bag 1..3` of the FTP rows, means.
    pub bag_mpg: [Option<f64>; 3],
    /// Why a test the file has is not used as the reference (repeats that disagree by more than
    /// [`MAX_REPEAT_SPREAD`]); empty when every test is used.
    pub note: String,
}

/// Largest spread `max / min - 1` of one car's repeated `RND_ADJ_FE` on one cycle that is still a
/// reference. Repeats of one car agree within a few percent (EPA's test-to-test repeatability; in
/// the training file 128 of the 131 cars with repeats are within 11 %); two that differ by more
/// measured different things (a drive mode, a calibration, a faulty test) and say nothing about
/// the car of the row's specs, so that cycle's figure (and, for FTP, the bags) is left empty and
/// the car's `note` says why.
pub const MAX_REPEAT_SPREAD: f64 = 0.15;

/// Whether an FTP test's `FE Bag 4` marks a hybrid-electric vehicle: a positive fourth bag. EPA
/// tests a charge-sustaining hybrid by the four-bag FTP of SAE J1711 (the hot-stabilised phase is
/// driven a second time so that the battery's charge balance can be checked and the bags
/// corrected); a conventional car's FTP has three bags. In the 2022 training file the 33 cars
/// with a fourth bag are all electrified: the 48 V mild hybrids (BMW B58 M440i and X6 40i,
/// Mercedes M256 EQ Boost, Jaguar MHEV, Audi 3.0 TFSI, Volvo B5/B6) and the Toyota Tundra
/// i-FORCE MAX; the model, without an electric machine, is 8.8 % too thirsty in town for them,
/// every one of the same sign. A zero or empty `FE Bag 4` (the file has both) is no fourth bag.
pub fn is_hybrid_test(fe_bag_4: Option<f64>) -> bool {
    fe_bag_4.is_some_and(|v| v.is_finite() && v > 0.0)
}

/// Whether a row's `Test Fuel Type Description` is a test on gasoline as the car is certified
/// and rated (`Tier 2 Cert Gasoline`, an E10 certification gasoline): not a flexible-fuel car's
/// E85 (`E85 (85% Ethanol 15% EPA Unleaded Gasoline)`, about a quarter fewer mpg) and not a
/// cold-CO test at -7 C (`Cold CO Regular (Tier 2)`, `Cold CO E10 Regular Gasoline (Tier 3)`).
pub fn is_gasoline_test_fuel(description: &str) -> bool {
    let d = description.to_ascii_lowercase();
    d.contains("gasoline")
        && !d.contains("e85")
        && !d.contains("85% ethanol")
        && !d.contains("cold co")
}

/// The mean of `v` unless its spread exceeds [`MAX_REPEAT_SPREAD`]: then `None` and a note.
fn consistent_mean(v: &[f64], test: &str, notes: &mut Vec<String>) -> Option<f64> {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(0.0, f64::max);
    if v.len() > 1 && hi / lo - 1.0 > MAX_REPEAT_SPREAD {
        notes.push(format!(
            "{test} tests disagree: RND_ADJ_FE {lo} .. {hi} mpg, {:.0} % apart (more than {:.0} %): no reference",
            100.0 * (hi / lo - 1.0),
            100.0 * MAX_REPEAT_SPREAD
        ));
        return None;
    }
    mean(v)
}

/// One car of the file.
#[derive(Debug, Clone)]
pub struct FleetCar {
    /// `Test Vehicle ID`.
    pub test_vehicle_id: String,
    /// `Test Veh Configuration #`.
    pub configuration: String,
    /// The car's position in the file: the index, in file order from 0, of its (`Test Vehicle
    /// ID`, `Test Veh Configuration #`) group among all the file's cars, skipped ones included.
    /// The held-out partition is on it (even: fitted, odd: held out), so that skipping a car
    /// does not move the others between the halves.
    pub index: usize,
    /// `Represented Test Veh Make`.
    pub make: String,
    /// `Represented Test Veh Model`.
    pub model: String,
    /// `Vehicle Type` (Car, Truck, Both).
    pub vehicle_type: String,
    /// Model family for held-out validation: make and the model's first word.
    pub family: String,
    /// The spec built from the row.
    pub spec: CarSpec,
    /// What EPA measured.
    pub measured: Measured,
}

/// A car that is not modelled, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// `Test Vehicle ID` (or the line when unknown).
    pub test_vehicle_id: String,
    /// `Test Veh Configuration #`.
    pub configuration: String,
    /// Make.
    pub make: String,
    /// Model.
    pub model: String,
    /// Field, value and rule.
    pub reason: String,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Reads an EPA Test Car List: the cars and the skipped ones. Fails only when a required column
/// is missing (the error names it) or the file has no header.
pub fn read_test_car_list(text: &str) -> Result<(Vec<FleetCar>, Vec<Skipped>), ParamError> {
    let records = split_csv(text);
    let mut it = records.into_iter();
    let header = match it.next() {
        Some((_, Ok(h))) => h,
        Some((line, Err(e))) => {
            return Err(ParamError::new(format!("line {line}"), "header", e));
        }
        None => return Err(ParamError::new("file", "empty", "needs EPA's header row")),
    };
    // A column by EPA's name, whatever its case and spacing (`(LBS.)` for `(lbs.)`).
    let key = |h: &str| {
        h.split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
            .to_lowercase()
    };
    let header_keys: Vec<String> = header.iter().map(|h| key(h)).collect();
    let col = |name: &str| {
        let name = key(name);
        header_keys.iter().position(|h| *h == name)
    };
    let mut idx = std::collections::HashMap::new();
    for name in REQUIRED_COLUMNS {
        match col(name) {
            Some(i) => {
                idx.insert(name, i);
            }
            None => {
                return Err(ParamError::new(
                    format!("column '{name}'"),
                    "missing",
                    "is needed: the file must have EPA's Test Car List columns",
                ))
            }
        }
    }
    let optional = [
        "# of Cylinders and Rotors",
        "FE Bag 1",
        "FE Bag 2",
        "FE Bag 3",
        "FE Bag 4",
        "Actual Tested Testgroup",
    ];
    let opt_idx: Vec<Option<usize>> = optional.iter().map(|n| col(n)).collect();
    // Group the rows by car, keeping the file's order.
    let mut order: Vec<(String, String)> = Vec::new();
    let mut groups: std::collections::HashMap<(String, String), Vec<Vec<String>>> =
        Default::default();
    let mut skipped = Vec::new();
    for (line, rec) in it {
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                skipped.push(Skipped {
                    test_vehicle_id: format!("line {line}"),
                    configuration: String::new(),
                    make: String::new(),
                    model: String::new(),
                    reason: format!("line {line}: malformed CSV: {e}"),
                });
                continue;
            }
        };
        if rec.len() != header.len() {
            skipped.push(Skipped {
                test_vehicle_id: rec.get(idx["Test Vehicle ID"]).cloned().unwrap_or_default(),
                configuration: rec
                    .get(idx["Test Veh Configuration #"])
                    .cloned()
                    .unwrap_or_default(),
                make: String::new(),
                model: String::new(),
                reason: format!(
                    "line {line}: malformed CSV: {} fields, the header has {}",
                    rec.len(),
                    header.len()
                ),
            });
            continue;
        }
        let key = (
            rec[idx["Test Vehicle ID"]].trim().to_string(),
            rec[idx["Test Veh Configuration #"]].trim().to_string(),
        );
        if !groups.contains_key(&key) {
            order.push(key.clone());
        }
        groups.entry(key).or_default().push(rec);
    }
    fn group_of(r: &[String], col: Option<usize>) -> Option<&str> {
        col.map(|i| r[i].trim()).filter(|g| !g.is_empty())
    }
    // The test groups that hold a four-bag FTP: a hybrid's powertrain.
    let hybrid_groups: std::collections::HashSet<&str> = groups
        .values()
        .flatten()
        .filter(|r| {
            r[idx["Test Category"]].trim().eq_ignore_ascii_case("FTP")
                && opt_idx[4]
                    .and_then(|i| r[i].trim().parse::<f64>().ok())
                    .is_some_and(|v| is_hybrid_test(Some(v)))
        })
        .filter_map(|r| group_of(r, opt_idx[5]))
        .collect();
    let mut cars = Vec::new();
    for (index, key) in order.into_iter().enumerate() {
        let Some(rows) = groups.get(&key) else {
            continue;
        };
        let first = &rows[0];
        let get = |name: &str| -> &str { first[idx[name]].trim() };
        // EPA's codes (`FTP`, `SA`, `F`, `N`), whatever their case.
        let code = |name: &str| get(name).to_ascii_uppercase();
        let skip = |reason: String| Skipped {
            test_vehicle_id: key.0.clone(),
            configuration: key.1.clone(),
            make: get("Represented Test Veh Make").to_string(),
            model: get("Represented Test Veh Model").to_string(),
            reason,
        };
        let is_ftp = |r: &Vec<String>| r[idx["Test Category"]].trim().eq_ignore_ascii_case("FTP");
        let is_hwy = |r: &Vec<String>| r[idx["Test Category"]].trim().eq_ignore_ascii_case("HWY");
        let fe = |r: &Vec<String>, i: Option<usize>| -> Option<f64> {
            i.and_then(|i| r[i].trim().parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        let ftp: Vec<&Vec<String>> = rows.iter().filter(|r| is_ftp(r)).collect();
        let hwy: Vec<&Vec<String>> = rows.iter().filter(|r| is_hwy(r)).collect();
        if ftp.is_empty() && hwy.is_empty() {
            skipped.push(skip("no FTP or HWFE test (only other tests)".into()));
            continue;
        }
        let trans = code("Tested Transmission Type Code");
        if !matches!(trans.as_str(), "A" | "SA") {
            skipped.push(skip(format!(
                "Tested Transmission Type Code = {trans}: only torque-converter automatics (A, SA) are modelled"
            )));
            continue;
        }
        let fuel_col = idx["Test Fuel Type Description"];
        fn fuel(r: &[String], i: usize) -> &str {
            r[i].trim()
        }
        // The car's reference: its tests on certification gasoline (a flexible-fuel car's
        // E85 tests and the cold-CO tests are other fuels and another test).
        fn gasoline<'r>(rows: &[&'r Vec<String>], i: usize) -> Vec<&'r Vec<String>> {
            rows.iter()
                .copied()
                .filter(|r| is_gasoline_test_fuel(fuel(r, i)))
                .collect()
        }
        let (gas_ftp, gas_hwy) = (gasoline(&ftp, fuel_col), gasoline(&hwy, fuel_col));
        let Some(&spec_row) = gas_ftp.first().or(gas_hwy.first()) else {
            let mut fuels: Vec<&str> = ftp.iter().chain(&hwy).map(|r| fuel(r, fuel_col)).collect();
            fuels.sort_unstable();
            fuels.dedup();
            skipped.push(skip(format!(
                "Test Fuel Type Description = {}: only gasoline cars are modelled (E85 and cold-CO tests are no gasoline reference)",
                fuels.join(" / ")
            )));
            continue;
        };
        if let Some(r) = rows.iter().find(|r| {
            fuel(r, fuel_col)
                .to_ascii_lowercase()
                .contains("electricity")
        }) {
            skipped.push(skip(format!(
                "Test Fuel Type Description = {} in a {} test, beside its gasoline tests: a plug-in hybrid (charged from the grid); hybrids are not modelled",
                fuel(r, fuel_col),
                r[idx["Test Category"]].trim()
            )));
            continue;
        }
        if let Some(b4) = ftp
            .iter()
            .filter_map(|r| fe(r, opt_idx[4]))
            .find(|&v| is_hybrid_test(Some(v)))
        {
            skipped.push(skip(format!(
                "FE Bag 4 = {b4}: a four-bag FTP, EPA's test of a hybrid-electric vehicle (SAE J1711); hybrids are not modelled"
            )));
            continue;
        }
        if let Some(g) = group_of(first, opt_idx[5]).filter(|g| hybrid_groups.contains(g)) {
            // A configuration without bags of its own (its figures derived analytically from
            // another test) in the test group of a four-bag car is that hybrid's powertrain.
            skipped.push(skip(format!(
                "Actual Tested Testgroup = {g}: the test group of a car tested by the four-bag FTP of a hybrid-electric vehicle (SAE J1711); hybrids are not modelled"
            )));
            continue;
        }
        let fe_col = Some(idx["RND_ADJ_FE"]);
        let mut notes = Vec::new();
        let city_fe: Vec<f64> = gas_ftp.iter().filter_map(|r| fe(r, fe_col)).collect();
        let hwy_fe: Vec<f64> = gas_hwy.iter().filter_map(|r| fe(r, fe_col)).collect();
        let city_mpg = consistent_mean(&city_fe, "FTP", &mut notes);
        let measured = Measured {
            city_mpg,
            highway_mpg: consistent_mean(&hwy_fe, "HWFE", &mut notes),
            bag_mpg: [1, 2, 3].map(|k| {
                city_mpg.and_then(|_| {
                    mean(
                        &gas_ftp
                            .iter()
                            .filter_map(|r| fe(r, opt_idx[k]))
                            .collect::<Vec<_>>(),
                    )
                })
            }),
            note: notes.join("; "),
        };
        let spec_get = |name: &str| -> &str { spec_row[idx[name]].trim() };
        match spec_of(&spec_get, opt_idx[0].map(|i| spec_row[i].trim())) {
            Ok(spec) => {
                let make = get("Represented Test Veh Make").to_string();
                let model = get("Represented Test Veh Model").to_string();
                let family = format!(
                    "{make} {}",
                    model.split_whitespace().next().unwrap_or_default()
                );
                cars.push(FleetCar {
                    test_vehicle_id: key.0.clone(),
                    configuration: key.1.clone(),
                    index,
                    vehicle_type: get("Vehicle Type").to_string(),
                    make,
                    model,
                    family,
                    spec,
                    measured,
                });
            }
            Err(e) => skipped.push(skip(e.to_string())),
        }
    }
    Ok((cars, skipped))
}

/// A number from a field: the error names the column, the value and the rule.
fn number<'a>(get: &dyn Fn(&str) -> &'a str, name: &str) -> Result<f64, ParamError> {
    let v = get(name);
    if v.is_empty() {
        return Err(ParamError::new(format!("'{name}'"), "empty", "is needed"));
    }
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| ParamError::new(format!("'{name}'"), v, "must be a finite number"))
}

fn spec_of<'a>(
    get: &dyn Fn(&str) -> &'a str,
    cylinders: Option<&str>,
) -> Result<CarSpec, ParamError> {
    let name = format!(
        "{} {}",
        get("Represented Test Veh Make"),
        get("Represented Test Veh Model")
    );
    let positive = |name: &str| -> Result<f64, ParamError> {
        let v = number(get, name)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(ParamError::new(
                format!("'{name}'"),
                v,
                "must be greater than 0",
            ))
        }
    };
    let gears = positive("# of Gears")?;
    if gears.fract() != 0.0 {
        return Err(ParamError::new(
            "'# of Gears'",
            gears,
            "must be a whole number",
        ));
    }
    let drive = match get("Drive System Code").to_ascii_uppercase().as_str() {
        "F" => Drive::Front,
        "R" => Drive::Rear,
        "A" | "4" | "P" => Drive::All,
        other => {
            return Err(ParamError::new(
                "'Drive System Code'",
                other,
                "must be F, R, A, 4 or P",
            ))
        }
    };
    let spec = CarSpec {
        name,
        description: String::new(),
        test_weight_lb: Some(positive("Equivalent Test Weight (lbs.)")?),
        test_mass_kg: None,
        road_load: RoadLoadSpec::Epa {
            a_lbf: number(get, "Target Coef A (lbf)")?,
            b_lbf_per_mph: number(get, "Target Coef B (lbf/mph)")?,
            c_lbf_per_mph2: number(get, "Target Coef C (lbf/mph**2)")?,
        },
        displacement_l: positive("Test Veh Displacement (L)")?,
        cylinders: cylinders.and_then(|c| c.parse().ok()),
        rated_power_hp: Some(positive("Rated Horsepower")?),
        rated_power_kw: None,
        rated_speed_rpm: None,
        rated_torque_nm: None,
        turbo: None,
        gears: gears as usize,
        ratios: None,
        axle_ratio: positive("Axle Ratio")?,
        nv_ratio: positive("N/V Ratio")?,
        drive,
        lockup: !get("Transmission Lockup?").eq_ignore_ascii_case("N"),
    };
    // The spec's own rules, with EPA's column names.
    crate::spec::build_check(&spec).map_err(|e| {
        let column = match e.field.split('.').next().unwrap_or_default() {
            "test_weight_lb" => "Equivalent Test Weight (lbs.)",
            "road_load" => "Target Coef A/B/C",
            "displacement_l" => "Test Veh Displacement (L)",
            "rated_power_hp" => "Rated Horsepower",
            "gears" => "# of Gears",
            "axle_ratio" => "Axle Ratio",
            "nv_ratio" => "N/V Ratio",
            _ => "",
        };
        if column.is_empty() {
            e
        } else {
            ParamError::new(format!("'{column}' ({})", e.field), e.value, e.rule)
        }
    })?;
    Ok(spec)
}

/// What the model predicts for one car, mpg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predicted {
    /// FTP-75 composite.
    pub city_mpg: f64,
    /// HWFET.
    pub highway_mpg: f64,
    /// FTP-75 bags 1..3.
    pub bag_mpg: [f64; 3],
}

/// Signed error of a prediction against a measurement, %: `100 (pred - meas) / meas`; `None`
/// without a measurement.
pub fn error_pct(pred: f64, meas: Option<f64>) -> Option<f64> {
    meas.map(|m| 100.0 * (pred - m) / m)
}

/// Error statistics of a set of signed errors, % (`None` when the set is empty).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Number of errors.
    pub n: usize,
    /// Mean absolute error, %.
    pub mae_pct: Option<f64>,
    /// Mean signed error, %.
    pub bias_pct: Option<f64>,
    /// Largest absolute error, %.
    pub max_abs_pct: Option<f64>,
}

impl ErrorStats {
    /// The statistics of `v` (signed errors, %).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self {
                n: 0,
                mae_pct: None,
                bias_pct: None,
                max_abs_pct: None,
            };
        }
        let n = v.len() as f64;
        Self {
            n: v.len(),
            mae_pct: Some(v.iter().map(|x| x.abs()).sum::<f64>() / n),
            bias_pct: Some(v.iter().sum::<f64>() / n),
            max_abs_pct: Some(v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))),
        }
    }
}

/// City and highway error statistics of a group of cars.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CityHighway {
    /// FTP-75 composite.
    pub city: ErrorStats,
    /// HWFET.
    pub highway: ErrorStats,
}

/// The mean over the cars of a bag's mpg over bag 3's, modelled and measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BagRatio {
    /// Mean of the model's ratios.
    pub model_mean: Option<f64>,
    /// Mean of the measured ratios (cars with both bags measured).
    pub measured_mean: Option<f64>,
}

/// The car with the largest absolute error, city or highway.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Worst {
    /// `Test Vehicle ID`.
    pub test_vehicle_id: String,
    /// `Test Veh Configuration #`.
    pub configuration: String,
    /// Make.
    pub make: String,
    /// Model.
    pub model: String,
    /// `city` or `highway`.
    pub test: &'static str,
    /// Its signed error, %.
    pub error_pct: f64,
}

/// The fleet's figures against EPA's: what `atsim fleet` writes into `summary.json` besides the
/// counts and the run's file, model and time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FleetSummary {
    /// City errors over every modelled car.
    pub city: ErrorStats,
    /// Highway errors over every modelled car.
    pub highway: ErrorStats,
    /// Bag 1 / bag 3.
    pub bag1_over_bag3: BagRatio,
    /// Bag 2 / bag 3.
    pub bag2_over_bag3: BagRatio,
    /// The worst car, if any has a measurement.
    pub worst: Option<Worst>,
    /// By gear count.
    pub by_gears: BTreeMap<String, CityHighway>,
    /// By `Vehicle Type`.
    pub by_vehicle_type: BTreeMap<String, CityHighway>,
}

fn breakdown(
    rows: &[(&FleetCar, Predicted)],
    key: impl Fn(&FleetCar) -> String,
) -> BTreeMap<String, CityHighway> {
    let mut groups: BTreeMap<String, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for (car, p) in rows {
        let g = groups.entry(key(car)).or_default();
        if let Some(e) = error_pct(p.city_mpg, car.measured.city_mpg) {
            g.0.push(e);
        }
        if let Some(e) = error_pct(p.highway_mpg, car.measured.highway_mpg) {
            g.1.push(e);
        }
    }
    groups
        .into_iter()
        .map(|(k, (c, h))| {
            let s = CityHighway {
                city: ErrorStats::of(&c),
                highway: ErrorStats::of(&h),
            };
            (k, s)
        })
        .collect()
}

/// The figures of the modelled cars (each with its prediction) against their measurements.
pub fn summarize(rows: &[(&FleetCar, Predicted)]) -> FleetSummary {
    let city: Vec<f64> = rows
        .iter()
        .filter_map(|(c, p)| error_pct(p.city_mpg, c.measured.city_mpg))
        .collect();
    let hwy: Vec<f64> = rows
        .iter()
        .filter_map(|(c, p)| error_pct(p.highway_mpg, c.measured.highway_mpg))
        .collect();
    let ratio = |k: usize| {
        let model: Vec<f64> = rows
            .iter()
            .map(|(_, p)| p.bag_mpg[k] / p.bag_mpg[2])
            .collect();
        let meas: Vec<f64> = rows
            .iter()
            .filter_map(|(c, _)| Some(c.measured.bag_mpg[k]? / c.measured.bag_mpg[2]?))
            .collect();
        BagRatio {
            model_mean: mean(&model),
            measured_mean: mean(&meas),
        }
    };
    let worst = rows
        .iter()
        .flat_map(|(c, p)| {
            [
                error_pct(p.city_mpg, c.measured.city_mpg).map(|e| (e, "city", c)),
                error_pct(p.highway_mpg, c.measured.highway_mpg).map(|e| (e, "highway", c)),
            ]
        })
        .flatten()
        .max_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
        .map(|(e, test, c)| Worst {
            test_vehicle_id: c.test_vehicle_id.clone(),
            configuration: c.configuration.clone(),
            make: c.make.clone(),
            model: c.model.clone(),
            test,
            error_pct: e,
        });
    FleetSummary {
        city: ErrorStats::of(&city),
        highway: ErrorStats::of(&hwy),
        bag1_over_bag3: ratio(0),
        bag2_over_bag3: ratio(1),
        worst,
        by_gears: breakdown(rows, |c| c.spec.gears.to_string()),
        by_vehicle_type: breakdown(rows, |c| c.vehicle_type.clone()),
    }
}

/// mpg (US) from L/100 km.
pub fn mpg_from_l_per_100km(l: f64) -> f64 {
    235.214_583 / l
}

/// FTP-75's soak between bags 2 and 3, s (40 CFR 86.137: 10 minutes).
pub const FTP_SOAK_S: f64 = 600.0;

/// Builds `spec` with `rules` and drives FTP-75 and HWFET. Errors are one line.
///
/// FTP-75 is driven as EPA drives it: bags 1 and 2 (UDDS) from a cold start, then, after the
/// 10-minute soak, bag 3 (UDDS's first 505 s) from the engine temperature the soak leaves,
/// `theta_3 = theta_0 + (theta_w - theta_0) exp(-600 s / tau_soak)` (the engine is warm at the
/// end of bag 2). HWFET is driven warm, as EPA drives it after its preparation run. The composite is 40 CFR 600's: fuel per distance `0.43 (m_1 + m_2) / (d_1 + d_2)
/// + 0.57 (m_3 + m_2) / (d_3 + d_2)`.
pub fn predict(spec: &CarSpec, rules: &Rules) -> Result<Predicted, String> {
    predict_with(spec, rules, CycleModel::Dynamic)
}

/// [`predict`] with the cycles run by `model` (the dynamic or the quasi-static model).
pub fn predict_with(spec: &CarSpec, rules: &Rules, model: CycleModel) -> Result<Predicted, String> {
    predict_traced(spec, rules, model).map(|d| d.predicted)
}

/// [`predict_with`] with the time the car spent outside EPA's tolerance band
/// ([`drive_epa_tests_traced`], what `atsim vehicle epa` reports).
pub fn predict_traced(
    spec: &CarSpec,
    rules: &Rules,
    model: CycleModel,
) -> Result<EpaDrive, String> {
    let built = build_with(spec, rules).map_err(|e| e.to_string())?;
    drive_epa_tests_traced(built.config, rules.soak_time_constant_s, model)
}

/// Drives `config` through FTP-75 (cold start, soak `soak_time_constant_s`, see [`predict`]) and
/// HWFET (warm), as EPA does, with the cycles run by `model`. A car without a thermal model is
/// hot in every bag.
pub fn drive_epa_tests(
    config: crate::config::VehicleConfig,
    soak_time_constant_s: f64,
    model: CycleModel,
) -> Result<Predicted, String> {
    drive_epa_tests_traced(config, soak_time_constant_s, model).map(|d| d.predicted)
}

/// What [`drive_epa_tests_traced`] gives: the figures and how well the car drove the traces.
#[derive(Debug, Clone, PartialEq)]
pub struct EpaDrive {
    /// The fuel economy figures.
    pub predicted: Predicted,
    /// Time outside EPA's speed tolerance band (+-2 mph, +-1 s) over the three runs (FTP-75
    /// bags 1-2, bag 3, HWFET), s: EPA voids a test with such time, except at full throttle.
    pub time_outside_band_s: f64,
    /// The part of it at full throttle, s.
    pub time_outside_band_full_throttle_s: f64,
}

impl EpaDrive {
    /// Whether the car left EPA's tolerance band on any of the runs (`time_outside_band_s > 0`):
    /// it did not keep up with the cycles, so its figures are not comparable with EPA's. The
    /// rule `atsim vehicle epa` and `atsim fleet` warn by.
    pub fn left_band(&self) -> bool {
        self.time_outside_band_s > 0.0
    }
}

/// A car that left EPA's tolerance band ([`EpaDrive::left_band`]): an entry of `atsim fleet`'s
/// `summary.json` `cars_outside_band`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutsideBand {
    /// `Test Vehicle ID`.
    pub test_vehicle_id: String,
    /// `Test Veh Configuration #`.
    pub configuration: String,
    /// Make.
    pub make: String,
    /// Model.
    pub model: String,
    /// [`EpaDrive::time_outside_band_s`], s.
    pub time_outside_band_s: f64,
    /// [`EpaDrive::time_outside_band_full_throttle_s`], s.
    pub time_outside_band_full_throttle_s: f64,
}

/// The cars of `rows` (each with its drive) that left EPA's tolerance band, in order.
pub fn cars_outside_band<'a>(
    rows: impl IntoIterator<Item = (&'a FleetCar, &'a EpaDrive)>,
) -> Vec<OutsideBand> {
    rows.into_iter()
        .filter(|(_, d)| d.left_band())
        .map(|(c, d)| OutsideBand {
            test_vehicle_id: c.test_vehicle_id.clone(),
            configuration: c.configuration.clone(),
            make: c.make.clone(),
            model: c.model.clone(),
            time_outside_band_s: d.time_outside_band_s,
            time_outside_band_full_throttle_s: d.time_outside_band_full_throttle_s,
        })
        .collect()
}

/// The most cars a band warning names (the tables list them all).
const NAMED_CARS: usize = 10;

/// Where a front end's user finds the fleet's figures, for [`band_warning`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frontend {
    /// `atsim fleet`: `fleet.csv`, `summary.json`, `--model dynamic`.
    Cli,
    /// `atsim.fleet(...)`: the `cars` table, the `summary` dict, `model="dynamic"`.
    Python,
}

/// The warning about the cars that left EPA's speed band (`outside`, of `modelled` cars),
/// without a `warning:` prefix; with the quasi-static model (`quasi`), whose speeds are the
/// trace's, the cars that lack the torque the trace demands. The CLI prints it on stderr, the
/// Python package raises it through `warnings.warn`.
pub fn band_warning(
    outside: &[OutsideBand],
    modelled: usize,
    quasi: bool,
    frontend: Frontend,
) -> String {
    let mut names: Vec<String> = outside
        .iter()
        .take(NAMED_CARS)
        .map(|c| {
            let (id, make, model, t) =
                (&c.test_vehicle_id, &c.make, &c.model, c.time_outside_band_s);
            if quasi {
                format!("{id} ({make} {model}, {t:.1} s)")
            } else {
                format!(
                    "{id} ({make} {model}, {t:.1} s, {:.1} s of it at full throttle)",
                    c.time_outside_band_full_throttle_s
                )
            }
        })
        .collect();
    if outside.len() > NAMED_CARS {
        names.push(format!("and {} more", outside.len() - NAMED_CARS));
    }
    let (dynamic, columns) = match frontend {
        Frontend::Cli => (
            "--model dynamic",
            "time_outside_band_s in fleet.csv, cars_outside_band in summary.json",
        ),
        Frontend::Python => (
            "model=\"dynamic\"",
            "time_outside_band_s in cars, summary['cars_outside_band']",
        ),
    };
    if quasi {
        return format!(
            "{} of {modelled} cars cannot drive the cycles: on the three runs full throttle does not give the torque the trace demands; the quasi-static model follows the trace regardless, so their speeds are the cycles' and their fuel lacks that work: their figures are not comparable with EPA's ({dynamic} shows what the cars do): {} ({columns})",
            outside.len(),
            names.join(", ")
        );
    }
    format!(
        "{} of {modelled} cars left EPA's speed tolerance band (+-2 mph, +-1 s) on the three runs: they do not keep up with the cycles (EPA accepts a deviation only at full throttle), so their figures are not comparable with EPA's: {} ({columns})",
        outside.len(),
        names.join(", ")
    )
}

/// [`drive_epa_tests`] with the time the car spent outside EPA's tolerance band.
pub fn drive_epa_tests_traced(
    config: crate::config::VehicleConfig,
    soak_time_constant_s: f64,
    model: CycleModel,
) -> Result<EpaDrive, String> {
    let density = config
        .engine
        .fuel
        .as_ref()
        .map(|f| f.density_kg_per_l)
        .ok_or("no fuel model")?;
    let mut warm = config.clone();
    if let Some(t) = warm.engine.thermal.as_mut() {
        t.initial_temp_c = t.warm_temp_c;
    }
    let mut hot = config.clone();
    if let Some(t) = hot.engine.thermal.as_mut() {
        t.initial_temp_c = t.initial_temp_c
            + (t.warm_temp_c - t.initial_temp_c) * (-FTP_SOAK_S / soak_time_constant_s).exp();
    }
    let which = model;
    let car = |c: VehicleConfig| -> Result<(Model, Option<QuasiCar>), String> {
        let q = match which {
            CycleModel::QuasiStatic => Some(QuasiCar::new(&c).map_err(|e| e.to_string())?),
            CycleModel::Dynamic => None,
        };
        Ok((Model::new(c).map_err(|e| e.to_string())?, q))
    };
    let model = car(config)?;
    let hot = car(hot)?;
    let warm = car(warm)?;
    let opts = |d: Option<f64>| RunOptions {
        sample_period_s: 1.0,
        duration_s: d,
    };
    let ftp = Cycle::builtin("ftp75").ok_or("no cycle ftp75")?;
    let bag3_start = ftp
        .phases
        .iter()
        .find(|p| p.name == "bag3")
        .map(|p| p.start_s)
        .ok_or("ftp75 has no bag 3")?;
    let keep: Vec<usize> = (0..ftp.time_s.len())
        .filter(|&i| ftp.time_s[i] >= bag3_start - 1e-9)
        .collect();
    let bag3 = Cycle {
        name: "ftp75 bag 3".into(),
        time_s: keep.iter().map(|&i| ftp.time_s[i] - bag3_start).collect(),
        speed_mps: keep.iter().map(|&i| ftp.speed_mps[i]).collect(),
        grade_pct: None,
        phases: vec![],
    };
    let sim = |m: &(Model, Option<QuasiCar>), c: &Cycle, d: Option<f64>| {
        match &m.1 {
            Some(q) => simulate_cycle_quasi_static(q, c, d, &mut NullRecorder),
            None => simulate_cycle(&m.0, c, &opts(d), &mut NullRecorder),
        }
        .map_err(|e| e.to_string())
    };
    let cold = sim(&model, &ftp, Some(bag3_start))?;
    let b3 = sim(&hot, &bag3, None)?;
    let hwy = sim(
        &warm,
        &Cycle::builtin("hwfet").ok_or("no cycle hwfet")?,
        None,
    )?;
    let phase = |n: &str| -> Result<(f64, f64), String> {
        let f = cold.fuel.as_ref().ok_or("no fuel model")?;
        f.phases
            .iter()
            .find(|p| p.name == n)
            .map(|p| (p.fuel_g, p.distance_m))
            .ok_or_else(|| format!("FTP-75 has no {n}"))
    };
    let (m1, d1) = phase("bag1")?;
    let (m2, d2) = phase("bag2")?;
    let f3 = b3.fuel.as_ref().ok_or("no fuel model")?;
    let (m3, d3) = (f3.fuel_g, f3.distance_m);
    let g_per_m = 0.43 * (m1 + m2) / (d1 + d2) + 0.57 * (m3 + m2) / (d3 + d2);
    let mpg = |g_per_m: f64| mpg_from_l_per_100km(g_per_m * 1e5 / 1000.0 / density);
    let p = Predicted {
        city_mpg: mpg(g_per_m),
        highway_mpg: hwy.fuel.as_ref().map_or(f64::NAN, |f| f.mpg_us),
        bag_mpg: [mpg(m1 / d1), mpg(m2 / d2), mpg(m3 / d3)],
    };
    if [
        p.city_mpg,
        p.highway_mpg,
        p.bag_mpg[0],
        p.bag_mpg[1],
        p.bag_mpg[2],
    ]
    .iter()
    .all(|v| v.is_finite() && *v > 0.0)
    {
        let traces = [&cold, &b3, &hwy].map(|r| r.trace.as_ref());
        Ok(EpaDrive {
            predicted: p,
            time_outside_band_s: traces.iter().flatten().map(|t| t.time_outside_band_s).sum(),
            time_outside_band_full_throttle_s: traces
                .iter()
                .flatten()
                .map(|t| t.time_outside_band_full_throttle_s)
                .sum(),
        })
    } else {
        // The figures divide by the distance: a car that did not move through the cycles
        // has none (a Debug dump of NaNs said so before).
        Err(format!(
            "no fuel economy: the car drove {:.0} m in FTP-75's bags 1-2 (12 km long), {:.0} m in bag 3 (5.8 km) and {:.0} m in HWFET (16.5 km): it does not follow the cycles",
            cold.distance_m, b3.distance_m, hwy.distance_m
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_stats_are_the_means_and_the_largest() {
        assert_eq!(error_pct(11.0, Some(10.0)), Some(10.0));
        assert_eq!(error_pct(11.0, None), None);
        let s = ErrorStats::of(&[2.0, -4.0, 1.0]);
        assert_eq!(s.n, 3);
        assert!((s.mae_pct.unwrap() - 7.0 / 3.0).abs() < 1e-12);
        assert!((s.bias_pct.unwrap() + 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.max_abs_pct, Some(4.0));
        let e = ErrorStats::of(&[]);
        assert_eq!(
            (e.n, e.mae_pct, e.bias_pct, e.max_abs_pct),
            (0, None, None, None)
        );
    }

    #[test]
    fn splits_quotes_bom_and_crlf() {
        let r = split_csv("\u{feff}a,\"b, c\",\"d \"\"e\"\"\"\r\n1,2,3\n\n4,\"x\ny\",6");
        let ok: Vec<Vec<String>> = r.into_iter().map(|(_, x)| x.unwrap()).collect();
        assert_eq!(ok[0], ["a", "b, c", "d \"e\""]);
        assert_eq!(ok[1], ["1", "2", "3"]);
        assert_eq!(ok[2], ["4", "x\ny", "6"]);
        let r = split_csv("a,b\n1,\"2\n");
        assert!(r[1].1.is_err());
        let r = split_csv("a,b\n1,2\"x\n3,4\n");
        assert!(r[1].1.is_err(), "{r:?}");
        assert!(r[2].1.is_ok());
    }

    const FILE: &str =
        include_str!("../../../data/vehicles/epa_2022_test_car_list_conventional_AT_train.csv");

    /// Issue 10, point 7: the cycle ordering of a modern spec-built car (the training file's
    /// Mazda CX-30 2.5 6AT) is what measured cars show. A cold start costs UDDS more than 5 %;
    /// FTP-75 spreads it over more distance (between warm and cold UDDS); US06 costs more than
    /// UDDS; warm, WLTC and NEDC are within 3 % for one car at one road load (JRC's finding).
    #[test]
    fn a_spec_built_car_orders_the_cycles_as_measured_cars_do() {
        let (cars, _) = read_test_car_list(FILE).unwrap();
        let cx30 = cars.iter().find(|c| c.model.contains("CX-30")).unwrap();
        let cold = crate::spec::build(&cx30.spec).unwrap().config;
        let mut warm = cold.clone();
        let t = warm.engine.thermal.as_mut().unwrap();
        t.initial_temp_c = t.warm_temp_c;
        let l100 = |c: &VehicleConfig, cycle: &str| {
            let m = Model::new(c.clone()).unwrap();
            let opts = RunOptions {
                sample_period_s: 1.0,
                duration_s: None,
            };
            let cy = Cycle::builtin(cycle).unwrap();
            let r = simulate_cycle(&m, &cy, &opts, &mut NullRecorder).unwrap();
            r.fuel.unwrap().l_per_100km
        };
        let (udds_cold, udds_warm) = (l100(&cold, "udds"), l100(&warm, "udds"));
        let ftp_cold = l100(&cold, "ftp75");
        let us06 = l100(&warm, "us06");
        let (nedc, wltc) = (l100(&warm, "nedc"), l100(&warm, "wltc_class3b"));
        assert!(udds_cold > 1.05 * udds_warm, "{udds_cold} vs {udds_warm}");
        assert!(
            ftp_cold < udds_cold && ftp_cold > udds_warm,
            "{ftp_cold} vs {udds_warm}..{udds_cold}"
        );
        assert!(us06 > udds_warm, "US06 {us06} vs UDDS {udds_warm}");
        assert!(
            (wltc / nedc - 1.0).abs() < 0.03,
            "WLTC {wltc} vs NEDC {nedc}"
        );
    }

    #[test]
    fn reads_the_training_file() {
        let (cars, skipped) = read_test_car_list(FILE).unwrap();
        assert_eq!(cars.len() + skipped.len(), 295, "{skipped:?}");
        // Each car's position among the 295, in file order: 130 of the 261 on even ones.
        assert!(cars.windows(2).all(|w| w[0].index < w[1].index));
        assert!(cars.iter().all(|c| c.index < 295));
        assert_eq!(cars.iter().filter(|c| c.index % 2 == 0).count(), 130);
        // The 33 cars whose FTP has a fourth bag are hybrids (mild and full), and so is the
        // F-Pace MHEV's analytically derived configuration 4 of the same test group as its
        // four-bag configuration 3; nothing else is skipped.
        assert_eq!(skipped.len(), 34, "{skipped:?}");
        assert_eq!(
            skipped
                .iter()
                .filter(|s| s.reason.contains("FE Bag 4"))
                .count(),
            33,
            "{skipped:?}"
        );
        let sibling: Vec<(&str, &str)> = skipped
            .iter()
            .filter(|s| s.reason.contains("Actual Tested Testgroup = MJLXJ03.0FSC"))
            .map(|s| (s.model.as_str(), s.configuration.as_str()))
            .collect();
        assert_eq!(sibling, [("F-Pace MHEV", "4")]);
        assert!(skipped.iter().any(|s| s.test_vehicle_id == "22-VK5H"));
        // The Charger's FTP has FE Bag 4 = 0: no fourth bag, modelled.
        assert!(cars.iter().any(|c| c.test_vehicle_id == "L2LDD7713"));
        let bmw = cars
            .iter()
            .find(|c| c.test_vehicle_id == "8B66909")
            .unwrap();
        assert_eq!(bmw.measured.city_mpg, Some(33.7));
        assert_eq!(bmw.spec.gears, 8);
        // Four cars' repeats disagree by 17-50 % (the next largest spread is 11 %): no reference.
        let refused: Vec<&FleetCar> = cars
            .iter()
            .filter(|c| !c.measured.note.is_empty())
            .collect();
        assert_eq!(refused.len(), 4, "{refused:?}");
        for c in &cars {
            let has = c.measured.note.is_empty();
            assert_eq!(c.measured.city_mpg.is_some(), has, "{c:?}");
            assert_eq!(c.measured.highway_mpg.is_some(), has, "{c:?}");
        }
    }

    /// The training file's header, a column's index by name, and the fields of its first row
    /// for which `pick(fields, col)` holds.
    fn first_row(
        pick: impl Fn(&[String], &dyn Fn(&str) -> usize) -> bool,
    ) -> (&'static str, impl Fn(&str) -> usize, Vec<String>) {
        let mut lines = FILE.lines();
        let header = lines.next().unwrap();
        let cols: Vec<String> = split_csv(header)[0].1.clone().unwrap();
        let col = move |n: &str| cols.iter().position(|c| c == n).unwrap();
        let row = lines
            .map(|l| split_csv(l)[0].1.clone().unwrap())
            .find(|f| pick(f, &col))
            .unwrap();
        (header, col, row)
    }

    /// A CSV line of quoted fields.
    fn csv_line(fields: &[String]) -> String {
        fields
            .iter()
            .map(|x| format!("\"{}\"", x.replace('"', "\"\"")))
            .collect::<Vec<_>>()
            .join(",")
    }

    #[test]
    fn repeats_that_disagree_are_no_reference() {
        let (header, col, ftp) = first_row(|f, col| f[col("Test Category")] == "FTP");
        let fe: f64 = ftp[col("RND_ADJ_FE")].parse().unwrap();
        let with = |id: &str, factor: f64| {
            let mut f = ftp.clone();
            f[col("Test Vehicle ID")] = id.into();
            let twice = csv_line(&f);
            f[col("RND_ADJ_FE")] = format!("{}", fe * factor);
            format!("{twice}\n{}", csv_line(&f))
        };
        let text = format!(
            "{header}\n{}\n{}\n",
            with("CLOSE", 1.10),
            with("APART", 1.20)
        );
        let (cars, skipped) = read_test_car_list(&text).unwrap();
        assert!(skipped.is_empty(), "{skipped:?}");
        let close = cars.iter().find(|c| c.test_vehicle_id == "CLOSE").unwrap();
        let apart = cars.iter().find(|c| c.test_vehicle_id == "APART").unwrap();
        assert!((close.measured.city_mpg.unwrap() - 1.05 * fe).abs() < 1e-9);
        assert!(close.measured.note.is_empty());
        assert!(close.measured.bag_mpg[0].is_some());
        assert_eq!(apart.measured.city_mpg, None);
        assert_eq!(apart.measured.bag_mpg, [None; 3]);
        assert!(
            apart.measured.note.contains("FTP tests disagree")
                && apart.measured.note.contains("20 %"),
            "{}",
            apart.measured.note
        );
    }

    #[test]
    fn a_four_bag_ftp_is_a_hybrid_and_skipped() {
        assert!(is_hybrid_test(Some(28.2)));
        assert!(!is_hybrid_test(Some(0.0)));
        assert!(!is_hybrid_test(None));
        assert!(!is_hybrid_test(Some(f64::NAN)));
        let (header, col, ftp) =
            first_row(|f, col| f[col("Test Category")] == "FTP" && f[col("FE Bag 4")].is_empty());
        let with = |id: &str, bag4: &str, group: &str| {
            let mut f = ftp.clone();
            f[col("Test Vehicle ID")] = id.into();
            f[col("FE Bag 4")] = bag4.into();
            f[col("Actual Tested Testgroup")] = group.into();
            csv_line(&f)
        };
        let text = format!(
            "{header}\n{}\n{}\n{}\n{}\n",
            with("HYBRID", "30.5", "MHYB"),
            with("ZERO", "0", "MZERO"),
            with("EMPTY", "", ""),
            with("SIBLING", "", "MHYB")
        );
        let (cars, skipped) = read_test_car_list(&text).unwrap();
        let ids: Vec<&str> = cars.iter().map(|c| c.test_vehicle_id.as_str()).collect();
        assert_eq!(ids, ["ZERO", "EMPTY"]);
        // The position in the file counts the skipped car: the held-out partition stays.
        let index: Vec<usize> = cars.iter().map(|c| c.index).collect();
        assert_eq!(index, [1, 2]);
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert_eq!(skipped[0].test_vehicle_id, "HYBRID");
        assert!(
            skipped[0].reason.contains("FE Bag 4 = 30.5") && skipped[0].reason.contains("hybrid"),
            "{}",
            skipped[0].reason
        );
        // A configuration of the hybrid's test group without bags of its own is that hybrid.
        assert_eq!(skipped[1].test_vehicle_id, "SIBLING");
        assert!(
            skipped[1].reason.contains("Actual Tested Testgroup = MHYB")
                && skipped[1].reason.contains("hybrid"),
            "{}",
            skipped[1].reason
        );
    }

    /// A file whose headers are in another case or spacing (units in capitals, say) and whose
    /// codes are in lower case is read as EPA's own: the same cars with the same specs.
    #[test]
    fn headers_and_codes_in_another_case_are_read() {
        let mut lines = FILE.lines();
        let header = lines.next().unwrap();
        let rows: Vec<&str> = lines.take(12).collect();
        let (cars, skipped) = read_test_car_list(
            &[header]
                .iter()
                .chain(&rows)
                .copied()
                .collect::<Vec<_>>()
                .join("\n"),
        )
        .unwrap();
        assert!(!cars.is_empty() && skipped.is_empty(), "{skipped:?}");
        let odd_header = split_csv(header)[0]
            .1
            .clone()
            .unwrap()
            .iter()
            .map(|h| format!(" {}", h.to_uppercase().replace(' ', "  ")))
            .collect::<Vec<_>>();
        let cols: Vec<String> = split_csv(header)[0].1.clone().unwrap();
        let lower = [
            "Test Category",
            "Tested Transmission Type Code",
            "Drive System Code",
            "Transmission Lockup?",
        ]
        .map(|n| cols.iter().position(|c| c == n).unwrap());
        let odd_rows: Vec<String> = rows
            .iter()
            .map(|r| {
                let mut f = split_csv(r)[0].1.clone().unwrap();
                for &i in &lower {
                    f[i] = f[i].to_lowercase();
                }
                csv_line(&f)
            })
            .collect();
        let text = [csv_line(&odd_header)]
            .into_iter()
            .chain(odd_rows)
            .collect::<Vec<_>>()
            .join("\n");
        let (odd_cars, odd_skipped) = read_test_car_list(&text).unwrap();
        assert!(odd_skipped.is_empty(), "{odd_skipped:?}");
        assert_eq!(odd_cars.len(), cars.len());
        for (a, b) in cars.iter().zip(&odd_cars) {
            assert_eq!(a.spec, b.spec);
            assert_eq!(a.measured, b.measured);
        }
    }

    /// EPA's list holds a flexible-fuel car's E85 tests ("E85 (85% Ethanol 15% EPA Unleaded
    /// Gasoline)", a quarter fewer mpg) and cold-CO tests at -7 C beside its certification
    /// gasoline tests: only the gasoline tests are the car's reference, whichever row comes
    /// first, and a car with gasoline tests is modelled.
    #[test]
    fn e85_and_cold_co_rows_are_not_the_gasoline_reference() {
        let (header, col, row) = first_row(|f, c| f[c("Test Category")] == "FTP");
        let (cars, _) = read_test_car_list(&[header, &csv_line(&row)].join("\n")).unwrap();
        let set = |fuel: &str, fe: &str| {
            let mut f = row.clone();
            f[col("Test Fuel Type Description")] = fuel.to_string();
            f[col("RND_ADJ_FE")] = fe.to_string();
            csv_line(&f)
        };
        let fe: f64 = row[col("RND_ADJ_FE")].parse().unwrap();
        let text = [
            header.to_string(),
            set(
                "E85 (85% Ethanol 15% EPA Unleaded Gasoline)",
                &format!("{:.1}", 0.74 * fe),
            ),
            set("Cold CO Regular (Tier 2)", &format!("{:.1}", 0.8 * fe)),
            csv_line(&row),
        ]
        .join("\n");
        let (mixed, skipped) = read_test_car_list(&text).unwrap();
        assert!(skipped.is_empty(), "{skipped:?}");
        assert_eq!(mixed.len(), 1);
        assert_eq!(mixed[0].measured, cars[0].measured);
        assert_eq!(mixed[0].spec, cars[0].spec);
        // A car tested on E85 alone is not a gasoline car.
        let text = [
            header.to_string(),
            set("E85 (85% Ethanol 15% EPA Unleaded Gasoline)", "20.0"),
        ]
        .join("\n");
        let (none, skipped) = read_test_car_list(&text).unwrap();
        assert!(none.is_empty());
        assert!(
            skipped[0].reason.contains("E85") && skipped[0].reason.contains("gasoline"),
            "{skipped:?}"
        );
    }

    /// A car with a test on electricity (a plug-in hybrid's charge-depleting test) is not a
    /// conventional car, whatever its gasoline tests say.
    #[test]
    fn a_car_with_an_electricity_test_is_a_plug_in_hybrid_and_skipped() {
        let (header, col, row) = first_row(|f, c| f[c("Test Category")] == "FTP");
        let mut ev = row.clone();
        ev[col("Test Fuel Type Description")] = "Electricity".to_string();
        let text = [header.to_string(), csv_line(&row), csv_line(&ev)].join("\n");
        let (cars, skipped) = read_test_car_list(&text).unwrap();
        assert!(cars.is_empty(), "{cars:?}");
        assert!(
            skipped[0].reason.contains("Electricity") && skipped[0].reason.contains("plug-in"),
            "{skipped:?}"
        );
        // A car tested on electricity alone is an electric car: not gasoline.
        let (cars, skipped) =
            read_test_car_list(&[header.to_string(), csv_line(&ev)].join("\n")).unwrap();
        assert!(cars.is_empty());
        assert!(
            skipped[0].reason.contains("only gasoline") && !skipped[0].reason.contains("plug-in"),
            "{skipped:?}"
        );
    }

    #[test]
    fn bad_rows_are_skipped_with_field_and_rule() {
        let mut lines = FILE.lines();
        let header = lines.next().unwrap();
        let row = lines.next().unwrap();
        let cols: Vec<&str> = header.split(',').collect();
        let set = |name: &str, v: &str| {
            let fields = split_csv(row)[0].1.clone().unwrap();
            let i = cols.iter().position(|c| *c == name).unwrap();
            let mut f = fields.clone();
            f[i] = v.to_string();
            f[5] = format!("ID{name}");
            f.iter()
                .map(|x| {
                    if x.contains(',') {
                        format!("\"{x}\"")
                    } else {
                        x.clone()
                    }
                })
                .collect::<Vec<_>>()
                .join(",")
        };
        let text = [
            header.to_string(),
            set("Equivalent Test Weight (lbs.)", "0"),
            set("Test Veh Displacement (L)", "-2"),
            set("Target Coef B (lbf/mph)", "-3"),
            set("Tested Transmission Type Code", "CVT"),
            "1,2,\"unterminated".to_string(),
        ]
        .join("\n");
        let (cars, skipped) = read_test_car_list(&text).unwrap();
        assert!(cars.is_empty());
        let reasons: Vec<&str> = skipped.iter().map(|s| s.reason.as_str()).collect();
        assert_eq!(reasons.len(), 5, "{reasons:?}");
        for what in [
            "'Equivalent Test Weight (lbs.)' = 0: must be greater than 0",
            "'Test Veh Displacement (L)' = -2",
            "'Target Coef A/B/C'",
            "CVT",
            "malformed CSV",
        ] {
            assert!(
                reasons.iter().any(|r| r.contains(what)),
                "{what}: {reasons:?}"
            );
        }
        assert!(read_test_car_list("a,b\n1,2\n")
            .unwrap_err()
            .to_string()
            .contains("Test Vehicle ID"));
    }
}
