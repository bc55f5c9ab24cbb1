//! Brute force against closed forms: a diffuse plane under a point light and under a parallel
//! square emitter. Both scenes are flat, so bounced light cannot reach the plane again and the
//! closed forms are the whole answer.

mod common;

use std::f64::consts::PI;

use glam::{DVec3, Vec3};

#[test]
fn point_light_over_plane_matches_closed_form() {
    let scene = common::load("analytic/point-light.toml");
    for backend in common::backends() {
        let tracer = common::tracer(backend, &scene);
        let r = common::render(&scene, tracer.as_ref(), &common::brute());
        let (mut worst, mut checked) = (0.0f64, 0);
        for y in 0..scene.camera.height {
            for x in 0..scene.camera.width {
                let Some(p) = common::plane_point(&scene, x, y, 0.0) else {
                    continue;
                };
                // L = k_d/π · I · cos θ / d² with cos θ = h/d, h = 1.
                let d = (DVec3::new(0.0, 0.0, 1.0) - p).length();
                let expected = 0.5 / PI * 1.0 / (d * d * d);
                let got = r.image.get(x, y).x as f64;
                worst = worst.max((got - expected).abs() / expected);
                checked += 1;
            }
        }
        eprintln!("{backend}: point light, {checked} pixels, worst relative error {worst:.2e}");
        assert!(checked > 3000, "{checked}");
        // Every VPL that reaches the plane is the light itself (the bounces are coplanar), so
        // the sum is exact up to float rounding and one displacement: gather points closer
        // than twice their ray offset (2 · 256 · 2⁻²⁴ · 1.2 ≈ 3.7e-5) to an edge of their
        // triangle, here the quad's diagonal, are moved inside by that much (shading.rs),
        // which changes 1/d³ by up to 3 · 3.7e-5 ≈ 1.1e-4. Far inside the 1 % target.
        assert!(worst < 1.5e-4, "{backend}: worst relative error {worst}");
    }
}

#[test]
fn area_light_over_plane_matches_closed_form() {
    let scene = common::load("analytic/area-light.toml");
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &scene);
    let r = common::render(&scene, tracer.as_ref(), &common::brute());
    let (mean, worst, n) = common::area_light_errors(&scene, &r.image);
    eprintln!("area light: {n} pixels, mean relative error {mean:.4}, worst {worst:.4}");
    // 40,000 VPLs (about 28,600 on the lamp, the rest bounces that cannot reach the plane):
    // Monte Carlo noise of a few tenths of a percent per pixel.
    assert!(mean < 0.01, "mean relative error {mean}");
    assert!(worst < 0.03, "worst relative error {worst}");
    assert!(n > 1000, "{n} pixels compared");
    // The lamp's back is black and hides the brightest part of the plane from the camera.
    assert_eq!(r.image.get(24, 24), Vec3::ZERO);
}

/// The Cornell box at 1/100000 of its size renders the same image: radiance does not depend on
/// the scene's units (emitter areas and inverse squared distances cancel), and neither tracer
/// may depend on them either.
#[test]
fn cornell_box_is_scale_invariant() {
    use manylights::config::SceneOverrides;
    let overrides = SceneOverrides {
        resolution: Some((40, 40)),
        vpls: Some(1500),
        ..Default::default()
    };
    let mut big = common::load("cornell-box/cornell-box.toml");
    let mut tiny = common::load("cornell-box/cornell-box-tiny.toml");
    overrides.apply(&mut big).unwrap();
    overrides.apply(&mut tiny).unwrap();
    for backend in common::backends() {
        let a = common::render(
            &big,
            common::tracer(backend, &big).as_ref(),
            &common::brute(),
        );
        let b = common::render(
            &tiny,
            common::tracer(backend, &tiny).as_ref(),
            &common::brute(),
        );
        let e = manylights::report::ImageError::between(&b.image, &a.image, 1e-3);
        eprintln!(
            "{backend}: tiny vs full-size Cornell box: relative MSE {:.2e}, {:.2} % within 0.1 %",
            e.relative_mse,
            100.0 * e.within_tolerance
        );
        assert!(e.relative_mse < 1e-6, "{backend}: {e:?}");
        assert!(e.within_tolerance > 0.99, "{backend}: {e:?}");
    }
}
