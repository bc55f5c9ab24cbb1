//! Upper bounds of the material × geometry term over light-tree nodes (Walter et al. 2005 §4).
//!
//! For a receiver and a node, [`Receiver::bound`] bounds `f_r · cos θ_i · cos θ_j / max(d², d_min²)`
//! over every VPL in the node, using only the node's box and cone: the distance from the box,
//! the least angle between the box and the receiver's normal (and mirror direction, for the
//! Phong lobe), and the least angle between the box and the node's normal cone. Visibility is
//! bounded by 1. [`GatherCluster`] does the same for a cluster of receivers (Multidimensional
//! Lightcuts, the blocks of a slice's rows), from the two boxes and cones, with a cone of the
//! receivers' mirror directions for the Phong lobe. Each is an upper bound of the entries, but
//! not of each other: a cluster's bound may come out below its member's own `Receiver::bound`
//! (the angle bounds work in different frames; on a near-mirror lobe the difference is raised to
//! the exponent), so where both are known the least of them is the bound.

use glam::Vec3;

use super::Node;
use super::cone::{AxisFrame, Cone, max_cos_cone_box, max_cos_cone_box_in, max_cos_cone_cone};
use crate::color::luminance;
use crate::gather::GatherPoint;
use crate::scene::Material;
use crate::shading::{diffuse_part, lobe_peak, mirror};
use crate::vpl::VplKind;

/// Squared distance between boxes `[a_lo, a_hi]` and `[b_lo, b_hi]`.
fn box_distance2(a_lo: Vec3, a_hi: Vec3, b_lo: Vec3, b_hi: Vec3) -> f32 {
    let gap = (b_lo - a_hi).max(a_lo - b_hi).max(Vec3::ZERO);
    gap.length_squared()
}

/// A node's bound against a bar ([`Receiver::bound_against`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Staged {
    /// The bound itself, as [`Receiver::bound`] gives it.
    Exact(f32),
    /// An upper bound of it that is at most the bar.
    Below(f32),
}

/// What bounds need of one gather point.
#[derive(Clone, Copy, Debug)]
pub struct Receiver {
    /// Position.
    pub x: Vec3,
    /// Viewer-facing normal.
    pub n: Vec3,
    /// Mirror direction of ω_o.
    pub wr: Vec3,
    /// k_d / π (RGB).
    pub diffuse: Vec3,
    /// k_s · (n + 2) / 2π (RGB), zero for a diffuse material.
    pub glossy: Vec3,
    /// Phong exponent.
    pub ns: f32,
    /// The frames of `n` and `wr`, for the angles to a node's box.
    n_frame: AxisFrame,
    wr_frame: AxisFrame,
}

impl Receiver {
    /// The receiver of gather point `gp` with material `m`.
    pub fn new(gp: &GatherPoint, m: &Material) -> Self {
        let wr = mirror(gp.normal, gp.wo);
        Self {
            x: gp.position,
            n: gp.normal,
            wr,
            diffuse: diffuse_part(m),
            glossy: lobe_peak(m),
            ns: m.ns,
            n_frame: AxisFrame::new(gp.normal),
            wr_frame: AxisFrame::new(wr),
        }
    }

    /// Upper bound of the luminance of `U_ij` over every VPL j in `node` (visibility bounded
    /// by 1), with the geometry term clamped at `d_min2`. Colour is kept channel by channel
    /// until the end: the luminance of a product is not the product of luminances.
    pub fn bound(&self, node: &Node, d_min2: f32) -> f32 {
        match self.stages(node, d_min2, |_| false) {
            Staged::Exact(b) | Staged::Below(b) => b,
        }
    }

    /// [`bound`](Self::bound) where it is above `bar`; where an upper bound of it found with
    /// fewer of the angles is not, that one ([`Staged::Below`]): first the
    /// [`peak_bound`](Self::peak_bound), then the peak times the angle at the receiver (the
    /// factors left out, the emitter's angle and the lobe, are each at most 1, and rounding is
    /// monotone, so it is never below `bound` in floating point either). For a cut that only
    /// needs to know which nodes are above a bar: most of a row's nodes are not.
    pub fn bound_against(&self, node: &Node, d_min2: f32, bar: f32) -> Staged {
        // A NaN is not above the bar.
        self.stages(node, d_min2, |b| b <= bar || b.is_nan())
    }

    /// [`bound`](Self::bound), stopping at the first stage that `stands_in` accepts (none for
    /// `bound` itself: the stages' bounds are then not computed).
    #[inline(always)]
    fn stages(&self, node: &Node, d_min2: f32, stands_in: impl Fn(f32) -> bool) -> Staged {
        // The node's intensity through the BRDF's peak: the stages drop the angles from it.
        let peak = luminance(node.intensity * (self.diffuse + self.glossy));
        let glossy = self.glossy.max_element() > 0.0;
        if node.kind == VplKind::Directional {
            if stands_in(peak) {
                return Staged::Below(peak);
            }
            let ni = Cone::direction(self.n);
            let cos_i = max_cos_cone_cone(&ni, &node.cone);
            if cos_i <= 0.0 {
                return Staged::Exact(0.0);
            }
            let lobe = if glossy {
                max_cos_cone_cone(&Cone::direction(self.wr), &node.cone).powf(self.ns)
            } else {
                0.0
            };
            return Staged::Exact(
                luminance(node.intensity * (self.diffuse + self.glossy * lobe)) * cos_i,
            );
        }
        let d2 = box_distance2(node.lo, node.hi, self.x, self.x).max(d_min2);
        if stands_in(peak / d2) {
            return Staged::Below(peak / d2);
        }
        let (lo, hi) = (node.lo - self.x, node.hi - self.x);
        let cos_i = self.n_frame.max_cos_in_box(lo, hi);
        if cos_i <= 0.0 {
            return Staged::Exact(0.0);
        }
        let angled = peak * cos_i / d2;
        if stands_in(angled) {
            return Staged::Below(angled);
        }
        let cos_j = match node.kind {
            VplKind::Oriented => {
                let c = max_cos_cone_box_in(&node.cone, &node.frame, -hi, -lo);
                if c <= 0.0 {
                    return Staged::Exact(0.0);
                }
                c
            }
            _ => 1.0,
        };
        let lobe = if glossy {
            self.wr_frame.max_cos_in_box(lo, hi).powf(self.ns)
        } else {
            0.0
        };
        Staged::Exact(
            luminance(node.intensity * (self.diffuse + self.glossy * lobe)) * cos_i * cos_j / d2,
        )
    }

    /// [`bound`](Self::bound) with every cosine and the lobe taken as 1: the node's intensity
    /// through the BRDF's peak over the distance to its box, with none of the angles' frames.
    /// Never below `bound` in floating point too (each factor it drops is at most 1 there, and
    /// rounding is monotone), so it may stand for `bound` where it is already small enough.
    #[inline]
    pub fn peak_bound(&self, node: &Node, d_min2: f32) -> f32 {
        // The first stage, always taken.
        match self.stages(node, d_min2, |_| true) {
            Staged::Exact(b) | Staged::Below(b) => b,
        }
    }
}

/// What bounds need of a cluster of gather points (a node of a gather tree, or a block of a
/// slice's rows).
#[derive(Clone, Copy, Debug)]
pub struct GatherCluster {
    /// Bounding box of the positions.
    pub lo: Vec3,
    /// Bounding box of the positions.
    pub hi: Vec3,
    /// Bounding cone of the normals.
    pub cone: Cone,
    /// Per channel, the largest k_d/π over the members.
    pub diffuse_max: Vec3,
    /// Per channel, the largest Phong peak k_s (n + 2)/2π over the members (zero where none is
    /// glossy).
    pub glossy_max: Vec3,
    /// Bounding cone of the glossy members' mirror directions (meaningless where none is).
    pub mirror: Cone,
    /// The smallest Phong exponent of the glossy members: `cos^n ≤ cos^n_min` for cosines in
    /// [0, 1], so the lobe is bounded by the mirror cone's least angle to the node.
    pub ns_min: f32,
}

impl GatherCluster {
    /// The cluster of the single gather point `gp` with material `m`.
    pub fn point(gp: &GatherPoint, m: &Material) -> Self {
        let glossy = lobe_peak(m);
        Self {
            lo: gp.position,
            hi: gp.position,
            cone: Cone::direction(gp.normal),
            diffuse_max: diffuse_part(m),
            glossy_max: glossy,
            mirror: Cone::direction(mirror(gp.normal, gp.wo)),
            ns_min: if glossy.max_element() > 0.0 {
                m.ns
            } else {
                f32::INFINITY
            },
        }
    }

    /// Whether a member is glossy.
    fn is_glossy(&self) -> bool {
        self.glossy_max.max_element() > 0.0
    }

    /// The cluster of the points of `a` and of `b`: the union of their boxes and cones, the
    /// larger BRDF parts, the union of the glossy members' mirror cones.
    pub fn union(a: Self, b: Self) -> Self {
        let mirror = match (a.is_glossy(), b.is_glossy()) {
            (true, true) => Cone::union(a.mirror, b.mirror),
            (true, false) => a.mirror,
            _ => b.mirror,
        };
        Self {
            lo: a.lo.min(b.lo),
            hi: a.hi.max(b.hi),
            cone: Cone::union(a.cone, b.cone),
            diffuse_max: a.diffuse_max.max(b.diffuse_max),
            glossy_max: a.glossy_max.max(b.glossy_max),
            mirror,
            ns_min: a.ns_min.min(b.ns_min),
        }
    }

    /// Upper bound of the luminance of `U_ij` over every gather point i of the cluster and
    /// every VPL j of `node` (visibility bounded by 1).
    pub fn bound(&self, node: &Node, d_min2: f32) -> f32 {
        match self.stages(node, d_min2, |_| false) {
            Staged::Exact(b) | Staged::Below(b) => b,
        }
    }

    /// [`bound`](Self::bound), unless an upper bound of it found with fewer of the angles is
    /// one that `stands_in` accepts ([`Staged::Below`]): first the BRDFs' peaks over the
    /// boxes' distance, then that times the angle at the receivers (as
    /// [`Receiver::bound_against`], never below `bound` in floating point either).
    pub fn bound_against(
        &self,
        node: &Node,
        d_min2: f32,
        stands_in: impl Fn(f32) -> bool,
    ) -> Staged {
        self.stages(node, d_min2, stands_in)
    }

    /// [`bound`](Self::bound), stopping at the first stage that `stands_in` accepts.
    #[inline(always)]
    fn stages(&self, node: &Node, d_min2: f32, stands_in: impl Fn(f32) -> bool) -> Staged {
        let glossy = self.is_glossy();
        if node.kind == VplKind::Directional {
            let lobe = if glossy {
                max_cos_cone_cone(&self.mirror, &node.cone).powf(self.ns_min)
            } else {
                0.0
            };
            let brdf = self.diffuse_max + self.glossy_max * lobe;
            return Staged::Exact(
                luminance(node.intensity * brdf) * max_cos_cone_cone(&self.cone, &node.cone),
            );
        }
        let d2 = box_distance2(node.lo, node.hi, self.lo, self.hi).max(d_min2);
        let peak = luminance(node.intensity * (self.diffuse_max + self.glossy_max));
        let distant = peak / d2;
        if stands_in(distant) {
            return Staged::Below(distant);
        }
        // Vectors from any gather point to any VPL lie in [L.lo − G.hi, L.hi − G.lo].
        let (lo, hi) = (node.lo - self.hi, node.hi - self.lo);
        let cos_i = max_cos_cone_box(&self.cone, lo, hi);
        if cos_i <= 0.0 {
            return Staged::Exact(0.0);
        }
        let angled = peak * cos_i / d2;
        if stands_in(angled) {
            return Staged::Below(angled);
        }
        let cos_j = match node.kind {
            VplKind::Oriented => max_cos_cone_box_in(&node.cone, &node.frame, -hi, -lo),
            _ => 1.0,
        };
        let lobe = if glossy {
            max_cos_cone_box(&self.mirror, lo, hi).powf(self.ns_min)
        } else {
            0.0
        };
        let brdf = self.diffuse_max + self.glossy_max * lobe;
        Staged::Exact(luminance(node.intensity * brdf) * cos_i * cos_j / d2)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::color::luminance;
    use crate::gather::tests::point_at;
    use crate::light_tree::tests::box_vpls;
    use crate::light_tree::{Builder, LightTree};
    use crate::rng::{Domain, Rng};
    use crate::shading::unshadowed;
    use crate::vpl::Vpl;
    use crate::warp::sample_sphere;

    /// A red diffuse material and a grey glossy one.
    pub(crate) fn coloured_materials() -> [Material; 2] {
        [
            Material::diffuse("d", Vec3::new(0.63, 0.065, 0.05)),
            Material {
                name: "g".into(),
                kd: Vec3::splat(0.2),
                ks: Vec3::splat(0.5),
                ns: 30.0,
                ke: Vec3::ZERO,
            },
        ]
    }

    #[test]
    fn bounds_hold_for_every_vpl_of_every_node() {
        let vpls = box_vpls(600, 11);
        let tree = LightTree::build(&vpls, Builder::Agglomerative, 1.7, 0);
        let mut r = Rng::new(5, Domain::Method, 0);
        // Coloured materials under coloured VPLs: the luminance of a product is not the
        // product of the luminances, so bounds must work per channel.
        let materials = coloured_materials();
        let d_min2 = 0.01;
        let mut checked = 0;
        let mut leaves = 0;
        let mut tightest = 0.0f32;
        let mut looser = 0;
        for trial in 0..300 {
            let normal = sample_sphere(r.next_f32(), r.next_f32());
            let mut wo = sample_sphere(r.next_f32(), r.next_f32());
            if wo.dot(normal) < 0.0 {
                wo = -wo;
            }
            let gp = GatherPoint {
                position: Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 1.4 - 0.2,
                normal,
                wo,
                material: 0,
                prim: 0,
                pixel: 0,
                weight: 1.0,
                offset: 0.0,
            };
            let m = &materials[trial % 2];
            let rec = Receiver::new(&gp, m);
            for node in &tree.nodes {
                let b = rec.bound(node, d_min2);
                let peak = rec.peak_bound(node, d_min2);
                assert!(b <= peak, "trial {trial}: bound {b} > peak bound {peak}");
                looser += usize::from(peak > b);
                // The node's whole intensity on each of its VPLs in turn: the bound must hold
                // for the representative estimate, whichever VPL represents the node.
                for &v in &tree.order[node.first as usize..(node.first + node.count) as usize] {
                    let as_rep = Vpl {
                        intensity: node.intensity,
                        ..vpls[v as usize]
                    };
                    let u = luminance(unshadowed(&gp, m, &as_rep, d_min2));
                    assert!(
                        u <= b * (1.0 + 1e-4) + 1e-7,
                        "trial {trial}: U = {u} > bound {b} ({node:?})"
                    );
                    tightest = tightest.max(u / b.max(1e-30));
                    checked += 1;
                    // Tight: a leaf's box is its VPL's position and its cone its normal, so
                    // every factor of its bound is the estimate's own.
                    if node.count == 1 {
                        assert!(
                            u >= b * (1.0 - 1e-3) - 1e-7,
                            "trial {trial}: leaf bound {b} is loose, U = {u}"
                        );
                        leaves += 1;
                    }
                }
            }
        }
        assert!(checked > 1_000_000, "{checked}");
        assert_eq!(leaves, 300 * vpls.len());
        // The peak bound drops the angles: looser at most nodes.
        assert!(looser > 300 * tree.nodes.len() / 2, "{looser}");
        // Not vacuous: some estimates come close to their bounds.
        assert!(tightest > 0.5, "{tightest}");
    }

    #[test]
    fn cluster_bounds_hold_for_every_pair() {
        let vpls = box_vpls(300, 12);
        let tree = LightTree::build(&vpls, Builder::TopDown, 1.7, 0);
        // A broad lobe and a near-mirror one (the glossy floor's).
        let materials = [
            Material {
                name: "g".into(),
                kd: Vec3::new(0.6, 0.1, 0.05),
                ks: Vec3::new(0.1, 0.3, 0.1),
                ns: 10.0,
                ke: Vec3::ZERO,
            },
            Material {
                name: "mirror".into(),
                kd: Vec3::splat(0.1),
                ks: Vec3::splat(0.8),
                ns: 300.0,
                ke: Vec3::ZERO,
            },
        ];
        let mut r = Rng::new(6, Domain::Method, 0);
        let d_min2 = 0.01;
        let mut worst_tightest = [f32::INFINITY; 2];
        for trial in 0..200 {
            let m = &materials[trial % 2];
            // A small cluster of gather points around a random spot with similar normals.
            let centre = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
            let axis = sample_sphere(r.next_f32(), r.next_f32());
            let view = sample_sphere(r.next_f32(), r.next_f32());
            let points: Vec<GatherPoint> = (0..6)
                .map(|_| {
                    let n = (axis + 0.3 * sample_sphere(r.next_f32(), r.next_f32())).normalize();
                    // Views within a cone about one direction: a cone of mirror directions.
                    let wo = (n + 0.5 * view + 0.2 * sample_sphere(r.next_f32(), r.next_f32()))
                        .normalize();
                    let offset = 0.05 * Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
                    point_at(centre + offset, n, wo, 0)
                })
                .collect();
            let g = points[1..]
                .iter()
                .fold(GatherCluster::point(&points[0], m), |c, p| {
                    GatherCluster::union(c, GatherCluster::point(p, m))
                });
            // Not vacuous: over the leaves, the best pair comes within a small factor of
            // its bound (the cluster's extent, cones and BRDF parts loosen it, but not
            // without limit), the near-mirror lobe's too.
            let mut tightest = 0.0f32;
            for node in &tree.nodes {
                let b = g.bound(node, d_min2);
                assert!(b.is_finite(), "{b}");
                for &v in &tree.order[node.first as usize..(node.first + node.count) as usize] {
                    let as_rep = Vpl {
                        intensity: node.intensity,
                        ..vpls[v as usize]
                    };
                    for p in &points {
                        let u = luminance(unshadowed(p, m, &as_rep, d_min2));
                        assert!(u <= b * (1.0 + 1e-4) + 1e-7, "U = {u} > bound {b}");
                        if node.count == 1 {
                            tightest = tightest.max(u / b.max(1e-30));
                        }
                    }
                }
            }
            worst_tightest[trial % 2] = worst_tightest[trial % 2].min(tightest);
        }
        assert!(
            worst_tightest.iter().all(|&t| t > 0.1),
            "{worst_tightest:?}"
        );
    }
}
