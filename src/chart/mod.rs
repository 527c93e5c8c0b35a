//! The charts, as SVG documents: a plan's SOC over time ([`soc`], for `soc.svg` and the
//! plan page) and the Gantt chart of a fleet plan or a shift's time line ([`gantt`], for
//! both `gantt.svg`s, the fleet plan page and the shift page). What both draw alike lives here: the text of a C-rate, truncation and XML
//! escaping of every text a client sent (a label, an id), and the step of a time axis's
//! ticks. A chart reads the model's types and knows nothing of HTTP or the store.

pub mod gantt;
pub mod soc;

/// A C-rate as a label: `0.5 C`, `1.25 C`.
pub(super) fn c_rate_label(c: f64) -> String {
    let text = format!("{c:.2}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    format!("{text} C")
}

/// `text` cut to `max` characters with an ellipsis.
pub(super) fn truncate(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        return text.to_string();
    }
    let mut cut: String = text.chars().take(max - 1).collect();
    cut.push('…');
    cut
}

/// Escapes text for SVG/XML content and attribute values.
pub(super) fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Hours between two ticks of an axis of `hours`: 1, 2, 4, 6, 12, 24 or 48 hours, or a
/// week, or on longer axes a 1-2-5 multiple of a power of ten; at most 16 intervals
/// whatever the length (a plan whose figures are huge but finite still draws at once).
pub(super) fn tick_step_h(hours: f64) -> f64 {
    if !hours.is_finite() || hours <= 0.0 {
        return f64::INFINITY;
    }
    let raw = hours / 16.0;
    if let Some(step) = [1.0, 2.0, 4.0, 6.0, 12.0, 24.0, 48.0, 168.0]
        .into_iter()
        .find(|s| *s >= raw)
    {
        return step;
    }
    let decade = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * decade)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * decade)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_axis_has_at_most_16_intervals_whatever_its_length() {
        for hours in [0.5, 8.0, 30.0, 500.0, 2778.0, 1e6, 1e290] {
            let step = tick_step_h(hours);
            assert!(hours / step <= 16.0 + 1e-9, "{hours} h: step {step}");
        }
        assert_eq!(tick_step_h(8.0), 1.0);
        assert_eq!(tick_step_h(f64::INFINITY), f64::INFINITY);
    }
}
