//! `GET /v1/outcomes/histogram`: outcome counts per time bucket.

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{ApiError, ApiJson, ApiQuery, Name, SharedState};
use crate::store::Bucket;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new().routes(routes!(histogram))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct HistogramQuery {
    /// `minute`, `hour` (default) or `day`, in UTC.
    #[param(inline)]
    pub bucket: Option<BucketParam>,
    /// Only outcomes of this action (default: every action).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Only outcomes of this mode (default: every mode).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// The latest buckets to return, 1 to 2000 (default 200).
    #[param(minimum = 1, maximum = 2000)]
    pub limit: Option<i64>,
}

/// A bucket width, in UTC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum BucketParam {
    Minute,
    #[default]
    Hour,
    Day,
}

/// Outcomes reported in one bucket.
#[derive(Debug, Serialize, ToSchema)]
pub struct BucketDto {
    /// Start of the bucket as a UTC timestamp prefix: `2026-12-14T17:51`
    /// (minute), `2026-12-14T17` (hour) or `2026-12-14` (day).
    pub bucket: String,
    pub successes: i64,
    pub failures: i64,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct HistogramDto {
    pub bucket: String,
    pub action: Option<String>,
    pub mode: Option<String>,
    /// Buckets with at least one outcome, oldest first.
    pub buckets: Vec<BucketDto>,
}

/// Outcome counts per time bucket, for success-rate plots.
#[utoipa::path(
    get,
    path = "/v1/outcomes/histogram",
    tag = "dashboards",
    params(HistogramQuery),
    responses(
        (status = 200, body = HistogramDto),
        (status = 400, body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn histogram(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<HistogramQuery>,
) -> Result<ApiJson<HistogramDto>, ApiError> {
    let bucket = match q.bucket.unwrap_or_default() {
        BucketParam::Minute => Bucket::Minute,
        BucketParam::Hour => Bucket::Hour,
        BucketParam::Day => Bucket::Day,
    };
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let action = action.map(|a| a.as_str().to_string());
    let mode = mode.map(|m| m.as_str().to_string());
    let rows = state
        .service
        .histogram(bucket, action.clone(), mode.clone(), q.limit)
        .await?;
    Ok(ApiJson(HistogramDto {
        bucket: bucket.as_str().to_string(),
        action,
        mode,
        buckets: rows
            .into_iter()
            .map(|r| BucketDto {
                bucket: r.bucket,
                successes: r.successes,
                failures: r.failures,
            })
            .collect(),
    }))
}
