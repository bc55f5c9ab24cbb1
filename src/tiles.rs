//! A frame as a fixed grid of tiles, so one process and a farm of tile jobs give the same
//! pixels.
//!
//! The frame is cut into square tiles of `tile_size` pixels (the last column and row
//! smaller), numbered row by row. Every grid tile is rendered as its own problem: its gather
//! points alone go to the method, whose random streams are keyed by [`tile_seed`] (the frame's
//! seed and the tile's index), and whose frame-wide budgets (MRCS's rows, LightSlice's slices)
//! are shared among the tiles by area ([`settings_for`]). The VPLs and the light tree depend on
//! the seed only. So a tile's pixels are the same whichever process renders it, and
//! `render --tile I/N` (the tiles `t` with `t mod N = I`) followed by `merge` gives the frame of
//! a single-process render bit for bit.
//!
//! A part (the output of `--tile`) is an EXR with one layer per grid tile, each at its place in
//! the frame (its data window), holding RGB, the shadow rays per pixel and, for cut methods, the
//! cut size per pixel; and a stats JSON whose `part` record ([`PartInfo`]) names the scene
//! file's hash, every setting that changes pixels, the grid, the share, the tiles and the
//! EXR's hash. [`merge`] checks the parts against each other and assembles the frame.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::accel::Backend;
use crate::config::{Range, RenderSettings};
use crate::error::{Error, Result};
use crate::film::Image;
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// The default side of a grid tile, in pixels: a 256×256 frame is one tile, 1280×720 is 5×3.
pub const DEFAULT_TILE_SIZE: u32 = 256;

/// The allowed tile sides.
pub const TILE_SIZES: Range = Range::closed(16.0, 16384.0);

/// A rectangle of pixels of the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Rect {
    /// Pixels in it.
    pub fn area(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    /// Its pixels' indices `y · frame_width + x`, row by row.
    pub fn pixels(&self, frame_width: u32) -> impl Iterator<Item = u32> + '_ {
        (self.y..self.y + self.height)
            .flat_map(move |y| (self.x..self.x + self.width).map(move |x| y * frame_width + x))
    }
}

/// The grid of tiles of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grid {
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Side of a tile.
    pub tile_size: u32,
}

impl Grid {
    /// The grid of `scene`'s frame with tiles of `tile_size` (at least 1) pixels.
    pub fn new(width: u32, height: u32, tile_size: u32) -> Self {
        Self {
            width,
            height,
            tile_size: tile_size.max(1),
        }
    }

    /// The grid of `scene`'s frame with the tile size of `settings`.
    pub fn of(scene: &Scene, settings: &RenderSettings) -> Self {
        Self::new(scene.camera.width, scene.camera.height, settings.tile_size)
    }

    /// Tiles per row.
    pub fn columns(&self) -> u32 {
        self.width.div_ceil(self.tile_size)
    }

    /// Tiles per column.
    pub fn rows(&self) -> u32 {
        self.height.div_ceil(self.tile_size)
    }

    /// Tiles in all.
    pub fn count(&self) -> usize {
        self.columns() as usize * self.rows() as usize
    }

    /// Every tile, in order.
    pub fn all(&self) -> Vec<usize> {
        (0..self.count()).collect()
    }

    /// The pixels of tile `index` (< [`Grid::count`]).
    pub fn rect(&self, index: usize) -> Rect {
        let columns = self.columns() as usize;
        let (cx, cy) = ((index % columns) as u32, (index / columns) as u32);
        let (x, y) = (cx * self.tile_size, cy * self.tile_size);
        Rect {
            x,
            y,
            width: self.tile_size.min(self.width - x),
            height: self.tile_size.min(self.height - y),
        }
    }

    /// The tiles of `share`: those whose index is `share.index` modulo `share.count`
    /// (interleaved, so that every share gets some of the busy and some of the empty tiles).
    pub fn share(&self, share: Share) -> Result<Vec<usize>> {
        if share.count as usize > self.count() {
            return Err(Error::Param(format!(
                "--tile {share}: the {}x{} frame has {} tile(s) of {} px ({}x{}), so N may be at \
                 most {}; use fewer shares or a smaller --tile-size",
                self.width,
                self.height,
                self.count(),
                self.tile_size,
                self.columns(),
                self.rows(),
                self.count()
            )));
        }
        Ok((share.index as usize..self.count())
            .step_by(share.count as usize)
            .collect())
    }
}

/// The `index`-th of `count` shares of a frame's tiles (`--tile I/N`, `0 ≤ I < N`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Share {
    /// I, from 0.
    pub index: u32,
    /// N.
    pub count: u32,
}

impl std::fmt::Display for Share {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Share {
    type Err = String;

    /// Parse `I/N` with `0 ≤ I < N`.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("expected I/N (share I of N, 0 ≤ I < N), got '{s}'"))?;
        let number = |t: &str, what: &str| {
            t.trim()
                .parse::<u32>()
                .map_err(|_| format!("{what} of '{s}' must be a whole number ≥ 0, got '{t}'"))
        };
        let (index, count) = (number(i, "I")?, number(n, "N")?);
        if count == 0 {
            return Err(format!(
                "'{s}': N, the number of shares, must be at least 1"
            ));
        }
        if index >= count {
            return Err(format!(
                "'{s}': I must be below N (the shares are numbered 0 to {})",
                count - 1
            ));
        }
        Ok(Self { index, count })
    }
}

/// The seed of tile `index`'s random streams in a frame of `seed`.
pub fn tile_seed(seed: u64, index: usize) -> u64 {
    let mut rng = Rng::new(seed, Domain::Tile, index as u64);
    (rng.next_u32() as u64) << 32 | rng.next_u32() as u64
}

/// The settings tile `rect` of `grid` renders with: a frame-wide budget (MRCS's traced rows,
/// LightSlice's slices) shared by area, at least 1; every other parameter as it is.
pub fn settings_for(settings: &RenderSettings, grid: &Grid, rect: Rect) -> RenderSettings {
    let frame = grid.width as u64 * grid.height as u64;
    let share = |n: usize| ((n as u64 * rect.area()).div_ceil(frame.max(1)) as usize).max(1);
    let mut s = settings.clone();
    s.mrcs.rows = share(settings.mrcs.rows);
    s.lightslice.slices = share(settings.lightslice.slices);
    s
}

/// Hex SHA-256 of a file's bytes.
pub fn sha256_of(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let digest = Sha256::digest(&bytes);
    Ok(digest.iter().map(|b| format!("{b:02x}")).collect())
}

/// Hex SHA-256 of a scene: its file's bytes, then those of each `[[mesh]]` file it names (in
/// order, resolved beside the scene file as the loader does), so that a part of a scene whose
/// meshes changed is told apart too.
pub fn scene_sha256(path: &Path) -> Result<String> {
    let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut hash = Sha256::new();
    hash.update((text.len() as u64).to_le_bytes());
    hash.update(&text);
    let dir = path.parent().unwrap_or(Path::new("."));
    let meshes = std::str::from_utf8(&text)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("mesh").and_then(|m| m.as_array()).cloned())
        .unwrap_or_default();
    for file in meshes.iter().filter_map(|m| m.get("file")?.as_str()) {
        let mesh = dir.join(file);
        let bytes = std::fs::read(&mesh).map_err(|e| Error::io(&mesh, e))?;
        hash.update((bytes.len() as u64).to_le_bytes());
        hash.update(&bytes);
    }
    Ok(hash.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// What a part's stats JSON records so that [`merge`] can check the parts belong together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartInfo {
    /// The scene file, as given.
    pub scene: String,
    /// SHA-256 of the scene file and its meshes ([`scene_sha256`]).
    pub scene_sha256: String,
    /// Every setting that changes pixels (method, its parameters, spp, seed, resolution,
    /// VPLs, depth, d_min, the emitted light's samples, tile size, back end).
    pub settings: serde_json::Value,
    /// The grid.
    pub grid: Grid,
    /// Which share this is.
    pub share: Share,
    /// Its tiles: index and rectangle.
    pub tiles: Vec<(usize, Rect)>,
    /// SHA-256 of the part's EXR, so that a JSON is never taken for another run's EXR.
    pub exr_sha256: String,
}

/// The settings of a render that change its pixels, as JSON (compared between parts).
pub fn pixel_settings(
    scene: &Scene,
    settings: &RenderSettings,
    backend: Backend,
) -> serde_json::Value {
    serde_json::json!({
        "method": settings.method.name(),
        "spp": settings.spp,
        "seed": scene.seed,
        "resolution": [scene.camera.width, scene.camera.height],
        "vpls": scene.vpl.count,
        "max_depth": scene.vpl.max_depth,
        "clamp_distance": scene.vpl.clamp_distance,
        "emission_spp": scene.camera.emission_spp,
        "tile_size": settings.tile_size,
        "backend": backend.name(),
        "cuts": settings.cuts,
        "recovery": settings.recovery,
        "lightslice": settings.lightslice,
        "mrcs": settings.mrcs,
    })
}

/// The per-pixel buffers of a frame or of a share of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Pixels {
    /// Linear RGB.
    pub image: Image,
    /// Shadow rays per pixel.
    pub shadow_rays: Vec<u64>,
    /// Cut size per pixel, for cut methods.
    pub cut_size: Option<Vec<u64>>,
}

/// The name of tile `index`'s layer in a part's EXR.
fn layer_name(index: usize) -> String {
    format!("tile-{index}")
}

/// Write the tiles `tiles` of `pixels` (frame-sized buffers) as a part EXR: one layer per tile
/// at its place in the frame, channels R, G, B (f32), rays.lo and rays.hi (u32 halves of the
/// shadow-ray count) and, for cut methods, cut.lo and cut.hi. Atomic, like every output.
pub fn write_part_exr(path: &Path, pixels: &Pixels, grid: &Grid, tiles: &[usize]) -> Result<()> {
    use exr::prelude::{
        AnyChannel, AnyChannels, Encoding, FlatSamples, Image as ExrImage, ImageAttributes,
        IntegerBounds, Layer, LayerAttributes, SmallVec, Vec2, WritableImage,
    };
    let w = grid.width;
    let layers: Vec<_> = tiles
        .iter()
        .map(|&t| {
            let rect = grid.rect(t);
            let idx: Vec<usize> = rect.pixels(w).map(|p| p as usize).collect();
            let f = |k: usize| {
                FlatSamples::F32(idx.iter().map(|&i| pixels.image.pixels[i][k]).collect())
            };
            let halves = |v: &[u64], hi: bool| {
                FlatSamples::U32(
                    idx.iter()
                        .map(|&i| if hi { (v[i] >> 32) as u32 } else { v[i] as u32 })
                        .collect(),
                )
            };
            let mut channels = vec![
                AnyChannel::new("R", f(0)),
                AnyChannel::new("G", f(1)),
                AnyChannel::new("B", f(2)),
                AnyChannel::new("rays.lo", halves(&pixels.shadow_rays, false)),
                AnyChannel::new("rays.hi", halves(&pixels.shadow_rays, true)),
            ];
            if let Some(cut) = &pixels.cut_size {
                channels.push(AnyChannel::new("cut.lo", halves(cut, false)));
                channels.push(AnyChannel::new("cut.hi", halves(cut, true)));
            }
            Layer::new(
                (rect.width as usize, rect.height as usize),
                LayerAttributes::named(layer_name(t).as_str())
                    .with_position(Vec2(rect.x as i32, rect.y as i32)),
                Encoding::SMALL_LOSSLESS,
                AnyChannels::sort(SmallVec::from_vec(channels)),
            )
        })
        .collect();
    let frame = IntegerBounds::from_dimensions((w as usize, grid.height as usize));
    let image = ExrImage::from_layers(ImageAttributes::new(frame), layers);
    crate::output::write_atomic(path, |out| {
        image.write().to_buffered(out).map_err(|e| Error::Output {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    })
}

/// Read a part EXR's tiles into `into` (frame-sized buffers); returns the tiles' indices and
/// rectangles, as the layers say.
fn read_part_exr(path: &Path, grid: &Grid, into: &mut Pixels) -> Result<Vec<(usize, Rect)>> {
    use exr::prelude::{FlatSamples, ReadChannels, ReadLayers, read};
    let bad = |message: String| Error::Output {
        path: path.to_path_buf(),
        message,
    };
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .map_err(|e| bad(e.to_string()))?;
    let mut tiles = Vec::new();
    for layer in &image.layer_data {
        let name = layer
            .attributes
            .layer_name
            .as_ref()
            .map(|n| n.to_string())
            .unwrap_or_default();
        let index: usize = name
            .strip_prefix("tile-")
            .and_then(|i| i.parse().ok())
            .filter(|&i| i < grid.count())
            .ok_or_else(|| bad(format!("layer '{name}' is not a tile of the grid")))?;
        let rect = grid.rect(index);
        let pos = layer.attributes.layer_position;
        if (pos.0 as i64, pos.1 as i64, layer.size.0, layer.size.1)
            != (
                rect.x as i64,
                rect.y as i64,
                rect.width as usize,
                rect.height as usize,
            )
        {
            return Err(bad(format!(
                "layer {name} covers {}x{} at ({}, {}), but tile {index} of the grid is {}x{} at \
                 ({}, {})",
                layer.size.0, layer.size.1, pos.0, pos.1, rect.width, rect.height, rect.x, rect.y
            )));
        }
        let channel = |c: &str| {
            layer
                .channel_data
                .list
                .iter()
                .find(|ch| ch.name.to_string() == c)
                .map(|ch| &ch.sample_data)
        };
        let f32s = |c: &str| match channel(c) {
            Some(FlatSamples::F32(v)) if v.len() as u64 == rect.area() => Ok(v),
            _ => Err(bad(format!(
                "layer {name} has no f32 channel {c} of its size"
            ))),
        };
        let u64s = |c: &str| -> Result<Option<Vec<u64>>> {
            match (channel(&format!("{c}.lo")), channel(&format!("{c}.hi"))) {
                (Some(FlatSamples::U32(lo)), Some(FlatSamples::U32(hi)))
                    if lo.len() as u64 == rect.area() && hi.len() == lo.len() =>
                {
                    Ok(Some(
                        lo.iter()
                            .zip(hi)
                            .map(|(&l, &h)| (h as u64) << 32 | l as u64)
                            .collect(),
                    ))
                }
                (None, None) => Ok(None),
                _ => Err(bad(format!("layer {name}: bad u32 channels {c}.lo/{c}.hi"))),
            }
        };
        let (r, g, b) = (f32s("R")?, f32s("G")?, f32s("B")?);
        let rays = u64s("rays")?.ok_or_else(|| bad(format!("layer {name} has no rays")))?;
        let cut = u64s("cut")?;
        for (k, p) in rect.pixels(grid.width).enumerate() {
            let p = p as usize;
            into.image.pixels[p] = glam::Vec3::new(r[k], g[k], b[k]);
            into.shadow_rays[p] = rays[k];
        }
        if let Some(cut) = cut {
            let frame = into
                .cut_size
                .get_or_insert_with(|| vec![0; into.shadow_rays.len()]);
            for (k, p) in rect.pixels(grid.width).enumerate() {
                frame[p as usize] = cut[k];
            }
        }
        tiles.push((index, rect));
    }
    Ok(tiles)
}

/// A part read back: its stats JSON, its metadata and where they came from.
struct Part {
    exr: PathBuf,
    stats: serde_json::Value,
    info: PartInfo,
}

/// Read the stats JSON beside the part EXR `exr` and check it describes that EXR.
fn read_part(exr: &Path) -> Result<Part> {
    let json = crate::output::stats_beside(exr);
    let bad = |message: String| Error::Param(format!("part {}: {message}", exr.display()));
    if !exr.is_file() {
        return Err(bad("no such file".into()));
    }
    let text = std::fs::read_to_string(&json).map_err(|e| {
        bad(format!(
            "cannot read its stats JSON {} ({e}); a task that was killed before it finished \
             leaves no JSON: render that share again",
            json.display()
        ))
    })?;
    let stats: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("{}: {e}", json.display())))?;
    let info: PartInfo = stats
        .get("part")
        .cloned()
        .ok_or_else(|| {
            bad(format!(
                "{} has no 'part' record: it is not the output of render --tile I/N",
                json.display()
            ))
        })
        .and_then(|v| {
            serde_json::from_value(v).map_err(|e| bad(format!("{}: part: {e}", json.display())))
        })?;
    let g = info.grid;
    let sizes = crate::scene::IMAGE_SIZES;
    if !(sizes.contains(g.width as f64)
        && sizes.contains(g.height as f64)
        && TILE_SIZES.contains(g.tile_size as f64))
    {
        return Err(bad(format!(
            "{}: the grid {}x{} in tiles of {} is not one render makes (sides in {sizes}, tiles \
             in {TILE_SIZES})",
            json.display(),
            g.width,
            g.height,
            g.tile_size
        )));
    }
    let sha = sha256_of(exr)?;
    if sha != info.exr_sha256 {
        return Err(bad(format!(
            "the EXR's hash {sha} is not the one its stats JSON {} records ({}): the two come \
             from different runs; render that share again",
            json.display(),
            info.exr_sha256
        )));
    }
    Ok(Part {
        exr: exr.to_path_buf(),
        stats,
        info,
    })
}

/// The first key under which `a` and `b` differ, with both values (`None` when equal).
fn first_difference(
    prefix: &str,
    a: &serde_json::Value,
    b: &serde_json::Value,
) -> Option<(String, String, String)> {
    match (a, b) {
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let null = serde_json::Value::Null;
                first_difference(
                    &format!("{prefix}.{k}"),
                    x.get(k).unwrap_or(&null),
                    y.get(k).unwrap_or(&null),
                )
            })
        }
        _ if a == b => None,
        _ => Some((prefix.to_string(), a.to_string(), b.to_string())),
    }
}

/// The merged frame: pixels, the stats JSON of the whole frame, the grid.
pub struct Merged {
    /// The frame's pixels.
    pub pixels: Pixels,
    /// The frame's stats: times, rays and gather points summed over the parts, per-pixel
    /// summaries recomputed, the tiles' own figures kept in `tiles`, each part's record in
    /// `parts`.
    pub stats: serde_json::Value,
}

/// Check that the parts `exrs` belong together (same scene file, same settings, same grid) and
/// cover every tile of the frame exactly once, and assemble the frame.
pub fn merge(exrs: &[PathBuf]) -> Result<Merged> {
    let Some(first) = exrs.first() else {
        return Err(Error::Param("merge needs at least one part".into()));
    };
    let parts: Vec<Part> = exrs.iter().map(|p| read_part(p)).collect::<Result<_>>()?;
    let a = &parts[0].info;
    for p in &parts[1..] {
        let b = &p.info;
        let name = |q: &Path| q.display().to_string();
        if b.scene_sha256 != a.scene_sha256 {
            return Err(Error::Param(format!(
                "part {} is of another scene than part {}: the scene {} (file and meshes) has SHA-256 {}, {} has {}",
                name(&p.exr),
                name(first),
                b.scene,
                b.scene_sha256,
                a.scene,
                a.scene_sha256
            )));
        }
        if let Some((key, x, y)) = first_difference("settings", &a.settings, &b.settings) {
            return Err(Error::Param(format!(
                "part {} was rendered with other settings than part {}: {key} is {y} there and \
                 {x} here",
                name(&p.exr),
                name(first)
            )));
        }
        if b.grid != a.grid {
            return Err(Error::Param(format!(
                "part {} has another grid than part {}: {:?} vs {:?}",
                name(&p.exr),
                name(first),
                b.grid,
                a.grid
            )));
        }
    }
    let grid = a.grid;
    // Exactly once: no tile twice, none missing.
    let mut owner: BTreeMap<usize, &Path> = BTreeMap::new();
    for p in &parts {
        for &(t, _) in &p.info.tiles {
            if let Some(other) = owner.insert(t, &p.exr) {
                return Err(Error::Param(format!(
                    "tile {t} is in two parts, {} and {} (share {} is given twice?)",
                    other.display(),
                    p.exr.display(),
                    p.info.share
                )));
            }
        }
    }
    let missing: Vec<usize> = (0..grid.count())
        .filter(|t| !owner.contains_key(t))
        .collect();
    if !missing.is_empty() {
        let counts: std::collections::BTreeSet<u32> =
            parts.iter().map(|p| p.info.share.count).collect();
        let shares = match counts.iter().collect::<Vec<_>>()[..] {
            [&n] => {
                let have: std::collections::BTreeSet<u32> =
                    parts.iter().map(|p| p.info.share.index).collect();
                let lacking: Vec<String> = (0..n)
                    .filter(|i| !have.contains(i))
                    .map(|i| format!("{i}/{n}"))
                    .collect();
                format!(" (missing share(s) {})", lacking.join(", "))
            }
            _ => String::new(),
        };
        let list: Vec<String> = missing.iter().map(|t| t.to_string()).collect();
        return Err(Error::Param(format!(
            "the parts do not cover the frame: tile(s) {} of the {}x{} grid are in no part{shares}",
            list.join(", "),
            grid.columns(),
            grid.rows()
        )));
    }
    let n = grid.width as usize * grid.height as usize;
    let mut pixels = Pixels {
        image: Image::new(grid.width, grid.height),
        shadow_rays: vec![0; n],
        cut_size: None,
    };
    for p in &parts {
        let mut layers = read_part_exr(&p.exr, &grid, &mut pixels)?;
        let mut listed = p.info.tiles.clone();
        layers.sort_by_key(|t| t.0);
        listed.sort_by_key(|t| t.0);
        if layers != listed {
            return Err(Error::Param(format!(
                "part {}: its EXR's layers are not the tiles its stats JSON lists",
                p.exr.display()
            )));
        }
    }
    let stats = merged_stats(&parts, &pixels);
    Ok(Merged { pixels, stats })
}

/// The [`crate::stats::Summary`] of per-pixel counts, as JSON.
fn summary(v: &[u64]) -> serde_json::Value {
    let values: Vec<f64> = v.iter().map(|&c| c as f64).collect();
    serde_json::to_value(crate::stats::Summary::of(&values)).unwrap_or_default()
}

/// The stats of the frame from those of its parts.
fn merged_stats(parts: &[Part], pixels: &Pixels) -> serde_json::Value {
    use serde_json::{Value, json};
    let sum = |path: &[&str]| -> Value {
        let get = |v: &Value| path.iter().try_fold(v, |v, k| v.get(k)).cloned();
        let all: Vec<Value> = parts.iter().filter_map(|p| get(&p.stats)).collect();
        if all.iter().all(|v| v.is_u64()) {
            json!(all.iter().filter_map(Value::as_u64).sum::<u64>())
        } else {
            json!(all.iter().filter_map(Value::as_f64).sum::<f64>())
        }
    };
    let mut out = parts[0].stats.clone();
    out.as_object_mut().map(|o| o.remove("part"));
    let o = &mut out;
    for k in [
        "load",
        "accel_build",
        "gather_points",
        "vpls",
        "light_tree",
        "method",
    ] {
        o["stages"][k] = sum(&["stages", k]);
    }
    for k in ["primary", "vpl_path", "shadow", "matrix"] {
        o["rays"][k] = sum(&["rays", k]);
    }
    for k in ["total_seconds", "gather_points", "nonfinite_pixels"] {
        o[k] = sum(&[k]);
    }
    o["shadow_rays_per_pixel"] = summary(&pixels.shadow_rays);
    o["cut_size_per_pixel"] = pixels
        .cut_size
        .as_deref()
        .map(summary)
        .unwrap_or(Value::Null);
    let peak = parts
        .iter()
        .filter_map(|p| p.stats.get("peak_memory_bytes").and_then(Value::as_u64))
        .max();
    o["peak_memory_bytes"] = json!(peak);
    let mut tiles: Vec<Value> = parts
        .iter()
        .flat_map(|p| {
            p.stats
                .get("tiles")
                .and_then(Value::as_array)
                .cloned()
                .unwrap_or_default()
        })
        .collect();
    tiles.sort_by_key(|t| t.get("index").and_then(Value::as_u64));
    o["tiles"] = Value::Array(tiles);
    let mut warnings: Vec<Value> = Vec::new();
    for w in parts.iter().flat_map(|p| {
        p.stats
            .get("warnings")
            .and_then(Value::as_array)
            .cloned()
            .unwrap_or_default()
    }) {
        if !warnings.contains(&w) {
            warnings.push(w);
        }
    }
    o["warnings"] = Value::Array(warnings);
    // The method's report is per tile (in `tiles`); a frame-wide one would need every method's
    // report read back, so the merged frame says where to look instead.
    o["diagnostics"] = json!("per tile: see tiles[].diagnostics");
    o["parts"] = Value::Array(
        parts
            .iter()
            .map(|p| {
                json!({
                    "exr": p.exr.display().to_string(),
                    "share": p.info.share.to_string(),
                    "tiles": p.info.tiles.iter().map(|t| t.0).collect::<Vec<_>>(),
                    "total_seconds": p.stats.get("total_seconds"),
                    "stages": p.stats.get("stages"),
                })
            })
            .collect(),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_covers_the_frame_once() {
        let g = Grid::new(1280, 720, 256);
        assert_eq!((g.columns(), g.rows(), g.count()), (5, 3, 15));
        let mut seen = vec![0u8; 1280 * 720];
        for t in g.all() {
            for p in g.rect(t).pixels(1280) {
                seen[p as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        assert_eq!(
            g.rect(14),
            Rect {
                x: 1024,
                y: 512,
                width: 256,
                height: 208
            }
        );
        let shares: Vec<Vec<usize>> = (0..4)
            .map(|i| g.share(Share { index: i, count: 4 }).unwrap())
            .collect();
        assert_eq!(shares[1], vec![1, 5, 9, 13]);
        assert_eq!(shares.iter().map(Vec::len).sum::<usize>(), 15);
        assert!(
            g.share(Share {
                index: 0,
                count: 16
            })
            .is_err()
        );
    }

    #[test]
    fn shares_parse_with_clear_errors() {
        assert_eq!("2/4".parse::<Share>(), Ok(Share { index: 2, count: 4 }));
        for (bad, says) in [
            ("5/4", "below N"),
            ("4/4", "below N"),
            ("0/0", "at least 1"),
            ("1", "expected I/N"),
            ("-1/4", "whole number"),
            ("a/b", "whole number"),
        ] {
            let e = bad.parse::<Share>().unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn budgets_are_shared_by_area() {
        let s = RenderSettings::default();
        let g = Grid::new(512, 256, 256);
        let t = settings_for(&s, &g, g.rect(0));
        assert_eq!(t.mrcs.rows, s.mrcs.rows.div_ceil(2));
        assert_eq!(t.lightslice.slices, s.lightslice.slices.div_ceil(2));
        assert_eq!(t.recovery, s.recovery);
        assert_ne!(tile_seed(1, 0), tile_seed(1, 1));
        assert_ne!(tile_seed(1, 0), tile_seed(2, 0));
    }
}
