//! Embree and the obvhs BVH give identical visibility on every scene in `scenes/`, the hard
//! ones of `scenes/stress/` included (20,000 thin occluders; 100 lights at the seams of walls,
//! seen by a camera whose pixel centres lie on the seams): the rays of a brute-force render
//! (primary, light-path and every shadow ray) agree, but for disagreements within the f32 error
//! bound of the ray–triangle test (at most 1e-5 of the rays) and with no unexplained one.
#![cfg(feature = "embree")]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use manylights::accel::Backend;
use manylights::config::SceneOverrides;
use manylights::scene;
use manylights::verify::crosscheck;

fn scene_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            scene_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "toml") {
            out.push(p);
        }
    }
}

#[test]
fn every_scene_has_identical_visibility() {
    let mut files = Vec::new();
    scene_files(&common::scene_path(""), &mut files);
    files.sort();
    for hard in ["stress/thicket.toml", "stress/many-lights.toml"] {
        assert!(
            files.iter().any(|f| f.ends_with(hard)),
            "{hard} is missing: {files:?}"
        );
    }
    let mut total_rays = 0;
    for file in &files {
        let mut scene = scene::load(file).unwrap_or_else(|e| {
            panic!("{e}\n(the dragon scene needs its mesh: run scenes/dragon/fetch.sh)")
        });
        let big = scene.triangles.len() > 100_000;
        SceneOverrides {
            resolution: Some(if big { (48, 48) } else { (64, 64) }),
            vpls: Some(if big { 400 } else { 800 }),
            ..Default::default()
        }
        .apply(&mut scene)
        .unwrap();
        let embree = common::tracer(Backend::Embree, &scene);
        let bvh = common::tracer(Backend::Bvh, &scene);
        let report = crosscheck::run(
            &scene,
            embree.as_ref(),
            bvh.as_ref(),
            &crosscheck::Options { spp: 1 },
        );
        eprintln!("{}\n{}", file.display(), report.table());
        assert_eq!(
            report.unexplained(),
            0,
            "{}: {:#?}",
            file.display(),
            report.examples
        );
        assert!(report.passed(), "{}: {}", file.display(), report.table());
        // Every category was exercised.
        for (c, n) in &report.categories {
            assert!(n.rays > 0, "{}: no {} rays", file.display(), c.name());
        }
        total_rays += report.rays();
    }
    assert!(total_rays > 1_000_000, "{total_rays}");
}

#[test]
fn crosscheck_command_reports_and_passes() {
    let scene = common::scene_path("cornell-box/cornell-box.toml");
    let dir = common::temp_dir("crosscheck-cli");
    let json = dir.join("report.json");
    let o = Command::new(env!("CARGO_BIN_EXE_manylights"))
        .args([
            "crosscheck",
            "--quiet",
            "--resolution",
            "32x32",
            "--vpls",
            "300",
            "--json",
        ])
        .arg(&json)
        .arg(&scene)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for row in ["primary", "vpl path", "shadow", "identical visibility"] {
        assert!(stdout.contains(row), "{stdout}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["categories"][0][1]["rays"], 1024);
}
