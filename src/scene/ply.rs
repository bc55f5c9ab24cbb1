//! PLY meshes (ASCII and binary, optionally gzip-compressed), for scanned models such as the
//! Stanford dragon.
//!
//! Reads the `vertex` element's `x y z` and the `face` element's index list (`vertex_indices`
//! or `vertex_index`); polygons are split into triangle fans; every other element and property
//! is skipped. PLY carries no materials: the scene file gives one.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use glam::Vec3;

use super::input;
use crate::error::{Error, Result};

/// Positions and triangles of a PLY file.
#[derive(Debug, Default)]
pub struct PlyMesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Triangles (polygons fanned).
    pub triangles: Vec<[u32; 3]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    /// The largest list length a count of this type can give.
    fn max_count(self) -> usize {
        match self {
            Scalar::I8 => i8::MAX as usize,
            Scalar::U8 => u8::MAX as usize,
            Scalar::I16 => i16::MAX as usize,
            Scalar::U16 => u16::MAX as usize,
            _ => usize::MAX,
        }
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
    /// The header line that declares it.
    line: usize,
}

/// Longest list (polygon) we read: a face with more vertices than this is malformed.
const MAX_LIST: usize = 1 << 16;

/// Longest header we read (real headers are a few hundred bytes).
const MAX_HEADER: u64 = 1 << 20;

/// Most bytes one ASCII value may take, separators included (`-1.2345678901234567e-308` is
/// 24): a line longer than its values allow is refused instead of buffered.
const MAX_ASCII_VALUE: usize = 64;

/// Longest ASCII line we buffer, whatever its values allow (16 MiB).
const MAX_ASCII_LINE: usize = 1 << 24;

/// Bytes the mesh needs per declared vertex and face while the scene is assembled (12 per
/// position, 12 + 4 per triangle and material index, held up to three times: the reader's
/// mesh, the loader's cache and the scene).
const MESH_BYTES_PER_VERTEX: u64 = 3 * 12;
const MESH_BYTES_PER_FACE: u64 = 3 * 16;

/// Read a `.ply` or `.ply.gz` file whose mesh must fit in `max_memory` bytes.
///
/// The body is parsed as it streams in (from the file or the gzip decoder), item by item as
/// the header declares them, and reading stops after the last declared item: the
/// decompressed size is bounded by what the header may declare (at most [`MAX_LIST`] values
/// per list, [`MAX_ASCII_VALUE`] bytes per ASCII value), never held in memory whole, and a
/// gzip bomb behind a small header is never inflated. A header that declares a mesh larger
/// than `max_memory` is refused before any of its body is read, and polygons that fan into
/// more triangles than the limit allows are refused as they are read.
pub fn read(path: &Path, max_memory: u64) -> Result<PlyMesh> {
    let (file, len) = input::open(path, max_memory)?;
    let mut reader = BufReader::new(file);
    let magic = reader.fill_buf().map_err(|e| Error::io(path, e))?;
    if magic.starts_with(&[0x1f, 0x8b]) {
        let gz = BufReader::new(flate2::bufread::GzDecoder::new(reader));
        parse(path, gz, None, max_memory)
    } else {
        parse(path, reader, Some(len), max_memory)
    }
}

/// Parse a PLY stream; `len` is its length when known (an uncompressed file), so that counts
/// the body cannot hold are refused before reading it.
fn parse<R: BufRead>(path: &Path, mut r: R, len: Option<u64>, max_memory: u64) -> Result<PlyMesh> {
    let header = parse_header(path, &mut r)?;
    let Header {
        format,
        elements,
        lines: header_lines,
        bytes: header_bytes,
    } = header;
    let vertex = elements.iter().position(|e| e.name == "vertex");
    let face = elements.iter().position(|e| e.name == "face");
    let (Some(vertex), Some(face)) = (vertex, face) else {
        return Err(Error::scene(
            path,
            None,
            "PLY needs a 'vertex' and a 'face' element",
        ));
    };
    let xyz = ["x", "y", "z"].map(|axis| {
        elements[vertex]
            .properties
            .iter()
            .position(|p| matches!(p, Property::Scalar(n, _) if n == axis))
    });
    let [Some(px), Some(py), Some(pz)] = xyz else {
        return Err(Error::scene(
            path,
            None,
            "PLY vertex element lacks x, y or z",
        ));
    };
    let list = elements[face].properties.iter().position(
        |p| matches!(p, Property::List(n, _, _) if n == "vertex_indices" || n == "vertex_index"),
    );
    let Some(list) = list else {
        return Err(Error::scene(
            path,
            None,
            "PLY face element lacks a vertex_indices list",
        ));
    };
    let (vertex_count, face_count) = (elements[vertex].count, elements[face].count);
    // The header's counts must fit the body before anything is allocated for them: every
    // binary item takes at least its scalars and list counts, every ASCII value at least a
    // character and a separator.
    let min_bytes = |e: &Element| -> u64 {
        let record: u64 = e
            .properties
            .iter()
            .map(|p| match (format, p) {
                (Format::Ascii, _) => 2,
                (_, Property::Scalar(_, t)) => t.size() as u64,
                (_, Property::List(_, c, _)) => c.size() as u64,
            })
            .sum();
        (e.count as u64).saturating_mul(record)
    };
    let needed = elements
        .iter()
        .map(min_bytes)
        .fold(0u64, u64::saturating_add);
    if let Some(len) = len
        && needed > len.saturating_sub(header_bytes).saturating_add(1)
    {
        return Err(Error::scene(
            path,
            None,
            format!(
                "the header promises {vertex_count} vertices and {face_count} faces, more than the file holds"
            ),
        ));
    }
    if vertex_count > u32::MAX as usize {
        return Err(Error::scene(
            path,
            None,
            format!(
                "the header declares {vertex_count} vertices, more than the 2³² that 32-bit indices can name"
            ),
        ));
    }
    let mesh_bytes = (vertex_count as u64)
        .saturating_mul(MESH_BYTES_PER_VERTEX)
        .saturating_add((face_count as u64).saturating_mul(MESH_BYTES_PER_FACE));
    if mesh_bytes > max_memory {
        return Err(Error::scene(
            path,
            None,
            format!(
                "the header declares {vertex_count} vertices and {face_count} faces, a mesh of at \
                 least {} bytes, more than the memory limit of {max_memory} bytes (raise it with --max-memory)",
                mesh_bytes
            ),
        ));
    }
    let max_triangles = (max_memory.saturating_sub(vertex_count as u64 * MESH_BYTES_PER_VERTEX)
        / MESH_BYTES_PER_FACE)
        .min(usize::MAX as u64) as usize;
    // Reserve for what the body can hold (or a modest start when its length is unknown).
    let room = len.map_or(1 << 20, |l| (l.saturating_sub(header_bytes) / 12) as usize);
    let mut mesh = PlyMesh {
        positions: Vec::with_capacity(vertex_count.min(room)),
        triangles: Vec::with_capacity(face_count.min(room)),
    };
    let mut reader: Box<dyn ValueReader + '_> = match format {
        Format::Ascii => Box::new(AsciiReader {
            path,
            r: &mut r,
            line: String::new(),
            pos: 0,
            line_no: header_lines,
        }),
        Format::BinaryLe | Format::BinaryBe => Box::new(BinaryReader {
            path,
            r: &mut r,
            pos: 0,
            big_endian: format == Format::BinaryBe,
        }),
    };
    let mut polygon = Vec::new();
    for (e, element) in elements.iter().enumerate() {
        // Longest line an ASCII item of this element may have.
        let max_values: usize = element
            .properties
            .iter()
            .map(|p| match p {
                Property::Scalar(..) => 1,
                Property::List(_, c, _) => 1 + c.max_count().min(MAX_LIST),
            })
            .sum();
        for item in 0..element.count {
            reader.start_item(
                max_values
                    .saturating_mul(MAX_ASCII_VALUE)
                    .min(MAX_ASCII_LINE),
            )?;
            let mut p = [0.0f64; 3];
            for (k, prop) in element.properties.iter().enumerate() {
                match prop {
                    Property::Scalar(_, ty) => {
                        let v = reader.value(*ty)?;
                        if e == vertex {
                            if k == px {
                                p[0] = v;
                            } else if k == py {
                                p[1] = v;
                            } else if k == pz {
                                p[2] = v;
                            }
                        }
                    }
                    Property::List(_, count_ty, ty) => {
                        let n = reader.value(*count_ty)?;
                        if !(0.0..=MAX_LIST as f64).contains(&n) || n.fract() != 0.0 {
                            return Err(
                                reader.error(format!("bad list length {n} (at most {MAX_LIST})"))
                            );
                        }
                        polygon.clear();
                        for _ in 0..n as usize {
                            polygon.push(reader.value(*ty)?);
                        }
                        if e == face && k == list {
                            if polygon.len() < 3 {
                                return Err(reader.error(format!(
                                    "face {} has {} vertices; at least 3 are needed",
                                    item + 1,
                                    polygon.len()
                                )));
                            }
                            let mut idx = Vec::with_capacity(polygon.len());
                            for &v in &polygon {
                                if v < 0.0 || v >= vertex_count as f64 || v.fract() != 0.0 {
                                    return Err(reader.error(format!(
                                        "face {} names vertex {v}, but there are {vertex_count} vertices",
                                        item + 1
                                    )));
                                }
                                idx.push(v as u32);
                            }
                            for i in 1..idx.len() - 1 {
                                mesh.triangles.push([idx[0], idx[i], idx[i + 1]]);
                            }
                            // Polygons fan into more triangles than faces: keep to the limit.
                            if mesh.triangles.len() > max_triangles {
                                return Err(reader.error(format!(
                                    "the faces fan into more than {max_triangles} triangles, more than \
                                     the memory limit of {max_memory} bytes allows (raise it with --max-memory)"
                                )));
                            }
                        }
                    }
                }
            }
            if e == vertex {
                let v = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
                if !v.is_finite() {
                    return Err(
                        reader.error(format!("vertex {} has a non-finite coordinate", item + 1))
                    );
                }
                mesh.positions.push(v);
            }
        }
    }
    Ok(mesh)
}

/// A parsed header: format, elements, and how many lines and bytes it took.
struct Header {
    format: Format,
    elements: Vec<Element>,
    lines: usize,
    bytes: u64,
}

fn parse_header<R: BufRead>(path: &Path, r: &mut R) -> Result<Header> {
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_no = 0;
    let mut consumed = 0u64;
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = r
            .by_ref()
            .take(MAX_HEADER - consumed)
            .read_until(b'\n', &mut buf)
            .map_err(|e| read_error(path, e))?;
        consumed += n as u64;
        if buf.last() != Some(&b'\n') {
            let why = if consumed >= MAX_HEADER {
                format!("PLY header is longer than {MAX_HEADER} bytes")
            } else {
                "PLY header has no end_header".to_string()
            };
            return Err(Error::scene(path, Some(line_no + 1), why));
        }
        line_no += 1;
        let line = std::str::from_utf8(&buf[..buf.len() - 1])
            .map_err(|_| Error::scene(path, Some(line_no), "PLY header is not text"))?
            .trim_end_matches('\r')
            .trim();
        let err = |m: String| Err(Error::scene(path, Some(line_no), m));
        let words: Vec<&str> = line.split_whitespace().collect();
        if line_no == 1 {
            if line != "ply" {
                return err("not a PLY file (first line is not 'ply')".into());
            }
            continue;
        }
        // An element that declares items but no properties would be "read" count times
        // without consuming anything: with a count of 2⁶⁴ − 1 that never ends.
        let check_last = |elements: &[Element]| match elements.last() {
            Some(e) if e.properties.is_empty() && e.count > 0 => Err(Error::scene(
                path,
                Some(e.line),
                format!(
                    "element '{}' declares {} items but no properties",
                    e.name, e.count
                ),
            )),
            _ => Ok(()),
        };
        match words.as_slice() {
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::BinaryLe,
                    "binary_big_endian" => Format::BinaryBe,
                    _ => return err(format!("unknown PLY format '{f}'")),
                })
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => {
                check_last(&elements)?;
                let Ok(count) = count.parse() else {
                    return err(format!("element count '{count}' is not a number"));
                };
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                    line: line_no,
                });
            }
            ["property", "list", count_ty, ty, name] => {
                let (Some(c), Some(t)) = (Scalar::parse(count_ty), Scalar::parse(ty)) else {
                    return err(format!("unknown property type in '{line}'"));
                };
                if matches!(c, Scalar::F32 | Scalar::F64) {
                    return err(format!("a list count must be an integer type, in '{line}'"));
                }
                let Some(e) = elements.last_mut() else {
                    return err("property before any element".into());
                };
                e.properties.push(Property::List(name.to_string(), c, t));
            }
            ["property", ty, name] => {
                let Some(t) = Scalar::parse(ty) else {
                    return err(format!("unknown property type '{ty}'"));
                };
                let Some(e) = elements.last_mut() else {
                    return err("property before any element".into());
                };
                e.properties.push(Property::Scalar(name.to_string(), t));
            }
            ["end_header"] => {
                check_last(&elements)?;
                break;
            }
            _ => return err(format!("unrecognised PLY header line '{line}'")),
        }
    }
    let Some(format) = format else {
        return Err(Error::scene(path, None, "PLY header has no format line"));
    };
    Ok(Header {
        format,
        elements,
        lines: line_no,
        bytes: consumed,
    })
}

/// A read error: a corrupt gzip stream is the file's fault, anything else the system's.
fn read_error(path: &Path, e: std::io::Error) -> Error {
    match e.kind() {
        std::io::ErrorKind::InvalidInput | std::io::ErrorKind::InvalidData => {
            Error::scene(path, None, format!("gzip: {e}"))
        }
        _ => Error::io(path, e),
    }
}

trait ValueReader {
    /// Start the next item; an ASCII item is one line of at most `max_line` bytes.
    fn start_item(&mut self, _max_line: usize) -> Result<()> {
        Ok(())
    }
    fn value(&mut self, ty: Scalar) -> Result<f64>;
    fn error(&self, message: String) -> Error;
}

struct AsciiReader<'a, R> {
    path: &'a Path,
    r: &'a mut R,
    line: String,
    pos: usize,
    line_no: usize,
}

impl<R: BufRead> ValueReader for AsciiReader<'_, R> {
    fn start_item(&mut self, max_line: usize) -> Result<()> {
        // Each element item is on its own line in ASCII PLY.
        self.line_no += 1;
        self.pos = 0;
        let mut bytes = std::mem::take(&mut self.line).into_bytes();
        bytes.clear();
        let limit = max_line as u64 + 2;
        let n = self
            .r
            .by_ref()
            .take(limit)
            .read_until(b'\n', &mut bytes)
            .map_err(|e| read_error(self.path, e))?;
        if n as u64 == limit && bytes.last() != Some(&b'\n') {
            return Err(self.error(format!(
                "line is longer than its values allow ({max_line} bytes)"
            )));
        }
        self.line = String::from_utf8(bytes).map_err(|_| self.error("line is not text".into()))?;
        Ok(())
    }

    fn value(&mut self, ty: Scalar) -> Result<f64> {
        let rest = &self.line[self.pos..];
        let start = rest.len() - rest.trim_start().len();
        let word_len = rest[start..]
            .find(|c: char| c.is_ascii_whitespace())
            .unwrap_or(rest.len() - start);
        let w = &rest[start..start + word_len];
        self.pos += start + word_len;
        if w.is_empty() {
            return Err(self.error("line ends early (too few values)".into()));
        }
        let v: f64 = w
            .parse()
            .map_err(|_| self.error(format!("'{w}' is not a number")))?;
        if !matches!(ty, Scalar::F32 | Scalar::F64) && v.fract() != 0.0 {
            return Err(self.error(format!("'{w}' is not an integer")));
        }
        Ok(v)
    }

    fn error(&self, message: String) -> Error {
        Error::scene(self.path, Some(self.line_no), message)
    }
}

struct BinaryReader<'a, R> {
    path: &'a Path,
    r: &'a mut R,
    pos: u64,
    big_endian: bool,
}

impl<R: BufRead> ValueReader for BinaryReader<'_, R> {
    fn value(&mut self, ty: Scalar) -> Result<f64> {
        let n = ty.size();
        let mut a = [0u8; 8];
        if let Err(e) = self.r.read_exact(&mut a[..n]) {
            return Err(if e.kind() == std::io::ErrorKind::UnexpectedEof {
                self.error("file ends early".into())
            } else {
                read_error(self.path, e)
            });
        }
        self.pos += n as u64;
        if self.big_endian {
            a[..n].reverse();
        }
        Ok(match ty {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }

    fn error(&self, message: String) -> Error {
        Error::scene(
            self.path,
            None,
            format!("at byte {} of the body: {message}", self.pos),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_bytes(path: &Path, bytes: &[u8]) -> Result<PlyMesh> {
        parse(path, bytes, Some(bytes.len() as u64), u64::MAX)
    }

    const ASCII: &str = "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty float x\n\
        property float y\nproperty float z\nproperty uchar red\nelement face 1\n\
        property list uchar int vertex_indices\nend_header\n0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n4 0 1 2 3\n";

    #[test]
    fn ascii_quad_is_fanned() {
        let m = parse_bytes(Path::new("q.ply"), ASCII.as_bytes()).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.positions[2], Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_matches_ascii() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n".to_vec();
        for p in [[0.0f32, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]] {
            b.extend(p[0].to_le_bytes());
            b.extend(p[1].to_le_bytes());
            b.extend((p[2] as f64 + 0.5).to_le_bytes());
        }
        b.push(3);
        for i in [0u32, 1, 2] {
            b.extend(i.to_le_bytes());
        }
        let m = parse_bytes(Path::new("b.ply"), &b).unwrap();
        assert_eq!(m.positions[1], Vec3::new(2.0, 0.0, 0.5));
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        // Truncate: clear error, no panic.
        let e = parse_bytes(Path::new("b.ply"), &b[..b.len() - 2])
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends early"), "{e}");
    }

    #[test]
    fn ascii_errors_name_the_line() {
        let bad = ASCII.replace("1 1 0 3", "1 zz 0 3");
        let e = parse_bytes(Path::new("q.ply"), bad.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("q.ply:14") && e.contains("zz"), "{e}");
        let bad = ASCII.replace("4 0 1 2 3", "4 0 1 2 9");
        let e = parse_bytes(Path::new("q.ply"), bad.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("q.ply:16") && e.contains("vertex 9"), "{e}");
        let bad = ASCII.replace("0 1 0 4", "0 nan 0 4");
        let e = parse_bytes(Path::new("q.ply"), bad.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("q.ply:15") && e.contains("non-finite"), "{e}");
        let e = parse_bytes(Path::new("q.ply"), b"plx\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a PLY"), "{e}");
        // Absurd counts are refused before anything is allocated for them.
        for count in ["4000000000", "18446744073709551615"] {
            let bad = ASCII.replace("element vertex 4", &format!("element vertex {count}"));
            let e = parse_bytes(Path::new("q.ply"), bad.as_bytes())
                .unwrap_err()
                .to_string();
            assert!(e.contains("more than the file holds"), "{e}");
        }
        let bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0";
        let e = parse_bytes(Path::new("b.ply"), bin)
            .unwrap_err()
            .to_string();
        assert!(e.contains("more than the file holds"), "{e}");
    }

    #[test]
    fn the_body_is_read_only_as_far_as_the_header_declares() {
        // A stream that never ends (a gzip bomb, in the limit): parsing stops after the
        // declared items, having read them and at most a buffer more.
        struct Endless {
            prefix: Vec<u8>,
            served: usize,
        }
        impl Read for Endless {
            fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
                for b in buf.iter_mut() {
                    *b = self.prefix.get(self.served).copied().unwrap_or(0);
                    self.served += 1;
                }
                Ok(buf.len())
            }
        }
        for text in [ASCII.as_bytes().to_vec(), {
            let mut b = ASCII.replace("ascii", "binary_little_endian").into_bytes();
            b.truncate(b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11);
            b.extend((0..4 * 3).flat_map(|i| (i as f32).to_le_bytes()));
            b.extend([0u8; 4]); // the uchar colours
            b.push(3);
            b.extend([0i32, 1, 2].iter().flat_map(|i| i.to_le_bytes()));
            b
        }] {
            let mut endless = Endless {
                prefix: text.clone(),
                served: 0,
            };
            let reader = std::io::BufReader::with_capacity(4096, &mut endless);
            let m = parse(Path::new("bomb.ply"), reader, None, 1 << 30);
            assert!(m.is_ok(), "{:?}", m.err().map(|e| e.to_string()));
            assert!(endless.served <= text.len() + 4096, "{}", endless.served);
        }
    }
}
