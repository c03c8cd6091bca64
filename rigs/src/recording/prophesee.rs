//! The `%` text header that Prophesee `.raw` (EVT 2.0 / 3.0) and `.dat` files start with.
//!
//! Lines `% key value\n` up to a `% end` line or, in files without one (2020-era samples), up to
//! the first line that does not start with `%`. The sensor size comes from, in this order:
//! `% format EVT3;height=720;width=1280`, `% geometry 1280x720`, `% Width 640` / `% Height 480`
//! (DAT), and otherwise from the HAL plugin the file names (`hal_plugin_gen3_fx3` is a 640x480
//! Gen3 sensor, `hal_plugin_gen41_evk3` a 1280x720 Gen4.1).

use std::io::Read;
use std::path::Path;

use super::Geometry;
use super::chunked::Chunked;
use crate::error::{Error, Result};

/// Longest header line accepted; a longer one means the file is not a Prophesee file.
const MAX_LINE: usize = 64 * 1024;
/// Longest header accepted.
const MAX_HEADER: u64 = 1 << 20;

/// The event encoding a `.raw` header names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// EVT 2.0: 32-bit words.
    Evt2,
    /// EVT 2.1: 64-bit vectorised words (recognised, not decoded).
    Evt21,
    /// EVT 3.0: 16-bit words.
    Evt3,
}

/// What a Prophesee header says.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// The `% key value` lines in file order (key without the `%`, value trimmed).
    pub fields: Vec<(String, String)>,
    /// Header length in bytes: the offset of the first event byte.
    pub len: u64,
}

impl Header {
    /// The first value of `key` (case-insensitive).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(key))
            .map(|(_, v)| v.as_str())
    }

    /// The encoding from `% evt 3.0` or `% format EVT3;...`, if named.
    pub fn encoding(&self) -> Option<Encoding> {
        if let Some(f) = self.get("format") {
            let name = f.split(';').next().unwrap_or("").trim();
            return encoding_from_name(name);
        }
        self.get("evt").and_then(encoding_from_name)
    }

    /// The sensor size the header states or implies.
    pub fn geometry(&self) -> Option<Geometry> {
        if let Some(f) = self.get("format") {
            let (mut w, mut h) = (None, None);
            for part in f.split(';').skip(1) {
                if let Some((k, v)) = part.split_once('=') {
                    match k.trim() {
                        "width" => w = v.trim().parse::<u16>().ok(),
                        "height" => h = v.trim().parse::<u16>().ok(),
                        _ => {}
                    }
                }
            }
            if let Some(g) = geometry_of(w, h) {
                return Some(g);
            }
        }
        if let Some(g) = self.get("geometry").and_then(|v| {
            let (w, h) = v.split_once(['x', 'X'])?;
            geometry_of(w.trim().parse().ok(), h.trim().parse().ok())
        }) {
            return Some(g);
        }
        let dim = |k| self.get(k).and_then(|v| v.parse::<u16>().ok());
        if let Some(g) = geometry_of(dim("Width"), dim("Height")) {
            return Some(g);
        }
        let plugin = self.get("plugin_name")?.to_ascii_lowercase();
        let (width, height) = if plugin.contains("gen41")
            || plugin.contains("gen4")
            || plugin.contains("imx636")
            || plugin.contains("evk4")
        {
            (1280, 720)
        } else if plugin.contains("genx320") {
            (320, 320)
        } else if plugin.contains("gen3") || plugin.contains("gen31") {
            (640, 480)
        } else {
            return None;
        };
        Some(Geometry { width, height })
    }

    /// A source name: the plugin and serial number, when present.
    pub fn source(&self) -> Option<String> {
        match (self.get("plugin_name"), self.get("serial_number")) {
            (Some(p), Some(s)) => Some(format!("{p} {s}")),
            (Some(p), None) => Some(p.into()),
            (None, Some(s)) => Some(format!("Prophesee {s}")),
            (None, None) => None,
        }
    }
}

fn geometry_of(w: Option<u16>, h: Option<u16>) -> Option<Geometry> {
    match (w, h) {
        (Some(width), Some(height)) if width > 0 && height > 0 => Some(Geometry { width, height }),
        _ => None,
    }
}

fn encoding_from_name(name: &str) -> Option<Encoding> {
    match name.trim().to_ascii_lowercase().as_str() {
        "2.0" | "evt2" | "evt2.0" => Some(Encoding::Evt2),
        "2.1" | "evt21" | "evt2.1" => Some(Encoding::Evt21),
        "3.0" | "evt3" | "evt3.0" => Some(Encoding::Evt3),
        _ => None,
    }
}

/// What the first bytes of a file say, for format detection: `Some(encoding)` for a `.raw`
/// header naming one, `Some(None)` for a `%` header without an encoding (DAT, or a `.raw`
/// without `% evt`), `None` when `head` does not start with a `%` header line.
pub(crate) fn sniff(head: &[u8]) -> Option<Option<Encoding>> {
    if !head.starts_with(b"% ") && !head.starts_with(b"%\n") {
        return None;
    }
    let mut h = Header::default();
    for line in head.split(|&b| b == b'\n') {
        let Some(rest) = line.strip_prefix(b"%") else {
            break;
        };
        let text = String::from_utf8_lossy(rest);
        let text = text.trim();
        if text == "end" {
            break;
        }
        if let Some((k, v)) = text.split_once(' ') {
            h.fields.push((k.into(), v.trim().into()));
        }
    }
    Some(h.encoding())
}

/// Reads the header from the start of `src`, leaving the window at the first event byte.
pub(crate) fn read_header<R: Read>(src: &mut Chunked<R>, path: &Path) -> Result<Header> {
    let mut h = Header::default();
    loop {
        if !src.fill_to(1).map_err(|e| Error::io(path, e))? || src.window()[0] != b'%' {
            break;
        }
        let end = loop {
            if let Some(i) = memchr::memchr(b'\n', src.window()) {
                break i;
            }
            if src.window().len() > MAX_LINE {
                return Err(Error::corrupt(
                    path,
                    src.offset(),
                    format!("header line longer than {MAX_LINE} bytes"),
                ));
            }
            if src.fill().map_err(|e| Error::io(path, e))? == 0 {
                return Err(Error::corrupt(
                    path,
                    src.offset(),
                    "header line without an end (no events follow the header)",
                ));
            }
        };
        if src.offset() + end as u64 > MAX_HEADER {
            return Err(Error::corrupt(
                path,
                src.offset(),
                format!("header longer than {MAX_HEADER} bytes"),
            ));
        }
        let text = String::from_utf8_lossy(&src.window()[1..end]);
        let text = text.trim().to_string();
        src.consume(end + 1);
        if text == "end" {
            break;
        }
        match text.split_once(' ') {
            Some((k, v)) => h.fields.push((k.into(), v.trim().into())),
            None if !text.is_empty() => h.fields.push((text, String::new())),
            None => {}
        }
    }
    h.len = src.offset();
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &[u8]) -> Header {
        let mut src = Chunked::new(text, 16);
        read_header(&mut src, Path::new("h.raw")).expect("header")
    }

    #[test]
    fn reads_keys_geometry_and_encoding() {
        let h = parse(b"% evt 3.0\n% format EVT3;height=720;width=1280\n% end\n\x00\x80");
        assert_eq!(h.encoding(), Some(Encoding::Evt3));
        assert_eq!(
            h.geometry(),
            Some(Geometry {
                width: 1280,
                height: 720
            })
        );
        assert_eq!(h.len, 52);
        let h = parse(b"% evt 2.0\n% plugin_name hal_plugin_gen3_fx3\n\x00\x80");
        assert_eq!(h.encoding(), Some(Encoding::Evt2));
        assert_eq!(
            h.geometry(),
            Some(Geometry {
                width: 640,
                height: 480
            })
        );
        let h = parse(b"% Version 2\n% Width 304\n% Height 240\n\x00\x08");
        assert_eq!(h.encoding(), None);
        assert_eq!(
            h.geometry(),
            Some(Geometry {
                width: 304,
                height: 240
            })
        );
        assert_eq!(
            parse(b"% geometry 346x260\n").geometry().map(|g| g.width),
            Some(346)
        );
    }

    #[test]
    fn unterminated_line_is_an_error() {
        let mut src = Chunked::new(&b"% evt 3.0"[..], 4);
        let e = read_header(&mut src, Path::new("h.raw")).expect_err("no newline");
        assert!(e.to_string().contains("h.raw"), "{e}");
    }

    #[test]
    fn sniffs() {
        assert_eq!(sniff(b"% evt 3.0\n"), Some(Some(Encoding::Evt3)));
        assert_eq!(sniff(b"% Date x\n% evt 2.0\n"), Some(Some(Encoding::Evt2)));
        assert_eq!(sniff(b"% Version 2\n"), Some(None));
        assert_eq!(sniff(b"#!AER"), None);
    }
}
