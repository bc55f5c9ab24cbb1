//! Matrix sampling-and-recovery against brute force and Lightcuts on the Cornell box, with the
//! same VPLs and gather points.
//!
//! The bar: relative MSE at most Lightcuts' at ε = 2 %, with shadow rays per pixel at
//! most 20 % of the mean cut size. Measured at 256², where a 1024-point slice covers the area
//! the defaults were chosen for (at 128² the same slices cover four times the area and the
//! clustering error doubles: relative MSE 4.4e-6 against Lightcuts' 2.0e-6).

mod common;

use manylights::config::RenderSettings;
use manylights::methods::{Diagnostics, MethodKind};
use manylights::render::Rendered;
use manylights::report::ImageError;
use manylights::scene::Scene;

fn scene(rel: &str, size: u32, vpls: usize) -> Scene {
    common::scene_at(rel, size, vpls)
}

fn render(s: &Scene, tracer: &dyn manylights::accel::Tracer, method: MethodKind) -> Rendered {
    common::render(
        s,
        tracer,
        &RenderSettings {
            method,
            ..Default::default()
        },
    )
}

#[test]
fn beats_lightcuts_on_the_cornell_box_with_a_fraction_of_the_rays() {
    let s = scene("cornell-box/cornell-box.toml", 256, 10_000);
    let tracer = common::tracer(manylights::accel::Backend::default_available(), &s);
    let brute = render(&s, tracer.as_ref(), MethodKind::Brute);
    let lc = render(&s, tracer.as_ref(), MethodKind::Lightcuts);
    let sr = render(&s, tracer.as_ref(), MethodKind::SamplingRecovery);
    let e_lc = ImageError::between(&lc.image, &brute.image, 0.04);
    let e_sr = ImageError::between(&sr.image, &brute.image, 0.04);
    let rays = sr.stats.shadow_rays_per_pixel.mean;
    let cut = sr.stats.cut_size_per_pixel.unwrap().mean;
    eprintln!(
        "cornell box 256²: sampling-recovery relative MSE {:.3e} ({:.1} rays/pixel, cut {cut:.0}, {:.1} %), lightcuts {:.3e} ({:.1} rays/pixel), brute force {:.0} rays/pixel",
        e_sr.relative_mse,
        rays,
        100.0 * rays / cut,
        e_lc.relative_mse,
        lc.stats.shadow_rays_per_pixel.mean,
        brute.stats.shadow_rays_per_pixel.mean
    );
    assert!(
        e_sr.relative_mse <= e_lc.relative_mse,
        "{e_sr:?} vs lightcuts {e_lc:?}"
    );
    assert!(rays <= 0.2 * cut, "{rays} rays/pixel for a cut of {cut}");
    // Diagnostics are there and make sense.
    let Diagnostics::SamplingRecovery(d) = &sr.stats.diagnostics else {
        panic!("sampling-recovery reports its diagnostics")
    };
    let slices = d.slices;
    assert_eq!(d.per_slice.len(), slices);
    assert!(slices >= 60, "{slices}");
    let fraction = d.mean_sampled_fraction;
    assert!(fraction > 0.05 && fraction < 0.3, "{fraction}");
}

#[test]
fn same_image_at_any_thread_count() {
    let s = scene("cornell-box/cornell-box.toml", 64, 2000);
    let tracer = common::tracer(manylights::accel::Backend::Bvh, &s);
    let images: Vec<Rendered> = [1, 2]
        .into_iter()
        .map(|t| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap();
            pool.install(|| render(&s, tracer.as_ref(), MethodKind::SamplingRecovery))
        })
        .collect();
    assert!(images[0].image == images[1].image);
    assert_eq!(
        images[0].shadow_rays_per_pixel,
        images[1].shadow_rays_per_pixel
    );
}

#[test]
fn exact_on_the_point_light_plane() {
    let s = scene("analytic/point-light.toml", 48, 2000);
    let tracer = common::tracer(manylights::accel::Backend::Bvh, &s);
    let brute = render(&s, tracer.as_ref(), MethodKind::Brute);
    let sr = render(&s, tracer.as_ref(), MethodKind::SamplingRecovery);
    let e = ImageError::between(&sr.image, &brute.image, 1e-4);
    assert!(e.within_tolerance > 0.9999, "{e:?}");
}

#[test]
fn debug_slices_image_is_written() {
    let dir = common::temp_dir("debug-slices");
    let out = dir.join("sr.exr");
    let png = dir.join("slices.png");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_manylights"))
        .args([
            "render",
            "--quiet",
            "--method",
            "sampling-recovery",
            "--resolution",
            "48x48",
            "--vpls",
            "500",
            "--backend",
            "bvh",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--debug-slices")
        .arg(&png)
        .arg(common::scene_path("cornell-box/cornell-box.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sr.json")).unwrap()).unwrap();
    assert_eq!(stats["method"], "sampling-recovery");
    assert!(
        stats["diagnostics"]["per_slice"][0]["cut"]
            .as_u64()
            .unwrap()
            > 0
    );
}
