//! Multi-file outputs that appear together: a command writes its files into a temporary
//! sibling of `--out` that replaces it as a whole (see [`AtomicDir`]).

use std::path::{Path, PathBuf};

use evade_rigs::recording::AtomicDir;

/// Runs `write` on a temporary folder and swaps it into `out`; the files `write` reports are
/// returned as they are named after the swap. On an error nothing of the new set appears and
/// a previous `out` stays as it was.
pub fn write_set(
    out: &Path,
    write: impl FnOnce(&Path) -> anyhow::Result<Vec<PathBuf>>,
) -> anyhow::Result<Vec<PathBuf>> {
    let set = AtomicDir::create(out)?;
    let files = write(set.path())?;
    let tmp = set.path().to_path_buf();
    set.commit()?;
    Ok(files
        .into_iter()
        .map(|f| match f.strip_prefix(&tmp) {
            Ok(rel) => out.join(rel),
            Err(_) => f,
        })
        .collect())
}
