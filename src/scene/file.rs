//! The TOML scene file.
//!
//! ```toml
//! seed = 1                        # seed of every random stream (default 0)
//!
//! [camera]
//! position = [278, 273, -800]
//! target = [278, 273, 0]
//! up = [0, 1, 0]                  # default [0, 1, 0]
//! fov = 39.3077                   # vertical, degrees
//! resolution = [256, 256]         # width, height
//! emission_spp = 1                # camera samples per pixel of the emitted light seen
//!                                 # directly, where more than the gather points (default 1)
//!
//! [vpl]
//! count = 10000                   # total VPLs (emitter + indirect), default 10000
//! max_depth = 4                   # light-path vertices incl. the light; 1 = direct only
//! clamp_distance = 20.0           # d_min; default 0.05 × half the diagonal of the box
//!                                 # around what the camera sees and the lights
//!
//! [[mesh]]
//! file = "cornell-box.obj"        # .obj (+ .mtl) or .ply / .ply.gz, relative to this file
//! scale = 1.0                     # a number or [sx, sy, sz]; applied first
//! rotate = [0, 0, 0]              # degrees about x, then y, then z; applied second
//! translate = [0, 0, 0]           # applied last
//! [mesh.material]                 # required for PLY, overrides the MTL for OBJ
//! kd = [0.5, 0.5, 0.5]
//! ks = [0, 0, 0]
//! ns = 1
//! ke = [0, 0, 0]
//!
//! [[point_light]]
//! position = [0, 1, 0]
//! intensity = [1, 1, 1]           # W/sr
//!
//! [[directional_light]]
//! direction = [0, -1, 0]          # direction of travel
//! irradiance = [1, 1, 1]          # W/m² on a surface facing the light
//! ```

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Mat3, Vec3};
use serde::Deserialize;

use super::{
    CameraSettings, DirectionalLight, Material, Mesh, PointLight, Scene, SceneBuilder, VplSettings,
    input, obj, ply,
};
use crate::error::{Error, Result};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    seed: u64,
    camera: CameraFile,
    #[serde(default)]
    vpl: Option<VplFile>,
    #[serde(default)]
    mesh: Vec<MeshFile>,
    #[serde(default)]
    point_light: Vec<PointLight>,
    #[serde(default)]
    directional_light: Vec<DirectionalLight>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    position: Vec3,
    target: Vec3,
    #[serde(default = "default_up")]
    up: Vec3,
    fov: f32,
    resolution: [u32; 2],
    #[serde(default = "one")]
    emission_spp: u32,
}

fn one() -> u32 {
    1
}

fn default_up() -> Vec3 {
    Vec3::Y
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VplFile {
    count: Option<usize>,
    max_depth: Option<u32>,
    clamp_distance: Option<f32>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Scale {
    Uniform(f32),
    PerAxis(Vec3),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshFile {
    file: PathBuf,
    scale: Option<Scale>,
    rotate: Option<Vec3>,
    translate: Option<Vec3>,
    material: Option<MaterialFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialFile {
    name: Option<String>,
    #[serde(default)]
    kd: Vec3,
    #[serde(default)]
    ks: Vec3,
    #[serde(default = "default_ns")]
    ns: f32,
    #[serde(default)]
    ke: Vec3,
}

fn default_ns() -> f32 {
    1.0
}

/// Load a scene file and every mesh it names, within the default memory limit
/// ([`crate::memory::default_limit`]).
pub fn load(path: &Path) -> Result<Scene> {
    load_limited(path, crate::memory::default_limit())
}

/// Load a scene file and every mesh it names; a file larger than `max_memory` bytes, or a PLY
/// whose header declares a mesh larger than that, is refused before it is read.
pub fn load_limited(path: &Path, max_memory: u64) -> Result<Scene> {
    let bytes = input::read(path, max_memory)?;
    let text = input::text(path, &bytes)?;
    let file: SceneFile = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        Error::scene(path, line, e.message().to_string())
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let defaults = VplSettings::default();
    let vpl = match &file.vpl {
        Some(v) => VplSettings {
            count: v.count.unwrap_or(defaults.count),
            max_depth: v.max_depth.unwrap_or(defaults.max_depth),
            clamp_distance: v.clamp_distance,
        },
        None => defaults,
    };
    let c = &file.camera;
    let camera = CameraSettings {
        position: c.position,
        target: c.target,
        up: c.up,
        fov_y_deg: c.fov,
        width: c.resolution[0],
        height: c.resolution[1],
        emission_spp: c.emission_spp,
    };
    if file.mesh.is_empty() {
        return Err(Error::scene(path, None, "the scene has no [[mesh]]"));
    }
    let mut warnings = Vec::new();
    let mut builder = SceneBuilder::new(path, camera).vpl(vpl).seed(file.seed);
    // A file named twice (instances of one model) is read once.
    let mut cache = HashMap::new();
    for m in &file.mesh {
        let mesh = load_mesh(path, dir, m, max_memory, &mut cache, &mut warnings)?;
        builder = builder.mesh(mesh);
    }
    for l in file.point_light {
        builder = builder.point_light(l);
    }
    for l in file.directional_light {
        builder = builder.directional_light(l);
    }
    for w in warnings {
        builder = builder.warn(w);
    }
    builder.build()
}

fn load_mesh(
    scene_path: &Path,
    dir: &Path,
    m: &MeshFile,
    max_memory: u64,
    cache: &mut HashMap<PathBuf, Mesh>,
    warnings: &mut Vec<String>,
) -> Result<Mesh> {
    let file = dir.join(&m.file);
    let mut mesh = match cache.get(&file) {
        Some(mesh) => mesh.clone(),
        None => {
            let mesh = read_mesh(scene_path, &file, m, max_memory, warnings)?;
            cache.insert(file.clone(), mesh.clone());
            mesh
        }
    };
    apply_material_and_transform(scene_path, m, &mut mesh)?;
    Ok(mesh)
}

/// Read the mesh file itself (no material override, no transform).
fn read_mesh(
    scene_path: &Path,
    file: &Path,
    m: &MeshFile,
    max_memory: u64,
    warnings: &mut Vec<String>,
) -> Result<Mesh> {
    let name = file.to_string_lossy().to_lowercase();
    let mesh = if name.ends_with(".obj") {
        obj::read(file, m.material.is_some(), max_memory, warnings)?
    } else if name.ends_with(".ply") || name.ends_with(".ply.gz") {
        let p = ply::read(file, max_memory)?;
        if m.material.is_none() {
            return Err(Error::scene(
                scene_path,
                None,
                format!(
                    "mesh '{}' is a PLY file, which has no materials: add a [mesh.material] table",
                    m.file.display()
                ),
            ));
        }
        Mesh {
            source: file.to_path_buf(),
            material_of: vec![0; p.triangles.len()],
            positions: p.positions,
            triangles: p.triangles,
            materials: vec![Material::default_diffuse()],
        }
    } else {
        return Err(Error::scene(
            scene_path,
            None,
            format!(
                "mesh '{}': unknown file type (expected .obj, .ply or .ply.gz)",
                m.file.display()
            ),
        ));
    };
    Ok(mesh)
}

/// The scene file's material override and transform of one `[[mesh]]`.
fn apply_material_and_transform(scene_path: &Path, m: &MeshFile, mesh: &mut Mesh) -> Result<()> {
    if let Some(mf) = &m.material {
        let material = Material {
            name: mf
                .name
                .clone()
                .unwrap_or_else(|| m.file.display().to_string()),
            kd: mf.kd,
            ks: mf.ks,
            ns: mf.ns,
            ke: mf.ke,
        };
        material.check().map_err(|e| {
            Error::scene(
                scene_path,
                None,
                format!("mesh '{}': [mesh.material]: {e}", m.file.display()),
            )
        })?;
        mesh.materials = vec![material];
        mesh.material_of.iter_mut().for_each(|i| *i = 0);
    }
    let scale = match m.scale {
        None => Vec3::ONE,
        Some(Scale::Uniform(s)) => Vec3::splat(s),
        Some(Scale::PerAxis(s)) => s,
    };
    if !scale.is_finite() || scale.min_element().abs() == 0.0 || scale.abs().min_element() == 0.0 {
        return Err(Error::scene(
            scene_path,
            None,
            format!(
                "mesh '{}': scale must be finite and non-zero",
                m.file.display()
            ),
        ));
    }
    let r = m.rotate.unwrap_or(Vec3::ZERO);
    let t = m.translate.unwrap_or(Vec3::ZERO);
    if !r.is_finite() || !t.is_finite() {
        return Err(Error::scene(
            scene_path,
            None,
            format!(
                "mesh '{}': rotate and translate must be finite",
                m.file.display()
            ),
        ));
    }
    let rotation = Mat3::from_rotation_z(r.z.to_radians())
        * Mat3::from_rotation_y(r.y.to_radians())
        * Mat3::from_rotation_x(r.x.to_radians());
    if scale != Vec3::ONE || r != Vec3::ZERO || t != Vec3::ZERO {
        for (i, p) in mesh.positions.iter_mut().enumerate() {
            let original = *p;
            *p = rotation * (*p * scale) + t;
            if !p.is_finite() || p.abs().max_element() > super::MAX_COORDINATE {
                let what = if p.is_finite() {
                    format!(
                        "beyond ±{:e}, where squared distances overflow f32",
                        super::MAX_COORDINATE
                    )
                } else {
                    "not finite: the transform overflows f32".to_string()
                };
                return Err(Error::scene(
                    scene_path,
                    None,
                    format!(
                        "mesh '{}': scale {:?}, rotate {:?} and translate {:?} move vertex {} from \
                         {:?} to {:?}, {what}",
                        m.file.display(),
                        scale.to_array(),
                        r.to_array(),
                        t.to_array(),
                        i + 1,
                        original.to_array(),
                        p.to_array(),
                    ),
                ));
            }
        }
        // A mirroring scale flips the winding, and with it emitters' sides: keep them.
        if scale.x * scale.y * scale.z < 0.0 {
            for tri in &mut mesh.triangles {
                tri.swap(1, 2);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> crate::test_dir::TempDir {
        crate::test_dir::TempDir::new(&format!("file-{name}"))
    }

    const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    const CAMERA: &str = "[camera]\nposition = [0.5, 0.5, 3]\ntarget = [0.5, 0.5, 0]\nfov = 40\nresolution = [8, 8]\n";

    #[test]
    fn loads_with_transform_and_material() {
        let d = dir("ok");
        std::fs::write(d.join("q.obj"), QUAD).unwrap();
        let toml = format!(
            "seed = 7\n{CAMERA}[vpl]\ncount = 5\n[[mesh]]\nfile = \"q.obj\"\nscale = 2\ntranslate = [1, 0, 0]\n\
             [mesh.material]\nkd = [0.2, 0.2, 0.2]\nke = [1, 1, 1]\n"
        );
        std::fs::write(d.join("s.toml"), toml).unwrap();
        let s = load(&d.join("s.toml")).unwrap();
        assert_eq!(s.seed, 7);
        assert_eq!(s.vpl.count, 5);
        assert_eq!(s.triangles.len(), 2);
        assert_eq!(s.bounds.max, Vec3::new(3.0, 2.0, 0.0));
        assert_eq!(s.emitters.len(), 2);
        assert_eq!(s.camera.width, 8);
    }

    #[test]
    fn toml_error_names_line() {
        let d = dir("toml");
        std::fs::write(d.join("s.toml"), format!("{CAMERA}[[mesh]]\nfile = 3\n")).unwrap();
        let e = load(&d.join("s.toml")).unwrap_err().to_string();
        assert!(e.contains("s.toml:7"), "{e}");
        std::fs::write(d.join("t.toml"), format!("{CAMERA}bogus = 1\n")).unwrap();
        let e = load(&d.join("t.toml")).unwrap_err().to_string();
        assert!(e.contains("t.toml:") && e.contains("bogus"), "{e}");
    }

    #[test]
    fn missing_mesh_file_is_named() {
        let d = dir("missing");
        std::fs::write(
            d.join("s.toml"),
            format!("{CAMERA}[[mesh]]\nfile = \"nope.obj\"\n"),
        )
        .unwrap();
        let e = load(&d.join("s.toml")).unwrap_err().to_string();
        assert!(e.contains("nope.obj"), "{e}");
    }

    #[test]
    fn no_light_is_an_error() {
        let d = dir("dark");
        std::fs::write(d.join("q.obj"), QUAD).unwrap();
        std::fs::write(
            d.join("s.toml"),
            format!("{CAMERA}[[mesh]]\nfile = \"q.obj\"\n"),
        )
        .unwrap();
        let e = load(&d.join("s.toml")).unwrap_err().to_string();
        assert!(e.contains("no light"), "{e}");
    }

    #[test]
    fn bad_parameters_are_errors() {
        let d = dir("params");
        std::fs::write(d.join("q.obj"), QUAD).unwrap();
        let base = "[[mesh]]\nfile = \"q.obj\"\n[[point_light]]\nposition = [0, 0, 1]\nintensity = [1, 1, 1]\n";
        for (extra, needle) in [
            ("[vpl]\ncount = 0\n", "vpl.count"),
            ("[vpl]\nmax_depth = 0\n", "max_depth"),
            ("[vpl]\nclamp_distance = -1.0\n", "clamp_distance"),
        ] {
            std::fs::write(d.join("s.toml"), format!("{CAMERA}{base}{extra}")).unwrap();
            let e = load(&d.join("s.toml")).unwrap_err().to_string();
            assert!(e.contains(needle), "{extra}: {e}");
        }
        let bad_cam = CAMERA.replace("fov = 40", "fov = 0");
        std::fs::write(d.join("s.toml"), format!("{bad_cam}{base}")).unwrap();
        let e = load(&d.join("s.toml")).unwrap_err().to_string();
        assert!(e.contains("fov"), "{e}");
    }
}
