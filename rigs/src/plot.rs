//! Figures written as SVG and PNG side by side (plotters), atomically, with the system's
//! sans-serif font (fontconfig) registered for PNG text. Enabled by the `plot` feature, so the onboard runtime does not
//! carry a plotting library.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::recording::TempPath;

/// Something that can draw itself on any plotters backend.
pub trait Figure {
    /// Draws on `root`, already filled white (the caller presents it); `text` is false when no
    /// font is available (draw no labels then).
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static;
}

/// The largest font file read, bytes.
const MAX_FONT_BYTES: u64 = 32 << 20;

/// The system's sans-serif font file as fontconfig resolves it (`fc-match`), read once; no
/// font path is hard-coded. An error without fontconfig or a font.
fn system_sans_serif() -> Result<&'static [u8], String> {
    let out = std::process::Command::new("fc-match")
        .args(["-f", "%{file}", "sans-serif"])
        .output()
        .map_err(|e| format!("fc-match (fontconfig) did not run: {e}"))?;
    let path = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if !out.status.success() || path.is_empty() {
        return Err("fc-match found no sans-serif font".into());
    }
    let len = std::fs::metadata(&path)
        .map_err(|e| format!("{path}: {e}"))?
        .len();
    if len > MAX_FONT_BYTES {
        return Err(format!(
            "{path}: {len} bytes, more than a font file should be"
        ));
    }
    let bytes = std::fs::read(&path).map_err(|e| format!("{path}: {e}"))?;
    Ok(Box::leak(bytes.into_boxed_slice()))
}

/// Registers the system's sans-serif font (found by fontconfig) for PNG text, once; false when
/// there is none or plotters refuses it (then figures are drawn without labels, with a
/// warning). `scripts/setup.sh` installs fontconfig and DejaVu.
pub fn register_font() -> bool {
    use std::sync::OnceLock;
    static DONE: OnceLock<bool> = OnceLock::new();
    *DONE.get_or_init(|| {
        let font = system_sans_serif().and_then(|f| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, f)
                .map_err(|_| "plotters refused the font".to_string())
        });
        match font {
            Ok(()) => true,
            Err(why) => {
                tracing::warn!("{why}: figures have no labels");
                false
            }
        }
    })
}

/// Writes `dir/stem.svg` and `dir/stem.png` (`size` pixels), each through a temporary file
/// and a rename; returns both paths. Errors are messages naming the file.
pub fn write_svg_png(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    figure: &impl Figure,
) -> Result<[PathBuf; 2], String> {
    let text = register_font();
    // Each file is rendered to a registered temporary that is deleted on any error (or
    // signal) and renamed into place only when complete.
    let svg = dir.join(format!("{stem}.svg"));
    let tmp_svg = TempPath::beside(&svg, ".svg").map_err(|e| e.to_string())?;
    render(
        SVGBackend::new(tmp_svg.path(), size).into_drawing_area(),
        figure,
        text,
    )
    .map_err(|e| format!("{}: {e}", svg.display()))?;
    tmp_svg.persist().map_err(|e| e.to_string())?;
    let png = dir.join(format!("{stem}.png"));
    let tmp_png = TempPath::beside(&png, ".png").map_err(|e| e.to_string())?;
    render(
        BitMapBackend::new(tmp_png.path(), size).into_drawing_area(),
        figure,
        text,
    )
    .map_err(|e| format!("{}: {e}", png.display()))?;
    tmp_png.persist().map_err(|e| e.to_string())?;
    Ok([svg, png])
}

/// White background, the figure, then the file.
fn render<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    figure: &impl Figure,
    text: bool,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    figure.draw(root.clone(), text)?;
    root.present().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Blank;

    impl Figure for Blank {
        fn draw<DB: DrawingBackend>(
            &self,
            _root: DrawingArea<DB, plotters::coord::Shift>,
            _text: bool,
        ) -> Result<(), String>
        where
            DB::ErrorType: 'static,
        {
            Ok(())
        }
    }

    /// The system's sans-serif font registers and draws text (CI's setup installs it).
    #[test]
    fn the_system_font_draws_labels() {
        assert!(register_font());
        let (w, h) = (120u32, 40u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.draw_text(
                "σ 0.5 ms",
                &("sans-serif", 20).into_font().color(&BLACK),
                (5, 5),
            )
            .expect("text");
            root.present().expect("present");
        }
        let inked = buf.chunks(3).filter(|p| p[0] < 128).count();
        assert!(inked > 50, "{inked} dark pixels");
    }

    /// Issue 18 item 6: a failed rename (here onto a folder) leaves no temporary file.
    #[test]
    fn a_failed_write_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("tempdir");
        write_svg_png(dir.path(), "ok", (40, 30), &Blank).expect("writes");
        std::fs::create_dir(dir.path().join("bad.png")).expect("mkdir");
        let err = write_svg_png(dir.path(), "bad", (40, 30), &Blank).expect_err("png fails");
        assert!(err.contains("bad.png"), "{err}");
        let mut names: Vec<String> = std::fs::read_dir(dir.path())
            .expect("ls")
            .map(|e| e.expect("e").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["bad.png", "bad.svg", "ok.png", "ok.svg"]);
    }
}
