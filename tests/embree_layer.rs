//! What only the Embree layer has: its version, the coherence hint, the raw calls the tracer
//! benchmark compares it with, and FTZ/DAZ left as it was found. Everything a tracer must do is
//! checked on every back end in `tests/tracer_conformance.rs`.
#![cfg(feature = "embree")]

mod common;

use common::floor::{assert_hit, down, expected_down, intersect1, points, scene};
use manylights::accel::embree::{Coherence, EmbreeTracer, RawPrimaryBatch, RawShadowBatch};
use manylights::accel::{self, Backend, Hit, Ray, Tracer};

fn tracer() -> EmbreeTracer {
    EmbreeTracer::new(&scene()).expect("Embree builds the scene")
}

#[test]
fn build_goes_through_the_backend_switch() {
    let tracer = accel::build(Backend::Embree, &scene()).expect("Embree back end");
    assert_eq!(tracer.backend(), Backend::Embree);
    assert_hit(
        intersect1(&*tracer, down(0.2, 0.1)),
        expected_down(0.2, 0.1).unwrap(),
        "via build",
    );
}

#[test]
fn reports_the_embree_version() {
    let tracer = tracer();
    eprintln!("{tracer:?}");
    let version = tracer.embree_version();
    assert!(
        version.starts_with("3.") || version.starts_with("4."),
        "{version}"
    );
}

#[test]
fn coherence_hint_does_not_change_answers() {
    let tracer = tracer();
    let rays: Vec<Ray> = points(500).into_iter().map(|(x, y)| down(x, y)).collect();
    let mut incoherent = vec![Hit::MISS; rays.len()];
    let mut coherent = vec![Hit::MISS; rays.len()];
    tracer.intersect_with(&rays, &mut incoherent, Coherence::Incoherent);
    tracer.intersect_with(&rays, &mut coherent, Coherence::Coherent);
    assert_eq!(incoherent, coherent);
    let mut a = vec![false; rays.len()];
    let mut b = vec![true; rays.len()];
    tracer.occluded_with(&rays, &mut a, Coherence::Incoherent);
    tracer.occluded_with(&rays, &mut b, Coherence::Coherent);
    assert_eq!(a, b);
}

#[test]
fn raw_batches_agree_with_the_layer() {
    let tracer = tracer();
    let rays: Vec<Ray> = points(777).into_iter().map(|(x, y)| down(x, y)).collect();
    let mut hits = vec![Hit::MISS; rays.len()];
    tracer.intersect(&rays, &mut hits);
    let n_hits = hits.iter().filter(|h| h.is_hit()).count();
    let short: Vec<Ray> = rays.iter().map(|r| Ray { tfar: 2.5, ..*r }).collect();
    let mut occluded = vec![false; rays.len()];
    tracer.occluded(&short, &mut occluded);
    let n_occluded = occluded.iter().filter(|&&o| o).count();
    assert!(n_hits > 100 && n_occluded > 10 && n_occluded < n_hits);

    let primary = RawPrimaryBatch::new(&rays);
    let shadow = RawShadowBatch::new(&short);
    assert_eq!(primary.len(), 777);
    assert_eq!(shadow.len(), 777);
    for _ in 0..3 {
        assert_eq!(primary.intersect_raw(&tracer), n_hits);
        assert_eq!(shadow.occluded_raw(&tracer), n_occluded);
    }
    assert!(RawShadowBatch::new(&[]).is_empty());
}

#[test]
fn tracing_leaves_no_flush_to_zero_behind() {
    let tracer = tracer();
    let rays: Vec<Ray> = points(300).into_iter().map(|(x, y)| down(x, y)).collect();
    let mut hits = vec![Hit::MISS; rays.len()];
    tracer.intersect(&rays, &mut hits);
    let mut occluded = vec![false; rays.len()];
    tracer.occluded(&rays, &mut occluded);
    // With FTZ/DAZ left on, this product would flush to zero.
    let tiny = std::hint::black_box(1e-30_f32) * std::hint::black_box(1e-10_f32);
    assert!(
        tiny > 0.0 && tiny < f32::MIN_POSITIVE,
        "{tiny} should be a denormal"
    );
    assert!(std::hint::black_box(tiny) * 1e10 > 0.0);
}
