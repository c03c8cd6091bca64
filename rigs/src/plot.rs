//! Figures written as SVG and PNG side by side (plotters), atomically, with a bundled DejaVu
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

/// DejaVu Sans 2.37, bundled (`rigs/assets/`, Bitstream Vera licence beside it), so figures
/// have the same labels on every machine and no system font path is looked up.
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled sans-serif font for PNG text; false only if plotters refuses it
/// (then figures are drawn without labels, with a warning).
pub fn register_font() -> bool {
    use std::sync::OnceLock;
    static DONE: OnceLock<bool> = OnceLock::new();
    *DONE.get_or_init(|| {
        let ok =
            plotters::style::register_font("sans-serif", FontStyle::Normal, DEJAVU_SANS).is_ok();
        if !ok {
            tracing::warn!("the bundled DejaVu Sans font was refused: figures have no labels");
        }
        ok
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

    /// The bundled font registers and draws text, with no system font installed or looked up.
    #[test]
    fn the_bundled_font_draws_labels() {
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
