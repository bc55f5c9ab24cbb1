//! Whether a scene's numbers can give a finite image, and why an image came out black.
//!
//! Pixels, VPL intensities, light-tree sums and the cut methods' bounds are f32, which
//! overflows at 3.4e38; a pixel that overflows is written black. [`Scene::radiance_bound`]
//! bounds, in f64 and before anything is rendered, every value those sums can reach, following
//! how VPLs are made (`vpl/`) and shaded (`shading.rs`):
//!
//! - Light power. The VPL sampler picks a light with probability `p = Φ_light / Φ`, `Φ` the
//!   total (luminance) power: `π A lum(Ke)` per emitter triangle, `4π lum(I)` per point light,
//!   `π r² lum(E)` per directional light (`r` the scene's bounding radius). A path starts with
//!   throughput `β₀ = L · Φ / lum(L)` per channel, at most `C Φ` with `C` the largest
//!   `channel / luminance` ratio of any light (≤ 1 / 0.0722 for pure blue).
//! - Bounces. Russian roulette continues with `q = min(1, max Kd)` and scales `β` by `Kd / q`,
//!   so a bounce multiplies `β` by at most `R = max(1, largest Kd component)`. The VPLs of one
//!   path (the emitter VPL `β₀ / π`, then `β Kd / π` at each of up to `D − 1` bounces, `D` =
//!   max_depth) sum to at most `β₀ S / π` with `S = Σ_{k<D} Rᵏ`; the set divides them by the
//!   number of paths, so all path VPLs together sum to at most `C Φ S / π`. The exact point
//!   lights add at most `C Φ / π`; the exact directional lights their irradiance `Σ E`.
//! - Shading. `U_ij = I_j f_r G`, with `f_r ≤ M = max (Kd / π + Ks (Ns + 2) / 2π)` and
//!   `G ≤ 1 / d_min²` (d_min the clamping distance of [`crate::shading::Shading`]) for oriented
//!   and omni VPLs, `G ≤ 1` for directional ones. A scene file may set `clamp_distance = 0`,
//!   asking for the unclamped `1 / d²`, which no bound covers: the bound then puts d_min at
//!   1e-3 of the scene's half diagonal ([`UNCLAMPED_FRACTION`]), covering every VPL at least
//!   that far from the gather points.
//!
//! So a gather point receives at most `L = M (C Φ (S + 1) / (π d_min²) + Σ E)` (and a pixel
//! adds the emitted radiance it sees, at most the largest `Ke`). Every partial product
//! (`Σ I`, `Σ I · f_r`, `Σ I · G`) is at most `Σ I · max(1, M) · max(1, G)`; with the largest
//! `Ke` added, that is the bound, and the scene is
//! refused when that exceeds [`MAX_RADIANCE`], f32's largest value with a margin of 2¹⁶ for
//! what this bound does not follow term by term (a pixel's several samples, the methods'
//! estimates, which may exceed the exact sum by their error bound). The bound is loose (it
//! puts every VPL at d_min from every gather point), so a scene within some five orders of
//! magnitude of overflowing is refused too (a point light of 1e30 W/sr over a unit quad), which
//! no physical scene comes near: on the shipped scenes the bound stays below 1e10, twenty-three
//! orders of magnitude from the limit, and it is scale-invariant for area lights (power ∝
//! scale², G ∝ scale⁻²).

use std::f64::consts::PI;

use super::Scene;
use crate::error::{Error, Result};

/// The largest bound [`Scene::radiance_bound`] may give: `f32::MAX / 2¹⁶` ≈ 5.2e33.
pub const MAX_RADIANCE: f64 = f32::MAX as f64 / 65536.0;

/// The d_min the bound assumes, in units of the scene's half diagonal, when the clamping
/// distance is 0.
pub const UNCLAMPED_FRACTION: f64 = 1e-3;

/// Luminance in f64, with the weights of [`crate::color::luminance`].
fn lum(c: glam::Vec3) -> f64 {
    crate::color::luminance(c) as f64
}

/// The bound of [`Scene::radiance_bound`] and its factors.
#[derive(Clone, Debug, PartialEq)]
pub struct RadianceBound {
    /// The bound on every partial product, `Σ I · max(1, M) · max(1, G)`, plus the largest
    /// emitted radiance.
    pub peak: f64,
    /// Total luminance power Φ of the lights.
    pub power: f64,
    /// `S = Σ_{k<D} Rᵏ`, the most a path's VPLs can add up to per unit of `β₀ / π`.
    pub path_gain: f64,
    /// Largest BRDF value M.
    pub brdf: f64,
    /// Largest geometry term `1 / d_min²`.
    pub geometry: f64,
    /// The brightest light, in words.
    pub brightest: String,
    /// The material with the largest reflectance above 1, in words, if any.
    pub most_reflective: Option<String>,
}

impl Scene {
    /// A material, in words: its name and the mesh file it came from.
    pub fn describe_material(&self, m: usize) -> String {
        match self.material_sources.get(m) {
            Some(src) => format!("material '{}' ({})", self.materials[m].name, src.display()),
            None => format!("material '{}'", self.materials[m].name),
        }
    }

    /// An upper bound on every value the render sums, before rendering, with clamping
    /// distance `d_min` (see the module documentation for the derivation).
    pub fn radiance_bound(&self, d_min: f32) -> RadianceBound {
        let mut power = 0.0f64;
        let mut ratio = 0.0f64;
        let mut brightest = (0.0f64, String::from("no light"));
        let mut light = |p: f64, colour: glam::Vec3, what: &dyn Fn() -> String| {
            power += p;
            if lum(colour) > 0.0 {
                ratio = ratio.max(colour.max_element() as f64 / lum(colour));
            }
            if p > brightest.0 {
                brightest = (p, what());
            }
        };
        // Per emitting material, the power of all its triangles.
        let mut per_material = vec![0.0f64; self.materials.len()];
        for &t in &self.emitters {
            let m = self.material_of[t as usize] as usize;
            per_material[m] += PI * self.area(t) as f64 * lum(self.materials[m].ke);
        }
        for (m, &p) in per_material.iter().enumerate().filter(|(_, p)| **p > 0.0) {
            let ke = self.materials[m].ke;
            light(p, ke, &|| {
                format!("{} with Ke {:?}", self.describe_material(m), ke.to_array())
            });
        }
        for (i, l) in self.point_lights.iter().enumerate() {
            light(4.0 * PI * lum(l.intensity), l.intensity, &|| {
                format!(
                    "point light {} with intensity {:?}",
                    i + 1,
                    l.intensity.to_array()
                )
            });
        }
        let radius = (self.half_diagonal() as f64).max(1e-6) * 1.01;
        let mut directional = 0.0f64;
        for (i, l) in self.directional_lights.iter().enumerate() {
            directional += l.irradiance.max_element() as f64;
            light(
                PI * radius * radius * lum(l.irradiance),
                l.irradiance,
                &|| {
                    format!(
                        "directional light {} with irradiance {:?}",
                        i + 1,
                        l.irradiance.to_array()
                    )
                },
            );
        }
        let brightest = brightest.1;

        let (mut reflectance, mut most_reflective) = (1.0f64, None);
        let (mut brdf, mut emitted) = (0.0f64, 0.0f64);
        for (i, m) in self.materials.iter().enumerate() {
            let kd = m.kd.max_element() as f64;
            if kd > reflectance {
                reflectance = kd;
                most_reflective = Some(format!("{} with Kd {kd}", self.describe_material(i)));
            }
            let lobe = (m.ns as f64 + 2.0) / (2.0 * PI);
            let f = (m.kd.as_dvec3() / PI + m.ks.as_dvec3() * lobe).max_element();
            brdf = brdf.max(f);
            emitted = emitted.max(m.ke.max_element() as f64);
        }
        let depth = self.vpl.max_depth as i32;
        let path_gain = if reflectance > 1.0 {
            (reflectance.powi(depth) - 1.0) / (reflectance - 1.0)
        } else {
            depth as f64
        };
        let d_min = match d_min as f64 {
            d if d > 0.0 => d,
            _ => UNCLAMPED_FRACTION * self.half_diagonal() as f64,
        };
        let geometry: f64 = 1.0 / (d_min * d_min);
        let intensities = ratio * power * (path_gain + 1.0) / PI + directional;
        // A pixel adds the emitted radiance it sees.
        let peak = intensities * brdf.max(1.0) * geometry.max(1.0) + emitted;
        RadianceBound {
            peak: if peak.is_nan() { f64::INFINITY } else { peak },
            power,
            path_gain,
            brdf,
            geometry,
            brightest,
            most_reflective,
        }
    }

    /// An error when [`Scene::radiance_bound`] with clamping distance `d_min` exceeds
    /// [`MAX_RADIANCE`], naming what makes it.
    pub fn check_radiance(&self, d_min: f32) -> Result<()> {
        let b = self.radiance_bound(d_min);
        if b.peak <= MAX_RADIANCE {
            return Ok(());
        }
        let mut why = format!("brightest light: {} (power {:.1e})", b.brightest, b.power);
        if let Some(m) = &b.most_reflective
            && b.path_gain > 1e6
        {
            why += &format!(
                "; {m} over vpl.max_depth {} multiplies light paths by up to {:.1e}",
                self.vpl.max_depth, b.path_gain
            );
        }
        if b.brdf > 1e6 {
            why += &format!("; BRDF up to {:.1e}", b.brdf);
        }
        Err(Error::scene(
            &self.source,
            None,
            format!(
                "the lights and materials can sum to {:.1e}, beyond the {MAX_RADIANCE:.1e} that f32 \
                 pixels hold safely, so the image would not be finite ({why}; the geometry term \
                 reaches {:.1e} at the clamping distance): lower the light's emission or the reflectances",
                b.peak, b.geometry
            ),
        ))
    }

    /// The emitting materials whose every triangle faces away from all the scene's geometry
    /// (no vertex in front of its plane), in words. Meant for explaining a black image, so it
    /// tests at most 64 triangles per material against every vertex.
    pub fn emitters_facing_away(&self) -> Vec<String> {
        let mut by_material: Vec<Vec<u32>> = vec![Vec::new(); self.materials.len()];
        for &t in &self.emitters {
            by_material[self.material_of[t as usize] as usize].push(t);
        }
        let tolerance = 1e-6 * self.bounds.diagonal().length();
        let corners: Vec<glam::Vec3> = (0..8)
            .map(|i| {
                let (lo, hi) = (self.bounds.min, self.bounds.max);
                glam::Vec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        let mut out = Vec::new();
        for (m, tris) in by_material.iter().enumerate() {
            if tris.is_empty() {
                continue;
            }
            let step = tris.len().div_ceil(64);
            let away = tris.iter().step_by(step).all(|&t| {
                let p = self.triangle(t)[0];
                let n = self.normal(t);
                let in_front = |v: &glam::Vec3| n.dot(*v - p) > tolerance;
                // All of the box behind the plane: nothing can be in front.
                !corners.iter().any(in_front) || !self.positions.iter().any(in_front)
            });
            if away {
                out.push(self.describe_material(m));
            }
        }
        out
    }

    /// A warning explaining a black image of a scene the camera sees: the emitters that face
    /// away from everything, or else every light.
    pub fn black_image_warning(&self) -> String {
        let away = self.emitters_facing_away();
        if !away.is_empty() {
            return format!(
                "the image is black: {} emit{} only on the side {} counter-clockwise normal faces, \
                 and no geometry is on that side (reverse the faces' winding, or mirror the mesh \
                 with a negative scale)",
                away.join(", "),
                if away.len() == 1 { "s" } else { "" },
                if away.len() == 1 { "its" } else { "their" },
            );
        }
        let mut lights: Vec<String> = Vec::new();
        let mut seen = vec![false; self.materials.len()];
        for &t in &self.emitters {
            let m = self.material_of[t as usize] as usize;
            if !std::mem::replace(&mut seen[m], true) {
                lights.push(self.describe_material(m));
            }
        }
        lights.extend((1..=self.point_lights.len()).map(|i| format!("point light {i}")));
        lights
            .extend((1..=self.directional_lights.len()).map(|i| format!("directional light {i}")));
        format!(
            "the image is black: no light reaches what the camera sees (lights: {})",
            lights.join(", ")
        )
    }
}
