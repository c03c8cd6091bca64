//! Figures written as SVG and PNG side by side (plotters), atomically, with a system DejaVu
//! font registered for PNG text. Enabled by the `plot` feature, so the onboard runtime does not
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

/// Registers a system sans-serif font for text; false if none is found.
pub fn register_font() -> bool {
    use std::sync::OnceLock;
    static DONE: OnceLock<bool> = OnceLock::new();
    *DONE.get_or_init(|| {
        for p in [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        ] {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        tracing::warn!("no DejaVu font found (install fonts-dejavu-core): figures have no labels");
        false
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
