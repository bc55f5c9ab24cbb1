//! The path tracer (`--method path`): against closed forms, against brute force, bit-identical
//! at any thread count, and with the same path lengths as the VPLs.

mod common;

use std::f64::consts::PI;

use glam::{DVec3, Vec3};
use manylights::camera::Camera;
use manylights::color::luminance;
use manylights::config::RenderSettings;
use manylights::film::Image;
use manylights::gather;
use manylights::methods::MethodKind;
use manylights::scene::Scene;

/// Path tracing at `spp` samples per pixel.
fn path(spp: u32) -> RenderSettings {
    RenderSettings {
        method: MethodKind::Path,
        spp,
        ..Default::default()
    }
}

/// Brute force at `spp` samples per pixel.
fn brute(spp: u32) -> RenderSettings {
    RenderSettings {
        spp,
        ..common::brute()
    }
}

/// The point light's closed form: L = k_d/π · I · h/d³ (k_d = 0.5, I = 1, h = 1).
fn point_light_radiance(p: DVec3) -> f64 {
    let d = (DVec3::new(0.0, 0.0, 1.0) - p).length();
    0.5 / PI / (d * d * d)
}

/// Howell's form factor C-11 times π: irradiance per unit radiance at a point under the corner
/// of a parallel `a × b` rectangle at height `h` (signed extents give signed results).
fn corner(a: f64, b: f64, h: f64) -> f64 {
    let (x, y) = (a / h, b / h);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    0.5 * (x / sx * (y / sx).atan() + y / sy * (x / sy).atan())
}

/// The area light's closed form: k_d/π · L_e · the form factor of the 0.5 × 0.5 lamp at 0.5.
fn area_light_radiance(p: DVec3) -> f64 {
    let (lo, hi, h, radiance, kd) = (-0.25, 0.25, 0.5, 4.0, 0.5);
    let f = |ex: f64, ey: f64| corner(ex - p.x, ey - p.y, h);
    kd / PI * radiance * (f(hi, hi) - f(lo, hi) - f(hi, lo) + f(lo, lo))
}

/// The plane under a point light has no noise to speak of: next-event estimation to a point
/// light is exact, and every bounce off the flat plane escapes. So at 4 jittered samples per
/// pixel each pixel must equal the mean of the closed form at its own four sample points, to
/// float rounding and the gather points' inset from the quad's diagonal (≤ 1.1e-4 relative,
/// see tests/analytic.rs).
#[test]
fn point_light_over_plane_matches_closed_form() {
    let scene = common::load("analytic/point-light.toml");
    let spp = 4;
    let rays = gather::primary_rays(&Camera::new(&scene.camera), spp, scene.seed);
    for backend in common::backends() {
        let tracer = common::tracer(backend, &scene);
        let r = common::render(&scene, tracer.as_ref(), &path(spp));
        let (mut worst, mut checked) = (0.0f64, 0);
        for samples in rays.chunks(spp as usize) {
            let pixel = samples[0].0 as usize;
            let points: Option<Vec<DVec3>> = samples
                .iter()
                .map(|(_, ray)| common::ray_plane_point(ray, 0.0))
                .collect();
            let Some(points) = points else { continue };
            let expected =
                points.iter().map(|&p| point_light_radiance(p)).sum::<f64>() / spp as f64;
            let got = r.image.pixels[pixel].x as f64;
            worst = worst.max((got - expected).abs() / expected);
            checked += 1;
        }
        eprintln!("{backend}: point light, {checked} pixels, worst relative error {worst:.2e}");
        assert!(checked > 3000, "{checked}");
        assert!(worst < 1.5e-4, "{backend}: worst relative error {worst}");
        assert_eq!(r.stats.vpls, 0, "the path tracer makes no VPLs");
    }
}

/// Under the square emitter the estimate is noisy: one area sample of a lamp as wide as its
/// height above the plane spans a tenfold range of 1/d⁴ (a relative standard deviation of
/// 40–55 % per sample, measured), MIS-weighted against the BRDF samples that hit it. So the
/// test is statistical. 64 renders at one sample per pixel (the pixel centre) with independent
/// seeds give, per pixel, 64 independent estimates: their mean m, standard deviation s and
/// t = (m − closed form) / (s / 8), Student-t with 63 degrees of freedom if the estimator is
/// unbiased (near enough: the samples are skewed). So about 1 % of pixels may exceed
/// |t| = 2.656 (we allow 3 %), none should exceed 6, the error summed over all pixels in units
/// of its own standard error must be within ±4, and the mean relative error must be near its
/// expectation √(2/π) · s / (8 · closed form), averaged over pixels (we allow 1.25 times it).
#[test]
fn area_light_over_plane_matches_closed_form() {
    let mut scene = common::load("analytic/area-light.toml");
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &scene);
    const RUNS: usize = 64;
    let images: Vec<Image> = (0..RUNS)
        .map(|k| {
            scene.seed = 100 + k as u64;
            common::render(&scene, tracer.as_ref(), &path(1)).image
        })
        .collect();
    let camera = Camera::new(&scene.camera);
    let (mut n, mut beyond, mut worst_t) = (0, 0, 0.0f64);
    let (mut sum_rel, mut sum_expected_rel) = (0.0f64, 0.0f64);
    let (mut sum_err, mut sum_var) = (0.0f64, 0.0f64);
    for y in 0..scene.camera.height {
        for x in 0..scene.camera.width {
            // Pixel centres that miss the lamp by a margin (its silhouette is a float call).
            let Some(p) = common::ray_plane_point(&camera.ray(x, y, 0.5, 0.5), 0.25 + 0.005) else {
                continue;
            };
            let expected = area_light_radiance(p);
            let v: Vec<f64> = images.iter().map(|im| im.get(x, y).x as f64).collect();
            let mean = v.iter().sum::<f64>() / RUNS as f64;
            let var = v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (RUNS - 1) as f64;
            let se = (var / RUNS as f64).sqrt();
            let t = (mean - expected) / se;
            worst_t = worst_t.max(t.abs());
            beyond += usize::from(t.abs() > 2.656);
            sum_rel += (mean - expected).abs() / expected;
            sum_expected_rel += (2.0 / PI).sqrt() * se / expected;
            sum_err += mean - expected;
            sum_var += se * se;
            n += 1;
        }
    }
    let share = beyond as f64 / n as f64;
    let z = sum_err / sum_var.sqrt();
    let (mean_rel, expected_rel) = (sum_rel / n as f64, sum_expected_rel / n as f64);
    eprintln!(
        "area light: {n} pixels at {RUNS} spp: mean relative error {mean_rel:.4} (expected \
         {expected_rel:.4}), {:.2} % beyond |t| 2.656, worst |t| {worst_t:.2}, summed error \
         {z:.2} standard errors",
        100.0 * share
    );
    assert!(n > 1000, "{n} pixels compared");
    assert!(
        share < 0.03,
        "{:.2} % of pixels beyond |t| 2.656",
        100.0 * share
    );
    assert!(worst_t < 6.0, "worst |t| {worst_t}");
    assert!(z.abs() < 4.0, "summed error is {z} standard errors");
    assert!(
        mean_rel < 1.25 * expected_rel,
        "mean relative error {mean_rel}, expected {expected_rel}"
    );
}

/// Luminance of the light a render reflects, per pixel: the image less the emission its camera
/// rays see directly (which the film adds for every method alike). On the Cornell box the
/// directly seen lamp is half the image's mean, and how much of a pixel it covers depends on
/// where the jittered samples fall, which would drown what the methods compute.
fn reflected(
    scene: &Scene,
    tracer: &dyn manylights::accel::Tracer,
    s: &RenderSettings,
) -> Vec<f64> {
    let r = common::render(scene, tracer, s);
    assert_eq!(r.stats.nonfinite_pixels, 0);
    let g = gather::generate(scene, tracer, s.spp, scene.seed);
    r.image
        .pixels
        .iter()
        .zip(&g.emitted)
        .map(|(p, e)| luminance(*p - *e) as f64)
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The Cornell box scene at `size`² pixels, `vpls` VPLs and clamping distance `clamp`.
fn cornell(size: u32, vpls: usize, clamp: Option<f32>) -> Scene {
    let mut s = common::scene_at("cornell-box/cornell-box.toml", size, vpls);
    if clamp.is_some() {
        s.vpl.clamp_distance = clamp;
    }
    s
}

/// With a clamping distance of 1 (the scene's is 24, in a room 550 across) brute force is
/// nearly unbiased, and with 50,000 VPLs its noise is small, so its image and the path
/// tracer's estimate the same integral. Both jitter their samples over the pixel (brute force
/// at 4 spp, 1,024 gather points), so both estimate the pixel's area mean. Measured (reflected
/// luminance, mean over the 16² image): brute force 0.0590–0.0594 over three seeds, the path
/// tracer 0.0593 at 1,024 spp.
///
/// Stability: one path's reflected luminance has a standard deviation of about its mean
/// (measured from the spread of the image mean over seeds), so a mean over N paths has a
/// relative standard deviation of 1/√N: 1.6 % at 16 spp (4,096 paths), 0.8 % at 64, 0.4 % at
/// 256, 0.2 % at 1,024. Each must be within 4 of those of the 1,024 spp mean.
#[test]
fn cornell_box_matches_brute_force_without_clamping() {
    let scene = cornell(16, 50_000, Some(1.0));
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &scene);
    let b = mean(&reflected(&scene, tracer.as_ref(), &brute(4)));
    let ladder = [16u32, 64, 256, 1024];
    let p: Vec<f64> = ladder
        .iter()
        .map(|&spp| mean(&reflected(&scene, tracer.as_ref(), &path(spp))))
        .collect();
    let truth = p[3];
    eprintln!(
        "Cornell box 16², reflected mean: brute force (50k VPLs, d_min 1, 4 spp) {b:.5}; \
         path tracer at {ladder:?} spp {p:.5?}; brute / path {:.4}",
        b / truth
    );
    assert!((b / truth - 1.0).abs() < 0.02, "brute {b} vs path {truth}");
    for (&spp, &m) in ladder.iter().zip(&p).take(3) {
        let sigma = 1.0 / ((256 * spp) as f64).sqrt();
        let off = (m / truth - 1.0).abs();
        assert!(
            off < 4.0 * sigma,
            "{spp} spp: {m} is {off} off the 1024 spp mean {truth}"
        );
    }
}

/// Distance from `p` to the nearest wall of the Cornell room it does not lie on: the second
/// nearest of the room's five planes (floor, ceiling, back, right and the slanted left wall).
fn second_wall(p: Vec3) -> f32 {
    let a = Vec3::new(552.8, 0.0, 0.0);
    let left = (Vec3::new(549.6, 0.0, 559.2) - a)
        .cross(Vec3::new(556.0, 548.8, 0.0) - a)
        .normalize();
    let mut d = [
        p.x.abs(),
        (p - a).dot(left).abs(),
        p.y.abs(),
        (548.8 - p.y).abs(),
        (559.2 - p.z).abs(),
    ];
    d.sort_by(f32::total_cmp);
    d[1]
}

/// The path tracer's reflected luminance per pixel at the pixel centres (the gather points of
/// 1 spp, the same for every seed), averaged over `runs` seeds.
fn path_at_centres(scene: &Scene, tracer: &dyn manylights::accel::Tracer, runs: u64) -> Vec<f64> {
    let emitted = gather::generate(scene, tracer, 1, scene.seed).emitted;
    let mut scene = scene.clone();
    let mut sum = vec![0.0; emitted.len()];
    for seed in 0..runs {
        scene.seed = 1000 + seed;
        let r = common::render(&scene, tracer, &path(1));
        assert_eq!(r.stats.nonfinite_pixels, 0);
        for ((s, p), e) in sum.iter_mut().zip(&r.image.pixels).zip(&emitted) {
            *s += luminance(*p - *e) as f64 / runs as f64;
        }
    }
    sum
}

/// The clamping bias: with the scene's own d_min (24) brute force is darker than the path
/// tracer where two walls meet, and agrees with it away from them. The two are compared on the
/// same gather points (pixel centres, 48²; the path tracer averaged over 64 seeds). Measured:
/// within 10 units of a second wall (lamp excluded) brute force is 12 % darker; 40 units or
/// more away the two agree within 1 %.
#[test]
fn clamping_darkens_brute_force_in_the_corners() {
    let scene = cornell(48, 10_000, None);
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &scene);
    let b = reflected(&scene, tracer.as_ref(), &brute(1));
    let p = path_at_centres(&scene, tracer.as_ref(), 64);
    let g = gather::generate(&scene, tracer.as_ref(), 1, scene.seed);
    let (mut corner, mut open) = ([0.0f64; 2], [0.0f64; 2]);
    let (mut n_corner, mut n_open) = (0, 0);
    for gp in &g.points {
        if scene.materials[gp.material as usize].is_emitter() {
            continue;
        }
        let (k, d) = (gp.pixel as usize, second_wall(gp.position));
        if d < 10.0 {
            corner[0] += b[k];
            corner[1] += p[k];
            n_corner += 1;
        } else if d >= 40.0 {
            open[0] += b[k];
            open[1] += p[k];
            n_open += 1;
        }
    }
    let (rc, ro) = (corner[0] / corner[1], open[0] / open[1]);
    eprintln!(
        "clamping (d_min 24): brute / path = {rc:.4} on {n_corner} corner pixels, {ro:.4} on \
         {n_open} open pixels"
    );
    assert!(n_corner > 50 && n_open > 1000, "{n_corner} {n_open}");
    assert!(rc < 0.92, "brute force is not darker in the corners: {rc}");
    assert!(
        (ro - 1.0).abs() < 0.03,
        "brute force and path tracer differ in the open: {ro}"
    );
}

/// The same image, bit for bit, at one and two threads, on every back end; no NaN. The glossy
/// stress scene exercises the Phong lobe's sampling and MIS, the sun scene directional lights.
#[test]
fn deterministic_at_one_and_two_threads() {
    let mut scenes = vec![cornell(24, 100, None)];
    for rel in ["stress/glossy.toml", "sun/blocks-under-sun.toml"] {
        scenes.push(common::scene_at(rel, 24, 100));
    }
    for scene in &scenes {
        for backend in common::backends() {
            let tracer = common::tracer(backend, scene);
            let renders: Vec<_> = [1, 2]
                .into_iter()
                .map(|threads| {
                    common::on_threads(threads, || common::render(scene, tracer.as_ref(), &path(4)))
                })
                .collect();
            let name = scene.source.display();
            assert!(
                common::bits(&renders[0].image) == common::bits(&renders[1].image),
                "{name}, {backend}: images differ"
            );
            assert_eq!(
                renders[0].shadow_rays_per_pixel,
                renders[1].shadow_rays_per_pixel
            );
            assert_eq!(renders[0].stats.diagnostics, renders[1].stats.diagnostics);
            for r in &renders {
                assert_eq!(r.stats.nonfinite_pixels, 0, "{name}: NaN or ∞");
                assert!(r.image.mean().x > 0.0, "{name}: lit");
                assert_eq!((r.stats.vpls, r.stats.rays.vpl_path), (0, 0), "no VPLs");
            }
        }
    }
}

/// Path lengths are matched: with only directional lights and `max_depth = 1` the path tracer
/// *is* brute force (next-event estimation to each light, with the same `U_ij` and shadow ray,
/// summed in the same order), bit for bit; with more depth both add the same bounced light.
#[test]
fn direct_light_only_is_brute_force_exactly() {
    let mut scene = common::scene_at("sun/blocks-under-sun.toml", 32, 4000);
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &scene);
    scene.vpl.max_depth = 1;
    let b = common::render(&scene, tracer.as_ref(), &brute(1));
    let p = common::render(&scene, tracer.as_ref(), &path(1));
    assert_eq!(b.image, p.image, "direct light only: identical images");
    assert_eq!(b.shadow_rays_per_pixel, p.shadow_rays_per_pixel);
    // Depth 3: bounced light in both, the same amount (d_min 1: no clamping to speak of).
    scene.vpl.max_depth = 3;
    scene.vpl.clamp_distance = Some(1.0);
    scene.vpl.count = 20_000;
    let b3 = mean(&reflected(&scene, tracer.as_ref(), &brute(1)));
    let p3 = mean(&path_at_centres(&scene, tracer.as_ref(), 32));
    let b1 = luminance(b.image.mean()) as f64;
    eprintln!(
        "sun, reflected mean: depth 1 {b1:.5}; depth 3 brute {b3:.5}, path {p3:.5} ({:.4})",
        b3 / p3
    );
    assert!(b3 > 1.05 * b1 && p3 > 1.05 * b1, "bounced light adds");
    assert!(
        (b3 / p3 - 1.0).abs() < 0.02,
        "depth 3: brute {b3} vs path {p3}"
    );
}

/// The Cornell box's ceiling is lit only by bounced light (the lamp hangs under it, facing
/// down). At `max_depth = 1` it is black in both brute force and the path tracer; at 2 both
/// light it, by the same amount (same gather points, d_min 1), and the whole image agrees.
/// The path tracer averages 256 seeds at the pixel centres: on the ceiling's 96 pixels a mean
/// over 32 seeds still varies by 4 % (measured), over 256 by about 1.4 %. Measured at depth 2:
/// ceiling 0.0380 (brute force) against 0.0381 (path tracer).
#[test]
fn depth_decides_the_same_light_as_brute_force() {
    let mut scene = cornell(24, 40_000, Some(1.0));
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &scene);
    let g = gather::generate(&scene, tracer.as_ref(), 1, scene.seed);
    let ceiling: Vec<usize> = g
        .points
        .iter()
        .filter(|gp| gp.position.y > 548.75 && !scene.materials[gp.material as usize].is_emitter())
        .map(|gp| gp.pixel as usize)
        .collect();
    assert!(ceiling.len() > 40, "{} ceiling pixels", ceiling.len());
    for depth in [1, 2] {
        scene.vpl.max_depth = depth;
        let b = reflected(&scene, tracer.as_ref(), &brute(1));
        let p = path_at_centres(&scene, tracer.as_ref(), 256);
        let on = |v: &[f64]| ceiling.iter().map(|&k| v[k]).sum::<f64>() / ceiling.len() as f64;
        let (bc, pc, bm, pm) = (on(&b), on(&p), mean(&b), mean(&p));
        eprintln!(
            "depth {depth}: ceiling brute {bc:.5} path {pc:.5}; image brute {bm:.5} path {pm:.5} ({:.4})",
            bm / pm
        );
        if depth == 1 {
            assert!(
                ceiling.iter().all(|&k| b[k] == 0.0 && p[k] == 0.0),
                "direct light only: the ceiling is black in both"
            );
        } else {
            assert!(
                bc > 0.01 * bm && pc > 0.01 * pm,
                "one bounce lights the ceiling"
            );
            assert!(
                (bc / pc - 1.0).abs() < 0.05,
                "ceiling: brute {bc} vs path {pc}"
            );
        }
        assert!(
            (bm / pm - 1.0).abs() < 0.02,
            "image: brute {bm} vs path {pm}"
        );
    }
}
