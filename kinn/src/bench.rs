//! The Fig. 8 benchmark: every method × scenario on the same targets, tolerances and time
//! limits, with the time per query and the training time; beside KINN, rows that isolate the
//! network (a constant seed, the nearest training target's solution and KINN's answer, each +
//! K LM steps, through the same pipeline and verification), every row but the search methods
//! timed by one harness, and where KINN + K LM is faster than a constant seed at equal success.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::Device;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_kinematics::{Pose, Tolerance};
use unbolt_store::{RunDir, RunState};

use crate::accuracy::Accuracy;
use crate::config::{KinnConfig, LossKind, TrainConfig};
use crate::ddpg::{DdpgConfig, DdpgSummary, train_ddpg};
use crate::error::{Error, Result};
use crate::inference::KinnModel;
use crate::search::{SearchConfig, query_seed, random_jacobian_search, random_search};
use crate::seeded::{
    ConstantSeed, Pipeline, SeedKind, Start, TrainingSolutions, choose_constant, exact_stop,
};
use crate::shared::{paper_formulation, train_shared};
use crate::supervised::{AnnConfig, AnnData, AnnSummary, ann_data, fit_ann};
use crate::targets::sample_targets;
use crate::timing::{Timing, TimingConfig, measure};
use crate::training::{TrainObserver, TrainOutcome, Trained, train, training_targets, validate};
use crate::tuning::{Search, Tuned, TuningConfig, tune};
use unbolt_cards::kinn::FrameKind;
use unbolt_cards::kinn::OrientationInput;
use unbolt_cards::kinn::Scenario;
use unbolt_cards::kinn::refine_options;
use unbolt_cards::kinn::{Outcome, Solution, evaluate_closed_form};
use unbolt_store::seed;

/// The benchmark's config (`experiments/kinn/fig8.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Fig8Config {
    /// Seed of the evaluation targets and every baseline.
    pub seed: u64,
    /// KINN training configs, one per scenario, relative to this file.
    pub scenarios: Vec<PathBuf>,
    /// Evaluation targets per scenario (network methods and the closed form).
    pub queries: usize,
    /// Queries timed one at a time (batch 1).
    pub single_queries: usize,
    /// Levenberg–Marquardt steps of the "KINN + refine" row (the deployed pipeline).
    pub refine_steps: usize,
    /// How every row is timed (warm-up, repeats).
    pub timing: TimingConfig,
    /// The rows that isolate the network: constant seed, nearest training target and KINN,
    /// each + K LM steps.
    pub seeded: SeededConfig,
    /// Where the KINN training runs go (one run directory per scenario and config).
    pub run_dir: PathBuf,
    /// Train the KINN scenarios in parallel threads (one per scenario).
    pub parallel_training: bool,
    /// Random sampling.
    pub rs: SearchConfig,
    /// Random sampling + Jacobian iteration.
    pub rs_jacobian: SearchConfig,
    /// Supervised ANN.
    pub ann: AnnConfig,
    /// DDPG.
    pub ddpg: DdpgConfig,
    /// The learned baselines' hyper-parameter search.
    pub tuning: TuningConfig,
    /// The paper's own formulation (eq. 16–18: one network for the SAU and the MAU, told apart
    /// by the flag; RPY input, world frame, squared loss) as rows of both whole-body
    /// scenarios; absent: no such rows.
    pub paper_formulation: Option<PaperFormulation>,
    /// Ablation runs (`[[ablation]]`): KINN configs with one setting changed.
    pub ablation: Vec<Variant>,
}

impl Default for Fig8Config {
    fn default() -> Self {
        Self {
            seed: 8,
            scenarios: Vec::new(),
            queries: 10_000,
            single_queries: 1000,
            refine_steps: 10,
            timing: TimingConfig::default(),
            seeded: SeededConfig::default(),
            run_dir: PathBuf::from("runs/fig8"),
            parallel_training: true,
            rs: SearchConfig::default(),
            rs_jacobian: SearchConfig::default(),
            ann: AnnConfig::default(),
            ddpg: DdpgConfig::default(),
            tuning: TuningConfig::default(),
            paper_formulation: None,
            ablation: Vec::new(),
        }
    }
}

/// The seeded rows (`[seeded]` of the benchmark config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeededConfig {
    /// Levenberg–Marquardt steps K of the whole-body rows, one row per start and K (DC: the
    /// closed-form arm instead, one row per start).
    pub lm_steps: Vec<usize>,
    /// Apply the verified fallback (the one "KINN + refine" uses) to every seeded row's failing
    /// answers; `false`: to none, a failing answer counts as a failure.
    pub fallback: bool,
    /// Training targets (at most) behind the nearest-neighbour rows, in the order the KINN run
    /// trains on them.
    pub nearest_targets: usize,
    /// Training targets the constant seed is chosen on.
    pub selection_targets: usize,
}

impl Default for SeededConfig {
    fn default() -> Self {
        Self {
            lm_steps: vec![0, 1, 3, 10],
            fallback: false,
            nearest_targets: 200_000,
            selection_targets: 256,
        }
    }
}

/// The paper-formulation rows (`[paper_formulation]`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperFormulation {
    /// Epochs (default: the SAU config's, the full budget); the schedule is the SAU config's
    /// for both robots, the MAU keeps its targets, pool and validation.
    pub epochs: Option<usize>,
}

/// One ablation run: a scenario's KINN config with some settings changed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// The scenario whose config is changed.
    pub scenario: Scenario,
    /// Row label (`KINN (<label>)`).
    pub label: String,
    /// Another orientation input.
    #[serde(default)]
    pub orientation: Option<OrientationInput>,
    /// Another target frame.
    #[serde(default)]
    pub frame: Option<FrameKind>,
    /// Another loss form.
    #[serde(default)]
    pub loss: Option<LossKind>,
    /// Another keep-out weight.
    #[serde(default)]
    pub keep_out_weight: Option<f64>,
    /// Another number of epochs.
    #[serde(default)]
    pub epochs: Option<usize>,
}

impl Variant {
    fn apply(&self, base: &KinnConfig) -> KinnConfig {
        let mut c = base.clone();
        if let Some(o) = self.orientation {
            c.model.orientation = o;
        }
        if let Some(f) = self.frame {
            c.model.frame = f;
        }
        if let Some(l) = self.loss {
            c.loss.kind = l;
        }
        if let Some(w) = self.keep_out_weight {
            c.loss.keep_out_weight = w;
        }
        if let Some(e) = self.epochs {
            c.train.epochs = e;
        }
        c
    }
}

impl Fig8Config {
    /// Reads a benchmark config; scenario paths stay relative to the file's directory.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
        let cfg: Fig8Config = toml::from_str(&text).map_err(|e| Error::Config {
            path: path.to_path_buf(),
            reason: unbolt_store::describe_at(&text, e.span(), e.message()),
        })?;
        if cfg.scenarios.is_empty() {
            return Err(Error::InvalidValue {
                path: path.to_path_buf(),
                key: "scenarios".into(),
                found: "[]".into(),
                expected: "at least one scenario config".into(),
            });
        }
        let positive = [
            ("timing.repeats", cfg.timing.repeats),
            ("seeded.lm_steps", cfg.seeded.lm_steps.len()),
            ("seeded.nearest_targets", cfg.seeded.nearest_targets),
            ("seeded.selection_targets", cfg.seeded.selection_targets),
        ];
        for (key, value) in positive {
            if value == 0 {
                return Err(Error::InvalidValue {
                    path: path.to_path_buf(),
                    key: key.into(),
                    found: if key == "seeded.lm_steps" {
                        "[]".into()
                    } else {
                        "0".into()
                    },
                    expected: "at least 1 (entry)".into(),
                });
            }
        }
        cfg.tuning.validate(path)?;
        if cfg.queries == 0 {
            return Err(Error::InvalidValue {
                path: path.to_path_buf(),
                key: "queries".into(),
                found: "0".into(),
                expected: "at least 1".into(),
            });
        }
        Ok(cfg)
    }
}

/// One row of the report: a method on a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodRow {
    /// Method name.
    pub method: String,
    /// Scenario.
    pub scenario: Scenario,
    /// Success rates and error percentiles.
    pub accuracy: Accuracy,
    /// Mean wall time per query, one query at a time, microseconds.
    pub time_single_us: Option<f64>,
    /// Mean wall time per query in batches of 1024 (network methods, refinement on every
    /// core) or over all queries in parallel (search methods), microseconds.
    pub time_batched_us: Option<f64>,
    /// Training wall time, seconds.
    pub train_s: Option<f64>,
    /// How the row was measured.
    pub note: String,
    /// Median and spread of the latency from the benchmark's timing harness (the search
    /// methods run to their time limit once and have none).
    #[serde(default)]
    pub timing: Option<Timing>,
}

/// A row that isolates the network: one start (constant, nearest training target, KINN)
/// refined by K LM steps (WBC) or completed by the closed-form arm (DC), verified.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeededRow {
    /// Row label (`constant seed + 3 LM`).
    pub method: String,
    /// Scenario.
    pub scenario: Scenario,
    /// Where the start comes from.
    pub seed: SeedKind,
    /// LM steps K at most (`None` for DC: the closed-form arm from the base).
    pub lm_steps: Option<usize>,
    /// Success rates and error percentiles.
    pub accuracy: Accuracy,
    /// LM iterations per query, on average (the fallback's not counted).
    pub mean_lm_iterations: f64,
    /// Answers the verified fallback gave (0 when the rows run without it).
    pub fallback_answers: usize,
    /// Latency from the benchmark's timing harness.
    pub timing: Timing,
    /// Where the start comes from.
    pub note: String,
    /// What happens to a failing answer: the same for every seeded row.
    pub fallback_policy: String,
}

/// The starts of a scenario's seeded rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSeeds {
    /// Scenario.
    pub scenario: Scenario,
    /// The constant start and how it was chosen.
    pub constant: ConstantSeed,
    /// Training targets with a verified solution behind the nearest-neighbour rows.
    pub training_targets: usize,
    /// Training targets left out because their witness failed the verification.
    pub rejected_training_targets: usize,
}

/// The cheapest row of a start that reaches a success level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pick {
    /// Row label.
    pub method: String,
    /// Its success at the comparison's tolerance.
    pub success: f64,
    /// Median single-query latency, microseconds.
    pub single_median_us: f64,
    /// Median batched per-query latency, microseconds.
    pub batched_median_us: f64,
    /// LM iterations per query.
    pub mean_lm_iterations: f64,
}

/// KINN + K LM against another start at equal success on one scenario and tolerance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedComparison {
    /// Scenario.
    pub scenario: Scenario,
    /// Tolerance (`5 mm/2°`).
    pub tolerance: String,
    /// The start KINN is compared with.
    pub against: SeedKind,
    /// The highest success both starts reach with some K (`None`: one of them reaches none).
    pub success: Option<f64>,
    /// KINN's cheapest row (by median single-query latency) at that success.
    pub kinn: Option<Pick>,
    /// The other start's cheapest row at that success.
    pub other: Option<Pick>,
    /// Whether KINN's row has the lower median single-query latency.
    pub kinn_faster_single: Option<bool>,
    /// Whether KINN's row has the lower median batched latency.
    pub kinn_faster_batched: Option<bool>,
}

/// A KINN training run of the benchmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingRow {
    /// Scenario.
    pub scenario: Scenario,
    /// `main`, or the ablation variant's label.
    pub label: String,
    /// Orientation input.
    pub orientation: OrientationInput,
    /// Run directory.
    pub run_dir: PathBuf,
    /// Training wall time (this run, every invocation), seconds.
    pub train_wall_s: f64,
    /// Optimiser steps.
    pub steps: usize,
    /// Trainable parameters.
    pub parameters: usize,
    /// Whether the run had already finished before this benchmark (its figures are reused).
    pub reused: bool,
}

/// Everything the benchmark measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig8Report {
    /// The config it ran.
    pub config: Fig8Config,
    /// Rows, scenario by scenario.
    pub rows: Vec<MethodRow>,
    /// The rows that isolate the network.
    #[serde(default)]
    pub seeded: Vec<SeededRow>,
    /// The starts of the seeded rows, per scenario.
    #[serde(default)]
    pub seeds: Vec<ScenarioSeeds>,
    /// KINN + K LM against the other starts at equal success.
    #[serde(default)]
    pub speed: Vec<SpeedComparison>,
    /// The hyper-parameter searches of the learned baselines.
    #[serde(default)]
    pub tuning: Vec<TuningRow>,
    /// The KINN training runs.
    pub training: Vec<TrainingRow>,
    /// Wall time of the KINN training phase (all main scenarios; parallel if configured),
    /// seconds.
    pub kinn_training_wall_s: f64,
    /// Wall time of the whole benchmark, seconds.
    pub total_wall_s: f64,
    /// Threads rayon used.
    pub threads: usize,
}

/// One learned baseline's hyper-parameter search on one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuningRow {
    /// Method (`ANN`, `DDPG`).
    pub method: String,
    /// Scenario.
    pub scenario: Scenario,
    /// The trials and the winner.
    #[serde(flatten)]
    pub search: Search,
}

/// The text a baseline's search run is keyed by: the scenario's KINN config, the baseline's
/// settings, the grid, the seed and the final budget.
fn search_config<B: Serialize>(
    kcfg: &KinnConfig,
    method: &str,
    baseline: &B,
    tuning: &TuningConfig,
    seed: u64,
    updates: usize,
) -> Result<String> {
    #[derive(Serialize)]
    struct Search<'a, B> {
        method: &'a str,
        seed: u64,
        final_updates: usize,
        tuning: &'a TuningConfig,
        baseline: &'a B,
    }
    let search = toml::to_string(&Search {
        method,
        seed,
        final_updates: updates,
        tuning,
        baseline,
    })
    .map_err(|e| Error::Model {
        path: PathBuf::from("fig8 config"),
        reason: format!("serialising the {method} search: {e}"),
    })?;
    Ok(format!("{search}\n[kinn]\n{}", kcfg.to_toml()?))
}

/// Announces a search trial (`i` from 1) or, with `i` = 0, the winner's final training.
fn trial_phase(
    observer: &dyn BenchObserver,
    scenario: Scenario,
    method: &str,
    i: usize,
    n: usize,
    lr: f64,
    batch: usize,
) {
    if i == 0 {
        observer.phase(&format!(
            "{scenario}: {method} winner (learning rate {lr:e}, batch {batch}) at the full budget"
        ));
    } else {
        observer.phase(&format!(
            "{scenario}: {method} trial {i}/{n} (learning rate {lr:e}, batch {batch})"
        ));
    }
}

/// Progress of the benchmark, for the binary's bars and logs.
pub trait BenchObserver: Send + Sync {
    /// A phase begins.
    fn phase(&self, what: &str);
    /// A training observer for one KINN run.
    fn training(&self, label: &str) -> Box<dyn TrainObserver + Send>;
}

fn row(
    method: &str,
    scenario: Scenario,
    outcomes: &[Outcome],
    timing: Option<Timing>,
    train_s: Option<f64>,
    note: String,
) -> MethodRow {
    MethodRow {
        method: method.to_string(),
        scenario,
        accuracy: Accuracy::of(outcomes),
        time_single_us: timing.as_ref().map(|t| t.single.median_us),
        time_batched_us: timing.as_ref().map(|t| t.batched.median_us),
        train_s,
        note,
        timing,
    }
}

/// The outcomes of solutions.
fn outcomes(solutions: &[Solution]) -> Vec<Outcome> {
    solutions.iter().map(|s| s.outcome.clone()).collect()
}

/// The tolerances of the report's success columns, by name.
const TOLERANCES: [(&str, Tolerance); 3] = [
    ("5 mm/2°", Tolerance::COARSE),
    ("1 mm/0.1°", Tolerance::FINE),
    ("1e-5 m/1e-5 rad", Tolerance::EXACT),
];

fn success_at(a: &Accuracy, tolerance: usize) -> f64 {
    [a.success_coarse, a.success_fine, a.success_exact][tolerance]
}

/// KINN's seeded rows against `against`'s on one scenario, at every tolerance: the highest
/// success both reach with some K, and each one's cheapest row (median single-query latency)
/// that reaches it.
fn compare_speed(
    rows: &[SeededRow],
    scenario: Scenario,
    against: SeedKind,
) -> Vec<SpeedComparison> {
    let of = |kind: SeedKind| -> Vec<&SeededRow> {
        rows.iter()
            .filter(|r| r.scenario == scenario && r.seed == kind)
            .collect()
    };
    let (kinn, other) = (of(SeedKind::Kinn), of(against));
    TOLERANCES
        .iter()
        .enumerate()
        .map(|(t, (name, _))| {
            let best = |rows: &[&SeededRow]| {
                rows.iter()
                    .map(|r| success_at(&r.accuracy, t))
                    .fold(0.0f64, f64::max)
            };
            let level = best(&kinn).min(best(&other));
            let pick = |rows: &[&SeededRow]| {
                rows.iter()
                    .filter(|r| success_at(&r.accuracy, t) >= level)
                    .min_by(|a, b| {
                        a.timing
                            .single
                            .median_us
                            .total_cmp(&b.timing.single.median_us)
                    })
                    .map(|r| Pick {
                        method: r.method.clone(),
                        success: success_at(&r.accuracy, t),
                        single_median_us: r.timing.single.median_us,
                        batched_median_us: r.timing.batched.median_us,
                        mean_lm_iterations: r.mean_lm_iterations,
                    })
            };
            let (k, o) = if level > 0.0 {
                (pick(&kinn), pick(&other))
            } else {
                (None, None)
            };
            let faster = |f: fn(&Pick) -> f64| match (&k, &o) {
                (Some(k), Some(o)) => Some(f(k) < f(o)),
                _ => None,
            };
            SpeedComparison {
                scenario,
                tolerance: (*name).to_string(),
                against,
                success: (level > 0.0).then_some(level),
                kinn_faster_single: faster(|p| p.single_median_us),
                kinn_faster_batched: faster(|p| p.batched_median_us),
                kinn: k,
                other: o,
            }
        })
        .collect()
}

/// A network's raw answer, verified: no refinement, no fallback.
fn network_pipeline(model: &KinnModel) -> Pipeline<'_> {
    Pipeline {
        solver: model.solver(),
        start: Start::Network(model),
        refine: None,
        fallback: false,
    }
}

/// What the verified fallback does on a scenario (after `refine` LM steps where given).
fn fallback_policy(scenario: Scenario, refine: Option<usize>) -> String {
    let lm = refine.map_or(String::new(), |k| {
        format!("network output + at most {k} Levenberg–Marquardt steps, verified; ")
    });
    match scenario {
        Scenario::MauDc => "network base, the closed-form arm from it; where that fails, the \
             nearest base on rings of 5–40 cm around it with a closed-form branch that passes the \
             verification (at most 144 bases)"
            .to_string(),
        Scenario::MauWbc => format!(
            "{lm}where it fails, the closed-form arm from its base, then the verified base \
             search around it, then DLS with chassis poses around the target"
        ),
        Scenario::SauWbc => {
            format!("{lm}where it fails, the verified closed-form branch nearest it")
        }
    }
}

/// The paper's formulation: one network trained for the SAU and the MAU together (eq. 16–18),
/// judged on each scenario's evaluation targets like every other row, raw and through the
/// deployed pipeline.
fn paper_rows(
    cfg: &Fig8Config,
    paper: &PaperFormulation,
    configs: &[KinnConfig],
    device: &Device,
    observer: &dyn BenchObserver,
    rows: &mut Vec<MethodRow>,
    training: &mut Vec<TrainingRow>,
) -> Result<()> {
    let find = |scenario: Scenario| {
        configs
            .iter()
            .position(|c| c.scenario == scenario)
            .ok_or_else(|| Error::InvalidValue {
                path: PathBuf::from("fig8 config"),
                key: "paper_formulation".into(),
                found: "set".into(),
                expected: format!(
                    "`scenarios` listing both sau-wbc and mau-wbc (no {})",
                    scenario.name()
                ),
            })
    };
    let (si, mi) = (find(Scenario::SauWbc)?, find(Scenario::MauWbc)?);
    let mut sau = paper_formulation(&configs[si]);
    if let Some(e) = paper.epochs {
        sau.train.epochs = e;
    }
    let mut mau = paper_formulation(&configs[mi]);
    mau.model.hidden = sau.model.hidden.clone();
    mau.model.activation = sau.model.activation;
    mau.train = TrainConfig {
        pool: mau.train.pool,
        validation: mau.train.validation,
        normalisation_fit: mau.train.normalisation_fit,
        ..sau.train.clone()
    };
    observer.phase("paper formulation: training one network for the SAU and the MAU");
    let mut obs = observer.training("paper formulation");
    let shared = train_shared(&sau, &mau, &cfg.run_dir, device, obs.as_mut())?;
    training.push(TrainingRow {
        scenario: Scenario::SauWbc,
        label: "paper formulation (one network with mau-wbc)".into(),
        orientation: sau.model.orientation,
        run_dir: shared.run_dir.clone(),
        train_wall_s: shared.summary.train_wall_s,
        steps: shared.summary.steps,
        parameters: shared.summary.parameters,
        reused: shared.reused,
    });
    for (index, kcfg, trained) in [(si, &sau, &shared.sau), (mi, &mau, &shared.mau)] {
        let scenario = kcfg.scenario;
        observer.phase(&format!("{scenario}: paper formulation"));
        let targets = evaluation_targets(cfg, kcfg, index)?;
        let what = format!(
            "the paper's formulation: one network for the SAU and the MAU ({} parameters, \
             {} steps of {} SAU + {} MAU targets), the eq. 16 flag telling them apart, RPY input, \
             world frame, eq. 18's squared loss, no keep-out term, no joint confined to a range",
            shared.summary.parameters,
            shared.summary.steps,
            shared.summary.sau_batch,
            shared.summary.mau_batch
        );
        rows.extend(network_rows(
            cfg,
            "KINN (paper formulation)",
            &trained.model,
            &targets,
            Some(shared.summary.train_wall_s),
            format!("{what}; "),
            format!("{what}; raw network output, verified in the work cell"),
        )?);
    }
    Ok(())
}

/// The evaluation targets of the `index`-th scenario: drawn by its own sampler from the
/// benchmark's seed, the same for every row of the scenario (ablations and the paper's
/// formulation included, whose configs keep the scenario's targets).
fn evaluation_targets(cfg: &Fig8Config, kcfg: &KinnConfig, index: usize) -> Result<Vec<Pose>> {
    Ok(sample_targets(
        &kcfg.robot(),
        &kcfg.targets,
        cfg.queries,
        seed::stream(cfg.seed, 0xF18_0000 + index as u64),
    )?
    .into_iter()
    .map(|t| t.pose)
    .collect())
}

/// A network's two rows: its raw answers (`label`) and the deployed pipeline around it
/// (`label + refine`: K LM steps, then the verified fallback), on the same targets and harness.
fn network_rows(
    cfg: &Fig8Config,
    label: &str,
    model: &KinnModel,
    targets: &[Pose],
    train_s: Option<f64>,
    refine_prefix: String,
    raw_note: String,
) -> Result<[MethodRow; 2]> {
    let scenario = model.scenario();
    let raw = network_pipeline(model);
    let (solved, timing) = measure(&cfg.timing, cfg.single_queries, targets, |p| raw.solve(p))?;
    let raw_row = row(
        label,
        scenario,
        &outcomes(&solved),
        Some(timing),
        train_s,
        raw_note,
    );
    let deployed = Pipeline {
        refine: Some(refine_options(cfg.refine_steps, exact_stop())),
        fallback: true,
        ..network_pipeline(model)
    };
    let (solved, timing) = measure(&cfg.timing, cfg.single_queries, targets, |p| {
        deployed.solve(p)
    })?;
    let repaired = solved.iter().filter(|s| s.repaired).count();
    let refined = row(
        &format!("{label} + refine"),
        scenario,
        &outcomes(&solved),
        Some(timing),
        train_s,
        format!(
            "{refine_prefix}the deployed pipeline: {}; the fallback answered {repaired} of {} \
             queries",
            fallback_policy(scenario, Some(cfg.refine_steps)),
            targets.len()
        ),
    );
    Ok([raw_row, refined])
}

/// Trains (or reuses a finished run of) one KINN config.
fn train_kinn(
    cfg: &KinnConfig,
    label: &str,
    run_root: &Path,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<(Trained, TrainingRow)> {
    let text = cfg.to_toml()?;
    let tag = RunDir::tag(&text);
    let dir = run_root.join(format!(
        "{}-{}-{tag}",
        cfg.scenario.name(),
        cfg.model.orientation.name()
    ));
    let (run, state) = RunDir::open(&dir, &text)?;
    let trained = match train(&run, cfg, device, observer)? {
        TrainOutcome::Finished(t) => *t,
        TrainOutcome::Interrupted { epochs_done } => {
            return Err(Error::Interrupted {
                run_dir: dir.clone(),
                epochs_done,
            });
        }
    };
    if state != RunState::Finished {
        run.finish(
            &serde_json::to_value(&trained.summary).map_err(|e| Error::Model {
                path: dir.clone(),
                reason: e.to_string(),
            })?,
        )?;
    }
    let row = TrainingRow {
        scenario: cfg.scenario,
        label: label.to_string(),
        orientation: cfg.model.orientation,
        run_dir: dir,
        train_wall_s: trained.summary.train_wall_s,
        steps: trained.summary.steps,
        parameters: trained.summary.parameters,
        reused: state == RunState::Finished,
    };
    Ok((trained, row))
}

/// Runs the benchmark. `config_dir` resolves the scenario paths.
pub fn run_fig8(
    cfg: &Fig8Config,
    config_dir: &Path,
    device: &Device,
    observer: &dyn BenchObserver,
) -> Result<Fig8Report> {
    let started = Instant::now();
    let configs: Vec<KinnConfig> = cfg
        .scenarios
        .iter()
        .map(|p| KinnConfig::from_file(&config_dir.join(p)))
        .collect::<Result<_>>()?;

    // KINN training first, all scenarios at once when configured.
    observer.phase("KINN training");
    let train_started = Instant::now();
    let trained: Vec<Result<(Trained, TrainingRow)>> = if cfg.parallel_training {
        std::thread::scope(|scope| {
            let handles: Vec<_> = configs
                .iter()
                .map(|c| {
                    let mut obs = observer.training(c.scenario.name());
                    scope.spawn(move || train_kinn(c, "main", &cfg.run_dir, device, obs.as_mut()))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(Error::WorkerPanicked {
                            what: "KINN training thread".into(),
                        })
                    })
                })
                .collect()
        })
    } else {
        configs
            .iter()
            .map(|c| {
                let mut obs = observer.training(c.scenario.name());
                train_kinn(c, "main", &cfg.run_dir, device, obs.as_mut())
            })
            .collect()
    };
    let kinn_training_wall_s = train_started.elapsed().as_secs_f64();
    let mut models = Vec::new();
    let mut training = Vec::new();
    for t in trained {
        let (trained, row) = t?;
        models.push(trained);
        training.push(row);
    }

    let mut rows = Vec::new();
    let mut seeded = Vec::new();
    let mut seeds = Vec::new();
    let mut speed = Vec::new();
    let mut tuning = Vec::new();
    for (index, (kcfg, trained)) in configs.iter().zip(&models).enumerate() {
        let scenario = kcfg.scenario;
        let robot = kcfg.robot();
        let cell = kcfg.work_cell();
        observer.phase(&format!("{scenario}: evaluation targets"));
        let targets = evaluation_targets(cfg, kcfg, index)?;
        let train_s = Some(trained.summary.train_wall_s);

        let solver = trained.model.solver();

        observer.phase(&format!("{scenario}: KINN"));
        rows.extend(network_rows(
            cfg,
            "KINN",
            &trained.model,
            &targets,
            train_s,
            String::new(),
            format!(
                "raw network output, verified in the work cell (pose, limits, footprint, link \
                 capsules against the pack and the floor, self-collision); input {}",
                kcfg.model.orientation.name()
            ),
        )?);
        if scenario == Scenario::SauWbc {
            observer.phase(&format!("{scenario}: closed form"));
            let closed = |p: &[Pose]| -> Result<Vec<Outcome>> {
                let one = |t: &Pose| evaluate_closed_form(&robot, &cell, t, None);
                Ok(if p.len() == 1 {
                    p.iter().map(one).collect()
                } else {
                    p.par_iter().map(one).collect()
                })
            };
            let (solved, timing) = measure(&cfg.timing, cfg.single_queries, &targets, closed)?;
            rows.push(row(
                "closed-form IK",
                scenario,
                &solved,
                Some(timing),
                None,
                "Robot::ik_analytic, every branch verified in the work cell, the first that \
                 passes"
                    .into(),
            ));
        }

        observer.phase(&format!("{scenario}: seeded rows"));
        let train_targets = training_targets(kcfg, cfg.seeded.nearest_targets)?;
        let solutions = TrainingSolutions::new(solver, &train_targets);
        let steps: Vec<Option<usize>> = if scenario == Scenario::MauDc {
            vec![None]
        } else {
            let mut k = cfg.seeded.lm_steps.clone();
            k.sort_unstable();
            k.dedup();
            k.into_iter().map(Some).collect()
        };
        let k_max = steps.iter().flatten().max().copied().unwrap_or(0);
        let constant = choose_constant(
            solver,
            &kcfg.targets,
            &solutions,
            k_max,
            cfg.seeded.selection_targets,
        )?;
        let policy = if cfg.seeded.fallback {
            format!(
                "the verified fallback for every seeded row: {}",
                fallback_policy(scenario, None)
            )
        } else {
            "no fallback for any seeded row: an answer that fails the verification counts as a \
             failure"
                .to_string()
        };
        for kind in SeedKind::ALL {
            let (start, from) = match kind {
                SeedKind::Constant => (
                    Start::Constant(&constant.start),
                    format!(
                        "the same start for every query: {}, chosen among {} candidates on {} \
                         training targets ({:.1} % of them at 1 mm/0.1° with {k_max} LM steps)",
                        constant.origin,
                        constant.candidates,
                        constant.selection_targets,
                        100.0 * constant.selection_success_fine
                    ),
                ),
                SeedKind::Nearest => (
                    Start::Nearest(&solutions),
                    format!(
                        "the solution of the nearest of the {} training targets of this \
                         scenario's KINN run in pose space (position + 0.3 m/rad × rotation, \
                         exact kd-tree search, timed): the configuration each was generated \
                         from by the closed-form IK, re-verified once in the work cell",
                        solutions.len()
                    ),
                ),
                SeedKind::Kinn => (
                    Start::Network(&trained.model),
                    "the network's answer (encoding, forward pass and decoding timed)".to_string(),
                ),
            };
            for k in &steps {
                let pipeline = Pipeline {
                    solver,
                    start,
                    refine: k
                        .filter(|&k| k > 0)
                        .map(|k| refine_options(k, exact_stop())),
                    fallback: cfg.seeded.fallback,
                };
                let (solved, timing) = measure(&cfg.timing, cfg.single_queries, &targets, |p| {
                    pipeline.solve(p)
                })?;
                let iterations: usize = solved.iter().map(|s| s.lm_iterations).sum();
                seeded.push(SeededRow {
                    method: match k {
                        Some(k) => format!("{} + {k} LM", kind.label(scenario)),
                        None => format!("{} + closed-form arm", kind.label(scenario)),
                    },
                    scenario,
                    seed: kind,
                    lm_steps: *k,
                    accuracy: Accuracy::of(&outcomes(&solved)),
                    mean_lm_iterations: iterations as f64 / solved.len().max(1) as f64,
                    fallback_answers: solved.iter().filter(|s| s.repaired).count(),
                    timing,
                    note: from.clone(),
                    fallback_policy: policy.clone(),
                });
            }
        }
        for against in [SeedKind::Constant, SeedKind::Nearest] {
            speed.extend(compare_speed(&seeded, scenario, against));
        }
        seeds.push(ScenarioSeeds {
            scenario,
            constant,
            training_targets: solutions.len(),
            rejected_training_targets: solutions.rejected,
        });

        for (name, search, jacobian) in [
            ("RS", &cfg.rs, false),
            ("RS + Jacobian", &cfg.rs_jacobian, true),
        ] {
            observer.phase(&format!("{scenario}: {name}"));
            let q = search.queries.min(targets.len());
            let started = Instant::now();
            let results: Vec<_> = targets[..q]
                .par_iter()
                .enumerate()
                .map(|(i, t)| {
                    let seed = query_seed(cfg.seed ^ index as u64, i);
                    if jacobian {
                        random_jacobian_search(scenario, &robot, &cell, t, search, seed)
                    } else {
                        random_search(scenario, &robot, &cell, t, search, seed)
                    }
                })
                .collect();
            let wall = started.elapsed().as_secs_f64();
            let mean_single = results.iter().map(|r| r.wall_s).sum::<f64>() / q.max(1) as f64;
            let candidates =
                results.iter().map(|r| r.candidates).sum::<usize>() as f64 / q.max(1) as f64;
            let found: Vec<Outcome> = results.into_iter().map(|r| r.outcome).collect();
            let mut search_row = row(name, scenario, &found, None, None, String::new());
            search_row.time_single_us = Some(mean_single * 1e6);
            search_row.time_batched_us = Some(wall * 1e6 / q.max(1) as f64);
            search_row.note = format!(
                "{q} of the {} targets, {} s limit per query, stop at {:.3} mm / {:.4} deg; \
                     {candidates:.0} candidates per query on average; timed once (mean per query, \
                     not the harness: each query runs to its stop or its time limit)",
                targets.len(),
                search.timeout_s,
                search.stop_position_m * 1e3,
                search.stop_orientation_rad.to_degrees()
            );
            rows.push(search_row);
        }

        observer.phase(&format!("{scenario}: ANN and DDPG hyper-parameter search"));
        let validation = sample_targets(
            &robot,
            &kcfg.targets,
            cfg.tuning.validation_targets,
            seed::stream(cfg.seed, 0xF19_0000 + index as u64),
        )?;
        let judge = |m: &KinnModel| validate(m, &validation);
        let kinn_updates = kcfg.train.total_steps();
        let grid_note = |search: &Search| {
            let (trials, updates) = (&search.trials, search.updates);
            let p = &trials[search.pick];
            format!(
                "{} (learning rate, batch) pairs tried at {} updates each, judged on {} \
                 validation targets (not the evaluation targets): learning rate {:e}, batch {} \
                 won ({} % at 5 mm/2°); the winner trained again at {updates} updates{}",
                trials.len(),
                cfg.tuning.trial_updates,
                validation.len(),
                p.lr,
                p.batch,
                p.validation
                    .as_ref()
                    .map_or("—".into(), |a| format!("{:.2}", 100.0 * a.success_coarse)),
                if cfg.tuning.equal_budget {
                    " (KINN's update budget on this scenario)"
                } else {
                    ""
                }
            )
        };

        let ann_seed = seed::stream(cfg.seed, 0xA00 + index as u64);
        // Labelled once, by the first trial that trains (a reused search labels nothing).
        let mut labels: Option<AnnData> = None;
        let ann_updates = if cfg.tuning.equal_budget {
            kinn_updates
        } else {
            cfg.ann.train.total_steps()
        };
        let resolved = search_config(kcfg, "ann", &cfg.ann, &cfg.tuning, ann_seed, ann_updates)?;
        let tuned: Tuned<AnnSummary> = tune(
            kcfg,
            &cfg.tuning,
            ann_updates,
            &cfg.run_dir.join(format!(
                "{}-ann-{}",
                scenario.name(),
                RunDir::tag(&resolved)
            )),
            &resolved,
            device,
            &mut |lr, batch, updates| {
                let train = TrainConfig {
                    epochs: 1,
                    steps_per_epoch: updates,
                    batch,
                    lr,
                    warmup_steps: cfg.ann.train.warmup_steps.min(updates / 10),
                    ..cfg.ann.train.clone()
                };
                let data = match labels.take() {
                    Some(d) => d,
                    None => ann_data(kcfg, &cfg.ann, ann_seed)?,
                };
                let fitted = fit_ann(kcfg, &data, &train, ann_seed, device, &mut |_, _| {});
                labels = Some(data);
                fitted
            },
            &judge,
            &|i, n, lr, batch| trial_phase(observer, scenario, "ANN", i, n, lr, batch),
        )?;
        let pipeline = network_pipeline(&tuned.model);
        let (solved, timing) = measure(&cfg.timing, cfg.single_queries, &targets, |p| {
            pipeline.solve(p)
        })?;
        rows.push(row(
            "ANN",
            scenario,
            &outcomes(&solved),
            Some(timing),
            Some(tuned.summary.train_wall_s),
            format!(
                "same network and head as KINN, supervised on {} closed-form labels (consistent \
                 branch{}); {}",
                tuned.summary.samples,
                if scenario == Scenario::SauWbc {
                    ""
                } else {
                    "; rule base"
                },
                grid_note(&tuned.search)
            ),
        ));
        tuning.push(TuningRow {
            method: "ANN".into(),
            scenario,
            search: tuned.search,
        });

        let ddpg_seed = seed::stream(cfg.seed, 0xD00 + index as u64);
        let per = cfg.ddpg.updates_per_iteration.max(1);
        let ddpg_updates = if cfg.tuning.equal_budget {
            kinn_updates
        } else {
            cfg.ddpg.iterations * per
        };
        let resolved = search_config(
            kcfg,
            "ddpg",
            &cfg.ddpg,
            &cfg.tuning,
            ddpg_seed,
            ddpg_updates,
        )?;
        let critic_ratio = cfg.ddpg.critic_lr / cfg.ddpg.actor_lr;
        let tuned: Tuned<DdpgSummary> = tune(
            kcfg,
            &cfg.tuning,
            ddpg_updates,
            &cfg.run_dir.join(format!(
                "{}-ddpg-{}",
                scenario.name(),
                RunDir::tag(&resolved)
            )),
            &resolved,
            device,
            &mut |lr, batch, updates| {
                let ddpg = DdpgConfig {
                    actor_lr: lr,
                    critic_lr: lr * critic_ratio,
                    batch,
                    iterations: updates.div_ceil(per),
                    ..cfg.ddpg.clone()
                };
                train_ddpg(kcfg, &ddpg, ddpg_seed, device, &mut |_, _| {})
            },
            &judge,
            &|i, n, lr, batch| trial_phase(observer, scenario, "DDPG", i, n, lr, batch),
        )?;
        let pipeline = network_pipeline(&tuned.model);
        let (solved, timing) = measure(&cfg.timing, cfg.single_queries, &targets, |p| {
            pipeline.solve(p)
        })?;
        rows.push(row(
            "DDPG",
            scenario,
            &outcomes(&solved),
            Some(timing),
            Some(tuned.summary.train_wall_s),
            format!(
                "actor = KINN's network and head; buffer {} → {} after {} iterations of {} new \
                 samples, {per} updates each, critic learning rate {critic_ratio:.3}× the \
                 actor's; {}",
                cfg.ddpg.initial_buffer,
                tuned.summary.buffer,
                tuned.summary.iterations,
                cfg.ddpg.per_iteration,
                grid_note(&tuned.search)
            ),
        ));
        tuning.push(TuningRow {
            method: "DDPG".into(),
            scenario,
            search: tuned.search,
        });
    }

    // Ablation runs, all in parallel.
    let mut ablation: Vec<(usize, &Variant, KinnConfig)> = Vec::new();
    for variant in &cfg.ablation {
        let Some((index, base)) = configs
            .iter()
            .enumerate()
            .find(|(_, c)| c.scenario == variant.scenario)
        else {
            return Err(Error::InvalidValue {
                path: PathBuf::from("fig8 config"),
                key: "ablation.scenario".into(),
                found: variant.scenario.name().into(),
                expected: "a scenario that `scenarios` lists".into(),
            });
        };
        let c = variant.apply(base);
        c.validate(Path::new("fig8 ablation"))?;
        ablation.push((index, variant, c));
    }
    if !ablation.is_empty() {
        observer.phase("input-representation ablation: training");
    }
    let trained: Vec<Result<(Trained, TrainingRow)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = ablation
            .iter()
            .map(|(_, v, c)| {
                let mut obs = observer.training(&format!("{}/{}", c.scenario, v.label));
                scope.spawn(move || train_kinn(c, &v.label, &cfg.run_dir, device, obs.as_mut()))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(Error::WorkerPanicked {
                        what: "ablation training thread".into(),
                    })
                })
            })
            .collect()
    });
    for ((index, variant, c), t) in ablation.iter().zip(trained) {
        let (trained, trow) = t?;
        let targets = evaluation_targets(cfg, c, *index)?;
        let pipeline = network_pipeline(&trained.model);
        let (solved, timing) = measure(&cfg.timing, cfg.single_queries, &targets, |p| {
            pipeline.solve(p)
        })?;
        rows.push(row(
            &format!("KINN ({})", variant.label),
            c.scenario,
            &outcomes(&solved),
            Some(timing),
            Some(trow.train_wall_s),
            format!(
                "ablation of the scenario's config: {} input, {} frame, {:?} loss, keep-out \
                 weight {}, {} steps",
                c.model.orientation.name(),
                c.model.frame.name(),
                c.loss.kind,
                c.loss.keep_out_weight,
                trow.steps
            ),
        ));
        training.push(trow);
    }

    if let Some(paper) = &cfg.paper_formulation {
        paper_rows(
            cfg,
            paper,
            &configs,
            device,
            observer,
            &mut rows,
            &mut training,
        )?;
    }

    Ok(Fig8Report {
        config: cfg.clone(),
        rows,
        seeded,
        seeds,
        speed,
        tuning,
        training,
        kinn_training_wall_s,
        total_wall_s: started.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
    })
}
