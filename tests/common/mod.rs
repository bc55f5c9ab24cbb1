//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod floor;
pub mod quad;
#[path = "../../src/test_dir.rs"]
mod test_dir;

pub use test_dir::{TempDir, TempFile};

use std::path::{Path, PathBuf};

use manylights::accel::{self, Backend, Tracer};
use manylights::config::RenderSettings;
use manylights::render::{Rendered, render_scene};
use manylights::scene::{self, Scene};

/// The path of a scene shipped in `scenes/`.
pub fn scene_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(rel)
}

/// Load a shipped scene.
pub fn load(rel: &str) -> Scene {
    let path = scene_path(rel);
    scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Load a shipped scene at `size`² pixels with `vpls` VPLs.
pub fn scene_at(rel: &str, size: u32, vpls: usize) -> Scene {
    let mut s = load(rel);
    manylights::config::SceneOverrides {
        resolution: Some((size, size)),
        vpls: Some(vpls),
        ..Default::default()
    }
    .apply(&mut s)
    .unwrap();
    s
}

/// The back ends this build has.
pub fn backends() -> Vec<Backend> {
    Backend::available()
}

/// Build a tracer.
pub fn tracer(backend: Backend, scene: &Scene) -> Box<dyn Tracer> {
    accel::build(backend, scene).unwrap_or_else(|e| panic!("{e}"))
}

/// The default settings with brute force, the reference, as the method.
pub fn brute() -> RenderSettings {
    RenderSettings {
        method: manylights::methods::MethodKind::Brute,
        ..Default::default()
    }
}

/// Render with defaults and `settings`.
pub fn render(scene: &Scene, tracer: &dyn Tracer, settings: &RenderSettings) -> Rendered {
    render_scene(scene, tracer, settings).unwrap_or_else(|e| panic!("{e}"))
}

/// A temporary directory unique to this test process and `name` ([`TempDir`]).
pub fn temp_dir(name: &str) -> TempDir {
    TempDir::new(&format!("it-{name}"))
}

/// A tracer that counts the occlusion rays it is asked to trace, so that a test can check a
/// method's ray accounting against the rays it really traced.
pub struct CountingTracer {
    inner: Box<dyn Tracer>,
    occluded: std::sync::atomic::AtomicU64,
}

impl CountingTracer {
    /// Count the occlusion rays traced by `inner`.
    pub fn new(inner: Box<dyn Tracer>) -> Self {
        Self {
            inner,
            occluded: Default::default(),
        }
    }

    /// Occlusion rays traced since the last call, and start again from 0.
    pub fn take(&self) -> u64 {
        self.occluded.swap(0, std::sync::atomic::Ordering::Relaxed)
    }
}

impl Tracer for CountingTracer {
    fn backend(&self) -> Backend {
        self.inner.backend()
    }
    fn intersect(&self, rays: &[manylights::accel::Ray], hits: &mut [manylights::accel::Hit]) {
        self.inner.intersect(rays, hits)
    }
    fn occluded(&self, rays: &[manylights::accel::Ray], occluded: &mut [bool]) {
        self.occluded
            .fetch_add(rays.len() as u64, std::sync::atomic::Ordering::Relaxed);
        self.inner.occluded(rays, occluded)
    }
}

/// `f()` on a pool of `threads` threads (determinism tests run the same work on several).
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// The bits of an image's pixels, for bit-for-bit comparisons.
pub fn bits(image: &manylights::film::Image) -> Vec<u32> {
    image
        .pixels
        .iter()
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

/// Where the centre ray of pixel (x, y) meets the plane z = 0 of the analytic scenes (`None`
/// off the plane, or when the ray first meets a square of half-size `lamp` at height 0.5,
/// which hides the plane).
pub fn plane_point(scene: &Scene, x: u32, y: u32, lamp: f64) -> Option<glam::DVec3> {
    let ray = manylights::camera::Camera::new(&scene.camera).ray(x, y, 0.5, 0.5);
    ray_plane_point(&ray, lamp)
}

/// [`plane_point`] of any camera ray.
pub fn ray_plane_point(ray: &manylights::accel::Ray, lamp: f64) -> Option<glam::DVec3> {
    let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
    let at_lamp = o + d * ((0.5 - o.z) / d.z);
    if at_lamp.x.abs() <= lamp && at_lamp.y.abs() <= lamp {
        return None;
    }
    let p = o + d * (-o.z / d.z);
    (p.x.abs() < 1.2 && p.y.abs() < 1.2).then_some(p)
}

/// Howell's form factor C-11 times π: irradiance per unit radiance at a point under the corner
/// of a parallel `a × b` rectangle at height `h` (signed extents give signed results).
pub fn corner(a: f64, b: f64, h: f64) -> f64 {
    let (x, y) = (a / h, b / h);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    0.5 * (x / sx * (y / sx).atan() + y / sy * (x / sy).atan())
}

/// The closed form of `scenes/analytic/area-light.toml` at pixel (x, y): the plane's radiance
/// (k_d / π × irradiance from the 0.5 × 0.5 lamp of radiance 4 at height 0.5), or `None` where
/// the plane is not seen or the pixel is within 0.02 of the lamp's silhouette, where the
/// pixel centre decides.
pub fn area_light_closed_form(scene: &Scene, x: u32, y: u32) -> Option<f64> {
    let (lo, hi, h, radiance, kd) = (-0.25, 0.25, 0.5, 4.0, 0.5);
    let p = plane_point(scene, x, y, hi + 0.02)?;
    let f = |ex: f64, ey: f64| corner(ex - p.x, ey - p.y, h);
    let irradiance = radiance * (f(hi, hi) - f(lo, hi) - f(hi, lo) + f(lo, lo));
    Some(kd / std::f64::consts::PI * irradiance)
}

/// Mean and worst relative error of the red channel of `image` against the closed form of the
/// area-light scene, and the number of pixels compared.
pub fn area_light_errors(scene: &Scene, image: &manylights::film::Image) -> (f64, f64, usize) {
    let (mut sum, mut worst, mut n) = (0.0f64, 0.0f64, 0);
    for y in 0..scene.camera.height {
        for x in 0..scene.camera.width {
            let Some(expected) = area_light_closed_form(scene, x, y) else {
                continue;
            };
            let e = (image.get(x, y).x as f64 - expected).abs() / expected;
            sum += e;
            worst = worst.max(e);
            n += 1;
        }
    }
    (sum / n.max(1) as f64, worst, n)
}

/// Check a render's ray accounting: the per-pixel shadow rays sum to the stats' total, which is
/// the number of occlusion rays `counted` by a [`CountingTracer`], and the matrix rays are
/// part of it.
pub fn check_ray_accounting(r: &Rendered, counted: u64) {
    let per_pixel: u64 = r.shadow_rays_per_pixel.iter().sum();
    assert_eq!(
        per_pixel, r.stats.rays.shadow,
        "per-pixel rays sum to the total"
    );
    assert_eq!(counted, r.stats.rays.shadow, "every traced ray is counted");
    assert!(r.stats.rays.matrix <= r.stats.rays.shadow);
    let mean = per_pixel as f64 / r.shadow_rays_per_pixel.len() as f64;
    assert!((mean - r.stats.shadow_rays_per_pixel.mean).abs() <= 1e-9 * mean.max(1.0));
}
