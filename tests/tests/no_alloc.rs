//! A counting global allocator proves that the controller step, and the host's whole tick
//! (measure, deliver, step, publish, integrate), allocate nothing once built.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use controller::agent::State;
use controller::nalgebra::{SVector, Vector2};
use controller::{Agent, AgentConfig, Form, Link, Masses};
use scenario::Scenario;
use shared::{AgentId, Measurement, NeighbourSample};
use sim::{ControllerKind, FloatType, InProcess, Simulation};

struct Counting;

thread_local! {
    // Only allocations of the thread under test are counted: tests run in parallel threads.
    static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
}

// SAFETY: every call forwards to the system allocator with the caller's contract unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get().map(|n| n + 1)));
        // SAFETY: forwards the caller's layout contract to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get().map(|n| n + 1)));
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> u64 {
    COUNT.with(|c| c.set(Some(0)));
    f();
    COUNT.with(|c| c.replace(None)).unwrap()
}

#[test]
fn the_counter_sees_allocations() {
    assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

fn step_allocations<F: controller::Real>() -> u64 {
    let c = |x: f64| controller::nalgebra::convert::<f64, F>(x);
    let id = |n| AgentId::new(n).unwrap();
    let paper = Scenario::paper();
    let config = AgentConfig {
        id: id(1),
        model: Masses::new(paper.known_geometry().cast::<F>()),
        trajectory: paper.trajectory.ticked_as::<F>(paper.period),
        gains: paper.gains.cast::<F>(),
        form: Form::ChainRule,
        period: c(paper.period),
        min_det: c(controller::MIN_DET),
        plausible: controller::Plausible::unbounded(),
        theta_k_box: None,
        d_dot_gain: c(controller::agent::DELAY_RATE_RAW),
    };
    let links: Vec<Link<F>> = (2..=4)
        .map(|n| Link {
            from: id(n),
            w: c(0.3),
            gamma1: c(0.75),
            gamma2: c(0.5),
        })
        .collect();
    let state = State {
        xh: Vector2::new(c(0.6), c(0.5)),
        theta_k: Vector2::new(c(2.0), c(2.9)),
        theta_d: SVector::from([c(0.4), c(0.8)]),
    };
    let mut agent: Agent<F, _, _, 2, 8> = Agent::new(config, &links, state).unwrap();
    let mut samples: Vec<NeighbourSample<F>> = (2..=4)
        .map(|n| NeighbourSample {
            sent_tick: -5,
            sent_t: c(-5e-3),
            dxh: [c(0.01), c(0.02)],
            dxh_dot: [c(0.1), c(-0.1)],
            from: id(n),
            reserved: Default::default(),
        })
        .collect();
    allocations(|| {
        for k in 0..10_000u64 {
            let t = c(k as f64 * paper.period);
            let m = Measurement {
                tick: k,
                t,
                q: [c(-0.5), c(2.3)],
                q_dot: [c(0.1), c(-0.2)],
                x: [c(0.62), c(0.52)],
                agent: id(1),
                reserved: Default::default(),
            };
            for s in &mut samples {
                s.sent_tick += 1;
                s.sent_t += c(paper.period);
            }
            std::hint::black_box(agent.step(&m, &samples).unwrap());
        }
    })
}

#[test]
fn controller_step_allocates_nothing_in_f64() {
    assert_eq!(step_allocations::<f64>(), 0);
}

#[test]
fn controller_step_allocates_nothing_in_f32() {
    assert_eq!(step_allocations::<f32>(), 0);
}

#[test]
fn host_tick_allocates_nothing_after_start_up() {
    let scenario = Scenario::paper();
    let mut sim = Simulation::new(scenario.clone());
    let mut bank = InProcess::new(&scenario, ControllerKind::Paper, FloatType::F64).unwrap();
    let n = allocations(|| {
        for _ in 0..3_000 {
            sim.tick(&mut bank).unwrap();
            sim.integrate();
        }
    });
    assert_eq!(n, 0, "allocations in 3000 host ticks");
}
