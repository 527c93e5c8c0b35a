//! How the pages say a figure for a person: numbers with their significant digits,
//! thousands and signs, relative errors, durations, times, enum names as words, and a
//! status's badge. The views of plans (`view.rs`, `result_view.rs`) and of fleet plans
//! (`fleet_view.rs`) share them; nothing here knows a page.

use crate::http::error::Problem;
use crate::store::PlanStatus;

/// A number with `digits` significant digits, without an exponent for the sizes a
/// plan has (fades of a few mAh to lives of thousands of days).
pub fn sig(x: f64, digits: i32) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let magnitude = x.abs().log10().floor() as i32;
    let decimals = (digits - 1 - magnitude).clamp(0, 12) as usize;
    format!("{x:.decimals$}")
}

/// A whole number with narrow no-break spaces between thousands (`4 721`), so that
/// it never breaks across lines.
pub fn grouped(x: f64) -> String {
    let rounded = x.round();
    let digits = format!("{}", rounded.abs() as u64);
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push('\u{202F}');
        }
        out.push(c);
    }
    if rounded < 0.0 {
        format!("−{out}")
    } else {
        out
    }
}

/// A signed figure: `+2 189`, `−12`, `0`.
pub(super) fn signed(x: f64, text: String) -> String {
    if x > 0.0 && text != "0" {
        format!("+{text}")
    } else if let Some(magnitude) = text.strip_prefix('-') {
        // The minus sign of `grouped`, not a hyphen, whatever formatted the figure.
        format!("−{magnitude}")
    } else {
        text
    }
}

/// A relative error as a percentage; tiny ones (rounding) in scientific notation.
pub fn rel_error(x: f64) -> String {
    let pct = x * 100.0;
    if pct == 0.0 {
        "0 %".into()
    } else if pct.abs() < 1e-3 {
        format!("{pct:.1e} %")
    } else {
        format!("{} %", sig(pct, 3))
    }
}

/// The name an enum has in JSON as words: `time limit`.
pub(super) fn words(value: impl serde::Serialize) -> String {
    crate::model::wire_name(&value)
        .unwrap_or_default()
        .replace('_', " ")
}

/// An RFC 3339 time as a person reads it, in UTC.
pub(super) fn time(t: Option<chrono::DateTime<chrono::Utc>>) -> String {
    t.map_or_else(
        || "—".into(),
        |t| t.format("%Y-%m-%d %H:%M:%S UTC").to_string(),
    )
}

/// A duration in s: `0.75 ms`, `3.2 s`, `4 min 10 s`.
pub(super) fn duration_s(s: f64) -> String {
    if s < 1.0 {
        format!("{} ms", sig(s * 1e3, 3))
    } else if s < 120.0 {
        format!("{} s", sig(s, 3))
    } else {
        let whole = s.round() as u64;
        format!("{} min {} s", whole / 60, whole % 60)
    }
}

/// How a status reads and which badge colour it takes.
#[derive(Debug, Clone)]
pub struct Status {
    /// `queued`, `running`, …
    pub name: &'static str,
    /// The CSS class of its badge.
    pub class: &'static str,
}

impl Status {
    pub(super) fn of(status: PlanStatus) -> Status {
        let class = match status {
            PlanStatus::Queued => "badge queued",
            PlanStatus::Running => "badge running",
            PlanStatus::Succeeded => "badge succeeded",
            PlanStatus::Failed => "badge failed",
            PlanStatus::Cancelled => "badge cancelled",
        };
        Status {
            name: status.as_str(),
            class,
        }
    }
}

/// Why a subject failed, as its page shows it: the problem's `code` (its JSON name) and
/// its detail.
pub(super) fn code_and_detail(problem: &Problem) -> (String, String) {
    (
        problem
            .code
            .and_then(|c| crate::model::wire_name(&c))
            .unwrap_or_default(),
        problem.detail.clone().unwrap_or_default(),
    )
}
