//! Draws the README's pipeline picture: which command reads and writes what.
//!
//! `cargo run --release --example pipeline_figure [OUT.png]` (default
//! `docs/pipeline.png`). The picture is drawn with gdamp's own plotting
//! module (embedded font), so it needs nothing from the system.

use gdamp::plot::{de, DrawResult, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;

/// A box: top-left corner, size (px), a title and smaller lines below it.
struct Node {
    x: i32,
    y: i32,
    w: i32,
    h: i32,
    title: &'static str,
    lines: &'static [&'static str],
    /// Commands are filled; data (files) are outlined.
    command: bool,
}

/// An arrow from the right (or bottom) side of one box to another's left
/// (or top) side.
struct Edge {
    from: usize,
    to: usize,
}

struct Pipeline {
    nodes: Vec<Node>,
    edges: Vec<Edge>,
}

const CMD_FILL: RGBColor = RGBColor(222, 235, 247);
const CMD_EDGE: RGBColor = RGBColor(49, 130, 189);
const DATA_EDGE: RGBColor = RGBColor(120, 120, 120);

impl Node {
    fn centre(&self) -> (i32, i32) {
        (self.x + self.w / 2, self.y + self.h / 2)
    }
}

/// Where the segment from `a`'s centre towards `b`'s centre leaves `a`'s box.
fn exit_point(a: &Node, b: &Node) -> (i32, i32) {
    let (ax, ay) = a.centre();
    let (bx, by) = b.centre();
    let (dx, dy) = ((bx - ax) as f64, (by - ay) as f64);
    let sx = if dx != 0.0 {
        (a.w as f64 / 2.0) / dx.abs()
    } else {
        f64::INFINITY
    };
    let sy = if dy != 0.0 {
        (a.h as f64 / 2.0) / dy.abs()
    } else {
        f64::INFINITY
    };
    let s = sx.min(sy);
    (ax + (dx * s).round() as i32, ay + (dy * s).round() as i32)
}

impl Figure for Pipeline {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let title = ("sans-serif", 17).into_font().color(&BLACK);
        let small = ("sans-serif", 13).into_font().color(&RGBColor(60, 60, 60));
        let head = ("sans-serif", 22).into_font().color(&BLACK);
        root.draw(&Text::new(
            "gdamp: what each command reads and writes",
            (20, 14),
            head,
        ))
        .map_err(de)?;
        for e in &self.edges {
            let (a, b) = (&self.nodes[e.from], &self.nodes[e.to]);
            let p0 = exit_point(a, b);
            let p1 = exit_point(b, a);
            root.draw(&PathElement::new(vec![p0, p1], BLACK.stroke_width(2)))
                .map_err(de)?;
            let (dx, dy) = ((p1.0 - p0.0) as f64, (p1.1 - p0.1) as f64);
            let len = (dx * dx + dy * dy).sqrt().max(1.0);
            let (ux, uy) = (dx / len, dy / len);
            let back = (p1.0 as f64 - 11.0 * ux, p1.1 as f64 - 11.0 * uy);
            let side = (-uy * 5.0, ux * 5.0);
            let tri = vec![
                p1,
                (
                    (back.0 + side.0).round() as i32,
                    (back.1 + side.1).round() as i32,
                ),
                (
                    (back.0 - side.0).round() as i32,
                    (back.1 - side.1).round() as i32,
                ),
            ];
            root.draw(&Polygon::new(tri, BLACK.filled())).map_err(de)?;
        }
        for n in &self.nodes {
            let (c0, c1) = ((n.x, n.y), (n.x + n.w, n.y + n.h));
            if n.command {
                root.draw(&Rectangle::new([c0, c1], CMD_FILL.filled()))
                    .map_err(de)?;
                root.draw(&Rectangle::new([c0, c1], CMD_EDGE.stroke_width(2)))
                    .map_err(de)?;
            } else {
                root.draw(&Rectangle::new([c0, c1], WHITE.filled()))
                    .map_err(de)?;
                root.draw(&Rectangle::new([c0, c1], DATA_EDGE.stroke_width(1)))
                    .map_err(de)?;
            }
            root.draw(&Text::new(n.title, (n.x + 8, n.y + 6), title.clone()))
                .map_err(de)?;
            for (i, line) in n.lines.iter().enumerate() {
                root.draw(&Text::new(
                    *line,
                    (n.x + 8, n.y + 28 + 16 * i as i32),
                    small.clone(),
                ))
                .map_err(de)?;
            }
        }
        let legend = ("sans-serif", 13).into_font().color(&RGBColor(60, 60, 60));
        root.draw(&Rectangle::new([(20, 622), (38, 636)], CMD_FILL.filled()))
            .map_err(de)?;
        root.draw(&Rectangle::new(
            [(20, 622), (38, 636)],
            CMD_EDGE.stroke_width(2),
        ))
        .map_err(de)?;
        root.draw(&Text::new("a gdamp command", (44, 622), legend.clone()))
            .map_err(de)?;
        root.draw(&Rectangle::new(
            [(180, 622), (198, 636)],
            DATA_EDGE.stroke_width(1),
        ))
        .map_err(de)?;
        root.draw(&Text::new(
            "files (SI units, unit in every column name); your own measurements enter here",
            (204, 622),
            legend.clone(),
        ))
        .map_err(de)?;
        root.draw(&Text::new(
            "gdamp demo runs the whole picture on data it makes itself; --shard I/N + gdamp merge split every batch step over a cluster.",
            (20, 646),
            legend,
        ))
        .map_err(de)?;
        Ok(())
    }
}

fn pipeline() -> Pipeline {
    let cmd = |x, y, w, h, title, lines| Node {
        x,
        y,
        w,
        h,
        title,
        lines,
        command: true,
    };
    let data = |x, y, w, h, title, lines| Node {
        x,
        y,
        w,
        h,
        title,
        lines,
        command: false,
    };
    let nodes = vec![
        // 0
        data(
            20,
            60,
            170,
            92,
            "experiment.toml",
            &[
                "--preset bannerman2011",
                "--preset sack2013",
                "or --config FILE",
                "+ override flags",
            ],
        ),
        // 1
        cmd(
            240,
            60,
            180,
            92,
            "gdamp simulate",
            &[
                "event-driven beads",
                "free decay or shaker",
                "ground truth beside",
            ],
        ),
        // 2
        data(
            470,
            48,
            190,
            76,
            "run/",
            &[
                "trajectory.csv (t_s,box_x_m,...)",
                "particles.csv, energy.csv",
            ],
        ),
        // 3
        cmd(
            710,
            48,
            150,
            76,
            "gdamp render",
            &["camera frames", "blur, noise, light"],
        ),
        // 4
        data(
            910,
            48,
            200,
            76,
            "frames/",
            &["000000.png ... camera.toml", "truth.csv, box_truth.csv"],
        ),
        // 5: real camera
        data(
            910,
            160,
            200,
            60,
            "your high-speed video",
            &["PNG, TIFF, BMP, JPEG"],
        ),
        // 6
        cmd(
            1160,
            100,
            170,
            92,
            "gdamp track",
            &[
                "gradient Hough circles",
                "box walls, linking",
                "--overlay, --json",
            ],
        ),
        // 7
        data(
            1120,
            250,
            210,
            92,
            "track out/",
            &[
                "trajectory.csv (t_s,box_x_m,",
                "  granulate_x_m,n_beads)",
                "tracks.csv, box.csv",
            ],
        ),
        // 8
        cmd(
            820,
            250,
            220,
            76,
            "gdamp fit-friction",
            &["mu M_tot from the peak decay", "Coulomb/viscous model fits"],
        ),
        // 9
        cmd(
            820,
            360,
            220,
            92,
            "gdamp diagnose",
            &[
                "measured vs simulated ensemble",
                "names the cause, fits its size,",
                "gain of the extended model",
            ],
        ),
        // 10
        data(
            470,
            250,
            190,
            76,
            "shaker run/",
            &["force.csv (t_s,force_n)", "accel.csv (t_s,accel_m_s2)"],
        ),
        // 11
        data(
            240,
            250,
            180,
            76,
            "your shaker data",
            &["force transducer +", "accelerometer CSV"],
        ),
        // 12
        cmd(
            470,
            400,
            190,
            92,
            "gdamp power",
            &[
                "FFT power, energy/cycle,",
                "Gamma, efficiency;",
                "--batch DIR -> map.csv",
            ],
        ),
        // 13
        cmd(
            20,
            510,
            250,
            76,
            "gdamp predict",
            &[
                "the seeds' closed-form design formulas",
                "(L_opt, Gamma_opt, A_crit, E_max)",
            ],
        ),
        // 14
        data(
            820,
            510,
            220,
            76,
            "report/",
            &["report.md, *.png, --json", "cause, params, stderr, gain"],
        ),
    ];
    let e = |from, to| Edge { from, to };
    let edges = vec![
        e(0, 1),
        e(1, 2),
        e(2, 3),
        e(3, 4),
        e(4, 6),
        e(5, 6),
        e(6, 7),
        e(7, 8),
        e(7, 9),
        e(1, 10),
        e(11, 10),
        e(10, 12),
        e(10, 9),
        e(9, 14),
    ];
    Pipeline { nodes, edges }
}

fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/pipeline.png".to_string());
    if let Some(parent) = std::path::Path::new(&out).parent() {
        if !parent.as_os_str().is_empty() {
            if let Err(e) = std::fs::create_dir_all(parent) {
                eprintln!("pipeline_figure: cannot create {}: {e}", parent.display());
                std::process::exit(2);
            }
        }
    }
    if let Err(e) = gdamp::plot::save(&out, 1350, 670, &pipeline()) {
        eprintln!("pipeline_figure: {e}");
        std::process::exit(2);
    }
    println!("wrote {out}");
}
