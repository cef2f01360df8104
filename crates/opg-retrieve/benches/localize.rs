//! Localisation query time on synthetic descriptors at 10k and 100k nodes (evaluation.md:
//! ≤ 2 ms / ≤ 20 ms per query), default configurations; also the brute-force reference at 10k.

use criterion::{Criterion, criterion_group, criterion_main};
use opg_retrieve::bench::{SyntheticScene, synthetic_index, synthetic_queries};
use opg_retrieve::{DescriptorConfig, IndexConfig};

fn bench(c: &mut Criterion) {
    let cfg = DescriptorConfig::default();
    let scene = SyntheticScene::new(7);
    let mut g = c.benchmark_group("localize");
    g.sample_size(20);
    for nodes in [10_000usize, 100_000] {
        let (index, projection) =
            synthetic_index(&scene, nodes, &cfg, IndexConfig::default()).expect("index");
        let qs = synthetic_queries(&scene, nodes, 16, &cfg, &projection, 11).expect("queries");
        eprintln!(
            "{nodes} nodes, {} bytes per node, {} threads",
            index.bytes_per_node(),
            rayon::current_num_threads()
        );
        let mut i = 0;
        g.bench_function(format!("query_{nodes}"), |b| {
            b.iter(|| {
                i = (i + 1) % qs.len();
                index.query(&qs[i].2, 5).expect("query")
            })
        });
        if nodes == 10_000 {
            g.bench_function("query_exact_10000", |b| {
                b.iter(|| index.query_exact(&qs[0].2, 5).expect("query"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
