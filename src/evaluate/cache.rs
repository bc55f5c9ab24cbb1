//! Reference images, rendered once and cached on disk under a key that names everything the
//! image depends on, so that a stale reference cannot be reused.
//!
//! The key is the SHA-256 of a text (written beside the cached image as `<key>.key.txt`) with
//! one line per input:
//! - the cache format's version and the reference kind (`brute`, or `path` and its spp);
//! - the renderer's code: [`CODE_HASH`], the SHA-256 that `build.rs` computes over every file
//!   under `src/`, `build.rs`, `Cargo.toml` and `Cargo.lock`;
//! - the Embree major version the build uses, and the back end;
//! - every input file's name and SHA-256: the scene file, each mesh it names and each MTL file
//!   an OBJ names with `mtllib`;
//! - every setting that changes the image, as the render will see it: resolution, samples per
//!   pixel, VPL count, light-path depth, seed, clamping distance (unset: derived from the
//!   view, so from the files above) and the emitted light's samples per pixel.
//!
//! Threads and the memory limit are left out: they do not change the pixels.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::accel::Backend;
use crate::error::{Error, Result};
use crate::film::Image;
use crate::output;
use crate::scene::Scene;

/// The SHA-256 of the renderer's code, from `build.rs`.
pub const CODE_HASH: &str = env!("MANYLIGHTS_SOURCE_HASH");

/// Changes when the cache's layout or the key's text changes.
const FORMAT: &str = "manylights reference cache 1";

/// Which reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceKind {
    /// Brute force on the same VPLs and gather points as every run.
    Brute,
    /// The `path` method at `spp` samples per pixel: the unbiased truth.
    Truth {
        /// Samples per pixel.
        spp: u32,
    },
}

impl ReferenceKind {
    /// `brute` or `truth`.
    pub fn name(self) -> &'static str {
        match self {
            ReferenceKind::Brute => "brute",
            ReferenceKind::Truth { .. } => "truth",
        }
    }
}

/// A cache key and the text it hashes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Key {
    /// Hex SHA-256 of `text`.
    pub hex: String,
    /// One line per input.
    pub text: String,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The SHA-256 of `bytes`, in hex.
pub fn sha256(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// The files the scene file `scene_path` reads: itself, each `[[mesh]] file`, and each MTL
/// file named by an OBJ's `mtllib` lines (as the OBJ reader resolves them), without repeats.
pub fn input_files(scene_path: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(scene_path).map_err(|e| Error::io(scene_path, e))?;
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::scene(scene_path, None, e.message().to_string()))?;
    let dir = scene_path.parent().unwrap_or(Path::new("."));
    let mut files = vec![scene_path.to_path_buf()];
    let meshes = table
        .get("mesh")
        .and_then(|m| m.as_array())
        .cloned()
        .unwrap_or_default();
    for mesh in meshes {
        let Some(file) = mesh.get("file").and_then(|f| f.as_str()) else {
            continue;
        };
        let path = dir.join(file);
        if files.contains(&path) {
            continue;
        }
        files.push(path.clone());
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
        {
            let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
            let obj_dir = path.parent().unwrap_or(Path::new("."));
            for line in bytes.split(|&b| b == b'\n') {
                let code = line.split(|&b| b == b'#').next().unwrap_or_default();
                let code = String::from_utf8_lossy(code);
                let code = code.trim();
                if let Some(("mtllib", rest)) = code.split_once(char::is_whitespace) {
                    let mtl = obj_dir.join(rest.trim());
                    if !files.contains(&mtl) {
                        files.push(mtl);
                    }
                }
            }
        }
    }
    Ok(files)
}

/// The Embree major version of this build (0 without Embree).
fn embree_major() -> u32 {
    if cfg!(embree4) {
        4
    } else if cfg!(embree3) {
        3
    } else {
        0
    }
}

/// The key of the reference of `kind` for `scene` (loaded from `scene_path`, with the
/// suite's settings applied) at `spp` samples per pixel on `backend`, with the code hash
/// `code` (normally [`CODE_HASH`]).
pub fn key(
    code: &str,
    scene_path: &Path,
    scene: &Scene,
    spp: u32,
    backend: Backend,
    kind: ReferenceKind,
) -> Result<Key> {
    let mut text = String::new();
    let mut line = |s: String| {
        text.push_str(&s);
        text.push('\n');
    };
    line(FORMAT.into());
    line(match kind {
        ReferenceKind::Brute => "reference brute".into(),
        ReferenceKind::Truth { spp } => format!("reference path spp {spp}"),
    });
    line(format!("code {code}"));
    line(format!("embree {}", embree_major()));
    line(format!("backend {}", backend.name()));
    let dir = scene_path.parent().unwrap_or(Path::new("."));
    for file in input_files(scene_path)? {
        let bytes = std::fs::read(&file).map_err(|e| Error::io(&file, e))?;
        let name = file.strip_prefix(dir).unwrap_or(&file);
        line(format!(
            "file {} {} bytes sha256 {}",
            name.display(),
            bytes.len(),
            sha256(&bytes)
        ));
    }
    line(format!(
        "resolution {}x{}",
        scene.camera.width, scene.camera.height
    ));
    line(format!("spp {spp}"));
    line(format!("vpls {}", scene.vpl.count));
    line(format!("max_depth {}", scene.vpl.max_depth));
    line(format!(
        "clamp_distance {}",
        scene
            .vpl
            .clamp_distance
            .map_or("derived".into(), |d| format!("{d:?}"))
    ));
    line(format!("seed {}", scene.seed));
    line(format!("emission_spp {}", scene.camera.emission_spp));
    Ok(Key {
        hex: sha256(text.as_bytes()),
        text,
    })
}

/// What is kept of a reference render beside its image.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ReferenceInfo {
    /// `brute` or `truth`.
    pub kind: String,
    /// The key (hex).
    pub key: String,
    /// Seconds of the whole render (gather points and VPLs included).
    pub seconds: f64,
    /// Seconds of the render without gather points, VPLs and light tree.
    pub method_seconds: f64,
    /// Mean shadow rays per pixel.
    pub rays_per_pixel: f64,
    /// Samples per pixel.
    pub spp: u32,
    /// VPLs (0 for a method that uses none).
    #[serde(default)]
    pub vpls: usize,
    /// Gather points.
    #[serde(default)]
    pub gather_points: usize,
    /// Whether this evaluation took it from the cache.
    #[serde(default)]
    pub cached: bool,
}

/// A reference image.
#[derive(Clone, Debug)]
pub struct Reference {
    /// The image.
    pub image: Image,
    /// Its record.
    pub info: ReferenceInfo,
}

/// The cached image of `key` in `dir`, if it is there and readable with the size `(w, h)`.
pub fn lookup(dir: &Path, key: &Key, size: (u32, u32)) -> Option<Reference> {
    let image = output::read_exr(&dir.join(format!("{}.exr", key.hex))).ok()?;
    if (image.width, image.height) != size || image.pixels.iter().any(|p| !p.is_finite()) {
        return None;
    }
    let info = std::fs::read_to_string(dir.join(format!("{}.json", key.hex))).ok()?;
    let mut info: ReferenceInfo = serde_json::from_str(&info).ok()?;
    if info.key != key.hex {
        return None;
    }
    info.cached = true;
    Some(Reference { image, info })
}

/// Store `reference` in `dir` under `key`: the image, its record and the key's text.
pub fn store(dir: &Path, key: &Key, reference: &Reference) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let text = dir.join(format!("{}.key.txt", key.hex));
    output::write_atomic(&text, |w| {
        use std::io::Write;
        w.write_all(key.text.as_bytes())
            .map_err(|e| Error::io(&text, e))
    })?;
    output::write_json(&dir.join(format!("{}.json", key.hex)), &reference.info)?;
    // The image last: a reference counts as cached once its image is there.
    output::write_exr(&dir.join(format!("{}.exr", key.hex)), &reference.image)
}

/// The reference of `key`: from `dir` when cached there, else from `render` (then stored).
pub fn obtain(
    dir: &Path,
    key: &Key,
    size: (u32, u32),
    render: impl FnOnce() -> Result<Reference>,
) -> Result<Reference> {
    if let Some(r) = lookup(dir, key, size) {
        return Ok(r);
    }
    let mut r = render()?;
    r.info.key = key.hex.clone();
    r.info.cached = false;
    store(dir, key, &r)?;
    Ok(r)
}
