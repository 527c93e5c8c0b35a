//! The SOC chart of a plan: state of charge over time for the plan and the baseline,
//! with the reserve line, the group releases and the plan's charges (with their
//! C-rates), drawn with plotters' SVG backend. `GET /plans/{id}/soc.svg` serves it and
//! the plan page (`/ui/plans/{id}`) embeds the same drawing.
//!
//! Layout, top to bottom: the title (the plan's label, or its id), the legend in a row
//! of its own above the plot (so that it covers no line), the group labels in up to
//! [`LABEL_ROWS`] staggered rows above the plot (a label that fits in no row is left
//! out, its release mark stays), then the plot, with the C-rate of each charge in a
//! strip at the bottom of the plot, below the reserve line.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{c_rate_label, truncate, xml_escape};
use crate::model::{PlanResult, ScheduleEntry};

const WIDTH: u32 = 960;
const HEIGHT: u32 = 540;
const PLAN_COLOUR: RGBColor = RGBColor(31, 119, 180);
const BASELINE_COLOUR: RGBColor = RGBColor(230, 110, 0);
const RESERVE_COLOUR: RGBColor = RGBColor(200, 30, 40);
const RELEASE_COLOUR: RGBColor = RGBColor(90, 90, 90);
const CHARGE_COLOUR: RGBColor = RGBColor(44, 160, 44);
const TEXT_COLOUR: RGBColor = RGBColor(30, 30, 30);
const FONT: &str = "sans-serif";

/// Outer margin, px.
const MARGIN: i32 = 16;
/// Height of the title line, px.
const TITLE_PX: i32 = 30;
/// Height of the legend row, px.
const LEGEND_PX: i32 = 24;
/// Most rows of group labels above the plot; a label that fits in none is left out.
pub const LABEL_ROWS: usize = 3;
/// Height of one row of group labels, px.
const LABEL_ROW_PX: i32 = 17;
/// Width of the y-axis label area, px.
const Y_AXIS_PX: i32 = 60;
/// Height of the x-axis label area, px.
const X_AXIS_PX: i32 = 44;
/// Most rows of C-rate labels at the bottom of the plot.
const RATE_ROWS: usize = 2;
/// Space kept between two labels on one row, px.
const LABEL_GAP_PX: f64 = 6.0;
/// Longest title, in characters, before it is cut with an ellipsis.
const TITLE_CHARS: usize = 90;

/// The corners of a schedule's SOC curve, as (hours since plan start, SOC).
///
/// Each group drives from `start_s` (SOC falls linearly to `soc_after_tasks`), then
/// charges (SOC rises linearly to `soc_after_charge`) and idles until the next group
/// starts, in the order the row says: the idle comes first just in time
/// (docs/model.md §2, §2.1).
pub fn soc_points(schedule: &[ScheduleEntry]) -> Vec<(f64, f64)> {
    let mut points = Vec::with_capacity(schedule.len() * 4);
    for e in schedule {
        let segments = e.segments();
        points.push((e.start_s, e.soc_start));
        points.extend(
            segments
                .iter()
                .map(|seg| (seg.start_s + seg.duration_s, seg.soc_to)),
        );
    }
    points.into_iter().map(|(t, s)| (t / 3600.0, s)).collect()
}

/// plotters' SVG backend writes a font of size `s` as `font-size` `s / 1.24`.
const FONT_SCALE: f64 = 1.24;

/// Estimated width in px of `text` in a plotters font of size `size`: sans-serif
/// glyphs (DejaVu Sans, the widest common one) average about 0.52 em. Used only to keep
/// labels apart, with [`LABEL_GAP_PX`] to spare.
fn text_width_px(text: &str, size: f64) -> f64 {
    text.chars().count() as f64 * size / FONT_SCALE * 0.55
}

/// Assigns each label, given as (centre x, width) in px and sorted by centre, to the
/// first of `rows` rows where it does not overlap the label before it on that row;
/// `None` when it fits in none (it is left out). Labels are kept inside
/// `[left, right]`: the returned centre is shifted in from an edge when needed.
pub fn stagger(
    labels: &[(f64, f64)],
    rows: usize,
    left: f64,
    right: f64,
) -> Vec<Option<(usize, f64)>> {
    let mut row_end = vec![f64::NEG_INFINITY; rows];
    labels
        .iter()
        .map(|&(centre, width)| {
            let half = width / 2.0;
            let centre = centre.max(left + half).min(right - half);
            let start = centre - half;
            let row = row_end
                .iter()
                .position(|&end| end + LABEL_GAP_PX <= start)?;
            row_end[row] = centre + half;
            Some((row, centre))
        })
        .collect()
}

/// Draws the chart as an SVG document. `title` names the plan (its label, or its id
/// when it has none); it is escaped, like every text in the drawing.
pub fn soc_chart(result: &PlanResult, reserve_soc: f64, title: &str) -> Result<String, String> {
    let plan = soc_points(&result.schedule);
    let baseline = soc_points(&result.baseline.schedule);
    let end_h = plan
        .iter()
        .chain(&baseline)
        .map(|p| p.0)
        .fold(0.0_f64, f64::max)
        .max(1e-3);
    let mut svg = String::new();
    let chart = Chart {
        result,
        plan: &plan,
        baseline: &baseline,
        end_h,
        reserve_soc,
        title,
    };
    chart.draw(&mut svg).map_err(|e| e.to_string())?;
    Ok(accessible(svg, title))
}

/// Gives the drawing a `<title>` (what a screen reader says, and the tooltip) and the
/// `img` role.
fn accessible(svg: String, title: &str) -> String {
    let Some(open_end) = svg.find('>') else {
        return svg;
    };
    let (head, rest) = svg.split_at(open_end);
    format!(
        "{head} role=\"img\" aria-label=\"{label}\"><title>{label}</title>{}",
        rest.strip_prefix('>').unwrap_or(rest),
        label = xml_escape(&format!(
            "State of charge over time, plan against baseline: {title}"
        ))
    )
}

/// The plot area of the chart: hours against SOC.
type Plot<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

struct Chart<'a> {
    result: &'a PlanResult,
    plan: &'a [(f64, f64)],
    baseline: &'a [(f64, f64)],
    end_h: f64,
    reserve_soc: f64,
    title: &'a str,
}

impl Chart<'_> {
    /// Draws the chart: the title and legend, the group labels above the plot, the
    /// charge bands, the release marks, the reserve line, both SOC paths and the
    /// C-rates of the charges.
    fn draw(&self, svg: &mut String) -> Result<(), Box<dyn std::error::Error>> {
        let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE)?;
        let text = |size: f64| (FONT, size).into_font().color(&TEXT_COLOUR);

        self.title(&root)?;
        let legend_bottom = self.legend(&root, MARGIN + TITLE_PX)?;

        // Group labels: placed in px before the plot is built, so that the plot starts
        // below the rows they need.
        let plot_left = f64::from(MARGIN + Y_AXIS_PX);
        let plot_right = f64::from(WIDTH as i32 - MARGIN);
        let to_px = |t_h: f64| plot_left + t_h / self.end_h * (plot_right - plot_left);
        let label_size = 15.0;
        let labels: Vec<(f64, f64)> = (self.result.schedule.iter())
            .map(|e| {
                (
                    to_px(e.release_s / 3600.0),
                    text_width_px(&e.id, label_size),
                )
            })
            .collect();
        let placed = stagger(&labels, LABEL_ROWS, plot_left, plot_right);
        let rows_used = placed
            .iter()
            .flatten()
            .map(|(r, _)| r + 1)
            .max()
            .unwrap_or(0);
        let labels_top = legend_bottom + 4;
        let plot_top = labels_top + rows_used as i32 * LABEL_ROW_PX + 6;

        let area = root.margin(plot_top as u32, MARGIN as u32, MARGIN as u32, MARGIN as u32);
        let mut chart = ChartBuilder::on(&area)
            .x_label_area_size(X_AXIS_PX as u32)
            .y_label_area_size(Y_AXIS_PX as u32)
            .build_cartesian_2d(0.0..self.end_h, 0.0..1.0)?;
        chart
            .configure_mesh()
            .x_desc("time since plan start (h)")
            .y_desc("SOC (fraction of capacity)")
            .label_style(text(15.0))
            .axis_desc_style(text(16.0))
            .y_label_formatter(&|y| format!("{y:.1}"))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()?;

        // Charges of the plan: a band over the plot, and the C-rate at its foot.
        let charges = self.charges();
        chart.draw_series(charges.iter().map(|&(from, to, _)| {
            Rectangle::new([(from, 0.0), (to, 1.0)], CHARGE_COLOUR.mix(0.13).filled())
        }))?;

        for (i, e) in self.result.schedule.iter().enumerate() {
            let x = e.release_s / 3600.0;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, 0.0), (x, 1.0)],
                RELEASE_COLOUR.mix(0.55).stroke_width(1),
            )))?;
            if let Some((row, centre)) = placed[i] {
                let y = labels_top + row as i32 * LABEL_ROW_PX;
                root.draw(&Text::new(
                    e.id.clone(),
                    (centre.round() as i32, y),
                    (FONT, label_size)
                        .into_font()
                        .color(&RELEASE_COLOUR)
                        .pos(Pos::new(HPos::Center, VPos::Top)),
                ))?;
                // A tick joins a label on a higher row to its release mark.
                let (mark_x, top_y) = chart.backend_coord(&(x, 1.0));
                root.draw(&PathElement::new(
                    vec![(mark_x, y + LABEL_ROW_PX - 2), (mark_x, top_y)],
                    RELEASE_COLOUR.mix(0.55).stroke_width(1),
                ))?;
            }
        }

        self.lines(&mut chart)?;

        // C-rate labels, in the strip between the axis and the reserve line.
        let rate_size = 14.0;
        let rates: Vec<(f64, f64, String)> = charges
            .iter()
            .map(|&(from, to, c)| {
                let label = c_rate_label(c);
                let (a, _) = chart.backend_coord(&(from, 0.0));
                let (b, _) = chart.backend_coord(&(to, 0.0));
                let width = text_width_px(&label, rate_size);
                (f64::from(a + b) / 2.0, width, label)
            })
            .collect();
        let spans: Vec<(f64, f64)> = rates.iter().map(|r| (r.0, r.1)).collect();
        let (_, axis_y) = chart.backend_coord(&(0.0, 0.0));
        for (placement, (_, _, label)) in stagger(&spans, RATE_ROWS, plot_left, plot_right)
            .into_iter()
            .zip(&rates)
        {
            if let Some((row, centre)) = placement {
                root.draw(&Text::new(
                    label.clone(),
                    (centre.round() as i32, axis_y - 4 - row as i32 * 16),
                    (FONT, rate_size)
                        .into_font()
                        .color(&RGBColor(20, 110, 20))
                        .pos(Pos::new(HPos::Center, VPos::Bottom)),
                ))?;
            }
        }
        root.present()?;
        Ok(())
    }

    /// The reserve line and the SOC paths of the baseline and the plan.
    fn lines(&self, chart: &mut Plot<'_, '_>) -> Result<(), Box<dyn std::error::Error>> {
        chart.draw_series(DashedLineSeries::new(
            vec![(0.0, self.reserve_soc), (self.end_h, self.reserve_soc)],
            8,
            4,
            RESERVE_COLOUR.stroke_width(2),
        ))?;
        chart.draw_series(LineSeries::new(
            self.baseline.iter().copied(),
            BASELINE_COLOUR.stroke_width(2),
        ))?;
        chart.draw_series(LineSeries::new(
            self.plan.iter().copied(),
            PLAN_COLOUR.stroke_width(3),
        ))?;
        Ok(())
    }

    /// The title, at the top left.
    fn title(
        &self,
        root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error>> {
        root.draw(&Text::new(
            format!("State of charge: {}", truncate(self.title, TITLE_CHARS)),
            (MARGIN, MARGIN),
            (FONT, 24.0)
                .into_font()
                .style(FontStyle::Bold)
                .color(&TEXT_COLOUR),
        ))?;
        Ok(())
    }

    /// The plan's charges: (from, to) in hours and the C-rate.
    fn charges(&self) -> Vec<(f64, f64, f64)> {
        (self.result.schedule.iter())
            .filter(|e| e.charge_s > 0.0)
            .filter_map(|e| {
                let from = e.charge_start_s? / 3600.0;
                Some((from, from + e.charge_s / 3600.0, e.c_rate.unwrap_or(0.0)))
            })
            .collect()
    }

    /// The legend, in rows of its own from `top`, outside the plot (a second row when
    /// the items do not fit in one); returns the y of its bottom.
    fn legend(
        &self,
        root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
        top: i32,
    ) -> Result<i32, Box<dyn std::error::Error>> {
        let size = 16.0;
        let mut mid = top + LEGEND_PX / 2 - 2;
        let baseline = &self.result.baseline;
        let plan_label = match self.result.decisions.target_soc {
            Some(target) => format!("plan (target {target:.2})"),
            None => "plan (per group)".to_string(),
        };
        let items: [(&str, String); 5] = [
            ("plan", plan_label),
            (
                "baseline",
                format!(
                    "baseline (target {:.2}, {})",
                    baseline.target_soc,
                    c_rate_label(baseline.c_rate)
                ),
            ),
            ("reserve", format!("reserve {:.2}", self.reserve_soc)),
            ("charge", "plan charging, C-rate".to_string()),
            ("release", "group release".to_string()),
        ];
        let mut x = MARGIN;
        for (kind, label) in items {
            let width = 28 + text_width_px(&label, size) as i32;
            if x > MARGIN && x + width > WIDTH as i32 - MARGIN {
                x = MARGIN;
                mid += LEGEND_PX;
            }
            let swatch = [(x, mid), (x + 22, mid)];
            match kind {
                "plan" => root.draw(&PathElement::new(swatch, PLAN_COLOUR.stroke_width(3)))?,
                "baseline" => {
                    root.draw(&PathElement::new(swatch, BASELINE_COLOUR.stroke_width(2)))?
                }
                "reserve" => {
                    for dash in 0..3 {
                        let from = x + dash * 8;
                        root.draw(&PathElement::new(
                            [(from, mid), (from + 5, mid)],
                            RESERVE_COLOUR.stroke_width(2),
                        ))?;
                    }
                }
                "charge" => root.draw(&Rectangle::new(
                    [(x, mid - 7), (x + 22, mid + 7)],
                    CHARGE_COLOUR.mix(0.25).filled(),
                ))?,
                _ => root.draw(&PathElement::new(
                    [(x + 11, mid - 8), (x + 11, mid + 8)],
                    RELEASE_COLOUR.mix(0.7).stroke_width(1),
                ))?,
            }
            root.draw(&Text::new(
                label.clone(),
                (x + 28, mid),
                (FONT, size)
                    .into_font()
                    .color(&TEXT_COLOUR)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
            x += width + 20;
        }
        Ok(mid - LEGEND_PX / 2 + 2 + LEGEND_PX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ScheduleEntry;

    #[test]
    fn curve_follows_drive_charge_idle() {
        let e = ScheduleEntry {
            id: "g1".into(),
            release_s: 0.0,
            start_s: 0.0,
            delay_s: 0.0,
            drive_s: 3600.0,
            charge_s: 1800.0,
            charge_start_s: Some(3600.0),
            idle_s: 1800.0,
            speed_mps: 1.0,
            c_rate: Some(0.5),
            soc_start: 0.8,
            soc_after_tasks: 0.6,
            soc_after_charge: 0.8,
        };
        assert_eq!(
            soc_points(std::slice::from_ref(&e)),
            vec![(0.0, 0.8), (1.0, 0.6), (1.5, 0.8), (2.0, 0.8)]
        );
        // Just in time: idle at 0.6 for half an hour, then charge to end at 2 h.
        let jit = ScheduleEntry {
            charge_start_s: Some(5400.0),
            ..e
        };
        assert_eq!(
            soc_points(&[jit]),
            vec![(0.0, 0.8), (1.0, 0.6), (1.5, 0.6), (2.0, 0.8)]
        );
    }

    /// Labels placed on one row never overlap, none leaves the plot, and a label is
    /// left out only when every row is taken at its place.
    #[test]
    fn staggered_labels_do_not_collide() {
        // Ten labels 20 px wide, centres 8 px apart: at most one in three fits a row.
        let labels: Vec<(f64, f64)> = (0..10)
            .map(|i| (100.0 + 8.0 * f64::from(i), 20.0))
            .collect();
        let placed = stagger(&labels, 3, 0.0, 1000.0);
        for row in 0..3 {
            let spans: Vec<(f64, f64)> = placed
                .iter()
                .zip(&labels)
                .filter_map(|(p, l)| {
                    p.filter(|(r, _)| *r == row)
                        .map(|(_, c)| (c - l.1 / 2.0, c + l.1 / 2.0))
                })
                .collect();
            for pair in spans.windows(2) {
                assert!(pair[0].1 + LABEL_GAP_PX <= pair[1].0, "row {row}: {pair:?}");
            }
        }
        assert!(placed.iter().filter(|p| p.is_some()).count() >= 3);
        assert!(placed.iter().any(|p| p.is_none()), "some are thinned out");
        // Far apart, all fit on the first row, and edges are respected.
        let placed = stagger(&[(2.0, 20.0), (500.0, 20.0), (999.0, 20.0)], 3, 0.0, 1000.0);
        assert_eq!(
            placed,
            vec![Some((0, 10.0)), Some((0, 500.0)), Some((0, 990.0))]
        );
    }

    #[test]
    fn c_rates_read_as_c() {
        assert_eq!(c_rate_label(0.5), "0.5 C");
        assert_eq!(c_rate_label(2.0), "2 C");
        assert_eq!(c_rate_label(1.254), "1.25 C");
    }

    #[test]
    fn title_is_escaped_and_cut() {
        let svg = accessible("<svg a=\"1\"><g/></svg>".into(), "<script>x</script>");
        assert!(svg.starts_with("<svg a=\"1\" role=\"img\""), "{svg}");
        assert!(
            svg.contains("&lt;script&gt;x&lt;/script&gt;</title><g/>"),
            "{svg}"
        );
        assert!(!svg.contains("<script>"));
        assert_eq!(truncate("abcdef", 4), "abc…");
        assert_eq!(truncate("abc", 4), "abc");
    }
}
