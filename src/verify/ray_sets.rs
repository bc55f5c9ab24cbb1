//! The ray sets of a real render that the tracer benchmark times: **primary** rays (camera,
//! coherent), **bounce** rays (four cosine-distributed rays from every gather point, incoherent
//! closest hit) and **shadow** rays (each gather point to a few random VPLs it sees unshadowed,
//! occlusion).

use rayon::prelude::*;
use serde::Serialize;

use crate::accel::{Hit, Ray, Tracer};
use crate::camera::Camera;
use crate::gather::{self, GatherPoints};
use crate::offset::spawn_ray;
use crate::rng::{Domain, Rng};
use crate::scene::Scene;
use crate::shading::{self, Shading};
use crate::vpl;
use crate::warp::sample_cosine;

/// The kinds of rays benchmarked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RayKind {
    /// Camera rays, closest hit.
    Primary,
    /// Cosine bounces from gather points, closest hit.
    Bounce,
    /// Gather point to VPL, occlusion.
    Shadow,
}

impl RayKind {
    /// Every kind.
    pub const ALL: [RayKind; 3] = [RayKind::Primary, RayKind::Bounce, RayKind::Shadow];

    /// Name for tables.
    pub fn name(self) -> &'static str {
        match self {
            RayKind::Primary => "primary",
            RayKind::Bounce => "bounce",
            RayKind::Shadow => "shadow",
        }
    }
}

/// The three ray sets of a scene.
pub struct RaySets {
    /// Camera rays.
    pub primary: Vec<Ray>,
    /// Bounce rays.
    pub bounce: Vec<Ray>,
    /// Shadow rays.
    pub shadow: Vec<Ray>,
}

impl RaySets {
    /// The set of `kind`.
    pub fn get(&self, kind: RayKind) -> &[Ray] {
        match kind {
            RayKind::Primary => &self.primary,
            RayKind::Bounce => &self.bounce,
            RayKind::Shadow => &self.shadow,
        }
    }

    /// Build the sets from a render of `scene` traced with `tracer`: camera rays with enough
    /// samples per pixel for about 400k rays, four bounce rays from every gather point, and
    /// `shadow_per_point` shadow rays from every gather point, to VPLs drawn at random among
    /// those it sees unshadowed.
    pub fn new(scene: &Scene, tracer: &dyn Tracer, shadow_per_point: usize) -> Self {
        let camera = Camera::new(&scene.camera);
        let spp = 400_000usize.div_ceil(camera.pixel_count()).clamp(1, 1024) as u32;
        let primary: Vec<Ray> = gather::primary_rays(&camera, spp, scene.seed)
            .into_iter()
            .map(|(_, r)| r)
            .collect();
        let points: GatherPoints = gather::generate(scene, tracer, 1, scene.seed);
        let bounce: Vec<Ray> = points
            .points
            .par_iter()
            .enumerate()
            .flat_map_iter(|(i, gp)| {
                let mut rng = Rng::new(scene.seed, Domain::Row, i as u64);
                (0..4)
                    .map(|_| {
                        let dir = sample_cosine(gp.normal, rng.next_f32(), rng.next_f32());
                        spawn_ray(gp.position, gp.normal, dir, gp.offset)
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        let vpls = vpl::generate(scene, tracer, &scene.vpl, scene.seed).vpls;
        let shading = Shading::new(scene, tracer);
        let shadow: Vec<Ray> = points
            .points
            .par_iter()
            .enumerate()
            .flat_map_iter(|(i, gp)| {
                let mut rng = Rng::new(scene.seed, Domain::Method, i as u64);
                let m = &scene.materials[gp.material as usize];
                let mut rays = Vec::with_capacity(shadow_per_point);
                for _ in 0..shadow_per_point * 8 {
                    if rays.len() == shadow_per_point {
                        break;
                    }
                    let v = &vpls[rng.below(vpls.len() as u32) as usize];
                    if let Some((_, ray)) = shading::entry(gp, m, v, shading.d_min2) {
                        rays.push(ray);
                    }
                }
                rays
            })
            .collect();
        Self {
            primary,
            bounce,
            shadow,
        }
    }
}

/// Trace `rays` of `kind` once on the current rayon pool in batches of 256; returns the number
/// of hits (or occluded rays), so that the work cannot be optimised away.
pub fn trace(tracer: &dyn Tracer, kind: RayKind, rays: &[Ray]) -> usize {
    rays.par_chunks(256)
        .map(|chunk| match kind {
            RayKind::Shadow => {
                let mut o = [false; 256];
                tracer.occluded(chunk, &mut o[..chunk.len()]);
                o[..chunk.len()].iter().filter(|&&b| b).count()
            }
            _ => {
                let mut h = [Hit::MISS; 256];
                tracer.intersect(chunk, &mut h[..chunk.len()]);
                h[..chunk.len()].iter().filter(|h| h.is_hit()).count()
            }
        })
        .sum()
}
