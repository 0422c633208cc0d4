//! Generated N-agent scenarios for scale studies: a directed ring (so the graph is strongly
//! connected) plus random chords, a time-varying delay on every edge, the paper's arm, gains,
//! trajectory and timing (taken from `scenarios/paper.toml`), and random initial estimates.
//! The output is a serialized [`ScenarioFile`], validated like any other file.

use crate::file::{AgentEntry, EdgeEntry, ScenarioFile};
use crate::{Delay, Scenario, ScenarioError, PAPER_TOML};
use shared::{AgentId, MAX_NEIGHBOURS};
use std::collections::BTreeMap;

/// Why a scenario cannot be generated.
#[derive(Debug, Clone, thiserror::Error)]
pub enum GenerateError {
    /// Fewer than two agents.
    #[error("agents: need at least 2, got {0}")]
    TooFewAgents(usize),
    /// More agents than a scenario may hold.
    #[error("agents: at most {max}, got {0}", max = crate::MAX_AGENTS)]
    TooManyAgents(usize),
    /// The chords do not fit the agent count or the neighbour capacity.
    #[error("chords: 1 + {chords} neighbours per agent must stay below the agent count ({agents}) and within {MAX_NEIGHBOURS}")]
    TooManyChords {
        /// Chords asked for.
        chords: usize,
        /// Agents asked for.
        agents: usize,
    },
    /// The generated file does not validate (a bug of the generator).
    #[error("the generated scenario is invalid")]
    Invalid(#[from] ScenarioError),
}

/// What to generate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Generate {
    /// Agents (≥ 2).
    pub agents: usize,
    /// Extra random incoming edges per agent besides the ring's.
    pub chords: usize,
    /// Seed.
    pub seed: u64,
    /// Simulated duration, s.
    pub duration: f64,
}

/// Joint angles (q2 > 0) that put the tool tip of an arm with θk = (l1, l2 + l0) at `x`.
fn inverse_kinematics([l1, l2]: [f64; 2], x: [f64; 2]) -> [f64; 2] {
    let c2 = ((x[0] * x[0] + x[1] * x[1] - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
    let q2 = c2.acos();
    let q1 = x[1].atan2(x[0]) - (l2 * q2.sin()).atan2(l1 + l2 * q2.cos());
    [q1, q2]
}

/// The id a file gives the agent at 0-based position `i`.
fn file_id(i: usize) -> i64 {
    i64::from(AgentId::from_index(i).get())
}

/// The ring the paper's arms start on (docs/SPEC.md §6), from its own start poses: the
/// trajectory's centre, the radius and the angle of agent 1's tool tip.
fn start_ring(paper: &ScenarioFile) -> ([f64; 2], f64, f64) {
    let c = paper.trajectory.centre;
    let x = plant::Plant::new(paper.plant, paper.agents[0].q0).tip();
    let (dx, dy) = (x[0] - c[0], x[1] - c[1]);
    (c, dx.hypot(dy), dy.atan2(dx))
}

/// The paper's file, the base every generated scenario starts from.
fn paper_file() -> ScenarioFile {
    toml::from_str(PAPER_TOML).expect("the built-in paper scenario reads")
}

/// The generated scenario's file.
pub fn scenario_file(g: &Generate) -> Result<ScenarioFile, GenerateError> {
    if g.agents < 2 {
        return Err(GenerateError::TooFewAgents(g.agents));
    }
    if g.agents > crate::MAX_AGENTS {
        return Err(GenerateError::TooManyAgents(g.agents));
    }
    // Checked: `--chords` is any number a user types (usize::MAX + 1 would wrap to 0).
    let links = g.chords.checked_add(1);
    if links.is_none_or(|n| n > MAX_NEIGHBOURS || n >= g.agents) {
        return Err(GenerateError::TooManyChords {
            chords: g.chords,
            agents: g.agents,
        });
    }
    let mut rng = crate::rng::Rng::new(crate::rng::sample_seed(g.seed, 0));
    let paper = paper_file();
    let classes = 8;
    let delays: BTreeMap<String, Delay> = (0..classes)
        .map(|c| {
            let delay = Delay {
                offset: rng.uniform(0.05, 0.5),
                amplitude: rng.uniform(0.05, 0.6),
                omega: 0.5,
                phase: 0.0,
            };
            (format!("d{c}"), delay)
        })
        .collect();
    let theta_k = paper.plant.theta_k();
    let (centre, radius, phase) = start_ring(&paper);
    let agents = (0..g.agents)
        .map(|i| {
            let angle = std::f64::consts::TAU * i as f64 / g.agents as f64 + phase;
            let tip = [
                centre[0] + radius * angle.cos(),
                centre[1] + radius * angle.sin(),
            ];
            let q0 = inverse_kinematics(theta_k, tip);
            let theta_k0 = rng.vec2(1.0, 3.0);
            let theta_d0 = rng.vec2(0.2, 1.0).to_vec();
            let mut from = vec![(i + g.agents - 1) % g.agents];
            while from.len() < 1 + g.chords {
                let j = rng.index(g.agents);
                if j != i && !from.contains(&j) {
                    from.push(j);
                }
            }
            let neighbours = from
                .into_iter()
                .map(|j| EdgeEntry {
                    from: file_id(j),
                    weight: rng.uniform(0.2, 1.0),
                    delay: format!("d{}", rng.index(classes)),
                    dbar: None,
                    impair: None,
                })
                .collect();
            AgentEntry {
                id: file_id(i),
                q0,
                theta_k0,
                theta_d0,
                neighbours,
            }
        })
        .collect();
    Ok(ScenarioFile {
        name: format!("generated-{}-agents", g.agents),
        duration: g.duration,
        checkpoints: Vec::new(),
        delays,
        agents,
        ..paper
    })
}

/// The scenario's TOML text, headed by the command that made it.
pub fn scenario_toml(g: &Generate) -> Result<String, GenerateError> {
    let file = scenario_file(g)?;
    let body = toml::to_string(&file).expect("a scenario file serializes");
    Ok(format!(
        "# Generated by `sim-host generate --agents {} --chords {} --seed {} --duration {}`:\n\
         # a directed ring plus random chords, a time-varying delay on every edge.\n{body}",
        g.agents, g.chords, g.seed, g.duration
    ))
}

/// Generates and validates: the text and the scenario it parses to.
pub fn generate(g: &Generate) -> Result<(String, Scenario), GenerateError> {
    let text = scenario_toml(g)?;
    let s = Scenario::parse(&text, "<generated>")?;
    Ok((text, s))
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_scenarios_are_valid_strongly_connected_and_reproducible() {
        let g = Generate {
            agents: 64,
            chords: 3,
            seed: 7,
            duration: 1.0,
        };
        let (text, s) = generate(&g).unwrap();
        assert_eq!(s.agents.len(), 64);
        assert!(s.agents.iter().all(|a| a.neighbours.len() == 4));
        assert!(crate::check::check(&s).strongly_connected);
        let paper = Scenario::paper();
        assert_eq!(
            (s.gains, s.trajectory, s.plant, s.period),
            (paper.gains, paper.trajectory, paper.plant, paper.period),
            "the paper's arm, gains, trajectory and timing"
        );
        assert_eq!(generate(&g).unwrap().0, text, "same seed, same file");
        assert!(
            s.edges().all(|(_, e)| e.delay.amplitude > 0.0),
            "every delay varies"
        );
    }

    #[test]
    fn initial_tips_lie_on_the_ring() {
        let (_, s) = generate(&Generate {
            agents: 6,
            chords: 1,
            seed: 1,
            duration: 1.0,
        })
        .unwrap();
        let (c, radius, _) = start_ring(&paper_file());
        assert!((radius - 0.15).abs() < 1e-12, "the paper's ring: {radius}");
        for a in &s.agents {
            let x = plant::Plant::new(s.plant, a.q0).tip();
            let r = (x[0] - c[0]).hypot(x[1] - c[1]);
            assert!((r - radius).abs() < 1e-12, "radius {r}");
        }
    }

    /// The same inverse kinematics reproduces the docs/SPEC.md §6 table from its ring of tool
    /// tips.
    #[test]
    fn inverse_kinematics_reproduces_the_paper_initial_joints() {
        let paper = Scenario::paper();
        let (c, r, phase) = start_ring(&paper_file());
        assert!(
            (phase.to_degrees() - 15.0).abs() < 1e-9,
            "agent 1 at 15°: {phase}"
        );
        for a in &paper.agents {
            let angle = phase + (60.0 * a.id.index() as f64).to_radians();
            let x = [c[0] + r * angle.cos(), c[1] + r * angle.sin()];
            let q = inverse_kinematics(paper.plant.theta_k(), x);
            assert!(
                (q[0] - a.q0[0]).abs() < 1e-12 && (q[1] - a.q0[1]).abs() < 1e-12,
                "agent {}: {q:?} vs {:?}",
                a.id,
                a.q0
            );
        }
    }

    #[test]
    fn impossible_requests_are_refused() {
        assert!(scenario_toml(&Generate {
            agents: 1,
            chords: 0,
            seed: 1,
            duration: 1.0
        })
        .is_err());
        assert!(scenario_toml(&Generate {
            agents: 4,
            chords: 3,
            seed: 1,
            duration: 1.0
        })
        .is_err());
        assert!(scenario_toml(&Generate {
            agents: 100,
            chords: 16,
            seed: 1,
            duration: 1.0
        })
        .is_err());
        // One past the largest number would wrap to no chords at all.
        assert!(matches!(
            scenario_toml(&Generate {
                agents: 100,
                chords: usize::MAX,
                seed: 1,
                duration: 1.0
            }),
            Err(GenerateError::TooManyChords { .. })
        ));
    }
}
