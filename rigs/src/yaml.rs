//! Bounded reading of YAML (and other small text) files: every rig, board, bias, calibration
//! and predictor configuration file goes through [`read_text`] and [`check`] before a parser
//! sees it, so a file from `/dev/zero`, a 50 MB list or 100 000 nested `[` is refused in
//! constant memory and time instead of exhausting them.
//!
//! Limits: [`MAX_TEXT_BYTES`] per file and [`MAX_NESTING`] levels of flow (`[`, `{`) and block
//! (indentation) nesting. Real files of evade's kinds are a few KiB and a few levels deep.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// The largest configuration or calibration file read, bytes.
pub const MAX_TEXT_BYTES: u64 = 4 << 20;
/// The deepest nesting accepted.
pub const MAX_NESTING: usize = 64;

/// Reads `path` as UTF-8 text of at most [`MAX_TEXT_BYTES`], then [`check`]s it.
pub fn read_text(path: &Path) -> Result<String> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut bytes = Vec::new();
    file.take(MAX_TEXT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > MAX_TEXT_BYTES {
        return Err(Error::Config {
            path: path.into(),
            reason: format!("larger than {MAX_TEXT_BYTES} bytes: not a configuration file"),
        });
    }
    let text = String::from_utf8(bytes).map_err(|e| Error::Config {
        path: path.into(),
        reason: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })?;
    check(&text).map_err(|reason| Error::Config {
        path: path.into(),
        reason,
    })?;
    Ok(text)
}

/// Refuses text larger than [`MAX_TEXT_BYTES`] or nested deeper than [`MAX_NESTING`] (flow
/// brackets outside quotes and comments, or indentation levels), in one linear pass.
pub fn check(text: &str) -> Result<(), String> {
    if text.len() as u64 > MAX_TEXT_BYTES {
        return Err(format!("larger than {MAX_TEXT_BYTES} bytes"));
    }
    let mut flow = 0usize;
    let mut indents: Vec<usize> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let content = line.trim_start_matches([' ', '-']);
        if content.is_empty() || content.starts_with('#') {
            continue;
        }
        if flow == 0 {
            let indent = line.len() - content.len();
            while indents.last().is_some_and(|&i| i >= indent) {
                indents.pop();
            }
            indents.push(indent);
            if indents.len() > MAX_NESTING {
                return Err(format!(
                    "line {}: nested more than {MAX_NESTING} levels deep",
                    n + 1
                ));
            }
        }
        let mut quote: Option<char> = None;
        for c in line.chars() {
            match (quote, c) {
                (Some(q), c) if c == q => quote = None,
                (Some(_), _) => {}
                (None, '"' | '\'') => quote = Some(c),
                (None, '#') => break,
                (None, '[' | '{') => {
                    flow += 1;
                    if flow + indents.len() > MAX_NESTING {
                        return Err(format!(
                            "line {}: nested more than {MAX_NESTING} levels deep",
                            n + 1
                        ));
                    }
                }
                (None, ']' | '}') => flow = flow.saturating_sub(1),
                _ => {}
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_or_large_text_is_refused_quickly() {
        let deep = "[".repeat(100_000);
        let started = std::time::Instant::now();
        assert!(
            check(&deep)
                .expect_err("deep")
                .contains("nested more than 64")
        );
        let mut block = String::new();
        for i in 0..100 {
            block.push_str(&" ".repeat(i));
            block.push_str("a:\n");
        }
        assert!(check(&block).expect_err("deep").contains("nested"));
        assert!(started.elapsed().as_secs_f64() < 1.0);
        // Ordinary files pass: quotes and comments do not count.
        check("a: [1, [2, 3], {b: 4}]\nc: \"[[[[\" # [[[[\nd:\n  - e: 1\n    f: [5]\n")
            .expect("plain");
    }

    #[test]
    fn read_text_is_bounded() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("zero.yaml");
        std::os::unix::fs::symlink("/dev/zero", &link).expect("symlink");
        let e = read_text(&link).expect_err("endless").to_string();
        assert!(e.contains("zero.yaml") && e.contains("larger than"), "{e}");
        let list = dir.path().join("list.yaml");
        std::fs::write(&list, "- 1\n".repeat(2_000_000)).expect("write");
        let e = read_text(&list).expect_err("large").to_string();
        assert!(e.contains("larger than"), "{e}");
    }
}
