//! One sample's run and what a sweep keeps of it: errors at the checkpoints, convergence times,
//! peak torques, whether it diverged, and an error envelope over time for the figures.

use crate::spec::{Job, Sweep};
use sim::{ControllerKind, Ending, InProcess, Outcome};

/// A run whose largest tracking error at its end exceeds this (m) diverged: the arms' reach is
/// 2.1 m and the desired circle's radius 0.1 m, so a converging run ends below 0.01 m.
pub const DIVERGED_AT: f64 = 0.5;

/// Points of the error envelopes over [0, duration].
pub const ENVELOPE_POINTS: usize = 101;

/// What happened to a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// Ran to the end and converged or not, but stayed bounded.
    Ok,
    /// Ran, and ended with a non-finite value or a tracking error above [`DIVERGED_AT`].
    Diverged,
    /// Its scenario was refused (the draw made an invalid one, e.g. a singular start).
    Invalid,
    /// Its controllers could not be built, or a tick failed (its metrics are those up to there).
    Failed,
    /// Not run: the sweep was interrupted (Ctrl-C or SIGTERM) before it came to this run.
    NotRun,
}

/// The errors of a run at one checkpoint, m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AtCheckpoint {
    /// Time, s.
    pub t: f64,
    /// Largest tracking error ‖x_i − x_d‖.
    pub tracking: f64,
    /// Largest synchronization error ‖x_i − x_j‖.
    pub synchronization: f64,
    /// Largest observer error ‖x̂_i − x_i‖.
    pub observer: f64,
}

/// What a sweep keeps of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Metrics {
    /// At each checkpoint, the end included.
    pub checkpoints: Vec<AtCheckpoint>,
    /// Time after which the largest tracking error stays below 1e-2 and 1e-3 m (`None`: not by
    /// the end).
    pub tracking_converged: [Option<f64>; 2],
    /// The same for the synchronization error.
    pub sync_converged: [Option<f64>; 2],
    /// Largest |τ| per joint over the run, N m.
    pub peak_tau: [f64; 2],
    /// RMS tick-to-tick torque change over the second half of the run, N m.
    pub torque_chatter: f64,
    /// Largest tracking error at [`ENVELOPE_POINTS`] evenly spaced times.
    pub envelope: Vec<f64>,
}

/// One row of `sweep.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Which run.
    pub job: Job,
    /// The draw's seed.
    pub seed: u64,
    /// The values the sample took, by concrete path.
    pub values: Vec<(String, toml::Value)>,
    /// What happened.
    pub status: Status,
    /// Why, for `invalid` and `failed`.
    pub note: String,
    /// The metrics (`None` for `invalid` and `failed`).
    pub metrics: Option<Metrics>,
}

/// The row of a `job` of `sweep` that an interrupted sweep did not come to.
pub fn not_run(sweep: &Sweep, job: Job) -> Row {
    Row {
        job,
        seed: sweep.seed_of(job.draw),
        values: Vec::new(),
        status: Status::NotRun,
        note: "the sweep was interrupted before this run".into(),
        metrics: None,
    }
}

/// Runs `job` of `sweep` in process.
pub fn run(sweep: &Sweep, job: Job) -> Row {
    let (scenario, values) = sweep.scenario(job.sample);
    let unrun = |status, note: String, values| Row {
        job,
        seed: sweep.seed_of(job.draw),
        values,
        status,
        note,
        metrics: None,
    };
    let s = match scenario {
        Ok(s) => s,
        Err(e) => return unrun(Status::Invalid, report::error_chain(&e), values),
    };
    match outcome(&s, job.controller, sweep.float) {
        Ok(o) => row(sweep, job, values, &s, &o),
        Err(e) => unrun(Status::Failed, report::error_chain(&e), values),
    }
}

/// The row of `job` of `sweep`, whose sample took `values`, from outcome `o` of its scenario
/// `s` (run here or by `sim-host run --from-sweep`).
pub fn row(
    sweep: &Sweep,
    job: Job,
    values: Vec<(String, toml::Value)>,
    s: &scenario::Scenario,
    o: &Outcome,
) -> Row {
    let (status, m) = metrics(s, o);
    Row {
        job,
        seed: sweep.seed_of(job.draw),
        values,
        status,
        note: match &o.ending {
            Ending::Failed(e) => report::error_chain(e),
            _ => String::new(),
        },
        metrics: Some(m),
    }
}

fn outcome(
    s: &scenario::Scenario,
    kind: ControllerKind,
    float: sim::FloatType,
) -> Result<Outcome, sim::SimError> {
    // Samples already share the CPUs (one per thread): each runs its ticks on its own thread.
    let mut bank = InProcess::new(s, kind, float)?.serial();
    Ok(sim::simulate(s, &mut bank, std::io::sink(), |_| true)?)
}

/// The sweep's view of outcome `o` of scenario `s`.
pub fn metrics(s: &scenario::Scenario, o: &Outcome) -> (Status, Metrics) {
    let checkpoints: Vec<AtCheckpoint> = o
        .metrics
        .checkpoints
        .iter()
        .map(|c| AtCheckpoint {
            t: c.t,
            tracking: c.errors.tracking.max,
            synchronization: c.errors.synchronization.max,
            observer: c.errors.observer.max,
        })
        .collect();
    let conv = o.metrics.convergence();
    let at = |threshold: f64| conv.iter().find(|c| c.threshold == threshold);
    let both = |f: fn(&sim::metrics::Convergence) -> Option<f64>| {
        [at(1e-2).and_then(f), at(1e-3).and_then(f)]
    };
    let peak_tau = o
        .metrics
        .checkpoints
        .last()
        .map_or([0.0; 2], |c| c.peak_tau);
    let end = checkpoints.last().map_or(f64::NAN, |c| c.tracking);
    let diverged = o.metrics.first_non_finite().is_some() || end.is_nan() || end > DIVERGED_AT;
    let status = match (&o.ending, diverged) {
        (Ending::Failed(_), _) => Status::Failed,
        (_, true) => Status::Diverged,
        (_, false) => Status::Ok,
    };
    let m = Metrics {
        checkpoints,
        tracking_converged: both(|c| c.tracking),
        sync_converged: both(|c| c.synchronization),
        peak_tau,
        torque_chatter: o.metrics.torque_chatter(),
        envelope: envelope(s, o),
    };
    (status, m)
}

/// The largest tracking error of the recorded rows nearest to evenly spaced times.
fn envelope(s: &scenario::Scenario, o: &Outcome) -> Vec<f64> {
    let series = &o.series;
    if series.t.is_empty() {
        return Vec::new();
    }
    (0..ENVELOPE_POINTS)
        .map(|i| {
            let t = s.duration * i as f64 / (ENVELOPE_POINTS - 1) as f64;
            let row = series.t.partition_point(|&r| r < t).min(series.t.len() - 1);
            series
                .agents
                .iter()
                .map(|a| sim::metrics::distance(a.dx[row], [0.0; 2]))
                .fold(0.0, f64::max)
        })
        .collect()
}
