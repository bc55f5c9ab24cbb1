//! The same scene, settings and seed give the same image, bit for bit, at any thread count.

mod common;

use manylights::config::{RenderSettings, SceneOverrides};

#[test]
fn same_image_at_one_and_two_threads() {
    let mut scene = common::load("cornell-box/cornell-box.toml");
    SceneOverrides {
        resolution: Some((48, 48)),
        vpls: Some(1500),
        ..Default::default()
    }
    .apply(&mut scene)
    .unwrap();
    for backend in common::backends() {
        // The geometry's tracer serves every case.
        let tracer = common::tracer(backend, &scene);
        // The last case has emission samples of its own (the light is in view).
        for (spp, emission_spp) in [(1, 1), (4, 1), (1, 64)] {
            let mut scene = scene.clone();
            scene.camera.emission_spp = emission_spp;
            let settings = RenderSettings {
                spp,
                ..common::brute()
            };
            let images: Vec<_> = [1, 2, 3]
                .into_iter()
                .map(|threads| {
                    common::on_threads(threads, || {
                        common::render(&scene, tracer.as_ref(), &settings)
                    })
                })
                .collect();
            assert!(images[0].image.mean().x > 0.01, "the image is lit");
            for other in &images[1..] {
                assert!(
                    common::bits(&images[0].image) == common::bits(&other.image),
                    "{backend}, spp {spp}, emission spp {emission_spp}: images differ"
                );
                assert_eq!(images[0].shadow_rays_per_pixel, other.shadow_rays_per_pixel);
            }
        }
    }
}

#[test]
fn seed_changes_the_image() {
    let mut scene = common::load("cornell-box/cornell-box.toml");
    SceneOverrides {
        resolution: Some((24, 24)),
        vpls: Some(500),
        ..Default::default()
    }
    .apply(&mut scene)
    .unwrap();
    let tracer = common::tracer(manylights::accel::Backend::Bvh, &scene);
    let a = common::render(&scene, tracer.as_ref(), &common::brute());
    scene.seed += 1;
    let b = common::render(&scene, tracer.as_ref(), &common::brute());
    assert_ne!(a.image, b.image);
}
