//! The immutable scene: flat triangle arrays, materials, emitters, lights and camera.
//!
//! A scene comes from a TOML scene file ([`load`]) that names OBJ/MTL or PLY meshes, or from a
//! [`SceneBuilder`] in code (tests, generators). Either way it passes the same checks: every
//! coordinate finite, every index in range, degenerate triangles dropped with a warning, at least
//! one light. Nothing downstream checks again.
//!
//! Conventions:
//! - A triangle's geometric normal is `(v1 − v0) × (v2 − v0)`, normalised (counter-clockwise).
//! - Surfaces reflect on both sides; area emitters emit on the side their normal faces only
//!   (Mitsuba 3's convention).

mod file;
mod input;
mod obj;
mod ply;
mod range;

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::config::Range;
use crate::error::{Error, Result};

pub use file::{load, load_limited};
pub use range::RadianceBound;

/// The largest reflectance component (`Kd`, `Ks`) accepted. Physical surfaces reflect at most
/// 1 (more is accepted with a warning); above 1 a light path's throughput grows by up to the
/// reflectance at every bounce (Russian roulette cannot stop it), so [`MAX_DEPTH`] − 1 = 63
/// bounces multiply it by up to `R⁶³`. `R = 2` keeps that within 2⁶³, half of f32's exponent
/// range (2¹²⁸), leaving the other half for the lights' power, the geometry term and the sums
/// over VPLs and pixels; `Kd 1e30` would overflow at the second bounce.
pub const MAX_REFLECTANCE: f32 = 2.0;

/// The largest Phong exponent `Ns` accepted (2²⁴). The lobe `cosⁿ α` of a larger exponent is
/// narrower than the spacing of f32 directions near the mirror direction (`1 − cos α ≥ 2⁻²⁴`
/// for any representable `cos α < 1`), so it cannot be resolved, while its normalisation
/// `(n + 2) / 2π` keeps growing.
pub const MAX_PHONG_EXPONENT: f32 = 16_777_216.0;

/// The largest coordinate magnitude accepted (1e18), after a mesh's transform. Squared
/// distances and edge cross products reach `12 M²` for coordinates of magnitude `M`, which
/// overflows f32 (3.4e38) from `M ≈ 5e18`.
pub const MAX_COORDINATE: f32 = 1e18;

/// A number for messages: plain when moderate, in scientific notation when huge or tiny.
pub(crate) fn number(x: f32) -> String {
    if x != 0.0 && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Check the values of a material key (`Kd`, `Ks`, `Ke`, `Ns`; colour components or one
/// exponent, already known to be finite and ≥ 0) against the limits above.
pub(crate) fn check_value(key: &str, values: &[f32]) -> std::result::Result<(), String> {
    let largest = values.iter().copied().fold(0.0f32, f32::max);
    match key {
        "Kd" | "Ks" if largest > MAX_REFLECTANCE => Err(format!(
            "{key} component {} is above {MAX_REFLECTANCE}: a surface cannot reflect that much \
             light (physical values are at most 1), and light paths would overflow",
            number(largest)
        )),
        "Ns" if largest > MAX_PHONG_EXPONENT => Err(format!(
            "Ns {} is above 2^24 = {MAX_PHONG_EXPONENT}, a lobe narrower than f32 directions resolve",
            number(largest)
        )),
        _ => Ok(()),
    }
}

/// Surface material: diffuse (Kd), a normalised Phong lobe (Ks, Ns) and emission (Ke).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Name, for messages.
    pub name: String,
    /// Diffuse albedo; the BRDF's diffuse part is `kd / π`.
    pub kd: Vec3,
    /// Specular albedo of the normalised Phong lobe `ks · (ns + 2) / 2π · cosⁿˢ α`.
    pub ks: Vec3,
    /// Phong exponent.
    pub ns: f32,
    /// Emitted radiance (one-sided, on the side of the geometric normal).
    pub ke: Vec3,
}

impl Material {
    /// A grey diffuse material, used where a mesh names none.
    pub fn default_diffuse() -> Self {
        Self::diffuse("default", Vec3::splat(0.5))
    }

    /// A purely diffuse material.
    pub fn diffuse(name: &str, kd: Vec3) -> Self {
        Self {
            name: name.to_string(),
            kd,
            ks: Vec3::ZERO,
            ns: 1.0,
            ke: Vec3::ZERO,
        }
    }

    /// Whether this material emits light.
    pub fn is_emitter(&self) -> bool {
        self.ke.max_element() > 0.0
    }

    /// Whether this material has a glossy lobe.
    pub fn is_glossy(&self) -> bool {
        self.ks.max_element() > 0.0
    }

    /// Check ranges; returns warnings for values we accept but that are physically implausible.
    pub(crate) fn check(&self) -> std::result::Result<Vec<String>, String> {
        let fields = [("Kd", self.kd), ("Ks", self.ks), ("Ke", self.ke)];
        for (what, v) in fields {
            if !v.is_finite() {
                return Err(format!("material '{}': {what} is not finite", self.name));
            }
            if v.min_element() < 0.0 {
                return Err(format!("material '{}': {what} is negative", self.name));
            }
        }
        if !self.ns.is_finite() || self.ns < 0.0 {
            return Err(format!(
                "material '{}': Ns must be a finite exponent ≥ 0, got {}",
                self.name, self.ns
            ));
        }
        for (key, v) in [("Kd", self.kd.to_array()), ("Ks", self.ks.to_array())] {
            check_value(key, &v).map_err(|e| format!("material '{}': {e}", self.name))?;
        }
        check_value("Ns", &[self.ns]).map_err(|e| format!("material '{}': {e}", self.name))?;
        let mut warnings = Vec::new();
        let total = self.kd + self.ks;
        if total.max_element() > 1.0 {
            warnings.push(format!(
                "material '{}': Kd + Ks = {:?} exceeds 1, so the surface reflects more light than it receives",
                self.name, total
            ));
        }
        Ok(warnings)
    }
}

/// An isotropic point light.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointLight {
    /// Position.
    pub position: Vec3,
    /// Radiant intensity (W/sr per channel).
    pub intensity: Vec3,
}

/// A light from infinitely far away.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DirectionalLight {
    /// Direction the light travels in (normalised on load).
    pub direction: Vec3,
    /// Irradiance on a surface facing the light (W/m² per channel).
    pub irradiance: Vec3,
}

/// Pinhole camera settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraSettings {
    /// Eye position.
    pub position: Vec3,
    /// A point the camera looks at.
    pub target: Vec3,
    /// Up direction (need not be orthogonal to the view direction).
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub fov_y_deg: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera samples per pixel for the emitted light seen directly (in
    /// [`EMISSION_SPPS`]; default 1). Where it is more than the render's gather points per
    /// pixel, the pixels that can see an emitter take this many stratified samples of it, on
    /// streams of their own, and the gather points add only reflected light; otherwise the
    /// gather points' own hits give it. Either is an unbiased estimate of the pixel's
    /// emission; more samples take out the aliasing of small bright emitters in view.
    pub emission_spp: u32,
}

/// The allowed camera samples per pixel of the emitted light seen directly.
pub const EMISSION_SPPS: Range = Range::closed(1.0, 1024.0);

/// The longest light path allowed, in vertices.
pub const MAX_DEPTH: u32 = 64;

/// The allowed light-path lengths in vertices, the light's included (1 = direct light only).
pub const DEPTHS: Range = Range::closed(1.0, MAX_DEPTH as f64);

/// The allowed VPL counts.
pub const VPL_COUNTS: Range = Range::closed(1.0, 5e7);

/// The allowed image widths and heights, in pixels.
pub const IMAGE_SIZES: Range = Range::closed(1.0, 16384.0);

/// How VPLs are generated (methods.md §1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VplSettings {
    /// Total number of VPLs to generate (emitter and indirect together).
    pub count: usize,
    /// Vertices a light path may have, counting the one on the light: 1 = direct light only.
    pub max_depth: u32,
    /// d_min of the geometry term `1 / max(d², d_min²)`; `None` = 0.05 × half the diagonal of
    /// what the camera sees and the lights ([`crate::shading::Shading::new`]).
    pub clamp_distance: Option<f32>,
}

impl Default for VplSettings {
    fn default() -> Self {
        Self {
            count: 10_000,
            max_depth: 4,
            clamp_distance: None,
        }
    }
}

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Bounds {
    /// The empty box (min = +∞, max = −∞).
    pub const EMPTY: Bounds = Bounds {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };

    /// Grow to include `p`.
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// The box's diagonal vector (zero for an empty box).
    pub fn diagonal(&self) -> Vec3 {
        (self.max - self.min).max(Vec3::ZERO)
    }

    /// Centre.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
}

/// One mesh as it enters the scene: positions, triangles and one material per triangle.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Where it came from, for messages.
    pub source: PathBuf,
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle, an index into `materials`.
    pub material_of: Vec<u32>,
    /// The mesh's materials.
    pub materials: Vec<Material>,
}

/// The immutable scene every later stage reads.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file, or a name for a scene built in code.
    pub source: PathBuf,
    /// Vertex positions of all meshes.
    pub positions: Vec<Vec3>,
    /// Triangles as indices into `positions`; none is degenerate.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle, an index into `materials`.
    pub material_of: Vec<u32>,
    /// All materials.
    pub materials: Vec<Material>,
    /// Per material, the mesh file it came from (for messages).
    pub material_sources: Vec<PathBuf>,
    /// Triangles whose material emits, in triangle order.
    pub emitters: Vec<u32>,
    /// Point lights.
    pub point_lights: Vec<PointLight>,
    /// Directional lights.
    pub directional_lights: Vec<DirectionalLight>,
    /// Camera.
    pub camera: CameraSettings,
    /// VPL generation settings.
    pub vpl: VplSettings,
    /// Seed of every random stream.
    pub seed: u64,
    /// Bounds of all triangles.
    pub bounds: Bounds,
    /// Things accepted but worth telling the user (degenerate triangles dropped, …).
    pub warnings: Vec<String>,
}

impl Scene {
    /// The three vertices of triangle `i`.
    #[inline]
    pub fn triangle(&self, i: u32) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[i as usize];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// The unit geometric normal of triangle `i`, `(v1 − v0) × (v2 − v0)` normalised.
    #[inline]
    pub fn normal(&self, i: u32) -> Vec3 {
        let [a, b, c] = self.triangle(i);
        (b - a).cross(c - a).normalize()
    }

    /// The point of triangle `i` at barycentrics `(u, v)` (weights of its second and third
    /// vertex). Hit points are rebuilt this way rather than as `origin + t · dir`, whose
    /// rounding error grows with the ray's length, not with the scene's size.
    #[inline]
    pub fn point_at(&self, i: u32, u: f32, v: f32) -> Vec3 {
        let [a, b, c] = self.triangle(i);
        a + (b - a) * u + (c - a) * v
    }

    /// Area of triangle `i`.
    pub fn area(&self, i: u32) -> f32 {
        let [a, b, c] = self.triangle(i);
        0.5 * (b - a).cross(c - a).length()
    }

    /// The material of triangle `i`.
    #[inline]
    pub fn material(&self, i: u32) -> &Material {
        &self.materials[self.material_of[i as usize] as usize]
    }

    /// Half the length of the bounding box's diagonal.
    pub fn half_diagonal(&self) -> f32 {
        0.5 * self.bounds.diagonal().length()
    }

    /// Whether the scene has anything that emits light.
    pub fn has_lights(&self) -> bool {
        !self.emitters.is_empty()
            || !self.point_lights.is_empty()
            || !self.directional_lights.is_empty()
    }
}

/// Assembles a [`Scene`] from meshes and lights, checking everything on the way.
#[derive(Clone, Debug)]
pub struct SceneBuilder {
    source: PathBuf,
    meshes: Vec<Mesh>,
    point_lights: Vec<PointLight>,
    directional_lights: Vec<DirectionalLight>,
    camera: CameraSettings,
    vpl: VplSettings,
    seed: u64,
    warnings: Vec<String>,
}

impl SceneBuilder {
    /// A builder for a scene called `source` (a file path or a name) seen by `camera`.
    pub fn new(source: impl Into<PathBuf>, camera: CameraSettings) -> Self {
        Self {
            source: source.into(),
            meshes: Vec::new(),
            point_lights: Vec::new(),
            directional_lights: Vec::new(),
            camera,
            vpl: VplSettings::default(),
            seed: 0,
            warnings: Vec::new(),
        }
    }

    /// Add a mesh.
    pub fn mesh(mut self, mesh: Mesh) -> Self {
        self.meshes.push(mesh);
        self
    }

    /// Add a point light.
    pub fn point_light(mut self, light: PointLight) -> Self {
        self.point_lights.push(light);
        self
    }

    /// Add a directional light.
    pub fn directional_light(mut self, light: DirectionalLight) -> Self {
        self.directional_lights.push(light);
        self
    }

    /// Set the VPL settings.
    pub fn vpl(mut self, vpl: VplSettings) -> Self {
        self.vpl = vpl;
        self
    }

    /// Set the seed.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Record a warning to pass on with the scene.
    pub fn warn(mut self, warning: String) -> Self {
        self.warnings.push(warning);
        self
    }

    /// Check and assemble the scene.
    pub fn build(self) -> Result<Scene> {
        let src = self.source.clone();
        let mut warnings = self.warnings;
        check_camera(&src, &self.camera)?;
        check_vpl(&src, &self.vpl)?;

        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        let mut material_of = Vec::new();
        let mut materials: Vec<Material> = Vec::new();
        let mut material_sources = Vec::new();
        let mut bounds = Bounds::EMPTY;
        for mesh in self.meshes {
            let base = u32::try_from(positions.len())
                .map_err(|_| Error::scene(&mesh.source, None, "more than 2³² vertices"))?;
            let material_base = materials.len() as u32;
            for m in &mesh.materials {
                let w = m.check().map_err(|e| Error::scene(&mesh.source, None, e))?;
                warnings.extend(
                    w.into_iter()
                        .map(|w| format!("{}: {w}", mesh.source.display())),
                );
            }
            if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
                return Err(Error::scene(
                    &mesh.source,
                    None,
                    format!(
                        "vertex {} has a non-finite coordinate {:?}",
                        i + 1,
                        mesh.positions[i]
                    ),
                ));
            }
            if let Some(i) = mesh
                .positions
                .iter()
                .position(|p| p.abs().max_element() > MAX_COORDINATE)
            {
                return Err(Error::scene(
                    &mesh.source,
                    None,
                    format!(
                        "vertex {} at {:?} is beyond ±{MAX_COORDINATE:e}, where squared distances \
                         overflow f32",
                        i + 1,
                        mesh.positions[i]
                    ),
                ));
            }
            if mesh.material_of.len() != mesh.triangles.len() {
                return Err(Error::scene(
                    &mesh.source,
                    None,
                    "internal: one material index per triangle expected",
                ));
            }
            let mut degenerate = 0usize;
            for (t, (&tri, &m)) in mesh.triangles.iter().zip(&mesh.material_of).enumerate() {
                if let Some(&bad) = tri.iter().find(|&&v| v as usize >= mesh.positions.len()) {
                    return Err(Error::scene(
                        &mesh.source,
                        None,
                        format!(
                            "triangle {} uses vertex {} but the mesh has {} vertices",
                            t + 1,
                            bad + 1,
                            mesh.positions.len()
                        ),
                    ));
                }
                if m as usize >= mesh.materials.len() {
                    return Err(Error::scene(
                        &mesh.source,
                        None,
                        format!("triangle {} has no material", t + 1),
                    ));
                }
                let [a, b, c] = tri.map(|v| mesh.positions[v as usize]);
                if is_degenerate(a, b, c) {
                    degenerate += 1;
                    continue;
                }
                triangles.push(tri.map(|v| v + base));
                material_of.push(m + material_base);
                for p in [a, b, c] {
                    bounds.grow(p);
                }
            }
            if degenerate > 0 {
                warnings.push(format!(
                    "{}: dropped {degenerate} degenerate triangle{} (zero area or repeated vertices)",
                    mesh.source.display(),
                    if degenerate == 1 { "" } else { "s" }
                ));
            }
            positions.extend(mesh.positions);
            material_sources.extend(mesh.materials.iter().map(|_| mesh.source.clone()));
            materials.extend(mesh.materials);
        }
        if triangles.is_empty() {
            return Err(Error::scene(
                &src,
                None,
                "the scene has no (non-degenerate) triangles",
            ));
        }
        let mut point_lights = self.point_lights;
        for (i, l) in point_lights.iter_mut().enumerate() {
            if !l.position.is_finite()
                || !l.intensity.is_finite()
                || l.intensity.min_element() < 0.0
            {
                return Err(Error::scene(
                    &src,
                    None,
                    format!(
                        "point light {}: position and intensity must be finite, intensity ≥ 0",
                        i + 1
                    ),
                ));
            }
        }
        let mut directional_lights = self.directional_lights;
        for (i, l) in directional_lights.iter_mut().enumerate() {
            if !l.direction.is_finite()
                || l.direction.length_squared() == 0.0
                || !l.irradiance.is_finite()
                || l.irradiance.min_element() < 0.0
            {
                return Err(Error::scene(
                    &src,
                    None,
                    format!(
                        "directional light {}: direction must be finite and non-zero, irradiance finite and ≥ 0",
                        i + 1
                    ),
                ));
            }
            l.direction = l.direction.normalize();
        }
        point_lights.retain(|l| l.intensity.max_element() > 0.0);
        directional_lights.retain(|l| l.irradiance.max_element() > 0.0);
        let emitters: Vec<u32> = (0..triangles.len() as u32)
            .filter(|&t| materials[material_of[t as usize] as usize].is_emitter())
            .collect();
        let scene = Scene {
            source: src.clone(),
            positions,
            triangles,
            material_of,
            materials,
            material_sources,
            emitters,
            point_lights,
            directional_lights,
            camera: self.camera,
            vpl: self.vpl,
            seed: self.seed,
            bounds,
            warnings,
        };
        if !scene.has_lights() {
            return Err(Error::scene(
                &src,
                None,
                "the scene has no light: give a material a positive Ke, or add a point_light or directional_light",
            ));
        }
        if let Some(d) = scene.vpl.clamp_distance
            && (!d.is_finite() || d < 0.0)
        {
            return Err(Error::scene(
                &src,
                None,
                format!("vpl.clamp_distance must be finite and ≥ 0, got {d}"),
            ));
        }
        Ok(scene)
    }
}

/// A triangle is degenerate when its area is negligible next to its longest edge squared.
fn is_degenerate(a: Vec3, b: Vec3, c: Vec3) -> bool {
    let twice_area = (b - a).cross(c - a).length();
    let longest2 = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    twice_area <= 1e-7 * longest2 || longest2 == 0.0
}

fn check_camera(src: &Path, c: &CameraSettings) -> Result<()> {
    let err = |m: String| Err(Error::scene(src, None, format!("camera: {m}")));
    if !c.position.is_finite() || !c.target.is_finite() || !c.up.is_finite() {
        return err("position, target and up must be finite".into());
    }
    let forward = c.target - c.position;
    if forward.length_squared() == 0.0 {
        return err("target equals position, so there is no view direction".into());
    }
    if forward
        .normalize()
        .cross(c.up.normalize_or_zero())
        .length_squared()
        < 1e-8
    {
        return err("up is zero or parallel to the view direction".into());
    }
    if !(c.fov_y_deg > 0.0 && c.fov_y_deg < 180.0) {
        return err(format!(
            "fov must be in (0, 180) degrees, got {}",
            c.fov_y_deg
        ));
    }
    if !IMAGE_SIZES.contains(c.width as f64) || !IMAGE_SIZES.contains(c.height as f64) {
        return err(format!(
            "resolution: width and height must be in {IMAGE_SIZES}, got {}×{}",
            c.width, c.height
        ));
    }
    if !EMISSION_SPPS.contains(c.emission_spp as f64) {
        return err(format!(
            "emission_spp must be in {EMISSION_SPPS}, got {}",
            c.emission_spp
        ));
    }
    Ok(())
}

fn check_vpl(src: &Path, v: &VplSettings) -> Result<()> {
    if !VPL_COUNTS.contains(v.count as f64) {
        return Err(Error::scene(
            src,
            None,
            format!("vpl.count must be in {VPL_COUNTS}, got {}", v.count),
        ));
    }
    if !DEPTHS.contains(v.max_depth as f64) {
        return Err(Error::scene(
            src,
            None,
            format!(
                "vpl.max_depth must be in {DEPTHS} (1 = direct light only), got {}",
                v.max_depth
            ),
        ));
    }
    Ok(())
}
