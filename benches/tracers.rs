//! Tracer throughput on the two-dragon scene (≥ 1M triangles): primary, bounce and shadow rays,
//! Embree against obvhs, and Embree through our layer against bare Embree calls.
//!
//! `cargo bench --bench tracers` (run `scenes/dragon/fetch.sh` first). The `bench tracers`
//! subcommand measures the same sets at several thread counts and prints the ratios.

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput};
use manylights::accel::{self, Backend};
use manylights::config::SceneOverrides;
use manylights::scene;
use manylights::verify::ray_sets::{RayKind, RaySets};

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/dragon/dragons.toml");
    let mut scene = match scene::load(&path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("tracers bench: {e}\n(run scenes/dragon/fetch.sh to fetch the dragon)");
            std::process::exit(1);
        }
    };
    SceneOverrides {
        resolution: Some((192, 192)),
        vpls: Some(4000),
        ..Default::default()
    }
    .apply(&mut scene)
    .expect("bench overrides");
    let backends = Backend::available();
    let tracers: Vec<_> = backends
        .iter()
        .map(|&b| accel::build(b, &scene).expect("tracer"))
        .collect();
    let sets = RaySets::new(&scene, tracers[0].as_ref(), 8);
    let mut c = Criterion::default()
        .sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .configure_from_args();

    for kind in RayKind::ALL {
        let rays = sets.get(kind);
        let mut group = c.benchmark_group(format!("{}-rays", kind.name()));
        group.throughput(Throughput::Elements(rays.len() as u64));
        for tracer in &tracers {
            group.bench_function(tracer.backend().name(), |b| {
                b.iter(|| manylights::verify::ray_sets::trace(tracer.as_ref(), kind, rays))
            });
        }
        group.finish();
    }

    #[cfg(feature = "embree")]
    {
        use manylights::accel::Hit;
        use manylights::accel::embree::{EmbreeTracer, RawPrimaryBatch, RawShadowBatch};
        let embree = EmbreeTracer::new(&scene).expect("embree");
        let mut group = c.benchmark_group("embree-layer-vs-raw");
        let shadow = RawShadowBatch::new(&sets.shadow);
        let mut occluded = vec![false; sets.shadow.len()];
        group.throughput(Throughput::Elements(sets.shadow.len() as u64));
        group.bench_function("shadow/layer", |b| {
            b.iter(|| {
                use manylights::accel::Tracer;
                embree.occluded(&sets.shadow, &mut occluded);
                occluded.iter().filter(|&&o| o).count()
            })
        });
        group.bench_function("shadow/raw", |b| b.iter(|| shadow.occluded_raw(&embree)));
        let primary = RawPrimaryBatch::new(&sets.primary);
        let mut hits = vec![Hit::MISS; sets.primary.len()];
        group.throughput(Throughput::Elements(sets.primary.len() as u64));
        group.bench_function("primary/layer", |b| {
            b.iter(|| {
                use manylights::accel::Tracer;
                embree.intersect(&sets.primary, &mut hits);
                hits.iter().filter(|h| h.is_hit()).count()
            })
        });
        group.bench_function("primary/raw", |b| b.iter(|| primary.intersect_raw(&embree)));
        group.finish();
    }
    c.final_summary();
}
