//! The unit quad in z = 0 under a point light, seen from above at 8 × 8: the scene the
//! bad-input tests (`tests/bad_input.rs`, `tests/hostile_input.rs`) break in one way each.

use super::TempFile;

/// The camera, 3 above the quad's centre looking down.
pub const CAMERA: &str =
    "[camera]\nposition = [0.5, 0.5, 3]\ntarget = [0.5, 0.5, 0]\nfov = 40\nresolution = [8, 8]\n";
/// The quad, as an OBJ.
pub const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
/// The light, 1 above the quad's centre.
pub const LIGHT: &str = "[[point_light]]\nposition = [0.5, 0.5, 1]\nintensity = [1, 1, 1]\n";

/// A scene folder (unique to this test process and `name`) with `files`; returns its
/// `scene.toml`, whose folder goes when it is dropped.
pub fn scene_dir<B: AsRef<[u8]>>(name: &str, files: &[(&str, B)]) -> TempFile {
    let d = super::temp_dir(name);
    for (f, bytes) in files {
        std::fs::write(d.join(f), bytes).unwrap();
    }
    TempFile::new(d, "scene.toml")
}

/// The scene with `camera` and `light` (scene-file text), the mesh `q.obj` holding `obj`, and
/// `extra` appended to the scene file.
pub fn quad_scene_with(name: &str, camera: &str, light: &str, obj: &str, extra: &str) -> TempFile {
    let toml = format!("{camera}{light}[[mesh]]\nfile = \"q.obj\"\n{extra}");
    scene_dir(name, &[("q.obj", obj), ("scene.toml", &toml)])
}

/// The quad lit by the point light, with `extra` appended to the scene file.
pub fn quad_scene(name: &str, extra: &str) -> TempFile {
    quad_scene_with(name, CAMERA, LIGHT, QUAD, extra)
}
