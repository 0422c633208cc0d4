//! Scenario files (TOML): reading (with overlays), validation into a [`Scenario`] whose every
//! value has been checked, with errors that name the file, line and field; generated scenarios
//! ([`generate`]) and the graph and delay findings of `sim-host check` ([`check`]).
//!
//! The paper's scenario (`docs/SPEC.md` §5–6) is `scenarios/paper.toml`, compiled in as
//! [`PAPER_TOML`]: the one home of the paper's numbers.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod check;
pub mod file;
pub mod generate;
pub mod rng;
mod source;
pub use source::field_line;
mod validate;

use controller::{Circle, Form, Gains, TwoLink};
use file::{ScenarioFile, BASE_KEY};
use plant::ArmParams;
use serde::{Deserialize, Serialize};
use shared::AgentId;
use source::{Source, Sources};
use std::path::{Path, PathBuf};

/// The paper scenario, built in (the same file as `scenarios/paper.toml`).
pub const PAPER_TOML: &str = include_str!("../../scenarios/paper.toml");

/// The name the built-in paper scenario goes by in errors.
pub const PAPER_NAME: &str = "<built-in paper>";

/// A controller's default bound on joint rates and on neighbours' Δx̂̇ (`[limits] rate`).
pub const DEFAULT_RATE_BOUND: f64 = 1_000.0;
/// A controller's default position bound, in reaches of the arm (`[limits] position`).
pub const DEFAULT_POSITION_REACHES: f64 = 10.0;

/// Most RK4 sub-steps per tick (the paper uses 4): a tick's cost is bounded.
pub const MAX_SUBSTEPS: u32 = 1_000;
/// Most ticks a run may have (10¹⁰: about 116 days of simulated time at 1 ms).
pub const MAX_TICKS: u64 = 10_000_000_000;
/// Largest gain or edge weight accepted: far above any stable setting, far below overflow.
pub const MAX_GAIN: f64 = 1e6;
/// Most agents in a scenario: their 1-based numbers fit the wire's `u16` ids.
pub const MAX_AGENTS: usize = u16::MAX as usize - 1;
/// Largest magnitude of a physical parameter, pose, trajectory value or initial estimate (SI
/// units): beyond any arm, far below where the law's products overflow.
pub const MAX_MAGNITUDE: f64 = 1e6;
/// Longest delay in periods: the network keeps this much history per agent (a few MiB each).
pub const MAX_DELAY_TICKS: f64 = 100_000.0;

/// How many overlays may stack (`base` of a `base` …) before the chain is refused.
pub const MAX_OVERLAY_DEPTH: usize = 8;

/// A scenario error with its place: file, line (when known) and field.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}{}: {field}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct ScenarioError {
    /// The scenario file (or `<built-in paper>`).
    pub file: String,
    /// 1-based line in the file, when known.
    pub line: Option<usize>,
    /// The field, as a path (`agents[2].neighbours[0].weight`).
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// Why a file could not be read.
    #[source]
    pub cause: Option<std::sync::Arc<gate::ReadError>>,
}

/// Which dynamic parameterization the controllers use (`docs/SPEC.md` §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Parameterization {
    /// θd = (m1, m2).
    Masses,
    /// θd = (a1..a5), or (a1, a2, a3) when g = 0.
    Standard,
}

impl Parameterization {
    /// Number of dynamic parameters for an arm with gravity `g`.
    pub fn len(self, g: f64) -> usize {
        match self {
            Self::Masses => 2,
            Self::Standard if g == 0.0 => 3,
            Self::Standard => 5,
        }
    }
}

/// How d̄ (and so γ1 = 1 − d̄/2, γ2 = 1 − d̄) is chosen for an edge without an explicit `dbar`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GammaRule {
    /// d̄ = the sine amplitude A: the paper's printed values (`docs/SPEC.md` §5, §8).
    Amplitude,
    /// d̄ = the delay-rate bound A ω of eq. 13.
    RateBound,
}

/// d(t) = max(0, offset + amplitude · sin(omega · t + phase)), s. A constant delay has amplitude 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Delay {
    /// c, s.
    pub offset: f64,
    /// A, s.
    pub amplitude: f64,
    /// ω, rad/s.
    pub omega: f64,
    /// φ, rad (0 in the paper; a sweep varies it).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub phase: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Delay {
    /// The unclamped c + A sin(ω t).
    pub fn raw(&self, t: f64) -> f64 {
        self.offset + self.amplitude * (self.omega * t + self.phase).sin()
    }

    /// The delay at `t`, clamped at zero (a delay cannot be negative).
    pub fn at(&self, t: f64) -> f64 {
        self.raw(t).max(0.0)
    }

    /// Bound on |ḋ|: A ω.
    pub fn rate_bound(&self) -> f64 {
        self.amplitude * self.omega
    }

    /// Largest delay, s.
    pub fn max(&self) -> f64 {
        (self.offset + self.amplitude).max(0.0)
    }
}

/// The delivery rule (`docs/SPEC.md` §5): the sample number a receiver uses at tick `k` over an
/// edge whose unclamped delay is `raw` (s), m = min(⌊(t_k − max(0, raw)) / h⌋, k − 1), and
/// whether the delay was clamped.
pub fn sample_number(k: u64, period: f64, raw: f64) -> (i64, bool) {
    let t = shared::tick_time(k as i64, period);
    let d = raw.max(0.0);
    let m = ((t - d) / period).floor() as i64;
    (m.min(k as i64 - 1), raw < 0.0)
}

/// A simulated duration that does not fit the period.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DurationError {
    /// Not a positive finite number.
    #[error("must be finite and positive, got {0}")]
    NotPositive(f64),
    /// Shorter than one period.
    #[error("the period {period} s is longer than the duration {duration} s")]
    ShorterThanPeriod {
        /// s.
        duration: f64,
        /// s.
        period: f64,
    },
    /// More ticks than [`MAX_TICKS`].
    #[error("{duration} s is more than {max_ticks} ticks")]
    TooLong {
        /// s.
        duration: f64,
        /// The limit.
        max_ticks: u64,
    },
    /// Not a whole number of periods.
    #[error("{duration} s is not a whole number of periods of {period} s")]
    NotWholePeriods {
        /// s.
        duration: f64,
        /// s.
        period: f64,
    },
}

/// The rule a duration obeys (in a file and on the command line): positive, at least one
/// period, a whole number of periods.
pub fn check_duration(duration: f64, period: f64) -> Result<(), DurationError> {
    if !(duration.is_finite() && duration > 0.0) {
        return Err(DurationError::NotPositive(duration));
    }
    if period > duration {
        return Err(DurationError::ShorterThanPeriod { duration, period });
    }
    let ticks = duration / period;
    if (ticks - ticks.round()).abs() > 1e-9 * ticks.max(1.0) {
        return Err(DurationError::NotWholePeriods { duration, period });
    }
    Ok(())
}

/// A validated edge (i, j): agent i receives agent j's samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    /// The sender j.
    pub from: AgentId,
    /// w_ij > 0.
    pub weight: f64,
    /// The delay class's name.
    pub delay_name: String,
    /// d_ij(t).
    pub delay: Delay,
    /// d̄_ij in [0, 1].
    pub dbar: f64,
    /// What the network does to this edge's samples besides delaying them (`None`: nothing).
    pub impairment: Option<Impairment>,
}

/// Gilbert–Elliott bursty loss: a two-state chain over an edge's samples, each state with its
/// own loss probability.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Burst {
    /// P(good → bad) per sample.
    pub good_to_bad: f64,
    /// P(bad → good) per sample.
    pub bad_to_good: f64,
    /// Loss probability in the good state.
    pub loss_good: f64,
    /// Loss probability in the bad state.
    pub loss_bad: f64,
}

/// An impairment class (`[impairments.NAME]`): what the network does to the samples of the
/// edges that name it, on top of their time-varying delay. Every field is optional; the draws
/// are reproducible from `seed` (and the edge).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Impairment {
    /// Independent loss probability per sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    /// Bursty loss (instead of, or with, `loss`: a sample is lost if either loses it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burst: Option<Burst>,
    /// Extra delay per sample, uniform in [0, jitter] s: samples can arrive out of order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<f64>,
    /// Probability that a sample arrives twice.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate: Option<f64>,
    /// Windows [from, to] s in which every sample sent is lost.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outages: Vec<[f64; 2]>,
    /// The seed of this class's draws.
    #[serde(default)]
    pub seed: u64,
}

impl Edge {
    /// (γ_ij,1, γ_ij,2) = (1 − d̄/2, 1 − d̄) (eq. 14).
    pub fn gammas(&self) -> (f64, f64) {
        controller::law::coupling_gains(self.dbar)
    }

    /// The sample number of tick `k` over this edge ([`sample_number`]).
    pub fn sample_number(&self, k: u64, period: f64) -> (i64, bool) {
        sample_number(
            k,
            period,
            self.delay.raw(shared::tick_time(k as i64, period)),
        )
    }
}

/// A validated agent.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentSpec {
    /// Its id (1-based, equal to its position + 1).
    pub id: AgentId,
    /// Initial joint angles (at rest), rad.
    pub q0: [f64; 2],
    /// θ̂k(0).
    pub theta_k0: [f64; 2],
    /// θ̂d(0), of the parameterization's length.
    pub theta_d0: Vec<f64>,
    /// Incoming edges, at most [`shared::MAX_NEIGHBOURS`].
    pub neighbours: Vec<Edge>,
}

/// A validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name, for reports.
    pub name: String,
    /// Simulated duration, s: a whole number of periods.
    pub duration: f64,
    /// Controller period h, s.
    pub period: f64,
    /// RK4 sub-steps per tick.
    pub substeps: u32,
    /// Record a CSV row every this many ticks.
    pub record_every: u32,
    /// Form of (15).
    pub form: Form,
    /// Dynamic parameterization.
    pub parameterization: Parameterization,
    /// The γ rule used for edges without `dbar`.
    pub gamma_rule: GammaRule,
    /// Checkpoint times for the summary, s (the end is always added).
    pub checkpoints: Vec<f64>,
    /// The true arm (the same for every agent; the controllers know its geometry but not its
    /// masses nor θk).
    pub plant: ArmParams,
    /// Gains of every agent.
    pub gains: Gains<f64>,
    /// The common desired trajectory.
    pub trajectory: Circle<f64>,
    /// Agents, in id order.
    pub agents: Vec<AgentSpec>,
    /// Largest |τ| per joint the actuators apply, N m (`None`: unlimited).
    pub torque_limit: Option<[f64; 2]>,
    /// What the controllers accept as measurements and neighbour samples.
    pub plausible: controller::Plausible<f64>,
    /// The box θ̂k is projected into after each update (`None`: unprojected).
    pub theta_k_box: Option<controller::KinematicBox<f64>>,
    /// Chain-rule form: the time constant of the ḋ filter, s (`None`: unfiltered).
    pub d_dot_filter: Option<f64>,
}

/// What a controller knows of arm `p` (`docs/SPEC.md` §2): the geometry its dynamics use (link
/// lengths, centres of mass, gravity), not the tool length nor the masses.
pub fn known_geometry(p: &ArmParams) -> TwoLink<f64> {
    TwoLink {
        l1: p.l1,
        l2: p.l2,
        lc1: p.lc1,
        lc2: p.lc2,
        g: p.g,
    }
}

/// Why a name or label cannot go as it is into the terminal, CSV cells and report.md.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NotPlain {
    /// Empty, or only blanks.
    #[error("is empty")]
    Empty,
    /// A control character (a terminal escape, a newline), a `|` (a Markdown table's cell
    /// separator), a `,` or `"` (a CSV cell's) or a path separator.
    #[error("holds {0:?}: use letters, digits, spaces and punctuation other than | , \" / \\")]
    Holds(char),
}

/// Whether a name or label can go as it is into the terminal, CSV cells and report.md.
pub fn plain_text(s: &str) -> Result<(), NotPlain> {
    if s.trim().is_empty() {
        return Err(NotPlain::Empty);
    }
    match s
        .chars()
        .find(|c| c.is_control() || matches!(c, '|' | ',' | '"' | '/' | '\\'))
    {
        Some(c) => Err(NotPlain::Holds(c)),
        None => Ok(()),
    }
}

/// Largest scenario file read, bytes (a 1,024-agent generated scenario is about 0.3 MB).
pub const MAX_SCENARIO_BYTES: u64 = gate::MAX_TEXT;

/// The text of `path`, through the program's one gate for files it reads ([`gate`]).
fn read_bounded(path: &Path) -> Result<String, gate::ReadError> {
    gate::text(path, MAX_SCENARIO_BYTES)
}

/// A file that cannot be read at all.
fn unreadable(file: &Path, e: gate::ReadError) -> ScenarioError {
    ScenarioError {
        file: file.display().to_string(),
        line: None,
        field: "(file)".into(),
        message: "cannot read".into(),
        cause: Some(std::sync::Arc::new(e)),
    }
}

/// The table of scenario text `text` (named `file`) with its overlays merged (`base` read
/// relative to `dir`), before validation: what a sweep varies.
pub fn merged_table(
    text: &str,
    file: &str,
    dir: Option<&Path>,
) -> Result<toml::Table, ScenarioError> {
    merged_table_with(text, file, dir, &read_bounded)
}

/// [`merged_table`] with each `base` read by `read_base` instead of from the filesystem (see
/// [`Scenario::parse_with`]).
pub fn merged_table_with(
    text: &str,
    file: &str,
    dir: Option<&Path>,
    read_base: &dyn Fn(&Path) -> Result<String, gate::ReadError>,
) -> Result<toml::Table, ScenarioError> {
    Scenario::layers(file, text.to_owned(), dir, read_base).map(|(_, merged, _)| merged)
}

impl Scenario {
    /// The controllers' ḋ filter weight a = h / (τ + h) ([`controller::AgentConfig::d_dot_gain`]).
    pub fn d_dot_gain(&self) -> f64 {
        self.d_dot_filter
            .map_or(controller::agent::DELAY_RATE_RAW, |tau| {
                self.period / (tau + self.period)
            })
    }

    /// The built-in paper scenario.
    pub fn paper() -> Self {
        Self::parse(PAPER_TOML, PAPER_NAME).expect("the built-in paper scenario is valid")
    }

    /// Reads and validates a scenario file; an overlay's `base` is read relative to its folder.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = read_bounded(path).map_err(|e| unreadable(path, e))?;
        Self::read(
            &path.display().to_string(),
            text,
            path.parent(),
            &read_bounded,
        )
    }

    /// Parses and validates scenario text; `file` names it in errors. An overlay's `base` is
    /// read relative to the current directory.
    pub fn parse(text: &str, file: &str) -> Result<Self, ScenarioError> {
        Self::read(file, text.to_owned(), None, &read_bounded)
    }

    /// [`Scenario::parse`] with an overlay's `base` (the path as written, and a base's own base
    /// relative to its folder) read by `read_base` instead of from the filesystem: scenario text
    /// checked where no file may be opened (the fuzz targets, which give their bases from
    /// memory).
    pub fn parse_with(
        text: &str,
        file: &str,
        read_base: &dyn Fn(&Path) -> Result<String, gate::ReadError>,
    ) -> Result<Self, ScenarioError> {
        Self::read(file, text.to_owned(), None, read_base)
    }

    fn read(
        file: &str,
        text: String,
        dir: Option<&Path>,
        read_base: &dyn Fn(&Path) -> Result<String, gate::ReadError>,
    ) -> Result<Self, ScenarioError> {
        let (sources, merged, overlaid) = Self::layers(file, text, dir, read_base)?;
        let sources = Sources(sources);
        let place = |e: validate::Invalid| {
            let p = sources.locate(&e.field);
            ScenarioError {
                file: p.file,
                line: p.line,
                field: e.field,
                message: e.message,
                cause: None,
            }
        };
        validate::pairs(&merged).map_err(place)?;
        // One file: read its own text, so serde's spans are its lines. An overlay: read the
        // merged text, and map an error's span back to a field path, and that to a file.
        let merged_source = overlaid.then(|| {
            let text = toml::to_string(&merged).expect("a TOML table serializes");
            Source::new("<merged>", text).expect("serialized TOML parses")
        });
        let text = merged_source
            .as_ref()
            .map_or(sources.0[0].text(), Source::text);
        let raw: ScenarioFile = toml::from_str(text).map_err(|e| {
            let message = e.message().trim().to_string();
            match (e.span(), &merged_source) {
                (Some(span), Some(merged)) => {
                    let field = Sources::path_in(merged, span.start);
                    let place = sources.locate(&field);
                    ScenarioError {
                        file: place.file,
                        line: place.line,
                        field: if field.is_empty() {
                            "(toml)".into()
                        } else {
                            field
                        },
                        message,
                        cause: None,
                    }
                }
                (span, _) => ScenarioError {
                    file: sources.0[0].file.clone(),
                    line: span.map(|s| sources.0[0].line(s.start)),
                    field: "(toml)".into(),
                    message,
                    cause: None,
                },
            }
        })?;
        validate::scenario(raw).map_err(place)
    }

    /// The overlay chain from `file` down to a file without `base` (most specific first), the
    /// merged table, and whether there was more than one file; each `base` is read by
    /// `read_base`.
    #[allow(clippy::type_complexity)]
    fn layers(
        file: &str,
        text: String,
        dir: Option<&Path>,
        read_base: &dyn Fn(&Path) -> Result<String, gate::ReadError>,
    ) -> Result<(Vec<Source>, toml::Table, bool), ScenarioError> {
        let (mut file, mut text, mut dir) = (file.to_owned(), text, dir.map(Path::to_path_buf));
        let mut sources: Vec<Source> = Vec::new();
        let mut layers: Vec<toml::Table> = Vec::new();
        loop {
            let source = Source::new(&file, text).map_err(|(line, message)| ScenarioError {
                file: file.clone(),
                line,
                field: "(toml)".into(),
                message,
                cause: None,
            })?;
            let mut table: toml::Table =
                toml::from_str(source.text()).map_err(|e| ScenarioError {
                    file: file.clone(),
                    line: e.span().map(|s| source.line(s.start)),
                    field: "(toml)".into(),
                    message: e.message().trim().to_string(),
                    cause: None,
                })?;
            let base = table.remove(BASE_KEY);
            sources.push(source);
            layers.push(table);
            let Some(base) = base else { break };
            let here = Sources::locate_in(&sources[sources.len() - 1..], BASE_KEY);
            let bad = |message: String| ScenarioError {
                file: here.file.clone(),
                line: here.line,
                field: BASE_KEY.into(),
                message,
                cause: None,
            };
            let Some(name) = base.as_str() else {
                return Err(bad("must be a file name (a string)".into()));
            };
            if layers.len() >= MAX_OVERLAY_DEPTH {
                return Err(bad(format!(
                    "more than {MAX_OVERLAY_DEPTH} overlays stacked (a cycle?)"
                )));
            }
            let path: PathBuf = dir.as_deref().unwrap_or(Path::new("")).join(name);
            text = read_base(&path).map_err(|e| ScenarioError {
                cause: Some(std::sync::Arc::new(e)),
                ..bad(format!("cannot read base `{}`", path.display()))
            })?;
            file = path.display().to_string();
            dir = path.parent().map(Path::to_path_buf);
        }
        let mut merged = layers.pop().expect("at least one layer");
        if layers.is_empty() {
            return Ok((sources, merged, false));
        }
        for layer in layers.into_iter().rev() {
            file::merge(&mut merged, layer);
        }
        Ok((sources, merged, true))
    }

    /// The same scenario over `duration` seconds, checked as a file's `duration` is. Checkpoints
    /// past the new end are dropped: [`Scenario::checkpoints`] then holds only those reached
    /// (the caller says so).
    pub fn with_duration(mut self, duration: f64) -> Result<Self, DurationError> {
        check_duration(duration, self.period)?;
        if (duration / self.period).round() > MAX_TICKS as f64 {
            return Err(DurationError::TooLong {
                duration,
                max_ticks: MAX_TICKS,
            });
        }
        self.duration = duration;
        self.checkpoints.retain(|&c| c <= duration);
        Ok(self)
    }

    /// A digest of everything the scenario says: [`gate::digest`] of its `Debug` form, which
    /// prints every field, every float exactly (shortest round trip). A host and its agents
    /// compare digests to know that they run the same scenario, however each came by it.
    pub fn digest(&self) -> u64 {
        let mut d = gate::Digest::default();
        std::fmt::Write::write_fmt(&mut d, format_args!("{self:?}")).expect("a digest takes all");
        d.0
    }

    /// Number of ticks after t = 0: the run computes ticks 0..=ticks() and integrates
    /// the plants over the first ticks() of them.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.period).round() as u64
    }

    /// Number of dynamic parameters.
    pub fn n_theta_d(&self) -> usize {
        self.parameterization.len(self.plant.g)
    }

    /// The true θd for the parameterization.
    pub fn true_theta_d(&self) -> Vec<f64> {
        match self.parameterization {
            Parameterization::Masses => vec![self.plant.m1, self.plant.m2],
            Parameterization::Standard => self.plant.standard()[..self.n_theta_d()].to_vec(),
        }
    }

    /// What the controllers know of the arm (`docs/SPEC.md` §2): the geometry the dynamics use,
    /// not θk nor the masses.
    pub fn known_geometry(&self) -> TwoLink<f64> {
        known_geometry(&self.plant)
    }

    /// Every edge as (receiver i, edge).
    pub fn edges(&self) -> impl Iterator<Item = (AgentId, &Edge)> {
        self.agents
            .iter()
            .flat_map(|a| a.neighbours.iter().map(move |e| (a.id, e)))
    }

    /// The largest delay on any edge, s.
    pub fn max_delay(&self) -> f64 {
        self.edges().map(|(_, e)| e.delay.max()).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests;
