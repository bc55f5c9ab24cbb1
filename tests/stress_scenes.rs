//! The stress scenes of `scenes/stress/` are what they say they are: each loads without a
//! warning, with the triangles, emitters and settings its generator wrote; every emitter faces
//! into the room; brute force sees light in each, with no NaN; and the thin wall keeps its dark
//! side dark.

mod common;

use glam::Vec3;
use manylights::accel::{Backend, Hit, Ray};
use manylights::color::luminance;
use manylights::scene::Scene;

/// Each scene: file under `scenes/`, triangles, emitter triangles (from `generate.py`).
const SCENES: [(&str, usize, usize); 6] = [
    ("stress/slats.toml", 180, 2),
    ("stress/thicket.toml", 40_022, 2),
    ("stress/glossy.toml", 22, 2),
    ("stress/corner-light.toml", 22, 2),
    ("stress/many-lights.toml", 220, 200),
    ("stress/thin-wall.toml", 40, 2),
];

/// The generators' room: x, y and z in [0, 550].
const ROOM: f32 = 550.0;

#[test]
fn every_stress_scene_is_listed_here() {
    let mut files: Vec<String> = std::fs::read_dir(common::scene_path("stress"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .map(|n| format!("stress/{n}"))
        .collect();
    files.sort();
    let mut listed: Vec<String> = SCENES.iter().map(|s| s.0.to_string()).collect();
    listed.sort();
    assert_eq!(files, listed);
}

#[test]
fn every_stress_scene_loads_as_generated() {
    for (rel, triangles, emitters) in SCENES {
        let text = std::fs::read_to_string(common::scene_path(rel)).unwrap();
        assert!(
            text.starts_with("# Attacks "),
            "{rel}: the first line says what it attacks"
        );
        for key in ["seed = ", "clamp_distance = "] {
            assert!(
                text.lines().any(|l| l.starts_with(key)),
                "{rel}: sets {key:?}"
            );
        }
        let s = common::load(rel);
        assert!(s.warnings.is_empty(), "{rel}: {:?}", s.warnings);
        assert_eq!(s.triangles.len(), triangles, "{rel}: triangles");
        assert_eq!(s.emitters.len(), emitters, "{rel}: emitter triangles");
        assert!(s.point_lights.is_empty() && s.directional_lights.is_empty());
        assert_eq!((s.camera.width, s.camera.height), (128, 128), "{rel}");
        assert_eq!((s.vpl.count, s.vpl.max_depth), (10_000, 4), "{rel}");
        // Everything lies in the room, and the clamping distance is the loader's default
        // for it, written out.
        assert_eq!(s.bounds.min, Vec3::ZERO, "{rel}");
        assert_eq!(s.bounds.max, Vec3::splat(ROOM), "{rel}");
        let expected = 0.05 * 0.5 * s.bounds.diagonal().length();
        let d = s.vpl.clamp_distance.expect("explicit clamp_distance");
        assert!((d - expected).abs() < 1e-3, "{rel}: {d} vs {expected}");
    }
}

/// The distance from each emitter's centroid, along its normal, to the first surface.
fn clearance_in_front(s: &Scene) -> Vec<f32> {
    let tracer = common::tracer(Backend::default_available(), s);
    let rays: Vec<Ray> = s
        .emitters
        .iter()
        .map(|&t| {
            let [a, b, c] = s.triangle(t);
            Ray::new((a + b + c) / 3.0, s.normal(t), 1e-3, f32::INFINITY)
        })
        .collect();
    let mut hits = vec![Hit::MISS; rays.len()];
    tracer.intersect(&rays, &mut hits);
    hits.iter().map(|h| h.t).collect()
}

#[test]
fn every_emitter_faces_into_the_room() {
    for (rel, _, _) in SCENES {
        let s = common::load(rel);
        for (&t, clearance) in s.emitters.iter().zip(clearance_in_front(&s)) {
            let [a, b, c] = s.triangle(t);
            let centroid = (a + b + c) / 3.0;
            let ahead = centroid + s.normal(t);
            assert!(
                ahead.cmpgt(Vec3::ZERO).all() && ahead.cmplt(Vec3::splat(ROOM)).all(),
                "{rel}: emitter triangle {t} at {centroid} faces out of the room"
            );
            // Lamps sit 0.1 off their surface: one facing it would meet it at once.
            assert!(
                clearance > 40.0,
                "{rel}: emitter triangle {t} at {centroid} faces a surface {clearance} away"
            );
        }
    }
    // The corner lamp faces its corner, away from the camera.
    let s = common::load("stress/corner-light.toml");
    for &t in &s.emitters {
        let [a, ..] = s.triangle(t);
        let to_corner = Vec3::new(0.0, ROOM, ROOM) - a;
        assert!(s.normal(t).dot(to_corner) > 0.9 * to_corner.length());
    }
}

#[test]
fn brute_force_sees_light_in_every_stress_scene() {
    for (rel, _, _) in SCENES {
        let s = common::scene_at(rel, 32, 200);
        let tracer = common::tracer(Backend::default_available(), &s);
        let r = common::render(&s, tracer.as_ref(), &common::brute());
        assert_eq!(r.stats.nonfinite_pixels, 0, "{rel}");
        assert!(r.stats.warnings.is_empty(), "{rel}: {:?}", r.stats.warnings);
        let lum: Vec<f32> = r.image.pixels.iter().map(|&p| luminance(p)).collect();
        assert!(lum.iter().all(|l| l.is_finite() && *l >= 0.0), "{rel}");
        let lit = lum.iter().filter(|&&l| l > 1e-3).count() as f32 / lum.len() as f32;
        let mean = lum.iter().sum::<f32>() / lum.len() as f32;
        eprintln!("{rel}: {:.0} % of pixels lit, mean {mean:.4}", 100.0 * lit);
        assert!(lit > 0.5, "{rel}: only {lit} of the pixels are lit");
        assert!(mean > 0.02, "{rel}: mean luminance {mean}");
    }
}

#[test]
fn thin_wall_keeps_the_dark_side_dark() {
    let s = common::scene_at("stress/thin-wall.toml", 64, 2000);
    let tracer = common::tracer(Backend::default_available(), &s);
    let r = common::render(&s, tracer.as_ref(), &common::brute());
    // The camera looks along the wall (x = 275), which splits the image in halves: the lamp's
    // side (x > 275) on the left, the dark side on the right. Leave out the rows of the room's
    // floor and ceiling edges near the image's border and the two columns by the wall.
    let mean = |xs: std::ops::Range<u32>| {
        let (mut sum, mut n) = (0.0, 0);
        for y in 4..60 {
            for x in xs.clone() {
                sum += luminance(r.image.get(x, y));
                n += 1;
            }
        }
        sum / n as f32
    };
    let (lit, dark) = (mean(2..30), mean(34..62));
    eprintln!("thin wall: lit side {lit:.4}, dark side {dark:.5}");
    assert!(lit > 0.05, "lit side {lit}");
    assert!(dark < 0.05 * lit, "dark side {dark} against lit side {lit}");
}
