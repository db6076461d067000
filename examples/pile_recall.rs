//! Recall of `gdamp track` on beads in a 3-D pile, scored against the
//! renderer's `truth.csv`: beads overlap at different depths, so only those
//! showing at least `MIN_VISIBLE` (default 0.5) of their disc are expected
//! to be found. A detection matched (Hungarian, within half a radius) to any
//! true bead, however hidden, is not counted as false. The centre errors are
//! those of the pairs of one matching of all detections to the beads showing
//! at least `MIN_VISIBLE`, taken for the beads showing at least 0.9 (so that
//! a detection of a less visible bead is not scored as a poor detection of
//! a more visible one near it). A stricter count follows: one matching of
//! all detections to all beads, however hidden, so that a detection nearer
//! a hidden bead than a visible one is that hidden bead's; the visible beads
//! matched in it, and their centre errors.
//!
//! gdamp simulate --preset bannerman2011 --particles --duration-s 0.4 --out SIM
//! gdamp render SIM --out FRAMES && gdamp track FRAMES --out OUT
//! cargo run --release --example pile_recall -- FRAMES OUT [MIN_VISIBLE]

use gdamp::track::score::{match_circles, score_circles, Circle};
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
    let (mut n_found, mut n_false) = (0usize, 0usize);
    // squared centre errors of the beads showing at least 0.9
    let mut d2: Vec<f64> = Vec::new();
    // the strict count: beads showing at least MIN_VISIBLE and 0.9 matched
    // among all beads, and the squared centre errors of the latter
    let (mut strict_vis, mut strict_09, mut strict_d2) = (0usize, 0usize, Vec::new());
    for (t, f) in frames.values() {
        let all: Vec<Circle> = t.iter().map(|p| p.0).collect();
        let to_all = match_circles(f, &all, 0.5);
        n_found += f.len();
        n_false += f.len() - to_all.len();
        for (i, _, e2) in to_all {
            strict_vis += (t[i].1 >= min_vis) as usize;
            if t[i].1 >= 0.9 {
                strict_09 += 1;
                strict_d2.push(e2);
            }
        }
        let shown: Vec<&(Circle, f64)> = t.iter().filter(|(_, v)| *v >= min_vis).collect();
        let circles: Vec<Circle> = shown.iter().map(|p| p.0).collect();
        for (i, _, e2) in match_circles(f, &circles, 0.5) {
            if shown[i].1 >= 0.9 {
                d2.push(e2);
            }
        }
        for (b, &(lo, hi)) in bands.iter().enumerate() {
            let sel: Vec<Circle> = t
                .iter()
                .filter(|(_, v)| *v >= lo && *v < hi)
                .map(|p| p.0)
                .collect();
            let s_sel = score_circles(f, &sel, 0.5);
            n[b] += sel.len();
            hit[b] += s_sel.n_matched;
        }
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
    d2.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| {
        d2.get((p * (d2.len() as f64 - 1.0)).round() as usize)
            .map_or(f64::NAN, |v| v.sqrt())
    };
    println!(
        "detections {n_found}, matching no bead {n_false} (precision {:.4}); centre error of the {} beads >= 0.9 visible found: RMS {:.4} px, median {:.4} px, 90th percentile {:.4} px",
        1.0 - n_false as f64 / n_found.max(1) as f64,
        d2.len(),
        (d2.iter().sum::<f64>() / d2.len().max(1) as f64).sqrt(),
        q(0.5),
        q(0.9)
    );
    println!(
        "strict (each detection the bead nearest it of any visibility): recall {:.4} of beads >= {min_vis} visible, {:.4} of beads >= 0.9 visible, whose centre RMS {:.4} px",
        strict_vis as f64 / tot.max(1) as f64,
        strict_09 as f64 / n[2].max(1) as f64,
        (strict_d2.iter().sum::<f64>() / strict_d2.len().max(1) as f64).sqrt()
    );
    Ok(())
}
