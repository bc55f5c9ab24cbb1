//! Bad input gets a clear error naming the file (and line), or a warning — never a panic.
//! One test per class of mistake; the CLI is run as a user would run it.

mod common;

use std::path::Path;
use std::process::Command;

use manylights::accel::Backend;
use manylights::config::{RenderSettings, SceneOverrides};
use manylights::scene;

use common::quad::{CAMERA, LIGHT, QUAD, quad_scene, quad_scene_with, scene_dir};

/// Run `manylights render` on `scene`; returns (exit code, stderr).
fn cli_render(scene: &Path, extra: &[&str]) -> (i32, String) {
    let out = scene.with_file_name("out.exr");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_manylights"));
    cmd.args(["render", "--quiet", "--out"])
        .arg(&out)
        .arg(scene)
        .args(extra);
    if !extra.contains(&"--backend") {
        cmd.args(["--backend", "bvh"]);
    }
    let o = cmd.output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn load_err(scene: &Path) -> String {
    scene::load(scene).map(|_| ()).unwrap_err().to_string()
}

#[test]
fn missing_scene_file() {
    let (code, err) = cli_render(Path::new("/nonexistent/scene.toml"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("/nonexistent/scene.toml") && err.contains("No such file"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn missing_mesh_file() {
    let s = scene_dir(
        "missing-mesh",
        &[(
            "scene.toml",
            &format!("{CAMERA}{LIGHT}[[mesh]]\nfile = \"gone.obj\"\n"),
        )],
    );
    let e = load_err(&s);
    assert!(e.contains("gone.obj") && e.contains("No such file"), "{e}");
}

#[test]
fn malformed_toml() {
    let s = scene_dir(
        "bad-toml",
        &[(
            "scene.toml",
            &format!("{CAMERA}[[mesh]\nfile = \"q.obj\"\n"),
        )],
    );
    let e = load_err(&s);
    assert!(e.contains("scene.toml:6"), "{e}");
    let (code, err) = cli_render(&s, &[]);
    assert_eq!(code, 2);
    assert!(err.contains("scene.toml:6"), "{err}");
}

#[test]
fn malformed_obj() {
    let s = quad_scene_with(
        "bad-obj",
        CAMERA,
        LIGHT,
        "v 0 0 0\nv 1 0 0\nv 1 1\nf 1 2 3\n",
        "",
    );
    let e = load_err(&s);
    assert!(e.contains("q.obj:3") && e.contains("3 coordinates"), "{e}");
}

#[test]
fn malformed_mtl() {
    let s = scene_dir(
        "bad-mtl",
        &[
            ("m.mtl", "newmtl a\nKd 0.5 0.5 0.5\nKe 1 one 1\n"),
            ("q.obj", &format!("mtllib m.mtl\nusemtl a\n{QUAD}")),
            (
                "scene.toml",
                &format!("{CAMERA}[[mesh]]\nfile = \"q.obj\"\n"),
            ),
        ],
    );
    let e = load_err(&s);
    assert!(e.contains("m.mtl:3") && e.contains("'one'"), "{e}");
}

#[test]
fn no_emitters() {
    let s = quad_scene_with("dark", CAMERA, "", QUAD, "");
    let e = load_err(&s);
    assert!(e.contains("scene.toml") && e.contains("no light"), "{e}");
}

#[test]
fn nan_coordinates() {
    let s = quad_scene_with(
        "nan",
        CAMERA,
        LIGHT,
        "v 0 0 0\nv 1 0 0\nv 1 NaN 0\nf 1 2 3\n",
        "",
    );
    let e = load_err(&s);
    assert!(e.contains("q.obj:3") && e.contains("not finite"), "{e}");
    // NaN in the scene file itself.
    let cam = CAMERA.replace("fov = 40", "fov = nan");
    let s = quad_scene_with("nan-toml", &cam, LIGHT, QUAD, "");
    let e = load_err(&s);
    assert!(e.contains("fov"), "{e}");
    let light = LIGHT.replace("[1, 1, 1]", "[1, nan, 1]");
    let s = quad_scene_with("nan-light", CAMERA, &light, QUAD, "");
    let e = load_err(&s);
    assert!(e.contains("point light 1"), "{e}");
}

#[test]
fn degenerate_triangles_are_dropped_with_a_warning() {
    // One good triangle, one with a repeated vertex, one with three collinear vertices.
    let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\nf 1 2 4\n";
    let s = quad_scene_with("degenerate", CAMERA, LIGHT, obj, "");
    let scene = scene::load(&s).unwrap();
    assert_eq!(scene.triangles.len(), 1);
    let dropped: Vec<_> = scene
        .warnings
        .iter()
        .filter(|w| w.contains("dropped"))
        .collect();
    assert_eq!(dropped.len(), 1, "{:?}", scene.warnings);
    assert!(
        dropped[0].contains("q.obj") && dropped[0].contains("dropped 2 degenerate"),
        "{dropped:?}"
    );
    // Only degenerate triangles: an error, not an empty render.
    let s = quad_scene_with(
        "all-degenerate",
        CAMERA,
        LIGHT,
        "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
        "",
    );
    let e = load_err(&s);
    assert!(e.contains("no (non-degenerate) triangles"), "{e}");
}

#[test]
fn zero_vpls() {
    let s = quad_scene("zero-vpls", "[vpl]\ncount = 0\n");
    assert!(load_err(&s).contains("vpl.count must be in [1, 50000000]"));
    // And on the command line.
    let s = quad_scene("zero-vpls-cli", "");
    let (code, err) = cli_render(&s, &["--vpls", "0"]);
    assert_eq!(code, 2);
    assert!(err.contains("--vpls"), "{err}");
    let mut scene = scene::load(&s).unwrap();
    let e = SceneOverrides {
        vpls: Some(0),
        ..Default::default()
    }
    .apply(&mut scene)
    .unwrap_err();
    // The library names what is wrong, not a flag.
    assert!(e.to_string().contains("the VPL count must be in"), "{e}");
}

/// `render` of `scene` with `flag=value` exits 2 with a message naming the flag, for each of
/// `values`, and writes no image.
fn flag_refuses(scene: &Path, flag: &str, values: &[&str]) {
    for bad in values {
        let (code, err) = cli_render(scene, &[&format!("{flag}={bad}")]);
        assert_eq!(code, 2, "{bad}: {err}");
        assert!(err.contains(flag), "{bad}: {err}");
        assert!(!scene.with_file_name("out.exr").exists(), "{bad}");
    }
}

#[test]
fn bad_clamp_distances() {
    let s = quad_scene("clamp-cli", "");
    flag_refuses(&s, "--clamp-distance", &["-1", "nan", "inf", "x"]);
    let mut scene = scene::load(&s).unwrap();
    for bad in [-1.0, f32::NAN, f32::INFINITY] {
        let e = SceneOverrides {
            clamp_distance: Some(bad),
            ..Default::default()
        }
        .apply(&mut scene)
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("the clamping distance must be finite and ≥ 0"),
            "{e}"
        );
    }
    // A good one replaces the scene file's (here none) and is d_min.
    SceneOverrides {
        clamp_distance: Some(0.25),
        ..Default::default()
    }
    .apply(&mut scene)
    .unwrap();
    assert_eq!(scene.vpl.clamp_distance, Some(0.25));
    let tracer = common::tracer(Backend::Bvh, &scene);
    let shading = manylights::shading::Shading::new(&scene, tracer.as_ref());
    assert_eq!(shading.clamp_distance(), 0.25);
    assert!(shading.warning().is_none());
}

#[test]
fn bad_emission_spps() {
    let s = quad_scene("emission-cli", "");
    flag_refuses(&s, "--emission-spp", &["0", "1025", "-4", "x"]);
    let mut scene = scene::load(&s).unwrap();
    let e = SceneOverrides {
        emission_spp: Some(0),
        ..Default::default()
    }
    .apply(&mut scene)
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("the emitted light's samples per pixel must be in"),
        "{e}"
    );
    // In the scene file: a clear error naming the key, and nothing written.
    let text = std::fs::read_to_string(&s).unwrap();
    let bad = s.with_file_name("bad-emission.toml");
    std::fs::write(
        &bad,
        text.replace("[camera]\n", "[camera]\nemission_spp = 0\n"),
    )
    .unwrap();
    assert!(
        load_err(&bad).contains("emission_spp must be in"),
        "{}",
        load_err(&bad)
    );
    let (code, err) = cli_render(&bad, &[]);
    assert_ne!(code, 0);
    assert!(err.contains("emission_spp"), "{err}");
}

#[test]
fn camera_seeing_nothing_warns_and_writes_black() {
    // The camera looks away from the quad.
    let cam = CAMERA.replace("target = [0.5, 0.5, 0]", "target = [0.5, 0.5, 6]");
    let s = quad_scene_with("blind", &cam, LIGHT, QUAD, "");
    let scene = scene::load(&s).unwrap();
    let tracer = common::tracer(Backend::Bvh, &scene);
    let r = common::render(&scene, tracer.as_ref(), &common::brute());
    assert!(r.image.pixels.iter().all(|p| *p == glam::Vec3::ZERO));
    assert!(
        r.stats
            .warnings
            .iter()
            .any(|w| w.contains("no primary ray hit")),
        "{:?}",
        r.stats.warnings
    );
    let (code, err) = cli_render(&s, &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: no primary ray hit"), "{err}");
}

#[test]
fn impossible_parameters() {
    let s = quad_scene("params", "");
    for (args, needle) in [
        (&["--spp", "0"][..], "--spp"),
        (&["--threads", "0"][..], "--threads"),
        (&["--resolution", "0x5"][..], "--resolution"),
        (&["--resolution", "big"][..], "WIDTHxHEIGHT"),
        (&["--max-depth", "0"][..], "--max-depth"),
        (&["--backend", "optix"][..], "--backend"),
        (
            &["--method", "magic"][..],
            "possible values: brute, lightcuts",
        ),
        (
            &["--method", "sampling-recovery", "--alpha", "0"][..],
            "--alpha",
        ),
        (
            &["--method", "sampling-recovery", "--sample-rate", "2"][..],
            "--sample-rate",
        ),
        (
            &["--method", "lightcuts", "--epsilon", "0"][..],
            "--epsilon",
        ),
    ] {
        let (code, err) = cli_render(&s, args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // The same ranges hold for settings built in code; the errors name the field.
    let mut settings = RenderSettings::default();
    settings.recovery.alpha = 0.0;
    let e = settings.check().unwrap_err().to_string();
    assert!(
        e.contains("sampling-recovery: alpha must be in (0, 1), got 0"),
        "{e}"
    );
    settings.recovery.alpha = f32::NAN;
    assert!(settings.check().is_err(), "NaN is out of every range");
    settings = RenderSettings::default();
    settings.recovery.validation_batch = 0;
    let e = settings.check().unwrap_err().to_string();
    assert!(e.contains("validation_batch must be in [1, 65536]"), "{e}");
}

#[test]
fn unwritable_output_is_an_error_not_a_panic() {
    let s = quad_scene("unwritable", "");
    let o = Command::new(env!("CARGO_BIN_EXE_manylights"))
        .args([
            "render",
            "--quiet",
            "--backend",
            "bvh",
            "--out",
            "/proc/nope/out.exr",
        ])
        .arg(&s)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/proc/nope"), "{err}");
}
