//! Ray offsets depend on each point's own triangle, not on the scene's extent: one stray
//! triangle far away (issue 12's reproducer, added to the Cornell box's `room.obj`) changes no
//! pixel, with the scene's clamping distance and with the one derived from the view.

mod common;

use std::path::Path;

use manylights::config::{RenderSettings, SceneOverrides};
use manylights::methods::MethodKind;
use manylights::scene::{self, Scene};

/// The Cornell box copied into `dir`, its room with `extra` appended, and its scene file with
/// the `clamp_distance` line kept or dropped.
fn cornell_copy(dir: &Path, extra: &str, clamp: bool) -> Scene {
    std::fs::create_dir_all(dir).unwrap();
    let src = common::scene_path("cornell-box");
    for f in ["blocks.obj", "cornell-box.mtl"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let room = std::fs::read_to_string(src.join("room.obj")).unwrap();
    std::fs::write(dir.join("room.obj"), room + extra).unwrap();
    let toml = std::fs::read_to_string(src.join("cornell-box.toml")).unwrap();
    let toml: String = toml
        .lines()
        .filter(|l| clamp || !l.starts_with("clamp_distance"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(dir.join("cornell-box.toml"), toml).unwrap();
    let mut s = scene::load(&dir.join("cornell-box.toml")).unwrap_or_else(|e| panic!("{e}"));
    SceneOverrides {
        resolution: Some((40, 40)),
        vpls: Some(600),
        ..Default::default()
    }
    .apply(&mut s)
    .unwrap();
    s
}

const FAR: &str = "\no stray\nv 1e7 0 0\nv 1e7 1 0\nv 1e7 0 1\nusemtl white\nf -3 -2 -1\n";

#[test]
fn a_far_away_triangle_changes_no_pixel() {
    let root = common::temp_dir("far-triangle");
    for clamp in [true, false] {
        let plain = cornell_copy(&root.join(format!("plain-{clamp}")), "", clamp);
        let stray = cornell_copy(&root.join(format!("stray-{clamp}")), FAR, clamp);
        assert_eq!(stray.triangles.len(), plain.triangles.len() + 1);
        assert!(stray.bounds.max.x >= 1e7);
        for backend in common::backends() {
            let (ta, tb) = (
                common::tracer(backend, &plain),
                common::tracer(backend, &stray),
            );
            for method in [
                MethodKind::Brute,
                MethodKind::Lightcuts,
                MethodKind::SamplingRecovery,
            ] {
                let settings = RenderSettings {
                    method,
                    ..Default::default()
                };
                let a = common::render(&plain, ta.as_ref(), &settings);
                let b = common::render(&stray, tb.as_ref(), &settings);
                let lit = a
                    .image
                    .pixels
                    .iter()
                    .filter(|p| p.max_element() > 0.0)
                    .count();
                assert!(lit > 1400, "{lit} of 1600 pixels lit");
                assert!(
                    a.image.pixels == b.image.pixels,
                    "{backend} {method} (clamp in file: {clamp}): the stray triangle changed the image"
                );
                let warned = |r: &manylights::render::Rendered| {
                    r.stats
                        .warnings
                        .iter()
                        .any(|w| w.contains("clamp_distance"))
                };
                assert_eq!(warned(&a), !clamp, "{:?}", a.stats.warnings);
            }
        }
    }
}
