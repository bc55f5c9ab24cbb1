//! OBJ meshes with MTL materials: the OBJ's faces read by tobj, the MTL read here.
//!
//! tobj reports *what* is wrong but not *where*, and panics on some MTL lines (`Kd 0.7`), so
//! before handing a file to tobj we scan it once ourselves for the mistakes users make
//! (unparsable or non-finite numbers, faces that name missing vertices, a missing `mtllib`),
//! and report those with their line; tobj then reads the file with its comments removed
//! (comments may hold any bytes), and the MTL files are read here, line by line. Material
//! mapping: `Kd` → diffuse, `Ks` + `Ns` → the normalised Phong lobe, `Ke` → emission; a colour
//! may be one number (grey) or three, as the MTL format allows.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3;

use super::{Material, Mesh, input};
use crate::error::{Error, Result};

/// Read an OBJ file (and the MTL files it names) into one mesh. Faces without a known
/// material get a grey diffuse one, with a warning unless `material_given` (the scene file
/// gives the mesh its material). Files larger than `max_memory` bytes are refused.
pub fn read(
    path: &Path,
    material_given: bool,
    max_memory: u64,
    warnings: &mut Vec<String>,
) -> Result<Mesh> {
    let text = input::uncommented(path, &input::read(path, max_memory)?)?;
    let libraries = scan_obj(path, &text)?;
    // Each `mtllib` as tobj will name it, read and checked here.
    let mut mtl: HashMap<String, Vec<(String, Material)>> = HashMap::new();
    for (name, file) in &libraries {
        if !mtl.contains_key(name) {
            let mtl_text = input::uncommented(file, &input::read(file, max_memory)?)?;
            mtl.insert(name.clone(), read_mtl(file, &mtl_text)?);
        }
    }

    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // tobj numbers materials in the order it asks for the libraries: keep ours in that order.
    let materials: RefCell<Vec<Material>> = RefCell::new(Vec::new());
    let loader = |lib: &Path| -> tobj::MTLLoadResult {
        let Some(list) = mtl.get(lib.to_string_lossy().as_ref()) else {
            return Err(tobj::LoadError::OpenFileFailed);
        };
        let map = list
            .iter()
            .enumerate()
            .map(|(i, (name, _))| (name.clone(), i))
            .collect();
        let stub = list
            .iter()
            .map(|(name, _)| tobj::Material {
                name: name.clone(),
                ..Default::default()
            })
            .collect();
        materials
            .borrow_mut()
            .extend(list.iter().map(|(_, m)| m.clone()));
        Ok((stub, map))
    };
    let (models, _) = tobj::load_obj_buf(&mut text.as_bytes(), &options, loader)
        .map_err(|e| Error::scene(path, None, format!("OBJ: {e}")))?;

    let mut mesh = Mesh {
        source: path.to_path_buf(),
        materials: materials.into_inner(),
        ..Default::default()
    };
    let default_material = mesh.materials.len() as u32;
    let mut used_default = false;
    for model in &models {
        let m = &model.mesh;
        let base = mesh.positions.len() as u32;
        mesh.positions.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        let material = match m.material_id {
            Some(id) if id < mesh.materials.len() => id as u32,
            _ => {
                used_default = true;
                default_material
            }
        };
        for tri in m.indices.chunks_exact(3) {
            mesh.triangles
                .push([tri[0] + base, tri[1] + base, tri[2] + base]);
            mesh.material_of.push(material);
        }
    }
    if used_default {
        if !material_given {
            warnings.push(format!(
                "{}: some faces have no (known) material; they get a grey diffuse one (Kd = 0.5)",
                path.display()
            ));
        }
        mesh.materials.push(Material::default_diffuse());
    }
    if mesh.triangles.is_empty() {
        return Err(Error::scene(path, None, "the OBJ file has no faces"));
    }
    Ok(mesh)
}

/// `words` as numbers, or the first that is not one.
fn numbers<'a>(words: &[&'a str]) -> std::result::Result<Vec<f32>, &'a str> {
    words
        .iter()
        .map(|w| w.parse::<f32>().map_err(|_| *w))
        .collect()
}

/// Check an OBJ file (without comments) line by line; returns each `mtllib` as tobj will
/// name it, with the file it resolves to.
fn scan_obj(path: &Path, text: &str) -> Result<Vec<(String, PathBuf)>> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let (mut vertices, mut texcoords, mut normals) = (0i64, 0i64, 0i64);
    let mut mtl_files = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_no = Some(n + 1);
        let err = |m: String| Err(Error::scene(path, line_no, m));
        let mut words = line.split_whitespace();
        let keyword = words.next();
        let args: Vec<&str> = words.collect();
        match keyword {
            Some("v") => {
                // x y z, then nothing, a weight w, or an RGB colour.
                if args.len() < 3 {
                    return err(format!(
                        "a vertex needs 3 coordinates, found {}",
                        args.len()
                    ));
                }
                if !matches!(args.len(), 3 | 4 | 6) {
                    return err(format!(
                        "a vertex has 3 coordinates and then a weight or an RGB colour, found {} values",
                        args.len()
                    ));
                }
                let v = match numbers(&args) {
                    Ok(v) => v,
                    Err(w) if args[..3].contains(&w) => {
                        return err(format!("vertex coordinate '{w}' is not a number"));
                    }
                    Err(w) => return err(format!("vertex value '{w}' is not a number")),
                };
                let w = if args.len() == 4 { v[3] } else { 1.0 };
                if w == 0.0 || !w.is_finite() {
                    return err(format!("vertex weight {w} must be finite and non-zero"));
                }
                for x in &v[..3] {
                    if !x.is_finite() {
                        return err(format!("vertex coordinate '{x}' is not finite"));
                    }
                    if !(x / w).is_finite() {
                        return err(format!(
                            "vertex coordinate {x} divided by its weight {w} is not finite"
                        ));
                    }
                }
                vertices += 1;
            }
            Some(key @ ("vt" | "vn")) => {
                let needed = if key == "vt" { 2 } else { 3 };
                if args.len() < needed {
                    return err(format!(
                        "'{key}' needs {needed} numbers, found {}",
                        args.len()
                    ));
                }
                if let Err(w) = numbers(&args[..needed]) {
                    return err(format!("'{key}' value '{w}' is not a number"));
                }
                if key == "vt" {
                    texcoords += 1;
                } else {
                    normals += 1;
                }
            }
            Some(key @ ("f" | "l")) => {
                if key == "f" && args.len() < 3 {
                    return err(format!(
                        "a face needs at least 3 vertices, found {}",
                        args.len()
                    ));
                }
                for r in &args {
                    let parts: Vec<&str> = r.split('/').collect();
                    if parts.len() > 3 {
                        return err(format!(
                            "face vertex '{r}' has more than 3 indices (v/vt/vn)"
                        ));
                    }
                    for (k, (part, count)) in
                        parts.iter().zip([vertices, texcoords, normals]).enumerate()
                    {
                        if part.is_empty() && k > 0 {
                            continue;
                        }
                        let what = ["vertex", "texture coordinate", "normal"][k];
                        let Ok(i) = part.parse::<i64>() else {
                            return err(format!("face vertex '{r}' is not an index"));
                        };
                        // tobj ignores texture coordinates and normals when there are none.
                        if k > 0 && count == 0 {
                            continue;
                        }
                        let resolved = if i < 0 { count + 1 + i } else { i };
                        if i == 0 || resolved < 1 || resolved > count {
                            return err(format!(
                                "face {what} {i} does not exist ({count} defined so far)"
                            ));
                        }
                    }
                }
            }
            Some("mtllib") => {
                // tobj names the library by the rest of the line.
                let name = line.split_once(' ').map_or("", |(_, rest)| rest.trim());
                if name.is_empty() {
                    return err("mtllib names no file".into());
                }
                let mtl = dir.join(name);
                if let Err(e) = std::fs::metadata(&mtl) {
                    return err(format!("mtllib: cannot open '{}': {e}", mtl.display()));
                }
                mtl_files.push((name.to_string(), mtl));
            }
            Some("usemtl") if args.is_empty() => {
                return err("usemtl names no material".into());
            }
            _ => {}
        }
    }
    Ok(mtl_files)
}

/// Read an MTL file (without comments): its materials in order, each with its name.
/// Values are checked here, with their line; unknown keys (textures, `illum`, `d`…) are
/// ignored.
fn read_mtl(path: &Path, text: &str) -> Result<Vec<(String, Material)>> {
    let mut materials: Vec<(String, Material)> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let err = |m: String| Err(Error::scene(path, Some(n + 1), m));
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else { continue };
        let values: Vec<&str> = words.collect();
        if key == "newmtl" {
            let name = line.split_once(' ').map_or("", |(_, rest)| rest.trim());
            if name.is_empty() {
                return err("newmtl names no material".into());
            }
            materials.push((name.to_string(), Material::diffuse(name, Vec3::ZERO)));
            continue;
        }
        if !matches!(key, "Kd" | "Ks" | "Ke" | "Ka" | "Ns") {
            continue;
        }
        let colour = key != "Ns";
        if colour
            && values
                .first()
                .is_some_and(|w| matches!(*w, "spectral" | "xyz"))
        {
            return err(format!(
                "{key} {} colours are not supported: give 1 or 3 numbers",
                values[0]
            ));
        }
        let counts: &[usize] = if colour { &[1, 3] } else { &[1] };
        if !counts.contains(&values.len()) {
            return err(format!(
                "{key} needs {} number(s), found {}",
                if colour { "1 or 3" } else { "1" },
                values.len()
            ));
        }
        let v = match numbers(&values) {
            Ok(v) => v,
            Err(w) => return err(format!("{key} value '{w}' is not a number")),
        };
        for &x in &v {
            if !(x.is_finite() && x >= 0.0) {
                return err(format!("{key} value {x} must be finite and ≥ 0"));
            }
        }
        let Some((_, m)) = materials.last_mut() else {
            // Before any newmtl: belongs to no material (tobj drops it too).
            continue;
        };
        let c = if v.len() == 1 {
            Vec3::splat(v[0])
        } else {
            Vec3::new(v[0], v[1], v[2])
        };
        match key {
            "Kd" => m.kd = c,
            "Ks" => m.ks = c,
            "Ke" => m.ke = c,
            "Ns" => m.ns = v[0],
            _ => {} // Ka: no ambient term
        }
        if let Err(e) = super::check_value(key, &v) {
            return err(e);
        }
    }
    Ok(materials)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn temp_dir(name: &str) -> crate::test_dir::TempDir {
        crate::test_dir::TempDir::new(&format!("obj-{name}"))
    }

    #[test]
    fn reads_quad_with_emissive_material() {
        let d = temp_dir("quad");
        write(
            &d,
            "m.mtl",
            "newmtl light\nKd 0.1 0.2 0.3\nKs 0.4 0.0 0.0\nNs 20\nKe 5 6 7\n",
        );
        let obj = write(
            &d,
            "q.obj",
            "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl light\nf 1 2 3 4\n",
        );
        let mut w = Vec::new();
        let mesh = read(&obj, false, u64::MAX, &mut w).unwrap();
        assert_eq!(mesh.triangles.len(), 2);
        assert_eq!(mesh.positions.len(), 4);
        assert!(w.is_empty(), "{w:?}");
        let m = &mesh.materials[mesh.material_of[0] as usize];
        assert_eq!(m.kd, Vec3::new(0.1, 0.2, 0.3));
        assert_eq!(m.ks, Vec3::new(0.4, 0.0, 0.0));
        assert_eq!(m.ns, 20.0);
        assert_eq!(m.ke, Vec3::new(5.0, 6.0, 7.0));
    }

    #[test]
    fn bad_vertex_names_line() {
        let d = temp_dir("badv");
        let obj = write(&d, "b.obj", "v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n");
        let e = read(&obj, false, u64::MAX, &mut Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("b.obj:2"), "{e}");
        assert!(e.contains("not a number"), "{e}");
    }

    #[test]
    fn nan_vertex_names_line() {
        let d = temp_dir("nan");
        let obj = write(&d, "n.obj", "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
        let e = read(&obj, false, u64::MAX, &mut Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("n.obj:3") && e.contains("not finite"), "{e}");
    }

    #[test]
    fn face_out_of_range_names_line() {
        let d = temp_dir("face");
        let obj = write(&d, "f.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n");
        let e = read(&obj, false, u64::MAX, &mut Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.obj:5") && e.contains("does not exist"), "{e}");
    }

    #[test]
    fn missing_mtl_names_line() {
        let d = temp_dir("mtl");
        let obj = write(
            &d,
            "m.obj",
            "# comment\nmtllib nothere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        );
        let e = read(&obj, false, u64::MAX, &mut Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.obj:2") && e.contains("nothere.mtl"), "{e}");
    }

    #[test]
    fn malformed_mtl_names_file_and_line() {
        let d = temp_dir("badmtl");
        write(&d, "x.mtl", "newmtl a\nKd 0.5 0.5\n");
        let obj = write(
            &d,
            "x.obj",
            "mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
        );
        let e = read(&obj, false, u64::MAX, &mut Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.mtl:2") && e.contains("Kd"), "{e}");
    }

    #[test]
    fn faces_without_material_get_default_with_warning() {
        let d = temp_dir("nomat");
        let obj = write(&d, "d.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        let mut w = Vec::new();
        let mesh = read(&obj, false, u64::MAX, &mut w).unwrap();
        assert_eq!(
            mesh.materials[mesh.material_of[0] as usize].kd,
            Vec3::splat(0.5)
        );
        assert_eq!(w.len(), 1);
    }
}
