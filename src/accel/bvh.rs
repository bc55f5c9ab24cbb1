//! The pure-Rust back end: obvhs's compressed wide BVH (CWBVH, Ylitie et al. 2017) with our own
//! ray–triangle test.
//!
//! obvhs builds the tree and traverses it; the primitive test is ours, so that it returns the
//! barycentrics Embree returns and honours the same interval `(tnear, tfar]`. Three details of
//! obvhs that matter here:
//! - occlusion is `ray_traverse_miss` (stops at the first hit); `ray_traverse_anyhit` visits
//!   every hit and is not an occlusion query;
//! - the traversal gives primitive ids in BVH order; `primitive_indices` maps them back, and we
//!   keep a copy of the triangles in BVH order so the test reads memory in traversal order;
//! - its interval is inclusive at both ends and a returned `t` counts when `t < tmax`: we pass
//!   `tmax = next_up(tfar)` and reject `t ≤ tnear` in the primitive test;
//! - its box test ignores everything closer than a fixed 1e-4 (in scene units along a unit
//!   direction): we scale the scene by a power of two (exact) so that this blind zone is a
//!   hundredth of the ray offset, and scale `t` back;
//! - its box test orders slabs by the sign bit of the direction but inverts −0 like +0, so a
//!   ray with a −0 component misses every box: we add +0, which turns −0 into +0.

use std::time::Duration;

use glam::Vec3A;
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::{Ray as ObRay, RayHit};
use obvhs::triangle::Triangle;

use super::{Backend, Hit, Ray, Tracer};
use crate::error::{Error, Result};
use crate::offset::ray_offset;
use crate::scene::Scene;

/// obvhs's named build presets, fastest build first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BvhPreset {
    /// `BvhBuildParams::fast_build`.
    Fast,
    /// `BvhBuildParams::medium_build`: obvhs's "about Embree's build time, faster traversal".
    #[default]
    Medium,
    /// `BvhBuildParams::slow_build` (with spatial pre-splits).
    Slow,
}

impl BvhPreset {
    fn params(self) -> BvhBuildParams {
        match self {
            BvhPreset::Fast => BvhBuildParams::fast_build(),
            BvhPreset::Medium => BvhBuildParams::medium_build(),
            BvhPreset::Slow => BvhBuildParams::slow_build(),
        }
    }
}

/// A triangle prepared for the Möller–Trumbore test: a vertex and the two edges from it.
#[derive(Clone, Copy, Debug)]
struct PreparedTriangle {
    v0: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
}

impl PreparedTriangle {
    /// Möller–Trumbore, single precision, both sides, edges inclusive.
    /// Returns `(t, u, v)` of a hit in `(tnear, tfar]`.
    #[inline(always)]
    fn intersect(&self, o: Vec3A, d: Vec3A, tnear: f32, tfar: f32) -> Option<(f32, f32, f32)> {
        let p = d.cross(self.e2);
        let det = self.e1.dot(p);
        if det == 0.0 {
            return None;
        }
        let inv_det = 1.0 / det;
        let s = o - self.v0;
        let u = s.dot(p) * inv_det;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(self.e1);
        let v = d.dot(q) * inv_det;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let t = self.e2.dot(q) * inv_det;
        (t > tnear && t <= tfar).then_some((t, u, v))
    }
}

/// The obvhs tracer.
pub struct BvhTracer {
    bvh: CwBvh,
    /// Triangles in BVH order: `triangles[i]` is scene triangle `bvh.primitive_indices[i]`.
    triangles: Vec<PreparedTriangle>,
    preset: BvhPreset,
    /// The power of two the scene (and each ray's origin and interval) is scaled by.
    scale: f32,
}

impl BvhTracer {
    /// Build with the default preset ([`BvhPreset::Medium`]).
    pub fn new(scene: &Scene) -> Result<Self> {
        Self::with_preset(scene, BvhPreset::default())
    }

    /// Build with a named obvhs preset.
    pub fn with_preset(scene: &Scene, preset: BvhPreset) -> Result<Self> {
        if scene.triangles.is_empty() {
            return Err(Error::Param("cannot build a BVH over no triangles".into()));
        }
        // obvhs skips boxes nearer than 1e-4: make that a hundredth of the smallest ray offset,
        // short of overflowing the largest coordinate.
        let (smallest, largest) = (0..scene.triangles.len() as u32)
            .map(|i| scene.triangle(i))
            .fold((f32::INFINITY, 0.0f32), |(s, l), v| {
                (
                    s.min(ray_offset(&v)),
                    l.max(v[0].abs().max(v[1].abs()).max(v[2].abs()).max_element()),
                )
            });
        let ceiling = (1e30 / largest.max(1e-30)).log2().floor().exp2();
        let scale = (1e-2 / smallest)
            .max(1.0)
            .log2()
            .ceil()
            .exp2()
            .min(ceiling.max(1.0));
        let tris: Vec<Triangle> = (0..scene.triangles.len() as u32)
            .map(|i| {
                let [a, b, c] = scene.triangle(i).map(|v| v * scale);
                Triangle {
                    v0: a.into(),
                    v1: b.into(),
                    v2: c.into(),
                }
            })
            .collect();
        let bvh = build_cwbvh_from_tris(&tris, preset.params(), &mut Duration::default());
        let triangles = bvh
            .primitive_indices
            .iter()
            .map(|&i| {
                let t = &tris[i as usize];
                PreparedTriangle {
                    v0: t.v0,
                    e1: t.v1 - t.v0,
                    e2: t.v2 - t.v0,
                }
            })
            .collect();
        Ok(Self {
            bvh,
            triangles,
            preset,
            scale,
        })
    }

    /// The preset the tree was built with.
    pub fn preset(&self) -> BvhPreset {
        self.preset
    }

    /// The ray in the scaled scene: origin, direction (without −0), `tnear`, `tfar`.
    #[inline]
    fn scaled(&self, ray: &Ray) -> (Vec3A, Vec3A, f32, f32) {
        let o = Vec3A::from(ray.origin) * self.scale;
        let d = Vec3A::from(ray.dir) + Vec3A::ZERO;
        (o, d, ray.tnear * self.scale, ray.tfar * self.scale)
    }

    /// obvhs's ray over `[tnear, next_up(tfar)]`, so that its `t < tmax` means our `t ≤ tfar`.
    #[inline]
    fn ob_ray(o: Vec3A, d: Vec3A, tnear: f32, tfar: f32) -> ObRay {
        let tmax = if tfar.is_finite() {
            tfar.next_up()
        } else {
            tfar
        };
        ObRay::new(o, d, tnear.max(0.0), tmax)
    }

    /// Closest hit of one ray.
    pub fn intersect_one(&self, ray: &Ray) -> Hit {
        let (o, d, tnear, tfar) = self.scaled(ray);
        let mut best = Hit::MISS;
        let mut record = RayHit::none();
        self.bvh
            .ray_traverse(Self::ob_ray(o, d, tnear, tfar), &mut record, |r, id| {
                // `r.tmax` shrinks to the closest hit so far; a t below it is the new closest.
                match self.triangles[id].intersect(o, d, tnear, tfar.min(r.tmax)) {
                    Some((t, u, v)) if t < r.tmax => {
                        best = Hit {
                            t: t / self.scale,
                            prim: self.bvh.primitive_indices[id],
                            u,
                            v,
                        };
                        t
                    }
                    _ => f32::INFINITY,
                }
            });
        best
    }

    /// Whether anything lies in the ray's interval.
    pub fn occluded_one(&self, ray: &Ray) -> bool {
        let (o, d, tnear, tfar) = self.scaled(ray);
        !self
            .bvh
            .ray_traverse_miss(Self::ob_ray(o, d, tnear, tfar), |_, id| {
                match self.triangles[id].intersect(o, d, tnear, tfar) {
                    Some((t, _, _)) => t,
                    None => f32::INFINITY,
                }
            })
    }
}

impl Tracer for BvhTracer {
    fn backend(&self) -> Backend {
        Backend::Bvh
    }

    fn intersect(&self, rays: &[Ray], hits: &mut [Hit]) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        for (ray, hit) in rays.iter().zip(hits) {
            *hit = self.intersect_one(ray);
        }
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        for (ray, o) in rays.iter().zip(occluded) {
            *o = self.occluded_one(ray);
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::scene::{CameraSettings, Material, Mesh, PointLight, SceneBuilder};

    /// Two unit squares facing +z at z = 0 and z = 1, each of two triangles.
    fn two_planes() -> Scene {
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for z in [0.0, 1.0] {
            let b = positions.len() as u32;
            positions.extend([
                Vec3::new(0.0, 0.0, z),
                Vec3::new(1.0, 0.0, z),
                Vec3::new(1.0, 1.0, z),
                Vec3::new(0.0, 1.0, z),
            ]);
            triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
        }
        let camera = CameraSettings {
            position: Vec3::new(0.5, 0.5, 5.0),
            target: Vec3::new(0.5, 0.5, 0.0),
            up: Vec3::Y,
            fov_y_deg: 30.0,
            width: 4,
            height: 4,
            emission_spp: 1,
        };
        SceneBuilder::new("two-planes", camera)
            .mesh(Mesh {
                source: "two-planes".into(),
                material_of: vec![0; triangles.len()],
                positions,
                triangles,
                materials: vec![Material::default_diffuse()],
            })
            .point_light(PointLight {
                position: Vec3::new(0.5, 0.5, 2.0),
                intensity: Vec3::ONE,
            })
            .build()
            .unwrap()
    }

    #[test]
    fn closest_hit_and_barycentrics() {
        let s = two_planes();
        let t = BvhTracer::new(&s).unwrap();
        let ray = Ray::new(
            Vec3::new(0.75, 0.25, 3.0),
            Vec3::new(0.0, 0.0, -1.0),
            0.0,
            f32::INFINITY,
        );
        let h = t.intersect_one(&ray);
        assert_eq!(h.prim, 2, "upper plane's first triangle");
        assert!((h.t - 2.0).abs() < 1e-6);
        // p = v0 + u (v1 − v0) + v (v2 − v0) with v0 = (0,0), v1 = (1,0), v2 = (1,1).
        assert!(
            (h.u - 0.5).abs() < 1e-6 && (h.v - 0.25).abs() < 1e-6,
            "{h:?}"
        );
        let p = ray.at(h.t);
        assert!((p - Vec3::new(0.75, 0.25, 1.0)).length() < 1e-6);
    }

    #[test]
    fn negative_zero_directions_hit() {
        // Straight up through both planes from below, with −0 in x and y: obvhs alone loses
        // such rays (its slab test reads the sign bit, its inverse does not).
        let s = two_planes();
        let t = BvhTracer::new(&s).unwrap();
        let up = Ray::new(
            Vec3::new(0.3, 0.6, -1.0),
            Vec3::new(-0.0, -0.0, 1.0),
            0.0,
            10.0,
        );
        assert!(t.occluded_one(&up));
        let h = t.intersect_one(&up);
        assert!(h.is_hit() && (h.t - 1.0).abs() < 1e-6, "{h:?}");
    }

    #[test]
    fn tiny_scenes_are_not_lost_in_the_blind_zone() {
        // obvhs ignores boxes closer than 1e-4; a scene 1e-5 across must still be hit.
        let mut s = two_planes();
        for p in &mut s.positions {
            *p *= 1e-5;
        }
        s.bounds.min *= 1e-5;
        s.bounds.max *= 1e-5;
        let t = BvhTracer::new(&s).unwrap();
        let down = Vec3::new(0.0, 0.0, -1.0);
        let r = Ray::new(Vec3::new(0.3e-5, 0.6e-5, 1.5e-5), down, 0.0, 1.0);
        let h = t.intersect_one(&r);
        assert!(h.is_hit() && (h.t - 0.5e-5).abs() < 1e-11, "{h:?}");
        assert!(t.occluded_one(&r));
    }

    #[test]
    fn every_preset_agrees() {
        let s = two_planes();
        let rays: Vec<Ray> = (0..400)
            .map(|i| {
                let x = (i % 20) as f32 / 19.0 * 1.2 - 0.1;
                let y = (i / 20) as f32 / 19.0 * 1.2 - 0.1;
                Ray::new(
                    Vec3::new(x, y, 3.0),
                    Vec3::new(0.01, -0.02, -1.0),
                    0.0,
                    f32::INFINITY,
                )
            })
            .collect();
        let mut reference = vec![Hit::MISS; rays.len()];
        BvhTracer::with_preset(&s, BvhPreset::Fast)
            .unwrap()
            .intersect(&rays, &mut reference);
        let hits = reference.iter().filter(|h| h.is_hit()).count();
        assert!(hits > 200 && hits < 400, "{hits}");
        for preset in [BvhPreset::Medium, BvhPreset::Slow] {
            let mut h = vec![Hit::MISS; rays.len()];
            BvhTracer::with_preset(&s, preset)
                .unwrap()
                .intersect(&rays, &mut h);
            assert_eq!(h, reference, "{preset:?}");
        }
    }
}
