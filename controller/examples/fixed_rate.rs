//! The controller in a plain fixed-rate loop of your own: agent 1 of the paper's scenario, alone
//! (no neighbours), stepped at its 1 kHz on the wall clock against the true arm, which stands in
//! for your motors and encoders. Each period: sleep until the deadline (absolute, so lateness does
//! not accumulate), measure, step, apply the torque.
//!
//! ```text
//! cargo run --release -p controller --example fixed_rate [SECONDS]
//! ```
//!
//! It prints the tracking error at the start and the end, how many periods started late, and the
//! step's own time (this machine, with the sleep and the plant excluded). The numbers come from
//! `scenarios/paper.toml`, the one home of the paper's arm, gains and circle.

use controller::agent::State;
use controller::nalgebra::{SVector, Vector2};
use controller::shared::Measurement;
use controller::{Agent, AgentConfig, Masses, Ticked, MIN_DET};
use plant::Plant;
use std::time::{Duration, Instant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: f64 = match std::env::args().nth(1) {
        Some(s) => s.parse().map_err(|e| format!("SECONDS `{s}`: {e}"))?,
        None => 2.0,
    };
    let paper = scenario::Scenario::paper();
    let spec = &paper.agents[0];
    let h = paper.period;
    let config = AgentConfig {
        id: spec.id,
        // The controller knows the arm's geometry, not its masses nor its θk.
        model: Masses::new(paper.known_geometry()),
        trajectory: paper.trajectory.ticked_as(h),
        gains: paper.gains,
        form: paper.form,
        period: h,
        min_det: MIN_DET,
        plausible: paper.plausible,
        theta_k_box: paper.theta_k_box,
        d_dot_gain: paper.d_dot_gain(),
    };
    let mut arm = Plant::new(paper.plant, spec.q0);
    let initial = State {
        xh: Vector2::from(arm.tip()),
        theta_k: Vector2::from(spec.theta_k0),
        theta_d: SVector::from_iterator(spec.theta_d0.iter().copied()),
    };
    // Two dynamic parameters (the masses), no neighbours (a capacity of one, unused).
    let mut agent: Agent<f64, Masses<f64>, Ticked<f64>, 2, 1> = Agent::new(config, &[], initial)?;

    let ticks = (seconds / h).round() as u64;
    let period = Duration::from_secs_f64(h);
    let start = Instant::now();
    let (mut late, mut step_ns) = (0_u64, Vec::with_capacity(ticks as usize));
    let mut first_error = None;
    let mut error = 0.0;
    for tick in 0..ticks {
        let deadline = start + period * u32::try_from(tick)?;
        let now = Instant::now();
        match deadline.checked_duration_since(now) {
            Some(wait) => std::thread::sleep(wait),
            None if now - deadline > period => late += 1,
            None => {}
        }
        // Your sensors: joint angles and rates, the tool tip; no task-space velocity.
        let q = arm.state();
        let x = arm.tip();
        let m = Measurement {
            tick,
            t: controller::shared::tick_time(tick as i64, h),
            q: q.q,
            q_dot: q.q_dot,
            x,
            agent: spec.id,
            reserved: Default::default(),
        };
        let t0 = Instant::now();
        let out = agent.step(&m, &[])?;
        step_ns.push(t0.elapsed().as_nanos() as u64);
        // Your motors: the torque is held until the next period.
        arm.advance(out.command.tau, h, paper.substeps);
        let xd = paper.trajectory.at(m.t).x;
        error = ((x[0] - xd[0]).powi(2) + (x[1] - xd[1]).powi(2)).sqrt();
        first_error.get_or_insert(error);
    }
    step_ns.sort_unstable();
    let pct = |p: f64| step_ns[((step_ns.len() - 1) as f64 * p) as usize] as f64 / 1e3;
    println!(
        "{ticks} periods of {:.3} ms: tracking error {:.4} m at the start, {error:.2e} m at the end",
        h * 1e3,
        first_error.unwrap_or(0.0),
    );
    println!(
        "{late} periods started more than a period late; step p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs (this machine)",
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    Ok(())
}
