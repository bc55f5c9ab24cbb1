//! Temporary folders for tests that write files, removed when the test is done with them
//! (the library's unit tests and, through `#[path]`, the integration tests' `common`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// `$t` (with a `path` field) reads as that path: `&$t` where a `&Path` is asked, `AsRef<Path>`
/// and `AsRef<OsStr>` (a `Command`'s argument).
macro_rules! reads_as_its_path {
    ($t:ty) => {
        impl std::ops::Deref for $t {
            type Target = Path;
            fn deref(&self) -> &Path {
                &self.path
            }
        }

        impl AsRef<Path> for $t {
            fn as_ref(&self) -> &Path {
                &self.path
            }
        }

        impl AsRef<std::ffi::OsStr> for $t {
            fn as_ref(&self) -> &std::ffi::OsStr {
                self.path.as_os_str()
            }
        }
    };
}

/// A test's temporary directory, removed with what it holds when dropped, but kept where the
/// test failed (dropped while panicking), for a look at what it wrote. Reads as its path.
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    /// `manylights-{name}-{process id}-{n}` in the system's temporary folder, made afresh,
    /// n counting this process's folders: tests that run as threads of one process (`cargo
    /// test`) and ask for the same name get folders of their own.
    pub fn new(name: &str) -> Self {
        static MADE: AtomicUsize = AtomicUsize::new(0);
        let n = MADE.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("manylights-{name}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).unwrap();
        Self { path }
    }
}

reads_as_its_path!(TempDir);

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for a look: {}", self.path.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// A file in a [`TempDir`] of its own, which goes with it. Reads as the file's path.
pub struct TempFile {
    /// The folder, removed when this is dropped.
    pub dir: TempDir,
    path: PathBuf,
}

impl TempFile {
    /// `file` in `dir`.
    pub fn new(dir: TempDir, file: &str) -> Self {
        let path = dir.join(file);
        Self { dir, path }
    }
}

reads_as_its_path!(TempFile);
