//! The one shading function `U_ij` and the one ray-offset policy, used by every method.
//!
//! `U_ij = I_j · f_r(x_i, ω_o, ω_ij) · cos θ_i · cos θ_j / max(d_ij², d_min²)` is the
//! unshadowed contribution of VPL j to gather point i (methods.md §0); `A_ij = V_ij · U_ij`.
//! Methods differ only in which `V_ij` they trace, so they must all call [`unshadowed`] and
//! build their shadow rays with [`shadow_ray`].
//!
//! BRDF: `f_r = k_d / π + k_s · (n + 2) / 2π · max(0, ω_r · ω_i)ⁿ`, with ω_r the mirror
//! direction of ω_o (the normalised Phong lobe of Lafortune & Willems 1994).
//!
//! ## Ray offsets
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
//! A shadow ray runs from its gather point's offset origin to the VPL's offset point (for a
//! point light, to the light itself, stopping its offset short).

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;

use crate::accel::{Ray, Tracer};
use crate::gather::GatherPoint;
use crate::scene::{Bounds, Material, Scene};
use crate::vpl::{Vpl, VplKind};

/// The ray offset in units of rounding (2⁻²⁴) of a triangle's largest coordinate magnitude:
/// 256, about ten times the error bound of an f32 ray–triangle test at those coordinates
/// (see `verify::crosscheck`).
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

/// Scene-wide constants of shading: `d_min²`.
#[derive(Clone, Copy, Debug)]
pub struct Shading {
    /// `d_min²` of the clamped geometry term.
    pub d_min2: f32,
    /// Whether `d_min` is the scene file's `vpl.clamp_distance` (else it was derived from the
    /// view, see [`Shading::new`]).
    pub clamp_from_scene: bool,
}

impl Shading {
    /// The constants of `scene`. `d_min` is the scene's `vpl.clamp_distance`; where that is
    /// missing, 0.05 × half the diagonal of the box around what the camera sees
    /// ([`crate::gather::view_bounds`], probed with `tracer`) and the lights, so that a stray
    /// triangle far away cannot move it (though zooming the camera can: hence the warning
    /// [`Shading::warning`]).
    pub fn new(scene: &Scene, tracer: &dyn Tracer) -> Self {
        if let Some(d) = scene.vpl.clamp_distance {
            return Self {
                d_min2: d * d,
                clamp_from_scene: true,
            };
        }
        let mut seen = crate::gather::view_bounds(scene, tracer);
        for &t in &scene.emitters {
            for p in scene.triangle(t) {
                seen.grow(p);
            }
        }
        for l in &scene.point_lights {
            seen.grow(l.position);
        }
        if seen == Bounds::EMPTY {
            // Nothing in view and only directional lights: the scene's own box.
            seen = scene.bounds;
        }
        let d = 0.05 * 0.5 * seen.diagonal().length();
        Self {
            d_min2: d * d,
            clamp_from_scene: false,
        }
    }

    /// `d_min`.
    pub fn clamp_distance(&self) -> f32 {
        self.d_min2.sqrt()
    }

    /// What to tell the user about `d_min`, when it did not come from the scene file.
    pub fn warning(&self) -> Option<String> {
        (!self.clamp_from_scene).then(|| {
            format!(
                "the scene sets no vpl.clamp_distance: using d_min = {:.4e}, 0.05 × half the \
                 diagonal of what the camera sees; set it in the scene file so that the \
                 lighting does not change with the view",
                self.clamp_distance()
            )
        })
    }
}

/// The BRDF `f_r(ω_o, ω_i)` for unit `n`, `wo`, `wi` on the same side.
#[inline]
pub fn brdf(m: &Material, n: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
    let diffuse = m.kd * FRAC_1_PI;
    if !m.is_glossy() {
        return diffuse;
    }
    let wr = 2.0 * n.dot(wo) * n - wo;
    let c = wr.dot(wi);
    if c <= 0.0 {
        return diffuse;
    }
    diffuse + m.ks * ((m.ns + 2.0) * 0.5 * FRAC_1_PI * c.powf(m.ns))
}

/// Direction from the gather point towards the VPL (unit) and the squared distance
/// (`None` for a directional VPL, which is infinitely far).
#[inline]
pub fn direction_to(x: Vec3, vpl: &Vpl) -> (Vec3, Option<f32>) {
    match vpl.kind {
        VplKind::Directional => (vpl.normal, None),
        _ => {
            let d = vpl.position - x;
            let d2 = d.length_squared();
            (d / d2.sqrt(), Some(d2))
        }
    }
}

/// `U_ij`, RGB: the contribution of `vpl` to `gp` without visibility.
#[inline]
pub fn unshadowed(gp: &GatherPoint, m: &Material, vpl: &Vpl, d_min2: f32) -> Vec3 {
    let (wi, d2) = direction_to(gp.position, vpl);
    if d2 == Some(0.0) {
        // A VPL exactly at the gather point has no direction: it contributes nothing.
        return Vec3::ZERO;
    }
    let cos_theta_i = gp.normal.dot(wi);
    if cos_theta_i <= 0.0 {
        return Vec3::ZERO;
    }
    let geometry = match (vpl.kind, d2) {
        (VplKind::Oriented, Some(d2)) => {
            let cos_theta_j = -vpl.normal.dot(wi);
            if cos_theta_j <= 0.0 {
                return Vec3::ZERO;
            }
            cos_theta_i * cos_theta_j / d2.max(d_min2)
        }
        (VplKind::Omni, Some(d2)) => cos_theta_i / d2.max(d_min2),
        _ => cos_theta_i,
    };
    vpl.intensity * brdf(m, gp.normal, gp.wo, wi) * geometry
}

/// Luminance (Rec. 709 weights), the scalar the matrix methods work in.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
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

/// The shadow ray from gather point `gp` to `vpl`: from the gather point's offset origin to the
/// VPL's offset point (for a point light, its offset short of the light; for a directional
/// VPL, to infinity).
#[inline]
pub fn shadow_ray(gp: &GatherPoint, vpl: &Vpl) -> Ray {
    let origin = gp.position + gp.normal * gp.offset;
    let (target, short) = match vpl.kind {
        VplKind::Directional => return Ray::new(origin, vpl.normal, 0.0, f32::INFINITY),
        VplKind::Oriented => (vpl.position + vpl.normal * vpl.offset, 0.0),
        VplKind::Omni => (vpl.position, vpl.offset),
    };
    let d = target - origin;
    let len = d.length();
    Ray::new(origin, d / len, 0.0, (len - short).max(0.0))
}

/// Uniform sampling of the hemisphere around `n` weighted by cosine (pdf cos θ / π).
pub fn sample_cosine(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = n.any_orthonormal_pair();
    let z = (1.0 - u1).max(0.0).sqrt();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

/// Uniform sampling of the unit sphere (pdf 1 / 4π).
pub fn sample_sphere(u1: f32, u2: f32) -> Vec3 {
    let z = 1.0 - 2.0 * u1;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

    fn gp(n: Vec3) -> GatherPoint {
        GatherPoint {
            position: Vec3::ZERO,
            normal: n,
            wo: n,
            material: 0,
            prim: 0,
            pixel: 0,
            weight: 1.0,
            offset: 0.01,
        }
    }

    #[test]
    fn point_light_geometry_matches_inverse_square_cosine() {
        let m = Material::diffuse("d", Vec3::splat(0.5));
        let v = Vpl {
            position: Vec3::new(1.0, 2.0, 0.0),
            normal: Vec3::Z,
            intensity: Vec3::splat(10.0),
            kind: VplKind::Omni,
            offset: 0.0,
        };
        let u = unshadowed(&gp(Vec3::Y), &m, &v, 0.0);
        let d2 = 5.0f32;
        let expected = 10.0 * 0.5 / PI * (2.0 / d2.sqrt()) / d2;
        assert!(
            (u.x - expected).abs() < 1e-6 * expected,
            "{u} vs {expected}"
        );
        // Clamped when closer than d_min.
        let clamped = unshadowed(&gp(Vec3::Y), &m, &v, 9.0);
        assert!((clamped.x - expected * d2 / 9.0).abs() < 1e-6);
    }

    #[test]
    fn oriented_vpl_is_one_sided_and_receiver_is_one_sided() {
        let m = Material::diffuse("d", Vec3::ONE);
        let mut v = Vpl {
            position: Vec3::new(0.0, 1.0, 0.0),
            normal: -Vec3::Y,
            intensity: Vec3::ONE,
            kind: VplKind::Oriented,
            offset: 0.0,
        };
        let lit = unshadowed(&gp(Vec3::Y), &m, &v, 0.0);
        assert!((lit.x - FRAC_1_PI).abs() < 1e-6);
        v.normal = Vec3::Y;
        assert_eq!(unshadowed(&gp(Vec3::Y), &m, &v, 0.0), Vec3::ZERO);
        v.normal = -Vec3::Y;
        assert_eq!(unshadowed(&gp(-Vec3::Y), &m, &v, 0.0), Vec3::ZERO);
    }

    #[test]
    fn phong_lobe_integrates_to_ks_at_normal_incidence() {
        // ∫ f_r cos θ_i dω over the hemisphere for ω_o = n equals k_s for the normalised lobe
        // (up to the energy lost below the horizon, which is zero at normal incidence).
        let m = Material {
            name: "g".into(),
            kd: Vec3::ZERO,
            ks: Vec3::ONE,
            ns: 20.0,
            ke: Vec3::ZERO,
        };
        let n = Vec3::Z;
        let mut rng = Rng::new(0, Domain::Method, 0);
        let samples = 400_000;
        let mut sum = 0.0f64;
        for _ in 0..samples {
            // Uniform hemisphere: pdf 1 / 2π.
            let mut d = sample_sphere(rng.next_f32(), rng.next_f32());
            if d.z < 0.0 {
                d.z = -d.z;
            }
            sum += (brdf(&m, n, n, d).x * d.z * 2.0 * PI) as f64;
        }
        let albedo = sum / samples as f64;
        assert!((albedo - 1.0).abs() < 0.02, "{albedo}");
    }

    #[test]
    fn shadow_ray_runs_between_the_offset_points() {
        let v = Vpl {
            position: Vec3::new(0.0, 3.0, 0.0),
            normal: -Vec3::Y,
            intensity: Vec3::ONE,
            kind: VplKind::Oriented,
            offset: 0.02,
        };
        let r = shadow_ray(&gp(Vec3::Y), &v);
        assert!((r.origin - Vec3::new(0.0, 0.01, 0.0)).length() < 1e-6);
        assert!(
            (r.at(r.tfar).y - (3.0 - 0.02)).abs() < 1e-5,
            "{}",
            r.at(r.tfar)
        );
        assert!((r.dir.length() - 1.0).abs() < 1e-6);
        // A point light: the ray stops its offset short of the light.
        let p = Vpl {
            kind: VplKind::Omni,
            ..v
        };
        let r = shadow_ray(&gp(Vec3::Y), &p);
        assert!((r.at(r.tfar).y - (3.0 - 0.02)).abs() < 1e-5);
    }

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

    #[test]
    fn cosine_samples_have_the_right_mean() {
        let mut rng = Rng::new(0, Domain::Method, 1);
        let n = Vec3::new(1.0, 1.0, 0.0).normalize();
        let mut mean_cos = 0.0;
        for _ in 0..100_000 {
            let d = sample_cosine(n, rng.next_f32(), rng.next_f32());
            assert!(d.dot(n) >= -1e-6);
            mean_cos += d.dot(n) as f64;
        }
        // E[cos θ] under pdf cos θ / π is 2/3.
        assert!((mean_cos / 100_000.0 - 2.0 / 3.0).abs() < 0.005);
    }
}
