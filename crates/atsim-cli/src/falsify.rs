//! `atsim falsify`: searches the benchmark's inputs for a violation of a requirement.
//!
//! One search (no `--trials`) writes into `--out DIR`:
//! `counterexample.toml` (or `best.toml` when the budget ran out first: the least robust input
//! found), a scenario file that `atsim run --preset P --scenario FILE` and
//! `atsim check --preset P --scenario FILE --requirement NAME` reproduce exactly, and
//! `falsification.json` (printed with `--json`; otherwise one line says what was found). With
//! `--trials T` it runs the ARCH protocol (trial `i` with seed `S + i`), prints a table (with
//! `--json` the campaign's JSON), and writes `campaign.json`, `trials.csv` and `counterexamples/trial-NN.toml` for each
//! successful trial. The folder is written atomically. The exit status is 0 whether or not a
//! counterexample was found (see `"falsified"`); 1 on bad input.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use atsim::analysis::stl::Formula;
use atsim::falsify::{
    campaign, falsify, Campaign, Falsification, InputSpace, Instance, ParallelMap, Problem,
    SearchSettings, TraceRecorder, SAMPLE_PERIOD_S,
};
use atsim::scenario::Scenario;
use atsim::simulation::{simulate, Model, RunOptions};
use atsim::units::NM_PER_LBF_FT;
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use crate::check::{builtin, json_value, spec, Requirement};
use crate::output::{OutFile, Staging};

#[derive(Args)]
pub struct FalsifyArgs {
    /// Preset (see `atsim list`).
    #[arg(long, default_value = crate::select::DEFAULT_PRESET)]
    preset: String,
    /// Vehicle file (TOML, as `atsim preset show` prints) instead of a preset.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    vehicle: Option<std::path::PathBuf>,
    /// Built-in requirement: AT1, AT2, AT51..AT54, AT6a, AT6b, AT6c, AT6abc.
    #[arg(
        long,
        alias = "requirements",
        value_name = "NAME",
        required_unless_present = "spec",
        conflicts_with = "spec"
    )]
    requirement: Option<String>,
    /// A requirement as an STL formula instead of a built-in name.
    #[arg(long, value_name = "FORMULA", allow_hyphen_values = true)]
    spec: Option<String>,
    /// ARCH input instance: 1 (piecewise-linear, points every 2 s) or 2 (piecewise-constant,
    /// 5 s apart).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 2,
        allow_hyphen_values = true
    )]
    instance: u32,
    /// Largest number of simulations per search.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 300,
        allow_hyphen_values = true
    )]
    budget: usize,
    /// Seed (trial i of a campaign uses seed + i).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1,
        allow_hyphen_values = true
    )]
    seed: u64,
    /// Run T independent trials (the ARCH protocol) and report statistics.
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    trials: Option<usize>,
    /// Output folder (replaced when the search completes).
    #[arg(long, value_name = "DIR", default_value = "falsify-out")]
    out: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    jobs: Option<usize>,
    /// Latin-hypercube points evaluated after the corner inputs, before CMA-ES starts
    /// (default 50).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    initial_samples: Option<usize>,
    /// CMA-ES initial step size as a fraction of the search range (default 0.38 / sqrt(dimension)).
    #[arg(long, value_name = "X", allow_hyphen_values = true)]
    sigma0: Option<f64>,
    /// CMA-ES population size (default 4 + floor(3 ln n)).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    population: Option<usize>,
    /// Margin by which the search box extends beyond the input ranges (fraction of the range;
    /// points outside are clipped onto the bounds).
    #[arg(long, value_name = "X", allow_hyphen_values = true)]
    bound_margin: Option<f64>,
    /// Skip the corner inputs of the initial design.
    #[arg(long)]
    no_corners: bool,
    /// Vary every control point, also those after the requirement's horizon.
    #[arg(long)]
    all_points: bool,
    /// Print one JSON object instead of a line or table.
    #[arg(long)]
    json: bool,
}

/// Most trials of a campaign.
const MAX_TRIALS: usize = 10_000;
/// Most simulations one command may ask for (trials x budget).
const MAX_SIMULATIONS: f64 = 1e7;

/// Most worker threads: 8 per core.
pub fn max_jobs() -> usize {
    8 * std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Evaluates batches on rayon's pool.
struct Rayon;

impl ParallelMap for Rayon {
    fn map<T: Send, F: Fn(usize) -> T + Sync>(&self, n: usize, f: F) -> Vec<T> {
        (0..n).into_par_iter().map(&f).collect()
    }
}

/// The input of a point, in the benchmark's terms.
#[derive(Serialize)]
struct InputJson {
    interpolation: &'static str,
    times_s: Vec<f64>,
    throttle_pct: Vec<f64>,
    brake_nm: Vec<f64>,
    brake_lbf_ft: Vec<f64>,
    unit_point: Vec<f64>,
}

fn input_json(space: &InputSpace, u: &[f64]) -> InputJson {
    let (throttle, brake) = space.values(u);
    InputJson {
        interpolation: match space.instance {
            Instance::One => "linear",
            Instance::Two => "previous",
        },
        times_s: space.times_s.clone(),
        throttle_pct: throttle,
        brake_lbf_ft: brake.iter().map(|b| b / NM_PER_LBF_FT).collect(),
        brake_nm: brake,
        unit_point: u.to_vec(),
    }
}

fn settings(a: &FalsifyArgs) -> Result<SearchSettings> {
    if a.budget == 0 {
        bail!("--budget = 0: must be at least 1 simulation");
    }
    if a.budget as f64 > MAX_SIMULATIONS {
        bail!(
            "--budget = {}: must be at most {MAX_SIMULATIONS:e} simulations",
            a.budget
        );
    }
    let mut s = SearchSettings::new(a.budget, a.seed);
    if let Some(k) = a.initial_samples {
        if k > a.budget {
            bail!(
                "--initial-samples = {k}: must be at most --budget ({}): the points after the budget are never simulated",
                a.budget
            );
        }
        s.initial_samples = k;
    }
    if let Some(x) = a.sigma0 {
        if !(x.is_finite() && x > 0.0) {
            bail!(
                "--sigma0 = {}: must be a finite number greater than 0",
                atsim::error::shorten(x.to_string())
            );
        }
        s.sigma0 = Some(x);
    }
    if let Some(m) = a.bound_margin {
        if !(m.is_finite() && (0.0..=10.0).contains(&m)) {
            bail!(
                "--bound-margin = {}: must lie within 0..10",
                atsim::error::shorten(m.to_string())
            );
        }
        s.bound_margin = m;
    }
    s.corners = !a.no_corners;
    s.trim = !a.all_points;
    if let Some(p) = a.population {
        let max = atsim::optim::cmaes::MAX_POPULATION;
        if !(2..=max).contains(&p) {
            bail!("--population = {p}: must lie within 2..={max}");
        }
        s.population = Some(p);
    }
    Ok(s)
}

/// Robustness of `req` on the full run of `scenario`, as `atsim check` computes it.
fn full_run_robustness(model: &Model, scenario: &Scenario, req: &Formula) -> Result<f64> {
    let mut rec = TraceRecorder::for_formulas([req])?;
    let opts = RunOptions {
        sample_period_s: SAMPLE_PERIOD_S,
        duration_s: None,
    };
    simulate(model, scenario, &opts, &mut rec)?;
    Ok(req.robustness(&rec)?.value)
}

fn scenario_file(space: &InputSpace, u: &[f64], ctx: &Ctx<'_>, title: &str) -> String {
    let mut text = String::new();
    let _ = writeln!(text, "# {title}");
    let _ = writeln!(text, "# requirement {}: {}", ctx.req.name, ctx.req.formula);
    let _ = writeln!(
        text,
        "# reproduce: atsim check {} --scenario THIS_FILE {}",
        ctx.car_flag(),
        ctx.check_flag()
    );
    text.push_str(&space.scenario(u).to_toml_string());
    text
}

fn write_file(staging: &Staging, file: OutFile, text: &str) -> Result<()> {
    let p = staging.path(file);
    fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))
}

pub fn run(a: &FalsifyArgs) -> Result<()> {
    crate::output::check_out(&a.out)?;
    let settings = settings(a)?;
    if a.trials == Some(0) {
        bail!("--trials = 0: must be at least 1");
    }
    if let Some(t) = a.trials {
        if t > MAX_TRIALS {
            bail!("--trials = {t}: must be at most {MAX_TRIALS}");
        }
        let sims = t as f64 * a.budget as f64;
        if sims > MAX_SIMULATIONS {
            bail!(
                "--trials {t} x --budget {}: up to {sims:e} simulations, more than the limit of {MAX_SIMULATIONS:e}",
                a.budget
            );
        }
    }
    if let Some(j) = a.jobs {
        let limit = max_jobs();
        if j == 0 || j > limit {
            bail!("--jobs = {j}: must lie within 1..={limit} (8 threads per core)");
        }
    }
    let instance = Instance::from_number(a.instance).map_err(|e| anyhow!("--{e}"))?;
    let req = match (&a.requirement, &a.spec) {
        (Some(n), _) => builtin(n)?,
        (None, Some(text)) => spec(text, "spec".into())?,
        (None, None) => bail!("give --requirement NAME or --spec FORMULA"),
    };
    let (config, car) = crate::select::CarSelection {
        preset: a.preset.clone(),
        vehicle: a.vehicle.clone(),
    }
    .load()?;
    let space = InputSpace::arch(instance);
    crate::select::check_work(
        &config,
        space.horizon_s,
        SAMPLE_PERIOD_S,
        "the sample period",
        0,
    )?;
    let model = Model::new(config).map_err(|e| anyhow!("preset '{car}': {e}"))?;
    let problem = Problem::new(&model, &req.formula, space.clone())?;
    // A formula that looks past the 30 s inputs has the same verdict for every input: refused
    // as `check` refuses it.
    if let Some(m) = problem.empty_window(&req.label())? {
        bail!("{m}");
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = a.jobs {
        pool = pool.num_threads(j);
    }
    let pool = pool
        .build()
        .map_err(|e| anyhow!("cannot start worker threads: {e}"))?;
    let ctx = Ctx {
        a,
        car: &car,
        req: &req,
        model: &model,
        space: &space,
        settings: &settings,
        dimension: settings.dimension(&problem),
    };
    match a.trials {
        None => {
            let r = pool.install(|| falsify(&problem, &settings, &Rayon))?;
            ctx.single(&r)
        }
        Some(t) => {
            let c = pool.install(|| campaign(&problem, &settings, t, &Rayon))?;
            ctx.campaign(&c)
        }
    }
}

struct Ctx<'a> {
    a: &'a FalsifyArgs,
    /// The car's name (preset, or the vehicle file's `name`).
    car: &'a str,
    req: &'a Requirement,
    model: &'a Model,
    space: &'a InputSpace,
    settings: &'a SearchSettings,
    /// Dimension of the search (the control points it varies).
    dimension: usize,
}

#[derive(Serialize)]
struct SearchJson {
    method: &'static str,
    dimension: usize,
    corners: bool,
    initial_samples: usize,
    sigma0: f64,
    population: usize,
    bound_margin: f64,
}

/// What every report starts with.
#[derive(Serialize)]
struct Header<'a> {
    requirement: &'a str,
    formula: String,
    preset: &'a str,
    instance: u32,
    budget: usize,
    seed: u64,
    search: SearchJson,
}

/// `falsification.json`.
#[derive(Serialize)]
struct SingleJson<'a> {
    #[serde(flatten)]
    header: Header<'a>,
    falsified: bool,
    robustness: serde_json::Value,
    simulations: usize,
    simulations_run: usize,
    wall_time_s: f64,
    simulated_s: f64,
    generations: usize,
    restarts: usize,
    input: InputJson,
    scenario_file: &'a str,
    reproduce: String,
}

/// The campaign statistics (stdout), and with `per_trial` `campaign.json`.
#[derive(Serialize)]
struct CampaignJson<'a> {
    #[serde(flatten)]
    header: Header<'a>,
    trials: usize,
    successes: usize,
    success_rate: f64,
    mean_simulations: Option<f64>,
    median_simulations: Option<f64>,
    mean_robustness_failures: Option<f64>,
    simulations_run: usize,
    wall_time_s: f64,
    simulated_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    per_trial: Option<Vec<TrialJson>>,
}

#[derive(Serialize)]
struct TrialJson {
    trial: usize,
    seed: u64,
    falsified: bool,
    robustness: serde_json::Value,
    simulations: usize,
    simulations_run: usize,
    wall_time_s: f64,
    input: InputJson,
}

impl Ctx<'_> {
    fn header(&self) -> Header<'_> {
        Header {
            requirement: &self.req.name,
            formula: self.req.formula.to_string(),
            preset: self.car,
            instance: self.space.instance.number(),
            budget: self.settings.budget,
            seed: self.settings.seed,
            search: SearchJson {
                method: "corner inputs and a Latin hypercube, then CMA-ES (Hansen's weights and rates, IPOP restarts) on the control points up to the requirement's horizon, in the input box widened by bound_margin and clipped",
                dimension: self.dimension,
                corners: self.settings.corners,
                initial_samples: self.settings.initial_samples.min(
                    self.settings.budget - if self.settings.corners { 4.min(self.settings.budget) } else { 0 },
                ),
                sigma0: self.settings.sigma0_for(self.dimension),
                population: self
                    .settings
                    .population
                    .unwrap_or_else(|| atsim::optim::default_population(self.dimension)),
                bound_margin: self.settings.bound_margin,
            },
        }
    }

    /// How the reproducing command names the car.
    fn car_flag(&self) -> String {
        match &self.a.vehicle {
            Some(p) => format!("--vehicle {}", p.display()),
            None => format!("--preset {}", self.a.preset),
        }
    }

    fn check_flag(&self) -> String {
        match &self.a.requirement {
            Some(_) => format!("--requirement {}", self.req.name),
            None => format!("--spec '{}'", self.req.formula),
        }
    }

    fn single(&self, r: &Falsification) -> Result<()> {
        let file = if r.falsified {
            OutFile::Counterexample
        } else {
            OutFile::Best
        };
        let file_name = file.name();
        let scenario = self.space.scenario(&r.best_point);
        let full = full_run_robustness(self.model, &scenario, &self.req.formula)?;
        if full.to_bits() != r.robustness.to_bits() && r.robustness.is_finite() {
            crate::note!(
                "warning: robustness on the full run {full} differs from the search's {}",
                r.robustness
            );
        }
        let dir = self.a.out.display();
        let out = SingleJson {
            header: self.header(),
            falsified: r.falsified,
            robustness: json_value(full),
            simulations: r.simulations,
            simulations_run: r.simulations_run,
            wall_time_s: r.wall_time_s,
            simulated_s: r.simulated_s,
            generations: r.generations,
            restarts: r.restarts,
            input: input_json(self.space, &r.best_point),
            scenario_file: file_name,
            reproduce: format!(
                "atsim check {} --scenario {dir}/{file_name} {}",
                self.car_flag(),
                self.check_flag()
            ),
        };
        let title = if r.falsified {
            format!(
                "counterexample found by atsim falsify (instance {}, seed {}, {} simulations): robustness {full}",
                self.space.instance.number(),
                r.seed,
                r.simulations
            )
        } else {
            format!(
                "least robust input found by atsim falsify (instance {}, seed {}, {} simulations): robustness {full}",
                self.space.instance.number(),
                r.seed,
                r.simulations
            )
        };
        crate::finite::check("falsification.json", &out)?;
        let staging = Staging::new(&self.a.out)?;
        write_file(
            &staging,
            file,
            &scenario_file(self.space, &r.best_point, self, &title),
        )?;
        let json = serde_json::to_string_pretty(&out)?;
        write_file(&staging, OutFile::Falsification, &(json.clone() + "\n"))?;
        staging.commit()?;
        if self.a.json {
            crate::emit(&format!("{json}\n"))
        } else {
            crate::emit(&format!(
                "{}: {} after {} simulations in {:.2} s, robustness {full}; wrote {dir}/{{{file_name}, falsification.json}}\n",
                self.req.name,
                if r.falsified { "falsified" } else { "not falsified" },
                r.simulations,
                r.wall_time_s
            ))
        }
    }

    fn campaign(&self, c: &Campaign) -> Result<()> {
        let summary = |per_trial| CampaignJson {
            header: self.header(),
            trials: c.trials,
            successes: c.successes,
            success_rate: c.success_rate,
            mean_simulations: c.mean_simulations,
            median_simulations: c.median_simulations,
            mean_robustness_failures: c.mean_robustness_failures,
            simulations_run: c.simulations_run,
            wall_time_s: c.wall_time_s,
            simulated_s: c.per_trial.iter().map(|t| t.result.simulated_s).sum(),
            per_trial,
        };
        let per_trial: Vec<TrialJson> = c
            .per_trial
            .iter()
            .map(|t| TrialJson {
                trial: t.trial,
                seed: t.result.seed,
                falsified: t.result.falsified,
                robustness: json_value(t.result.robustness),
                simulations: t.result.simulations,
                simulations_run: t.result.simulations_run,
                wall_time_s: t.result.wall_time_s,
                input: input_json(self.space, &t.result.best_point),
            })
            .collect();

        crate::finite::check("campaign.json", &summary(None))?;
        let staging = Staging::new(&self.a.out)?;
        let mut csv = String::from(
            "trial,seed,falsified,simulations,simulations_run,robustness,wall_time_s\n",
        );
        for t in &c.per_trial {
            let r = &t.result;
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{}",
                t.trial,
                r.seed,
                r.falsified,
                r.simulations,
                r.simulations_run,
                r.robustness,
                r.wall_time_s
            );
        }
        write_file(&staging, OutFile::Trials, &csv)?;
        write_file(
            &staging,
            OutFile::Campaign,
            &(serde_json::to_string_pretty(&summary(Some(per_trial)))? + "\n"),
        )?;
        if c.successes > 0 {
            let sub = staging.counterexamples();
            fs::create_dir(&sub).with_context(|| format!("cannot create {}", sub.display()))?;
            for t in c.per_trial.iter().filter(|t| t.result.falsified) {
                let title = format!(
                    "counterexample of trial {} (seed {}, {} simulations): robustness {}",
                    t.trial, t.result.seed, t.result.simulations, t.result.robustness
                );
                let text = scenario_file(self.space, &t.result.best_point, self, &title);
                let p: &Path = &sub.join(format!("trial-{:02}.toml", t.trial));
                fs::write(p, text).with_context(|| format!("cannot write {}", p.display()))?;
            }
        }
        staging.commit()?;
        if self.a.json {
            crate::emit(&format!(
                "{}\n",
                serde_json::to_string_pretty(&summary(None))?
            ))
        } else {
            crate::emit(&table(
                &self.req.name,
                self.space.instance.number(),
                self.settings.budget,
                c,
            ))
        }
    }
}

/// The human table of a campaign.
fn table(name: &str, instance: u32, budget: usize, c: &Campaign) -> String {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<12} {:>8} {:>6} {:>6} {:>9} {:>8} {:>9} {:>11} {:>12} {:>8}",
        "requirement",
        "instance",
        "budget",
        "trials",
        "falsified",
        "success",
        "mean sims",
        "median sims",
        "rob. (fails)",
        "wall s"
    );
    let _ = writeln!(
        s,
        "{:<12} {:>8} {:>6} {:>6} {:>9} {:>7.0}% {:>9} {:>11} {:>12} {:>8.2}",
        name,
        instance,
        budget,
        c.trials,
        c.successes,
        100.0 * c.success_rate,
        f(c.mean_simulations),
        f(c.median_simulations),
        c.mean_robustness_failures
            .map_or("-".to_string(), |x| format!("{x:.4}")),
        c.wall_time_s
    );
    s
}
