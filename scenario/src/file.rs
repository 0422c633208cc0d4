//! The shape of a scenario file: what TOML deserializes into before validation, and what
//! `generate` serializes. The core's own types (gains, trajectory, form, arm) are read directly;
//! only agents and edges have a file form (ids and delay-class names, resolved by validation).

use crate::{Delay, GammaRule, Impairment, Parameterization};
use controller::{Circle, Form, Gains};
use plant::ArmParams;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A whole scenario file. `docs/SPEC.md` §6 and `scenarios/paper.toml` describe each field.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name, for reports.
    pub name: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Controller period h, s.
    pub period: f64,
    /// RK4 sub-steps per tick.
    pub substeps: i64,
    /// Ticks per CSV row.
    pub record_every: i64,
    /// Form of (15).
    pub form: Form,
    /// Dynamic parameterization.
    pub parameterization: Parameterization,
    /// How d̄ is chosen for edges without `dbar`.
    pub gamma_rule: GammaRule,
    /// Chain-rule form: ḋ through a first-order filter of this time constant, s (omitted: each
    /// tick's own estimate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_dot_filter: Option<f64>,
    /// Summary checkpoints, s.
    pub checkpoints: Vec<f64>,
    /// The true arm.
    pub plant: ArmParams,
    /// The gains of every agent.
    pub gains: Gains<f64>,
    /// The common desired trajectory.
    pub trajectory: Circle<f64>,
    /// Delay classes by name.
    pub delays: BTreeMap<String, Delay>,
    /// Impairment classes by name (none: a perfect network but for the delays, as the paper).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub impairments: BTreeMap<String, Impairment>,
    /// Agents, numbered 1..N in order.
    pub agents: Vec<AgentEntry>,
    /// The actuators' limits (none: unlimited, as in the paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Limits>,
}

/// The `[limits]` table: what the arms' actuators can do and what their controllers believe.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Largest |τ| per joint, N m: a commanded torque beyond it is saturated at the actuator.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque: Option<[f64; 2]>,
    /// Largest |component| of a measured x or a neighbour's Δx̂ a controller accepts, m
    /// (default: ten times the arm's reach).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<f64>,
    /// Largest |component| of a measured q̇ (rad/s) or a neighbour's Δx̂̇ (m/s) a controller
    /// accepts (default [`crate::DEFAULT_RATE_BOUND`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// Lower bounds of θ̂k: with `theta_k_max`, every update of θ̂k is projected into the box
    /// (off by default, as in the paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_k_min: Option<[f64; 2]>,
    /// Upper bounds of θ̂k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_k_max: Option<[f64; 2]>,
}

/// One `[[agents]]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentEntry {
    /// 1-based, equal to the entry's position.
    pub id: i64,
    /// Initial joint angles, rad.
    pub q0: [f64; 2],
    /// θ̂k(0).
    pub theta_k0: [f64; 2],
    /// θ̂d(0).
    pub theta_d0: Vec<f64>,
    /// Incoming edges.
    pub neighbours: Vec<EdgeEntry>,
}

/// One incoming edge of an agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeEntry {
    /// The sender's id.
    pub from: i64,
    /// w_ij.
    pub weight: f64,
    /// The delay class's name.
    pub delay: String,
    /// d̄_ij, overriding the γ rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dbar: Option<f64>,
    /// The impairment class's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub impair: Option<String>,
}

/// Key naming an overlay's base file (relative to the overlay's folder).
pub const BASE_KEY: &str = "base";

/// Merges `overlay` into `base`: tables merge key by key; `agents` entries merge with the base's
/// by position (so an overlay edits agents in order); every other value replaces the base's.
pub fn merge(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (Some(toml::Value::Array(b)), toml::Value::Array(o)) if key == "agents" => {
                for (i, entry) in o.into_iter().enumerate() {
                    match (b.get_mut(i), entry) {
                        (Some(toml::Value::Table(bt)), toml::Value::Table(ot)) => merge(bt, ot),
                        (Some(slot), entry) => *slot = entry,
                        (None, entry) => b.push(entry),
                    }
                }
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}
