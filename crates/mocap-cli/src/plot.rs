//! PNG plots of evaluations (plotters, bitmap backend): error histograms like the paper's
//! Fig. 8, noise-sweep curves like Fig. 10 and 11a, and the normalisation grid as a heat map.
//!
//! Text is drawn with DejaVu Sans compiled in (the `dejavu` crate), so plots look the same on
//! a machine without system fonts. Each PNG is drawn to a temporary file and renamed into
//! place.

use anyhow::Context;
use mocap_solver::eval::{GridCell, Row, Sweep};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

const SIZE: (u32, u32) = (1200, 600);
const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        // The bytes are a valid TrueType font shipped by the crate, so this cannot fail.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Draws into a temporary PNG beside `path`, then renames it into place.
fn draw_png(
    path: &Path,
    draw: impl FnOnce(DrawingArea<BitMapBackend, plotters::coord::Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    register_font();
    let name = path.file_name().context("the plot needs a file name")?.to_string_lossy();
    let temporary = path.with_file_name(format!(".{name}.tmp-{}.png", std::process::id()));
    {
        let root = BitMapBackend::new(&temporary, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        draw(root.clone())?;
        root.present().map_err(|e| anyhow::anyhow!("{}: {e}", temporary.display()))?;
    }
    std::fs::rename(&temporary, path).with_context(|| format!("{}: cannot rename into place", path.display()))
}

fn label(r: &Row) -> String {
    format!("{} / {}", r.solver, r.protocol)
}

/// Histograms of per-frame marker and joint errors, one curve per evaluated row: the share
/// of frames in each 2 mm bin, with the 30 mm artefact line.
pub fn histograms(path: &Path, rows: &[Row]) -> anyhow::Result<()> {
    draw_png(path, |root| {
        let halves = root.split_evenly((1, 2));
        for (area, (title, pick)) in halves.iter().zip([
            ("per-frame mean marker error (MPE)", (|r: &Row| &r.metrics.frame_mpe_mm) as fn(&Row) -> &Vec<f32>),
            ("per-frame mean joint error (JPE)", |r: &Row| &r.metrics.frame_jpe_mm),
        ]) {
            const BIN: f32 = 2.0;
            const BINS: usize = 40;
            let curves: Vec<Vec<(f32, f32)>> = rows
                .iter()
                .map(|r| {
                    let values = pick(r);
                    let mut counts = [0usize; BINS];
                    for v in values {
                        counts[((v / BIN) as usize).min(BINS - 1)] += 1;
                    }
                    let n = values.len().max(1) as f32;
                    counts.iter().enumerate().map(|(i, &c)| ((i as f32 + 0.5) * BIN, c as f32 / n)).collect()
                })
                .collect();
            let top = curves.iter().flatten().map(|p| p.1).fold(0.0f32, f32::max).max(0.01) * 1.1;
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 22))
                .margin(15)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0f32..BIN * BINS as f32, 0f32..top)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_desc("error, mm (last bin: 78 mm and more)")
                .y_desc("share of frames")
                .draw()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            chart
                .draw_series(LineSeries::new([(30.0, 0.0), (30.0, top)], RED.stroke_width(2)))
                .map_err(|e| anyhow::anyhow!("{e}"))?
                .label("30 mm: unacceptable artefact")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.stroke_width(2)));
            for (k, (curve, row)) in curves.into_iter().zip(rows).enumerate() {
                let colour = COLOURS[k % COLOURS.len()];
                chart
                    .draw_series(LineSeries::new(curve, colour.stroke_width(2)))
                    .map_err(|e| anyhow::anyhow!("{e}"))?
                    .label(label(row))
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        Ok(())
    })
}

/// JPE and JOE against the swept parameter, one curve per (solver, protocol).
pub fn sweep(path: &Path, sweep: Sweep, rows: &[Row]) -> anyhow::Result<()> {
    let mut series: Vec<(String, Vec<&Row>)> = Vec::new();
    for r in rows {
        match series.iter_mut().find(|(l, _)| *l == label(r)) {
            Some((_, v)) => v.push(r),
            None => series.push((label(r), vec![r])),
        }
    }
    let values = sweep.values();
    let x_range = values[0]..values[values.len() - 1];
    draw_png(path, |root| {
        let halves = root.split_evenly((1, 2));
        for (area, (title, unit, pick)) in halves.iter().zip([
            ("joint position error", "JPE, mm", (|r: &Row| r.metrics.jpe_mm) as fn(&Row) -> f32),
            ("joint orientation error", "JOE, degrees", |r: &Row| r.metrics.joe_deg),
        ]) {
            let top = rows.iter().map(pick).fold(0.0f32, f32::max).max(1.0) * 1.15;
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 22))
                .margin(15)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(x_range.clone(), 0f32..top)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            chart.configure_mesh().x_desc(sweep.label()).y_desc(unit).draw().map_err(|e| anyhow::anyhow!("{e}"))?;
            for (k, (name, points)) in series.iter().enumerate() {
                let colour = COLOURS[k % COLOURS.len()];
                let curve: Vec<(f32, f32)> = points.iter().map(|r| (r.value.unwrap_or(0.0), pick(r))).collect();
                chart
                    .draw_series(LineSeries::new(curve.clone(), colour.stroke_width(2)))
                    .map_err(|e| anyhow::anyhow!("{e}"))?
                    .label(name.as_str())
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
                chart
                    .draw_series(curve.into_iter().map(|p| Circle::new(p, 4, colour.filled())))
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        Ok(())
    })
}

/// The O x R grid as a heat map of JPE (darker is worse), each cell labelled with JPE and JOE.
pub fn grid(path: &Path, cells: &[GridCell]) -> anyhow::Result<()> {
    let worst = cells.iter().map(|c| c.metrics.jpe_mm).fold(1.0f32, f32::max);
    draw_png(path, |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption("normalisation grid: JPE mm / JOE deg", ("sans-serif", 24))
            .margin(20)
            .build_cartesian_2d(0f32..3.0, 0f32..3.0)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        // Cells are labelled with their strategy codes (O rows, R columns), so no axes.
        for (i, c) in cells.iter().enumerate() {
            let (o, r) = ((i / 3) as f32, (i % 3) as f32);
            let t = (c.metrics.jpe_mm / worst).clamp(0.0, 1.0);
            let shade = RGBColor(255, (255.0 * (1.0 - 0.8 * t)) as u8, (255.0 * (1.0 - 0.9 * t)) as u8);
            chart
                .draw_series([
                    Rectangle::new([(r, o), (r + 1.0, o + 1.0)], shade.filled()),
                    Rectangle::new([(r, o), (r + 1.0, o + 1.0)], BLACK),
                ])
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let text = format!("{} {:.1} / {:.1}", c.code, c.metrics.jpe_mm, c.metrics.joe_deg);
            chart
                .draw_series([Text::new(text, (r + 0.08, o + 0.55), ("sans-serif", 24).into_font())])
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        Ok(())
    })
}

/// The solved skeleton (blue bones) over the capture's raw markers (grey dots) at four
/// frames spread over the take, from the front (X-Z) and the side (Y-Z), each panel centred
/// on the root.
pub fn solve_picture(
    path: &Path,
    take: &mocap_core::MarkerTake,
    skeleton: &mocap_core::Skeleton,
    motion: &mocap_core::Motion,
    title: &str,
) -> anyhow::Result<()> {
    let frames = motion.frame_count().min(take.frames);
    anyhow::ensure!(frames > 0, "nothing to draw: the solve has no frames");
    let n = take.labels.len();
    skeleton_views(path, title, frames, -1.1..1.1, 2.1, |chart, f, axis| {
        let world = motion.world_positions(skeleton, f);
        let view = View { axis, centre: world[0], shift: 0.0 };
        let markers = (0..n).filter(|&m| take.valid[f * n + m]).map(|m| take.positions[f * n + m]);
        chart
            .draw_series(markers.map(|p| Circle::new(view.point(p), 3, RGBColor(120, 120, 120).filled())))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        draw_bones(chart, skeleton, &world, &view, COLOURS[0])
    })
}

/// A retarget beside its source at four frames, front and side views: the source skeleton
/// in grey, the character in colour a metre and a half to its right, each centred on its
/// own root at that frame (a take that travels stays in the picture).
pub fn retarget_picture(
    path: &Path,
    source: (&mocap_core::Skeleton, &mocap_core::Motion),
    target: (&mocap_core::Skeleton, &mocap_core::Motion),
    title: &str,
) -> anyhow::Result<()> {
    let frames = source.1.frame_count().min(target.1.frame_count());
    anyhow::ensure!(frames > 0, "nothing to draw: the motion has no frames");
    skeleton_views(path, title, frames, -1.2..2.7, 2.3, |chart, f, axis| {
        for ((skeleton, motion), shift, colour) in [(source, 0.0, RGBColor(120, 120, 120)), (target, 1.5, COLOURS[0])] {
            let world = motion.world_positions(skeleton, f);
            draw_bones(chart, skeleton, &world, &View { axis, centre: world[0], shift }, colour)?;
        }
        Ok(())
    })
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Four frames spread over `frames`, front (top row) and side (bottom) views, each panel a
/// chart `horizontal` metres wide and up to `top` metres high that `draw` fills for a frame
/// and a view axis (0: X, front; 1: Y, side).
fn skeleton_views(
    path: &Path,
    title: &str,
    frames: usize,
    horizontal: std::ops::Range<f64>,
    top: f64,
    mut draw: impl FnMut(&mut Chart, usize, usize) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let picks: Vec<usize> = (0..4).map(|k| (k * (frames - 1)) / 3).collect();
    draw_png(path, |root| {
        let (head, body) = root.split_vertically(40);
        head.titled(title, ("sans-serif", 20)).map_err(|e| anyhow::anyhow!("{e}"))?;
        let panels = body.split_evenly((2, picks.len()));
        for (view, axis) in [("front", 0usize), ("side", 1)] {
            for (k, &f) in picks.iter().enumerate() {
                let mut chart = ChartBuilder::on(&panels[axis * picks.len() + k])
                    .caption(format!("frame {f}, {view}"), ("sans-serif", 16))
                    .margin(8)
                    .build_cartesian_2d(horizontal.clone(), -0.1f64..top)
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                draw(&mut chart, f, axis)?;
            }
        }
        Ok(())
    })
}

/// How a panel shows a world point: along X (front) or Y (side) from `centre`, moved
/// `shift` metres right, against height.
struct View {
    axis: usize,
    centre: mocap_core::Vec3,
    shift: f32,
}

impl View {
    fn point(&self, p: mocap_core::Vec3) -> (f64, f64) {
        let across = if self.axis == 0 { p.x - self.centre.x } else { p.y - self.centre.y };
        (f64::from(across + self.shift), f64::from(p.z))
    }
}

/// Every bone of `skeleton` posed at `world`, as a line.
fn draw_bones(
    chart: &mut Chart,
    skeleton: &mocap_core::Skeleton,
    world: &[mocap_core::Vec3],
    view: &View,
    colour: RGBColor,
) -> anyhow::Result<()> {
    for (i, joint) in skeleton.joints.iter().enumerate() {
        let Some(p) = joint.parent else { continue };
        chart
            .draw_series(LineSeries::new([view.point(world[p]), view.point(world[i])], colour.stroke_width(3)))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok(())
}
