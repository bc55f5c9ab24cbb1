//! Virtual point lights by light tracing (Keller 1997; methods.md §1).
//!
//! A light path starts on a light chosen by power: on an emitter triangle (uniformly over it),
//! at a point light, or on a disc covering the scene for a directional light. Its first vertex
//! is an *emitter VPL* (direct light). The path then scatters with cosine-weighted bounces,
//! leaving an *indirect VPL* at every surface hit, with Russian roulette on the albedo, until it
//! has `max_depth` vertices. Glossy surfaces scatter by their diffuse part only [choice].
//!
//! Point and directional lights are VPLs already: each is one exact VPL of the set, at full
//! strength, and the paths that start on them carry their power to the indirect VPLs only.
//!
//! Paths are traced in index order in batches of independent wavefronts; path `k` draws from
//! the stream `(seed, LightPath, k)`, so the VPL set does not depend on the thread count.
//! VPLs are taken in path order until `count` are had (counting the exact lights); path VPLs'
//! intensities are divided by the number of paths started.

use std::f32::consts::PI;

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::{Hit, Ray, Tracer};
use crate::color::luminance;
use crate::offset::{point_offset, spawn_ray, surface_point};
use crate::rng::{Domain, Rng};
use crate::scene::{Scene, VplSettings};
use crate::warp::{Discrete, sample_cosine, sample_sphere};

/// How a VPL emits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VplKind {
    /// Cosine-weighted about `normal` (area emitters and diffuse surface bounces).
    Oriented,
    /// Isotropic (point lights).
    Omni,
    /// Parallel light arriving from direction `normal` (directional lights).
    Directional,
}

/// A virtual point light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vpl {
    /// Position (for a directional VPL, a point on the disc its path started from).
    pub position: Vec3,
    /// Oriented: the side it emits to. Directional: the unit direction *towards* the light.
    pub normal: Vec3,
    /// I_j: for oriented VPLs the intensity along the normal (W/sr), including the VPL's
    /// own BRDF; for directional ones the irradiance (W/m²).
    pub intensity: Vec3,
    /// How it emits.
    pub kind: VplKind,
    /// How far shadow rays end off its surface (for a point light, how far short of it they
    /// stop; 0 for a directional VPL): [`crate::offset::ray_offset`] of its triangle.
    pub offset: f32,
}

/// The VPLs of a scene and what it took to make them.
#[derive(Clone, Debug, Default)]
pub struct VplSet {
    /// The VPLs in path order.
    pub vpls: Vec<Vpl>,
    /// Light paths started (the normalisation).
    pub paths: usize,
    /// VPLs on lights (first path vertices).
    pub emitter_count: usize,
    /// VPLs at surface bounces.
    pub indirect_count: usize,
    /// Rays traced between path vertices.
    pub rays: u64,
    /// What fell short of the settings.
    pub warnings: Vec<String>,
}

#[derive(Clone, Copy, Debug)]
enum LightRef {
    Triangle(u32),
    Point(usize),
    Directional(usize),
}

/// Chooses a light with probability ∝ its power (luminance).
struct LightSampler {
    lights: Vec<LightRef>,
    /// The choice of a light of `lights`, ∝ its power.
    pick: Discrete,
    /// Centre and radius of the scene's bounding sphere (for directional lights).
    center: Vec3,
    radius: f32,
}

impl LightSampler {
    fn new(scene: &Scene) -> Self {
        let (center, radius) = bounding_sphere(scene);
        let mut lights = Vec::new();
        let mut power = Vec::new();
        for &t in &scene.emitters {
            lights.push(LightRef::Triangle(t));
            power.push(PI as f64 * scene.area(t) as f64 * luminance(scene.material(t).ke) as f64);
        }
        for (i, l) in scene.point_lights.iter().enumerate() {
            lights.push(LightRef::Point(i));
            power.push(4.0 * PI as f64 * luminance(l.intensity) as f64);
        }
        for (i, l) in scene.directional_lights.iter().enumerate() {
            lights.push(LightRef::Directional(i));
            power.push(PI as f64 * (radius * radius) as f64 * luminance(l.irradiance) as f64);
        }
        Self {
            lights,
            pick: Discrete::new(&power),
            center,
            radius,
        }
    }

    fn sample(&self, u: f32) -> (LightRef, f32) {
        let i = self.pick.sample(u);
        (self.lights[i], self.pick.pdf(i))
    }
}

/// One light path in flight.
struct Path {
    rng: Rng,
    beta: Vec3,
    ray: Ray,
    depth: u32,
    alive: bool,
    /// Whether `vpls[0]` is an emitter VPL (area lights; point and directional lights are
    /// exact VPLs of their own and start paths without one).
    emitter: bool,
    vpls: Vec<Vpl>,
}

/// Start a path: its emitter VPL and, if it continues, its first ray.
fn start_path(scene: &Scene, sampler: &LightSampler, settings: &VplSettings, rng: Rng) -> Path {
    let mut rng = rng;
    let (light, p_light) = sampler.sample(rng.next_f32());
    let (vpl, beta, ray) = match light {
        LightRef::Triangle(t) => {
            let (u1, u2) = (rng.next_f32(), rng.next_f32());
            let vpl = emitter_vpl(scene, t, p_light, u1, u2);
            let n = vpl.normal;
            let dir = sample_cosine(n, rng.next_f32(), rng.next_f32());
            // β = L_e cos θ / (p_light p_A pdf_ω) with pdf_ω = cos θ / π.
            (
                Some(vpl),
                vpl.intensity * PI,
                spawn_ray(vpl.position, n, dir, vpl.offset),
            )
        }
        LightRef::Point(i) => {
            // The light itself is one exact VPL of the set; the path only carries its power.
            let l = &scene.point_lights[i];
            let dir = sample_sphere(rng.next_f32(), rng.next_f32());
            let beta = l.intensity * (4.0 * PI / p_light);
            (None, beta, Ray::new(l.position, dir, 0.0, f32::INFINITY))
        }
        LightRef::Directional(i) => {
            let l = &scene.directional_lights[i];
            let d = l.direction;
            let (t, b) = d.any_orthonormal_pair();
            let r = sampler.radius * rng.next_f32().sqrt();
            let phi = 2.0 * PI * rng.next_f32();
            let origin =
                sampler.center - d * sampler.radius + t * (r * phi.cos()) + b * (r * phi.sin());
            let disc = PI * sampler.radius * sampler.radius;
            let beta = l.irradiance * (disc / p_light);
            (None, beta, Ray::new(origin, d, 0.0, f32::INFINITY))
        }
    };
    Path {
        rng,
        beta,
        ray,
        depth: 1,
        alive: settings.max_depth > 1,
        emitter: vpl.is_some(),
        vpls: vpl.into_iter().collect(),
    }
}

/// Trace a wavefront of paths to the end.
fn trace_paths(
    scene: &Scene,
    tracer: &dyn Tracer,
    settings: &VplSettings,
    paths: &mut [Path],
) -> u64 {
    let mut rays = Vec::with_capacity(paths.len());
    let mut hits = Vec::with_capacity(paths.len());
    let mut active: Vec<usize> = (0..paths.len()).filter(|&i| paths[i].alive).collect();
    let mut traced = 0u64;
    while !active.is_empty() {
        rays.clear();
        rays.extend(active.iter().map(|&i| paths[i].ray));
        hits.clear();
        hits.resize(rays.len(), Hit::MISS);
        tracer.intersect(&rays, &mut hits);
        traced += rays.len() as u64;
        for (&i, hit) in active.iter().zip(&hits) {
            let path = &mut paths[i];
            if !hit.is_hit() {
                path.alive = false;
                continue;
            }
            let m = scene.material(hit.prim);
            let kd = m.kd;
            let q = kd.max_element().min(1.0);
            if q <= 0.0 {
                path.alive = false;
                continue;
            }
            let p = surface_point(&scene.triangle(hit.prim), hit.u, hit.v);
            let ng = scene.normal(hit.prim);
            let n = if ng.dot(path.ray.dir) < 0.0 { ng } else { -ng };
            path.vpls.push(Vpl {
                position: p.position,
                normal: n,
                intensity: path.beta * kd * (1.0 / PI),
                kind: VplKind::Oriented,
                offset: p.offset,
            });
            path.depth += 1;
            // Russian roulette on the albedo, then a cosine-weighted bounce (β *= k_d / q).
            // A path never needs more VPLs than the whole set (albedo 1 keeps q at 1).
            let full = path.vpls.len() >= settings.count;
            if full || path.depth >= settings.max_depth || path.rng.next_f32() >= q {
                path.alive = false;
                continue;
            }
            path.beta *= kd / q;
            let dir = sample_cosine(n, path.rng.next_f32(), path.rng.next_f32());
            path.ray = spawn_ray(p.position, n, dir, p.offset);
        }
        active.retain(|&i| paths[i].alive);
    }
    traced
}

/// Centre and radius of the sphere around the scene that directional lights' paths start from.
fn bounding_sphere(scene: &Scene) -> (Vec3, f32) {
    (
        scene.bounds.center(),
        scene.half_diagonal().max(1e-6) * 1.01,
    )
}

/// The emitter VPL of emitter triangle `t` at the uniform sample `(u1, u2)` of its area, for a
/// triangle chosen with probability `p_light`: oriented along the triangle's normal, with
/// intensity `K_e · A / p_light` (so that its `U_ij` estimates the triangle's direct light).
pub fn emitter_vpl(scene: &Scene, t: u32, p_light: f32, u1: f32, u2: f32) -> Vpl {
    let su = u1.sqrt();
    let p = surface_point(&scene.triangle(t), su * (1.0 - u2), su * u2);
    Vpl {
        position: p.position,
        normal: scene.normal(t),
        intensity: scene.material(t).ke * (scene.area(t) / p_light),
        kind: VplKind::Oriented,
        offset: p.offset,
    }
}

/// The scene's point and directional lights as exact VPLs, one each at full strength, point
/// lights first: the first VPLs of every VPL set.
pub fn exact_lights(scene: &Scene) -> Vec<Vpl> {
    let (center, radius) = bounding_sphere(scene);
    let points = scene.point_lights.iter().map(|l| Vpl {
        position: l.position,
        normal: Vec3::Z,
        intensity: l.intensity,
        kind: VplKind::Omni,
        offset: point_offset(l.position),
    });
    let directional = scene.directional_lights.iter().map(|l| Vpl {
        position: center - l.direction * radius,
        normal: -l.direction,
        intensity: l.irradiance,
        kind: VplKind::Directional,
        offset: 0.0,
    });
    points.chain(directional).collect()
}

/// The diagonal of the box around the VPLs that have a position (all but directional ones);
/// the light tree's length scale. 1 when there are none.
pub fn extent(vpls: &[Vpl]) -> f32 {
    let mut b = crate::scene::Bounds::EMPTY;
    for v in vpls.iter().filter(|v| v.kind != VplKind::Directional) {
        b.grow(v.position);
    }
    let d = b.diagonal().length();
    if d > 0.0 { d } else { 1.0 }
}

/// Generate the scene's VPLs with `settings`, seeded by `seed`.
pub fn generate(scene: &Scene, tracer: &dyn Tracer, settings: &VplSettings, seed: u64) -> VplSet {
    generate_with_progress(scene, tracer, settings, seed, &|_| {})
}

/// [`generate`], calling `progress` with the number of VPLs made so far after each batch.
pub fn generate_with_progress(
    scene: &Scene,
    tracer: &dyn Tracer,
    settings: &VplSettings,
    seed: u64,
    progress: &(dyn Fn(usize) + Sync),
) -> VplSet {
    const WAVEFRONT: usize = 256;
    let sampler = LightSampler::new(scene);
    let mut set = VplSet {
        vpls: exact_lights(scene),
        ..VplSet::default()
    };
    set.emitter_count = set.vpls.len();
    // Direct light only, and no area lights to sample: the exact lights are all there is.
    let wanted = if settings.max_depth == 1 && scene.emitters.is_empty() {
        0
    } else {
        settings.count.saturating_sub(set.vpls.len())
    };
    // Paths from point or directional lights may leave no VPL (light into the void): give up
    // after this many.
    let max_paths = 64 * wanted as u64 + 65_536;
    let mut next_path = 0u64;
    let mut collected: Vec<(bool, Vec<Vpl>)> = Vec::new();
    let mut total = 0usize;
    while total < wanted && next_path < max_paths {
        // Enough paths for the VPLs still missing, if each leaves one.
        let batch = (wanted - total).clamp(WAVEFRONT, 64 * WAVEFRONT) as u64;
        let first = next_path;
        let results: Vec<(Vec<Path>, u64)> = (0..batch.div_ceil(WAVEFRONT as u64))
            .into_par_iter()
            .map(|w| {
                let start = first + w * WAVEFRONT as u64;
                let end = (start + WAVEFRONT as u64).min(first + batch);
                let mut paths: Vec<Path> = (start..end)
                    .map(|k| {
                        start_path(
                            scene,
                            &sampler,
                            settings,
                            Rng::new(seed, Domain::LightPath, k),
                        )
                    })
                    .collect();
                let rays = trace_paths(scene, tracer, settings, &mut paths);
                (paths, rays)
            })
            .collect();
        next_path += batch;
        for (paths, rays) in results {
            set.rays += rays;
            for path in paths {
                if total >= wanted {
                    break;
                }
                // Every started path counts in the normalisation, VPLs or not.
                set.paths += 1;
                total += path.vpls.len();
                collected.push((path.emitter, path.vpls));
            }
        }
        progress(set.vpls.len() + total.min(wanted));
    }
    if total < wanted {
        set.warnings.push(format!(
            "only {} of the {} VPLs asked for: {} light paths left almost nothing in the scene",
            set.vpls.len() + total,
            settings.count,
            set.paths
        ));
    }
    let scale = 1.0 / set.paths.max(1) as f32;
    for (emitter, vpls) in collected {
        for (k, mut v) in vpls.into_iter().enumerate() {
            if set.vpls.len() == settings.count.max(set.emitter_count) {
                break;
            }
            v.intensity *= scale;
            if emitter && k == 0 {
                set.emitter_count += 1;
            } else {
                set.indirect_count += 1;
            }
            set.vpls.push(v);
        }
    }
    set
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::bvh::BvhTracer;
    use crate::scene::{CameraSettings, Material, Mesh, SceneBuilder};

    /// A unit square emitter at z = 1 facing down over a 10 × 10 diffuse floor at z = 0.
    fn lamp_over_floor(kd: f32) -> Scene {
        let positions = vec![
            Vec3::new(-5.0, -5.0, 0.0),
            Vec3::new(5.0, -5.0, 0.0),
            Vec3::new(5.0, 5.0, 0.0),
            Vec3::new(-5.0, 5.0, 0.0),
            Vec3::new(-0.5, -0.5, 1.0),
            Vec3::new(-0.5, 0.5, 1.0),
            Vec3::new(0.5, 0.5, 1.0),
            Vec3::new(0.5, -0.5, 1.0),
        ];
        let triangles = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let mut light = Material::diffuse("light", Vec3::ZERO);
        light.ke = Vec3::splat(2.0);
        SceneBuilder::new(
            "lamp",
            CameraSettings {
                position: Vec3::new(0.0, -8.0, 4.0),
                target: Vec3::ZERO,
                up: Vec3::Z,
                fov_y_deg: 50.0,
                width: 8,
                height: 8,
                emission_spp: 1,
            },
        )
        .mesh(Mesh {
            source: "lamp".into(),
            positions,
            triangles,
            material_of: vec![0, 0, 1, 1],
            materials: vec![Material::diffuse("floor", Vec3::splat(kd)), light],
        })
        .vpl(VplSettings {
            count: 20_000,
            max_depth: 3,
            clamp_distance: None,
        })
        .build()
        .unwrap()
    }

    #[test]
    fn emitter_vpls_carry_the_lights_power() {
        let s = lamp_over_floor(0.5);
        let t = BvhTracer::new(&s).unwrap();
        let set = generate(&s, &t, &s.vpl, 1);
        assert_eq!(set.vpls.len(), 20_000);
        assert_eq!(set.emitter_count + set.indirect_count, set.vpls.len());
        // Emitted power of a Lambertian emitter: π · L_e · A = 2π. Each oriented emitter VPL of
        // intensity I emits π · I, so Σ π I over emitter VPLs estimates it (exactly, here: one
        // light, uniform L_e).
        let power: f32 = set
            .vpls
            .iter()
            .filter(|v| v.normal == -Vec3::Z && (v.position.z - 1.0).abs() < 1e-6)
            .map(|v| PI * v.intensity.x)
            .sum();
        // The last path may be cut short, but its emitter VPL is in, so every path counts.
        let expected = 2.0 * PI * set.emitter_count as f32 / set.paths as f32;
        assert!(
            (power - expected).abs() < 1e-3 * expected,
            "{power} vs {expected}"
        );
        // Every path leaves the lamp downwards and lands on the floor unless it escapes past
        // its edge: a cosine lobe at height 1 over a disc of radius 5 lands with probability
        // sin² θ_max = 25/26 ≈ 0.96 (the square floor catches a little more). Bounces off the
        // floor escape upwards or hit the black back of the lamp, so they add no VPL.
        let ratio = set.indirect_count as f32 / set.emitter_count as f32;
        assert!(ratio > 0.955 && ratio < 0.985, "{ratio}");
    }

    #[test]
    fn deterministic_across_thread_counts() {
        let s = lamp_over_floor(0.7);
        let t = BvhTracer::new(&s).unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let a = one.install(|| generate(&s, &t, &s.vpl, 5));
        let b = two.install(|| generate(&s, &t, &s.vpl, 5));
        assert_eq!(a.vpls, b.vpls);
        assert_eq!(a.paths, b.paths);
        let c = generate(&s, &t, &s.vpl, 6);
        assert_ne!(a.vpls, c.vpls);
    }

    #[test]
    fn point_lights_are_one_exact_vpl_each() {
        let mut s = lamp_over_floor(0.5);
        s.point_lights.push(crate::scene::PointLight {
            position: Vec3::new(1.0, 1.0, 2.0),
            intensity: Vec3::new(3.0, 2.0, 1.0),
        });
        let t = BvhTracer::new(&s).unwrap();
        let set = generate(&s, &t, &s.vpl, 3);
        let omni: Vec<&Vpl> = set
            .vpls
            .iter()
            .filter(|v| v.kind == VplKind::Omni)
            .collect();
        assert_eq!(omni.len(), 1);
        assert_eq!(omni[0].intensity, Vec3::new(3.0, 2.0, 1.0));
        assert_eq!(omni[0].position, Vec3::new(1.0, 1.0, 2.0));
        assert_eq!(set.vpls.len(), s.vpl.count);
        // Its light paths still leave indirect VPLs on the floor: some paths start at the point
        // light (power 4π · 2.14 against the lamp's π · 2 · 1), so there are more paths than
        // emitter VPLs of the lamp.
        let lamp = set.emitter_count - 1;
        assert!(
            set.paths as f32 > 1.5 * lamp as f32,
            "{} paths, {lamp} lamp VPLs",
            set.paths
        );
        // Only the point light, direct light only: no paths at all.
        let mut only = s.clone();
        only.emitters.clear();
        let direct = VplSettings {
            count: 100,
            max_depth: 1,
            clamp_distance: None,
        };
        let set = generate(&only, &t, &direct, 3);
        assert_eq!((set.vpls.len(), set.paths, set.rays), (1, 0, 0));
        assert!(set.warnings.is_empty());
    }

    #[test]
    fn direct_only_makes_only_emitter_vpls() {
        let s = lamp_over_floor(0.7);
        let t = BvhTracer::new(&s).unwrap();
        let settings = VplSettings {
            count: 1000,
            max_depth: 1,
            clamp_distance: None,
        };
        let set = generate(&s, &t, &settings, 1);
        assert_eq!(set.indirect_count, 0);
        assert_eq!(set.paths, 1000);
        assert_eq!(set.rays, 0);
    }
}
