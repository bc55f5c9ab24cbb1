//! Gather points: where primary rays first hit the scene — the rows of the lighting matrix.
//!
//! One gather point per pixel sample; `spp = 1` samples the pixel centre, larger `spp`
//! stratifies the pixel (a jittered grid when `spp` is a square, N-rooks otherwise). Hits on the
//! front of an emitter add its radiance to the pixel's emitted light; misses leave the pixel
//! black. Normals face the viewer, since every surface reflects on both sides.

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
                if m.is_emitter() && n.dot(wo) > 0.0 {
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
    out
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
}
