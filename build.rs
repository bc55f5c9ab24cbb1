//! Build script: with the `embree` feature, find the system's Embree 3 or 4 and generate its
//! bindings with bindgen from the *installed* `rtcore.h` (never vendored headers: Embree's struct
//! layouts depend on the configuration macros of the build that was installed).
//!
//! Embree is looked for, in order, in
//! 1. `$EMBREE_DIR` (`$EMBREE_DIR/include/embree{4,3}/rtcore.h`, libraries in `$EMBREE_DIR/lib`,
//!    `lib64` or Debian's `lib/<arch>-linux-gnu`),
//! 2. pkg-config `embree4`, then `embree3`,
//! 3. `/usr/include/embree{4,3}` and `/usr/local/include/embree{4,3}` (Debian ships no `.pc`).
//!
//! Emits `cfg(embree3)` or `cfg(embree4)`, `cfg(embree_instance_array)` when the headers were
//! configured with instance arrays (Embree 4), the link flags, and
//! `$OUT_DIR/embree_bindings.rs`. Without the feature it does only the next step, so
//! `cargo build --no-default-features` needs neither Embree nor libclang.
//!
//! Always: `MANYLIGHTS_SOURCE_HASH`, the SHA-256 of the renderer's code (every file under
//! `src/`, `build.rs`, `Cargo.toml` and `Cargo.lock`, each with its path), compiled in with
//! `env!`; `manylights evaluate` puts it in the key of its cached reference images, so that a
//! reference rendered by other code is never reused.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    source_hash::run();
    println!("cargo::rustc-check-cfg=cfg(embree3)");
    println!("cargo::rustc-check-cfg=cfg(embree4)");
    println!("cargo::rustc-check-cfg=cfg(embree_instance_array)");
    // Build scripts see the package's features as cfg flags, like the crate itself.
    #[cfg(feature = "embree")]
    embree::run();
}

mod source_hash {
    use sha2::{Digest, Sha256};
    use std::path::{Path, PathBuf};

    /// Every regular file under `dir`, recursively, in sorted order.
    fn files(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
            .map(|e| e.expect("a directory entry").path())
            .collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                files(&path, out);
            } else if path.is_file() {
                out.push(path);
            }
        }
    }

    pub fn run() {
        // A directory: cargo reruns this script when any file under it changes.
        println!("cargo::rerun-if-changed=src");
        println!("cargo::rerun-if-changed=Cargo.toml");
        println!("cargo::rerun-if-changed=Cargo.lock");
        let mut paths = Vec::new();
        files(Path::new("src"), &mut paths);
        paths.extend(["build.rs", "Cargo.toml", "Cargo.lock"].map(PathBuf::from));
        let mut hash = Sha256::new();
        for path in &paths {
            let bytes = std::fs::read(path)
                .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
            // Path and length first, so that moving bytes between files changes the hash.
            let name = path.to_string_lossy().replace('\\', "/");
            hash.update((name.len() as u64).to_le_bytes());
            hash.update(name.as_bytes());
            hash.update((bytes.len() as u64).to_le_bytes());
            hash.update(&bytes);
        }
        let hex: String = hash.finalize().iter().map(|b| format!("{b:02x}")).collect();
        println!("cargo::rustc-env=MANYLIGHTS_SOURCE_HASH={hex}");
    }
}

#[cfg(feature = "embree")]
mod embree {
    use std::env;
    use std::path::{Path, PathBuf};
    use std::process::Command;

    /// An Embree installation: its major version, headers and libraries.
    struct Install {
        /// 3 or 4.
        major: u32,
        /// The directory holding `embree{major}/rtcore.h`.
        include_dir: PathBuf,
        /// Directories to add to the linker's search path (may be empty: system directories).
        lib_dirs: Vec<PathBuf>,
        /// How it was found, for the build log.
        found_by: String,
    }

    impl Install {
        fn header(&self) -> PathBuf {
            self.include_dir
                .join(format!("embree{}", self.major))
                .join("rtcore.h")
        }
    }

    pub fn run() {
        println!("cargo::rerun-if-env-changed=EMBREE_DIR");
        println!("cargo::rerun-if-env-changed=PKG_CONFIG_PATH");
        let install = from_embree_dir()
            .or_else(from_pkg_config)
            .or_else(from_header_probe)
            .unwrap_or_else(|| {
                panic!(
                    "\n\nfeature `embree` is on but no Embree 3 or 4 was found.\n\
                     Looked in $EMBREE_DIR (unset), pkg-config `embree4`/`embree3`, and \
                     /usr/include/embree{{4,3}}, /usr/local/include/embree{{4,3}}.\n\
                     Install it with `apt-get install -y libembree-dev libclang-dev`, or set \
                     EMBREE_DIR to a prefix holding include/embree{{4,3}}/rtcore.h and lib/, \
                     or build without Embree: `cargo build --no-default-features`.\n\n"
                )
            });
        let header = install.header();
        // Not a cargo directive: shows in the build script's log (`cargo build -vv`).
        println!(
            "embree: using Embree {} from {} ({})",
            install.major,
            install.include_dir.display(),
            install.found_by
        );
        println!("cargo::rerun-if-changed={}", header.display());
        println!("cargo::rustc-cfg=embree{}", install.major);
        for dir in &install.lib_dirs {
            println!("cargo::rustc-link-search=native={}", dir.display());
        }
        println!("cargo::rustc-link-lib=dylib=embree{}", install.major);
        generate_bindings(&install, &header);
    }

    /// `$EMBREE_DIR/include/embree{4,3}/rtcore.h`; an `EMBREE_DIR` without headers is an error.
    fn from_embree_dir() -> Option<Install> {
        let dir = PathBuf::from(env::var_os("EMBREE_DIR")?);
        let include_dir = dir.join("include");
        let major = [4, 3]
            .into_iter()
            .find(|m| include_dir.join(format!("embree{m}/rtcore.h")).is_file())
            .unwrap_or_else(|| {
                panic!(
                    "\n\nEMBREE_DIR={} has neither include/embree4/rtcore.h nor \
                     include/embree3/rtcore.h.\nPoint EMBREE_DIR at an Embree prefix, unset it to \
                     use the system's (`apt-get install -y libembree-dev libclang-dev`), or build \
                     with --no-default-features.\n\n",
                    dir.display()
                )
            });
        // A missing lib/ is no error: `cargo check` against headers alone needs no library.
        // lib/<arch>-linux-gnu is Debian's multiarch layout (say, a .deb unpacked by dpkg-deb).
        let arch = env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
        let lib_dirs = [
            "lib".to_owned(),
            "lib64".to_owned(),
            format!("lib/{arch}-linux-gnu"),
        ]
        .iter()
        .map(|l| dir.join(l))
        .filter(|l| l.is_dir())
        .collect();
        Some(Install {
            major,
            include_dir,
            lib_dirs,
            found_by: "EMBREE_DIR".into(),
        })
    }

    /// pkg-config `embree4`, then `embree3`, through the `pkg-config` binary if there is one.
    fn from_pkg_config() -> Option<Install> {
        [4, 3].into_iter().find_map(|major| {
            let name = format!("embree{major}");
            let exists = Command::new("pkg-config")
                .args(["--exists", &name])
                .status()
                .ok()?
                .success();
            if !exists {
                return None;
            }
            let mut candidates: Vec<PathBuf> = pkg_config_words(&["--cflags-only-I", &name])
                .iter()
                .filter_map(|w| w.strip_prefix("-I"))
                .map(PathBuf::from)
                .collect();
            // pkg-config drops system directories from --cflags, so ask for the variable too.
            candidates.extend(
                pkg_config_words(&["--variable=includedir", &name])
                    .into_iter()
                    .map(PathBuf::from),
            );
            candidates.push(PathBuf::from("/usr/include"));
            let include_dir = candidates.into_iter().find_map(|dir| {
                if dir.join(format!("embree{major}/rtcore.h")).is_file() {
                    Some(dir)
                } else if dir.ends_with(&name) && dir.join("rtcore.h").is_file() {
                    dir.parent().map(Path::to_path_buf)
                } else {
                    None
                }
            })?;
            let lib_dirs = pkg_config_words(&["--libs-only-L", &name])
                .iter()
                .filter_map(|w| w.strip_prefix("-L"))
                .map(PathBuf::from)
                .collect();
            Some(Install {
                major,
                include_dir,
                lib_dirs,
                found_by: format!("pkg-config {name}"),
            })
        })
    }

    fn pkg_config_words(args: &[&str]) -> Vec<String> {
        Command::new("pkg-config")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| {
                String::from_utf8_lossy(&o.stdout)
                    .split_whitespace()
                    .map(str::to_owned)
                    .collect()
            })
            .unwrap_or_default()
    }

    /// The usual system include directories; the library is then in a default linker path.
    fn from_header_probe() -> Option<Install> {
        ["/usr/include", "/usr/local/include"]
            .into_iter()
            .flat_map(|dir| [(dir, 4), (dir, 3)])
            .find(|(dir, major)| {
                Path::new(dir)
                    .join(format!("embree{major}/rtcore.h"))
                    .is_file()
            })
            .map(|(dir, major)| {
                let lib = Path::new(dir)
                    .parent()
                    .unwrap_or(Path::new("/"))
                    .join("lib");
                Install {
                    major,
                    include_dir: PathBuf::from(dir),
                    // /usr/lib is searched anyway; /usr/local/lib is not always.
                    lib_dirs: if dir.starts_with("/usr/local") && lib.is_dir() {
                        vec![lib]
                    } else {
                        Vec::new()
                    },
                    found_by: "header probe".into(),
                }
            })
    }

    fn generate_bindings(install: &Install, header: &Path) {
        // Enums whose values Embree passes back to us (RTCError, ...) must not be Rust enums (an
        // unknown value would be undefined behaviour), so every enum is a newtype; flag sets
        // become bitfield newtypes with `|` and `&`. RTCBuildQuality, RTCFormat, RTCBufferType
        // and RTCGeometryType are plain value enums and stay non-bitfield newtypes.
        let flag_enums = [
            "RTCSceneFlags",
            "RTCIntersectContextFlags", // Embree 3
            "RTCRayQueryFlags",         // Embree 4
            "RTCFeatureFlags",          // Embree 4
            "RTCBuildFlags",
            "RTCCurveFlags",
        ];
        let value_enums = [
            "RTCError",
            "RTCDeviceProperty",
            "RTCBuildQuality",
            "RTCFormat",
            "RTCBufferType",
            "RTCGeometryType",
            "RTCSubdivisionMode",
            "RTCBuildConstants",
        ];
        let mut builder = bindgen::Builder::default()
            .header(header.to_string_lossy())
            .clang_arg(format!("-I{}", install.include_dir.display()))
            .allowlist_function("rtc.*")
            .allowlist_type("RTC.*")
            .allowlist_var("RTC.*")
            .default_enum_style(bindgen::EnumVariation::NewType {
                is_bitfield: false,
                is_global: false,
            })
            .layout_tests(true)
            .derive_default(true)
            .derive_debug(true)
            .generate_comments(true)
            .rust_target(bindgen::RustTarget::stable(85, 0).expect("1.85 is a known Rust target"))
            .rust_edition(bindgen::RustEdition::Edition2024)
            .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
        for name in flag_enums {
            builder = builder.bitfield_enum(name);
        }
        for name in value_enums {
            builder = builder.newtype_enum(name);
        }
        let bindings = builder.generate().unwrap_or_else(|e| {
            panic!(
                "\n\nbindgen failed on {}: {e}\nIs libclang installed? \
                 `apt-get install -y libembree-dev libclang-dev`\n\n",
                header.display()
            )
        });
        let text = bindings.to_string();
        // Embree 4 headers configured with EMBREE_GEOMETRY_INSTANCE_ARRAY give the ray query
        // context an `instPrimID` stack that rtcInitRayQueryContext must reset as well.
        if struct_has_field(&text, "RTCRayQueryContext", "instPrimID") {
            println!("cargo::rustc-cfg=embree_instance_array");
        }
        let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"))
            .join("embree_bindings.rs");
        std::fs::write(&out, text)
            .unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
    }

    /// Whether the generated `pub struct name { ... }` has a field `field`.
    fn struct_has_field(bindings: &str, name: &str, field: &str) -> bool {
        let start = format!("pub struct {name} {{");
        bindings.find(&start).is_some_and(|at| {
            let body = &bindings[at + start.len()..];
            let body = &body[..body.find('}').unwrap_or(body.len())];
            body.contains(&format!("pub {field}:"))
        })
    }
}
