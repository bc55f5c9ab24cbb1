//! Matrix Row-Column Sampling against brute force with the same VPLs and gather points, and
//! against the area-light plane's closed form.

mod common;

use common::CountingTracer;
use manylights::accel::Backend;
use manylights::config::{MrcsParams, RenderSettings};
use manylights::methods::{Diagnostics, MethodKind};
use manylights::render::Rendered;
use manylights::report::ImageError;
use manylights::scene::Scene;

fn render(s: &Scene, tracer: &CountingTracer, method: MethodKind, mrcs: MrcsParams) -> Rendered {
    tracer.take();
    let r = common::render(
        s,
        tracer,
        &RenderSettings {
            method,
            mrcs,
            ..Default::default()
        },
    );
    if method == MethodKind::Mrcs {
        common::check_ray_accounting(&r, tracer.take());
    }
    r
}

#[test]
fn one_cluster_per_vpl_is_brute_force() {
    // Every VPL its own cluster: each is its own representative with weight 1, so the image is
    // brute force's up to the order of the f64 sums; the rays are brute force's plus the rows'.
    let s = common::scene_at("cornell-box/cornell-box.toml", 32, 400);
    let tracer = CountingTracer::new(common::tracer(Backend::default_available(), &s));
    let brute = render(&s, &tracer, MethodKind::Brute, MrcsParams::default());
    let params = MrcsParams {
        rows: 100,
        clusters: 1_000_000,
        ..Default::default()
    };
    let m = render(&s, &tracer, MethodKind::Mrcs, params);
    let e = ImageError::between(&m.image, &brute.image, 1e-6);
    eprintln!(
        "mrcs, a cluster per VPL: relative MSE {:.3e}",
        e.relative_mse
    );
    assert!(e.relative_mse <= 1e-10, "{e:?}");
    let Diagnostics::Mrcs(d) = &m.stats.diagnostics else {
        panic!("MRCS reports MRCS diagnostics")
    };
    assert_eq!(d.clusters, m.stats.vpls);
    // The matrix rays are brute force's rays at the rows (one gather point per pixel).
    let rows: Vec<usize> = d.row_pixels.iter().map(|&p| p as usize).collect();
    assert_eq!(rows.len(), 100);
    let at_rows: u64 = rows.iter().map(|&p| brute.shadow_rays_per_pixel[p]).sum();
    assert_eq!(m.stats.rays.matrix, at_rows);
    assert_eq!(m.stats.rays.shadow, brute.stats.rays.shadow + at_rows);
}

#[test]
fn default_settings_on_the_cornell_box() {
    // 64² and 10k VPLs keep the brute-force reference quick; 300 rows then sample 7 % of the
    // 4096 gather points.
    let s = common::scene_at("cornell-box/cornell-box.toml", 64, 10_000);
    let tracer = CountingTracer::new(common::tracer(Backend::default_available(), &s));
    let brute = render(&s, &tracer, MethodKind::Brute, MrcsParams::default());
    let runs: Vec<Rendered> = [1, 2]
        .into_iter()
        .map(|threads| {
            common::on_threads(threads, || {
                render(&s, &tracer, MethodKind::Mrcs, MrcsParams::default())
            })
        })
        .collect();
    let m = &runs[0];
    let e = ImageError::between(&m.image, &brute.image, 0.04);
    eprintln!(
        "mrcs, cornell box 64², 10k VPLs: relative MSE {:.3e}, mean relative error {:.4}, {:.1} % within 4 %, {:.1} shadow rays/pixel ({:.1} of them matrix rays; brute force {:.1})",
        e.relative_mse,
        e.mean_relative_error,
        100.0 * e.within_tolerance,
        m.stats.shadow_rays_per_pixel.mean,
        m.stats.rays.matrix as f64 / 4096.0,
        brute.stats.shadow_rays_per_pixel.mean
    );
    assert!(e.relative_mse <= 1e-4, "{e:?}");
    assert_eq!(m.stats.nonfinite_pixels, 0);
    assert!(m.image.pixels.iter().all(|p| p.is_finite()));
    assert!(m.stats.rays.matrix > 0);
    // The same EXR at one and two threads.
    let dir = common::temp_dir("mrcs-threads");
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
    let m = render(&s, &tracer, MethodKind::Mrcs, MrcsParams::default());
    let (mean, worst, n) = common::area_light_errors(&s, &m.image);
    eprintln!("mrcs, area light: {n} pixels, mean relative error {mean:.4}, worst {worst:.4}");
    assert!(n > 1000, "{n} pixels compared");
    assert!(mean < 0.01, "mean relative error {mean}");
    assert!(worst < 0.03, "worst relative error {worst}");
}

#[test]
fn command_line_flags_are_checked_and_matrix_rays_reported() {
    let bin = env!("CARGO_BIN_EXE_manylights");
    // A bad value is an error before the (missing) scene is read.
    for (flag, value) in [("--rows", "0"), ("--clusters", "0"), ("--rows", "10001")] {
        let o = std::process::Command::new(bin)
            .args([
                "render",
                "/nonexistent/scene.toml",
                "--method",
                "mrcs",
                flag,
                value,
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(err.contains(flag) && !err.contains("nonexistent"), "{err}");
    }
    let dir = common::temp_dir("mrcs-cli");
    let out = dir.join("m.exr");
    let o = std::process::Command::new(bin)
        .args([
            "render",
            "--quiet",
            "--method",
            "mrcs",
            "--resolution",
            "24x24",
        ])
        .args([
            "--vpls",
            "300",
            "--rows",
            "20",
            "--clusters",
            "50",
            "--backend",
            "bvh",
        ])
        .arg("--out")
        .arg(&out)
        .arg(common::scene_path("cornell-box/cornell-box.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m.json")).unwrap()).unwrap();
    assert_eq!(stats["method"], "mrcs");
    let (shadow, matrix) = (
        stats["rays"]["shadow"].as_u64().unwrap(),
        stats["rays"]["matrix"].as_u64().unwrap(),
    );
    assert!(matrix > 0 && matrix < shadow, "{matrix} of {shadow}");
    assert_eq!(stats["diagnostics"]["rows"], 20);
    assert_eq!(stats["diagnostics"]["clusters"], 50);
}
