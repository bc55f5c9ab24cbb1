//! Bounding cones of directions, and the angle bounds that Lightcuts' error bounds are made of.

use std::f32::consts::PI;

use glam::Vec3;

/// All directions within `acos(cos_half)` of `axis`; `cos_half = -1` is the whole sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    /// Unit axis.
    pub axis: Vec3,
    /// Cosine of the half-angle.
    pub cos_half: f32,
}

impl Cone {
    /// The whole sphere of directions.
    pub const SPHERE: Cone = Cone {
        axis: Vec3::Z,
        cos_half: -1.0,
    };

    /// The single direction `axis` (unit).
    pub fn direction(axis: Vec3) -> Cone {
        Cone {
            axis,
            cos_half: 1.0,
        }
    }

    /// Whether this is the whole sphere.
    pub fn is_sphere(&self) -> bool {
        self.cos_half <= -1.0
    }

    /// The half-angle in radians.
    pub fn half_angle(&self) -> f32 {
        self.cos_half.clamp(-1.0, 1.0).acos()
    }

    /// The smallest cone (of this construction) holding both (after pbrt-v4's `Union`).
    pub fn union(a: Cone, b: Cone) -> Cone {
        if a.is_sphere() || b.is_sphere() {
            return Cone::SPHERE;
        }
        // Two equal cones (the VPLs of one flat wall: 99.9 % of the unions in the light tree
        // of the many small lights' 100k VPLs) are their union; the steps below would find θ_d
        // = 0 and return `a` too, after three inverse cosines and sines.
        if a == b {
            return a;
        }
        let (theta_a, theta_b) = (a.half_angle(), b.half_angle());
        let theta_d = angle_between(a.axis, b.axis);
        if (theta_d + theta_b).min(PI) <= theta_a {
            return a;
        }
        if (theta_d + theta_a).min(PI) <= theta_b {
            return b;
        }
        let theta_o = 0.5 * (theta_a + theta_d + theta_b);
        if theta_o >= PI {
            return Cone::SPHERE;
        }
        // Rotate a's axis towards b's by θ_o − θ_a about their common normal.
        let theta_r = theta_o - theta_a;
        let w = a.axis.cross(b.axis);
        if w.length_squared() < 1e-12 {
            return Cone::SPHERE;
        }
        let axis = rotate(a.axis, w.normalize(), theta_r).normalize();
        // A hair of slack so that rounding never leaves a child poking out.
        Cone {
            axis,
            cos_half: (theta_o * (1.0 + 1e-5) + 1e-6).min(PI).cos(),
        }
    }

    /// Whether `inner` lies within this cone (with a tolerance of `slack` radians).
    pub fn contains(&self, inner: &Cone, slack: f32) -> bool {
        if self.is_sphere() {
            return true;
        }
        if inner.is_sphere() {
            return false;
        }
        let theta_d = angle_between(self.axis, inner.axis);
        theta_d + inner.half_angle() <= self.half_angle() + slack
    }
}

/// The angle between unit vectors, accurate near 0 and π too (where `acos` of the dot
/// product loses half the digits).
pub fn angle_between(a: Vec3, b: Vec3) -> f32 {
    if a.dot(b) < 0.0 {
        PI - 2.0 * (0.5 * (a + b).length()).min(1.0).asin()
    } else {
        2.0 * (0.5 * (a - b).length()).min(1.0).asin()
    }
}

/// Rotate `v` about unit `axis` by `angle` (Rodrigues).
fn rotate(v: Vec3, axis: Vec3, angle: f32) -> Vec3 {
    let (s, c) = angle.sin_cos();
    v * c + axis.cross(v) * s + axis * axis.dot(v) * (1.0 - c)
}

/// An upper bound of `cos ∠(axis, v)` over every `v` in the box `[lo, hi]`, clamped to ≥ 0.
///
/// In a frame whose z is `axis`, the box's extent along each frame axis is exact (centre ±
/// half-size projected on |axis|); then `cos ≤ z_max / √(z_max² + r²_min)` with `r_min` the
/// least distance of that extent from the z axis.
#[inline]
pub fn max_cos_in_box(axis: Vec3, lo: Vec3, hi: Vec3) -> f32 {
    AxisFrame::new(axis).max_cos_in_box(lo, hi)
}

/// An axis with its orthonormal frame (and their absolute values), for many
/// [`max_cos_in_box`] of one axis: a receiver's normal against every node it is bounded by.
#[derive(Clone, Copy, Debug)]
pub struct AxisFrame {
    axis: Vec3,
    abs_axis: Vec3,
    t: Vec3,
    abs_t: Vec3,
    b: Vec3,
    abs_b: Vec3,
}

impl AxisFrame {
    /// The frame of the unit vector `axis`.
    pub fn new(axis: Vec3) -> Self {
        let (t, b) = axis.any_orthonormal_pair();
        Self {
            axis,
            abs_axis: axis.abs(),
            t,
            abs_t: t.abs(),
            b,
            abs_b: b.abs(),
        }
    }

    /// [`max_cos_in_box`] of this axis.
    #[inline]
    pub fn max_cos_in_box(&self, lo: Vec3, hi: Vec3) -> f32 {
        cos_in_frame(
            [self.axis, self.t, self.b],
            [self.abs_axis, self.abs_t, self.abs_b],
            lo,
            hi,
        )
    }
}

/// [`max_cos_in_box`] in the frame `(axis, t, b)` with its absolute values `abs`.
#[inline(always)]
fn cos_in_frame(
    [axis, t, b]: [Vec3; 3],
    [abs_axis, abs_t, abs_b]: [Vec3; 3],
    lo: Vec3,
    hi: Vec3,
) -> f32 {
    if lo.cmple(Vec3::ZERO).all() && hi.cmpge(Vec3::ZERO).all() {
        return 1.0;
    }
    let (c, h) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    let z1 = c.dot(axis) + h.dot(abs_axis);
    if z1 <= 0.0 {
        return 0.0;
    }
    let dx = (c.dot(t).abs() - h.dot(abs_t)).max(0.0);
    let dy = (c.dot(b).abs() - h.dot(abs_b)).max(0.0);
    (z1 / (z1 * z1 + dx * dx + dy * dy).sqrt()).min(1.0)
}

/// What [`max_cos_cone_box`] derives from a cone with a division or a square root, prepared
/// once for a cone bounded against many boxes (a light-tree node's): the factor `a` of its
/// axis's frame (Duff et al. 2017, as glam's `any_orthonormal_pair`) and the sine of its
/// half-angle. 8 bytes, where the frame itself would be 24.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ConeFrame {
    a: f32,
    sin_half: f32,
}

impl ConeFrame {
    /// The frame of `cone`.
    pub fn new(cone: &Cone) -> Self {
        let z = cone.axis.z;
        Self {
            a: -1.0 / (z.signum() + z),
            sin_half: (1.0 - cone.cos_half * cone.cos_half).max(0.0).sqrt(),
        }
    }

    /// The two unit vectors that make a frame with `axis` (the cone's): glam's
    /// `axis.any_orthonormal_pair()`, the same operations in the same order, with `a` prepared.
    #[inline(always)]
    fn pair(&self, axis: Vec3) -> (Vec3, Vec3) {
        let (x, y, a) = (axis.x, axis.y, self.a);
        let sign = axis.z.signum();
        let b = x * y * a;
        (
            Vec3::new(1.0 + sign * x * x * a, sign * b, -sign * x),
            Vec3::new(b, sign + y * y * a, -y),
        )
    }
}

/// An upper bound of `cos ∠(n, v)` for `n` in `cone` and `v` in the box `[lo, hi]`, ≥ 0:
/// `cos(max(0, θ_min − θ_cone))`, with θ_min the least angle between the axis and the box,
/// expanded as `cos θ_min cos θ_cone + sin θ_min sin θ_cone` (no inverse trigonometry).
#[inline]
pub fn max_cos_cone_box(cone: &Cone, lo: Vec3, hi: Vec3) -> f32 {
    max_cos_cone_box_in(cone, &ConeFrame::new(cone), lo, hi)
}

/// [`max_cos_cone_box`] with the cone's `frame` prepared ([`ConeFrame::new`] of `cone`): the
/// same operations, so the same bound.
#[inline]
pub fn max_cos_cone_box_in(cone: &Cone, frame: &ConeFrame, lo: Vec3, hi: Vec3) -> f32 {
    if cone.is_sphere() {
        return 1.0;
    }
    let (t, b) = frame.pair(cone.axis);
    let cos_min = cos_in_frame(
        [cone.axis, t, b],
        [cone.axis.abs(), t.abs(), b.abs()],
        lo,
        hi,
    );
    if cos_min >= cone.cos_half {
        return 1.0;
    }
    let sin_min = (1.0 - cos_min * cos_min).max(0.0).sqrt();
    (cos_min * cone.cos_half + sin_min * frame.sin_half).clamp(0.0, 1.0)
}

/// An upper bound of `cos ∠(n, d)` for `n` in `a` and `d` in `b`, ≥ 0.
pub fn max_cos_cone_cone(a: &Cone, b: &Cone) -> f32 {
    if a.is_sphere() || b.is_sphere() {
        return 1.0;
    }
    let theta = angle_between(a.axis, b.axis) - a.half_angle() - b.half_angle();
    if theta <= 0.0 {
        1.0
    } else {
        theta.cos().max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};
    use crate::warp::sample_sphere;

    fn random_dir(r: &mut Rng) -> Vec3 {
        sample_sphere(r.next_f32(), r.next_f32())
    }

    #[test]
    fn union_contains_both() {
        let mut r = Rng::new(0, Domain::Method, 0);
        for _ in 0..2000 {
            let a = Cone {
                axis: random_dir(&mut r),
                cos_half: r.next_f32() * 2.0 - 1.0,
            };
            let b = Cone {
                axis: random_dir(&mut r),
                cos_half: r.next_f32() * 2.0 - 1.0,
            };
            let u = Cone::union(a, b);
            assert!(
                u.contains(&a, 1e-4) && u.contains(&b, 1e-4),
                "{a:?} {b:?} {u:?}"
            );
        }
        let x = Cone::direction(Vec3::X);
        let u = Cone::union(x, Cone::direction(Vec3::Y));
        assert!((u.half_angle() - std::f32::consts::FRAC_PI_4).abs() < 1e-3);
    }

    /// The prepared frame gives the bound of [`max_cos_cone_box`] as it was written before
    /// frames were prepared (each call making its own), bit for bit.
    #[test]
    fn a_prepared_frame_gives_the_same_bound() {
        let before = |cone: &Cone, lo: Vec3, hi: Vec3| {
            if cone.is_sphere() {
                return 1.0;
            }
            let cos_min = max_cos_in_box(cone.axis, lo, hi);
            if cos_min >= cone.cos_half {
                return 1.0;
            }
            let sin_min = (1.0 - cos_min * cos_min).max(0.0).sqrt();
            let sin_half = (1.0 - cone.cos_half * cone.cos_half).max(0.0).sqrt();
            (cos_min * cone.cos_half + sin_min * sin_half).clamp(0.0, 1.0)
        };
        let mut r = Rng::new(4, Domain::Method, 0);
        let mut inside = 0;
        for k in 0..20000 {
            let cone = Cone {
                axis: random_dir(&mut r),
                cos_half: if k % 50 == 0 {
                    -1.0
                } else {
                    r.next_f32() * 2.0 - 1.0
                },
            };
            let a = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 2.0 - 1.0;
            let d = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 0.5;
            let (lo, hi) = (a, a + d);
            let want = before(&cone, lo, hi);
            let got = max_cos_cone_box_in(&cone, &ConeFrame::new(&cone), lo, hi);
            assert_eq!(got.to_bits(), want.to_bits(), "{cone:?} [{lo}, {hi}]");
            assert_eq!(max_cos_cone_box(&cone, lo, hi).to_bits(), want.to_bits());
            inside += (want < 1.0 && want > 0.0) as u32;
        }
        assert!(inside > 5000, "{inside}");
        // The frame is glam's, bit for bit, at the poles and signed zeros too.
        let mut axes = vec![
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            -Vec3::Y,
            Vec3::new(1.0, 0.0, -0.0),
        ];
        axes.extend((0..2000).map(|_| random_dir(&mut r)));
        for axis in axes {
            let cone = Cone {
                axis,
                cos_half: 0.5,
            };
            let (t, b) = ConeFrame::new(&cone).pair(axis);
            let (gt, gb) = axis.any_orthonormal_pair();
            for (x, y) in t.to_array().into_iter().zip(gt.to_array()) {
                assert_eq!(x.to_bits(), y.to_bits(), "{axis}");
            }
            for (x, y) in b.to_array().into_iter().zip(gb.to_array()) {
                assert_eq!(x.to_bits(), y.to_bits(), "{axis}");
            }
        }
    }

    #[test]
    fn box_and_cone_bounds_hold_on_samples() {
        let mut r = Rng::new(1, Domain::Method, 0);
        for _ in 0..500 {
            let c = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 6.0 - 3.0;
            let e = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
            let (lo, hi) = (c - e, c + e);
            let cone = Cone {
                axis: random_dir(&mut r),
                cos_half: r.next_f32(),
            };
            let bound = max_cos_cone_box(&cone, lo, hi);
            let axis_bound = max_cos_in_box(cone.axis, lo, hi);
            for _ in 0..50 {
                let v = lo + (hi - lo) * Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
                let v = v.normalize();
                assert!(cone.axis.dot(v) <= axis_bound + 1e-5);
                // A normal inside the cone: rotate the axis towards v by at most the half-angle.
                let ang = cone.axis.dot(v).clamp(-1.0, 1.0).acos();
                let w = cone.axis.cross(v);
                if w.length_squared() > 1e-10 {
                    let n = rotate(
                        cone.axis,
                        w.normalize(),
                        ang.min(cone.half_angle() * r.next_f32()),
                    );
                    assert!(n.dot(v) <= bound + 1e-4, "{} > {bound}", n.dot(v));
                }
            }
        }
    }
}
