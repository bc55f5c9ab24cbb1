//! The Embree back end: the system's Embree 3 or 4 behind the safe, batched [`Tracer`] API.
//!
//! This folder is the only place in the crate with `unsafe` code, and no Embree type leaves it.
//!
//! - `sys`: bindgen's bindings of the installed `rtcore.h` (see `build.rs`) and the headers'
//!   inline initialisers rewritten in Rust.
//! - `device`: an owned device whose error callback turns Embree's errors into [`Result`]s at
//!   creation and commit time; traces are never checked per ray.
//! - `scene`: an owned, committed scene with one triangle geometry (robust traversal, high build
//!   quality), so Embree's primID is the index into [`Scene::triangles`].
//! - `stream` (Embree 3) / `packet` (Embree 4): batches of our rays as ray streams
//!   (`rtcIntersect1M`/`rtcOccluded1M`) or 16-wide packets (Embree 4 has no streams).
//! - `denormals`: FTZ/DAZ set around every Embree trace call.
//! - `raw`: [`RawShadowBatch`] and [`RawPrimaryBatch`], bare Embree calls on pre-converted rays,
//!   the benchmark's baseline for the cost of this layer.
//!
//! Rays are traced over `(tnear, tfar]`, as [`Ray`] specifies: Embree's fast triangle test is
//! open at `tnear`, but its robust one (which `RTC_SCENE_FLAG_ROBUST` selects) is closed there
//! (measured on Embree 3.13.5 and 4.3.3), so the tracer measures which one it got, at the
//! distance Embree itself computes (which may be a float off the exact one), when it is
//! built and, if need be, hands Embree the next float above `tnear` (see `Tnear`). `u`/`v` are Embree's barycentric weights of
//! a triangle's second and third vertex, as [`Hit`] specifies.
#![allow(unsafe_code)]

mod denormals;
mod device;
#[cfg(embree4)]
mod packet;
mod raw;
mod scene;
#[cfg(embree3)]
mod stream;
mod sys;

#[cfg(embree3)]
use stream as imp;

#[cfg(embree4)]
use packet as imp;

use std::sync::Arc;

use glam::Vec3;

pub use raw::{RawPrimaryBatch, RawShadowBatch};

use super::{Backend, Hit, Ray, Tracer};
use crate::error::{Error, Result};
use crate::scene::Scene;

/// A hint about how similar the rays of a batch are, passed on to Embree's traversal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Coherence {
    /// Rays in unrelated directions from unrelated origins (shadow rays to many lights, bounces).
    #[default]
    Incoherent,
    /// Rays with nearby origins and similar directions (camera rays of a tile).
    Coherent,
}

/// How a ray's `tnear`, which our interval excludes, is handed to Embree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Tnear {
    /// Embree's test is `tnear < t` already: pass `tnear` unchanged.
    AsIs,
    /// Embree's test is `tnear <= t`: pass the next float up, so that exactly `t = tnear` is out.
    NextUp,
}

impl Tnear {
    /// The `tnear` to give Embree for our `tnear`.
    #[inline]
    fn to_embree(self, tnear: f32) -> f32 {
        match self {
            Tnear::AsIs => tnear,
            Tnear::NextUp => next_normal_up(tnear),
        }
    }
}

/// The least float above `t` that survives denormals-are-zero, so that `t' <= x` is `t < x` for
/// every `x` Embree can compute under FTZ/DAZ. NaN and +∞ stay as they are.
fn next_normal_up(t: f32) -> f32 {
    if t.is_nan() || t == f32::INFINITY {
        t
    } else if t >= 0.0 {
        if t < f32::MIN_POSITIVE {
            f32::MIN_POSITIVE
        } else {
            f32::from_bits(t.to_bits() + 1)
        }
    } else if t > -f32::MIN_POSITIVE {
        // Between −MIN_POSITIVE and 0 every x Embree computes is 0, which is above t.
        0.0
    } else {
        // Negative: one step towards zero.
        f32::from_bits(t.to_bits() - 1)
    }
}

/// Embree's ray tracer over one immutable scene.
///
/// Built by [`EmbreeTracer::new`], which reports every Embree error; the trace calls are
/// infallible. Shared freely between threads.
pub struct EmbreeTracer {
    scene: scene::Scene,
    tnear: Tnear,
}

// SAFETY: the tracer owns its Embree scene and device exclusively and never hands out their
// handles. Embree's reference counting is atomic, and after `rtcCommitScene` returns (inside
// `new`) nothing modifies the scene; releasing it in `Drop` happens on whichever single thread
// drops the tracer, which Embree allows.
unsafe impl Send for EmbreeTracer {}

// SAFETY: every method taking `&self` only reads the committed scene: Embree documents
// `rtcIntersect*`/`rtcOccluded*` on a committed scene as thread-safe, each call uses its own
// stack-allocated context and ray buffers, and the error callback's log is behind a mutex.
unsafe impl Sync for EmbreeTracer {}

impl EmbreeTracer {
    /// Rays per Embree call: the chunk size of the stream calls (Embree 3) or the packet width
    /// (Embree 4). Batches of any length are split into chunks of this size.
    #[cfg(embree3)]
    pub const CHUNK: usize = stream::CHUNK;
    /// Rays per Embree call: the chunk size of the stream calls (Embree 3) or the packet width
    /// (Embree 4). Batches of any length are split into chunks of this size.
    #[cfg(embree4)]
    pub const CHUNK: usize = packet::CHUNK;

    /// The device configuration [`EmbreeTracer::new`] uses: Embree's defaults, quiet.
    pub const DEFAULT_CONFIG: &'static str = "verbose=0";

    /// Build and commit an Embree scene over `scene`'s triangles.
    pub fn new(scene: &Scene) -> Result<Self> {
        Self::with_config(scene, Self::DEFAULT_CONFIG)
    }

    /// As [`EmbreeTracer::new`], with an Embree device configuration string such as
    /// `"threads=4,verbose=1"` (see Embree's `rtcNewDevice`).
    pub fn with_config(scene: &Scene, config: &str) -> Result<Self> {
        Self::from_arrays(&scene.positions, &scene.triangles, config)
    }

    /// Build from bare arrays: `triangles` index `positions`, and a hit's `prim` is the index
    /// into `triangles`. Every index must be in range and every position finite.
    pub fn from_arrays(positions: &[Vec3], triangles: &[[u32; 3]], config: &str) -> Result<Self> {
        let device = Arc::new(device::Device::new(config)?);
        let tnear = Self::measure_tnear(&device)?;
        let scene = scene::Scene::new(device, positions, triangles)?;
        let tracer = Self { scene, tnear };
        tracer.probe()?;
        Ok(tracer)
    }

    /// Whether this Embree counts a hit at exactly `t = tnear`: find the distance Embree
    /// computes to a triangle of a throw-away scene, then trace a ray that starts exactly
    /// there. Embree's distance need not be the exact one (on an AMD EPYC with AVX2 and no
    /// AVX-512, Embree 3.13.5 put this triangle at 2 one float short: its division is a
    /// reciprocal estimate refined once), so the probe starts at the distance Embree computes,
    /// not at the exact one.
    fn measure_tnear(device: &Arc<device::Device>) -> Result<Tnear> {
        let positions = [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let probe = Self {
            scene: scene::Scene::new(Arc::clone(device), &positions, &[[0, 1, 2]])?,
            tnear: Tnear::AsIs,
        };
        let origin = Vec3::new(0.5, -0.5, 2.0);
        let mut hit = [Hit::MISS];
        let reaches = Ray::new(origin, Vec3::NEG_Z, 0.0, 4.0);
        probe.intersect_with(&[reaches], &mut hit, Coherence::Incoherent);
        device.check("the tnear probe")?;
        if hit[0].prim == Hit::NONE || !(hit[0].t > 0.0 && hit[0].t < 4.0) {
            return Err(Error::Embree(format!(
                "the tnear probe ray missed its triangle (got {:?}): Embree traces wrongly",
                hit[0]
            )));
        }
        let at_tnear = Ray::new(origin, Vec3::NEG_Z, hit[0].t, 4.0);
        let mut occluded = [false];
        probe.occluded_with(&[at_tnear], &mut occluded, Coherence::Incoherent);
        device.check("the tnear probe")?;
        Ok(if occluded[0] {
            Tnear::NextUp
        } else {
            Tnear::AsIs
        })
    }

    /// Trace one ray each way so that an Embree build that cannot run our batch calls (no ray
    /// streams or packets compiled in) fails here, once, and never in a hot loop.
    fn probe(&self) -> Result<()> {
        let ray = [Ray::new(Vec3::ZERO, Vec3::Z, 0.0, 1.0)];
        self.intersect_with(&ray, &mut [Hit::MISS], Coherence::Incoherent);
        self.occluded_with(&ray, &mut [false], Coherence::Incoherent);
        self.scene.device().check("the first trace")
    }

    /// The version of the Embree library in use, e.g. `"3.13.5"`.
    pub fn embree_version(&self) -> String {
        self.scene.device().version()
    }

    /// Closest hit of every ray, with a coherence hint. `hits.len()` must equal `rays.len()`.
    pub fn intersect_with(&self, rays: &[Ray], hits: &mut [Hit], coherence: Coherence) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        imp::intersect(self.scene.raw(), rays, hits, coherence, self.tnear);
    }

    /// Occlusion of every ray, with a coherence hint. `occluded.len()` must equal `rays.len()`.
    pub fn occluded_with(&self, rays: &[Ray], occluded: &mut [bool], coherence: Coherence) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        imp::occluded(self.scene.raw(), rays, occluded, coherence, self.tnear);
    }
}

impl std::fmt::Debug for EmbreeTracer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmbreeTracer")
            .field("embree", &self.embree_version())
            .field("tnear", &self.tnear)
            .finish_non_exhaustive()
    }
}

impl Tracer for EmbreeTracer {
    fn backend(&self) -> Backend {
        Backend::Embree
    }

    fn intersect(&self, rays: &[Ray], hits: &mut [Hit]) {
        self.intersect_with(rays, hits, Coherence::Incoherent);
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        self.occluded_with(rays, occluded, Coherence::Incoherent);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit square in z = 0 as two triangles: (0,0),(1,0),(1,1) and (0,0),(1,1),(0,1).
    fn square() -> EmbreeTracer {
        let positions = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        EmbreeTracer::from_arrays(
            &positions,
            &[[0, 1, 2], [0, 2, 3]],
            EmbreeTracer::DEFAULT_CONFIG,
        )
        .unwrap()
    }

    fn down_at(x: f32, y: f32) -> Ray {
        Ray::new(Vec3::new(x, y, 2.0), Vec3::NEG_Z, 0.0, f32::INFINITY)
    }

    #[test]
    fn hits_carry_prim_t_and_barycentrics() {
        let tracer = square();
        let mut hits = [Hit::MISS; 2];
        tracer.intersect(&[down_at(0.75, 0.25), down_at(0.25, 0.75)], &mut hits);
        // (0.75, 0.25) = 0.5·v0 + 0.5·v1 + 0.25·v2 of triangle 0.
        assert_eq!(hits[0].prim, 0);
        assert!((hits[0].t - 2.0).abs() < 1e-6);
        assert!((hits[0].u - 0.5).abs() < 1e-6 && (hits[0].v - 0.25).abs() < 1e-6);
        // (0.25, 0.75) = 0.25·p0 + 0.25·p2 + 0.5·p3, triangle 1 being (p0, p2, p3): u = 0.25, v = 0.5.
        assert_eq!(hits[1].prim, 1);
        assert!((hits[1].u - 0.25).abs() < 1e-6 && (hits[1].v - 0.5).abs() < 1e-6);
    }

    #[test]
    fn an_empty_scene_misses_everything() {
        let tracer = EmbreeTracer::from_arrays(&[], &[], EmbreeTracer::DEFAULT_CONFIG).unwrap();
        let mut hits = [Hit {
            t: 1.0,
            prim: 7,
            u: 0.0,
            v: 0.0,
        }];
        tracer.intersect(&[down_at(0.5, 0.5)], &mut hits);
        assert_eq!(hits[0], Hit::MISS);
        let mut occluded = [true];
        tracer.occluded(&[down_at(0.5, 0.5)], &mut occluded);
        assert!(!occluded[0]);
    }

    #[test]
    fn bad_indices_are_an_error() {
        let err = EmbreeTracer::from_arrays(&[Vec3::ZERO], &[[0, 0, 5]], "").unwrap_err();
        assert!(err.to_string().contains("indexes past"), "{err}");
    }

    #[test]
    fn raw_batches_count_like_the_layer() {
        let tracer = square();
        // Every fourth ray misses the square (x > 1).
        let rays: Vec<Ray> = (0..1000)
            .map(|i| {
                let x = if i % 4 == 0 {
                    1.5
                } else {
                    0.01 + 0.98 * (i % 97) as f32 / 97.0
                };
                down_at(x, 0.5)
            })
            .collect();
        let mut hits = vec![Hit::MISS; rays.len()];
        tracer.intersect(&rays, &mut hits);
        let layer_hits = hits.iter().filter(|h| h.is_hit()).count();
        assert_eq!(layer_hits, 750);
        let primary = RawPrimaryBatch::new(&rays);
        assert_eq!(primary.len(), 1000);
        assert_eq!(primary.intersect_raw(&tracer), 750);
        assert_eq!(
            primary.intersect_raw(&tracer),
            750,
            "a second call traces the same rays"
        );
        let shadow = RawShadowBatch::new(&rays);
        assert_eq!(shadow.occluded_raw(&tracer), 750);
        assert_eq!(shadow.occluded_raw(&tracer), 750);
    }

    #[test]
    fn next_normal_up_is_the_next_float_embree_sees() {
        assert_eq!(next_normal_up(1.0), 1.0 + f32::EPSILON);
        assert_eq!(next_normal_up(3.0), f32::from_bits(3f32.to_bits() + 1));
        assert_eq!(next_normal_up(0.0), f32::MIN_POSITIVE);
        assert_eq!(next_normal_up(1e-40), f32::MIN_POSITIVE);
        assert_eq!(next_normal_up(-1e-40), 0.0);
        assert_eq!(next_normal_up(-1.0), -1.0 + f32::EPSILON / 2.0);
        assert_eq!(next_normal_up(f32::NEG_INFINITY), f32::MIN);
        assert_eq!(next_normal_up(f32::INFINITY), f32::INFINITY);
        assert!(next_normal_up(f32::NAN).is_nan());
        for t in [1e-3f32, 0.5, 2.0, 1e6, f32::MIN_POSITIVE] {
            let up = next_normal_up(t);
            assert!(up > t && f32::from_bits(up.to_bits() - 1) == t, "{t}");
        }
    }

    #[test]
    fn tracer_is_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<EmbreeTracer>();
    }
}
