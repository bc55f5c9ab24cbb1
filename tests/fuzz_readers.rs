//! A seeded mutation fuzzer for the scene readers (TOML, OBJ, MTL, PLY, PLY.gz), run as an
//! ordinary test: no panic, no hang, no unbounded allocation on any of a few thousand inputs
//! mutated from the shipped scene files.
//!
//! Each case takes a seed scene (one of `scenes/`, or a small PLY scene in ASCII, binary or
//! gzip), applies one to four mutations to one of its files (bit flips, random bytes, cut,
//! duplicated or swapped spans, a number replaced by an extreme one, a keyword line inserted,
//! for gzip also the compressed bytes) and loads it with `scene::load_limited`.
//!
//! The loads run in a worker process (this test binary again, running [`fuzz_worker`]) whose
//! address space is capped with `ulimit -v` at [`ADDRESS_SPACE_KIB`]: a load that allocates
//! without bound makes the worker abort. The test fails when a load panics, takes longer than
//! [`DEADLINE`], or the worker dies; the failing case is kept in the folder the message names.
//! Set `MANYLIGHTS_FUZZ_CASES` to run more (or fewer) than [`CASES`] cases, and
//! `MANYLIGHTS_FUZZ_SEED` for another seed.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use manylights::scene;

/// Cases run by default (a few seconds in release).
const CASES: u64 = 20_000;
/// A load slower than this is a hang.
const DEADLINE: Duration = Duration::from_secs(10);
/// Memory limit given to the loader.
const LOAD_LIMIT: u64 = 256 << 20;
/// The worker's address space (1.5 GiB): the loader's limit, the test binary and its threads'
/// reservations, with room to spare; an unbounded allocation passes it at once.
const ADDRESS_SPACE_KIB: u64 = 3 << 19;
/// Set in the worker's environment.
const WORKER: &str = "MANYLIGHTS_FUZZ_WORKER";

// ---- Seeded randomness ---------------------------------------------------------------------

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // SplitMix64.
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

// ---- Seeds ---------------------------------------------------------------------------------

/// A scene: its files (name, bytes); `scene.toml` is the one loaded.
#[derive(Clone)]
struct Case {
    files: Vec<(String, Vec<u8>)>,
}

const CAMERA: &str =
    "[camera]\nposition = [0.5, 0.5, 3]\ntarget = [0.5, 0.5, 0]\nfov = 40\nresolution = [8, 8]\n";

/// A shipped scene: its scene file and the files it names (paths relative to `scenes/`),
/// all in one folder, the scene file's paths rewritten to match.
fn shipped(scene_file: &str, files: &[&str]) -> Case {
    let root = common::scene_path("");
    let mut toml = std::fs::read_to_string(root.join(scene_file)).unwrap();
    let dir = Path::new(scene_file).parent().unwrap();
    let mut out = Vec::new();
    for f in files {
        let name = Path::new(f)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        // As the scene file names it: relative to its folder.
        let named = pathdiff(Path::new(f), dir);
        toml = toml.replace(&format!("\"{named}\""), &format!("\"{name}\""));
        out.push((name, std::fs::read(root.join(f)).unwrap()));
    }
    out.insert(0, ("scene.toml".into(), toml.into_bytes()));
    Case { files: out }
}

/// `path` relative to `base` (both relative to `scenes/`, one level deep).
fn pathdiff(path: &Path, base: &Path) -> String {
    match path.strip_prefix(base) {
        Ok(p) => p.display().to_string(),
        Err(_) => Path::new("..").join(path).display().to_string(),
    }
}

fn ply_case(name: &str, bytes: Vec<u8>) -> Case {
    let toml = format!(
        "{CAMERA}[[point_light]]\nposition = [0.5, 0.5, 1]\nintensity = [1, 1, 1]\n\
         [[mesh]]\nfile = \"{name}\"\nscale = 2\n[mesh.material]\nkd = [0.5, 0.5, 0.5]\n"
    );
    Case {
        files: vec![
            ("scene.toml".into(), toml.into_bytes()),
            (name.into(), bytes),
        ],
    }
}

const ASCII_PLY: &str = "ply\nformat ascii 1.0\ncomment a quad\nelement vertex 4\nproperty float x\n\
    property float y\nproperty float z\nproperty uchar red\nelement face 2\n\
    property list uchar int vertex_indices\nelement extra 1\nproperty list uchar float values\n\
    end_header\n0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n3 0 1 2\n3 0 2 3\n2 0.5 0.25\n";

fn binary_ply(big_endian: bool) -> Vec<u8> {
    let format = if big_endian {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = format!(
        "ply\nformat {format} 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
         property double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n"
    )
    .into_bytes();
    let f32s = |v: f32| {
        if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    for p in [
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ] {
        b.extend(f32s(p[0]));
        b.extend(f32s(p[1]));
        let z = p[2] as f64;
        b.extend(if big_endian {
            z.to_be_bytes()
        } else {
            z.to_le_bytes()
        });
    }
    b.push(4);
    for i in [0u32, 1, 2, 3] {
        b.extend(if big_endian {
            i.to_be_bytes()
        } else {
            i.to_le_bytes()
        });
    }
    b
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn seeds() -> Vec<Case> {
    vec![
        shipped(
            "cornell-box/cornell-box.toml",
            &[
                "cornell-box/room.obj",
                "cornell-box/blocks.obj",
                "cornell-box/cornell-box.mtl",
            ],
        ),
        shipped(
            "analytic/area-light.toml",
            &["analytic/plane.obj", "analytic/area-lamp.obj"],
        ),
        shipped("analytic/point-light.toml", &["analytic/plane.obj"]),
        shipped(
            "sun/blocks-under-sun.toml",
            &[
                "analytic/plane.obj",
                "cornell-box/blocks.obj",
                "cornell-box/cornell-box.mtl",
            ],
        ),
        ply_case("m.ply", ASCII_PLY.as_bytes().to_vec()),
        ply_case("m.ply", binary_ply(false)),
        ply_case("m.ply", binary_ply(true)),
        ply_case("m.ply.gz", gzip(ASCII_PLY.as_bytes())),
    ]
}

// ---- Mutations -----------------------------------------------------------------------------

const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "0.7",
    "2",
    "255",
    "256",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "-2147483649",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "1e10",
    "1e18",
    "1e20",
    "1e30",
    "1e38",
    "3.4e38",
    "-3.4e38",
    "1e39",
    "1e-45",
    "1e-300",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e",
    "0x10",
    "",
    "1/2/3",
    "-4",
    "99999999999999999999",
];

const LINES: &[&str] = &[
    "f 1 2 3",
    "f -1 -2 -3",
    "f 1/1/1 2/2/2 3/3/3",
    "f 1 2",
    "v 1 2 3 0",
    "v 1 2 3 1e-40",
    "vt 0.5",
    "vn 0 0 1",
    "usemtl light",
    "usemtl",
    "mtllib cornell-box.mtl",
    "mtllib scene.toml",
    "mtllib",
    "o caf\u{e9}",
    "g",
    "newmtl x",
    "Kd 0.7",
    "Kd spectral a.rfl",
    "Ke 1e38 1e38 1e38",
    "Ns 1e30",
    "element junk 18446744073709551615",
    "element vertex 4000000000",
    "property list uint uint vertex_indices",
    "property list float int vertex_indices",
    "property float x",
    "end_header",
    "[[mesh]]\nfile = \"m.ply\"",
    "[[mesh]]\nfile = \"room.obj\"\nscale = 1e20",
    "[[point_light]]\nposition = [0, 0, 0]\nintensity = [1e38, 1, 1]",
    "[vpl]\ncount = 0",
    "[camera]",
    "resolution = [16384, 16384]",
    "file = \"/dev/zero\"",
    "file = \"/\"",
    "file = \"nope.ply.gz\"",
    "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
    "a = [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]",
    "#\u{0}\u{ff}",
];

/// Spans of ASCII digits (with sign, point and exponent) in `b`.
fn number_spans(b: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() {
            let start = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
            let mut j = i;
            while j < b.len() && (b[j].is_ascii_digit() || matches!(b[j], b'.' | b'e' | b'-')) {
                j += 1;
            }
            spans.push((start, j));
            i = j;
        } else {
            i += 1;
        }
    }
    spans
}

fn mutate(rng: &mut Rng, b: &mut Vec<u8>) {
    let len = b.len();
    match rng.below(9) {
        0 if len > 0 => {
            let i = rng.below(len);
            b[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            b[i] = rng.next() as u8;
        }
        2 => {
            let i = rng.below(len + 1);
            let n = 1 + rng.below(8);
            let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            b.splice(i..i, bytes);
        }
        3 if len > 0 => {
            let i = rng.below(len);
            let j = (i + 1 + rng.below(64)).min(len);
            b.drain(i..j);
        }
        4 if len > 0 => {
            // Duplicate a span (repeated lines, elements, faces).
            let i = rng.below(len);
            let j = (i + 1 + rng.below(256)).min(len);
            let span = b[i..j].to_vec();
            let at = rng.below(len + 1);
            b.splice(at..at, span);
        }
        5 if len > 0 => b.truncate(rng.below(len)),
        6 | 7 => {
            let spans = number_spans(b);
            if !spans.is_empty() {
                let (s, e) = *rng.pick(&spans);
                b.splice(s..e, rng.pick(NUMBERS).bytes());
            }
        }
        _ => {
            // Insert a keyword line at a line start.
            let starts: Vec<usize> = std::iter::once(0)
                .chain(
                    b.iter()
                        .enumerate()
                        .filter(|(_, c)| **c == b'\n')
                        .map(|(i, _)| i + 1),
                )
                .collect();
            let at = *rng.pick(&starts);
            let line = format!("{}\n", rng.pick(LINES));
            b.splice(at..at, line.into_bytes());
        }
    }
}

fn mutated(rng: &mut Rng, seed: &Case) -> Case {
    let mut case = seed.clone();
    let k = rng.below(case.files.len());
    let (name, bytes) = &mut case.files[k];
    let gz = name.ends_with(".gz");
    // A gzip file: mutate what it holds (then recompress) or, now and then, its bytes.
    let inflate = gz && rng.below(4) != 0;
    let mut data = if inflate {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_end(&mut out)
            .unwrap();
        out
    } else {
        bytes.clone()
    };
    for _ in 0..1 + rng.below(4) {
        mutate(rng, &mut data);
    }
    *bytes = if inflate { gzip(&data) } else { data };
    case
}

// ---- The run -------------------------------------------------------------------------------

fn write_case(dir: &Path, case: &Case) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    for (name, bytes) in &case.files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}

/// The worker: reads scene paths from stdin, loads each, and answers `FUZZ loaded`,
/// `FUZZ refused` (an error) or `FUZZ panic <message>` on stdout. Only runs under the fuzz test ([`WORKER`] set).
#[test]
fn fuzz_worker() {
    if std::env::var_os(WORKER).is_none() {
        return;
    }
    std::panic::set_hook(Box::new(|_| {}));
    let mut out = std::io::stdout();
    for line in std::io::stdin().lock().lines() {
        let path = line.unwrap();
        // Errors are the expected outcome of most cases; only panics count.
        let r =
            std::panic::catch_unwind(|| scene::load_limited(Path::new(&path), LOAD_LIMIT).is_ok());
        let answer = match r {
            Ok(true) => "loaded".to_string(),
            Ok(false) => "refused".to_string(),
            Err(e) => {
                let m = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "a panic".into());
                format!("panic {}", m.replace('\n', " "))
            }
        };
        writeln!(out, "FUZZ {answer}").unwrap();
        out.flush().unwrap();
    }
}

/// The worker process and the channel its answers arrive on.
fn start_worker() -> (Child, mpsc::Receiver<String>) {
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {ADDRESS_SPACE_KIB} && exec \"$0\" fuzz_worker --exact --nocapture --test-threads 1"
        ))
        .arg(exe)
        .env(WORKER, "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            // The first answer follows the harness's "test fuzz_worker ... " on its line.
            if let Some(at) = line.find("FUZZ ")
                && tx.send(line[at + 5..].to_string()).is_err()
            {
                break;
            }
        }
    });
    (child, rx)
}

#[test]
fn readers_survive_mutated_scenes() {
    if std::env::var_os(WORKER).is_some() {
        return;
    }
    let cases: u64 = std::env::var("MANYLIGHTS_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(CASES);
    let seed: u64 = std::env::var("MANYLIGHTS_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12);
    let seeds = seeds();
    let root = common::temp_dir("fuzz");
    // Every seed loads as it is.
    for (k, case) in seeds.iter().enumerate() {
        let dir = root.join(format!("seed-{k}"));
        write_case(&dir, case);
        if let Err(e) = scene::load(&dir.join("scene.toml")) {
            panic!("seed scene {k} does not load: {e}");
        }
    }
    let (mut worker, answers) = start_worker();
    let mut to_worker = worker.stdin.take().unwrap();
    let (mut loaded, mut refused) = (0u64, 0u64);
    for i in 0..cases {
        let mut rng = Rng(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ i);
        let seed_case = rng.below(seeds.len());
        let case = mutated(&mut rng, &seeds[seed_case]);
        let dir = root.join("case");
        write_case(&dir, &case);
        writeln!(to_worker, "{}", dir.join("scene.toml").display()).unwrap();
        to_worker.flush().unwrap();
        let answer = answers.recv_timeout(DEADLINE);
        let why = match &answer {
            Ok(a) if a == "loaded" => {
                loaded += 1;
                None
            }
            Ok(a) if a == "refused" => {
                refused += 1;
                None
            }
            Ok(a) => Some(format!("the load panicked: {a}")),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                Some(format!("the load took longer than {DEADLINE:?}"))
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let _ = worker.wait();
                let mut err = String::new();
                let _ = worker.stderr.take().unwrap().read_to_string(&mut err);
                Some(format!(
                    "the worker died (an allocation beyond its {} MiB address space?): {}",
                    ADDRESS_SPACE_KIB >> 10,
                    err.trim()
                ))
            }
        };
        if let Some(why) = why {
            let _ = worker.kill();
            let kept = root.join(format!("failed-{i}"));
            let _ = std::fs::remove_dir_all(&kept);
            let _ = std::fs::rename(&dir, &kept);
            panic!(
                "case {i} (seed {seed}, from seed scene {seed_case}): {why}; its files are in {}",
                kept.display()
            );
        }
    }
    drop(to_worker);
    let _ = worker.wait();
    eprintln!("fuzz: of {cases} mutated scenes, {loaded} loaded and {refused} were refused");
    // The mutations must leave many scenes loadable, or they test only the first checks.
    assert!(loaded * 20 > cases, "only {loaded} of {cases} loaded");
}
