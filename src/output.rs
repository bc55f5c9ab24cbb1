//! Output files: linear EXR (exr crate), tonemapped sRGB PNG, JSON; written so that none is
//! ever lost or left half-written, and checked before any work starts.
//!
//! - [`write_atomic`] is the one way files are written: to a temporary file in the same folder,
//!   flushed and synced, then renamed over the target. A crash or SIGKILL mid-write leaves the
//!   previous file intact (and at worst a stray `.<name>.tmp-…` file beside it).
//! - [`prepare`] checks a command's outputs before it starts: no two the same file, each
//!   folder existing (or created) and writable, no output an existing directory.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};
use crate::film::Image;

/// The folder of `path` (`.` for a bare file name).
fn folder(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// A new temporary file beside `path`, opened for writing; returns it and its path.
fn temporary_beside(path: &Path) -> std::io::Result<(File, PathBuf)> {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    loop {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tmp = folder(path).join(format!(".{name}.tmp-{}-{n}", std::process::id()));
        match File::options().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((f, tmp)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Where `manylights render` writes the EXR of `scene` rendered with `method` by default:
/// `out/<scene's file stem>-<method>.exr`.
pub fn default_exr(scene: &Path, method: crate::methods::MethodKind) -> PathBuf {
    let stem = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "render".into());
    PathBuf::from("out").join(format!("{stem}-{method}.exr"))
}

/// The tonemapped PNG beside the EXR `exr`: the same name with `.png`.
pub fn png_beside(exr: &Path) -> PathBuf {
    exr.with_extension("png")
}

/// The stats JSON beside the EXR `exr`: the same name with `.json`.
pub fn stats_beside(exr: &Path) -> PathBuf {
    exr.with_extension("json")
}

/// The heatmap of shadow rays per pixel beside the EXR `exr`: `<name>-rays.png`.
pub fn heatmap_beside(exr: &Path) -> PathBuf {
    let stem = exr.file_stem().unwrap_or_default().to_string_lossy();
    exr.with_file_name(format!("{stem}-rays.png"))
}

/// The heatmap of cut size per pixel beside the shadow-ray heatmap `heatmap`:
/// `<its name>-cut.png`.
pub fn cut_heatmap_beside(heatmap: &Path) -> PathBuf {
    let stem = heatmap.file_stem().unwrap_or_default().to_string_lossy();
    heatmap.with_file_name(format!("{stem}-cut.png"))
}

/// Write the file `path` with `write`, atomically: `write` fills a temporary file in the same
/// folder, which is flushed, synced and renamed over `path` only if `write` succeeded. On any
/// error the temporary file is removed and `path` is left as it was. A `path` that is a
/// device or a pipe (`--stats /dev/null`) is written in place: a rename would replace it
/// with a plain file (as root, /dev/null itself).
pub fn write_atomic<T>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<T>,
) -> Result<T> {
    if path.file_name().is_none() {
        return Err(Error::Output {
            path: path.to_path_buf(),
            message: "is not a file name".into(),
        });
    }
    if let Ok(meta) = std::fs::metadata(path)
        && !meta.is_file()
        && !meta.is_dir()
    {
        let file = File::options()
            .write(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let mut w = BufWriter::new(file);
        let value = write(&mut w)?;
        w.into_inner()
            .map_err(|e| Error::io(path, e.into_error()))?;
        return Ok(value);
    }
    let (file, tmp) = temporary_beside(path).map_err(|e| Error::io(folder(path), e))?;
    let result = (|| {
        let mut w = BufWriter::new(file);
        let value = write(&mut w)?;
        let file = w
            .into_inner()
            .map_err(|e| Error::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
        Ok(value)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Write `value` as pretty JSON (and a final newline) to `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(|e| Error::Output {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        w.write_all(b"\n").map_err(|e| Error::io(path, e))
    })
}

/// `path` made absolute and without `.`/`..`, its folder resolved through symbolic links when
/// it exists: two paths name the same file when these agree.
fn identity(path: &Path) -> PathBuf {
    let absolute = std::env::current_dir()
        .map(|d| d.join(path))
        .unwrap_or_else(|_| path.to_path_buf());
    let mut clean = PathBuf::new();
    for c in absolute.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                clean.pop();
            }
            c => clean.push(c),
        }
    }
    match (clean.parent().map(std::fs::canonicalize), clean.file_name()) {
        (Some(Ok(dir)), Some(name)) => dir.join(name),
        _ => clean,
    }
}

/// Check a command's outputs, each named by its flag, before any work: an error when two are
/// the same file, when one is an existing directory, or when a folder cannot be created or
/// written to. Creates missing folders.
pub fn prepare(outputs: &[(&str, &Path)]) -> Result<()> {
    let identities: Vec<PathBuf> = outputs.iter().map(|(_, p)| identity(p)).collect();
    for (i, (flag, path)) in outputs.iter().enumerate() {
        if let Some(j) = identities[..i].iter().position(|id| *id == identities[i]) {
            return Err(Error::Param(format!(
                "{} and {flag} are the same file, {}: each output needs its own path",
                outputs[j].0,
                path.display()
            )));
        }
    }
    for (flag, path) in outputs {
        if path.file_name().is_none() || path.is_dir() {
            return Err(Error::Param(format!(
                "{flag} {}: is a directory, not a file",
                path.display()
            )));
        }
        let dir = folder(path);
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        // Writable: create (and remove) a file where the output's temporary file will be.
        let (_, probe) = temporary_beside(path).map_err(|e| Error::io(dir, e))?;
        let _ = std::fs::remove_file(probe);
    }
    Ok(())
}

/// Write a linear RGB EXR: 32-bit float, lossless ZIP, scan lines in increasing order (so the
/// same image always gives the same bytes, however the compression threads finish).
pub fn write_exr(path: &Path, image: &Image) -> Result<()> {
    use exr::prelude::{
        Encoding, Image as ExrImage, Layer, LayerAttributes, SpecificChannels, Vec2, WritableImage,
    };
    let w = image.width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = image.pixels[y * w + x];
        (p.x, p.y, p.z)
    });
    let layer = Layer::new(
        (w, image.height as usize),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        channels,
    );
    write_atomic(path, |w| {
        ExrImage::from_layer(layer)
            .write()
            .to_buffered(w)
            .map_err(|e| Error::Output {
                path: path.to_path_buf(),
                message: e.to_string(),
            })
    })
}

/// Read a linear RGB EXR written by [`write_exr`] (or any RGB EXR).
pub fn read_exr(path: &Path) -> Result<Image> {
    let image = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |resolution, _| Image::new(resolution.width() as u32, resolution.height() as u32),
        |img: &mut Image, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let w = img.width as usize;
            img.pixels[pos.y() * w + pos.x()] = glam::Vec3::new(r, g, b);
        },
    )
    .map_err(|e| Error::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(image.layer_data.channel_data.pixels)
}

/// The sRGB transfer function of a linear value in [0, 1].
fn srgb(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// 8-bit sRGB pixels of `image` scaled by 2^`exposure`, clamped.
pub fn tonemap(image: &Image, exposure: f32) -> Vec<u8> {
    let scale = exposure.exp2();
    image
        .pixels
        .iter()
        .flat_map(|p| {
            let c = (*p * scale).clamp(glam::Vec3::ZERO, glam::Vec3::ONE);
            [c.x, c.y, c.z].map(|v| (srgb(v) * 255.0 + 0.5) as u8)
        })
        .collect()
}

/// Write a tonemapped sRGB PNG.
pub fn write_png(path: &Path, image: &Image, exposure: f32) -> Result<()> {
    write_png_rgb8(path, image.width, image.height, &tonemap(image, exposure))
}

/// Write 8-bit RGB pixels as PNG.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_atomic(path, |w| {
        let mut encoder = png::Encoder::new(w, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let out_err = |e: png::EncodingError| Error::Output {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut writer = encoder.write_header().map_err(out_err)?;
        writer.write_image_data(rgb).map_err(out_err)?;
        writer.finish().map_err(out_err)
    })
}

/// A heatmap PNG of per-pixel counts (black → blue → green → yellow → red), scaled to `max`
/// (or to the largest count when `max` is `None`).
pub fn write_heatmap(
    path: &Path,
    width: u32,
    height: u32,
    counts: &[u64],
    max: Option<u64>,
) -> Result<()> {
    let top = max
        .unwrap_or_else(|| counts.iter().copied().max().unwrap_or(1))
        .max(1) as f32;
    let stops = [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
    ];
    let rgb: Vec<u8> = counts
        .iter()
        .flat_map(|&c| {
            let t = (c as f32 / top).clamp(0.0, 1.0) * (stops.len() - 1) as f32;
            let i = (t as usize).min(stops.len() - 2);
            let f = t - i as f32;
            let (a, b) = (stops[i], stops[i + 1]);
            [0, 1, 2].map(|k| ((a[k] + (b[k] - a[k]) * f) * 255.0 + 0.5) as u8)
        })
        .collect();
    write_png_rgb8(path, width, height, &rgb)
}

/// RGB pixels colouring each pixel by its group (a pseudo-random pastel per group), groups in
/// `flagged` in red, pixels of no group (`u32::MAX`) black.
pub fn group_colours(labels: &[u32], flagged: &[u32]) -> Vec<u8> {
    labels
        .iter()
        .flat_map(|&l| {
            if l == u32::MAX {
                return [0, 0, 0];
            }
            if flagged.contains(&l) {
                return [230, 20, 20];
            }
            let h = (l as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            [
                (h >> 16) as u8 / 2 + 100,
                (h >> 32) as u8 / 2 + 100,
                (h >> 48) as u8 / 2 + 100,
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn exr_round_trip_is_exact() {
        let mut img = Image::new(3, 2);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = Vec3::new(i as f32 * 0.25, 1e-6 * i as f32, 1000.0 + i as f32);
        }
        let dir = crate::test_dir::TempDir::new("rt");
        let path = dir.join("rt.exr");
        write_exr(&path, &img).unwrap();
        let back = read_exr(&path).unwrap();
        assert_eq!(back, img);
        // Byte for byte the same file when written again.
        let bytes = std::fs::read(&path).unwrap();
        write_exr(&path, &img).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
    }

    #[test]
    fn tonemap_endpoints() {
        let mut img = Image::new(2, 1);
        img.pixels = vec![Vec3::ZERO, Vec3::new(0.5, 1.0, 4.0)];
        let t = tonemap(&img, 0.0);
        assert_eq!(&t[..3], &[0, 0, 0]);
        assert_eq!(t[3], 188); // sRGB(0.5) = 0.7354
        assert_eq!(t[4], 255);
        assert_eq!(t[5], 255);
    }
}
