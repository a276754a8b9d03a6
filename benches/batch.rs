//! Criterion benchmarks of the batch engine: throughput of summary runs of the paper scenario
//! on 1 and 2 workers (simulated steps per second = runs x 20,000 / time).

use avservo::runs::batch::summarize_many;
use avservo::Scenario;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

fn batch(c: &mut Criterion) {
    let runs = 8;
    let sims: Vec<_> = (0..runs)
        .map(|_| {
            Scenario::paper()
                .simulation()
                .expect("paper scenario is valid")
        })
        .collect();
    let steps = (runs * sims[0].n_steps) as u64;
    let mut g = c.benchmark_group("batch of 8 paper runs (summary)");
    g.sample_size(10);
    g.throughput(Throughput::Elements(steps));
    for workers in [1usize, 2] {
        g.bench_function(format!("{workers} worker(s)"), |b| {
            b.iter(|| {
                black_box(summarize_many(black_box(&sims), workers, 0.5).expect("batch runs"))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, batch);
criterion_main!(benches);
