//! Writing a file so that nothing is lost: every file vdtex writes (models, images, exports)
//! replaces its target whole or not at all, and never touches what is not a regular file.
//!
//! * The target must be missing, a regular file, or a symlink to a regular file; a symlink is
//!   written through (its target is replaced, the link kept), as editors do. Anything else (a
//!   device, a folder, a pipe) is refused: replacing `/dev/full` with a file is not a save.
//! * The bytes go to a temporary file beside the target, created exclusively (`O_CREAT|O_EXCL`,
//!   which also refuses a symlink planted at its name) under a random name, with the target's
//!   permissions where it exists; it is synced, renamed over the target, and the folder synced,
//!   so a crash at any moment leaves the old file or the new one.
//! * A crash can still leave a temporary behind. Each write first removes the temporaries of
//!   earlier writes into the same folder whose writing process is gone (by their name, which
//!   holds the process id; on Linux, where a process's liveness can be checked), so they never
//!   pile up.

use crate::error::{Error, Result};
use std::fs::{File, OpenOptions};
use std::hash::{BuildHasher, Hasher};
use std::io;
use std::path::{Path, PathBuf};

/// What temporary names hold between the target's name and the owner's process id.
const TAG: &str = ".vdtex-tmp-";

/// Writes `path` with `write`, which gets the open temporary file (see the module doc). A failed
/// write leaves the target as it was and no temporary behind.
pub fn write_atomically(path: &Path, write: impl FnOnce(&mut File) -> Result<()>) -> Result<()> {
    let target = resolve(path)?;
    let name = target
        .file_name()
        .ok_or_else(|| Error::Value(format!("{}: not a file path", path.display())))?
        .to_string_lossy()
        .into_owned();
    let folder = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    remove_stale(&folder, &name);
    let io_err = Error::io(path);
    let (tmp, mut file) = create_temporary(&folder, &name).map_err(io_err)?;
    if let Ok(meta) = std::fs::metadata(&target) {
        let _ = file.set_permissions(meta.permissions());
    }
    let out = write(&mut file).and_then(|()| {
        file.sync_all().map_err(io_err)?;
        drop(file);
        std::fs::rename(&tmp, &target).map_err(io_err)?;
        // The rename is durable once the folder is (where folders can be opened and synced).
        if let Ok(dir) = File::open(&folder) {
            let _ = dir.sync_all();
        }
        Ok(())
    });
    if out.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    out
}

/// The regular file `path` stands for: itself (missing or regular) or a symlink's target.
fn resolve(path: &Path) -> Result<PathBuf> {
    let refuse = |what: &str| {
        let why = format!(
            "is {what}, not a regular file; vdtex replaces only regular files (or writes through a symlink to one)"
        );
        Error::io(path)(io::Error::new(io::ErrorKind::InvalidInput, why))
    };
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(path.to_path_buf()),
        Err(e) => return Err(Error::io(path)(e)),
    };
    if meta.file_type().is_symlink() {
        let target = std::fs::canonicalize(path).map_err(|_| refuse("a symlink to nothing"))?;
        return match std::fs::metadata(&target) {
            Ok(m) if m.is_file() => Ok(target),
            Ok(m) => Err(refuse(&format!("a symlink to {}", kind(&m)))),
            Err(e) => Err(Error::io(path)(e)),
        };
    }
    if meta.is_file() { Ok(path.to_path_buf()) } else { Err(refuse(kind(&meta))) }
}

/// What a non-regular file is, in words.
fn kind(meta: &std::fs::Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_fifo() {
            return "a named pipe";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    "not a regular file"
}

/// A new temporary file `.NAME.vdtex-tmp-PID-RANDOM` in `folder`, created exclusively.
fn create_temporary(folder: &Path, name: &str) -> io::Result<(PathBuf, File)> {
    let mut last = None;
    for _ in 0..16 {
        // RandomState is seeded from the OS per instance: unpredictable names without a crate.
        let random = std::collections::hash_map::RandomState::new().build_hasher().finish();
        let tmp = folder.join(format!(".{name}{TAG}{}-{random:016x}", std::process::id()));
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or_else(|| io::Error::other("no free temporary name")))
}

/// The process id in a temporary's name: `.NAME.vdtex-tmp-PID-RANDOM`, or `.NAME.tmp-PID` as
/// vdtex 0.1 named them (only for this `name`: that pattern is not distinctive on its own).
fn owner(file: &str, name: &str) -> Option<u32> {
    if let Some(rest) = file.strip_prefix('.').and_then(|f| f.rsplit_once(TAG)).map(|(_, r)| r) {
        let (pid, random) = rest.split_once('-')?;
        return (random.len() == 16 && random.bytes().all(|b| b.is_ascii_hexdigit())).then(|| pid.parse().ok())?;
    }
    let pid = file.strip_prefix(&format!(".{name}.tmp-"))?;
    pid.bytes().all(|b| b.is_ascii_digit()).then(|| pid.parse().ok())?
}

/// Whether process `pid` is alive; `None` where that cannot be told.
fn alive(pid: u32) -> Option<bool> {
    if cfg!(target_os = "linux") { Some(Path::new("/proc").join(pid.to_string()).exists()) } else { None }
}

/// Removes the temporaries in `folder` whose owner is gone (best effort: a folder that cannot be
/// listed or a file that cannot be removed is left as it is).
fn remove_stale(folder: &Path, name: &str) {
    for path in stale_temporaries(folder, name) {
        let _ = std::fs::remove_file(path);
    }
}

/// The temporaries of earlier writes in `folder` whose owner is gone (`name`: the file being
/// written, for the old naming).
pub fn stale_temporaries(folder: &Path, name: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(folder) else { return Vec::new() };
    entries
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter(|e| {
            let file = e.file_name();
            owner(&file.to_string_lossy(), name).is_some_and(|pid| alive(pid) == Some(false))
        })
        .map(|e| e.path())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vdtex-safe-write-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn write_text(path: &Path, text: &str) -> Result<()> {
        write_atomically(path, |f| {
            use std::io::Write;
            f.write_all(text.as_bytes()).map_err(Error::io(path))
        })
    }

    #[test]
    fn a_write_replaces_the_file_whole_and_a_failed_one_leaves_it() {
        let dir = scratch("whole");
        let p = dir.join("a.txt");
        write_text(&p, "one").unwrap();
        write_text(&p, "two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        let failed = write_atomically(&p, |_| Err(Error::Value("no".into())));
        assert!(failed.is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")], "no temporary left");
    }

    #[cfg(unix)]
    #[test]
    fn devices_and_folders_are_refused_and_symlinks_written_through() {
        let dir = scratch("kinds");
        let err = write_text(Path::new("/dev/null"), "x").unwrap_err().to_string();
        assert!(err.contains("/dev/null") && err.contains("character device"), "{err}");
        let err = write_text(&dir, "x").unwrap_err().to_string();
        assert!(err.contains("a folder, not a regular file"), "{err}");
        let target = dir.join("target.txt");
        std::fs::write(&target, "old").unwrap();
        let link = dir.join("link.txt");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        write_text(&link, "new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link is kept");
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        let dangling = dir.join("dangling.txt");
        std::os::unix::fs::symlink(dir.join("missing"), &dangling).unwrap();
        assert!(write_text(&dangling, "x").unwrap_err().to_string().contains("a symlink to nothing"));
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn temporaries_of_dead_writers_are_removed_and_live_ones_kept() {
        let dir = scratch("stale");
        // No process has id 4,000,000,000 (Linux caps them at 2²²); 1 is always alive.
        let dead = dir.join(format!(".m.vdt{TAG}4000000000-0123456789abcdef"));
        let old = dir.join(".m.vdt.tmp-4000000000");
        let live = dir.join(format!(".m.vdt{TAG}1-0123456789abcdef"));
        let other = dir.join(".notes.tmp-4000000000"); // the old pattern for another name: not ours
        for p in [&dead, &old, &live, &other] {
            std::fs::write(p, "x").unwrap();
        }
        assert_eq!(stale_temporaries(&dir, "m.vdt").len(), 2);
        write_text(&dir.join("m.vdt"), "model").unwrap();
        assert!(!dead.exists() && !old.exists());
        assert!(live.exists() && other.exists());
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_planted_at_the_old_temporary_name_is_not_followed() {
        let dir = scratch("planted");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, "keep").unwrap();
        let planted = dir.join(format!(".m.vdt.tmp-{}", std::process::id()));
        std::os::unix::fs::symlink(&victim, &planted).unwrap();
        write_text(&dir.join("m.vdt"), "model").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        assert_eq!(std::fs::read_to_string(dir.join("m.vdt")).unwrap(), "model");
    }
}
