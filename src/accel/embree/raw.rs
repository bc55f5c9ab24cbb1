//! Baselines for the tracer benchmark: the same rays as the layer traces, converted to Embree's
//! own structs once, then traced with bare Embree calls in chunks of the layer's size. The
//! difference to [`EmbreeTracer`]'s `Tracer` calls is the cost of our layer (conversion in and
//! out, per-call setup).
//!
//! Each call re-initialises only what Embree overwrites (`tfar`, and the hit's ids for closest
//! hits), so repeated calls trace the same rays. `tnear` goes to Embree unchanged: where
//! Embree's interval is closed at `tnear` (see `Tnear`), a hit exactly at `tnear` counts here but
//! not in the layer, an event of measure zero that leaves benchmark counts alike. The prepared arrays sit in a `RefCell` so the
//! calls take `&self`; a batch is meant for one benchmark thread (it is `Send`, not `Sync`).
#![allow(unsafe_code)]

use std::cell::RefCell;

use super::{Coherence, EmbreeTracer, Tnear, sys};
use crate::accel::Ray;

#[cfg(embree3)]
use super::stream as imp;

#[cfg(embree4)]
use super::packet as imp;

/// Occlusion (shadow) rays prepared for bare `rtcOccluded1M` (Embree 3) or `rtcOccluded16`
/// (Embree 4) calls.
pub struct RawShadowBatch {
    /// The rays' own `tfar`, restored before each call.
    tfar: Vec<f32>,
    #[cfg(embree3)]
    rays: RefCell<Vec<sys::RTCRay>>,
    #[cfg(embree4)]
    /// Whole ray-and-hit packets, of which only the rays are traced (see `OccludedQuery::trace`).
    packets: RefCell<Vec<(sys::RTCRayHit16, imp::Valid16)>>,
}

/// Closest-hit (primary) rays prepared for bare `rtcIntersect1M` (Embree 3) or `rtcIntersect16`
/// (Embree 4) calls.
pub struct RawPrimaryBatch {
    /// The rays' own `tfar`, restored before each call.
    tfar: Vec<f32>,
    #[cfg(embree3)]
    rayhits: RefCell<Vec<sys::RTCRayHit>>,
    #[cfg(embree4)]
    packets: RefCell<Vec<(sys::RTCRayHit16, imp::Valid16)>>,
}

impl RawShadowBatch {
    /// Convert `rays` to Embree's ray structs.
    pub fn new(rays: &[Ray]) -> Self {
        Self {
            tfar: rays.iter().map(|r| r.tfar).collect(),
            #[cfg(embree3)]
            rays: RefCell::new(
                rays.chunks(imp::CHUNK)
                    .flat_map(|c| {
                        c.iter()
                            .enumerate()
                            .map(|(i, r)| imp::rtc_ray(r, i as u32, Tnear::AsIs))
                    })
                    .collect(),
            ),
            #[cfg(embree4)]
            packets: RefCell::new(
                rays.chunks(imp::CHUNK)
                    .map(|c| {
                        let mut packet = (sys::RTCRayHit16::default(), imp::Valid16::default());
                        imp::load_rays(&mut packet.0.ray, &mut packet.1, c, Tnear::AsIs);
                        packet
                    })
                    .collect(),
            ),
        }
    }

    /// Number of rays.
    pub fn len(&self) -> usize {
        self.tfar.len()
    }

    /// Whether there are no rays.
    pub fn is_empty(&self) -> bool {
        self.tfar.is_empty()
    }

    /// Trace every ray for occlusion with bare Embree calls; returns how many are occluded.
    pub fn occluded_raw(&self, tracer: &EmbreeTracer) -> usize {
        let scene = tracer.scene.raw();
        let mut count = 0;
        #[cfg(embree3)]
        {
            let mut rays = self.rays.borrow_mut();
            let mut context = imp::context(Coherence::Incoherent);
            for (rays, tfar) in rays
                .chunks_mut(imp::CHUNK)
                .zip(self.tfar.chunks(imp::CHUNK))
            {
                for (ray, &t) in rays.iter_mut().zip(tfar) {
                    ray.tfar = t;
                }
                imp::occluded_1m(scene, &mut context, rays);
                count += rays.iter().filter(|r| imp::is_occluded(r)).count();
            }
        }
        #[cfg(embree4)]
        {
            let mut packets = self.packets.borrow_mut();
            let mut query = imp::OccludedQuery::new(Coherence::Incoherent);
            for ((packet, valid), tfar) in packets.iter_mut().zip(self.tfar.chunks(imp::CHUNK)) {
                packet.ray.tfar[..tfar.len()].copy_from_slice(tfar);
                query.trace(scene, valid, packet);
                count += (0..tfar.len())
                    .filter(|&l| imp::is_occluded(&packet.ray, l))
                    .count();
            }
        }
        count
    }
}

impl RawPrimaryBatch {
    /// Convert `rays` to Embree's ray/hit structs.
    pub fn new(rays: &[Ray]) -> Self {
        Self {
            tfar: rays.iter().map(|r| r.tfar).collect(),
            #[cfg(embree3)]
            rayhits: RefCell::new(
                rays.chunks(imp::CHUNK)
                    .flat_map(|c| {
                        c.iter().enumerate().map(|(i, r)| sys::RTCRayHit {
                            ray: imp::rtc_ray(r, i as u32, Tnear::AsIs),
                            hit: imp::empty_hit(),
                        })
                    })
                    .collect(),
            ),
            #[cfg(embree4)]
            packets: RefCell::new(
                rays.chunks(imp::CHUNK)
                    .map(|c| {
                        let mut packet = (sys::RTCRayHit16::default(), imp::Valid16::default());
                        imp::load_rays(&mut packet.0.ray, &mut packet.1, c, Tnear::AsIs);
                        packet
                    })
                    .collect(),
            ),
        }
    }

    /// Number of rays.
    pub fn len(&self) -> usize {
        self.tfar.len()
    }

    /// Whether there are no rays.
    pub fn is_empty(&self) -> bool {
        self.tfar.is_empty()
    }

    /// Trace every ray for its closest hit with bare Embree calls; returns how many hit.
    pub fn intersect_raw(&self, tracer: &EmbreeTracer) -> usize {
        let scene = tracer.scene.raw();
        let mut count = 0;
        #[cfg(embree3)]
        {
            let mut rayhits = self.rayhits.borrow_mut();
            let mut context = imp::context(Coherence::Incoherent);
            for (rayhits, tfar) in rayhits
                .chunks_mut(imp::CHUNK)
                .zip(self.tfar.chunks(imp::CHUNK))
            {
                for (rayhit, &t) in rayhits.iter_mut().zip(tfar) {
                    rayhit.ray.tfar = t;
                    rayhit.hit.geomID = sys::RTC_INVALID_GEOMETRY_ID;
                    rayhit.hit.instID.fill(sys::RTC_INVALID_GEOMETRY_ID);
                }
                imp::intersect_1m(scene, &mut context, rayhits);
                count += rayhits
                    .iter()
                    .filter(|rh| rh.hit.geomID != sys::RTC_INVALID_GEOMETRY_ID)
                    .count();
            }
        }
        #[cfg(embree4)]
        {
            let mut packets = self.packets.borrow_mut();
            let mut query = imp::IntersectQuery::new(Coherence::Incoherent);
            for ((rayhit, valid), tfar) in packets.iter_mut().zip(self.tfar.chunks(imp::CHUNK)) {
                rayhit.ray.tfar[..tfar.len()].copy_from_slice(tfar);
                imp::reset_hits(&mut rayhit.hit);
                query.trace(scene, valid, rayhit);
                count += (0..tfar.len())
                    .filter(|&l| rayhit.hit.geomID[l] != sys::RTC_INVALID_GEOMETRY_ID)
                    .count();
            }
        }
        count
    }
}
