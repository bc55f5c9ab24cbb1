//! Lightcuts and Multidimensional Lightcuts against brute force with the same VPLs and gather
//! points.
//!
//! Thresholds, with ε = 2 %:
//! - relative MSE ≤ ε²: the image's energy-weighted RMS relative error at most ε. Lightcuts
//!   bounds every cluster's error by ε × the pixel's estimate, so an RMS error above ε would
//!   mean the bounds are not bounds.
//! - share of pixels within 2ε of brute force: Lightcuts' bound is per cluster, a pixel's
//!   error is the sum over its cut, so a few pixels may exceed ε; 2ε is the target.

mod common;

use manylights::config::{CutParams, RenderSettings};
use manylights::methods::MethodKind;
use manylights::render::Rendered;
use manylights::report::ImageError;
use manylights::scene::Scene;

const EPSILON: f64 = 0.02;

fn scene(rel: &str, size: u32, vpls: usize) -> Scene {
    common::scene_at(rel, size, vpls)
}

fn render(s: &Scene, method: MethodKind, spp: u32) -> Rendered {
    let tracer = common::tracer(manylights::accel::Backend::default_available(), s);
    let settings = RenderSettings {
        method,
        spp,
        ..Default::default()
    };
    common::render(s, tracer.as_ref(), &settings)
}

fn report(name: &str, r: &Rendered, reference: &Rendered) -> ImageError {
    let e = ImageError::between(&r.image, &reference.image, 2.0 * EPSILON);
    eprintln!(
        "{name}: relative MSE {:.2e}, mean relative error {:.4}, {:.2} % within 2ε, {:.1} shadow rays/pixel (brute force {:.1})",
        e.relative_mse,
        e.mean_relative_error,
        100.0 * e.within_tolerance,
        r.stats.shadow_rays_per_pixel.mean,
        reference.stats.shadow_rays_per_pixel.mean
    );
    e
}

#[test]
fn lightcuts_matches_brute_force_on_the_cornell_box() {
    let s = scene("cornell-box/cornell-box.toml", 96, 10_000);
    for spp in [1, 4] {
        let reference = render(&s, MethodKind::Brute, spp);
        let lc = render(&s, MethodKind::Lightcuts, spp);
        let e = report(
            &format!("lightcuts, cornell box, {spp} spp"),
            &lc,
            &reference,
        );
        assert!(e.relative_mse <= EPSILON * EPSILON, "{e:?}");
        // The share depends on which representatives the tree drew: one cut per pixel gave
        // 97.5–98.8 % within 2ε at 96² over seeds 1–4, four cuts per pixel 98.2–99.6 % over
        // seeds 1–3.
        let share = if spp == 1 { 0.97 } else { 0.98 };
        assert!(e.within_tolerance >= share, "{spp} spp: {e:?}");
        let rays = lc.stats.shadow_rays_per_pixel.mean / reference.stats.shadow_rays_per_pixel.mean;
        assert!(
            rays < 0.05,
            "lightcuts traces {:.1} % of brute force's rays",
            100.0 * rays
        );
    }
}

/// `scene` zoomed so that a `size`² image has the pixel footprint of a `full`² one.
fn zoomed(rel: &str, size: u32, full: u32, vpls: usize) -> Scene {
    let mut s = scene(rel, size, vpls);
    let half = (0.5 * s.camera.fov_y_deg).to_radians().tan() * size as f32 / full as f32;
    s.camera.fov_y_deg = 2.0 * half.atan().to_degrees();
    s
}

#[test]
fn md_lightcuts_matches_brute_force_on_the_cornell_box() {
    // MDLC shades a gather cluster at one representative sample (drawn by weight): unbiased,
    // but a pixel whose samples see different light keeps that sampling error until the cut
    // splits the cluster. Pixels as small as a 256² render's keep that below 2ε; a 96² image
    // of the whole box does not (84 % within 2ε there).
    let s = zoomed("cornell-box/cornell-box.toml", 96, 256, 10_000);
    let reference = render(&s, MethodKind::Brute, 4);
    let md = render(&s, MethodKind::MdLightcuts, 4);
    let lc = render(&s, MethodKind::Lightcuts, 4);
    let e = report(
        "md-lightcuts, cornell box (256² pixels), 4 spp",
        &md,
        &reference,
    );
    assert!(e.relative_mse <= EPSILON * EPSILON, "{e:?}");
    // A cluster whose representative is unlike its VPLs puts a whole region 2–4 % off: over
    // seeds 1–3 the share within 2ε was 91.6, 98.7 and 99.2 % (relative MSE 1.9–2.9e-4).
    assert!(e.within_tolerance >= 0.9, "{e:?}");
    let mean = |r: &Rendered| manylights::shading::luminance(r.image.mean()) as f64;
    assert!(
        (mean(&md) / mean(&reference) - 1.0).abs() < 0.01,
        "image means differ"
    );
    // The point of the method: one product cut per pixel instead of one cut per sample.
    let (md_cut, lc_cut) = (
        md.stats.cut_size_per_pixel.unwrap().mean,
        lc.stats.cut_size_per_pixel.unwrap().mean,
    );
    assert!(
        md_cut < 0.5 * lc_cut,
        "md-lightcuts {md_cut} vs lightcuts {lc_cut} pairs per pixel"
    );
}

#[test]
fn md_lightcuts_with_one_sample_is_lightcuts() {
    let s = scene("cornell-box/cornell-box.toml", 48, 3000);
    let md = render(&s, MethodKind::MdLightcuts, 1);
    let lc = render(&s, MethodKind::Lightcuts, 1);
    assert!(
        md.image == lc.image,
        "one gather point per pixel: the product cut is the lightcut"
    );
    assert_eq!(md.shadow_rays_per_pixel, lc.shadow_rays_per_pixel);
}

#[test]
fn cut_methods_on_the_analytic_scenes() {
    // Point light over a plane: the bounces lie in the plane and bound to zero, so both
    // methods evaluate the light alone, exactly.
    let s = scene("analytic/point-light.toml", 48, 2000);
    let reference = render(&s, MethodKind::Brute, 1);
    for (method, spp) in [(MethodKind::Lightcuts, 1), (MethodKind::MdLightcuts, 4)] {
        let r = render(&s, method, spp);
        let reference = if spp == 1 {
            reference.clone()
        } else {
            render(&s, MethodKind::Brute, spp)
        };
        let e = report(&format!("{method}, point light"), &r, &reference);
        assert!(e.mean_relative_error < 1e-5, "{e:?}");
        assert!(
            r.stats.shadow_rays_per_pixel.mean <= 1.0 * spp as f64 + 1e-9,
            "one ray per sample"
        );
    }
    // Square emitter over a plane: thousands of emitter VPLs, clustered (pixels of a 192²
    // image, for the reason given for the Cornell box).
    // The lamp's back hides the plane's centre: look beside it, across the falloff.
    let mut s = zoomed("analytic/area-light.toml", 48, 192, 20_000);
    s.camera.target = glam::Vec3::new(0.7, 0.45, 0.0);
    for (method, spp) in [(MethodKind::Lightcuts, 1), (MethodKind::MdLightcuts, 4)] {
        let reference = render(&s, MethodKind::Brute, spp);
        assert!(
            reference.image.pixels.iter().all(|p| p.x > 0.0),
            "every pixel sees the lit plane"
        );
        let r = render(&s, method, spp);
        assert!(r.stats.shadow_rays_per_pixel.mean >= 1.0);
        let e = report(&format!("{method}, area light"), &r, &reference);
        assert!(e.relative_mse <= EPSILON * EPSILON, "{e:?}");
        assert!(e.within_tolerance >= 0.99, "{method}: {e:?}");
    }
}

#[test]
fn lightcuts_cost_grows_sublinearly() {
    let cut = |n: usize| {
        let s = scene("cornell-box/cornell-box.toml", 64, n);
        render(&s, MethodKind::Lightcuts, 1)
            .stats
            .cut_size_per_pixel
            .unwrap()
            .mean
    };
    let (small, large) = (cut(10_000), cut(100_000));
    eprintln!("mean cut size: {small:.1} at 10k VPLs, {large:.1} at 100k");
    assert!(large < 2.0 * small, "{small} → {large}");
    assert!(large > small, "more VPLs need somewhat larger cuts");
}

#[test]
fn both_tree_builders_give_accurate_cuts() {
    let s = scene("cornell-box/cornell-box.toml", 64, 10_000);
    let reference = render(&s, MethodKind::Brute, 1);
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &s);
    for tree in [
        manylights::light_tree::Builder::Agglomerative,
        manylights::light_tree::Builder::TopDown,
    ] {
        let settings = RenderSettings {
            method: MethodKind::Lightcuts,
            cuts: CutParams {
                tree,
                ..Default::default()
            },
            ..Default::default()
        };
        let r = common::render(&s, tracer.as_ref(), &settings);
        let e = report(&format!("lightcuts, {tree} tree"), &r, &reference);
        assert!(
            e.relative_mse <= EPSILON * EPSILON && e.within_tolerance >= 0.97,
            "{tree}: {e:?}"
        );
    }
}
