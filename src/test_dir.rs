//! Temporary folders for tests that write files, removed when the test is done with them
//! (the library's unit tests and, through `#[path]`, the integration tests' `common`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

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

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<std::ffi::OsStr> for TempDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.path.as_os_str()
    }
}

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

impl std::ops::Deref for TempFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for TempFile {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<std::ffi::OsStr> for TempFile {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.path.as_os_str()
    }
}
