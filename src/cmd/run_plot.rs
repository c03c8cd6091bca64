//! The pictures of `evade run --plot DIR`: measurements and EKF estimates of u, v and d over
//! time (the paper's Fig. 9) and the estimated 3D trajectory against the truth (Fig. 10).

use std::path::{Path, PathBuf};

use anyhow::Context;
use evade_rigs::plot::{Figure, write_svg_png};
use evade_rigs::sim::truth::ThrowTruth;
use evade_runtime::Output;
use evade_runtime::RectifiedRig;
use nalgebra::Vector3;
use plotters::prelude::*;

/// What a run produced, for plotting.
pub struct History {
    geom: RectifiedRig,
    /// `(t_s, u, v, d)` of each measurement.
    measurements: Vec<(f64, f64, f64, f64)>,
    /// `(t_s, u, v, d)` of each EKF state, projected back to the image.
    estimates: Vec<(f64, f64, f64, f64)>,
    /// `(t_s, p)` of each EKF state, body frame.
    positions: Vec<(f64, Vector3<f64>)>,
    /// Times of warnings, s.
    warnings: Vec<f64>,
}

impl History {
    /// An empty history for `geom`.
    pub fn new(geom: &RectifiedRig) -> Self {
        History {
            geom: geom.clone(),
            measurements: Vec::new(),
            estimates: Vec::new(),
            positions: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Records an output.
    pub fn push(&mut self, o: &Output) {
        match *o {
            Output::Measurement {
                t_us,
                u_px,
                v_px,
                d_px,
                ..
            } => self
                .measurements
                .push((t_us as f64 * 1e-6, u_px, v_px, d_px)),
            Output::State { t_us, p_m, .. } => {
                let p = Vector3::from(p_m);
                let t = t_us as f64 * 1e-6;
                self.positions.push((t, p));
                // Body -> rectified frame -> (u, v, d).
                let r = self.geom.rect_to_body_rotation();
                let origin = self.geom.rect_to_body(&Vector3::zeros());
                let rect = r.transpose() * (p - origin);
                if let Some(uvd) = self.geom.project(&rect) {
                    self.estimates.push((t, uvd.x, uvd.y, uvd.z));
                }
            }
            Output::Warning { t_us, .. } => self.warnings.push(t_us as f64 * 1e-6),
        }
    }
}

struct Fig9<'a>(&'a History);

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    if lo.is_finite() && hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    } else if lo.is_finite() {
        (lo - 1.0, lo + 1.0)
    } else {
        (0.0, 1.0)
    }
}

impl Figure for Fig9<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let h = self.0;
        let tr = range(
            h.measurements
                .iter()
                .map(|m| m.0)
                .chain(h.estimates.iter().map(|m| m.0)),
        );
        let panels = root.split_evenly((3, 1));
        for (k, (area, name)) in panels
            .iter()
            .zip(["u (px)", "v (px)", "d (px)"])
            .enumerate()
        {
            let pick = |m: &(f64, f64, f64, f64)| [m.1, m.2, m.3][k];
            let yr = range(
                h.measurements
                    .iter()
                    .map(pick)
                    .chain(h.estimates.iter().map(pick)),
            );
            let mut b = ChartBuilder::on(area);
            b.margin(8).x_label_area_size(30).y_label_area_size(50);
            let mut chart = b.build_cartesian_2d(tr.0..tr.1, yr.0..yr.1).map_err(e)?;
            if text {
                chart
                    .configure_mesh()
                    .x_desc("t (s)")
                    .y_desc(name)
                    .draw()
                    .map_err(e)?;
            }
            chart
                .draw_series(
                    h.measurements
                        .iter()
                        .map(|m| Circle::new((m.0, pick(m)), 2, RED.filled())),
                )
                .map_err(e)?;
            chart
                .draw_series(LineSeries::new(
                    h.estimates.iter().map(|m| (m.0, pick(m))),
                    BLUE.stroke_width(2),
                ))
                .map_err(e)?;
            if let Some(&w) = h.warnings.first() {
                chart
                    .draw_series(LineSeries::new(
                        [(w, yr.0), (w, yr.1)],
                        BLACK.stroke_width(1),
                    ))
                    .map_err(e)?;
            }
        }
        Ok(())
    }
}

struct Fig10<'a>(&'a History, Option<&'a ThrowTruth>);

impl Figure for Fig10<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let (h, truth) = (self.0, self.1);
        let truth_pts: Vec<Vector3<f64>> = truth
            .map(|t| t.trajectory.iter().map(|s| Vector3::from(s.p_m)).collect())
            .unwrap_or_default();
        let panels = root.split_evenly((1, 2));
        for (area, (axis, name)) in panels.iter().zip([(0usize, "X (m)"), (1, "Y (m)")]) {
            let zr = range(
                h.positions
                    .iter()
                    .map(|p| p.1.z)
                    .chain(truth_pts.iter().map(|p| p.z)),
            );
            let ar = range(
                h.positions
                    .iter()
                    .map(|p| p.1[axis])
                    .chain(truth_pts.iter().map(|p| p[axis])),
            );
            let mut b = ChartBuilder::on(area);
            b.margin(10).x_label_area_size(30).y_label_area_size(50);
            if text {
                b.caption(
                    "estimated (blue) and true (black) trajectory",
                    ("sans-serif", 14),
                );
            }
            let mut chart = b.build_cartesian_2d(zr.0..zr.1, ar.0..ar.1).map_err(e)?;
            if text {
                chart
                    .configure_mesh()
                    .x_desc("Z (m)")
                    .y_desc(name)
                    .draw()
                    .map_err(e)?;
            }
            chart
                .draw_series(LineSeries::new(
                    truth_pts.iter().map(|p| (p.z, p[axis])),
                    BLACK.stroke_width(1),
                ))
                .map_err(e)?;
            chart
                .draw_series(
                    h.positions
                        .iter()
                        .map(|p| Circle::new((p.1.z, p.1[axis]), 2, BLUE.filled())),
                )
                .map_err(e)?;
        }
        Ok(())
    }
}

/// Writes `fig9_uvd` and `fig10_trajectory` (SVG and PNG) into `dir`.
pub fn write_plots(
    dir: &Path,
    h: &History,
    truth: Option<&ThrowTruth>,
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut out = Vec::new();
    out.extend(write_svg_png(dir, "fig9_uvd", (900, 700), &Fig9(h)).map_err(anyhow::Error::msg)?);
    out.extend(
        write_svg_png(dir, "fig10_trajectory", (1000, 420), &Fig10(h, truth))
            .map_err(anyhow::Error::msg)?,
    );
    Ok(out)
}
