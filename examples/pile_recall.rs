//! Recall of `gdamp track` on beads in a 3-D pile, scored against the
//! renderer's `truth.csv`: beads overlap at different depths, so only those
//! showing at least `MIN_VISIBLE` (default 0.5) of their disc are expected
//! to be found. A detection matched (Hungarian, within half a radius) to any
//! true bead, however hidden, is not counted as false.
//!
//! gdamp simulate --preset bannerman2011 --particles --duration-s 0.4 --out SIM
//! gdamp render SIM --out FRAMES && gdamp track FRAMES --out OUT
//! cargo run --release --example pile_recall -- FRAMES OUT [MIN_VISIBLE]

use gdamp::track::score::{score_circles, Circle};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Rows of a CSV file as numbers, by column name.
fn read(path: &PathBuf, cols: &[&str]) -> anyhow::Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: empty", path.display()))?
        .split(',')
        .collect();
    let idx: Vec<usize> = cols
        .iter()
        .map(|c| {
            head.iter()
                .position(|h| h == c)
                .ok_or_else(|| anyhow::anyhow!("{}: no column {c}", path.display()))
        })
        .collect::<anyhow::Result<_>>()?;
    lines
        .enumerate()
        .map(|(k, l)| {
            let f: Vec<&str> = l.split(',').collect();
            idx.iter()
                .map(|&i| {
                    f.get(i)
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| anyhow::anyhow!("{}:{}: bad number", path.display(), k + 2))
                })
                .collect()
        })
        .collect()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() >= 2,
        "usage: pile_recall FRAMES OUT [MIN_VISIBLE]"
    );
    let min_vis: f64 = args.get(2).map_or(Ok(0.5), |s| s.parse())?;
    let truth = read(
        &PathBuf::from(&args[0]).join("truth.csv"),
        &["frame", "x_px", "y_px", "r_px", "visible_fraction"],
    )?;
    let found = read(
        &PathBuf::from(&args[1]).join("detections.csv"),
        &["frame", "x_px", "y_px", "r_px"],
    )?;
    // per frame: true beads with their visible fractions, and detections
    type Frame = (Vec<(Circle, f64)>, Vec<Circle>);
    let mut frames: BTreeMap<i64, Frame> = BTreeMap::new();
    let c = |r: &[f64]| Circle {
        x_px: r[1],
        y_px: r[2],
        r_px: r[3],
    };
    for r in &truth {
        frames.entry(r[0] as i64).or_default().0.push((c(r), r[4]));
    }
    for r in &found {
        frames.entry(r[0] as i64).or_default().1.push(c(r));
    }
    // recall per band of visible fraction; precision against all beads
    let bands = [(min_vis, 0.7), (0.7, 0.9), (0.9, 1.01)];
    let mut hit = [0usize; 3];
    let mut n = [0usize; 3];
    let (mut n_found, mut n_false, mut se, mut n_m) = (0usize, 0usize, 0.0, 0usize);
    for (t, f) in frames.values() {
        for (b, &(lo, hi)) in bands.iter().enumerate() {
            let sel: Vec<Circle> = t
                .iter()
                .filter(|(_, v)| *v >= lo && *v < hi)
                .map(|p| p.0)
                .collect();
            let s_sel = score_circles(f, &sel, 0.5);
            n[b] += sel.len();
            hit[b] += s_sel.n_matched;
            if b == 2 {
                se += s_sel.sum_d2;
                n_m += s_sel.n_matched;
            }
        }
        let all: Vec<Circle> = t.iter().map(|p| p.0).collect();
        let s = score_circles(f, &all, 0.5);
        n_found += f.len();
        n_false += f.len() - s.n_matched;
    }
    let tot: usize = n.iter().sum();
    let tot_hit: usize = hit.iter().sum();
    println!(
        "{} frames; beads with visible fraction >= {min_vis}: {tot}, found {tot_hit} (recall {:.4})",
        frames.len(),
        tot_hit as f64 / tot.max(1) as f64
    );
    for (b, &(lo, hi)) in bands.iter().enumerate() {
        println!(
            "  visible {lo:.2}..{:.2}: {} beads, recall {:.4}",
            hi.min(1.0),
            n[b],
            hit[b] as f64 / n[b].max(1) as f64
        );
    }
    println!(
        "detections {n_found}, matching no bead {n_false} (precision {:.4}); centre RMS of beads >= 0.9 visible {:.4} px",
        1.0 - n_false as f64 / n_found.max(1) as f64,
        (se / n_m.max(1) as f64).sqrt()
    );
    Ok(())
}
