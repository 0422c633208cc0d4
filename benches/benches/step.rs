//! criterion: one controller step (f64 and f32; 1, 3 and 8 neighbours).

use benches::{agent, inputs};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use shared::{AgentId, NeighbourSample};
use std::hint::black_box;

fn blank<F: controller::Real>() -> NeighbourSample<F> {
    NeighbourSample {
        sent_tick: 0,
        sent_t: F::zero(),
        dxh: [F::zero(); 2],
        dxh_dot: [F::zero(); 2],
        from: AgentId::new(2).unwrap(),
        reserved: Default::default(),
    }
}

fn bench_step<F: controller::Real>(c: &mut Criterion, name: &str) {
    let mut g = c.benchmark_group(format!("controller_step_{name}"));
    for n in [1u16, 3, 8] {
        let mut a = agent::<F>(n);
        let mut samples = vec![blank::<F>(); usize::from(n)];
        // Inputs for 1,000 ticks, prepared outside the timed loop.
        let ticks: Vec<_> = (0..1000u64)
            .map(|k| {
                let m = inputs::<F>(k, n, &mut samples);
                (m, samples.clone())
            })
            .collect();
        let mut k = 0;
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                let (m, s) = &ticks[k % ticks.len()];
                k += 1;
                black_box(a.step(black_box(m), black_box(s)).unwrap())
            })
        });
    }
    g.finish();
}

fn steps(c: &mut Criterion) {
    bench_step::<f64>(c, "f64");
    bench_step::<f32>(c, "f32");
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(2))
        .sample_size(50)
}

criterion_group! { name = benches; config = config(); targets = steps }
criterion_main!(benches);
