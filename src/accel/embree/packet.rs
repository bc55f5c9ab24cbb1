//! Embree 4: batches of our rays as 16-wide packets (`rtcIntersect16`, `rtcOccluded16`).
//!
//! Embree 4 dropped the ray-stream calls, so rays go in SoA packets of [`CHUNK`] with a valid
//! mask for the last, partial packet. Each packet call runs inside the FTZ/DAZ scope.
#![allow(unsafe_code)]

use super::denormals::with_denormals_flushed;
use super::sys;
use super::{Coherence, Tnear};
use crate::accel::{Hit, Ray};

/// Rays per packet call.
pub(super) const CHUNK: usize = 16;

/// A packet's valid mask: −1 for an active lane, 0 for an inactive one; 64-byte aligned as
/// `rtcIntersect16` requires.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Valid16(pub [i32; CHUNK]);

/// Load up to 16 rays into a packet (interval as [`Tnear`] says, mask all ones, time 0, no flags)
/// and mark their lanes valid; the other lanes are masked off.
pub(super) fn load_rays(
    packet: &mut sys::RTCRay16,
    valid: &mut Valid16,
    rays: &[Ray],
    tnear: Tnear,
) {
    debug_assert!(rays.len() <= CHUNK);
    valid.0 = [0; CHUNK];
    for (lane, ray) in rays.iter().enumerate() {
        packet.org_x[lane] = ray.origin.x;
        packet.org_y[lane] = ray.origin.y;
        packet.org_z[lane] = ray.origin.z;
        packet.tnear[lane] = tnear.to_embree(ray.tnear);
        packet.dir_x[lane] = ray.dir.x;
        packet.dir_y[lane] = ray.dir.y;
        packet.dir_z[lane] = ray.dir.z;
        packet.time[lane] = 0.0;
        packet.tfar[lane] = ray.tfar;
        packet.mask[lane] = u32::MAX;
        packet.id[lane] = lane as u32;
        packet.flags[lane] = 0;
        valid.0[lane] = -1;
    }
}

/// Reset a packet's hits as Embree wants them before tracing: no geometry, no instance.
pub(super) fn reset_hits(hit: &mut sys::RTCHit16) {
    hit.geomID.fill(sys::RTC_INVALID_GEOMETRY_ID);
    hit.primID.fill(sys::RTC_INVALID_GEOMETRY_ID);
    for level in hit.instID.iter_mut() {
        level.fill(sys::RTC_INVALID_GEOMETRY_ID);
    }
}

/// Our hit from lane `lane` of a traced packet.
#[inline]
pub(super) fn hit_of(rayhit: &sys::RTCRayHit16, lane: usize) -> Hit {
    if rayhit.hit.geomID[lane] == sys::RTC_INVALID_GEOMETRY_ID {
        Hit::MISS
    } else {
        Hit {
            t: rayhit.ray.tfar[lane],
            prim: rayhit.hit.primID[lane],
            u: rayhit.hit.u[lane],
            v: rayhit.hit.v[lane],
        }
    }
}

/// Whether lane `lane` of a traced occlusion packet was blocked (Embree sets `tfar` to −∞).
#[inline]
pub(super) fn is_occluded(packet: &sys::RTCRay16, lane: usize) -> bool {
    packet.tfar[lane] == f32::NEG_INFINITY
}

fn flags(coherence: Coherence) -> sys::RTCRayQueryFlags {
    match coherence {
        Coherence::Coherent => sys::RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_COHERENT,
        Coherence::Incoherent => sys::RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_INCOHERENT,
    }
}

/// Arguments and context for a run of intersection packets.
pub(super) struct IntersectQuery {
    context: sys::RTCRayQueryContext,
    args: sys::RTCIntersectArguments,
}

impl IntersectQuery {
    pub(super) fn new(coherence: Coherence) -> Self {
        let mut context = sys::RTCRayQueryContext::default();
        sys::rtcInitRayQueryContext(&mut context);
        let mut args = sys::RTCIntersectArguments::default();
        sys::rtcInitIntersectArguments(&mut args);
        args.flags = flags(coherence);
        Self { context, args }
    }

    /// One `rtcIntersect16` call, with FTZ/DAZ set.
    pub(super) fn trace(
        &mut self,
        scene: sys::RTCScene,
        valid: &Valid16,
        rayhit: &mut sys::RTCRayHit16,
    ) {
        // The context pointer is set here, not in `new`, so that moving `self` cannot leave it
        // dangling.
        self.args.context = &mut self.context;
        let args: *mut sys::RTCIntersectArguments = &mut self.args;
        let (valid, rayhit): (*const i32, *mut sys::RTCRayHit16) = (valid.0.as_ptr(), rayhit);
        with_denormals_flushed(|| {
            // SAFETY: `scene` is committed and kept alive by the caller's borrow of the tracer;
            // `valid` and `rayhit` are 64-byte aligned, initialised and borrowed for the call;
            // `args` is initialised and points at this query's live context.
            unsafe { sys::rtcIntersect16(valid, scene, rayhit, args) };
        });
    }
}

/// Arguments and context for a run of occlusion packets.
pub(super) struct OccludedQuery {
    context: sys::RTCRayQueryContext,
    args: sys::RTCOccludedArguments,
}

impl OccludedQuery {
    pub(super) fn new(coherence: Coherence) -> Self {
        let mut context = sys::RTCRayQueryContext::default();
        sys::rtcInitRayQueryContext(&mut context);
        let mut args = sys::RTCOccludedArguments::default();
        sys::rtcInitOccludedArguments(&mut args);
        args.flags = flags(coherence);
        Self { context, args }
    }

    /// One `rtcOccluded16` call on `packet.ray`, with FTZ/DAZ set.
    ///
    /// The packet is a whole `RTCRayHit16` although only its ray is traced: on CPUs without
    /// AVX-512, Embree 4.3.3's `rtcOccluded16` runs each lane as a single ray and copies the
    /// lane in and out as a ray *and hit*, reading and writing up to 0x540 bytes from the
    /// packet's start where an `RTCRay16` has 0x300 (seen in its disassembly on an AMD EPYC
    /// with AVX2: a bare `RTCRay16` at the end of a heap block made `rtcOccluded16` fault in
    /// `tests/embree_layer.rs`). The hit part gives those accesses memory of their own.
    pub(super) fn trace(
        &mut self,
        scene: sys::RTCScene,
        valid: &Valid16,
        packet: &mut sys::RTCRayHit16,
    ) {
        self.args.context = &mut self.context;
        let args: *mut sys::RTCOccludedArguments = &mut self.args;
        let (valid, packet): (*const i32, *mut sys::RTCRay16) = (valid.0.as_ptr(), &mut packet.ray);
        with_denormals_flushed(|| {
            // SAFETY: as in `IntersectQuery::trace`, for an occlusion packet; `packet` points
            // at the ray of a whole `RTCRayHit16`, so the lane copies above stay inside it.
            unsafe { sys::rtcOccluded16(valid, scene, packet, args) };
        });
    }
}

/// Closest hits of `rays` into `hits` (same length).
pub(super) fn intersect(
    scene: sys::RTCScene,
    rays: &[Ray],
    hits: &mut [Hit],
    coherence: Coherence,
    tnear: Tnear,
) {
    let mut query = IntersectQuery::new(coherence);
    let mut valid = Valid16::default();
    let mut rayhit = sys::RTCRayHit16::default();
    for (rays, hits) in rays.chunks(CHUNK).zip(hits.chunks_mut(CHUNK)) {
        load_rays(&mut rayhit.ray, &mut valid, rays, tnear);
        reset_hits(&mut rayhit.hit);
        query.trace(scene, &valid, &mut rayhit);
        for (lane, hit) in hits.iter_mut().enumerate() {
            *hit = hit_of(&rayhit, lane);
        }
    }
}

/// Occlusion of `rays` into `occluded` (same length).
pub(super) fn occluded(
    scene: sys::RTCScene,
    rays: &[Ray],
    occluded: &mut [bool],
    coherence: Coherence,
    tnear: Tnear,
) {
    let mut query = OccludedQuery::new(coherence);
    let mut valid = Valid16::default();
    // A whole ray-and-hit packet: see `OccludedQuery::trace`.
    let mut packet = sys::RTCRayHit16::default();
    for (rays, occluded) in rays.chunks(CHUNK).zip(occluded.chunks_mut(CHUNK)) {
        load_rays(&mut packet.ray, &mut valid, rays, tnear);
        query.trace(scene, &valid, &mut packet);
        for (lane, o) in occluded.iter_mut().enumerate() {
            *o = is_occluded(&packet.ray, lane);
        }
    }
}
