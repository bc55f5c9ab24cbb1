//! LightSlice against brute force with the same VPLs and gather points, and against the
//! area-light plane's closed form.

mod common;

use common::CountingTracer;
use manylights::accel::Backend;
use manylights::config::{LightSliceParams, RenderSettings};
use manylights::methods::{Diagnostics, MethodKind};
use manylights::render::Rendered;
use manylights::report::ImageError;
use manylights::scene::Scene;

fn render(
    s: &Scene,
    tracer: &CountingTracer,
    method: MethodKind,
    lightslice: LightSliceParams,
) -> Rendered {
    tracer.take();
    let r = common::render(
        s,
        tracer,
        &RenderSettings {
            method,
            lightslice,
            ..Default::default()
        },
    );
    if method == MethodKind::LightSlice {
        common::check_ray_accounting(&r, tracer.take());
    }
    r
}

/// The slices a LightSlice render made.
fn slices(r: &Rendered) -> usize {
    match &r.stats.diagnostics {
        Diagnostics::LightSlice(d) => d.slices,
        d => panic!("not LightSlice's diagnostics: {d:?}"),
    }
}

#[test]
fn one_cluster_per_vpl_in_every_slice_is_brute_force() {
    // Every VPL its own cluster in every slice: each is its own representative with weight 1,
    // so the image is brute force's up to the order of the f64 sums; the rays are brute
    // force's plus the seed rows'.
    let s = common::scene_at("cornell-box/cornell-box.toml", 32, 400);
    let tracer = CountingTracer::new(common::tracer(Backend::default_available(), &s));
    let brute = render(&s, &tracer, MethodKind::Brute, LightSliceParams::default());
    let params = LightSliceParams {
        slices: 40,
        slice_budget: 1_000_000,
        ..Default::default()
    };
    let ls = render(&s, &tracer, MethodKind::LightSlice, params);
    let e = ImageError::between(&ls.image, &brute.image, 1e-6);
    eprintln!(
        "lightslice, a cluster per VPL: relative MSE {:.3e}",
        e.relative_mse
    );
    assert!(e.relative_mse <= 1e-10, "{e:?}");
    let Diagnostics::LightSlice(d) = &ls.stats.diagnostics else {
        panic!("LightSlice reports LightSlice diagnostics")
    };
    let slices = &d.per_slice;
    assert!(slices.len() <= 40 && slices.len() >= 20, "{}", slices.len());
    let mut seeds = 0;
    for slice in slices {
        assert_eq!(slice.clusters, ls.stats.vpls);
        // A seed row's rays are brute force's at its pixel (one gather point per pixel).
        let pixel = slice.seed_pixel as usize;
        assert_eq!(slice.seed_rays, brute.shadow_rays_per_pixel[pixel]);
        seeds += brute.shadow_rays_per_pixel[pixel];
    }
    assert_eq!(ls.stats.rays.matrix, seeds);
    assert_eq!(ls.stats.rays.shadow, brute.stats.rays.shadow + seeds);
}

#[test]
fn default_settings_on_the_cornell_box() {
    // 80² and 10k VPLs keep the brute-force reference quick: about 21 gather points in each
    // of the (at most) 300 slices.
    let s = common::scene_at("cornell-box/cornell-box.toml", 80, 10_000);
    let tracer = CountingTracer::new(common::tracer(Backend::default_available(), &s));
    let brute = render(&s, &tracer, MethodKind::Brute, LightSliceParams::default());
    let runs: Vec<Rendered> = [1, 2]
        .into_iter()
        .map(|threads| {
            common::on_threads(threads, || {
                render(
                    &s,
                    &tracer,
                    MethodKind::LightSlice,
                    LightSliceParams::default(),
                )
            })
        })
        .collect();
    let ls = &runs[0];
    let e = ImageError::between(&ls.image, &brute.image, 0.04);
    let pixels = (s.camera.width * s.camera.height) as f64;
    eprintln!(
        "lightslice, cornell box 80², 10k VPLs: relative MSE {:.3e}, mean relative error {:.4}, {:.1} % within 4 %, {:.1} shadow rays/pixel ({:.1} of them matrix rays; brute force {:.1}), {} slices",
        e.relative_mse,
        e.mean_relative_error,
        100.0 * e.within_tolerance,
        ls.stats.shadow_rays_per_pixel.mean,
        ls.stats.rays.matrix as f64 / pixels,
        brute.stats.shadow_rays_per_pixel.mean,
        slices(ls)
    );
    assert!(e.relative_mse <= 1e-4, "{e:?}");
    assert_eq!(ls.stats.nonfinite_pixels, 0);
    assert!(ls.image.pixels.iter().all(|p| p.is_finite()));
    let slices = slices(ls);
    assert!((200..=300).contains(&slices), "{slices} slices");
    // The same EXR at one and two threads.
    let dir = common::temp_dir("lightslice-threads");
    let files: Vec<Vec<u8>> = runs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let path = dir.join(format!("{i}.exr"));
            manylights::output::write_exr(&path, &r.image).unwrap();
            std::fs::read(&path).unwrap()
        })
        .collect();
    assert!(common::bits(&runs[0].image) == common::bits(&runs[1].image));
    assert!(files[0] == files[1], "the EXRs differ");
    assert_eq!(runs[0].shadow_rays_per_pixel, runs[1].shadow_rays_per_pixel);
}

#[test]
fn area_light_plane_matches_the_closed_form() {
    let s = common::load("analytic/area-light.toml");
    let tracer = CountingTracer::new(common::tracer(Backend::default_available(), &s));
    let ls = render(
        &s,
        &tracer,
        MethodKind::LightSlice,
        LightSliceParams::default(),
    );
    let (mean, worst, n) = common::area_light_errors(&s, &ls.image);
    eprintln!(
        "lightslice, area light: {n} pixels, mean relative error {mean:.4}, worst {worst:.4}"
    );
    assert!(n > 1000, "{n} pixels compared");
    assert!(mean < 0.01, "mean relative error {mean}");
    assert!(worst < 0.03, "worst relative error {worst}");
}

#[test]
fn command_line_flags_are_checked_and_slices_drawn() {
    let bin = env!("CARGO_BIN_EXE_manylights");
    // A bad value is an error before the (missing) scene is read.
    for (flag, value) in [
        ("--slices", "0"),
        ("--slice-budget", "0"),
        ("--slices", "10001"),
    ] {
        let o = std::process::Command::new(bin)
            .args([
                "render",
                "/nonexistent/scene.toml",
                "--method",
                "lightslice",
                flag,
                value,
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(err.contains(flag) && !err.contains("nonexistent"), "{err}");
    }
    let dir = common::temp_dir("lightslice-cli");
    let out = dir.join("ls.exr");
    let png = dir.join("slices.png");
    let o = std::process::Command::new(bin)
        .args([
            "render",
            "--quiet",
            "--method",
            "lightslice",
            "--resolution",
            "24x24",
        ])
        .args([
            "--vpls",
            "300",
            "--slices",
            "12",
            "--slice-budget",
            "40",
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
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("ls.json")).unwrap()).unwrap();
    assert_eq!(stats["method"], "lightslice");
    let (shadow, matrix) = (
        stats["rays"]["shadow"].as_u64().unwrap(),
        stats["rays"]["matrix"].as_u64().unwrap(),
    );
    assert!(matrix > 0 && matrix < shadow, "{matrix} of {shadow}");
    let d = &stats["diagnostics"];
    assert!(d["slices"].as_u64().unwrap() <= 12);
    assert!(d["per_slice"][0]["clusters"].as_u64().unwrap() <= 40);
}
