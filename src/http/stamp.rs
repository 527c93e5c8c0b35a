//! [`resource_routes!`](crate::resource_routes): the `#[utoipa::path]` wrappers of a
//! documented resource's create, list, get, cancel and delete, stamped from one
//! template. utoipa reads an operation from one function and its attribute, so the
//! wrappers cannot be generic; each calls the generic handler of `resource.rs`, and the
//! template holds what every resource's operations share (statuses, headers, problem
//! bodies), so that a resource gives only its names and texts.

/// Stamps a documented resource: its `impl Resource` (its view, its body's parser —
/// `parse`, an async `fn(&AppState, &[u8])` that may read the store, as live robots
/// are read (docs/service.md#robots) —, its
/// solver settings, and its routes: the documented wrappers and its chart) and the
/// `#[utoipa::path]` wrappers, and its list's page (`list`, with its field of
/// summaries). Every text that is the same for every resource but for
/// its name is written here once, from its `noun` (`fleet plan`), its `title` (`Fleet
/// plan`), its `root` and its `item` (`/fleet-plans/{id}`, given whole because a
/// header's description must be a literal); a resource gives its operations' docs and
/// the details only it has: what makes its database `unavailable`, its body
/// `too_large`, and its resource `finished`, each appended to the shared sentence. To
/// be called where `AppState`, `HeaderMap`, `Path`, `State`, `Response`, `Json`,
/// `StatusCode`, `Problem`, `Result`, `QueryParams`, `ListParams`, `Body`, `Resource`,
/// `resource` and `SolverSettings` are in scope (`plans.rs`).
#[macro_export]
macro_rules! resource_routes {
    (
        resource = $r:ty, view = $view:ident, request = $req:ident,
        parse = $parse:path, noun = $noun:literal, title = $title:literal,
        root = $root:literal, item = $item:literal,
        $(unavailable = $unavailable:literal,)?
        $(#[doc = $page_doc:tt])* list $list:ident { $(#[doc = $field_doc:tt])* $field:ident }
        $(#[doc = $create_doc:tt])* fn $create:ident $(, too_large = $too_large:literal)?;
        $(#[doc = $list_doc:tt])* fn $list_fn:ident;
        $(#[doc = $get_doc:tt])* fn $get:ident;
        $(#[doc = $cancel_doc:tt])* fn $cancel:ident $(, finished = $finished:literal)?;
        $(#[doc = $delete_doc:tt])* fn $delete:ident;
        $(#[doc = $chart_doc:tt])* fn $chart:ident at $chart_path:literal = $draw:expr;
    ) => {
        $(#[doc = $page_doc])*
        #[derive(Debug, Clone, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
        pub struct $list {
            $(#[doc = $field_doc])*
            pub $field: Vec<$crate::store::PlanSummary>,
            /// Pass as `cursor` to get the next page; null on the last page.
            pub next_cursor: Option<String>,
        }

        impl Resource for $r {
            type View = $view;

            fn accept(
                state: &AppState,
                body: axum::body::Bytes,
            ) -> impl std::future::Future<Output = Result<$req>> + Send {
                let state = state.clone();
                async move { $parse(&state, &body).await }
            }

            fn solver(request: &mut $req) -> Option<&mut SolverSettings> {
                Some(&mut request.solver)
            }

            fn router() -> utoipa_axum::router::OpenApiRouter<AppState> {
                utoipa_axum::router::OpenApiRouter::new()
                    .routes(utoipa_axum::routes!($create, $list_fn))
                    .routes(utoipa_axum::routes!($get, $delete))
                    .routes(utoipa_axum::routes!($cancel))
                    .routes(utoipa_axum::routes!($chart))
            }
        }

        $(#[doc = $create_doc])*
        #[utoipa::path(
            post,
            path = $root,
            tag = concat!($noun, "s"),
            request_body(content = $req, content_type = "application/json"),
            params(
                ("Idempotency-Key" = Option<String>, Header, description = concat!(
                 "The same key with the same body returns the same ", $noun,
                 "; with another body, 422. 1 to 255 visible ASCII characters (inner spaces \
                  allowed), bare or as a quoted sf-string."),
                 min_length = 1, max_length = 255, pattern = "^[!-~]([ -~]*[!-~])?$"),
            ),
            responses(
                (status = 202,
                 description = concat!("Queued (or the ", $noun, " an earlier request with the same Idempotency-Key made)"),
                 body = $view, headers(("Location" = String, description = $item))),
                (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
                (status = 413, description = concat!("Body over the server's limit" $(, $too_large)?), body = Problem, content_type = "application/problem+json"),
                (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
                (status = 422, description = "Invalid request, or Idempotency-Key reused with another body",
                 body = Problem, content_type = "application/problem+json"),
                (status = 503,
                 description = concat!("Queue full, or the database is unavailable" $(, $unavailable)?, "; nothing was stored"),
                 body = Problem, content_type = "application/problem+json",
                 headers(("Retry-After" = u64, description = "Seconds to wait"))),
            )
        )]
        async fn $create(
            state: State<AppState>,
            headers: HeaderMap,
            body: Body<$r>,
        ) -> Result<Response> {
            resource::create::<$r>(state, headers, body).await
        }

        $(#[doc = $list_doc])*
        #[utoipa::path(
            get,
            path = $root,
            tag = concat!($noun, "s"),
            params(ListParams),
            responses(
                (status = 200, description = concat!("A page of ", $noun, "s"), body = $list,
                 headers(("Link" = String, description = "<…>; rel=\"next\" when there is a next page"))),
                (status = 400, description = "Malformed query or cursor", body = Problem, content_type = "application/problem+json"),
                (status = 422, description = "limit out of range", body = Problem, content_type = "application/problem+json"),
                (status = 503, description = concat!("The database is unavailable" $(, $unavailable)?),
                 body = Problem, content_type = "application/problem+json",
                 headers(("Retry-After" = u64, description = "Seconds to wait"))),
            )
        )]
        async fn $list_fn(
            state: State<AppState>,
            params: QueryParams<ListParams>,
        ) -> Result<Response> {
            resource::list::<$r>(state, params).await
        }

        $(#[doc = $get_doc])*
        #[utoipa::path(
            get,
            path = $item,
            tag = concat!($noun, "s"),
            params(
                ("id" = String, Path, description = concat!($title, " id")),
                ("Prefer" = Option<String>, Header, description = concat!(
                 "`wait=N`: hold the answer until the ", $noun,
                 " is final or N seconds pass (clamped to 60 and to the request timeout less 1 s)")),
            ),
            responses(
                (status = 200, description = concat!("The ", $noun), body = $view,
                 headers(
                     ("Preference-Applied" = String, description = "`wait=N`, the wait used, when `Prefer: wait` was honoured"),
                     ("Vary" = String, description = "`Prefer`, on answers to requests that sent it"),
                 )),
                (status = 404, description = concat!("No such ", $noun), body = Problem, content_type = "application/problem+json"),
                (status = 503, description = concat!("The database is unavailable" $(, $unavailable)?),
                 body = Problem, content_type = "application/problem+json",
                 headers(("Retry-After" = u64, description = "Seconds to wait"))),
            )
        )]
        async fn $get(
            state: State<AppState>,
            Path(id): Path<String>,
            headers: HeaderMap,
        ) -> Result<Response> {
            resource::read::<$r>(state, Path(id), headers).await
        }

        $(#[doc = $cancel_doc])*
        #[utoipa::path(
            post,
            path = concat!($root, "/{id}/cancel"),
            tag = concat!($noun, "s"),
            params(("id" = String, Path, description = concat!($title, " id"))),
            responses(
                (status = 200, description = "Cancelled", body = $view),
                (status = 404, description = concat!("No such ", $noun), body = Problem, content_type = "application/problem+json"),
                (status = 409, description = concat!("The ", $noun, " has finished already" $(, $finished)?),
                 body = Problem, content_type = "application/problem+json"),
                (status = 503, description = concat!("The database is unavailable" $(, $unavailable)?),
                 body = Problem, content_type = "application/problem+json",
                 headers(("Retry-After" = u64, description = "Seconds to wait"))),
            )
        )]
        async fn $cancel(
            state: State<AppState>,
            Path(id): Path<String>,
        ) -> Result<Json<$view>> {
            resource::cancel::<$r>(state, Path(id)).await
        }

        $(#[doc = $delete_doc])*
        #[utoipa::path(
            delete,
            path = $item,
            tag = concat!($noun, "s"),
            params(("id" = String, Path, description = concat!($title, " id"))),
            responses(
                (status = 204, description = "Deleted"),
                (status = 404, description = concat!("No such ", $noun), body = Problem, content_type = "application/problem+json"),
                (status = 503, description = concat!("The database is unavailable" $(, $unavailable)?),
                 body = Problem, content_type = "application/problem+json",
                 headers(("Retry-After" = u64, description = "Seconds to wait"))),
            )
        )]
        async fn $delete(
            state: State<AppState>,
            Path(id): Path<String>,
        ) -> Result<StatusCode> {
            resource::delete::<$r>(state, Path(id)).await
        }

        $(#[doc = $chart_doc])*
        #[utoipa::path(
            get,
            path = $chart_path,
            tag = concat!($noun, "s"),
            params(("id" = String, Path, description = concat!($title, " id"))),
            responses(
                (status = 200, description = "The chart", body = String, content_type = "image/svg+xml",
                 headers(
                     ("Content-Security-Policy" = String,
                      description = "`default-src 'none'; style-src 'unsafe-inline'`: nothing in the drawing runs or loads"),
                     ("X-Content-Type-Options" = String, description = "`nosniff`"),
                 )),
                (status = 404, description = concat!("No such ", $noun), body = Problem, content_type = "application/problem+json"),
                (status = 409, description = concat!("The ", $noun, " has no result (yet)"), body = Problem, content_type = "application/problem+json"),
                (status = 503, description = concat!("The database is unavailable" $(, $unavailable)?),
                 body = Problem, content_type = "application/problem+json",
                 headers(("Retry-After" = u64, description = "Seconds to wait"))),
            )
        )]
        async fn $chart(state: State<AppState>, Path(id): Path<String>) -> Result<Response> {
            resource::chart::<$r>(state, Path(id), $draw).await
        }
    };
}

/// Declares a documented resource's view (`Plan`, `FleetPlan`): every subject's fields,
/// written out and not flattened for the OpenAPI schema's sake, with the texts that are
/// the resource's own; its making from its record, the one mapping of a record's fields
/// to a view's; and where its progress goes ([`Shown`](crate::http::resource::Shown)).
#[macro_export]
macro_rules! resource_view {
    (
        $(#[doc = $doc:tt])*
        pub struct $view:ident for $subject:ty { request: $req:ty, result: $res:ty }
        id: $id:tt, status: $status:tt, created_at: $created:tt, error: $error:tt,
        progress: $progress:tt, notify: $notify:tt $(,)?
    ) => {
        $(#[doc = $doc])*
        #[derive(Debug, Clone, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
        pub struct $view {
            #[doc = $id]
            pub id: String,
            #[doc = $status]
            pub status: $crate::store::PlanStatus,
            /// The request's label.
            pub label: Option<String>,
            #[doc = $created]
            pub created_at: chrono::DateTime<chrono::Utc>,
            /// When its latest attempt started.
            pub started_at: Option<chrono::DateTime<chrono::Utc>>,
            /// When it succeeded, failed or was cancelled.
            pub finished_at: Option<chrono::DateTime<chrono::Utc>>,
            /// The request as normalised, with every default filled in.
            pub request: $req,
            /// The result, once `succeeded`.
            pub result: Option<$res>,
            #[doc = $error]
            pub error: Option<$crate::http::error::Problem>,
            #[doc = $progress]
            pub progress: Option<$crate::model::Progress>,
            #[doc = $notify]
            pub notify: Option<$crate::store::NotifyState>,
        }

        impl From<$crate::store::Record<$subject>> for $view {
            fn from(r: $crate::store::Record<$subject>) -> Self {
                let s = r.summary;
                $view {
                    id: s.id,
                    status: s.status,
                    label: s.label,
                    created_at: s.created_at,
                    started_at: s.started_at,
                    finished_at: s.finished_at,
                    request: r.request,
                    result: r.result,
                    error: r.error.as_ref().map($crate::http::error::Problem::from_solve_error),
                    progress: None,
                    notify: r.notify,
                }
            }
        }

        impl $crate::http::resource::Shown<$subject> for $view {
            fn progress(&mut self) -> &mut Option<$crate::model::Progress> {
                &mut self.progress
            }
        }
    };
}
