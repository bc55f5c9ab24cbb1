//! A frame split into shares of its tile grid (`render --tile I/N`) and merged (`merge`) is the
//! single-process render, byte for byte, for every method; bad shares and bad sets of parts
//! get clear errors. The CLI is run as a user (or a Slurm task) would run it.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use manylights::methods::MethodKind;

/// The Cornell box at 80×48 px with 32-px tiles: a 3×2 grid whose last column and row are
/// partial tiles.
const SMALL: [&str; 6] = [
    "--resolution",
    "80x48",
    "--vpls",
    "800",
    "--tile-size",
    "32",
];

fn scene() -> PathBuf {
    common::scene_path("cornell-box/cornell-box.toml")
}

/// Run the binary with `args`; returns (exit code, stderr).
fn cli(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_manylights"))
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    (o.status.code().unwrap_or(-1), err)
}

fn ok(args: &[&str]) {
    let (code, err) = cli(args);
    assert_eq!(code, 0, "{args:?}: {err}");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `render` of the small Cornell box with `method` and `extra` flags, to `out`.
fn render(method: MethodKind, out: &Path, extra: &[&str]) {
    let sc = scene();
    let mut args = vec![
        "render",
        "--quiet",
        "--method",
        method.name(),
        "--out",
        s(out),
    ];
    args.push(s(&sc));
    args.extend(SMALL);
    if method == MethodKind::MdLightcuts || method == MethodKind::Path {
        args.extend(["--spp", "4"]);
    }
    args.extend(extra);
    ok(&args);
}

/// The pixels of an EXR as bits.
fn bits(path: &Path) -> Vec<u32> {
    manylights::output::read_exr(path)
        .unwrap()
        .pixels
        .iter()
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

#[test]
fn every_method_merges_into_the_single_process_frame_bit_for_bit() {
    let d = common::temp_dir("tiles-every-method");
    for method in MethodKind::ALL {
        let full = d.join(format!("{method}-full.exr"));
        render(method, &full, &["--threads", "2"]);
        // 6 tiles in 4 shares (2, 2, 1 and 1 tiles), each in its own process on one thread.
        let parts: Vec<PathBuf> = (0..4)
            .map(|i| {
                let p = d.join(format!("{method}-part{i}.exr"));
                render(method, &p, &["--tile", &format!("{i}/4"), "--threads", "1"]);
                p
            })
            .collect();
        let merged = d.join(format!("{method}-merged.exr"));
        let mut args = vec!["merge", "--out", s(&merged)];
        args.extend(parts.iter().rev().map(|p| s(p)));
        ok(&args);
        let (a, b) = (bits(&full), bits(&merged));
        assert!(a.iter().any(|&x| x != 0), "{method}: the frame is lit");
        assert!(
            a == b,
            "{method}: merged pixels differ from the single-process render"
        );
        // The files too: the same EXR bytes, PNG and shadow-ray heatmap.
        for (x, y) in [
            (full.clone(), merged.clone()),
            (full.with_extension("png"), merged.with_extension("png")),
            (
                manylights::output::heatmap_beside(&full),
                manylights::output::heatmap_beside(&merged),
            ),
        ] {
            assert!(
                std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
                "{method}: {} and {} differ",
                x.display(),
                y.display()
            );
        }
        // One stats JSON: rays summed over the parts, every tile listed once.
        let json = |p: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(p.with_extension("json")).unwrap())
                .unwrap()
        };
        let (fj, mj) = (json(&full), json(&merged));
        assert_eq!(fj["rays"]["shadow"], mj["rays"]["shadow"], "{method}");
        assert_eq!(fj["rays"]["primary"], mj["rays"]["primary"], "{method}");
        assert_eq!(fj["gather_points"], mj["gather_points"], "{method}");
        let indices = |v: &serde_json::Value| -> Vec<u64> {
            v["tiles"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| t["index"].as_u64().unwrap())
                .collect()
        };
        assert_eq!(indices(&fj), (0..6).collect::<Vec<_>>());
        assert_eq!(indices(&mj), indices(&fj));
        // The frame's report is its tiles' reports together.
        let tiles_sum = |key: &str| -> u64 {
            fj["tiles"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| t["diagnostics"][key].as_u64().unwrap_or(0))
                .sum()
        };
        let key = match method {
            MethodKind::SamplingRecovery | MethodKind::LightSlice => Some("slices"),
            MethodKind::Mrcs => Some("rows"),
            MethodKind::Lightcuts | MethodKind::MdLightcuts => Some("capped_cuts"),
            MethodKind::Path => Some("bounce_rays"),
            MethodKind::Brute => None,
        };
        if let Some(key) = key {
            let frame = fj["diagnostics"][key].as_u64().unwrap();
            assert_eq!(frame, tiles_sum(key), "{method}: {key}");
            let lit = fj["tiles"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|t| t["gather_points"].as_u64().unwrap() > 0)
                .count() as u64;
            assert!(lit >= 4, "{method}: {lit} tiles with gather points");
            if key != "capped_cuts" {
                assert!(
                    frame >= lit,
                    "{method}: {key} = {frame}, at least one per tile"
                );
            }
        }
        // Each part traced its own VPLs: the merged light-path rays are the sum.
        if method != MethodKind::Path {
            let per_part = fj["rays"]["vpl_path"].as_u64().unwrap();
            assert!(per_part > 0);
            assert_eq!(mj["rays"]["vpl_path"].as_u64().unwrap(), 4 * per_part);
        }
    }
}

#[test]
fn a_part_holds_only_its_tiles() {
    let d = common::temp_dir("tiles-part");
    let p = d.join("p.exr");
    render(MethodKind::Brute, &p, &["--tile", "1/4"]);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p.with_extension("json")).unwrap()).unwrap();
    let part = &stats["part"];
    assert_eq!(part["share"]["index"], 1);
    // Share 1 of 4 of a 3×2 grid: tiles 1 (32×32 at x 32, y 0) and 5 (the corner, 16×16).
    let tiles: Vec<(u64, u64, u64, u64, u64)> = part["tiles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let r = &t[1];
            let n = |k: &str| r[k].as_u64().unwrap();
            (
                t[0].as_u64().unwrap(),
                n("x"),
                n("y"),
                n("width"),
                n("height"),
            )
        })
        .collect();
    assert_eq!(tiles, vec![(1, 32, 0, 32, 32), (5, 64, 32, 16, 16)]);
    assert_eq!(part["settings"]["tile_size"], 32);
    assert_eq!(part["settings"]["vpls"], 800);
    assert_eq!(part["scene_sha256"].as_str().unwrap().len(), 64);
    // Neither a PNG nor heatmaps: merge writes those.
    assert!(!p.with_extension("png").exists());
    assert!(!manylights::output::heatmap_beside(&p).exists());
}

#[test]
fn bad_shares_and_bad_parts_get_clear_errors() {
    let d = common::temp_dir("tiles-errors");
    let sc = scene();
    let fails = |args: &[&str], says: &str| {
        let (code, err) = cli(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: wanted '{says}' in: {err}");
    };
    let out = d.join("x.exr");
    let render_args = |tile: &str| -> Vec<String> {
        let mut a: Vec<String> = ["render", "-q", "--method", "brute", "--tile", tile, "--out"]
            .map(String::from)
            .to_vec();
        a.push(s(&out).into());
        a.push(s(&sc).into());
        a.extend(SMALL.map(String::from));
        a
    };
    let refs = |v: &[String]| -> Vec<String> { v.to_vec() };
    for (tile, says) in [
        ("5/4", "I must be below N"),
        ("4/4", "I must be below N"),
        ("0/0", "must be at least 1"),
        ("1", "expected I/N"),
        ("0/7", "has 6 tile(s) of 32 px (3x2), so N may be at most 6"),
    ] {
        let a = refs(&render_args(tile));
        fails(&a.iter().map(String::as_str).collect::<Vec<_>>(), says);
    }
    let a = refs(&render_args("0/2"));
    let mut with_png: Vec<&str> = a.iter().map(String::as_str).collect();
    let png = d.join("x.png");
    with_png.extend(["--png", s(&png)]);
    fails(&with_png, "drop --png");

    // Parts of a 2-share render.
    let part = |name: &str, tile: &str, extra: &[&str]| -> PathBuf {
        let p = d.join(name);
        render(MethodKind::Brute, &p, &[&["--tile", tile], extra].concat());
        p
    };
    let p0 = part("p0.exr", "0/2", &[]);
    let p1 = part("p1.exr", "1/2", &[]);
    let m = d.join("m.exr");
    let merge = |parts: &[&Path], says: &str| {
        let mut a = vec!["merge", "--out", s(&m)];
        a.extend(parts.iter().map(|p| s(p)));
        fails(&a, says);
        assert!(!m.exists(), "nothing is written when the parts are bad");
    };
    merge(
        &[&p0],
        "tile(s) 1, 3, 5 of the 3x2 grid are in no part (missing share(s) 1/2)",
    );
    merge(&[&p0, &p1, &p0], "tile 0 is in two parts");
    // Other settings: another light-path depth.
    let other_depth = part("v.exr", "1/2", &["--max-depth", "3"]);
    merge(
        &[&p0, &other_depth],
        "settings.max_depth is 3 there and 4 here",
    );
    // Another clamping distance, from the command line.
    let other_clamp = part("c.exr", "1/2", &["--clamp-distance", "6"]);
    merge(&[&p0, &other_clamp], "settings.clamp_distance is 6.0 there");
    // Another count of the emitted light's samples.
    let other_emission = part("e.exr", "1/2", &["--emission-spp", "16"]);
    merge(
        &[&p0, &other_emission],
        "settings.emission_spp is 16 there and 1 here",
    );
    // A part of another scene file (the same scene, one comment added).
    let copy = d.join("cornell-copy.toml");
    let text = std::fs::read_to_string(&sc).unwrap();
    let dir = sc.parent().unwrap().to_str().unwrap().to_owned();
    // Mesh paths are relative to the scene file: point them at the shipped folder.
    let text = text.replace("\"room.obj\"", &format!("\"{dir}/room.obj\""));
    let text = text.replace("\"blocks.obj\"", &format!("\"{dir}/blocks.obj\""));
    std::fs::write(&copy, format!("# a copy\n{text}")).unwrap();
    let other = d.join("other.exr");
    let mut a = vec![
        "render", "-q", "--method", "brute", "--tile", "1/2", "--out",
    ];
    a.extend([s(&other), s(&copy)]);
    a.extend(SMALL);
    ok(&a);
    merge(&[&p0, &other], "is of another scene");
    // The same scene file whose mesh changed between the two shares.
    let moved = d.join("moved");
    std::fs::create_dir_all(&moved).unwrap();
    for f in [
        "cornell-box.toml",
        "room.obj",
        "blocks.obj",
        "cornell-box.mtl",
    ] {
        std::fs::copy(sc.parent().unwrap().join(f), moved.join(f)).unwrap();
    }
    let moved_scene = moved.join("cornell-box.toml");
    let (m0, m1) = (d.join("m0.exr"), d.join("m1.exr"));
    for (p, tile) in [(&m0, "0/2"), (&m1, "1/2")] {
        if tile == "1/2" {
            let obj = moved.join("blocks.obj");
            let text = std::fs::read_to_string(&obj).unwrap();
            std::fs::write(&obj, format!("# edited\n{text}")).unwrap();
        }
        let mut a = vec!["render", "-q", "--method", "brute", "--tile", tile, "--out"];
        a.extend([s(p), s(&moved_scene)]);
        a.extend(SMALL);
        ok(&a);
    }
    merge(&[&m0, &m1], "is of another scene");
    // A killed task leaves no stats JSON: that part is refused.
    let killed = d.join("killed.exr");
    std::fs::copy(&p1, &killed).unwrap();
    merge(&[&p0, &killed], "a task that was killed before it finished");
    // An EXR with the stats of another run.
    let stale = d.join("stale.exr");
    std::fs::copy(&p0, &stale).unwrap();
    std::fs::copy(p1.with_extension("json"), stale.with_extension("json")).unwrap();
    merge(&[&p0, &stale], "from different runs");
    // A whole-frame render is not a part.
    let whole = d.join("whole.exr");
    render(MethodKind::Brute, &whole, &[]);
    merge(&[&whole], "not the output of render --tile I/N");
    // The merge may not overwrite a part.
    let mut a = vec!["merge", "--out", s(&p1)];
    a.extend([s(&p0), s(&p1)]);
    fails(&a, "which is one of the parts");
    // And the good pair merges.
    ok(&["merge", "--out", s(&m), s(&p1), s(&p0)]);
}
