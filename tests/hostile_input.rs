//! Hostile and unlucky input (issue 12, items 3 to 7): hangs, lost outputs, values that cannot
//! give a finite image, memory, and the smaller cases. Each test holds the reproducer (a file
//! under `tests/fixtures/hostile/`, or one made here) and the error or image expected.

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use glam::Vec3;
use manylights::accel::Backend;
use manylights::config::RenderSettings;
use manylights::film::Image;
use manylights::memory::Estimate;
use manylights::methods::MethodKind;
use manylights::shading::Shading;
use manylights::{output, scene};

use common::quad::{CAMERA, LIGHT, QUAD, quad_scene, scene_dir};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/hostile")
        .join(name)
}

/// Run the CLI with `args`, killing it after `timeout`; returns (exit code, stdout, stderr).
fn cli_within(args: &[&str], timeout: Duration) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_manylights"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > timeout {
            child.kill().unwrap();
            let _ = child.wait();
            panic!("manylights {args:?} still running after {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn cli(args: &[&str]) -> (i32, String, String) {
    cli_within(args, Duration::from_secs(120))
}

/// `manylights render --quiet --backend bvh --max-memory 4G <scene> <extra…>`, writing beside
/// the scene unless `extra` has `--out`.
fn render(scene: &Path, extra: &[&str]) -> (i32, String, String) {
    let out = scene.with_file_name("out.exr");
    let mut args = vec![
        "render",
        "--quiet",
        "--backend",
        "bvh",
        "--max-memory",
        "4G",
    ];
    args.push(scene.to_str().unwrap());
    if !extra.contains(&"--out") {
        args.extend(["--out", out.to_str().unwrap()]);
    }
    args.extend_from_slice(extra);
    cli(&args)
}

fn load_err(scene: &Path) -> String {
    scene::load(scene).map(|_| ()).unwrap_err().to_string()
}

fn mkfifo(path: &Path) {
    let _ = std::fs::remove_file(path);
    let ok = Command::new("mkfifo").arg(path).status().unwrap().success();
    assert!(ok, "mkfifo {}", path.display());
}

/// A binary little-endian PLY: `header_elements` before the vertex and face elements, then a
/// triangle.
fn binary_ply(extra_elements: &str) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\n{extra_elements}element vertex 3\nproperty float x\n\
         property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in p {
            b.extend(c.to_le_bytes());
        }
    }
    b.push(3);
    for i in [0i32, 1, 2] {
        b.extend(i.to_le_bytes());
    }
    b
}

fn ply_scene(name: &str, file: &str, bytes: &[u8]) -> common::TempFile {
    let toml = format!(
        "{CAMERA}{LIGHT}[[mesh]]\nfile = \"{file}\"\n[mesh.material]\nkd = [0.5, 0.5, 0.5]\n"
    );
    scene_dir(name, &[(file, bytes), ("scene.toml", toml.as_bytes())])
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

// ---- 3. Hangs ------------------------------------------------------------------------------

#[test]
fn ply_element_without_properties_is_refused_at_once() {
    // Before: 2⁶⁴ − 1 items of nothing were "read" one by one, forever (1e10 took 20 s).
    for count in ["18446744073709551615", "10000000000"] {
        let ply = binary_ply(&format!("element junk {count}\n"));
        let s = ply_scene("ply-no-properties", "m.ply", &ply);
        let t = Instant::now();
        let e = load_err(&s);
        assert!(
            e.contains("m.ply:3") && e.contains("'junk' declares") && e.contains("no properties"),
            "{e}"
        );
        assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    }
    // An element with properties and no items is fine, and so is the triangle.
    let ply = binary_ply("element junk 0\n");
    let scene = scene::load(&ply_scene("ply-empty-element", "m.ply", &ply)).unwrap();
    assert_eq!(scene.triangles.len(), 1);
}

#[test]
fn fifo_as_scene_mesh_or_material_is_refused_without_blocking() {
    let d = common::temp_dir("fifo");
    // The scene file itself.
    let fifo = d.join("scene-fifo.toml");
    mkfifo(&fifo);
    let (code, _, err) = cli_within(
        &[
            "render",
            "--quiet",
            "--backend",
            "bvh",
            fifo.to_str().unwrap(),
        ],
        Duration::from_secs(20),
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("scene-fifo.toml") && err.contains("FIFO"),
        "{err}"
    );
    // A mesh named by the scene, and a material library named by the mesh.
    mkfifo(&d.join("mesh.obj"));
    mkfifo(&d.join("lib.mtl"));
    std::fs::write(d.join("q.obj"), format!("mtllib lib.mtl\n{QUAD}")).unwrap();
    for (mesh, needle) in [("mesh.obj", "mesh.obj"), ("q.obj", "lib.mtl")] {
        let toml = d.join(format!("via-{mesh}.toml"));
        std::fs::write(
            &toml,
            format!("{CAMERA}{LIGHT}[[mesh]]\nfile = \"{mesh}\"\n"),
        )
        .unwrap();
        let (code, _, err) = cli_within(
            &[
                "render",
                "--quiet",
                "--backend",
                "bvh",
                toml.to_str().unwrap(),
            ],
            Duration::from_secs(20),
        );
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains(needle) && err.contains("not a regular file"),
            "{err}"
        );
    }
    // A device never ends: refused too.
    let e = load_err(Path::new("/dev/zero"));
    assert!(e.contains("a device"), "{e}");
}

// ---- 4. Outputs never lost -----------------------------------------------------------------

#[test]
fn two_outputs_with_one_path_are_an_error_before_rendering() {
    let s = quad_scene("same-path", "");
    let d = s.parent().unwrap();
    let exr = d.join("x.exr");
    std::fs::write(&exr, b"previous render").unwrap();
    let x = exr.to_str().unwrap();
    let dotted = format!("{}/./x.exr", d.display());
    for (flag, value) in [
        ("--png", x),
        ("--stats", x),
        ("--heatmap", x),
        ("--png", dotted.as_str()),
    ] {
        let (code, _, err) = render(&s, &["--out", x, flag, value]);
        assert_eq!(code, 2, "{flag}: {err}");
        assert!(
            err.contains("same file") && err.contains(flag),
            "{flag}: {err}"
        );
        assert_eq!(std::fs::read(&exr).unwrap(), b"previous render", "{flag}");
    }
    // The cut heatmap (<heatmap stem>-cut.png) is an output too.
    let heat = d.join("h.png");
    let cut = d.join("h-cut.png");
    let (code, _, err) = render(
        &s,
        &[
            "--out",
            x,
            "--heatmap",
            heat.to_str().unwrap(),
            "--png",
            cut.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("cut-size heatmap"), "{err}");
}

#[test]
fn a_bad_output_folder_fails_before_any_work() {
    let s = quad_scene("bad-folder", "");
    let d = s.parent().unwrap();
    let exr = d.join("fresh.exr");
    let file = d.join("a-file");
    std::fs::write(&file, b"not a folder").unwrap();
    let under_file = file.join("x.png");
    for png in [Path::new("/proc/nope/x.png"), under_file.as_path(), d] {
        let _ = std::fs::remove_file(&exr);
        let (code, _, err) = render(
            &s,
            &[
                "--out",
                exr.to_str().unwrap(),
                "--png",
                png.to_str().unwrap(),
            ],
        );
        assert_eq!(code, 2, "{}: {err}", png.display());
        assert!(!err.contains("panicked"), "{err}");
        // Nothing was rendered: the EXR was not written.
        assert!(!exr.exists(), "{}: {err}", png.display());
    }
    // A missing folder that can be created is created.
    let deep = d.join("new/folder/x.png");
    let _ = std::fs::remove_dir_all(d.join("new"));
    let (code, _, err) = render(
        &s,
        &[
            "--out",
            exr.to_str().unwrap(),
            "--png",
            deep.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(deep.exists() && exr.exists());
}

#[test]
fn a_pipe_or_a_device_is_written_in_place_not_replaced() {
    // As `--stats /dev/null` once did as root: a rename over the device left a plain file.
    use std::os::unix::fs::FileTypeExt;
    let d = common::temp_dir("fifo");
    let fifo = d.join("stats.fifo");
    let _ = std::fs::remove_file(&fifo);
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(&fifo).unwrap())
    };
    output::write_json(&fifo, &serde_json::json!({"a": 1})).unwrap();
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo(),
        "the pipe was replaced"
    );
    assert_eq!(reader.join().unwrap(), b"{\n  \"a\": 1\n}\n");
}

#[test]
fn outputs_are_replaced_whole_or_not_at_all() {
    let d = common::temp_dir("atomic");
    let target = d.join("image.exr");
    std::fs::write(&target, b"the previous 28 MB render").unwrap();
    // A write that fails half-way (as a crash would) leaves the previous file.
    let e = output::write_atomic(&target, |w| {
        w.write_all(b"half an ima").unwrap();
        Err::<(), _>(manylights::error::Error::Param("interrupted".into()))
    });
    assert!(e.is_err());
    assert_eq!(
        std::fs::read(&target).unwrap(),
        b"the previous 28 MB render"
    );
    // A finished write replaces it; no temporary file is left either way.
    let mut image = Image::new(2, 2);
    image.pixels[1] = Vec3::new(1.0, 2.0, 3.0);
    output::write_exr(&target, &image).unwrap();
    assert_eq!(output::read_exr(&target).unwrap(), image);
    output::write_json(&d.join("stats.json"), &serde_json::json!({"a": 1})).unwrap();
    output::write_png(&d.join("image.png"), &image, 0.0).unwrap();
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
    assert_eq!(
        std::fs::read_to_string(d.join("stats.json")).unwrap(),
        "{\n  \"a\": 1\n}\n"
    );
}

// ---- 5. Values that cannot give a finite image --------------------------------------------

#[test]
fn an_albedo_of_1e30_is_refused_with_its_line() {
    let d = common::temp_dir("bright-albedo");
    for f in ["bright.obj", "bright.mtl"] {
        std::fs::copy(fixture(f), d.join(f)).unwrap();
    }
    std::fs::write(
        d.join("scene.toml"),
        format!("{CAMERA}{LIGHT}[[mesh]]\nfile = \"bright.obj\"\n"),
    )
    .unwrap();
    let e = load_err(&d.join("scene.toml"));
    assert!(
        e.contains("bright.mtl:3") && e.contains("Kd component 1e30"),
        "{e}"
    );
    // The same in the scene file's material.
    let s = quad_scene("bright-toml", "[mesh.material]\nkd = [1e30, 0.5, 0.5]\n");
    let e = load_err(&s);
    assert!(
        e.contains("scene.toml") && e.contains("Kd component 1e30"),
        "{e}"
    );
    // Just above 1 is accepted with a warning, as before.
    let s = quad_scene("albedo-1.2", "[mesh.material]\nkd = [1.2, 0.5, 0.5]\n");
    let scene = scene::load(&s).unwrap();
    assert!(
        scene.warnings.iter().any(|w| w.contains("exceeds 1")),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn lights_too_bright_for_f32_are_refused_naming_the_light() {
    // Before: intensity 1e38 blacked out 474 of 1024 pixels, exit 0.
    let light = LIGHT.replace("[1, 1, 1]", "[1e38, 1e38, 1e38]");
    let toml = format!("{CAMERA}{light}[[mesh]]\nfile = \"q.obj\"\n");
    let s = scene_dir(
        "bright-point",
        &[("q.obj", QUAD.as_bytes()), ("scene.toml", toml.as_bytes())],
    );
    let (code, _, err) = render(&s, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("point light 1") && err.contains("not be finite"),
        "{err}"
    );
    // An area light: the Cornell box's lamp at Ke 1e30 names its material and file.
    let d = common::temp_dir("bright-lamp");
    let box_dir = common::scene_path("cornell-box");
    for f in ["room.obj", "blocks.obj", "cornell-box.toml"] {
        std::fs::copy(box_dir.join(f), d.join(f)).unwrap();
    }
    let mtl = std::fs::read_to_string(box_dir.join("cornell-box.mtl")).unwrap();
    std::fs::write(
        d.join("cornell-box.mtl"),
        mtl.replace("Ke 17 12 4", "Ke 1e30 1e30 1e30"),
    )
    .unwrap();
    let scene = scene::load(&d.join("cornell-box.toml")).unwrap();
    let tracer = common::tracer(Backend::Bvh, &scene);
    let d_min = Shading::new(&scene, tracer.as_ref()).clamp_distance();
    let e = scene.check_radiance(d_min).unwrap_err().to_string();
    assert!(
        e.contains("material 'light'") && e.contains("room.obj"),
        "{e}"
    );
    // And the renderer refuses it before any work.
    let r = manylights::render::render_scene(&scene, tracer.as_ref(), &common::brute());
    assert_eq!(r.map(|_| ()).unwrap_err().to_string(), e);
}

#[test]
fn shipped_scenes_are_far_from_the_radiance_limit() {
    // The bound of `Scene::radiance_bound` on every scene in scenes/: at most 1e10, 23 orders
    // of magnitude below the limit, so the check refuses nothing reasonable.
    let mut checked = 0;
    for dir in std::fs::read_dir(common::scene_path("")).unwrap() {
        for f in std::fs::read_dir(dir.unwrap().path()).unwrap() {
            let path = f.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let scene = scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
                let tracer = common::tracer(Backend::Bvh, &scene);
                let d_min = Shading::new(&scene, tracer.as_ref()).clamp_distance();
                let b = scene.radiance_bound(d_min);
                assert!(b.peak < 1e10, "{}: {b:?}", path.display());
                scene.check_radiance(d_min).unwrap();
                checked += 1;
            }
        }
    }
    assert!(checked >= 6, "{checked}");
}

#[test]
fn exposure_must_be_finite() {
    let s = quad_scene("exposure", "");
    for e in ["NaN", "inf", "-200"] {
        let (code, _, err) = render(&s, &["--exposure", e]);
        assert_eq!(code, 2, "{e}: {err}");
        assert!(err.contains("--exposure"), "{e}: {err}");
    }
}

#[test]
fn an_emitter_facing_away_from_everything_warns_by_name() {
    let s = fixture("facing-away.toml");
    let scene = scene::load(&s).unwrap();
    let tracer = common::tracer(Backend::Bvh, &scene);
    let r = common::render(&scene, tracer.as_ref(), &common::brute());
    assert!(r.image.pixels.iter().all(|p| *p == Vec3::ZERO));
    let w: Vec<_> = r
        .stats
        .warnings
        .iter()
        .filter(|w| w.contains("black"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", r.stats.warnings);
    assert!(
        w[0].contains("material 'lamp'")
            && w[0].contains("facing-away.obj")
            && w[0].contains("winding"),
        "{w:?}"
    );
    // Turned to face the floor, it lights it and nothing is said.
    let d = common::temp_dir("facing-floor");
    let obj = std::fs::read_to_string(fixture("facing-away.obj")).unwrap();
    std::fs::write(
        d.join("facing-away.obj"),
        obj.replace("f 5 6 7 8", "f 8 7 6 5"),
    )
    .unwrap();
    std::fs::copy(fixture("facing-away.mtl"), d.join("facing-away.mtl")).unwrap();
    std::fs::copy(&s, d.join("scene.toml")).unwrap();
    let scene = scene::load(&d.join("scene.toml")).unwrap();
    let r = common::render(&scene, tracer.as_ref(), &common::brute());
    assert!(r.image.mean().max_element() > 0.0);
    assert!(
        !r.stats.warnings.iter().any(|w| w.contains("black")),
        "{:?}",
        r.stats.warnings
    );
}

// ---- 6. Memory -----------------------------------------------------------------------------

#[test]
fn a_gzip_bomb_is_not_inflated_past_its_header() {
    // A triangle, then 256 MiB of zeros (256 KiB compressed) the header does not declare:
    // read as the triangle alone, without inflating the rest.
    let mut ply = binary_ply("");
    ply.resize(ply.len() + (256 << 20), 0);
    let bomb = gzip(&ply);
    assert!(bomb.len() < 2 << 20, "{}", bomb.len());
    let s = ply_scene("gzip-bomb", "m.ply.gz", &bomb);
    let scene = scene::load(&s).unwrap();
    assert_eq!(scene.triangles.len(), 1);
    // A header that declares a mesh beyond the memory limit is refused before its body.
    let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\n\
        property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let mut body = huge.as_bytes().to_vec();
    body.resize(body.len() + (64 << 20), 0);
    let s = ply_scene("gzip-bomb-declared", "m.ply.gz", &gzip(&body));
    let e = scene::load_limited(&s, 1 << 30)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("m.ply.gz") && e.contains("memory limit"), "{e}");
    // Within the limit it is read as it streams, and ends where the data does.
    let e = scene::load_limited(&s, 1 << 40)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("ends early"), "{e}");
}

#[test]
fn a_render_too_big_for_memory_is_refused_before_allocating() {
    // Before: 8192² with one VPL took 7 GB.
    let s = quad_scene("8192", "");
    let t = Instant::now();
    let (code, _, err) = cli(&[
        "render",
        "--quiet",
        "--backend",
        "bvh",
        s.to_str().unwrap(),
        "--resolution",
        "8192x8192",
        "--vpls",
        "1",
        "--max-memory",
        "2G",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("needs about") && err.contains("GiB") && err.contains("--max-memory"),
        "{err}"
    );
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
    let (code, _, err) = cli(&["render", s.to_str().unwrap(), "--max-memory", "12Q"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown unit"), "{err}");
    // --help says what pixels, samples and VPLs cost.
    let (_, help, _) = cli(&["render", "--help"]);
    for needle in [
        "bytes per pixel",
        "8192x8192 ≈",
        "bytes per VPL",
        "--max-memory <MAX_MEMORY>",
        "75 %",
    ] {
        assert!(help.contains(needle), "{needle}: {help}");
    }
}

#[test]
fn the_memory_estimate_is_above_the_peak_and_not_far_above() {
    // One render per process, so the peak (VmHWM) in its stats is its own.
    let s = common::scene_path("cornell-box/cornell-box.toml");
    let d = common::temp_dir("estimate");
    let out = d.join("c.exr");
    let (code, _, err) = render(
        &s,
        &[
            "--resolution",
            "1024x1024",
            "--vpls",
            "1",
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "2",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("c.json")).unwrap()).unwrap();
    let peak = stats["peak_memory_bytes"].as_u64().unwrap();
    let scene = common::scene_at("cornell-box/cornell-box.toml", 1024, 1);
    let e = Estimate::of(&scene, &RenderSettings::default(), Some(Backend::Bvh), 2);
    // The process itself (code, libraries, thread stacks) takes some 10 MiB before any render.
    assert!(e.total + (16 << 20) >= peak, "estimate {e:?}, peak {peak}");
    assert!(e.total <= 2 * peak, "estimate {e:?}, peak {peak}");
}

// ---- 7. Smaller ----------------------------------------------------------------------------

#[test]
fn non_utf8_bytes_in_obj_comments_are_fine_elsewhere_named_once() {
    let d = common::temp_dir("latin1");
    for f in ["latin1-comment.obj", "latin1-name.obj"] {
        std::fs::copy(fixture(f), d.join(f)).unwrap();
        let toml = format!("{CAMERA}{LIGHT}[[mesh]]\nfile = \"{f}\"\n");
        std::fs::write(d.join(format!("{f}.toml")), toml).unwrap();
    }
    let scene = scene::load(&d.join("latin1-comment.obj.toml")).unwrap();
    assert_eq!(scene.triangles.len(), 2);
    let (code, _, err) = render(&d.join("latin1-name.obj.toml"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("latin1-name.obj:5") && err.contains("0xe9"),
        "{err}"
    );
    assert_eq!(err.matches("not UTF-8").count(), 1, "{err}");
}

#[test]
fn io_errors_are_printed_once() {
    let (code, _, err) = render(Path::new("/nonexistent/scene.toml"), &[]);
    assert_eq!(code, 2);
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    let e = manylights::error::Error::io(Path::new("x"), std::io::Error::other("disk on fire"));
    assert!(std::error::Error::source(&e).is_none());
    assert_eq!(format!("{:#}", anyhow::Error::from(e)), "x: disk on fire");
}

#[test]
fn a_one_value_colour_is_grey() {
    let d = common::temp_dir("grey");
    for f in ["grey.obj", "grey.mtl"] {
        std::fs::copy(fixture(f), d.join(f)).unwrap();
    }
    std::fs::write(
        d.join("scene.toml"),
        format!("{CAMERA}{LIGHT}[[mesh]]\nfile = \"grey.obj\"\n"),
    )
    .unwrap();
    let scene = scene::load(&d.join("scene.toml")).unwrap();
    let m = scene.material(0);
    assert_eq!(
        (m.name.as_str(), m.kd, m.ks, m.ns),
        ("grey", Vec3::splat(0.7), Vec3::splat(0.1), 10.0)
    );
}

#[test]
fn a_scale_that_overflows_says_so() {
    // Before: "the scene has no (non-degenerate) triangles".
    let s = quad_scene("scale-1e20", "scale = 1e20\n");
    let e = load_err(&s);
    assert!(
        e.contains("scale") && e.contains("overflow") && e.contains("vertex 2"),
        "{e}"
    );
    let s = quad_scene("scale-1e38", "scale = 1e38\nrotate = [45, 0, 0]\n");
    let e = load_err(&s);
    assert!(e.contains("not finite") || e.contains("overflow"), "{e}");
}

#[test]
fn compare_refuses_nan_and_mismatched_images() {
    let d = common::temp_dir("compare");
    let mut good = Image::new(4, 4);
    good.pixels.iter_mut().for_each(|p| *p = Vec3::splat(0.5));
    let mut nan = good.clone();
    nan.pixels[6] = Vec3::new(f32::NAN, 0.5, 0.5);
    output::write_exr(&d.join("good.exr"), &good).unwrap();
    output::write_exr(&d.join("nan.exr"), &nan).unwrap();
    output::write_exr(&d.join("small.exr"), &Image::new(2, 2)).unwrap();
    let p = |n: &str| d.join(n).to_str().unwrap().to_string();
    let (code, out, err) = cli(&["compare", &p("nan.exr"), &p("good.exr")]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("nan.exr") && err.contains("x = 2, y = 1"),
        "{err}"
    );
    assert!(!out.contains("NaN"), "{out}");
    let (code, _, err) = cli(&["compare", &p("good.exr"), &p("nan.exr")]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = cli(&["compare", &p("small.exr"), &p("good.exr")]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("2x2") && err.contains("4x4"), "{err}");
    let (code, out, err) = cli(&["compare", &p("good.exr"), &p("good.exr")]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("rmse 0"), "{out}");
}

/// A reader that stops early (`manylights compare a.exr b.exr | head -1`) is not a crash: the
/// command used to panic on its next line ("failed printing to stdout: Broken pipe"), before
/// writing the error map.
#[test]
fn compare_into_a_closed_pipe_still_writes_its_error_map() {
    let d = common::temp_dir("compare-closed-pipe");
    let mut image = Image::new(4, 4);
    image.pixels.iter_mut().for_each(|p| *p = Vec3::splat(0.5));
    output::write_exr(&d.join("a.exr"), &image).unwrap();
    let map = d.join("map.png");
    let mut child = Command::new(env!("CARGO_BIN_EXE_manylights"))
        .args(["compare", "--error-map"])
        .arg(&map)
        .arg(d.join("a.exr"))
        .arg(d.join("a.exr"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the command prints anything.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(!err.contains("panicked"), "{err}");
    assert!(map.is_file(), "the error map is written");
}

#[test]
fn method_specific_flags_on_other_methods_are_not_silent() {
    let s = quad_scene("method-flags", "");
    let slices = s.with_file_name("slices.png");
    let (code, _, err) = render(
        &s,
        &[
            "--debug-slices",
            slices.to_str().unwrap(),
            "--method",
            "brute",
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--debug-slices") && err.contains("sampling-recovery"),
        "{err}"
    );
    let (code, _, err) = render(
        &s,
        &[
            "--debug-slices",
            slices.to_str().unwrap(),
            "--method",
            "sampling-recovery",
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(slices.exists());
    // MDLC at 1 spp: a warning, on the terminal and in the stats.
    let (code, _, err) = render(&s, &["--method", "md-lightcuts"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: md-lightcuts at 1 spp"), "{err}");
    let scene = scene::load(&s).unwrap();
    let tracer = common::tracer(Backend::Bvh, &scene);
    for (spp, warned) in [(1, true), (4, false)] {
        let settings = RenderSettings {
            method: MethodKind::MdLightcuts,
            spp,
            ..Default::default()
        };
        let r = common::render(&scene, tracer.as_ref(), &settings);
        let has = r
            .stats
            .warnings
            .iter()
            .any(|w| w.contains("md-lightcuts at 1 spp"));
        assert_eq!(has, warned, "{spp}: {:?}", r.stats.warnings);
    }
}
