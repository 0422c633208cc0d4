//! The raw transport ping-pong baseline: the host's `AgentInput` out, an `AgentOutput` back,
//! the same payloads, boards and wake-ups (`hil::link`, `shm::wake`) as the hardware-in-the-loop
//! path, without a controller or a plant: what the transport alone costs with each `--wait`.

use benches::timing::{stamp, Recorder, TailReport};
use hil::link::{self, AgentPorts, HostPorts, Waking};
use shared::AgentId;
use shm::wake::{Cores, Wait};
use shm::{self, Input};
use std::time::Duration;

fn waking(wait: Wait) -> Waking {
    Waking {
        wait,
        cores: Cores::for_run(1),
    }
}

/// The HIL's blank input with three delivered samples, as the paper's agent 1 gets.
fn zero_input() -> Input {
    let mut i = link::blank_input(AgentId::from_index(0), Default::default(), 0);
    i.n_samples = 3;
    i.samples[0].sent_tick = 1;
    i
}

/// The answering side: echoes every input as an output until told to stop.
pub fn pong(run: &str, wait: Wait) -> Result<(), Box<dyn std::error::Error>> {
    let config = shm::config(run)?;
    let node = shm::node(&config, "pong")?;
    let id = AgentId::from_index(0);
    let session = shared::Session::default();
    let mut ports = AgentPorts::open(&node, run, id, 1, session, 0, waking(wait))?;
    let mut out = link::blank_output(id);
    loop {
        ports.waiter.wait(Duration::from_millis(100))?;
        if let Some(input) = ports.take_input() {
            if input.stop != 0 {
                return Ok(());
            }
            out.output.command.tick = input.measurement.tick;
            // Readers take only newer outputs (hil::link::Freshness), as an agent numbers them.
            out.status.sequence += 1;
            ports.output.put(out)?;
            ports.host.ring()?;
        }
    }
}

/// The asking side: `iterations` round trips against a `pong` process on run `run`.
pub fn ping(
    run: &str,
    wait: Wait,
    iterations: u64,
    per_ns: f64,
) -> Result<TailReport, Box<dyn std::error::Error>> {
    let config = shm::config(run)?;
    // Held as a host holds them: the pong looks at the run lock to see that its host lives.
    let folder = shm::private::folder();
    let _member = shm::private::join(&folder, run)?;
    let _lock = shm::private::lock(&folder, run)?;
    let node = shm::node(&config, "ping")?;
    let unstamped = link::Stamp {
        token: 0,
        run_digest: 0,
    };
    let mut ports = HostPorts::open(
        &node,
        run,
        1,
        waking(wait),
        &[],
        settings::Neighbours::Host,
        unstamped,
    )?;
    let t0 = std::time::Instant::now();
    while ports.agent(AgentId::from_index(0)).connected() != Some(true) {
        if t0.elapsed().as_secs() > 20 {
            return Err("pong did not connect".into());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut input = zero_input();
    let mut rec = Recorder::new(per_ns, 50_000_000.0);
    for k in 1..=iterations {
        input.measurement.tick = k;
        let start = stamp();
        ports.agents[0].input.put(input)?;
        ports.agents[0].wake.ring()?;
        loop {
            if ports.agents[0]
                .output
                .take()
                .is_some_and(|o| o.output.command.tick == k)
            {
                break;
            }
            ports.waiter.wait(Duration::from_millis(100))?;
        }
        rec.add(start, stamp());
    }
    let mut stop = zero_input();
    stop.stop = 1;
    let _ = ports.agents[0].input.put(stop);
    let _ = ports.agents[0].wake.ring();
    Ok(rec.finish(0.0))
}

/// An iceoryx2 node of service type `S` for run `run`.
fn event_node<S: iceoryx2::service::Service>(
    run: &str,
    name: &str,
) -> Result<iceoryx2::prelude::Node<S>, Box<dyn std::error::Error>> {
    use iceoryx2::prelude::*;
    Ok(NodeBuilder::new()
        .name(&NodeName::new(name)?)
        .config(&shm::config(run)?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()?)
}

/// The event service `name` of `node`.
fn event_service<S: iceoryx2::service::Service>(
    node: &iceoryx2::prelude::Node<S>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, Box<dyn std::error::Error>> {
    use iceoryx2::prelude::*;
    Ok(node
        .service_builder(&ServiceName::new(name)?)
        .event()
        .open_or_create()?)
}

/// Answers `count` wake-ups of `event_ping` on service type `S`, then exits.
pub fn event_pong<S: iceoryx2::service::Service>(
    run: &str,
    count: u64,
) -> Result<(), Box<dyn std::error::Error>> {
    let node = event_node::<S>(run, "pong")?;
    let listener = event_service(&node, "bench/ping")?
        .listener_builder()
        .create()?;
    let notifier = event_service(&node, "bench/pong")?
        .notifier_builder()
        .create()?;
    let mut answered = 0;
    while answered < count {
        let got = listener.timed_wait(|_| {}, Duration::from_secs(5))?;
        if got == 0 {
            return Err("event_ping stopped ringing".into());
        }
        for _ in 0..got {
            notifier.notify()?;
        }
        answered += got;
    }
    Ok(())
}

/// Wake-up round trips (notify → the other side wakes and notifies back → woken) over
/// iceoryx2's event service of type `S` against an `event_pong` process; no data.
pub fn event_ping<S: iceoryx2::service::Service>(
    run: &str,
    iterations: u64,
    per_ns: f64,
) -> Result<TailReport, Box<dyn std::error::Error>> {
    use iceoryx2::service::port_factory::PortFactory;
    let node = event_node::<S>(run, "ping")?;
    let ping = event_service(&node, "bench/ping")?;
    let pong = event_service(&node, "bench/pong")?;
    let notifier = ping.notifier_builder().create()?;
    let listener = pong.listener_builder().create()?;
    let t0 = std::time::Instant::now();
    while ping.dynamic_config().number_of_listeners() < 1
        || pong.dynamic_config().number_of_notifiers() < 1
    {
        if t0.elapsed().as_secs() > 20 {
            return Err("event_pong did not connect".into());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut rec = Recorder::new(per_ns, 50_000_000.0);
    for _ in 0..iterations {
        let start = stamp();
        notifier.notify()?;
        while listener.timed_wait(|_| {}, Duration::from_secs(5))? == 0 {}
        rec.add(start, stamp());
    }
    Ok(rec.finish(0.0))
}
