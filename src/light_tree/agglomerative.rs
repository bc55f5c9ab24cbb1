//! Bottom-up build: greedy agglomerative clustering by the Lightcuts metric.
//!
//! Clusters are kept in Morton order of their position (of their direction, for directional
//! lights). Each round, every cluster finds its best partner — the one whose union has the
//! smallest metric — among its `WINDOW` neighbours on either side; mutual best partners merge,
//! and the merged cluster takes the left one's place. Locally-ordered clustering (Walter et al.
//! 2008), with the candidate window of PLOC (Meister & Bittner 2018). The result does not
//! depend on the thread count: partners are chosen with ties broken by position.

use std::f32::consts::PI;

use glam::Vec3;
use rayon::prelude::*;

use super::cone::angle_between;
use super::{Cone, NONE, RawTree, leaf_cone, metric};
use crate::color::luminance;
use crate::vpl::{Vpl, VplKind};

/// Neighbours searched on each side.
const WINDOW: usize = 8;

#[derive(Clone, Copy)]
struct Cluster {
    raw: u32,
    lum: f32,
    lo: Vec3,
    hi: Vec3,
    axis: Vec3,
    /// Half-angle of the normal cone (π for the sphere).
    theta: f32,
}

/// Half-angle of the union of cones (a, θa) and (b, θb), without its axis.
fn union_theta(a: &Cluster, b: &Cluster) -> f32 {
    if a.theta >= PI || b.theta >= PI {
        return PI;
    }
    // Equal axes (the VPLs of one flat wall: 86 % of the pairs costed in the light tree of the
    // many small lights' 100k VPLs): θ_d is exactly 0, without its inverse sine.
    let theta_d = if a.axis == b.axis {
        0.0
    } else {
        angle_between(a.axis, b.axis)
    };
    if theta_d + b.theta <= a.theta {
        return a.theta;
    }
    if theta_d + a.theta <= b.theta {
        return b.theta;
    }
    // Summed so that (a, b) and (b, a) round alike: each pair's cost is found once.
    (0.5 * ((a.theta + b.theta) + theta_d)).min(PI)
}

/// The union's intensity and squared diagonal (0 for directional lights, clustered by
/// direction only).
fn lum_diag2(a: &Cluster, b: &Cluster, kind: VplKind) -> (f32, f32) {
    let lum = a.lum + b.lum;
    let diag2 = if kind == VplKind::Directional {
        0.0
    } else {
        (a.hi.max(b.hi) - a.lo.min(b.lo)).length_squared()
    };
    (lum, diag2)
}

/// The least [`merge_cost`] could be, without the cone's angles: `lum × diag²`, never above it
/// in floating point either (the metric adds a term ≥ 0 to diag² before the product, and
/// rounding is monotone).
fn merge_floor(a: &Cluster, b: &Cluster, kind: VplKind) -> f32 {
    let (lum, diag2) = lum_diag2(a, b, kind);
    lum * diag2
}

fn merge_cost(a: &Cluster, b: &Cluster, kind: VplKind, c: f32) -> f32 {
    let (lum, diag2) = lum_diag2(a, b, kind);
    if kind == VplKind::Omni {
        return lum * diag2;
    }
    let cone = Cone {
        axis: a.axis,
        cos_half: union_theta(a, b).cos(),
    };
    metric(lum, diag2, &cone, c)
}

/// The union of two clusters, as raw node `raw`.
fn union(a: &Cluster, b: &Cluster, raw: u32) -> Cluster {
    let cone = Cone::union(
        Cone {
            axis: a.axis,
            cos_half: a.theta.cos(),
        },
        Cone {
            axis: b.axis,
            cos_half: b.theta.cos(),
        },
    );
    Cluster {
        raw,
        lum: a.lum + b.lum,
        lo: a.lo.min(b.lo),
        hi: a.hi.max(b.hi),
        axis: cone.axis,
        theta: if cone.is_sphere() {
            PI
        } else {
            cone.half_angle()
        },
    }
}

/// Spread the low 10 bits of `v` to every third bit.
fn spread(v: u32) -> u64 {
    let mut x = (v & 0x3ff) as u64;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

fn morton(p: Vec3, lo: Vec3, inv_extent: Vec3) -> u64 {
    let q = ((p - lo) * inv_extent * 1023.0).clamp(Vec3::ZERO, Vec3::splat(1023.0));
    spread(q.x as u32) | (spread(q.y as u32) << 1) | (spread(q.z as u32) << 2)
}

/// Build over `members` (all of one kind).
pub(crate) fn build(vpls: &[Vpl], members: &[u32], c: f32) -> RawTree {
    let kind = vpls[members[0] as usize].kind;
    let key = |v: &Vpl| {
        if kind == VplKind::Directional {
            v.normal
        } else {
            v.position
        }
    };
    let (lo, hi) = members
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
            let p = key(&vpls[i as usize]);
            (lo.min(p), hi.max(p))
        });
    let extent = (hi - lo).max(Vec3::splat(1e-30));
    let inv = Vec3::ONE / extent;
    let mut children: Vec<[u32; 2]> = Vec::with_capacity(2 * members.len());
    let mut keyed: Vec<(u64, u32)> = members
        .iter()
        .map(|&i| (morton(key(&vpls[i as usize]), lo, inv), i))
        .collect();
    keyed.par_sort_unstable();
    // The leaves are raw nodes 0..n in Morton order.
    children.extend(keyed.iter().map(|&(_, i)| [NONE, i]));
    let mut clusters: Vec<Cluster> = keyed
        .par_iter()
        .enumerate()
        .map(|(raw, &(_, i))| {
            let v = &vpls[i as usize];
            let cone = leaf_cone(v);
            Cluster {
                raw: raw as u32,
                lum: luminance(v.intensity),
                lo: v.position,
                hi: v.position,
                axis: cone.axis,
                theta: cone.half_angle(),
            }
        })
        .collect();
    // Reused across rounds (the first round's are the largest).
    let mut ahead: Vec<[f32; WINDOW]> = Vec::with_capacity(clusters.len());
    let mut partner: Vec<usize> = Vec::with_capacity(clusters.len());
    let mut next: Vec<Cluster> = Vec::with_capacity(clusters.len());
    // Per cluster of a round: the raw id of the merge it leads, NONE where it is kept as it
    // is, GONE where it is merged into the cluster before it.
    const GONE: u32 = NONE - 1;
    let mut fate: Vec<u32> = Vec::with_capacity(clusters.len());
    let mut kept: Vec<usize> = Vec::with_capacity(clusters.len());
    while clusters.len() > 1 {
        let n = clusters.len();
        // The floor of each pair's cost within the window, once: `ahead[i][k]` merges i with
        // i + k + 1 (symmetric, so i's search reads its neighbours behind it from theirs).
        (0..n)
            .into_par_iter()
            .map(|i| {
                std::array::from_fn(|k| {
                    let j = i + k + 1;
                    if j < n {
                        merge_floor(&clusters[i], &clusters[j], kind)
                    } else {
                        f32::INFINITY
                    }
                })
            })
            .collect_into_vec(&mut ahead);
        // Each cluster's best partner: the least cost, ties to the nearer index, then the
        // lower. Candidates are visited in that order of (distance, index), so that a later
        // one wins only with a strictly smaller cost: deterministic and symmetric. A candidate
        // whose floor is not below the best cost so far cannot win, and its cost (the cones'
        // angles) is not found: the same trees, the build of the many small lights' 100k VPLs
        // 0.099–0.102 s on one thread against 0.112–0.115 s (least and median of six runs).
        (0..n)
            .into_par_iter()
            .map(|i| {
                let mut best = (f32::INFINITY, usize::MAX);
                let mut consider = |floor: f32, j: usize| {
                    if best.1 != usize::MAX && floor >= best.0 {
                        return;
                    }
                    // In index order, as the pair's other end finds it.
                    let (a, b) = (i.min(j), i.max(j));
                    let cost = merge_cost(&clusters[a], &clusters[b], kind, c);
                    if cost < best.0 || (best.1 == usize::MAX && cost == best.0) {
                        best = (cost, j);
                    }
                };
                for d in 1..=WINDOW {
                    if let Some(j) = i.checked_sub(d) {
                        consider(ahead[j][d - 1], j);
                    }
                    if i + d < n {
                        consider(ahead[i][d - 1], i + d);
                    }
                }
                best.1
            })
            .collect_into_vec(&mut partner);
        // Mutual best partners merge, the left one's place taking the union; raw ids in the
        // order of the left ones, as a pass from left to right would give them.
        let mutual = |i: usize| partner[i] < n && partner[partner[i]] == i;
        fate.clear();
        fate.extend((0..n).map(|i| match mutual(i) {
            true if partner[i] > i => {
                let raw = children.len() as u32;
                children.push([clusters[i].raw, clusters[partner[i]].raw]);
                raw
            }
            true => GONE,
            false => NONE,
        }));
        if fate.iter().all(|&f| f == NONE) {
            // No mutual pair (cannot happen with exact arithmetic): merge the first two.
            let raw = children.len() as u32;
            children.push([clusters[0].raw, clusters[1].raw]);
            fate[0] = raw;
            fate[1] = GONE;
            partner[0] = 1;
        }
        kept.clear();
        kept.extend((0..n).filter(|&i| fate[i] != GONE));
        kept.par_iter()
            .map(|&i| match fate[i] {
                NONE => clusters[i],
                raw => union(&clusters[i], &clusters[partner[i]], raw),
            })
            .collect_into_vec(&mut next);
        std::mem::swap(&mut clusters, &mut next);
    }
    RawTree {
        root: clusters[0].raw,
        children,
    }
}
