//! The figure of a simulation run: box and granulate positions over time,
//! and the energy with its cumulative losses by collision class.

use super::{de, padded_range, palette, DrawResult, Figure};
use crate::sim::SimRun;
use plotters::coord::Shift;
use plotters::prelude::*;

/// A named column of rows, as a function.
type Column<R> = (&'static str, fn(&R) -> f64);

/// Two panels: displacement (mm) and energy (J) against time.
pub struct RunFigure<'a> {
    /// The simulation run drawn.
    pub run: &'a SimRun,
    /// Caption above the top panel.
    pub title: String,
}

impl Figure for RunFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 / 2);
        let tr = &self.run.trajectory;
        let t_range = padded_range(tr.iter().map(|r| r.t_s));
        let x_range = padded_range(
            tr.iter()
                .flat_map(|r| [r.box_x_m * 1e3, r.granulate_x_m * 1e3]),
        );
        let mut c = ChartBuilder::on(&top)
            .caption(&self.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(t_range.clone(), x_range)
            .map_err(de)?;
        c.configure_mesh()
            .x_desc("t (s)")
            .y_desc("x (mm)")
            .draw()
            .map_err(de)?;
        let series: [Column<crate::sim::TrajectoryRow>; 2] = [
            ("box", |r| r.box_x_m * 1e3),
            ("granulate centre of mass", |r| r.granulate_x_m * 1e3),
        ];
        for (k, (name, f)) in series.iter().enumerate() {
            let col = palette(k);
            c.draw_series(LineSeries::new(
                tr.iter().map(|r| (r.t_s, f(r))),
                col.stroke_width(1),
            ))
            .map_err(de)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(de)?;

        let en = &self.run.energy;
        let e_range = padded_range(en.iter().flat_map(|r| {
            [
                r.total_j,
                r.loss_pp_j + r.loss_end_walls_j + r.loss_side_walls_j,
            ]
        }));
        let mut c = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(t_range, e_range)
            .map_err(de)?;
        c.configure_mesh()
            .x_desc("t (s)")
            .y_desc("energy (J)")
            .draw()
            .map_err(de)?;
        let series: [Column<crate::sim::EnergyRow>; 4] = [
            ("total energy", |r| r.total_j),
            ("lost: bead-bead", |r| r.loss_pp_j),
            ("lost: end walls", |r| r.loss_end_walls_j),
            ("lost: side walls", |r| r.loss_side_walls_j),
        ];
        for (k, (name, f)) in series.iter().enumerate() {
            let col = palette(k);
            c.draw_series(LineSeries::new(
                en.iter().map(|r| (r.t_s, f(r))),
                col.stroke_width(2),
            ))
            .map_err(de)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::MiddleRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(de)?;
        Ok(())
    }
}
