//! Atomic file replacement: write a temporary file beside the target, fsync, rename.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;

use super::ReportError;

/// Distinguishes temporary files made by one process.
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Longest part of the target's name kept in a temporary file's name.
const MAX_NAME_PREFIX: usize = 64;

/// Writes `bytes` to `path` atomically, creating parent directories as needed.
///
/// On failure an existing file at `path` is left untouched and no temporary file remains.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    write_atomic_with(path, |file| file.write_all(bytes))
}

/// Like [`write_atomic`], but the content is produced by `write` into the temporary file
/// (wrap it in a `BufWriter` for many small writes). Useful for large outputs.
pub fn write_atomic_with<F>(path: &Path, write: F) -> Result<(), ReportError>
where
    F: FnOnce(&mut File) -> io::Result<()>,
{
    let name = path.file_name().ok_or_else(|| {
        ReportError::io(
            path,
            io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"),
        )
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir).map_err(|e| ReportError::io(dir, e))?;

    let prefix: String = name
        .to_string_lossy()
        .chars()
        .take(MAX_NAME_PREFIX)
        .collect();
    let (tmp_path, mut file) = create_temp(dir, &prefix).map_err(|e| ReportError::io(path, e))?;

    let result = write(&mut file)
        .and_then(|()| file.sync_all())
        .and_then(|()| {
            drop(file);
            fs::rename(&tmp_path, path)
        });
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp_path);
        return Err(ReportError::io(path, e));
    }
    sync_dir(dir);
    Ok(())
}

/// Writes `value` as pretty-printed JSON with a trailing newline, atomically.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), ReportError> {
    let mut bytes = serde_json::to_vec_pretty(value)?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

/// Creates a new, uniquely named file in `dir` (never opens an existing one).
fn create_temp(dir: &Path, prefix: &str) -> io::Result<(PathBuf, File)> {
    let pid = std::process::id();
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{prefix}.{pid}.{n}.tmp"));
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(file) => return Ok((tmp, file)),
            // Left over by an earlier process with the same id: try the next number.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Makes the rename durable; best effort, as the data is already in place.
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn creates_parents_and_writes() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("a/b/out.txt");
        write_atomic(&path, b"hello").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"hello");
        assert_eq!(entries(&tmp.path().join("a/b")), ["out.txt"]);
    }

    #[test]
    fn replaces_content_and_leaves_no_temp_files() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out.txt");
        write_atomic(&path, b"first, and longer").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        write_atomic(&path, b"").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"");
        assert_eq!(entries(tmp.path()), ["out.txt"]);
    }

    #[test]
    fn target_is_directory_fails_cleanly() {
        let tmp = tempfile::tempdir().unwrap();
        let target = tmp.path().join("out");
        fs::create_dir(&target).unwrap();
        fs::write(target.join("keep.txt"), b"old").unwrap();

        let err = write_atomic(&target, b"new").unwrap_err();
        assert!(
            matches!(&err, ReportError::Io { path, .. } if path == &target),
            "{err:?}"
        );
        assert!(target.is_dir());
        assert_eq!(fs::read(target.join("keep.txt")).unwrap(), b"old");
        assert_eq!(entries(tmp.path()), ["out"]);
    }

    #[test]
    fn failing_writer_keeps_old_file() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out.txt");
        fs::write(&path, b"old content").unwrap();

        let err = write_atomic_with(&path, |f| {
            f.write_all(b"partial")?;
            Err(io::Error::other("disk on fire"))
        })
        .unwrap_err();
        let ReportError::Io { source, .. } = &err else {
            panic!("unexpected error {err:?}");
        };
        assert_eq!(source.to_string(), "disk on fire");
        assert_eq!(fs::read(&path).unwrap(), b"old content");
        assert_eq!(entries(tmp.path()), ["out.txt"]);
    }

    #[test]
    fn parent_is_a_file_fails() {
        let tmp = tempfile::tempdir().unwrap();
        let blocker = tmp.path().join("file");
        fs::write(&blocker, b"old").unwrap();
        assert!(write_atomic(&blocker.join("out.txt"), b"new").is_err());
        assert_eq!(fs::read(&blocker).unwrap(), b"old");
        assert_eq!(entries(tmp.path()), ["file"]);
    }

    #[test]
    fn path_without_file_name_fails() {
        assert!(write_atomic(Path::new("/"), b"x").is_err());
        assert!(write_atomic(Path::new(""), b"x").is_err());
    }

    #[test]
    fn long_file_name_works() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("é".repeat(120)); // 240 bytes, near the usual limit
        write_atomic(&path, b"x").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"x");
        assert_eq!(entries(tmp.path()).len(), 1);
    }

    #[test]
    fn concurrent_writers_do_not_collide() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out.txt");
        std::thread::scope(|s| {
            for i in 0..8 {
                let path = &path;
                s.spawn(move || {
                    for j in 0..20 {
                        write_atomic(path, format!("{i}-{j}").as_bytes()).unwrap();
                    }
                });
            }
        });
        let content = fs::read_to_string(&path).unwrap();
        assert!(content.ends_with("-19"), "{content}");
        assert_eq!(entries(tmp.path()), ["out.txt"]);
    }

    #[test]
    fn json_is_pretty_with_trailing_newline() {
        #[derive(Serialize)]
        struct S {
            a: u32,
            b: Vec<f64>,
        }
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("s.json");
        write_json_atomic(&path, &S { a: 1, b: vec![0.5] }).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.ends_with("}\n"));
        assert!(text.contains("\n  \"a\": 1"));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["b"][0], 0.5);
    }

    #[test]
    fn json_error_writes_nothing() {
        use std::collections::HashMap;
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("s.json");
        // Non-string map keys cannot be JSON object keys.
        let bad: HashMap<(u8, u8), u8> = [((1, 2), 3)].into();
        assert!(matches!(
            write_json_atomic(&path, &bad),
            Err(ReportError::Json(_))
        ));
        assert!(entries(tmp.path()).is_empty());
    }
}
