//! Atomic outputs: a file or a whole folder is written under a temporary name beside its
//! target and renamed into place on commit, so a reader sees the old output or the complete
//! new one, never a mix.
//!
//! Temporaries are named `.<name>.tmp-<pid>` (a long name is shortened with a hash so the
//! temporary stays within the 255-byte limit of a file name). Every live temporary is listed in
//! a process-wide registry: [`remove_temporaries`] deletes them (the binary calls it on
//! SIGINT/SIGTERM), dropping an uncommitted one deletes it (every error path), and creating an
//! output first deletes the temporaries of its target left by a process that no longer runs
//! (SIGKILL).

use std::fs::{self, File};
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use crate::error::{Error, Result};

/// The live temporaries of this process.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

fn register(p: &Path) {
    live().push(p.to_path_buf());
}

/// Makes the temporary `p` with `make` and lists it, holding the list meanwhile: a signal's
/// [`remove_temporaries`] then runs before (nothing made yet) or after (it is listed), never
/// between the two.
fn create_listed<T>(p: &Path, make: impl FnOnce() -> io::Result<T>) -> io::Result<T> {
    let mut list = live();
    let made = make()?;
    list.push(p.to_path_buf());
    Ok(made)
}

fn unregister(list: &mut Vec<PathBuf>, p: &Path) {
    list.retain(|q| q != p);
}

/// Deletes every temporary of this process (files and folders) and returns how many there
/// were. Waits for a commit in progress, so an output is whole or absent afterwards. A signal
/// handler (it runs on a normal thread with `ctrlc`) wants [`remove_temporaries_and_exit`],
/// which keeps the command's own thread from making another before the process ends.
pub fn remove_temporaries() -> usize {
    let mut list = live();
    remove_listed(&mut list)
}

/// [`remove_temporaries`], then ends the process with `code` while still holding the list,
/// so that the command's main thread, still running meanwhile, cannot make a temporary after
/// the removal (its next one waits on the list until the process is gone). For a signal
/// handler.
pub fn remove_temporaries_and_exit(code: i32) -> ! {
    let mut list = live();
    remove_listed(&mut list);
    std::process::exit(code)
}

fn remove_listed(list: &mut Vec<PathBuf>) -> usize {
    for p in list.iter() {
        // The command's main thread may still be writing into a temporary folder (the signal
        // came during an output's writing): a file it adds after the listing makes the
        // folder's removal fail as not empty, so the removal is tried again until the folder
        // is gone (then the writer's next file fails). Bounded, in case something else holds
        // the path.
        for _ in 0..MAX_REMOVALS {
            if remove_any(p).is_ok() || fs::symlink_metadata(p).is_err() {
                break;
            }
        }
    }
    let n = list.len();
    list.clear();
    n
}

fn remove_any(p: &Path) -> io::Result<()> {
    match fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => fs::remove_dir_all(p),
        Ok(_) => fs::remove_file(p),
        Err(e) => Err(e),
    }
}

/// Most attempts [`remove_temporaries`] makes at one temporary.
const MAX_REMOVALS: usize = 1000;

/// Longest target name kept whole in a temporary's name, bytes.
const MAX_STEM: usize = 200;

/// The parent folder and the temporary-name stem of `target`.
fn parent_and_stem(target: &Path) -> Result<(PathBuf, String)> {
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = target
        .file_name()
        .ok_or_else(|| Error::io(target, io::Error::other("does not name a file or folder")))?
        .to_string_lossy()
        .into_owned();
    let stem = if name.len() <= MAX_STEM {
        name
    } else {
        let mut cut = MAX_STEM - 20;
        while !name.is_char_boundary(cut) {
            cut -= 1;
        }
        // FNV-1a of the whole name keeps shortened names of different targets apart.
        let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        format!("{}~{hash:016x}", &name[..cut])
    };
    Ok((dir, stem))
}

fn temp_name(stem: &str, kind: &str, pid: u32) -> String {
    format!(".{stem}.{kind}-{pid}")
}

/// Whether process `pid` runs (Linux: `/proc/<pid>`; elsewhere assumed running).
fn running(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Deletes `target`'s temporaries left by processes that no longer run; an interrupted
/// folder swap (`.old-<pid>` left, target missing) is undone so the previous output returns.
fn clean_stale(dir: &Path, stem: &str) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let me = std::process::id();
    let target = dir.join(stem);
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        for kind in ["tmp", "old"] {
            let prefix = format!(".{stem}.{kind}-");
            // `<pid>` or `<pid><suffix>` (a [`TempPath`] with a suffix).
            let Some(pid) = name.strip_prefix(&prefix).and_then(|p| {
                let digits = p.bytes().take_while(u8::is_ascii_digit).count();
                p[..digits].parse::<u32>().ok()
            }) else {
                continue;
            };
            if pid == me || running(pid) {
                continue;
            }
            let path = entry.path();
            if kind == "old" && fs::symlink_metadata(&target).is_err() {
                let _ = fs::rename(&path, &target);
            } else {
                let _ = remove_any(&path);
            }
        }
    }
}

/// A file that appears at its path only once [`Sink::commit`](super::Sink::commit) succeeds.
///
/// Writes go to `.<name>.tmp-<pid>` in the same directory; commit syncs it and renames it over
/// the target, so a reader sees either the old file or the complete new one. Dropping an
/// uncommitted `AtomicFile` removes the temporary file, and so does [`remove_temporaries`].
#[derive(Debug)]
pub struct AtomicFile {
    file: Option<File>,
    tmp: PathBuf,
    target: PathBuf,
}

impl AtomicFile {
    /// Starts writing a replacement for `target`.
    pub fn create(target: &Path) -> Result<Self> {
        let (dir, stem) = parent_and_stem(target)?;
        clean_stale(&dir, &stem);
        let tmp = dir.join(temp_name(&stem, "tmp", std::process::id()));
        let file = create_listed(&tmp, || File::create(&tmp)).map_err(|e| Error::io(&tmp, e))?;
        Ok(AtomicFile {
            file: Some(file),
            tmp,
            target: target.to_path_buf(),
        })
    }

    /// Writes all of `contents` to `target` atomically.
    pub fn write_all_to(target: &Path, contents: &[u8]) -> Result<()> {
        let mut f = AtomicFile::create(target)?;
        f.write_all(contents).map_err(|e| Error::io(target, e))?;
        super::Sink::commit(f).map_err(|e| Error::io(target, e))
    }

    /// The path the file will have once committed.
    pub fn target(&self) -> &Path {
        &self.target
    }

    fn file(&mut self) -> io::Result<&mut File> {
        self.file
            .as_mut()
            .ok_or_else(|| io::Error::other("atomic file already committed"))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file()?.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.file()?.seek(pos)
    }
}

impl super::Sink for AtomicFile {
    fn commit(mut self) -> io::Result<()> {
        let file = self
            .file
            .take()
            .ok_or_else(|| io::Error::other("atomic file already committed"))?;
        let mut list = live();
        let r = file.sync_all().and_then(|()| {
            drop(file);
            fs::rename(&self.tmp, &self.target)
        });
        if r.is_err() {
            let _ = fs::remove_file(&self.tmp);
        }
        unregister(&mut list, &self.tmp);
        r
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let mut list = live();
            let _ = fs::remove_file(&self.tmp);
            unregister(&mut list, &self.tmp);
        }
    }
}

/// A temporary path beside a target for writers that take a path (plotters): registered like
/// every temporary, deleted when dropped unless [`TempPath::persist`] renamed it into place.
#[derive(Debug)]
pub struct TempPath {
    tmp: PathBuf,
    target: PathBuf,
    done: bool,
}

impl TempPath {
    /// `.<name>.tmp-<pid><suffix>` beside `target` (`suffix` keeps an extension that the
    /// writer needs, such as `.png`).
    pub fn beside(target: &Path, suffix: &str) -> Result<Self> {
        let (dir, stem) = parent_and_stem(target)?;
        clean_stale(&dir, &stem);
        let tmp = dir.join(format!(
            "{}{suffix}",
            temp_name(&stem, "tmp", std::process::id())
        ));
        register(&tmp);
        Ok(TempPath {
            tmp,
            target: target.to_path_buf(),
            done: false,
        })
    }

    /// Where to write.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Renames the written file over the target.
    pub fn persist(mut self) -> Result<()> {
        let mut list = live();
        let r = fs::rename(&self.tmp, &self.target);
        if r.is_err() {
            let _ = fs::remove_file(&self.tmp);
        }
        unregister(&mut list, &self.tmp);
        self.done = true;
        r.map_err(|e| Error::io(&self.target, e))
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        if !self.done {
            let mut list = live();
            let _ = fs::remove_file(&self.tmp);
            unregister(&mut list, &self.tmp);
        }
    }
}

/// A folder of outputs that appear together or not at all.
///
/// Files are written into [`AtomicDir::path`], a temporary sibling `.<name>.tmp-<pid>` of the
/// target; [`AtomicDir::commit`] swaps it into place. Entries of an existing target that the
/// new output does not hold are carried over (hard-linked, or copied where links fail), so a
/// user's other files survive; the previous output stays intact until the swap. Dropping an
/// uncommitted `AtomicDir` deletes the temporary folder.
#[derive(Debug)]
pub struct AtomicDir {
    tmp: PathBuf,
    old: PathBuf,
    target: PathBuf,
    committed: bool,
}

impl AtomicDir {
    /// Starts a replacement for the folder `target` (which need not exist).
    pub fn create(target: &Path) -> Result<Self> {
        if target.file_name().is_none_or(|n| n == "." || n == "..") {
            return Err(Error::io(
                target,
                io::Error::other("an output folder needs a name (not '.' or '..')"),
            ));
        }
        if fs::symlink_metadata(target).is_ok_and(|m| !m.is_dir()) {
            return Err(Error::io(
                target,
                io::Error::other("exists and is not a folder"),
            ));
        }
        let (dir, stem) = parent_and_stem(target)?;
        fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        clean_stale(&dir, &stem);
        let pid = std::process::id();
        let tmp = dir.join(temp_name(&stem, "tmp", pid));
        let old = dir.join(temp_name(&stem, "old", pid));
        create_listed(&tmp, || match fs::symlink_metadata(&tmp) {
            Ok(_) => remove_any(&tmp).and_then(|()| fs::create_dir(&tmp)),
            Err(_) => fs::create_dir(&tmp),
        })
        .map_err(|e| Error::io(&tmp, e))?;
        Ok(AtomicDir {
            tmp,
            old,
            target: target.to_path_buf(),
            committed: false,
        })
    }

    /// Where to write the outputs until the commit.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// The folder the outputs will be in once committed.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Swaps the new folder into place (holding off [`remove_temporaries`] meanwhile).
    pub fn commit(mut self) -> Result<()> {
        let mut list = live();
        let r = self.swap(&mut list);
        if r.is_err() {
            let _ = remove_any(&self.tmp);
        }
        unregister(&mut list, &self.tmp);
        unregister(&mut list, &self.old);
        self.committed = true;
        r
    }

    fn swap(&self, list: &mut Vec<PathBuf>) -> Result<()> {
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |e| Error::io(p, e)
        };
        if fs::symlink_metadata(&self.target).is_ok() {
            carry_over(&self.target, &self.tmp).map_err(io(&self.target))?;
            if fs::symlink_metadata(&self.old).is_ok() {
                remove_any(&self.old).map_err(io(&self.old))?;
            }
            list.push(self.old.clone());
            fs::rename(&self.target, &self.old).map_err(io(&self.target))?;
            if let Err(e) = fs::rename(&self.tmp, &self.target) {
                let _ = fs::rename(&self.old, &self.target);
                return Err(Error::io(&self.target, e));
            }
            let _ = fs::remove_dir_all(&self.old);
        } else {
            fs::rename(&self.tmp, &self.target).map_err(io(&self.target))?;
        }
        Ok(())
    }
}

/// Links (or copies) into `to` every entry of `from` that `to` lacks, recursively into
/// folders both have.
fn carry_over(from: &Path, to: &Path) -> io::Result<()> {
    for entry in fs::read_dir(from)? {
        let entry = entry?;
        let src = entry.path();
        let dst = to.join(entry.file_name());
        let kind = entry.file_type()?;
        match fs::symlink_metadata(&dst) {
            Ok(m) if m.is_dir() && kind.is_dir() => carry_over(&src, &dst)?,
            Ok(_) => {}
            Err(_) if kind.is_dir() => {
                fs::create_dir(&dst)?;
                carry_over(&src, &dst)?;
            }
            Err(_) if kind.is_symlink() => {
                let link = fs::read_link(&src)?;
                #[cfg(unix)]
                std::os::unix::fs::symlink(link, &dst)?;
                #[cfg(not(unix))]
                let _ = link;
            }
            Err(_) => {
                if fs::hard_link(&src, &dst).is_err() {
                    fs::copy(&src, &dst)?;
                }
            }
        }
    }
    Ok(())
}

impl Drop for AtomicDir {
    fn drop(&mut self) {
        if !self.committed {
            let mut list = live();
            let _ = remove_any(&self.tmp);
            unregister(&mut list, &self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::Sink;

    #[test]
    fn appears_only_on_commit() {
        let dir = tempfile::tempdir().expect("tempdir");
        let target = dir.path().join("out.bin");
        let mut f = AtomicFile::create(&target).expect("create");
        f.write_all(b"abc").expect("write");
        assert!(!target.exists());
        f.commit().expect("commit");
        assert_eq!(fs::read(&target).expect("read"), b"abc");
    }

    #[test]
    fn dropped_leaves_nothing() {
        let dir = tempfile::tempdir().expect("tempdir");
        let target = dir.path().join("out.bin");
        fs::write(&target, b"old").expect("write old");
        {
            let mut f = AtomicFile::create(&target).expect("create");
            f.write_all(b"new").expect("write");
        }
        assert_eq!(fs::read(&target).expect("read"), b"old");
        assert_eq!(fs::read_dir(dir.path()).expect("ls").count(), 1);
    }

    /// The pid of a process that has ended.
    fn dead_pid() -> u32 {
        let mut c = std::process::Command::new("true").spawn().expect("spawn");
        let pid = c.id();
        c.wait().expect("wait");
        assert!(!running(pid));
        pid
    }

    #[test]
    fn long_names_fit_and_stale_temporaries_are_cleaned() {
        let dir = tempfile::tempdir().expect("tempdir");
        // 254 bytes: the old temporary name (".NAME.tmp-PID") was longer than 255.
        let name = "x".repeat(250) + ".txt";
        let target = dir.path().join(&name);
        AtomicFile::write_all_to(&target, b"long").expect("long name");
        assert_eq!(fs::read(&target).expect("read"), b"long");
        // A temporary of a killed process, for this target and for another.
        let (_, stem) = parent_and_stem(&target).expect("stem");
        let dead = dead_pid();
        let stale = dir.path().join(temp_name(&stem, "tmp", dead));
        fs::write(&stale, b"partial").expect("write");
        let other = dir.path().join(format!(".other.tmp-{dead}"));
        fs::write(&other, b"x").expect("write");
        AtomicFile::write_all_to(&target, b"again").expect("write");
        assert!(!stale.exists());
        assert!(other.exists(), "another target's temporary is left alone");
    }

    #[test]
    fn a_folder_appears_whole_and_keeps_foreign_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        let target = dir.path().join("out");
        fs::create_dir(&target).expect("mkdir");
        fs::write(target.join("left.aedat"), b"old left").expect("w");
        fs::write(target.join("truth.yaml"), b"old truth").expect("w");
        fs::write(target.join("notes.md"), b"mine").expect("w");
        let d = AtomicDir::create(&target).expect("create");
        fs::write(d.path().join("left.aedat"), b"new left").expect("w");
        fs::write(d.path().join("truth.yaml"), b"new truth").expect("w");
        // Until the commit the old output is intact.
        assert_eq!(fs::read(target.join("left.aedat")).expect("r"), b"old left");
        d.commit().expect("commit");
        assert_eq!(fs::read(target.join("left.aedat")).expect("r"), b"new left");
        assert_eq!(
            fs::read(target.join("truth.yaml")).expect("r"),
            b"new truth"
        );
        assert_eq!(fs::read(target.join("notes.md")).expect("r"), b"mine");
        assert_eq!(
            fs::read_dir(dir.path()).expect("ls").count(),
            1,
            "no leftovers"
        );
        // Dropped uncommitted: the old output stays, the temporary goes.
        let d = AtomicDir::create(&target).expect("create");
        fs::write(d.path().join("left.aedat"), b"half").expect("w");
        drop(d);
        assert_eq!(fs::read(target.join("left.aedat")).expect("r"), b"new left");
        assert_eq!(fs::read_dir(dir.path()).expect("ls").count(), 1);
        assert!(AtomicDir::create(Path::new(".")).is_err());
    }

    #[test]
    fn an_interrupted_swap_is_undone_by_the_next_run() {
        let dir = tempfile::tempdir().expect("tempdir");
        let target = dir.path().join("out");
        let dead = dead_pid();
        // Killed between its two renames: the old output moved aside, the new one complete.
        let old = dir.path().join(temp_name("out", "old", dead));
        fs::create_dir(&old).expect("mkdir");
        fs::write(old.join("a"), b"previous").expect("w");
        let tmp = dir.path().join(temp_name("out", "tmp", dead));
        fs::create_dir(&tmp).expect("mkdir");
        fs::write(tmp.join("a"), b"unconfirmed").expect("w");
        let d = AtomicDir::create(&target).expect("create");
        assert_eq!(fs::read(target.join("a")).expect("r"), b"previous");
        assert!(!old.exists() && !tmp.exists());
        drop(d);
    }
}
