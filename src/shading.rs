//! The one shading function `U_ij` and the one shadow ray, used by every method.
//!
//! `U_ij = I_j · f_r(x_i, ω_o, ω_ij) · cos θ_i · cos θ_j / max(d_ij², d_min²)` is the
//! unshadowed contribution of VPL j to gather point i (methods.md §0); `A_ij = V_ij · U_ij`.
//! Methods differ only in which `V_ij` they trace, so they must all call [`unshadowed`] (or
//! [`ShadingPoint::unshadowed`], the same function with the gather point's BRDF prepared once
//! for many VPLs) and build their shadow rays with [`shadow_ray`].
//!
//! BRDF: `f_r = k_d / π + k_s · (n + 2) / 2π · max(0, ω_r · ω_i)ⁿ`, with ω_r the mirror
//! direction of ω_o (the normalised Phong lobe of Lafortune & Willems 1994).
//!
//! Shadow rays run between the offset points of [`crate::offset`]: from the gather point's
//! offset origin to the VPL's offset point (for a point light, to the light itself, stopping
//! its offset short).

use std::f32::consts::FRAC_1_PI;

use glam::Vec3;

use crate::accel::{Ray, Tracer};
use crate::gather::GatherPoint;
use crate::scene::{Bounds, Material, Scene};
use crate::vpl::{Vpl, VplKind};

/// Scene-wide constants of shading: `d_min²`.
#[derive(Clone, Copy, Debug)]
pub struct Shading {
    /// `d_min²` of the clamped geometry term.
    pub d_min2: f32,
    /// Whether `d_min` is the scene's `vpl.clamp_distance`, from its file or the command line
    /// (else it was derived from the view, see [`Shading::new`]).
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
                 diagonal of what the camera sees; set it in the scene file (or with \
                 --clamp-distance) so that the lighting does not change with the view",
                self.clamp_distance()
            )
        })
    }
}

/// The normalisation of the Phong lobe of exponent `ns`: (ns + 2) / 2π.
#[inline]
pub fn lobe_norm(ns: f32) -> f32 {
    (ns + 2.0) * 0.5 * FRAC_1_PI
}

/// The BRDF's diffuse part k_d / π (RGB).
#[inline]
pub fn diffuse_part(m: &Material) -> Vec3 {
    m.kd * FRAC_1_PI
}

/// The peak of the BRDF's Phong lobe, k_s (n + 2) / 2π (RGB; zero for a diffuse material).
#[inline]
pub fn lobe_peak(m: &Material) -> Vec3 {
    if m.is_glossy() {
        m.ks * lobe_norm(m.ns)
    } else {
        Vec3::ZERO
    }
}

/// The BRDF `f_r(ω_o, ω_i)` for unit `n`, `wo`, `wi` on the same side.
#[inline]
pub fn brdf(m: &Material, n: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
    Bsdf::new(m, n, wo).eval(wi)
}

/// The BRDF of one material at one normal and outgoing direction, with what does not depend
/// on ω_i computed once: for the many VPLs of a gather point (or the many gather points of a
/// column, each with its own).
#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    /// k_d / π.
    diffuse: Vec3,
    /// The Phong lobe; `None` for a diffuse material.
    lobe: Option<Lobe>,
}

/// A normalised Phong lobe at one gather point.
#[derive(Clone, Copy, Debug)]
struct Lobe {
    /// k_s.
    ks: Vec3,
    /// (n + 2) / 2π.
    norm: f32,
    /// n.
    ns: f32,
    /// ω_r, the mirror direction.
    wr: Vec3,
    /// Where ω_r · ω_i is below this, `powf` gives cosⁿ exactly 0 ([`zero_below`]).
    zero_below: f32,
}

/// A cosine below which `c.powf(ns)` is exactly 0: cⁿ is then below 2⁻¹⁵², a quarter of half
/// the least subnormal (2⁻¹⁵⁰), and glibc's `powf`, which works in double precision and rounds
/// once, rounds it to 0 (the test below checks that `powf` does). It is 2^(−k + f) with k = ⌈152 / n⌉, f = k − 152 / n, with the convex 2^f
/// bounded from below by the greater of its tangents at 0 and 1, 1 + f ln 2 and
/// 2 (1 − (1 − f) ln 2): at most 6 % under the exact 2^(−152/n), whose own `powf` would cost
/// what it saves. On the glossy floor's Phong lobe (n = 300) it is 0.67 (exact 0.70): most
/// directions, whose `powf` took glibc's underflow path. 0 (no cosine) where n is so small
/// that none underflows, and above 10⁶, where the factor 4 of margin is a relative change of
/// the cosine (ln 4 / n) that the bound's own rounding could exceed.
fn zero_below(ns: f32) -> f32 {
    let x = 152.0 / ns;
    // n = 0 included: x is ∞.
    if x.is_nan() || x >= 126.0 || ns > 1e6 {
        return 0.0;
    }
    let k = x.ceil();
    let f = k - x;
    // 2⁻ᵏ exactly, k in 1..=126: a normal float.
    let power = f32::from_bits(((127 - k as i32) as u32) << 23);
    let ln2 = std::f32::consts::LN_2;
    power * (1.0 + f * ln2).max(2.0 * (1.0 - (1.0 - f) * ln2))
}

/// The mirror direction of `wo` about unit `n`: the axis of the Phong lobe.
#[inline]
pub fn mirror(n: Vec3, wo: Vec3) -> Vec3 {
    2.0 * n.dot(wo) * n - wo
}

impl Bsdf {
    /// Material `m` at unit normal `n`, seen from `wo`.
    #[inline]
    pub fn new(m: &Material, n: Vec3, wo: Vec3) -> Self {
        Self {
            diffuse: diffuse_part(m),
            lobe: m.is_glossy().then(|| Lobe {
                ks: m.ks,
                norm: lobe_norm(m.ns),
                ns: m.ns,
                wr: mirror(n, wo),
                zero_below: zero_below(m.ns),
            }),
        }
    }

    /// `f_r(ω_o, wi)`.
    #[inline]
    pub fn eval(&self, wi: Vec3) -> Vec3 {
        let Some(lobe) = self.lobe else {
            return self.diffuse;
        };
        let c = lobe.wr.dot(wi);
        // Where cⁿ is 0, the diffuse part plus k_s · (norm · 0) is the diffuse part: the same
        // value without `powf`.
        if c <= 0.0 || c < lobe.zero_below {
            return self.diffuse;
        }
        self.diffuse + lobe.ks * (lobe.norm * c.powf(lobe.ns))
    }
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
    ShadingPoint::new(gp, m).unshadowed(vpl, d_min2)
}

/// A gather point as [`unshadowed`] sees it, its BRDF prepared once for many VPLs (a column
/// of a reduced matrix goes down many of these).
#[derive(Clone, Copy, Debug)]
pub struct ShadingPoint {
    position: Vec3,
    normal: Vec3,
    bsdf: Bsdf,
}

impl ShadingPoint {
    /// Gather point `gp` with its material `m`.
    #[inline]
    pub fn new(gp: &GatherPoint, m: &Material) -> Self {
        Self {
            position: gp.position,
            normal: gp.normal,
            bsdf: Bsdf::new(m, gp.normal, gp.wo),
        }
    }

    /// Where the point is.
    #[inline]
    pub fn position(&self) -> Vec3 {
        self.position
    }

    /// [`unshadowed`] of this point.
    #[inline]
    pub fn unshadowed(&self, vpl: &Vpl, d_min2: f32) -> Vec3 {
        let (wi, d2) = direction_to(self.position, vpl);
        if d2 == Some(0.0) {
            // A VPL exactly at the gather point has no direction: it contributes nothing.
            return Vec3::ZERO;
        }
        let cos_theta_i = self.normal.dot(wi);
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
        vpl.intensity * self.bsdf.eval(wi) * geometry
    }
}

/// Many gather points as [`ShadingPoint::unshadowed`] sees them, their positions and normals
/// in structure-of-arrays form: a column of a reduced matrix (one VPL against every row) with
/// the direction, the cosines and the distance found for several rows at once (the loop
/// vectorises: selects, no branches), then the diffuse rows' `U` from their BRDF and the glossy
/// rows' one by one from the direction the first pass found, those with `U` = 0 skipped. The
/// same operations in the same order as `unshadowed`, so the same values.
pub struct ShadingRows {
    points: Vec<ShadingPoint>,
    position: [Vec<f32>; 3],
    normal: [Vec<f32>; 3],
    /// The rows with a Phong lobe.
    glossy: Vec<u32>,
    /// Per row, the geometry term of the current column (0 where `U` is 0).
    geometry: Vec<f32>,
    /// Per row, the unit direction to the current column's VPL (where `geometry` is not 0).
    wi: [Vec<f32>; 3],
}

impl ShadingRows {
    /// The rows `points`.
    pub fn new(points: Vec<ShadingPoint>) -> Self {
        let axis = |f: fn(&ShadingPoint) -> f32| points.iter().map(f).collect::<Vec<f32>>();
        Self {
            position: [
                axis(|p| p.position.x),
                axis(|p| p.position.y),
                axis(|p| p.position.z),
            ],
            normal: [
                axis(|p| p.normal.x),
                axis(|p| p.normal.y),
                axis(|p| p.normal.z),
            ],
            glossy: (0..points.len() as u32)
                .filter(|&i| points[i as usize].bsdf.lobe.is_some())
                .collect(),
            geometry: vec![0.0; points.len()],
            wi: std::array::from_fn(|_| vec![0.0; points.len()]),
            points,
        }
    }

    /// Append [`ShadingPoint::unshadowed`] of every row for `vpl` to `out`, in row order.
    pub fn unshadowed_into(&mut self, vpl: &Vpl, d_min2: f32, out: &mut Vec<Vec3>) {
        let m = self.points.len();
        let [x, y, z] = &self.position;
        let [nx, ny, nz] = &self.normal;
        let (x, y, z, nx, ny, nz) = (&x[..m], &y[..m], &z[..m], &nx[..m], &ny[..m], &nz[..m]);
        let geometry = &mut self.geometry[..m];
        let [to_x, to_y, to_z] = &mut self.wi;
        let (to_x, to_y, to_z) = (&mut to_x[..m], &mut to_y[..m], &mut to_z[..m]);
        let (p, vn) = (vpl.position, vpl.normal);
        let directional = vpl.kind == VplKind::Directional;
        match vpl.kind {
            VplKind::Directional => {
                for i in 0..m {
                    let cos_i = (nx[i] * vn.x + ny[i] * vn.y) + nz[i] * vn.z;
                    geometry[i] = if cos_i <= 0.0 { 0.0 } else { cos_i };
                }
            }
            kind => {
                let oriented = kind == VplKind::Oriented;
                for i in 0..m {
                    let (dx, dy, dz) = (p.x - x[i], p.y - y[i], p.z - z[i]);
                    let d2 = (dx * dx + dy * dy) + dz * dz;
                    let len = d2.sqrt();
                    let (wx, wy, wz) = (dx / len, dy / len, dz / len);
                    (to_x[i], to_y[i], to_z[i]) = (wx, wy, wz);
                    let cos_i = (nx[i] * wx + ny[i] * wy) + nz[i] * wz;
                    let cos_j = -((vn.x * wx + vn.y * wy) + vn.z * wz);
                    let g = if oriented {
                        cos_i * cos_j / d2.max(d_min2)
                    } else {
                        cos_i / d2.max(d_min2)
                    };
                    let zero = d2 == 0.0 || cos_i <= 0.0 || (oriented && cos_j <= 0.0);
                    geometry[i] = if zero { 0.0 } else { g };
                }
            }
        }
        let start = out.len();
        out.extend(
            self.points
                .iter()
                .zip(geometry.iter())
                .map(|(r, &g)| match g {
                    0.0 => Vec3::ZERO,
                    g => vpl.intensity * r.bsdf.diffuse * g,
                }),
        );
        for &i in &self.glossy {
            let i = i as usize;
            let g = self.geometry[i];
            if g == 0.0 {
                continue;
            }
            let wi = match directional {
                true => vn,
                false => Vec3::new(self.wi[0][i], self.wi[1][i], self.wi[2][i]),
            };
            out[start + i] = vpl.intensity * self.points[i].bsdf.eval(wi) * g;
        }
    }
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

/// Entry (i, j) of the lighting matrix if it needs a shadow ray, that is if `U_ij` > 0 in any
/// channel: `U_ij` and the ray. The one definition of "a shadow ray to a VPL with U > 0" that
/// brute force, the cross-check and the tracer benchmark use.
#[inline]
pub fn entry(gp: &GatherPoint, m: &Material, vpl: &Vpl, d_min2: f32) -> Option<(Vec3, Ray)> {
    entry_at(&ShadingPoint::new(gp, m), gp, vpl, d_min2)
}

/// [`entry`] at `point`, gather point `gp` with its BRDF prepared.
#[inline]
fn entry_at(point: &ShadingPoint, gp: &GatherPoint, vpl: &Vpl, d_min2: f32) -> Option<(Vec3, Ray)> {
    let u = point.unshadowed(vpl, d_min2);
    (u.max_element() > 0.0).then(|| (u, shadow_ray(gp, vpl)))
}

/// Every entry of gather point `gp`'s row that needs a shadow ray ([`entry`]), in VPL order.
pub fn row<'a>(
    gp: &'a GatherPoint,
    m: &'a Material,
    vpls: &'a [Vpl],
    d_min2: f32,
) -> impl Iterator<Item = (Vec3, Ray)> + 'a {
    let point = ShadingPoint::new(gp, m);
    vpls.iter()
        .filter_map(move |v| entry_at(&point, gp, v, d_min2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};
    use crate::warp::sample_sphere;
    use std::f32::consts::PI;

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

    /// A column of rows gives every row's `unshadowed`, bit for bit: diffuse and glossy rows,
    /// every kind of VPL, VPLs behind the rows, behind themselves, closer than d_min and at a
    /// row's very position.
    #[test]
    fn a_column_of_rows_is_each_rows_unshadowed() {
        let mut r = Rng::new(5, Domain::Method, 0);
        let materials = [
            Material::diffuse("d", Vec3::new(0.8, 0.5, 0.2)),
            Material {
                name: "g".into(),
                kd: Vec3::splat(0.3),
                ks: Vec3::splat(0.5),
                ns: 40.0,
                ke: Vec3::ZERO,
            },
        ];
        let mut position = || Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 2.0 - 1.0;
        let points: Vec<(Vec3, usize)> = (0..37).map(|i| (position(), i % 3 / 2)).collect();
        let mut r = Rng::new(6, Domain::Method, 0);
        let rows: Vec<ShadingPoint> = points
            .iter()
            .map(|&(position, mi)| {
                let normal = sample_sphere(r.next_f32(), r.next_f32());
                let g = GatherPoint {
                    position,
                    normal,
                    wo: sample_sphere(r.next_f32(), r.next_f32()),
                    ..gp(normal)
                };
                ShadingPoint::new(&g, &materials[mi])
            })
            .collect();
        let mut column = ShadingRows::new(rows.clone());
        let (mut nonzero, mut zero) = (0, 0);
        for c in 0..300 {
            let kind = [VplKind::Oriented, VplKind::Omni, VplKind::Directional][c % 3];
            let vpl = Vpl {
                // Every tenth VPL at a row's position.
                position: match c % 10 {
                    0 => points[c % points.len()].0,
                    _ => Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 2.0 - 1.0,
                },
                normal: sample_sphere(r.next_f32(), r.next_f32()),
                intensity: Vec3::new(1.0, 2.0, 3.0) * r.next_f32(),
                kind,
                offset: 0.0,
            };
            let mut out = Vec::new();
            column.unshadowed_into(&vpl, 0.05, &mut out);
            assert_eq!(out.len(), rows.len());
            for (i, (got, row)) in out.iter().zip(&rows).enumerate() {
                let want = row.unshadowed(&vpl, 0.05);
                assert_eq!(
                    got.to_array().map(f32::to_bits),
                    want.to_array().map(f32::to_bits),
                    "VPL {c}, row {i}: {got} against {want}"
                );
                *(if want == Vec3::ZERO {
                    &mut zero
                } else {
                    &mut nonzero
                }) += 1;
            }
        }
        assert!(nonzero > 2000 && zero > 2000, "{nonzero} lit, {zero} not");
    }

    /// Below [`zero_below`], `powf` gives 0, so the BRDF is the diffuse part, bit for bit, as
    /// `powf` makes it; and the bound lies close under the exact 2^(−152/n).
    #[test]
    fn a_lobe_is_zero_below_its_bound_as_powf_makes_it() {
        for ns in [
            1e-3, 0.5, 1.0, 1.2, 7.0, 40.0, 100.0, 151.9, 152.0, 300.0, 1e4, 3e5, 1e6, 1e9,
        ] {
            let z = zero_below(ns);
            let exact = 2f64.powf(-152.0 / ns as f64);
            assert!(z as f64 <= exact, "n = {ns}: {z} above {exact}");
            if (2.0..=1e6).contains(&ns) {
                assert!(z as f64 > 0.9 * exact, "n = {ns}: {z} far under {exact}");
            }
            // Every float just under the bound, and a spread of smaller ones, has cⁿ = 0.
            let mut c = z;
            for _ in 0..1000 {
                c = c.next_down();
                if c <= 0.0 {
                    break;
                }
                assert_eq!(c.powf(ns), 0.0, "n = {ns}, c = {c}");
            }
            for k in 1..=100 {
                let c = z * k as f32 / 101.0;
                assert_eq!(c.powf(ns), 0.0, "n = {ns}, c = {c}");
            }
        }
        assert_eq!(zero_below(0.0), 0.0);
        // The BRDF with and without the shortcut, across the bound.
        let m = Material {
            name: "g".into(),
            kd: Vec3::new(0.1, 0.2, 0.3),
            ks: Vec3::splat(0.8),
            ns: 300.0,
            ke: Vec3::ZERO,
        };
        let bsdf = Bsdf::new(&m, Vec3::Z, Vec3::Z);
        let (mut below, mut above) = (0, 0);
        for i in 0..=2000 {
            let c = i as f32 / 2000.0;
            let wi = Vec3::new((1.0 - c * c).max(0.0).sqrt(), 0.0, c);
            let cos = Vec3::Z.dot(wi);
            let want = diffuse_part(&m) + m.ks * (lobe_norm(m.ns) * cos.max(0.0).powf(m.ns));
            assert_eq!(
                bsdf.eval(wi).to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits),
                "c = {c}"
            );
            *(if cos < zero_below(m.ns) {
                &mut below
            } else {
                &mut above
            }) += 1;
        }
        assert!(below > 1000 && above > 500, "{below} below, {above} above");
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
}
