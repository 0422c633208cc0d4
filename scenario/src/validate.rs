//! From a file's shape to a [`Scenario`]: every value checked once, here. An error names the
//! field by its path; the caller finds the file and line of that path.

use crate::file::{AgentEntry, EdgeEntry, ScenarioFile};
use crate::{AgentSpec, Delay, Edge, GammaRule, Scenario};
use shared::{AgentId, MAX_NEIGHBOURS};

/// A value that breaks a rule: the field's path and what is wrong.
#[derive(Debug)]
pub(crate) struct Invalid {
    pub field: String,
    pub message: String,
}

type Result<T> = std::result::Result<T, Invalid>;

fn invalid<T>(field: impl Into<String>, message: impl Into<String>) -> Result<T> {
    Err(Invalid {
        field: field.into(),
        message: message.into(),
    })
}

fn positive(x: f64, field: &str) -> Result<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        invalid(field, format!("must be finite and positive, got {x}"))
    }
}

fn non_negative(x: f64, field: &str) -> Result<f64> {
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        invalid(field, format!("must be finite and >= 0, got {x}"))
    }
}

fn finite_value(x: f64, field: &str) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        invalid(field, format!("must be finite, got {x}"))
    }
}

/// A finite value of magnitude at most [`crate::MAX_MAGNITUDE`].
fn moderate(x: f64, field: &str) -> Result<f64> {
    let x = finite_value(x, field)?;
    if x.abs() > crate::MAX_MAGNITUDE {
        return invalid(
            field,
            format!(
                "{x:e} exceeds the limit of {:e} in magnitude",
                crate::MAX_MAGNITUDE
            ),
        );
    }
    Ok(x)
}

/// Each element through [`moderate`], named `field[i]`.
fn moderate_all(x: &[f64], field: &str) -> Result<()> {
    for (i, &v) in x.iter().enumerate() {
        moderate(v, &format!("{field}[{i}]"))?;
    }
    Ok(())
}

fn count(n: i64, field: &str, max: u32) -> Result<u32> {
    match u32::try_from(n) {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => invalid(
            field,
            format!("must be a whole number in 1..={max}, got {n}"),
        ),
    }
}

/// A finite positive value no larger than `max`.
fn bounded(x: f64, field: &str, max: f64) -> Result<f64> {
    let x = positive(x, field)?;
    if x > max {
        return invalid(field, format!("{x:e} exceeds the limit of {max:e}"));
    }
    Ok(x)
}

/// Duration, period and their ratio.
fn timing(raw: &ScenarioFile) -> Result<(f64, f64)> {
    let period = positive(raw.period, "period")?;
    match crate::check_duration(raw.duration, period) {
        Ok(()) => Ok((raw.duration, period)),
        Err(e @ crate::DurationError::ShorterThanPeriod { .. }) => invalid("period", e.to_string()),
        Err(e) => invalid("duration", e.to_string()),
    }
}

fn checkpoints(raw: &ScenarioFile) -> Result<Vec<f64>> {
    for (i, &c) in raw.checkpoints.iter().enumerate() {
        if !(c.is_finite() && c > 0.0) {
            return invalid(
                format!("checkpoints[{i}]"),
                format!("times must be positive, got {c}"),
            );
        }
        if c > raw.duration {
            return invalid(
                format!("checkpoints[{i}]"),
                format!("{c} s lies beyond the duration of {} s", raw.duration),
            );
        }
    }
    Ok(raw.checkpoints.clone())
}

fn plant(raw: &ScenarioFile) -> Result<plant::ArmParams> {
    let p = raw.plant;
    for (name, v) in [
        ("l1", p.l1),
        ("l2", p.l2),
        ("lc1", p.lc1),
        ("lc2", p.lc2),
        ("m1", p.m1),
        ("m2", p.m2),
    ] {
        bounded(v, &format!("plant.{name}"), crate::MAX_MAGNITUDE)?;
    }
    for (name, v) in [("l0", p.l0), ("g", p.g)] {
        non_negative(v, &format!("plant.{name}"))?;
        moderate(v, &format!("plant.{name}"))?;
    }
    Ok(p)
}

fn gains(raw: &ScenarioFile) -> Result<controller::Gains<f64>> {
    // The core states the rule (finite, positive) and names the first gain that breaks it.
    if let Err(g) = raw.gains.validate() {
        return invalid(
            format!("gains.{}", g.name),
            format!("must be finite and positive, got {}", g.value),
        );
    }
    for (name, v) in raw.gains.named() {
        bounded(v, &format!("gains.{name}"), crate::MAX_GAIN)?;
    }
    Ok(raw.gains)
}

fn trajectory(raw: &ScenarioFile) -> Result<controller::Circle<f64>> {
    let t = raw.trajectory;
    moderate_all(&t.centre, "trajectory.centre")?;
    bounded(t.radius, "trajectory.radius", crate::MAX_MAGNITUDE)?;
    moderate(t.phase, "trajectory.phase")?;
    moderate(t.omega, "trajectory.omega")?;
    Ok(t)
}

/// Every impairment class: probabilities in [0, 1], a jitter within the delays' bound, outage
/// windows in order.
fn impairments(raw: &ScenarioFile) -> Result<()> {
    for (name, i) in &raw.impairments {
        let field = |f: &str| format!("impairments.{name}.{f}");
        let probability = |p: f64, f: &str| -> Result<()> {
            if (0.0..=1.0).contains(&p) {
                Ok(())
            } else {
                invalid(field(f), format!("{p}: a probability lies in [0, 1]"))
            }
        };
        if let Some(p) = i.loss {
            probability(p, "loss")?;
        }
        if let Some(p) = i.duplicate {
            probability(p, "duplicate")?;
        }
        if let Some(b) = &i.burst {
            probability(b.good_to_bad, "burst.good_to_bad")?;
            probability(b.bad_to_good, "burst.bad_to_good")?;
            probability(b.loss_good, "burst.loss_good")?;
            probability(b.loss_bad, "burst.loss_bad")?;
        }
        if let Some(j) = i.jitter {
            let longest = crate::MAX_DELAY_TICKS * raw.period;
            if !(j.is_finite() && (0.0..=longest).contains(&j)) {
                return invalid(
                    field("jitter"),
                    format!(
                        "{j}: must lie in [0, {longest}] s ({} periods)",
                        crate::MAX_DELAY_TICKS
                    ),
                );
            }
        }
        for (w, [from, to]) in i.outages.iter().enumerate() {
            if !(from.is_finite() && to.is_finite() && from <= to) {
                return invalid(
                    format!("impairments.{name}.outages[{w}]"),
                    format!("[{from}, {to}]: a window is two finite times, from ≤ to"),
                );
            }
        }
    }
    Ok(())
}

fn delays(raw: &ScenarioFile) -> Result<()> {
    for (name, d) in &raw.delays {
        let field = format!("delays.{name}");
        finite_value(d.offset, &format!("{field}.offset"))?;
        non_negative(d.amplitude, &format!("{field}.amplitude"))?;
        non_negative(d.omega, &format!("{field}.omega"))?;
        moderate(d.phase, &format!("{field}.phase"))?;
        let longest = crate::MAX_DELAY_TICKS * raw.period;
        if d.max() > longest {
            return invalid(
                field,
                format!(
                    "largest delay offset + amplitude = {:e} s exceeds {} periods ({longest} s)",
                    d.max(),
                    crate::MAX_DELAY_TICKS
                ),
            );
        }
        if d.rate_bound() >= 1.0 {
            return invalid(field, format!(
                "delay rate bound A*omega = {} reaches 1: samples would arrive out of order (eq. 13 needs d_dot < 1)",
                d.rate_bound()
            ));
        }
    }
    Ok(())
}

/// The fields that hold exactly two numbers: serde would read the first two of a longer array
/// and drop the rest without a word.
pub(crate) fn pairs(file: &toml::Table) -> Result<()> {
    let exactly_two = |v: Option<&toml::Value>, field: String| match v {
        Some(toml::Value::Array(a)) if a.len() != 2 => invalid(
            field,
            format!("needs exactly 2 numbers, got {} values", a.len()),
        ),
        _ => Ok(()),
    };
    let limits = file.get("limits").and_then(toml::Value::as_table);
    for name in ["torque", "theta_k_min", "theta_k_max"] {
        exactly_two(limits.and_then(|t| t.get(name)), format!("limits.{name}"))?;
    }
    let trajectory = file.get("trajectory").and_then(toml::Value::as_table);
    exactly_two(
        trajectory.and_then(|t| t.get("centre")),
        "trajectory.centre".into(),
    )?;
    let agents = file.get("agents").and_then(toml::Value::as_array);
    for (k, a) in agents.into_iter().flatten().enumerate() {
        for name in ["q0", "theta_k0"] {
            exactly_two(
                a.as_table().and_then(|t| t.get(name)),
                format!("agents[{k}].{name}"),
            )?;
        }
    }
    Ok(())
}

/// det Ĵ(θ̂k(0), q(0)) of an agent: what its first tick inverts.
pub(crate) fn start_det(arm: &plant::ArmParams, q0: [f64; 2], theta_k0: [f64; 2]) -> f64 {
    use controller::ArmModel;
    let model = controller::Masses::new(crate::known_geometry(arm));
    let pose = model.pose(&q0.into());
    model.jacobian(&pose, &theta_k0.into()).determinant()
}

/// The controllers' plausibility bounds: the file's, or the defaults from the arm's reach.
fn plausible(raw: &ScenarioFile) -> Result<controller::Plausible<f64>> {
    let l = raw.limits;
    let p = &raw.plant;
    let reach = p.l1 + p.l2 + p.l0;
    let position = match l.and_then(|l| l.position) {
        Some(v) => positive(v, "limits.position")?,
        None => crate::DEFAULT_POSITION_REACHES * reach,
    };
    let rate = match l.and_then(|l| l.rate) {
        Some(v) => positive(v, "limits.rate")?,
        None => crate::DEFAULT_RATE_BOUND,
    };
    Ok(controller::Plausible { position, rate })
}

/// The θ̂k box, if the file gives one: both bounds, 0 < min < max, every θ̂k(0) inside.
fn theta_k_box(raw: &ScenarioFile) -> Result<Option<controller::KinematicBox<f64>>> {
    let l = raw.limits;
    let (lo, hi) = match (l.and_then(|l| l.theta_k_min), l.and_then(|l| l.theta_k_max)) {
        (None, None) => return Ok(None),
        (Some(lo), Some(hi)) => (lo, hi),
        (Some(_), None) => return invalid("limits.theta_k_max", "theta_k_min needs theta_k_max"),
        (None, Some(_)) => return invalid("limits.theta_k_min", "theta_k_max needs theta_k_min"),
    };
    for i in 0..2 {
        positive(lo[i], &format!("limits.theta_k_min[{i}]"))?;
        if !(hi[i].is_finite() && hi[i] > lo[i]) {
            return invalid(
                format!("limits.theta_k_max[{i}]"),
                format!(
                    "must be finite and above theta_k_min ({}), got {}",
                    lo[i], hi[i]
                ),
            );
        }
    }
    for (k, a) in raw.agents.iter().enumerate() {
        if (0..2).any(|i| !(lo[i]..=hi[i]).contains(&a.theta_k0[i])) {
            return invalid(
                format!("agents[{k}].theta_k0"),
                format!(
                    "{:?} lies outside the theta_k box {lo:?}..{hi:?}",
                    a.theta_k0
                ),
            );
        }
    }
    Ok(Some(controller::KinematicBox { lo, hi }))
}

/// Validates a whole file.
pub(crate) fn scenario(raw: ScenarioFile) -> Result<Scenario> {
    if let Err(e) = crate::plain_text(&raw.name) {
        return invalid("name", e.to_string());
    }
    let (duration, period) = timing(&raw)?;

    let substeps = count(raw.substeps, "substeps", crate::MAX_SUBSTEPS)?;
    let record_every = count(raw.record_every, "record_every", u32::MAX)?;
    let ticks = (duration / period).round();
    if ticks > crate::MAX_TICKS as f64 {
        return invalid(
            "duration",
            format!(
                "{duration} s is {ticks:e} ticks of {period} s; at most {:e} are supported",
                crate::MAX_TICKS as f64
            ),
        );
    }
    let checkpoints = checkpoints(&raw)?;
    let plant = plant(&raw)?;
    let gains = gains(&raw)?;
    let trajectory = trajectory(&raw)?;
    delays(&raw)?;
    impairments(&raw)?;
    let n = raw.agents.len();
    if n == 0 {
        return invalid("agents", "at least one agent is needed");
    }
    if n > crate::MAX_AGENTS {
        return invalid(
            "agents",
            format!("{n} agents: at most {} are supported", crate::MAX_AGENTS),
        );
    }
    let agents = raw
        .agents
        .iter()
        .enumerate()
        .map(|(k, a)| agent(k, a, &raw))
        .collect::<Result<_>>()?;
    let plausible = plausible(&raw)?;
    let theta_k_box = theta_k_box(&raw)?;
    Ok(Scenario {
        name: raw.name,
        duration,
        period,
        substeps,
        record_every,
        form: raw.form,
        parameterization: raw.parameterization,
        gamma_rule: raw.gamma_rule,
        checkpoints,
        plant,
        gains,
        trajectory,
        agents,
        torque_limit: match raw.limits.and_then(|l| l.torque) {
            None => None,
            Some(t) => Some([
                positive(t[0], "limits.torque[0]")?,
                positive(t[1], "limits.torque[1]")?,
            ]),
        },
        plausible,
        theta_k_box,
        d_dot_filter: match raw.d_dot_filter {
            None => None,
            Some(_) if raw.form != controller::Form::ChainRule => {
                return invalid(
                    "d_dot_filter",
                    "only the chain-rule form estimates d_dot (form = \"chain-rule\")".to_string(),
                )
            }
            Some(tau) => Some(moderate(
                non_negative(tau, "d_dot_filter")?,
                "d_dot_filter",
            )?),
        },
    })
}

fn agent(k: usize, a: &AgentEntry, raw: &ScenarioFile) -> Result<AgentSpec> {
    let at = format!("agents[{k}]");
    let n = raw.agents.len();
    let id = AgentId::from_index(k);
    if a.id != i64::from(id.get()) {
        return invalid(
            format!("{at}.id"),
            format!(
                "agents must be numbered 1..{n} in order; expected {id}, got {}",
                a.id
            ),
        );
    }
    moderate_all(&a.q0, &format!("{at}.q0"))?;
    moderate_all(&a.theta_k0, &format!("{at}.theta_k0"))?;
    let (q0, theta_k0) = (a.q0, a.theta_k0);
    let n_theta = raw.parameterization.len(raw.plant.g);
    if a.theta_d0.len() != n_theta || !a.theta_d0.iter().all(|x| x.is_finite()) {
        return invalid(
            format!("{at}.theta_d0"),
            format!(
                "needs {n_theta} finite values for parameterization {:?} (g = {}), got {:?}",
                raw.parameterization, raw.plant.g, a.theta_d0
            ),
        );
    }
    moderate_all(&a.theta_d0, &format!("{at}.theta_d0"))?;
    let det = start_det(&raw.plant, q0, theta_k0);
    if det.is_nan() || det.abs() <= controller::MIN_DET {
        return invalid(
            format!("{at}.theta_k0"),
            format!(
                "with q0 = {q0:?} the estimated Jacobian starts singular (det {det:e}, at most {:e}): the first tick would be refused",
                controller::MIN_DET
            ),
        );
    }
    if a.neighbours.len() > MAX_NEIGHBOURS {
        return invalid(
            format!("{at}.neighbours"),
            format!(
                "{} neighbours exceed the controller capacity of {MAX_NEIGHBOURS}",
                a.neighbours.len()
            ),
        );
    }
    let mut neighbours: Vec<Edge> = Vec::with_capacity(a.neighbours.len());
    for (e, entry) in a.neighbours.iter().enumerate() {
        let edge = edge(
            &format!("{at}.neighbours[{e}]"),
            id,
            entry,
            &neighbours,
            raw,
        )?;
        neighbours.push(edge);
    }
    Ok(AgentSpec {
        id,
        q0,
        theta_k0,
        theta_d0: a.theta_d0.clone(),
        neighbours,
    })
}

/// Agent `id`'s incoming edge `entry` (written at `at`), given the edges before it.
fn edge(
    at: &str,
    id: AgentId,
    entry: &EdgeEntry,
    before: &[Edge],
    raw: &ScenarioFile,
) -> Result<Edge> {
    let field = |f: &str| format!("{at}.{f}");
    let n = raw.agents.len();
    let from = entry.from;
    if from < 1 || from > n as i64 {
        return invalid(
            field("from"),
            format!("agent {from} does not exist (agents are 1..{n})"),
        );
    }
    // 1 <= from <= n < u16::MAX (checked above and by the agent count).
    let from = AgentId::new(from as u16).expect("from >= 1");
    if from == id {
        return invalid(
            field("from"),
            format!("agent {id} cannot be its own neighbour"),
        );
    }
    if before.iter().any(|o| o.from == from) {
        return invalid(
            field("from"),
            format!("duplicate edge ({id}, {from}): agent {from} is listed twice"),
        );
    }
    let weight = bounded(entry.weight, &field("weight"), crate::MAX_GAIN)?;
    let Some(&delay) = raw.delays.get(&entry.delay) else {
        let known: Vec<&str> = raw.delays.keys().map(String::as_str).collect();
        return invalid(
            field("delay"),
            format!("unknown delay class `{}` (defined: {known:?})", entry.delay),
        );
    };
    let dbar = dbar(entry.dbar, &delay, raw.gamma_rule, &field)?;
    let impairment = match &entry.impair {
        None => None,
        Some(name) => match raw.impairments.get(name) {
            Some(i) => Some(i.clone()),
            None => {
                let known: Vec<&str> = raw.impairments.keys().map(String::as_str).collect();
                return invalid(
                    field("impair"),
                    format!("unknown impairment class `{name}` (defined: {known:?})"),
                );
            }
        },
    };
    Ok(Edge {
        from,
        weight,
        delay_name: entry.delay.clone(),
        delay,
        dbar,
        impairment,
    })
}

/// d̄ of an edge: its own `dbar`, else the γ rule's.
fn dbar(
    explicit: Option<f64>,
    delay: &Delay,
    rule: GammaRule,
    field: &dyn Fn(&str) -> String,
) -> Result<f64> {
    match explicit {
        Some(v) if (0.0..=1.0).contains(&v) => Ok(v),
        Some(v) => invalid(
            field("dbar"),
            format!("must lie in [0, 1] (eq. 13), got {v}"),
        ),
        None => {
            let v = match rule {
                GammaRule::Amplitude => delay.amplitude,
                GammaRule::RateBound => delay.rate_bound(),
            };
            if v > 1.0 {
                return invalid(
                    field("delay"),
                    format!("gamma rule {rule:?} gives dbar = {v} > 1, so gamma2 < 0; give `dbar` explicitly"),
                );
            }
            Ok(v)
        }
    }
}
