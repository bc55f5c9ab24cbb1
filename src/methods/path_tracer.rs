//! Path tracing: a unidirectional path tracer with next-event estimation — what a user would
//! pick instead of many lights, and the unbiased truth the VPL methods approximate.
//!
//! Every gather point (a stratified camera sample with a box filter, `--spp` per pixel) starts
//! one path. At each vertex the path takes next-event estimation — a shadow ray to every point
//! and directional light, and one to a point on an area emitter chosen ∝ power (area ×
//! luminance of K_e), uniformly over its area — then continues by sampling the BRDF, with
//! Russian roulette on the sampled weight. A continuation that hits the front of an emitter
//! adds its emission, weighted against the emitter sample by multiple importance sampling
//! (power heuristic), so that glossy highlights of the lamp do not rest on area samples alone;
//! emission is never counted twice. Paths run as wavefronts of [`WAVEFRONT`] gather points: one
//! `occluded` and one `intersect` call per wavefront and bounce, wavefronts in parallel, every
//! random number from the stream `(seed, Row, gather point index)`, so the image is the same
//! at any thread count.
//!
//! Parameters: none beyond `--spp` (samples per pixel, its quality knob) and the scene's
//! `vpl.max_depth` (`--max-depth`), which sets the path length.
//!
//! ## What it computes: the brute-force integral without clamping
//!
//! Brute force with `max_depth = D` sums light paths of `k ≤ D` vertices `y₁ … y_k` (`y₁` on a
//! light), each connected to a gather point `x₁`: camera paths `eye → x₁ → y_k → … → y₂ → y₁`
//! with `k` reflections (at `x₁` and at `y_k … y₂`). Here next-event estimation at vertex `x_j`
//! (the gather point is `x₁`) makes the same paths with `k = j`, and so does a continuation from
//! `x_j` that hits an emitter (its MIS partner). So:
//!
//! - next-event estimation at `x₁ … x_D`, continuation rays from `x₁ … x_{D−1}` to find the next
//!   vertex, and from `x_D` only to find emitters (when the scene has area emitters);
//!   `D = 1` is direct light only;
//! - at the gather point the full BRDF (diffuse + normalised Phong, [`crate::shading::brdf`]),
//!   as [`unshadowed`] applies to every VPL, sampled as a mixture of the cosine and Phong lobes
//!   ∝ the luminance of `k_d` and `k_s`;
//! - at later vertices the diffuse part `k_d / π` only, cosine-sampled with weight `k_d` and
//!   Russian roulette on `max k_d`, reflecting on the side the path arrives from: exactly how
//!   light paths scatter and how indirect VPLs emit (`crate::vpl`). A later vertex with
//!   `k_d = 0` ends the path, as it ends a light path;
//! - no clamping (`d_min = 0`), which is the difference the VPL methods show in corners;
//! - emission seen by the camera is the film's (`GatherPoints::emitted`); the path tracer adds
//!   none at `x₁`.
//!
//! Every vertex is shaded as a gather point of its own: next-event estimation builds the light
//! sample as a VPL (as the VPL set makes them: [`vpl::emitter_vpl`], [`vpl::exact_lights`]) and
//! calls the one [`unshadowed`] and [`shadow_ray`]; hit points come from [`surface_point`] and
//! continuation rays from [`spawn_ray`].
//!
//! Deviations (from pbrt-v4's path integrator, there being no paper): the restrictions above,
//! which make it the limit of the VPL methods rather than of the full material model.

use std::f32::consts::{FRAC_1_PI, PI};
use std::time::Instant;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::accel::{Hit, Ray};
use crate::color::luminance;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::offset::{spawn_ray, surface_point};
use crate::rng::{Domain, Rng};
use crate::scene::{Material, Scene};
use crate::shading::{brdf, direction_to, mirror, shadow_ray, unshadowed};
use crate::stats::Phase;
use crate::vpl::{self, Vpl};
use crate::warp::{Discrete, sample_cosine};

/// The path tracer.
pub struct PathTracer;

/// Gather points per wavefront.
pub const WAVEFRONT: usize = 256;

/// The lights next-event estimation samples.
struct Lights {
    /// Point and directional lights as exact VPLs: one shadow ray each per vertex.
    exact: Vec<Vpl>,
    /// The choice of an emitter triangle (`Scene::emitters` order), ∝ its power.
    pick: Discrete,
}

impl Lights {
    fn new(scene: &Scene) -> Self {
        let power: Vec<f64> = scene
            .emitters
            .iter()
            .map(|&t| scene.area(t) as f64 * luminance(scene.material(t).ke) as f64)
            .collect();
        Self {
            exact: vpl::exact_lights(scene),
            pick: Discrete::new(&power),
        }
    }

    fn has_emitters(&self) -> bool {
        !self.pick.is_empty()
    }

    /// A point on an emitter as an emitter VPL, and its density per unit area.
    fn sample(&self, scene: &Scene, rng: &mut Rng) -> Option<(Vpl, f32)> {
        if !self.has_emitters() {
            return None;
        }
        let (u0, u1, u2) = (rng.next_f32(), rng.next_f32(), rng.next_f32());
        let i = self.pick.sample(u0);
        let t = scene.emitters[i];
        let v = vpl::emitter_vpl(scene, t, self.pick.pdf(i), u1, u2);
        Some((v, self.pick.pdf(i) / scene.area(t)))
    }

    /// The density per unit area with which [`Lights::sample`] picks a point on triangle `t`.
    fn area_pdf(&self, scene: &Scene, t: u32) -> f32 {
        match scene.emitters.binary_search(&t) {
            Ok(i) => self.pick.pdf(i) / scene.area(t),
            Err(_) => 0.0,
        }
    }
}

/// The power heuristic's weight of a strategy of density `a` against one of density `b`.
#[inline]
fn power_heuristic(a: f32, b: f32) -> f32 {
    if a > 0.0 {
        let r = b / a;
        1.0 / (1.0 + r * r)
    } else {
        0.0
    }
}

/// Probabilities of sampling the diffuse and the Phong lobe of `m` (∝ luminance).
#[inline]
fn lobe_probabilities(m: &Material) -> (f32, f32) {
    let d = luminance(m.kd);
    let s = if m.is_glossy() { luminance(m.ks) } else { 0.0 };
    if d + s > 0.0 {
        (d / (d + s), s / (d + s))
    } else {
        (0.0, 0.0)
    }
}

/// The mirror direction of `wo` about `n` (the axis of the Phong lobe), normalised.
#[inline]
fn reflect(n: Vec3, wo: Vec3) -> Vec3 {
    mirror(n, wo).normalize()
}

/// Density (per solid angle) with which [`sample_brdf`] picks `wi` at vertex `x`.
fn brdf_pdf(m: &Material, x: &GatherPoint, wi: Vec3) -> f32 {
    let cos = x.normal.dot(wi);
    if cos <= 0.0 {
        return 0.0;
    }
    let (pd, ps) = lobe_probabilities(m);
    let mut pdf = pd * cos * FRAC_1_PI;
    if ps > 0.0 {
        let c = reflect(x.normal, x.wo).dot(wi);
        if c > 0.0 {
            pdf += ps * (m.ns + 1.0) * 0.5 * FRAC_1_PI * c.powf(m.ns);
        }
    }
    pdf
}

/// A direction about `axis` with density `(n + 1) / 2π · cosⁿ α` (the Phong lobe).
fn sample_phong(axis: Vec3, ns: f32, u1: f32, u2: f32) -> Vec3 {
    let cos_a = u1.powf(1.0 / (ns + 1.0));
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = axis.any_orthonormal_pair();
    (t * (sin_a * phi.cos()) + b * (sin_a * phi.sin()) + axis * cos_a).normalize()
}

/// Sample the continuation at vertex `x` of material `m`: the direction, the weight
/// `f_r cos θ / pdf` and the pdf. `None` when the sample leaves no contribution.
fn sample_brdf(m: &Material, x: &GatherPoint, rng: &mut Rng) -> Option<(Vec3, Vec3, f32)> {
    let (u0, u1, u2) = (rng.next_f32(), rng.next_f32(), rng.next_f32());
    let (pd, ps) = lobe_probabilities(m);
    if pd + ps <= 0.0 {
        return None;
    }
    let n = x.normal;
    if ps == 0.0 {
        // Diffuse only: cosine-weighted, f_r cos θ / pdf = k_d (as light paths bounce).
        let wi = sample_cosine(n, u1, u2);
        return Some((wi, m.kd, n.dot(wi).max(0.0) * FRAC_1_PI));
    }
    let wi = if u0 < pd {
        sample_cosine(n, u1, u2)
    } else {
        sample_phong(reflect(n, x.wo), m.ns, u1, u2)
    };
    let cos = n.dot(wi);
    let pdf = brdf_pdf(m, x, wi);
    if cos <= 0.0 || pdf <= 0.0 {
        return None;
    }
    let weight = brdf(m, n, x.wo, wi) * (cos / pdf);
    weight.is_finite().then_some((wi, weight, pdf))
}

/// One camera path in flight.
struct PathState {
    rng: Rng,
    /// Throughput from the camera to the current vertex (1 at the gather point).
    beta: Vec3,
    /// The current vertex, shaded as a gather point of its own.
    vertex: GatherPoint,
    /// Solid-angle density of the direction that left `vertex` (MIS of emitter hits).
    pdf_dir: f32,
    /// Radiance gathered so far.
    radiance: DVec3,
    /// Next-event shadow rays traced.
    shadow_rays: u32,
    alive: bool,
}

/// What one wavefront returns.
#[derive(Default)]
struct Wavefront {
    radiance: Vec<Vec3>,
    shadow_rays: Vec<u32>,
    /// Per vertex index `j − 1`: paths that reached vertex `x_j`.
    vertices: Vec<u64>,
    /// Per vertex index `j − 1`: continuation rays that left `x_j`.
    bounce_rays: Vec<u64>,
    /// Continuations that hit the front of an emitter.
    emitter_hits: u64,
}

/// Scratch buffers of a wavefront.
#[derive(Default)]
struct Scratch {
    rays: Vec<Ray>,
    owners: Vec<usize>,
    values: Vec<Vec3>,
    occluded: Vec<bool>,
    hits: Vec<Hit>,
}

/// What the path tracer reports.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Report {
    /// The path length: next-event estimation at the gather point and up to `max_depth − 1`
    /// further vertices.
    pub max_depth: usize,
    /// Continuation rays traced.
    pub bounce_rays: u64,
    /// Of those, per gather point.
    pub bounce_rays_per_gather_point: f64,
    /// Paths reaching each vertex (the gather point first).
    pub paths_reaching_vertex: Vec<u64>,
    /// Continuation rays traced from each vertex.
    pub bounce_rays_from_vertex: Vec<u64>,
    /// Continuation rays that hit an emitter (MIS-weighted).
    pub emitter_hits: u64,
    /// Point and directional lights, one shadow ray each per vertex.
    pub exact_lights: usize,
    /// Emitter triangles sampled by power.
    pub emitter_triangles: usize,
}

impl Method for PathTracer {
    fn kind(&self) -> MethodKind {
        MethodKind::Path
    }

    fn needs_vpls(&self) -> bool {
        false
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        let start = Instant::now();
        let scene = ctx.scene;
        let lights = Lights::new(scene);
        // Vertices after the gather point scatter by their diffuse part only.
        let diffuse: Vec<Material> = scene
            .materials
            .iter()
            .map(|m| Material {
                ks: Vec3::ZERO,
                ..m.clone()
            })
            .collect();
        let max_depth = scene.vpl.max_depth as usize;
        let points = &ctx.gather.points;
        let bar = ctx.progress.bar(points.len() as u64, "path tracing");
        let waves: Vec<Wavefront> = points
            .par_chunks(WAVEFRONT)
            .enumerate()
            .map(|(w, chunk)| {
                let out = trace_wavefront(ctx, &lights, &diffuse, max_depth, w * WAVEFRONT, chunk);
                bar.inc(chunk.len() as u64);
                out
            })
            .collect();
        bar.finish_and_clear();

        let mut out = MethodOutput {
            radiance: Vec::with_capacity(points.len()),
            shadow_rays: Vec::with_capacity(points.len()),
            ..MethodOutput::default()
        };
        let (mut vertices, mut bounces, mut emitter_hits) =
            (vec![0u64; max_depth], vec![0u64; max_depth], 0u64);
        for w in waves {
            out.radiance.extend(w.radiance);
            out.shadow_rays.extend(w.shadow_rays);
            for j in 0..max_depth {
                vertices[j] += w.vertices[j];
                bounces[j] += w.bounce_rays[j];
            }
            emitter_hits += w.emitter_hits;
        }
        let bounce_rays: u64 = bounces.iter().sum();
        out.phases = vec![Phase::new("path tracing", start.elapsed().as_secs_f64())];
        out.diagnostics = Diagnostics::Path(Report {
            max_depth,
            bounce_rays,
            bounce_rays_per_gather_point: bounce_rays as f64 / points.len().max(1) as f64,
            paths_reaching_vertex: vertices,
            bounce_rays_from_vertex: bounces,
            emitter_hits,
            exact_lights: lights.exact.len(),
            emitter_triangles: scene.emitters.len(),
        });
        Ok(out)
    }
}

/// Trace the paths of the gather points `chunk` (the first has index `first`) to the end.
fn trace_wavefront(
    ctx: &Context,
    lights: &Lights,
    diffuse: &[Material],
    max_depth: usize,
    first: usize,
    chunk: &[GatherPoint],
) -> Wavefront {
    let scene = ctx.scene;
    let mut paths: Vec<PathState> = chunk
        .iter()
        .enumerate()
        .map(|(k, gp)| PathState {
            rng: Rng::new(ctx.seed, Domain::Row, (first + k) as u64),
            beta: Vec3::ONE,
            vertex: *gp,
            pdf_dir: 0.0,
            radiance: DVec3::ZERO,
            shadow_rays: 0,
            alive: true,
        })
        .collect();
    let mut out = Wavefront {
        vertices: vec![0; max_depth],
        bounce_rays: vec![0; max_depth],
        ..Wavefront::default()
    };
    let mut s = Scratch::default();
    for depth in 1..=max_depth {
        // The gather point reflects by the full BRDF, later vertices by the diffuse part.
        let materials = if depth == 1 {
            &scene.materials[..]
        } else {
            diffuse
        };
        out.vertices[depth - 1] = paths.iter().filter(|p| p.alive).count() as u64;
        if out.vertices[depth - 1] == 0 {
            break;
        }

        // Next-event estimation: every exact light, and one point on an emitter (MIS-weighted).
        s.rays.clear();
        s.owners.clear();
        s.values.clear();
        for (i, p) in paths.iter_mut().enumerate().filter(|(_, p)| p.alive) {
            let m = &materials[p.vertex.material as usize];
            for v in &lights.exact {
                let u = unshadowed(&p.vertex, m, v, 0.0);
                if u.max_element() > 0.0 {
                    s.rays.push(shadow_ray(&p.vertex, v));
                    s.owners.push(i);
                    s.values.push(p.beta * u);
                }
            }
            if let Some((v, area_pdf)) = lights.sample(scene, &mut p.rng) {
                let u = unshadowed(&p.vertex, m, &v, 0.0);
                if u.max_element() > 0.0 {
                    let (wi, d2) = direction_to(p.vertex.position, &v);
                    let cos_y = -v.normal.dot(wi);
                    let light_pdf = area_pdf * d2.unwrap_or(0.0) / cos_y;
                    let w = power_heuristic(light_pdf, brdf_pdf(m, &p.vertex, wi));
                    s.rays.push(shadow_ray(&p.vertex, &v));
                    s.owners.push(i);
                    s.values.push(p.beta * u * w);
                }
            }
        }
        if !s.rays.is_empty() {
            s.occluded.clear();
            s.occluded.resize(s.rays.len(), false);
            ctx.tracer.occluded(&s.rays, &mut s.occluded);
            for ((&i, value), &blocked) in s.owners.iter().zip(&s.values).zip(&s.occluded) {
                let p = &mut paths[i];
                p.shadow_rays += 1;
                if !blocked {
                    p.radiance += value.as_dvec3();
                }
            }
        }

        // Continue: sample the BRDF, Russian roulette on the weight. From the last vertex only
        // emitter hits count (the MIS partner of its next-event estimation).
        let last = depth == max_depth;
        if last && !lights.has_emitters() {
            break;
        }
        s.rays.clear();
        s.owners.clear();
        for (i, p) in paths.iter_mut().enumerate().filter(|(_, p)| p.alive) {
            let m = &materials[p.vertex.material as usize];
            let Some((wi, weight, pdf)) = sample_brdf(m, &p.vertex, &mut p.rng) else {
                p.alive = false;
                continue;
            };
            let q = weight.max_element().min(1.0);
            if q <= 0.0 || p.rng.next_f32() >= q {
                p.alive = false;
                continue;
            }
            p.beta *= weight / q;
            p.pdf_dir = pdf;
            let x = &p.vertex;
            s.rays.push(spawn_ray(x.position, x.normal, wi, x.offset));
            s.owners.push(i);
        }
        out.bounce_rays[depth - 1] = s.rays.len() as u64;
        if s.rays.is_empty() {
            break;
        }
        s.hits.clear();
        s.hits.resize(s.rays.len(), Hit::MISS);
        ctx.tracer.intersect(&s.rays, &mut s.hits);
        for ((&i, ray), hit) in s.owners.iter().zip(&s.rays).zip(&s.hits) {
            let p = &mut paths[i];
            if !hit.is_hit() {
                p.alive = false;
                continue;
            }
            let m = scene.material(hit.prim);
            let ng = scene.normal(hit.prim);
            let front = ng.dot(ray.dir) < 0.0;
            if front && m.is_emitter() {
                // Emission found by the BRDF sample, weighted against the emitter sample.
                let y = scene.point_at(hit.prim, hit.u, hit.v);
                let d2 = (y - p.vertex.position).length_squared();
                let light_pdf = lights.area_pdf(scene, hit.prim) * d2 / -ng.dot(ray.dir);
                let w = power_heuristic(p.pdf_dir, light_pdf);
                p.radiance += (p.beta * m.ke * w).as_dvec3();
                out.emitter_hits += 1;
            }
            if last || m.kd.max_element() <= 0.0 {
                p.alive = false;
                continue;
            }
            let sp = surface_point(&scene.triangle(hit.prim), hit.u, hit.v);
            p.vertex = GatherPoint {
                position: sp.position,
                normal: if front { ng } else { -ng },
                wo: -ray.dir,
                material: scene.material_of[hit.prim as usize],
                prim: hit.prim,
                offset: sp.offset,
                ..p.vertex
            };
        }
    }
    out.radiance = paths.iter().map(|p| p.radiance.as_vec3()).collect();
    out.shadow_rays = paths.iter().map(|p| p.shadow_rays).collect();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(n: Vec3, wo: Vec3) -> GatherPoint {
        GatherPoint {
            position: Vec3::ZERO,
            normal: n,
            wo,
            material: 0,
            prim: 0,
            pixel: 0,
            weight: 1.0,
            offset: 1e-4,
        }
    }

    /// The sampled weight f cos / pdf, averaged, is the directional albedo ∫ f cos dω; and the
    /// pdf `sample_brdf` reports is the one `brdf_pdf` gives (so MIS weights sum to one).
    #[test]
    fn brdf_sampling_is_unbiased_and_its_pdf_consistent() {
        let glossy = Material {
            name: "g".into(),
            kd: Vec3::splat(0.3),
            ks: Vec3::splat(0.6),
            ns: 40.0,
            ke: Vec3::ZERO,
        };
        let n = Vec3::Z;
        let wo = Vec3::new(0.3, 0.0, 1.0).normalize();
        let x = point(n, wo);
        let mut rng = Rng::new(0, Domain::Method, 0);
        let samples = 400_000;
        let mut sampled = 0.0f64;
        for _ in 0..samples {
            if let Some((wi, w, pdf)) = sample_brdf(&glossy, &x, &mut rng) {
                sampled += w.x as f64;
                let expected = brdf_pdf(&glossy, &x, wi);
                assert!(
                    (pdf - expected).abs() <= 1e-5 * expected,
                    "{pdf} {expected}"
                );
            }
        }
        // Reference: uniform hemisphere sampling (pdf 1 / 2π) of the same integrand.
        let mut uniform = 0.0f64;
        let mut rng = Rng::new(0, Domain::Method, 1);
        for _ in 0..4 * samples {
            let mut d = crate::warp::sample_sphere(rng.next_f32(), rng.next_f32());
            d.z = d.z.abs();
            uniform += (brdf(&glossy, n, wo, d).x * d.z * 2.0 * PI) as f64;
        }
        let (a, b) = (sampled / samples as f64, uniform / (4 * samples) as f64);
        assert!((a - b).abs() < 0.01 * b, "BRDF sampling {a} vs uniform {b}");
        // A diffuse material: the weight is k_d exactly.
        let d = Material::diffuse("d", Vec3::new(0.2, 0.5, 0.7));
        let (_, w, _) = sample_brdf(&d, &x, &mut rng).unwrap();
        assert_eq!(w, d.kd);
    }

    #[test]
    fn power_heuristic_weights_sum_to_one() {
        for (a, b) in [
            (1.0f32, 2.0f32),
            (0.3, 0.3),
            (1e-20, 5.0),
            (f32::INFINITY, 1.0),
        ] {
            let s = power_heuristic(a, b) + power_heuristic(b, a);
            assert!((s - 1.0).abs() < 1e-6, "{a} {b}: {s}");
        }
        assert_eq!(power_heuristic(0.0, 0.0), 0.0);
    }
}
