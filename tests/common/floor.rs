//! The analytic floor-and-blocker scene of the tracer tests (`tests/tracer_conformance.rs`,
//! `tests/embree_layer.rs`): its rays, their answers worked out by hand, and checks.

use glam::Vec3;
use manylights::accel::{Hit, Ray, Tracer};
use manylights::scene::{CameraSettings, Material, Mesh, Scene, SceneBuilder};

/// Floor: the square [−1, 1]² in z = 0 as triangles 0 = (p0, p1, p2) and 1 = (p0, p2, p3), so
/// triangle 0 is the half with y < x. Blocker: triangle 2 = (0,0,1), (0.8,0,1), (0,0.8,1), emissive.
pub fn scene() -> Scene {
    let camera = CameraSettings {
        position: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 45.0,
        width: 16,
        height: 16,
        emission_spp: 1,
    };
    let floor = Mesh {
        source: "floor".into(),
        positions: vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        material_of: vec![0, 0],
        materials: vec![Material::diffuse("grey", Vec3::splat(0.5))],
    };
    let lamp = Material {
        ke: Vec3::splat(10.0),
        ..Material::diffuse("lamp", Vec3::ZERO)
    };
    let blocker = Mesh {
        source: "blocker".into(),
        positions: vec![
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.8, 0.0, 1.0),
            Vec3::new(0.0, 0.8, 1.0),
        ],
        triangles: vec![[0, 1, 2]],
        material_of: vec![0],
        materials: vec![lamp],
    };
    let scene = SceneBuilder::new("embree-layer-test", camera)
        .mesh(floor)
        .mesh(blocker)
        .build()
        .expect("valid scene");
    assert_eq!(scene.triangles.len(), 3);
    scene
}

/// Straight down from height 3 above (x, y).
pub fn down(x: f32, y: f32) -> Ray {
    Ray::new(Vec3::new(x, y, 3.0), Vec3::NEG_Z, 0.0, f32::INFINITY)
}

/// The analytic closest hit of `down(x, y)`, or `None` for points too close to an edge to say.
pub fn expected_down(x: f32, y: f32) -> Option<Hit> {
    const MARGIN: f32 = 1e-3;
    let in_blocker = x > MARGIN && y > MARGIN && x + y < 0.8 - MARGIN;
    let near_blocker = x > -MARGIN && y > -MARGIN && x + y < 0.8 + MARGIN;
    if in_blocker {
        return Some(Hit {
            t: 2.0,
            prim: 2,
            u: x / 0.8,
            v: y / 0.8,
        });
    }
    if near_blocker {
        return None;
    }
    let inside = x.abs() < 1.0 - MARGIN && y.abs() < 1.0 - MARGIN;
    let outside = x.abs() > 1.0 + MARGIN || y.abs() > 1.0 + MARGIN;
    if outside {
        return Some(Hit::MISS);
    }
    if !inside || (x - y).abs() < MARGIN {
        return None;
    }
    Some(if y < x {
        Hit {
            t: 3.0,
            prim: 0,
            u: (x - y) / 2.0,
            v: (y + 1.0) / 2.0,
        }
    } else {
        Hit {
            t: 3.0,
            prim: 1,
            u: (x + 1.0) / 2.0,
            v: (y - x) / 2.0,
        }
    })
}

pub fn assert_hit(got: Hit, want: Hit, what: &str) {
    assert_eq!(
        got.prim, want.prim,
        "{what}: prim of {got:?}, expected {want:?}"
    );
    if want.prim == Hit::NONE {
        assert_eq!(got, Hit::MISS, "{what}");
        return;
    }
    assert!(
        (got.t - want.t).abs() <= 1e-5 * want.t,
        "{what}: t of {got:?}, expected {want:?}"
    );
    assert!(
        (got.u - want.u).abs() <= 1e-5,
        "{what}: u of {got:?}, expected {want:?}"
    );
    assert!(
        (got.v - want.v).abs() <= 1e-5,
        "{what}: v of {got:?}, expected {want:?}"
    );
}

pub fn intersect1(tracer: &dyn Tracer, ray: Ray) -> Hit {
    let mut hit = [Hit {
        t: -1.0,
        prim: 12345,
        u: 9.0,
        v: 9.0,
    }];
    tracer.intersect(&[ray], &mut hit);
    hit[0]
}

/// A deterministic scatter of `n` points over [−1.25, 1.25]², away from every edge.
pub fn points(n: usize) -> Vec<(f32, f32)> {
    (0..)
        .map(|i: u32| {
            let f = |a: f64| ((f64::from(i) * a).fract() * 2.5 - 1.25) as f32;
            (f(0.618_033_988_75), f(0.414_213_562_37 + 0.1))
        })
        .filter(|&(x, y)| expected_down(x, y).is_some())
        .take(n)
        .collect()
}
