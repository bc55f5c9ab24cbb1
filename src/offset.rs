//! The one ray-offset policy: where rays leave surfaces from, and how far off them.
//!
//! A point on a triangle rebuilt in f32 from barycentrics is off the true surface by a few
//! units of rounding of the triangle's own coordinates, and an f32 ray–triangle test near it
//! errs by as much; neither depends on the rest of the scene. So every point that rays leave
//! from (gather points, VPLs) is placed by [`surface_point`]:
//!
//! - its offset, the distance rays start off the surface along the normal, is
//!   [`OFFSET_ULPS`] units of rounding of the largest coordinate magnitude of its triangle
//!   ([`ray_offset`]); a far-away triangle moves only its own points' offsets;
//! - the point is pulled inside its triangle until it is at least twice its offset from each
//!   edge, so that at a seam (a ceiling meeting a wall) the ray origin is on the room's side of
//!   the neighbouring surface, not a rounding error behind it. Twice the offset keeps the
//!   origin inside any corner wider than atan(1/2) ≈ 27°.
//!
//! Rays leave with [`spawn_ray`]; shadow rays are [`crate::shading::shadow_ray`].

use glam::Vec3;

use crate::accel::Ray;

/// The ray offset in units of rounding (2⁻²⁴) of a triangle's largest coordinate magnitude:
/// 256, about ten times the error bound of an f32 ray–triangle test at those coordinates
/// (see [`crate::verify::crosscheck`]).
pub const OFFSET_ULPS: f32 = 256.0;

/// Unit roundoff of f32.
const UNIT_ROUNDOFF: f32 = f32::EPSILON / 2.0;

/// The distance rays start off a surface point of the triangle with vertices `v`.
#[inline]
pub fn ray_offset(v: &[Vec3; 3]) -> f32 {
    let magnitude = v[0].abs().max(v[1].abs()).max(v[2].abs()).max_element();
    (OFFSET_ULPS * UNIT_ROUNDOFF * magnitude).max(f32::MIN_POSITIVE)
}

/// The distance rays start off (or stop short of) a point in free space, such as a point light.
#[inline]
pub fn point_offset(p: Vec3) -> f32 {
    (OFFSET_ULPS * UNIT_ROUNDOFF * p.abs().max_element()).max(f32::MIN_POSITIVE)
}

/// A point on a triangle that rays may leave from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The point, at least `2 · offset` inside every edge of its triangle.
    pub position: Vec3,
    /// How far rays start off the surface ([`ray_offset`]).
    pub offset: f32,
}

/// The point of the triangle with vertices `v` at barycentrics `(b1, b2)` (the weights of its
/// second and third vertex), pulled inside the triangle as the offset policy requires.
pub fn surface_point(v: &[Vec3; 3], b1: f32, b2: f32) -> SurfacePoint {
    let offset = ray_offset(v);
    let [a, b, c] = *v;
    let mut bary = [1.0 - b1 - b2, b1, b2];
    // Distance to the edge opposite vertex k is bary[k] · height[k], height = 2 · area / edge.
    let twice_area = (b - a).cross(c - a).length();
    let edges = [(c - b).length(), (a - c).length(), (b - a).length()];
    let inset = 2.0 * offset;
    let min_bary = edges.map(|e| inset * e / twice_area);
    if (0..3).any(|k| bary[k] < min_bary[k]) {
        let total: f32 = min_bary.iter().sum();
        bary = if total < 1.0 {
            // Shrink the triangle towards the region `bary ≥ min_bary`: points well inside stay
            // where they are up to the inset, points near an edge move in by it.
            let clamped = bary.map(|x| x.clamp(0.0, 1.0));
            let sum: f32 = clamped.iter().sum();
            let scale = (1.0 - total) / sum.max(f32::MIN_POSITIVE);
            [0, 1, 2].map(|k| min_bary[k] + clamped[k] * scale)
        } else {
            // A triangle smaller than the inset: its centroid.
            [1.0 / 3.0; 3]
        };
    }
    SurfacePoint {
        position: a + (b - a) * bary[1] + (c - a) * bary[2],
        offset,
    }
}

/// A ray leaving surface point `p` (normal `n`, offset `offset`) in direction `dir`, starting
/// `offset` off the surface on the side `dir` leaves to.
#[inline]
pub fn spawn_ray(p: Vec3, n: Vec3, dir: Vec3, offset: f32) -> Ray {
    let origin = if n.dot(dir) >= 0.0 {
        p + n * offset
    } else {
        p - n * offset
    };
    Ray::new(origin, dir, 0.0, f32::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_scale_with_the_triangle_not_the_scene() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let o = ray_offset(&tri);
        assert_eq!(o, 256.0 * f32::EPSILON / 2.0);
        // The same triangle far away, and scaled down: the offset follows its coordinates.
        let far = tri.map(|v| v + Vec3::splat(1e6));
        assert_eq!(ray_offset(&far), o * (1e6 + 1.0));
        let tiny = tri.map(|v| v * 0.5f32.powi(20));
        assert_eq!(ray_offset(&tiny), o * 0.5f32.powi(20));
    }

    #[test]
    fn surface_points_keep_twice_their_offset_from_every_edge() {
        for scale in [1e-5f32, 1.0, 1e4] {
            let tri = [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(2.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ]
            .map(|v| v * scale + Vec3::new(3.0, 5.0, 7.0) * scale);
            // Corners, edge points and a point just outside an edge.
            for (b1, b2) in [
                (0.0, 0.0),
                (1.0, 0.0),
                (0.0, 1.0),
                (0.5, 0.0),
                (0.5, 0.5),
                (-1e-7, 0.3),
            ] {
                let p = surface_point(&tri, b1, b2);
                let local = (p.position - tri[0]) / scale;
                // Distances to the three edges y = 0, x = 0 and x/2 + y = 1, in scene units.
                let d = [
                    local.y,
                    local.x,
                    (1.0 - local.x / 2.0 - local.y) * 2.0 / 5f32.sqrt(),
                ]
                .map(|d| d * scale);
                for d in d {
                    assert!(
                        d >= 1.99 * p.offset,
                        "{scale} {b1} {b2}: {d} < 2 × {}",
                        p.offset
                    );
                }
                assert!(local.z.abs() < 1e-3, "stays in the plane");
            }
            // A point well inside does not move.
            let inside = surface_point(&tri, 0.25, 0.25);
            let expected = tri[0] + (tri[1] - tri[0]) * 0.25 + (tri[2] - tri[0]) * 0.25;
            assert_eq!(inside.position, expected);
        }
        // A triangle smaller than the inset collapses to its centroid.
        let big = 1e6;
        let sliver = [
            Vec3::splat(big),
            Vec3::splat(big) + Vec3::X * 0.01,
            Vec3::splat(big) + Vec3::Y * 0.01,
        ];
        let p = surface_point(&sliver, 0.0, 0.0);
        let centroid = (sliver[0] + sliver[1] + sliver[2]) / 3.0;
        assert!((p.position - centroid).length() < 1e-1);
    }
}
