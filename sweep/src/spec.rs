//! A sweep file: a base scenario, how many samples, a seed, what varies per sample (`[[vary]]`:
//! a distribution over named fields) and over a grid (`[[grid]]`: every listed setting), and
//! which controllers each sample runs with. Checked where it is read; every error names the
//! file, the line and the field.

use crate::paths;
use crate::rng::{sample_seed, Rng};
use serde::Deserialize;
use sim::{ControllerKind, FloatType};
use std::path::{Path, PathBuf};

/// Most runs one sweep may ask for (grid points × samples × controllers).
pub const MAX_RUNS: u64 = 1_000_000;

/// A sweep file that cannot be used.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}{}: {field}: {message}", line.map_or(String::new(), |l| format!(":{l}")))]
pub struct SpecError {
    /// The file.
    pub file: String,
    /// The line, when known.
    pub line: Option<usize>,
    /// The field (`vary[2].uniform`: the third `[[vary]]`, 0-based as in scenario errors; `samples`, …).
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// Why a file could not be read (the spec, its base or a grid scenario).
    #[source]
    pub cause: Option<std::sync::Arc<gate::ReadError>>,
}

/// Largest sweep file read, bytes.
pub const MAX_SPEC_BYTES: u64 = gate::MAX_TEXT;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    name: String,
    base: Option<String>,
    samples: u64,
    seed: u64,
    duration: Option<f64>,
    #[serde(default = "paper_only")]
    controllers: Vec<ControllerKind>,
    #[serde(default)]
    float: FloatType,
    #[serde(default)]
    vary: Vec<VaryFile>,
    #[serde(default)]
    grid: Vec<GridFile>,
}

fn paper_only() -> Vec<ControllerKind> {
    vec![ControllerKind::Paper]
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VaryFile {
    field: String,
    uniform: Option<[f64; 2]>,
    normal: Option<[f64; 2]>,
    relative: Option<[f64; 2]>,
    choice: Option<Vec<toml::Value>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    field: Option<String>,
    values: Option<Vec<toml::Value>>,
    factors: Option<Vec<f64>>,
    scenarios: Option<Vec<String>>,
}

/// What merges a scenario's text (its file's name, the folder its `base` is relative to) with
/// its bases into one table: [`scenario::merged_table`], or one that reads no file.
type Merge<'a> =
    dyn Fn(&str, &str, Option<&Path>) -> Result<toml::Table, scenario::ScenarioError> + 'a;

/// How one `[[vary]]` field is drawn, per sample and per number it names.
#[derive(Clone, Debug, PartialEq)]
pub enum Dist {
    /// Uniform in [lo, hi].
    Uniform(f64, f64),
    /// Normal (mean, standard deviation).
    Normal(f64, f64),
    /// The base value times a factor uniform in [lo, hi].
    Relative(f64, f64),
    /// One of these values (the whole field), each as likely.
    Choice(Vec<toml::Value>),
}

/// One `[[vary]]` entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Vary {
    /// The field path ([`crate::paths`]).
    pub field: String,
    /// Its distribution.
    pub dist: Dist,
}

/// One setting of a `[[grid]]` field.
#[derive(Clone, Debug, PartialEq)]
pub enum Setting {
    /// The field becomes this value.
    Value(toml::Value),
    /// Every number of the field is multiplied by this.
    Factor(f64),
    /// The whole scenario becomes this one (a `scenarios` entry: another form, parameterization,
    /// graph…), before the other grid entries and the draws act on it.
    Scenario {
        /// Its file name, for labels.
        name: String,
        /// Its merged table.
        table: Box<toml::Table>,
    },
}

/// One `[[grid]]` entry: a field and its settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// The field path.
    pub field: String,
    /// The settings, in order.
    pub settings: Vec<Setting>,
}

/// One run of a sweep: which grid point, which draw, which controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Job {
    /// The sample number: `grid point × samples + draw`, from 0.
    pub sample: u64,
    /// The grid point.
    pub point: usize,
    /// The draw within the grid point (the same draws at every grid point).
    pub draw: u64,
    /// The controller.
    pub controller: ControllerKind,
}

/// A checked sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// Its file's text, as read (and checked): what the sweep's folder keeps.
    pub text: String,
    /// Its name.
    pub name: String,
    /// The base scenario's merged table.
    pub base: toml::Table,
    /// The base scenario's file, or the built-in paper scenario's name.
    pub base_name: String,
    /// Draws per grid point.
    pub samples: u64,
    /// The sweep's seed.
    pub seed: u64,
    /// Simulated duration of each run, s, rounded down to a whole number of the sample's periods
    /// (`None`: the base's).
    pub duration: Option<f64>,
    /// The controllers every sample runs with (two or more: paired).
    pub controllers: Vec<ControllerKind>,
    /// The cores' float type.
    pub float: FloatType,
    /// What varies per sample.
    pub vary: Vec<Vary>,
    /// What varies over the grid.
    pub grid: Vec<Grid>,
}

impl Sweep {
    /// Reads and checks the sweep file at `path`; its `base` is read relative to its folder.
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let file = path.display().to_string();
        let text = gate::text(path, MAX_SPEC_BYTES).map_err(|e| SpecError {
            file: file.clone(),
            line: None,
            field: "(file)".into(),
            message: "cannot read".into(),
            cause: Some(std::sync::Arc::new(e)),
        })?;
        Self::parse(&text, &file, path.parent())
    }

    /// Checks sweep text `text` (named `file` in errors); `base` is relative to `dir`.
    pub fn parse(text: &str, file: &str, dir: Option<&Path>) -> Result<Self, SpecError> {
        // Every file through the program's one gate for files it reads.
        Self::read(
            text,
            file,
            dir,
            &|p| gate::text(p, scenario::MAX_SCENARIO_BYTES),
            &scenario::merged_table,
        )
    }

    /// [`Sweep::parse`] with every file it names (`base`, `grid.scenarios` and their own bases)
    /// read by `read` instead of from the filesystem: sweep text checked where no file may be
    /// opened (the fuzz targets, which give the scenarios from memory).
    pub fn parse_with(
        text: &str,
        file: &str,
        dir: Option<&Path>,
        read: &dyn Fn(&Path) -> Result<String, gate::ReadError>,
    ) -> Result<Self, SpecError> {
        Self::read(text, file, dir, read, &|t, f, d| {
            scenario::merged_table_with(t, f, d, read)
        })
    }

    /// [`Sweep::parse`] with the sweep's own files read by `read` and each scenario's table
    /// merged by `merged`.
    fn read(
        text: &str,
        file: &str,
        dir: Option<&Path>,
        read: &dyn Fn(&Path) -> Result<String, gate::ReadError>,
        merged: &Merge<'_>,
    ) -> Result<Self, SpecError> {
        let err = |field: &str, message: String| SpecError {
            file: file.into(),
            line: scenario::field_line(text, field),
            field: field.into(),
            message,
            cause: None,
        };
        // A file the spec names, its error at the field that names it.
        let read_at = |field: &str, path: &Path| {
            read(path).map_err(|e| SpecError {
                message: format!("cannot read `{}`", path.display()),
                cause: Some(std::sync::Arc::new(e)),
                ..err(field, String::new())
            })
        };
        let raw: SpecFile = toml::from_str(text).map_err(|e| SpecError {
            file: file.into(),
            line: e.span().map(|s| text[..s.start].matches('\n').count() + 1),
            field: "(toml)".into(),
            message: e.message().trim().to_string(),
            cause: None,
        })?;
        scenario::plain_text(&raw.name).map_err(|e| err("name", e.to_string()))?;
        let (base, base_name) = match &raw.base {
            None => (
                merged(scenario::PAPER_TOML, scenario::PAPER_NAME, None),
                scenario::PAPER_NAME.to_string(),
            ),
            Some(b) => {
                let path: PathBuf = dir.unwrap_or(Path::new("")).join(b);
                let t = read_at("base", &path)?;
                let name = path.display().to_string();
                (merged(&t, &name, path.parent()), name)
            }
        };
        let mut base = base.map_err(|e| err("base", e.to_string()))?;
        if !(1..=100_000).contains(&raw.samples) {
            return Err(err(
                "samples",
                format!("{}: must be 1 to 100,000", raw.samples),
            ));
        }
        if raw.controllers.is_empty() {
            return Err(err("controllers", "names no controller".into()));
        }
        if raw
            .controllers
            .iter()
            .enumerate()
            .any(|(i, c)| raw.controllers[..i].contains(c))
        {
            return Err(err("controllers", "names a controller twice".into()));
        }
        if let Some(d) = raw.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(err(
                    "duration",
                    format!("{d}: must be a positive number of seconds"),
                ));
            }
        }
        let mut vary = Vec::new();
        for (i, v) in raw.vary.into_iter().enumerate() {
            let at = |what: &str| format!("vary[{i}].{what}");
            let range = |what: &str, [lo, hi]: [f64; 2]| {
                if lo.is_finite() && hi.is_finite() && lo <= hi {
                    Ok((lo, hi))
                } else {
                    Err(err(
                        &at(what),
                        format!("[{lo}, {hi}]: must be finite, low ≤ high"),
                    ))
                }
            };
            let dist = match (v.uniform, v.normal, v.relative, v.choice) {
                (Some(r), None, None, None) => {
                    range("uniform", r).map(|(a, b)| Dist::Uniform(a, b))?
                }
                (None, Some([m, s]), None, None) if m.is_finite() && s.is_finite() && s >= 0.0 => {
                    Dist::Normal(m, s)
                }
                (None, Some([m, s]), None, None) => {
                    return Err(err(
                        &at("normal"),
                        format!("[{m}, {s}]: mean and sd must be finite, sd ≥ 0"),
                    ))
                }
                (None, None, Some(r), None) => {
                    range("relative", r).map(|(a, b)| Dist::Relative(a, b))?
                }
                (None, None, None, Some(c)) if !c.is_empty() => Dist::Choice(c),
                (None, None, None, Some(_)) => return Err(err(&at("choice"), "is empty".into())),
                _ => {
                    return Err(err(
                        &at("field"),
                        "needs exactly one of uniform, normal, relative, choice".into(),
                    ))
                }
            };
            check_field(&mut base, &v.field, !matches!(dist, Dist::Choice(_)))
                .map_err(|m| err(&at("field"), m.to_string()))?;
            vary.push(Vary {
                field: v.field,
                dist,
            });
        }
        let mut grid = Vec::new();
        for (i, g) in raw.grid.into_iter().enumerate() {
            let at = |what: &str| format!("grid[{i}].{what}");
            if let Some(files) = g.scenarios {
                if i > 0 || g.field.is_some() || g.values.is_some() || g.factors.is_some() {
                    return Err(err(
                        &at("scenarios"),
                        "whole scenarios are the first grid entry, alone (no field, values or factors)".into(),
                    ));
                }
                if files.is_empty() {
                    return Err(err(&at("scenarios"), "is empty".into()));
                }
                let mut settings = Vec::new();
                for (j, f) in files.iter().enumerate() {
                    let path: PathBuf = dir.unwrap_or(Path::new("")).join(f);
                    let where_ = format!("grid[{i}].scenarios[{j}]");
                    let text = read_at(&where_, &path)?;
                    let name = path.display().to_string();
                    let mut table = merged(&text, &name, path.parent())
                        .map_err(|e| err(&where_, e.to_string()))?;
                    // Every drawn field must be there in each scenario, as in the base.
                    for v in &vary {
                        check_field(&mut table, &v.field, !matches!(v.dist, Dist::Choice(_)))
                            .map_err(|m| err(&where_, m.to_string()))?;
                    }
                    let label = path
                        .file_stem()
                        .map_or(f.clone(), |s| s.to_string_lossy().into_owned());
                    // The label names the scenario in sweep.csv and its file in the sweep's
                    // folder (`grid/LABEL.toml`): one per scenario, and plain text.
                    scenario::plain_text(&label)
                        .map_err(|m| err(&where_, format!("`{label}`: {m}")))?;
                    if settings
                        .iter()
                        .any(|s| matches!(s, Setting::Scenario { name, .. } if *name == label))
                    {
                        return Err(err(
                            &where_,
                            format!("a second scenario named `{label}` (labels are file names without their folder and `.toml`; rename one)"),
                        ));
                    }
                    settings.push(Setting::Scenario {
                        name: label,
                        table: Box::new(table),
                    });
                }
                grid.push(Grid {
                    field: "scenario".into(),
                    settings,
                });
                continue;
            }
            let Some(field) = g.field else {
                return Err(err(&at("field"), "is missing (or give scenarios)".into()));
            };
            let settings = match (g.values, g.factors) {
                (Some(v), None) if !v.is_empty() => v.into_iter().map(Setting::Value).collect(),
                (None, Some(f)) if !f.is_empty() && f.iter().all(|x| x.is_finite()) => {
                    f.into_iter().map(Setting::Factor).collect::<Vec<_>>()
                }
                (None, Some(_)) => {
                    return Err(err(
                        &at("factors"),
                        "must be finite numbers, at least one".into(),
                    ))
                }
                _ => {
                    return Err(err(
                        &at("field"),
                        "needs exactly one of values, factors, scenarios (not empty)".into(),
                    ))
                }
            };
            let numeric = settings.iter().any(|s| matches!(s, Setting::Factor(_)));
            check_field(&mut base, &field, numeric)
                .map_err(|m| err(&at("field"), m.to_string()))?;
            grid.push(Grid { field, settings });
        }
        let sweep = Self {
            text: text.to_owned(),
            name: raw.name,
            base,
            base_name,
            samples: raw.samples,
            seed: raw.seed,
            duration: raw.duration,
            controllers: raw.controllers,
            float: raw.float,
            vary,
            grid,
        };
        // Checked: a long grid's product would overflow (and then `points()` below too).
        let runs = sweep
            .grid
            .iter()
            .try_fold(sweep.samples * sweep.controllers.len() as u64, |n, g| {
                n.checked_mul(g.settings.len() as u64)
            })
            .filter(|&n| n <= MAX_RUNS);
        if runs.is_none() {
            return Err(err(
                "samples",
                format!("more than {MAX_RUNS} runs (grid points × samples × controllers)"),
            ));
        }
        Ok(sweep)
    }

    /// Grid points (the product of the grid's settings; 1 without a grid; bounded by
    /// [`MAX_RUNS`], checked when the sweep was read).
    pub fn points(&self) -> usize {
        self.grid.iter().map(|g| g.settings.len()).product()
    }

    /// Every run, in order: grid point, then draw, then controller.
    pub fn jobs(&self) -> Vec<Job> {
        self.jobs_of(0..self.total_samples())
    }

    /// The runs of samples `samples`, in order (a shard's).
    pub fn jobs_of(&self, samples: std::ops::Range<u64>) -> Vec<Job> {
        samples
            .flat_map(|k| self.controllers.iter().map(move |&c| self.job(k, c)))
            .collect()
    }

    /// Samples over the whole grid: `samples` draws at each point.
    pub fn total_samples(&self) -> u64 {
        self.points() as u64 * self.samples
    }

    /// The run of sample `sample` (grid point `sample / samples`, draw `sample % samples`)
    /// with `controller`.
    pub fn job(&self, sample: u64, controller: ControllerKind) -> Job {
        Job {
            sample,
            point: (sample / self.samples) as usize,
            draw: sample % self.samples,
            controller,
        }
    }

    /// The settings of grid point `point`, one per grid entry.
    pub fn settings(&self, point: usize) -> Vec<&Setting> {
        let mut rest = point;
        self.grid
            .iter()
            .map(|g| {
                let s = &g.settings[rest % g.settings.len()];
                rest /= g.settings.len();
                s
            })
            .collect()
    }

    /// A label of grid point `point` (`delays.*.amplitude ×2`; "all" without a grid).
    pub fn point_label(&self, point: usize) -> String {
        if self.grid.is_empty() {
            return "all".into();
        }
        self.grid
            .iter()
            .zip(self.settings(point))
            .map(|(g, s)| match s {
                Setting::Value(v) => format!("{} = {v}", g.field),
                Setting::Factor(f) => format!("{} ×{f}", g.field),
                Setting::Scenario { name, .. } => name.clone(),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The seed of draw `draw` (the same at every grid point and for every controller).
    pub fn seed_of(&self, draw: u64) -> u64 {
        sample_seed(self.seed, draw)
    }

    /// Sample `sample`'s scenario table and the values it drew, by concrete path (grid settings
    /// first, then the draws in file order).
    pub fn sample_table(&self, sample: u64) -> (toml::Table, Vec<(String, toml::Value)>) {
        let point = (sample / self.samples) as usize;
        let draw = sample % self.samples;
        let mut t = self.base.clone();
        for (g, s) in self.grid.iter().zip(self.settings(point)) {
            match s {
                Setting::Scenario { table, .. } => t = (**table).clone(),
                Setting::Value(v) => {
                    for (_, slot) in paths::matches(&mut t, &g.field) {
                        *slot = v.clone();
                    }
                }
                Setting::Factor(f) => {
                    for (_, slot) in paths::numbers(&mut t, &g.field).unwrap_or_default() {
                        let x = paths::number(slot).unwrap_or(0.0);
                        paths::set_number(slot, x * f);
                    }
                }
            }
        }
        let mut rng = Rng::new(self.seed_of(draw));
        let mut drawn = Vec::new();
        for v in &self.vary {
            if let Dist::Choice(c) = &v.dist {
                for (at, slot) in paths::matches(&mut t, &v.field) {
                    *slot = c[rng.index(c.len())].clone();
                    drawn.push((at, slot.clone()));
                }
                continue;
            }
            for (at, slot) in paths::numbers(&mut t, &v.field).unwrap_or_default() {
                let base = paths::number(slot).unwrap_or(0.0);
                let x = match v.dist {
                    Dist::Uniform(lo, hi) => rng.uniform(lo, hi),
                    Dist::Normal(m, s) => rng.normal(m, s),
                    Dist::Relative(lo, hi) => base * rng.uniform(lo, hi),
                    Dist::Choice(_) => unreachable!("drawn above"),
                };
                paths::set_number(slot, x);
                drawn.push((at, slot.clone()));
            }
        }
        if let Some(d) = self.duration {
            // A whole number of this sample's periods (a grid or a draw may change the period),
            // and, as `run --duration`, no checkpoint past the end.
            let p = t.get("period").and_then(paths::number).unwrap_or(d);
            let d = ((d / p) + 1e-9).floor().max(1.0) * p;
            t.insert("duration".into(), toml::Value::Float(d));
            if let Some(toml::Value::Array(c)) = t.get_mut("checkpoints") {
                c.retain(|v| paths::number(v).is_some_and(|x| x <= d));
            }
        }
        (t, drawn)
    }

    /// Sample `sample`'s scenario, checked as a scenario file is; its values as for
    /// [`Sweep::sample_table`].
    pub fn scenario(
        &self,
        sample: u64,
    ) -> (
        Result<scenario::Scenario, scenario::ScenarioError>,
        Vec<(String, toml::Value)>,
    ) {
        let (t, drawn) = self.sample_table(sample);
        let text = toml::to_string(&t).expect("a TOML table serializes");
        (
            scenario::Scenario::parse(&text, &format!("{} sample {sample}", self.name)),
            drawn,
        )
    }
}

/// A field a sweep varies that its scenario cannot vary.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum FieldError {
    /// It names a value that is not a number, where numbers are drawn or scaled.
    #[error(transparent)]
    NotNumber(#[from] paths::NotNumber),
    /// It names nothing.
    #[error("`{0}` names nothing in the base scenario")]
    NamesNothing(String),
}

/// Whether `field` names at least one value of `base` (numbers, when `numeric`).
fn check_field(base: &mut toml::Table, field: &str, numeric: bool) -> Result<(), FieldError> {
    let n = if numeric {
        paths::numbers(base, field)?.len()
    } else {
        paths::matches(base, field).len()
    };
    if n == 0 {
        return Err(FieldError::NamesNothing(field.into()));
    }
    Ok(())
}
