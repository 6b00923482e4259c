use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::PairStats;
use super::extract::{IdListParams, Page};
use super::selections::raw_json;
use super::{ApiError, ApiJson, ApiQuery, ClassDto, Name, SharedState};
use crate::catalog::Catalog;
use crate::ontology::Taxonomy;
use crate::service::ServiceError;
use crate::service::idempotency::IdempotencyKey;
use crate::service::report::{OutcomeTarget, Recorded, ReportAnswer, ReportRequest};
use crate::service::views::OutcomeQuery;
use crate::store::OutcomeRecord;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new().routes(routes!(list_outcomes, create_outcome))
}

/// The header that makes a retried write (a selection, a report) count once.
const IDEMPOTENCY_KEY: &str = "idempotency-key";

/// An execution outcome: either for a selection (`selection_id`), or for a
/// pair given directly (`action`, `object_class`, `model_class`).
#[derive(Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateOutcome {
    /// The selection whose model was executed. Without it, give `action`,
    /// `object_class` and `model_class`.
    #[serde(default, deserialize_with = "super::extract::whole::option_i64")]
    pub selection_id: Option<i64>,
    #[schema(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Qualitative mode (default `default`).
    #[schema(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// The object class acted on (IRI or unique local name).
    #[schema(value_type = Option<super::contract::ClassRefSchema>)]
    pub object_class: Option<String>,
    /// The class whose model was executed (IRI or unique local name).
    #[schema(value_type = Option<super::contract::ClassRefSchema>)]
    pub model_class: Option<String>,
    pub success: bool,
    #[schema(value_type = Option<super::contract::NameSchema>)]
    pub robot_id: Option<String>,
    /// Any JSON the robot wants kept with the outcome (default null).
    #[serde(default)]
    pub details: Value,
}

/// The Beta posterior of the pair after this outcome.
#[derive(Debug, Serialize, ToSchema)]
pub struct PairDto {
    pub object_class: ClassDto,
    pub model_class: ClassDto,
    #[serde(flatten)]
    pub stats: PairStats,
    /// Deprecated (0.x only): the exact posterior `mean` under its old name.
    #[schema(deprecated)]
    pub p_success: f64,
}

/// The answer to an outcome report.
#[derive(Debug, Serialize, ToSchema)]
pub struct OutcomeCreated {
    pub outcome_id: i64,
    pub selection_id: Option<i64>,
    pub action: String,
    pub mode: String,
    pub success: bool,
    pub robot_id: Option<String>,
    pub model_id: Option<i64>,
    pub pair: PairDto,
    pub created_at: String,
}

/// A stored outcome.
#[derive(Debug, Serialize, ToSchema)]
pub struct OutcomeDto {
    pub outcome_id: i64,
    pub selection_id: Option<i64>,
    pub action: String,
    pub mode: String,
    pub object_class: ClassDto,
    pub model_class: ClassDto,
    pub model_id: Option<i64>,
    pub success: bool,
    pub robot_id: Option<String>,
    pub details: Value,
    pub created_at: String,
}

impl OutcomeDto {
    fn new(t: &Taxonomy, r: OutcomeRecord) -> Self {
        let row = r.row;
        OutcomeDto {
            outcome_id: r.id,
            selection_id: row.selection_id,
            object_class: ClassDto::from_iri(t, &row.object_class),
            model_class: ClassDto::from_iri(t, &row.model_class),
            action: row.action,
            mode: row.mode,
            model_id: row.model_id,
            success: row.success,
            robot_id: row.robot_id,
            details: row.details,
            created_at: r.created_at,
        }
    }
}

/// The checked `Idempotency-Key` header, if sent.
pub(super) fn idempotency_key(headers: &HeaderMap) -> Result<Option<IdempotencyKey>, ApiError> {
    let Some(value) = headers.get(IDEMPOTENCY_KEY) else {
        return Ok(None);
    };
    Ok(Some(IdempotencyKey::parse(value.to_str().ok())?))
}

/// The response document of a stored outcome.
fn render_outcome(catalog: &Catalog, r: &Recorded<'_>) -> Result<String, ServiceError> {
    let t = catalog.taxonomy();
    let row = r.row;
    let stats = PairStats::new(&catalog.hyper(&row.action), r.counts);
    let created = OutcomeCreated {
        outcome_id: r.outcome_id,
        selection_id: row.selection_id,
        success: row.success,
        model_id: row.model_id,
        pair: PairDto {
            object_class: ClassDto::from_iri(t, &row.object_class),
            model_class: ClassDto::from_iri(t, &row.model_class),
            p_success: stats.mean,
            stats,
        },
        action: row.action.clone(),
        mode: row.mode.clone(),
        robot_id: row.robot_id.clone(),
        created_at: r.created_at.to_string(),
    };
    serde_json::to_string(&created).map_err(|e| ServiceError::Internal(format!("serialising: {e}")))
}

/// Reports the outcome of executing a model on an object.
///
/// It updates the pair's counts, and so its Beta posterior, in the same
/// transaction as it is stored. A selection accepts exactly one outcome,
/// however late. With an `Idempotency-Key`, a retry of the same request
/// answers 200 with the first response and counts once, also when the
/// copies overlap or reach different replicas. Selection and outcome keys
/// share one namespace: a key used for a selection is refused here (422).
#[utoipa::path(
    post,
    path = "/v1/outcomes",
    tag = "outcomes",
    request_body = CreateOutcome,
    params(("Idempotency-Key" = Option<String>, Header, nullable = false, min_length = 1, max_length = 255, pattern = r"^[!-~](?:[ -~]*[!-~])?$", description = "1 to 255 characters; a retry with the same key and body counts once")),
    responses(
        (status = 201, description = "Recorded", body = OutcomeCreated),
        (status = 200, description = "A retry: the first response", body = OutcomeCreated),
        (status = 400, description = "Malformed JSON or Idempotency-Key", body = super::Problem),
        (status = 404, description = "Unknown selection or class, or unknown action (not in use: no stored hyperparameters, no active model; `suggestions` lists close names)", body = super::Problem),
        (status = 409, description = "The selection already has an outcome, or has no model", body = super::Problem),
        (status = 422, description = "Invalid field, or the key was used with another body or for a selection", body = super::Problem),
        (status = 503, description = "Too many writes are waiting, the write was planned on state another process changed, or the request reached its deadline before it stored anything; nothing was stored: retry after `Retry-After` seconds (with the same key)", body = super::Problem,
            headers(("Retry-After" = u32, description = "Seconds to wait before retrying"))),
        (status = 504, description = "Outcome unknown (problem type `https://suitgraph.dev/problems/outcome-unknown`): the write began to commit but was not answered in time, or the database connection broke during its commit; it may or may not be stored. Retrying with the same `Idempotency-Key` is safe (200 with the first response if it was stored)", body = super::Problem,
            headers(("Retry-After" = u32, description = "Seconds to wait before retrying"))),
    )
)]
#[tracing::instrument(skip_all)]
async fn create_outcome(
    State(state): State<SharedState>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<CreateOutcome>,
) -> Result<Response, ApiError> {
    let key = idempotency_key(&headers)?;
    let robot_id = Name::optional("robot_id", body.robot_id.as_deref())?;
    let direct = [
        ("action", body.action.is_some()),
        ("mode", body.mode.is_some()),
        ("object_class", body.object_class.is_some()),
        ("model_class", body.model_class.is_some()),
    ];
    if body.selection_id.is_some() {
        if let Some((field, _)) = direct.iter().find(|(_, given)| *given) {
            return Err(ApiError::unprocessable(format!(
                "'{field}' is taken from the selection; give either 'selection_id' or \
                 'action', 'object_class' and 'model_class'"
            )));
        }
    } else if let Some((field, _)) = direct.iter().find(|(f, given)| !given && *f != "mode") {
        return Err(ApiError::unprocessable(format!(
            "missing field '{field}': without 'selection_id', give 'action', 'object_class' \
             and 'model_class'"
        )));
    }
    let target = match body.selection_id {
        Some(id) => OutcomeTarget::Selection(id),
        None => OutcomeTarget::Pair {
            action: Name::parse("action", body.action.as_deref().unwrap_or_default())?
                .as_str()
                .to_string(),
            mode: Name::mode(body.mode.as_deref())?.as_str().to_string(),
            object_class: body.object_class.clone().unwrap_or_default(),
            model_class: body.model_class.clone().unwrap_or_default(),
        },
    };
    // The request as sent is what a retry must repeat.
    let canonical = match &key {
        Some(_) => serde_json::to_value(&body)
            .map_err(|e| ApiError::Internal(format!("serialising the request: {e}")))?,
        None => Value::Null,
    };
    let success = body.success;
    let request = ReportRequest {
        target,
        success,
        robot_id: robot_id.map(|r| r.as_str().to_string()),
        details: body.details,
    };
    let key = key.map(|k| (k, &canonical));
    match state.service.report(request, key, render_outcome).await? {
        ReportAnswer::Created(text) => {
            state.metrics.observe_outcome(success);
            Ok(raw_json(StatusCode::CREATED, text))
        }
        ReportAnswer::Replayed(text) => Ok(raw_json(StatusCode::OK, text)),
    }
}

/// `since` as a stored timestamp (UTC, milliseconds), so that the text
/// comparison in SQL is a time comparison.
fn parse_since(s: &str) -> Result<String, ApiError> {
    let parsed = chrono::DateTime::parse_from_rfc3339(s).or_else(|e| {
        // An unencoded '+' of an offset arrives as a space; nothing else
        // puts a space before the offset.
        match s.rsplit_once(' ') {
            Some((head, offset)) if offset.len() == 5 && offset.as_bytes()[2] == b':' => {
                chrono::DateTime::parse_from_rfc3339(&format!("{head}+{offset}")).map_err(|_| e)
            }
            _ => Err(e),
        }
    });
    parsed
        .map(|d| {
            d.with_timezone(&chrono::Utc)
                .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
        })
        .map_err(|e| {
            ApiError::bad_request(format!(
                "'since' must be an RFC 3339 time such as 2025-01-31T12:00:00Z: {e}"
            ))
        })
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListOutcomesQuery {
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Only this mode (any mode when absent).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// IRI or unique local name.
    #[param(value_type = Option<super::contract::ClassRefSchema>)]
    pub object_class: Option<String>,
    /// IRI or unique local name.
    #[param(value_type = Option<super::contract::ClassRefSchema>)]
    pub model_class: Option<String>,
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub robot_id: Option<String>,
    /// Only outcomes recorded at or after this RFC 3339 time.
    #[param(format = DateTime)]
    pub since: Option<String>,
}

/// The outcome history, oldest first (`order=desc`: newest first).
#[utoipa::path(
    get,
    path = "/v1/outcomes",
    tag = "outcomes",
    params(ListOutcomesQuery, IdListParams),
    responses(
        (status = 200, body = Page<OutcomeDto>),
        (status = 400, description = "Bad limit, cursor or since", body = super::Problem),
        (status = 404, description = "Unknown class", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all)]
async fn list_outcomes(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<ListOutcomesQuery>,
    ApiQuery(list): ApiQuery<IdListParams>,
) -> Result<ApiJson<Page<OutcomeDto>>, ApiError> {
    let paging = list.paging()?;
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let robot_id = Name::optional("robot_id", q.robot_id.as_deref())?;
    let since = q.since.as_deref().map(parse_since).transpose()?;
    let query = OutcomeQuery {
        action: action.map(|a| a.as_str().to_string()),
        mode: mode.map(|m| m.as_str().to_string()),
        object_class: q.object_class,
        model_class: q.model_class,
        robot_id: robot_id.map(|r| r.as_str().to_string()),
        since,
    };
    let listed = state.service.list_outcomes(query, paging).await?;
    let t = listed.catalog.taxonomy();
    Ok(ApiJson(Page::of_ids(listed.page, |r| {
        OutcomeDto::new(t, r)
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn since_is_normalised_to_the_stored_format() {
        let ok = |s: &str| parse_since(s).unwrap_or_else(|e| format!("error: {e}"));
        assert_eq!(ok("2025-01-31T12:00:00Z"), "2025-01-31T12:00:00.000Z");
        assert_eq!(
            ok("2025-01-31T14:00:00.5+02:00"),
            "2025-01-31T12:00:00.500Z"
        );
        assert_eq!(ok("2025-01-31T14:00:00 02:00"), "2025-01-31T12:00:00.000Z");
        for bad in ["yesterday", "2025-01-31", "2025-01-31T12:00:00", ""] {
            assert!(parse_since(bad).is_err(), "{bad}");
        }
    }
}
