//! The tracer conformance suite, run on every back end this build has (Embree and the obvhs
//! BVH; the BVH alone without the `embree` feature): prims, distances and barycentrics of hits
//! on a small analytic scene, misses, the `(tnear, tfar]` interval, shadow rays, batches of
//! every awkward size, and many threads at once. Embree-only details (its version, the raw
//! calls, the coherence hint, FTZ/DAZ) are in `tests/embree_layer.rs`.

mod common;

use common::floor::{assert_hit, down, expected_down, intersect1, points, scene};

use glam::Vec3;
use manylights::accel::{self, Hit, Ray, Tracer};
use rayon::prelude::*;

/// The batch size Embree 3's stream layer splits at (Embree 4's packets are 16 wide; sizes
/// around both and their multiples are tested).
const CHUNK: usize = 128;

/// Every back end's tracer over the test scene.
fn tracers() -> Vec<Box<dyn Tracer>> {
    let s = scene();
    common::backends()
        .into_iter()
        .map(|b| {
            let t = accel::build(b, &s).unwrap_or_else(|e| panic!("{b}: {e}"));
            assert_eq!(t.backend(), b);
            t
        })
        .collect()
}

fn occluded1(tracer: &dyn Tracer, ray: Ray) -> bool {
    let mut occluded = [false];
    tracer.occluded(&[ray], &mut occluded);
    let answer = occluded[0];
    let mut again = [!answer];
    tracer.occluded(&[ray], &mut again);
    assert_eq!(
        again[0], answer,
        "the old contents of the output must not matter"
    );
    answer
}

#[test]
fn hits_a_known_triangle_with_its_prim_t_and_barycentrics() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        // The blocker is 2 below the origin; (0.2, 0.1) = 0.25·(0.8, 0) + 0.125·(0, 0.8).
        assert_hit(
            intersect1(tracer, down(0.2, 0.1)),
            Hit {
                t: 2.0,
                prim: 2,
                u: 0.25,
                v: 0.125,
            },
            "blocker",
        );
        // Floor triangle 0 at (0.5, −0.5): p − p0 = (1.5, 0.5) = 0.5·(2, 0) + 0.25·(2, 2).
        assert_hit(
            intersect1(tracer, down(0.5, -0.5)),
            Hit {
                t: 3.0,
                prim: 0,
                u: 0.5,
                v: 0.25,
            },
            "floor triangle 0",
        );
        // Floor triangle 1 at (−0.5, 0.5): p − p0 = (0.5, 1.5) = 0.25·(2, 2) + 0.5·(0, 2).
        assert_hit(
            intersect1(tracer, down(-0.5, 0.5)),
            Hit {
                t: 3.0,
                prim: 1,
                u: 0.25,
                v: 0.5,
            },
            "floor triangle 1",
        );
        // t is in units of the direction's length.
        let long = Ray::new(
            Vec3::new(0.5, -0.5, 3.0),
            Vec3::new(0.0, 0.0, -2.0),
            0.0,
            f32::INFINITY,
        );
        assert_hit(
            intersect1(tracer, long),
            Hit {
                t: 1.5,
                prim: 0,
                u: 0.5,
                v: 0.25,
            },
            "long dir",
        );
        // Surfaces are two-sided: from below, the floor is hit first.
        let up = Ray::new(Vec3::new(0.2, 0.1, -1.0), Vec3::Z, 0.0, f32::INFINITY);
        assert_hit(
            intersect1(tracer, up),
            Hit {
                t: 1.0,
                prim: 0,
                u: 0.05,
                v: 0.55,
            },
            "floor from below",
        );
        // Oblique: from (−0.5, 0.5, 3) towards the floor point (0.5, −0.5, 0), length √11.
        let from = Vec3::new(-0.5, 0.5, 3.0);
        let dir = (Vec3::new(0.5, -0.5, 0.0) - from).normalize();
        assert_hit(
            intersect1(tracer, Ray::new(from, dir, 0.0, f32::INFINITY)),
            Hit {
                t: 11f32.sqrt(),
                prim: 0,
                u: 0.5,
                v: 0.25,
            },
            "oblique",
        );
    }
}

#[test]
fn misses_are_exactly_hit_miss() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        let misses = [
            // Away from everything.
            Ray::new(Vec3::new(0.2, 0.1, 3.0), Vec3::Z, 0.0, f32::INFINITY),
            // Beside the floor.
            down(1.5, 0.0),
            down(-0.3, -1.2),
            // Parallel to the floor, above it.
            Ray::new(Vec3::new(-3.0, 0.3, 0.5), Vec3::X, 0.0, f32::INFINITY),
            // Too short to reach the blocker at t = 2.
            Ray::new(Vec3::new(0.2, 0.1, 3.0), Vec3::NEG_Z, 0.0, 1.9),
        ];
        for (i, ray) in misses.iter().enumerate() {
            assert_eq!(intersect1(tracer, *ray), Hit::MISS, "miss {i}");
            assert!(!occluded1(tracer, *ray), "miss {i} is not occluded");
        }
    }
}

#[test]
fn tnear_skips_nearer_surfaces() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        // Starting past the blocker (t = 2) the floor (t = 3) is the closest hit.
        let ray = Ray::new(Vec3::new(0.2, 0.1, 3.0), Vec3::NEG_Z, 2.5, f32::INFINITY);
        assert_hit(
            intersect1(tracer, ray),
            Hit {
                t: 3.0,
                prim: 0,
                u: 0.05,
                v: 0.55,
            },
            "tnear",
        );
    }
}

#[test]
fn the_interval_is_open_at_tnear_and_closed_at_tfar() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        // Straight down onto floor triangle 1 at t = 3 exactly, nothing else on the way.
        let at =
            |tnear: f32, tfar: f32| Ray::new(Vec3::new(-0.5, 0.5, 3.0), Vec3::NEG_Z, tnear, tfar);
        let before = 3.0 * (1.0 - 1e-4);
        let after = 3.0 * (1.0 + 1e-4);

        assert!(
            !occluded1(tracer, at(0.0, before)),
            "tfar just before the floor"
        );
        assert!(
            occluded1(tracer, at(0.0, after)),
            "tfar just past the floor"
        );
        assert!(
            occluded1(tracer, at(before, after)),
            "a thin interval around the floor"
        );
        assert!(
            !occluded1(tracer, at(after, 10.0)),
            "tnear just past the floor"
        );

        assert_eq!(intersect1(tracer, at(0.0, before)), Hit::MISS);
        let hit = intersect1(tracer, at(0.0, after));
        assert_hit(
            hit,
            Hit {
                t: 3.0,
                prim: 1,
                u: 0.25,
                v: 0.5,
            },
            "tfar just past",
        );
        assert_eq!(intersect1(tracer, at(after, 10.0)), Hit::MISS);

        // The end points themselves, at the distance the back end computes (Embree's may be
        // a float or so off the exact 3: on an AMD EPYC with AVX2, Embree 3.13.5 gives 3 one
        // float short; the BVH gives 3): that hit is in (0, t] but not in (t, 10].
        let t = hit.t;
        assert!(occluded1(tracer, at(0.0, t)), "a hit at t = tfar counts");
        assert_eq!(intersect1(tracer, at(0.0, t)).prim, 1);
        assert!(
            !occluded1(tracer, at(t, 10.0)),
            "a hit at t = tnear does not"
        );
        assert_eq!(intersect1(tracer, at(t, 10.0)), Hit::MISS);
        // One float either side of the end points.
        assert!(
            !occluded1(tracer, at(0.0, t.next_down())),
            "tfar one float short"
        );
        assert!(
            occluded1(tracer, at(t.next_down(), 10.0)),
            "tnear one float short"
        );
        assert!(
            !occluded1(tracer, at(t.next_up(), 10.0)),
            "tnear one float past"
        );
    }
}

#[test]
fn shadow_rays_between_points() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        let eps = 1e-4;
        // From the floor under the blocker up to a light above it: blocked at z = 1.
        let floor = Vec3::new(0.2, 0.1, 0.0);
        let light = Vec3::new(0.2, 0.1, 2.0);
        let shadow = Ray::new(floor, light - floor, eps, 1.0 - eps);
        assert!(occluded1(tracer, shadow));
        // The same towards a light below the blocker: free.
        let low = Vec3::new(0.2, 0.1, 0.9);
        assert!(!occluded1(
            tracer,
            Ray::new(floor, low - floor, eps, 1.0 - eps)
        ));
        // Beside the blocker: free.
        let side = Vec3::new(-0.5, -0.5, 0.0);
        let lamp = Vec3::new(-0.5, -0.5, 2.0);
        assert!(!occluded1(
            tracer,
            Ray::new(side, lamp - side, eps, 1.0 - eps)
        ));
    }
}

#[test]
fn batches_of_every_awkward_size_match_the_analytic_answers() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        let chunk = CHUNK;
        let sizes = [
            0,
            1,
            2,
            15,
            16,
            17,
            63,
            65,
            chunk - 1,
            chunk,
            chunk + 1,
            2 * chunk + 3,
            3 * chunk + 7,
            1001,
        ];
        let pts = points(1001);
        for &n in &sizes {
            let rays: Vec<Ray> = pts[..n].iter().map(|&(x, y)| down(x, y)).collect();
            let mut hits = vec![
                Hit {
                    t: -1.0,
                    prim: 7,
                    u: 0.0,
                    v: 0.0
                };
                n
            ];
            tracer.intersect(&rays, &mut hits);
            for (i, (&(x, y), hit)) in pts[..n].iter().zip(&hits).enumerate() {
                assert_hit(
                    *hit,
                    expected_down(x, y).unwrap(),
                    &format!("size {n}, ray {i} at ({x}, {y})"),
                );
            }
            // Shadow rays stopping between blocker (t = 2) and floor (t = 3): only the blocker counts.
            let short: Vec<Ray> = rays.iter().map(|r| Ray { tfar: 2.5, ..*r }).collect();
            let mut occluded = vec![true; n];
            tracer.occluded(&short, &mut occluded);
            for (i, (&(x, y), &o)) in pts[..n].iter().zip(&occluded).enumerate() {
                let want = expected_down(x, y).unwrap().prim == 2;
                assert_eq!(o, want, "size {n}, shadow ray {i} at ({x}, {y})");
            }
            let mut occluded = vec![false; n];
            tracer.occluded(&rays, &mut occluded);
            for (i, (&(x, y), &o)) in pts[..n].iter().zip(&occluded).enumerate() {
                assert_eq!(
                    o,
                    expected_down(x, y).unwrap().is_hit(),
                    "size {n}, long ray {i}"
                );
            }
        }
        // The mix is not degenerate: every outcome occurs in the largest batch.
        let prims: Vec<u32> = pts
            .iter()
            .map(|&(x, y)| expected_down(x, y).unwrap().prim)
            .collect();
        for prim in [0, 1, 2, Hit::NONE] {
            assert!(
                prims.iter().filter(|&&p| p == prim).count() > 20,
                "prim {prim} is rare"
            );
        }
    }
}

#[test]
fn many_threads_give_the_answers_of_one() {
    for tracer in tracers() {
        let tracer = tracer.as_ref();
        eprintln!("back end {}", tracer.backend());
        let pts = points(20_000);
        let rays: Vec<Ray> = pts.iter().map(|&(x, y)| down(x, y)).collect();
        let short: Vec<Ray> = rays.iter().map(|r| Ray { tfar: 2.5, ..*r }).collect();

        let mut want_hits = vec![Hit::MISS; rays.len()];
        tracer.intersect(&rays, &mut want_hits);
        let mut want_occluded = vec![false; rays.len()];
        tracer.occluded(&short, &mut want_occluded);

        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(8)
            .build()
            .unwrap();
        for batch in [1, 7, 100, CHUNK + 3, 1000] {
            let (hits, occluded): (Vec<Hit>, Vec<bool>) = pool.install(|| {
                let mut hits = vec![Hit::MISS; rays.len()];
                hits.par_chunks_mut(batch)
                    .zip(rays.par_chunks(batch))
                    .for_each(|(h, r)| tracer.intersect(r, h));
                let mut occluded = vec![false; rays.len()];
                occluded
                    .par_chunks_mut(batch)
                    .zip(short.par_chunks(batch))
                    .for_each(|(o, r)| tracer.occluded(r, o));
                (hits, occluded)
            });
            assert_eq!(hits, want_hits, "batch {batch}");
            assert_eq!(occluded, want_occluded, "batch {batch}");
        }
        let blocked = want_occluded.iter().filter(|&&o| o).count();
        assert!(
            blocked > 500 && blocked < 19_500,
            "{blocked} of 20000 shadow rays blocked"
        );
    }
}
