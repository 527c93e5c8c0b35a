//! The plan page's small table of `life_by_model` (docs/model.md §3.4): the projected
//! life of plan and baseline under each built-in model, with the conditions outside a
//! fitted model's tested range beside its figures.

use crate::model::cells::{CellModel, ModelLife, OutOfRange, TestedQuantity};

/// One row of the table.
#[derive(Debug, Clone)]
pub struct ModelRow {
    /// The model's name as the API writes it.
    pub model: &'static str,
    /// The cell it was fitted to, or the paper's physics.
    pub describes: &'static str,
    /// True for the model the plan's figures use.
    pub chosen: bool,
    /// The plan's life, days.
    pub plan: String,
    /// The baseline's life, days.
    pub baseline: String,
    /// The plan's gain, %.
    pub gain: String,
    /// What lies outside the tested range ("" when nothing does).
    pub outside: String,
}

/// The rows of `lives`, marking `chosen`.
pub fn rows(lives: &[ModelLife], chosen: CellModel) -> Vec<ModelRow> {
    lives
        .iter()
        .map(|l| ModelRow {
            model: l.model.as_str(),
            describes: l.model.cell().map_or("the paper's physics", |c| c.label),
            chosen: l.model == chosen,
            plan: super::view::grouped(l.plan_life_days),
            baseline: super::view::grouped(l.baseline_life_days),
            gain: format!("{:+.1} %", l.life_gain_pct),
            outside: outside(&l.plan_out_of_range, &l.baseline_out_of_range),
        })
        .collect()
}

/// "outside the tested range: DOD 0.3 (tested 0.8–1)", plan and baseline together.
fn outside(plan: &[OutOfRange], baseline: &[OutOfRange]) -> String {
    let mut notes: Vec<String> = Vec::new();
    for (whose, list) in [("plan", plan), ("baseline", baseline)] {
        for o in list {
            let (name, digits) = match o.quantity {
                TestedQuantity::TemperatureC => ("temperature °C", 0),
                TestedQuantity::Dod => ("DOD", 2),
                TestedQuantity::Soc => ("SOC", 2),
                TestedQuantity::ChargeCRate => ("charge C-rate", 2),
                TestedQuantity::DischargeCRate => ("discharge C-rate", 2),
            };
            notes.push(format!(
                "{whose} {name} {:.digits$} (tested {}–{})",
                o.value, o.tested_min, o.tested_max
            ));
        }
    }
    if notes.is_empty() {
        String::new()
    } else {
        format!("outside the tested range: {}", notes.join("; "))
    }
}
