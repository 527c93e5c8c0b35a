//! The pages' templates and what they show, formatted from a [`Plan`]: numbers with
//! their units, times, statuses. Nothing here decides anything about a plan; it only
//! says it for a person.

use askama::Template;

use super::format::{code_and_detail, duration_s, signed, time, words};
pub use super::format::{grouped, rel_error, sig, Status};
use super::result_view::fact;
pub use super::result_view::{CompareRow, Fact, ResultView, Stat, SCHEDULE_HEADERS};
use super::REFRESH_S;
use crate::http::plans::Plan;
use crate::model::{DecisionMode, FieldError};
use crate::store::{ListedPlan, PlanStatus};

/// The plan's name for people: its label, or its id.
fn title(plan: &Plan) -> String {
    plan.label
        .clone()
        .unwrap_or_else(|| format!("Plan {}", plan.id))
}

/// An option of the list's status filter.
#[derive(Debug, Clone)]
pub struct FilterOption {
    /// The query value; empty for every status.
    pub value: &'static str,
    /// What the option says.
    pub text: &'static str,
    /// True for the filter in force.
    pub selected: bool,
}

/// One row of the plan list.
#[derive(Debug, Clone)]
pub struct ListRow {
    /// The plan page.
    pub href: String,
    /// The plan's status.
    pub status: Status,
    /// The label, or the id when there is none.
    pub title: String,
    /// True when `title` is the id.
    pub untitled: bool,
    /// When it was accepted.
    pub created: String,
    /// Number of task groups.
    pub groups: usize,
    /// Target SOC, `per group`, or `—` before a result.
    pub target_soc: String,
    /// Fade saving against the baseline, %.
    pub fade_saving: String,
    /// Projected life gained against the baseline, days.
    pub life_gain: String,
}

impl ListRow {
    /// The row of `plan`.
    pub fn new(plan: &ListedPlan) -> ListRow {
        let s = &plan.summary;
        ListRow {
            href: format!("/ui/plans/{}", s.id),
            status: Status::of(s.status),
            title: s.label.clone().unwrap_or_else(|| s.id.clone()),
            untitled: s.label.is_none(),
            created: time(Some(s.created_at)),
            groups: plan.request.task_groups.len(),
            target_soc: match (plan.solved, plan.request.decisions) {
                (true, _) => plan
                    .target_soc
                    .map_or_else(|| "per group".into(), |s| format!("{s:.2}")),
                (false, DecisionMode::PerGroup) => "per group".into(),
                (false, _) => "—".into(),
            },
            fade_saving: plan
                .fade_saving_pct
                .map_or_else(|| "—".into(), |pct| format!("{} %", sig(pct, 3))),
            life_gain: plan.life_gain_days.map_or_else(
                || "—".into(),
                |days| format!("{} d", signed(days, grouped(days))),
            ),
        }
    }
}

/// `GET /ui/plans`.
#[derive(Template)]
#[template(path = "ui/list.html")]
pub struct ListPage {
    /// The rows of this page.
    pub rows: Vec<ListRow>,
    /// The status filter's options.
    pub filter: Vec<FilterOption>,
    /// The status filtered on, for the caption.
    pub filtered: Option<&'static str>,
    /// The next page, when there is one.
    pub next: Option<String>,
    /// True past the first page (a link back to it is shown).
    pub paged: bool,
    /// The newest fleet plans (first page only), with the same filter.
    pub fleets: Vec<super::fleet_view::FleetListRow>,
}

impl ListPage {
    /// The list page of `rows`, filtered by `status`.
    pub fn new(
        rows: Vec<ListRow>,
        status: Option<PlanStatus>,
        next: Option<String>,
        paged: bool,
    ) -> ListPage {
        let mut filter = vec![FilterOption {
            value: "",
            text: "all statuses",
            selected: status.is_none(),
        }];
        filter.extend(PlanStatus::ALL.into_iter().map(|s| FilterOption {
            value: s.as_str(),
            text: s.as_str(),
            selected: status == Some(s),
        }));
        ListPage {
            rows,
            filter,
            filtered: status.map(PlanStatus::as_str),
            next,
            paged,
            fleets: Vec::new(),
        }
    }
}

/// `GET /ui/plans/{id}`.
#[derive(Template)]
#[template(path = "ui/plan.html")]
pub struct PlanPage {
    /// The plan's id.
    pub id: String,
    /// Its label, or `Plan {id}`.
    pub title: String,
    /// Its status.
    pub status: Status,
    /// `paper` or `per group`.
    pub mode: &'static str,
    /// Number of task groups.
    pub groups: usize,
    /// Accepted, started, finished.
    pub created: String,
    /// When the latest attempt started.
    pub started: String,
    /// When it ended.
    pub finished: String,
    /// How long the solve took, once finished.
    pub took: Option<String>,
    /// Seconds between refreshes while the plan is not final.
    pub refresh_s: Option<u32>,
    /// Where a running solve is.
    pub progress: Option<String>,
    /// Why there is no plan: (code, detail).
    pub error: Option<(String, String)>,
    /// The result, once succeeded.
    pub result: Option<ResultView>,
    /// Why the result could not be drawn, if it could not.
    pub result_error: Option<String>,
    /// The request as normalised, pretty JSON.
    pub request_json: String,
    /// The webhook delivery, when the request has `notify`.
    pub notify: Vec<Fact>,
    /// The columns of the schedule tables.
    pub headers: [&'static str; 13],
}

impl PlanPage {
    /// The page of `plan`.
    pub fn new(plan: &Plan) -> PlanPage {
        let (result, result_error) = match plan.result.as_ref().map(|r| ResultView::new(plan, r)) {
            Some(Ok(view)) => (Some(view), None),
            Some(Err(e)) => {
                tracing::error!(error = %e, "drawing a plan's chart failed");
                (
                    None,
                    Some("The chart could not be drawn; the error was logged.".into()),
                )
            }
            None => (None, None),
        };
        let took = match (plan.started_at, plan.finished_at) {
            (Some(a), Some(b)) if b >= a => Some(duration_s(
                (b - a).num_microseconds().unwrap_or(0) as f64 / 1e6,
            )),
            _ => None,
        };
        let progress = plan.progress.as_ref().map(|p| {
            let mut text = format!(
                "{}, {} elapsed, {} left of the time limit",
                words(p.phase),
                duration_s(p.elapsed_ms / 1e3),
                duration_s(p.remaining_ms / 1e3)
            );
            if let Some(gap) = p.gap {
                text.push_str(&format!("; gap {}", rel_error(gap)));
            }
            text
        });
        let notify = plan.notify.as_ref().map_or_else(Vec::new, |n| {
            vec![
                fact("URL", n.url.clone()),
                fact("status", n.status.as_str().to_string()),
                fact("attempts", n.attempts.to_string()),
                fact(
                    "last error",
                    n.last_error.clone().unwrap_or_else(|| "—".into()),
                ),
                fact("delivered", time(n.delivered_at)),
            ]
        });
        PlanPage {
            id: plan.id.clone(),
            title: title(plan),
            status: Status::of(plan.status),
            mode: match plan.request.decisions {
                DecisionMode::Paper => "paper (one target SOC, speed and C-rate)",
                DecisionMode::PerGroup => {
                    "per group (a target SOC, speed and C-rate for each group)"
                }
            },
            groups: plan.request.task_groups.len(),
            created: time(Some(plan.created_at)),
            started: time(plan.started_at),
            finished: time(plan.finished_at),
            took,
            refresh_s: (!plan.status.is_final()).then_some(REFRESH_S),
            progress,
            error: plan.error.as_ref().map(code_and_detail),
            result,
            result_error,
            request_json: serde_json::to_string_pretty(&plan.request).unwrap_or_default(),
            notify,
            headers: SCHEDULE_HEADERS,
        }
    }
}

/// `GET /ui/plans/new`, and the form again after an invalid request.
#[derive(Template)]
#[template(path = "ui/new.html")]
pub struct FormPage {
    /// The request text, as sent (or the example).
    pub text: String,
    /// A message about the whole request (not JSON, queue full, …).
    pub message: Option<String>,
    /// Every violated field, by its path.
    pub errors: Vec<FieldError>,
    /// The name of the textarea.
    pub field: &'static str,
    /// "1 field is invalid", "3 fields are invalid".
    pub errors_heading: String,
}

impl FormPage {
    /// The form holding `text`.
    pub fn new(text: String, message: Option<String>, errors: Vec<FieldError>) -> FormPage {
        let errors_heading = match errors.len() {
            1 => "1 field is invalid:".to_string(),
            n => format!("{n} fields are invalid:"),
        };
        FormPage {
            text,
            message,
            errors,
            field: super::REQUEST_FIELD,
            errors_heading,
        }
    }
}

/// An error, as a page.
#[derive(Template)]
#[template(path = "ui/error.html")]
pub struct ErrorPage {
    /// The status's reason phrase.
    pub title: String,
    /// The status code.
    pub status: u16,
    /// What happened and what to do.
    pub detail: String,
}

#[cfg(test)]
mod tests {
    use super::super::result_view::range;
    use super::*;

    #[test]
    fn numbers_read_well() {
        assert_eq!(sig(0.010002406, 4), "0.01000");
        assert_eq!(sig(0.0013941805, 4), "0.001394");
        assert_eq!(sig(29.0610296, 3), "29.1");
        assert_eq!(sig(4720.78, 3), "4721");
        assert_eq!(grouped(4720.786), "4\u{202F}721");
        assert_eq!(grouped(2188.84), "2\u{202F}189");
        assert_eq!(grouped(-1234567.0), "−1\u{202F}234\u{202F}567");
        assert_eq!(grouped(12.0), "12");
        assert_eq!(signed(2188.84, grouped(2188.84)), "+2\u{202F}189");
        assert_eq!(signed(0.0, grouped(0.0)), "0");
        assert_eq!(rel_error(0.0), "0 %");
        assert_eq!(rel_error(0.0104), "1.04 %");
        assert_eq!(rel_error(1.63e-16), "1.6e-14 %");
        assert_eq!(range([0.5, 0.62, 0.45].into_iter(), 2), "0.45–0.62");
        assert_eq!(range([0.5, 0.5].into_iter(), 2), "0.50");
        assert_eq!(duration_s(0.00075), "0.750 ms");
        assert_eq!(duration_s(3.21), "3.21 s");
        assert_eq!(duration_s(179.6), "3 min 0 s");
        assert_eq!(words(crate::model::SolverStatus::TimeLimit), "time limit");
        assert_eq!(
            crate::model::wire_name(&crate::model::SolveErrorCode::Infeasible).as_deref(),
            Some("infeasible")
        );
    }

    #[test]
    fn the_example_plan_reads_as_the_paper_says() {
        let plan = crate::http::examples::plan();
        let page = PlanPage::new(&plan);
        let result = page.result.as_ref().unwrap();
        let stat = |id: &str| {
            result
                .stats
                .iter()
                .find(|s| s.id == id)
                .unwrap()
                .value
                .clone()
        };
        assert_eq!(stat("target-soc"), "0.59");
        assert_eq!(stat("c-rate"), "0.50 C");
        assert_eq!(stat("speed"), "1.61 m/s");
        assert_eq!(result.schedule.len(), 5);
        assert_eq!(
            result.schedule.first().map(Vec::len),
            Some(SCHEDULE_HEADERS.len())
        );
        let html = page.render().unwrap();
        assert!(html.contains("<svg"), "the chart is inline");
        assert!(
            !html.contains("http-equiv=\"refresh\""),
            "a final plan does not refresh"
        );
    }
}
