//! Gather points: where primary rays first hit the scene — the rows of the lighting matrix.
//!
//! One gather point per pixel sample; `spp = 1` samples the pixel centre, larger `spp`
//! stratifies the pixel (a jittered grid when `spp` is a square, N-rooks otherwise). Hits on the
//! front of an emitter add its radiance to the pixel's emitted light; misses leave the pixel
//! black. Normals face the viewer, since every surface reflects on both sides.
//!
//! Where the scene's `camera.emission_spp` is more than `spp`, the emitted light seen directly
//! has samples of its own instead: that many per pixel, stratified the same way, on their own
//! streams, in the pixels under the screen-space box of a front-facing emitter triangle (the
//! others cannot see one). The pixel's emitted and reflected light are then two unbiased
//! estimates of two integrals over the pixel, and a small bright emitter's edges stop aliasing
//! at the gather points' rate.

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::{Hit, Ray, Tracer};
use crate::camera::Camera;
use crate::offset::surface_point;
use crate::rng::{Domain, Rng};
use crate::scene::{Bounds, Scene};
use crate::tiles::Rect;

/// A primary hit: position, viewer-facing normal, direction to the eye, material, pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatherPoint {
    /// Hit position.
    pub position: Vec3,
    /// Unit geometric normal, flipped to the side of the viewer.
    pub normal: Vec3,
    /// Unit direction from the hit towards the eye (ω_o).
    pub wo: Vec3,
    /// Index into [`Scene::materials`].
    pub material: u32,
    /// The triangle hit.
    pub prim: u32,
    /// Pixel index `y · width + x`.
    pub pixel: u32,
    /// Weight in its pixel (1 / spp).
    pub weight: f32,
    /// How far rays start off the surface ([`crate::offset::ray_offset`] of its triangle).
    pub offset: f32,
}

/// The gather points of an image, in pixel order (and sample order within a pixel).
#[derive(Clone, Debug, Default)]
pub struct GatherPoints {
    /// The points.
    pub points: Vec<GatherPoint>,
    /// Emitted radiance seen directly, per pixel (already weighted).
    pub emitted: Vec<Vec3>,
    /// Primary rays traced.
    pub primary_rays: u64,
    /// Samples per pixel.
    pub spp: u32,
}

/// Sub-pixel offsets of sample `s` of `spp` in one pixel.
fn sample_offsets(spp: u32, rng: &mut Rng) -> Vec<(f32, f32)> {
    if spp == 1 {
        return vec![(0.5, 0.5)];
    }
    let root = (spp as f64).sqrt().round() as u32;
    if root * root == spp {
        (0..spp)
            .map(|s| {
                let (i, j) = (s % root, s / root);
                (
                    (i as f32 + rng.next_f32()) / root as f32,
                    (j as f32 + rng.next_f32()) / root as f32,
                )
            })
            .collect()
    } else {
        let mut xs: Vec<u32> = (0..spp).collect();
        rng.shuffle(&mut xs);
        (0..spp)
            .map(|s| {
                let x = (xs[s as usize] as f32 + rng.next_f32()) / spp as f32;
                let y = (s as f32 + rng.next_f32()) / spp as f32;
                (x, y)
            })
            .collect()
    }
}

/// Every primary ray of the image, in pixel order, with its pixel index.
pub fn primary_rays(camera: &Camera, spp: u32, seed: u64) -> Vec<(u32, Ray)> {
    let all: Vec<u32> = (0..camera.width * camera.height).collect();
    primary_rays_of(camera, spp, seed, &all)
}

/// The primary rays of `pixels` (indices `y · width + x`), in that order.
fn primary_rays_of(camera: &Camera, spp: u32, seed: u64, pixels: &[u32]) -> Vec<(u32, Ray)> {
    let w = camera.width;
    pixels
        .par_iter()
        .flat_map_iter(|&pixel| {
            let mut rng = Rng::new(seed, Domain::Pixel, pixel as u64);
            let (x, y) = (pixel % w, pixel / w);
            sample_offsets(spp, &mut rng)
                .into_iter()
                .map(move |(sx, sy)| (pixel, camera.ray(x, y, sx, sy)))
        })
        .collect()
}

/// Trace the primary rays of the whole image and build the gather points.
pub fn generate(scene: &Scene, tracer: &dyn Tracer, spp: u32, seed: u64) -> GatherPoints {
    let (w, h) = (scene.camera.width, scene.camera.height);
    let frame = Rect {
        x: 0,
        y: 0,
        width: w,
        height: h,
    };
    generate_in(scene, tracer, spp, seed, frame)
}

/// Trace the primary rays of the pixels of `rect` and build their gather points, in pixel
/// order (row by row of the rectangle). A pixel's samples depend on the seed and the pixel
/// only, so a rectangle's points are those of the whole image that fall in it. `emitted`
/// covers the whole image (zero outside `rect`).
pub fn generate_in(
    scene: &Scene,
    tracer: &dyn Tracer,
    spp: u32,
    seed: u64,
    rect: Rect,
) -> GatherPoints {
    let camera = Camera::new(&scene.camera);
    let pixels: Vec<u32> = rect.pixels(camera.width).collect();
    let rays = primary_rays_of(&camera, spp, seed, &pixels);
    let weight = 1.0 / spp as f32;
    // The emitted light from the gather points' hits, or from samples of its own.
    let own_emission = scene.camera.emission_spp > spp;
    const BATCH: usize = 256;
    // Per batch of rays: its gather points and the (pixel, emitted radiance) it saw.
    type Batch = (Vec<GatherPoint>, Vec<(u32, Vec3)>);
    let per_batch: Vec<Batch> = rays
        .par_chunks(BATCH)
        .map(|chunk| {
            let batch: Vec<Ray> = chunk.iter().map(|(_, r)| *r).collect();
            let mut hits = vec![Hit::MISS; batch.len()];
            tracer.intersect(&batch, &mut hits);
            let mut points = Vec::with_capacity(batch.len());
            let mut emitted = Vec::new();
            for ((pixel, ray), hit) in chunk.iter().zip(&hits) {
                if !hit.is_hit() {
                    continue;
                }
                let n = scene.normal(hit.prim);
                let wo = -ray.dir;
                let material = scene.material_of[hit.prim as usize];
                let m = &scene.materials[material as usize];
                if !own_emission && m.is_emitter() && n.dot(wo) > 0.0 {
                    emitted.push((*pixel, m.ke * weight));
                }
                let p = surface_point(&scene.triangle(hit.prim), hit.u, hit.v);
                points.push(GatherPoint {
                    position: p.position,
                    normal: if n.dot(wo) >= 0.0 { n } else { -n },
                    wo,
                    material,
                    prim: hit.prim,
                    pixel: *pixel,
                    weight,
                    offset: p.offset,
                });
            }
            (points, emitted)
        })
        .collect();
    let mut out = GatherPoints {
        points: Vec::with_capacity(rays.len()),
        emitted: vec![Vec3::ZERO; camera.pixel_count()],
        primary_rays: rays.len() as u64,
        spp,
    };
    for (points, emitted) in per_batch {
        out.points.extend(points);
        for (pixel, e) in emitted {
            out.emitted[pixel as usize] += e;
        }
    }
    if own_emission {
        let samples = scene.camera.emission_spp;
        let seen = emitter_pixels(scene, &camera, rect);
        for (pixel, e) in emission(scene, tracer, &camera, samples, seed, &seen) {
            out.emitted[pixel as usize] = e;
        }
        out.primary_rays += seen.len() as u64 * samples as u64;
    }
    out
}

/// The pixels of `rect` (indices `y · width + x`, in order) whose camera rays can reach the
/// front of an emitter triangle: those under the screen-space box of each front-facing one,
/// grown by a pixel for rounding, or all of `rect` when one reaches onto or behind the eye's
/// plane. A pixel left out sees no emitter, so its emitted light is exactly zero.
fn emitter_pixels(scene: &Scene, camera: &Camera, rect: Rect) -> Vec<u32> {
    let w = camera.width;
    let mut seen = vec![false; rect.width as usize * rect.height as usize];
    let (x_end, y_end) = ((rect.x + rect.width) as i64, (rect.y + rect.height) as i64);
    for &t in &scene.emitters {
        let [a, b, c] = scene.triangle(t);
        // The eye sees a planar triangle's front from every point of it or from none.
        if scene.normal(t).dot(camera.position - a) <= 0.0 {
            continue;
        }
        let [Some(p), Some(q), Some(r)] = [a, b, c].map(|v| camera.project(v)) else {
            // A corner on or behind the eye's plane: its box is unbounded.
            return rect.pixels(w).collect();
        };
        // Float-to-int casts saturate, so a corner near the eye's plane is fine.
        let (xs, ys) = ([p.0, q.0, r.0], [p.1, q.1, r.1]);
        let lo = |v: [f32; 3]| (v[0].min(v[1]).min(v[2]).floor() as i64).saturating_sub(1);
        let hi = |v: [f32; 3]| (v[0].max(v[1]).max(v[2]).floor() as i64).saturating_add(2);
        let (x0, y0) = (lo(xs).max(rect.x as i64), lo(ys).max(rect.y as i64));
        let (x1, y1) = (hi(xs).min(x_end), hi(ys).min(y_end));
        for y in y0..y1.max(y0) {
            let row = (y - rect.y as i64) as usize * rect.width as usize;
            for x in x0..x1.max(x0) {
                seen[row + (x - rect.x as i64) as usize] = true;
            }
        }
    }
    rect.pixels(w)
        .zip(&seen)
        .filter(|&(_, &s)| s)
        .map(|(p, _)| p)
        .collect()
}

/// The emitted light the camera sees directly in each of `pixels`, from `samples` stratified
/// camera samples of each on the [`Domain::Emission`] streams (weighted, as
/// [`GatherPoints::emitted`]), in the order of `pixels`.
fn emission(
    scene: &Scene,
    tracer: &dyn Tracer,
    camera: &Camera,
    samples: u32,
    seed: u64,
    pixels: &[u32],
) -> Vec<(u32, Vec3)> {
    let weight = 1.0 / samples as f32;
    // About 256 rays a batch, whole pixels.
    let per_batch = (256 / samples as usize).max(1);
    pixels
        .par_chunks(per_batch)
        .flat_map_iter(|chunk| {
            let rays: Vec<Ray> = chunk
                .iter()
                .flat_map(|&pixel| {
                    let mut rng = Rng::new(seed, Domain::Emission, pixel as u64);
                    let (x, y) = (pixel % camera.width, pixel / camera.width);
                    sample_offsets(samples, &mut rng)
                        .into_iter()
                        .map(move |(sx, sy)| camera.ray(x, y, sx, sy))
                })
                .collect();
            let mut hits = vec![Hit::MISS; rays.len()];
            tracer.intersect(&rays, &mut hits);
            let per_pixel: Vec<(u32, Vec3)> = chunk
                .iter()
                .zip(
                    rays.chunks(samples as usize)
                        .zip(hits.chunks(samples as usize)),
                )
                .map(|(&pixel, (rays, hits))| {
                    let mut e = Vec3::ZERO;
                    for (ray, hit) in rays.iter().zip(hits).filter(|(_, h)| h.is_hit()) {
                        let m = &scene.materials[scene.material_of[hit.prim as usize] as usize];
                        if m.is_emitter() && scene.normal(hit.prim).dot(-ray.dir) > 0.0 {
                            e += m.ke * weight;
                        }
                    }
                    (pixel, e)
                })
                .collect();
            per_pixel
        })
        .collect()
}

/// Rays per side of the grid [`view_bounds`] probes the view with.
const PROBE: u32 = 64;

/// The bounding box of what the camera sees: the hits of a fixed grid of [`PROBE`]² camera rays
/// spread evenly over the image, whatever its resolution. Geometry the camera cannot see (a
/// stray triangle far away) does not move it. Empty when every probe ray misses.
pub fn view_bounds(scene: &Scene, tracer: &dyn Tracer) -> Bounds {
    let camera = Camera::new(&scene.camera);
    let (w, h) = (camera.width as f32, camera.height as f32);
    let rays: Vec<Ray> = (0..PROBE * PROBE)
        .map(|k| {
            let (fx, fy) = (
                ((k % PROBE) as f32 + 0.5) / PROBE as f32 * w,
                ((k / PROBE) as f32 + 0.5) / PROBE as f32 * h,
            );
            let (x, y) = (
                (fx as u32).min(camera.width - 1),
                (fy as u32).min(camera.height - 1),
            );
            camera.ray(x, y, fx - x as f32, fy - y as f32)
        })
        .collect();
    let mut hits = vec![Hit::MISS; rays.len()];
    tracer.intersect(&rays, &mut hits);
    let mut bounds = Bounds::EMPTY;
    for hit in hits.iter().filter(|h| h.is_hit()) {
        bounds.grow(scene.point_at(hit.prim, hit.u, hit.v));
    }
    bounds
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A gather point of pixel 0 at `position` with `normal`, `wo` and `material`, weight 1.
    pub(crate) fn point_at(position: Vec3, normal: Vec3, wo: Vec3, material: u32) -> GatherPoint {
        GatherPoint {
            position,
            normal,
            wo,
            material,
            prim: 0,
            pixel: 0,
            weight: 1.0,
            offset: 0.0,
        }
    }

    #[test]
    fn offsets_are_stratified() {
        let mut rng = Rng::new(0, Domain::Pixel, 0);
        for spp in [1u32, 4, 5, 9, 16] {
            let o = sample_offsets(spp, &mut rng);
            assert_eq!(o.len(), spp as usize);
            let square = (spp as f64).sqrt().fract() == 0.0;
            // A square count is a jittered grid: one sample in each of the √spp × √spp cells.
            // Any other count is a Latin hypercube: one sample in each 1/spp stratum of x and
            // one in each of y.
            let (kx, ky) = match square {
                true => ((spp as f64).sqrt() as usize, (spp as f64).sqrt() as usize),
                false => (spp as usize, spp as usize),
            };
            let mut cells = vec![0; kx * ky];
            let (mut xs, mut ys) = (vec![0; kx], vec![0; ky]);
            for &(x, y) in &o {
                assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                let (i, j) = ((x * kx as f32) as usize, (y * ky as f32) as usize);
                cells[j * kx + i] += 1;
                xs[i] += 1;
                ys[j] += 1;
            }
            assert!(
                xs.iter().all(|&c| c == spp as usize / kx),
                "{spp} x: {xs:?}"
            );
            assert!(
                ys.iter().all(|&c| c == spp as usize / ky),
                "{spp} y: {ys:?}"
            );
            if square {
                assert!(cells.iter().all(|&c| c == 1), "{spp} cells: {cells:?}");
            }
        }
    }

    /// A shipped scene at `size`² pixels with `emission_spp`, and its BVH.
    fn shipped(rel: &str, size: u32, emission_spp: u32) -> (Scene, Box<dyn Tracer>) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(rel);
        let mut scene = crate::scene::load(&path).unwrap();
        scene.camera.width = size;
        scene.camera.height = size;
        scene.camera.emission_spp = emission_spp;
        let tracer = crate::accel::build(crate::accel::Backend::Bvh, &scene).unwrap();
        (scene, tracer)
    }

    fn frame(scene: &Scene) -> Rect {
        Rect {
            x: 0,
            y: 0,
            width: scene.camera.width,
            height: scene.camera.height,
        }
    }

    #[test]
    fn pixels_left_out_see_no_emitter() {
        for (rel, size) in [
            ("cornell-box/cornell-box.toml", 48),
            ("stress/many-lights.toml", 64),
        ] {
            let (scene, tracer) = shipped(rel, size, 16);
            let camera = Camera::new(&scene.camera);
            let all: Vec<u32> = frame(&scene).pixels(size).collect();
            let seen = emitter_pixels(&scene, &camera, frame(&scene));
            // Every pixel sampled: those outside the boxes must all be black.
            let lit: Vec<u32> = emission(&scene, tracer.as_ref(), &camera, 16, 1, &all)
                .into_iter()
                .filter(|(_, e)| *e != Vec3::ZERO)
                .map(|(p, _)| p)
                .collect();
            assert!(!lit.is_empty(), "{rel}: an emitter in view");
            assert!(
                lit.iter().all(|p| seen.binary_search(p).is_ok()),
                "{rel}: a pixel outside the emitters' boxes sees one"
            );
            // The boxes are tight enough to be worth it.
            assert!(
                seen.len() < all.len() / 4,
                "{rel}: {} of {}",
                seen.len(),
                all.len()
            );
            assert!(seen.len() >= lit.len());
        }
    }

    #[test]
    fn an_emitter_across_the_eyes_plane_marks_every_pixel() {
        // The eye just under the Cornell box's light, looking along it: the light's quad has
        // corners behind the eye and in front of it, its front facing the eye.
        let (mut scene, tracer) = shipped("cornell-box/cornell-box.toml", 16, 16);
        scene.camera.position = Vec3::new(278.0, 540.0, 279.5);
        scene.camera.target = Vec3::new(278.0, 540.0, 0.0);
        scene.camera.fov_y_deg = 90.0;
        let camera = Camera::new(&scene.camera);
        let seen = emitter_pixels(&scene, &camera, frame(&scene));
        assert_eq!(seen.len(), 256, "every pixel");
        let e = emission(&scene, tracer.as_ref(), &camera, 4, 1, &seen);
        assert!(e.iter().any(|(_, e)| *e != Vec3::ZERO), "the light is seen");
    }

    #[test]
    fn own_emission_samples_estimate_the_same_light() {
        let (own, tracer) = shipped("cornell-box/cornell-box.toml", 32, 256);
        let mut plain = own.clone();
        plain.camera.emission_spp = 1;
        let a = generate(&own, tracer.as_ref(), 1, 1);
        let b = generate(&plain, tracer.as_ref(), 1, 1);
        // The gather points are the same; only the emitted light has its own samples.
        assert_eq!(a.points, b.points);
        assert!(a.primary_rays > b.primary_rays);
        // 256 samples a pixel against 1024 gather points' own hits: the same light.
        let c = generate(&plain, tracer.as_ref(), 1024, 1);
        let total = |g: &GatherPoints| g.emitted.iter().map(|e| e.x as f64).sum::<f64>();
        assert!(total(&c) > 0.0);
        let rel = (total(&a) - total(&c)).abs() / total(&c);
        assert!(rel < 1e-2, "total emitted light differs by {rel}");
        // The largest difference of a pixel's emitted light from the 1024 hits'.
        let worst = |g: &GatherPoints| {
            g.emitted
                .iter()
                .zip(&c.emitted)
                .map(|(x, y)| (*x - *y).abs().max_element())
                .fold(0.0f32, f32::max)
        };
        let ke = own
            .materials
            .iter()
            .map(|m| m.ke.max_element())
            .fold(0.0, f32::max);
        assert!(
            worst(&a) < 0.03 * ke,
            "a pixel differs by {} (Ke {ke})",
            worst(&a)
        );
        // At one gather point a pixel the centre alone decides: far off at the edges.
        let worst_plain = worst(&b);
        assert!(worst_plain > 0.2 * ke, "{worst_plain}");
        // No more samples than the gather points: their own hits, as without the setting.
        let mut four = own.clone();
        four.camera.emission_spp = 4;
        let d = generate(&four, tracer.as_ref(), 4, 1);
        let e = generate(&plain, tracer.as_ref(), 4, 1);
        assert_eq!(
            (d.points, d.emitted, d.primary_rays),
            (e.points, e.emitted, e.primary_rays)
        );
    }
}
