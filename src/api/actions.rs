use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::extract::Page;
use super::{ApiError, ApiJson, ApiPath, Name, SharedState};
use crate::store::ActionRecord;
use crate::suitability::{Hyperparameters, Policy, PolicyKind, PosteriorForm};

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(list_actions))
        .routes(routes!(get_action, put_action))
}

/// An action's settings: the Beta prior, the threshold tau of both
/// heuristics, the sample count |B| of the selection estimate, the
/// posterior form and the selection policy.
#[derive(Debug, Serialize, ToSchema, PartialEq)]
pub struct ActionDto {
    pub action: String,
    pub alpha0: f64,
    pub beta0: f64,
    pub tau: f64,
    /// |B|: Beta draws averaged into each selection's p_success.
    pub samples: u32,
    /// `paper`: Beta(alpha0 + N+ - 1, beta0 + N- - 1); `conjugate`: Beta(alpha0 + N+, beta0 + N-).
    #[schema(value_type = String)]
    pub posterior: PosteriorForm,
    /// How selections choose among C_o: `paper` (Algorithm 1) or `thompson`.
    #[schema(value_type = super::contract::PolicySchema)]
    pub policy: PolicyKind,
    /// w in θ · s^w; only with the `thompson` policy.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub similarity_weight: Option<f64>,
    /// False when nothing is stored and these are the defaults.
    pub stored: bool,
    pub updated_at: Option<String>,
    /// Active models registered for the action, over every mode.
    pub models: usize,
    /// Stored selections of the action, over every mode and decision; only
    /// in the list (`GET /v1/actions`), for fleet views.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selections: Option<i64>,
}

impl ActionDto {
    fn new(
        action: &str,
        hyper: &Hyperparameters,
        policy: Policy,
        updated_at: Option<&str>,
    ) -> Self {
        ActionDto {
            action: action.to_string(),
            alpha0: hyper.alpha0(),
            beta0: hyper.beta0(),
            tau: hyper.tau(),
            samples: hyper.samples(),
            posterior: hyper.posterior_form(),
            policy: policy.kind(),
            similarity_weight: policy.similarity_weight(),
            stored: updated_at.is_some(),
            updated_at: updated_at.map(str::to_string),
            models: 0,
            selections: None,
        }
    }
}

impl From<&ActionRecord> for ActionDto {
    fn from(r: &ActionRecord) -> Self {
        ActionDto::new(&r.action, &r.hyper, r.policy, Some(&r.updated_at))
    }
}

/// New settings; a missing field takes its default (the paper's
/// alpha0 = beta0 = 3, tau = 0.6, |B| = 100, `paper` posterior, `paper`
/// policy).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PutAction {
    /// alpha0 of the Beta prior, between 0.01 and 1000000; with the `paper`
    /// posterior at least 1.01 (it subtracts 1).
    #[schema(default = 3.0, minimum = 0.01, maximum = 1000000.0)]
    pub alpha0: Option<f64>,
    /// beta0 of the Beta prior, between 0.01 and 1000000; with the `paper`
    /// posterior at least 1.01 (it subtracts 1).
    #[schema(default = 3.0, minimum = 0.01, maximum = 1000000.0)]
    pub beta0: Option<f64>,
    #[schema(default = 0.6, minimum = 0.0, maximum = 1.0)]
    pub tau: Option<f64>,
    /// |B|, between 1 and 100000.
    #[schema(default = 100, minimum = 1, maximum = 100000)]
    #[serde(default, deserialize_with = "super::extract::whole::option_u64")]
    pub samples: Option<u64>,
    /// `paper` or `conjugate`.
    #[schema(default = "paper", value_type = Option<super::contract::PosteriorSchema>)]
    pub posterior: Option<String>,
    /// `paper` (Algorithm 1; reproduces the paper) or `thompson` (does not
    /// lock in on the candidate that led first; README, "Policies").
    #[schema(default = "paper", value_type = Option<super::contract::PolicySchema>)]
    pub policy: Option<String>,
    /// w in θ · s(o, õ)^w, between 0 and 10: 0 ignores the ontology, 1
    /// weighs by similarity as Eq. 1 does. Only with `thompson`.
    #[schema(default = 0.5, minimum = 0.0, maximum = 10.0)]
    pub similarity_weight: Option<f64>,
}

impl PutAction {
    fn hyperparameters(&self) -> Result<Hyperparameters, ApiError> {
        let d = Hyperparameters::default();
        let posterior = match &self.posterior {
            None => d.posterior_form(),
            Some(p) => p.parse::<PosteriorForm>()?,
        };
        Ok(Hyperparameters::new(
            self.alpha0.unwrap_or(d.alpha0()),
            self.beta0.unwrap_or(d.beta0()),
            self.tau.unwrap_or(d.tau()),
            self.samples.unwrap_or(u64::from(d.samples())),
            posterior,
        )?)
    }

    fn policy(&self) -> Result<Policy, ApiError> {
        let kind = match self.policy.as_deref() {
            None => PolicyKind::Paper,
            // The text form `thompson:w=W` is the command line's; here the
            // weight has a field of its own.
            Some(p) => p.parse::<PolicyKind>().map_err(|_| {
                ApiError::unprocessable(format!(
                    "unknown policy '{p}': use 'paper' or 'thompson' (with an optional \
                     'similarity_weight' between 0 and {})",
                    Policy::MAX_SIMILARITY_WEIGHT
                ))
            })?,
        };
        Ok(Policy::from_parts(kind, self.similarity_weight)?)
    }
}

/// Active models of `action`, over every mode.
fn model_count(catalog: &crate::catalog::Catalog, action: &str) -> usize {
    catalog
        .groups()
        .filter(|(a, _, _)| *a == action)
        .map(|(_, _, g)| g.len())
        .sum()
}

/// Actions in use, by name: those with stored hyperparameters and those with
/// a registered model (the defaults, `stored: false`), each with its count of
/// active models.
///
/// The envelope of every list; the actions are few (they are held in the
/// in-memory catalog), so the whole list is one page and `next_cursor` is
/// always null.
#[utoipa::path(
    get,
    path = "/v1/actions",
    tag = "actions",
    responses((status = 200, body = Page<ActionDto>))
)]
#[tracing::instrument(skip_all)]
async fn list_actions(
    State(state): State<SharedState>,
) -> Result<ApiJson<Page<ActionDto>>, ApiError> {
    // The catalog holds exactly the stored actions and active models.
    let catalog = state.service.catalog();
    let mut by_name: std::collections::BTreeMap<&str, ActionDto> = catalog
        .actions()
        .map(|a| (a.action.as_str(), ActionDto::from(a)))
        .collect();
    for (action, _, group) in catalog.groups() {
        by_name
            .entry(action)
            .or_insert_with(|| {
                ActionDto::new(action, &Hyperparameters::default(), Policy::default(), None)
            })
            .models += group.len();
    }
    let counts = state.service.selections_per_action().await?;
    for (action, dto) in &mut by_name {
        dto.selections = Some(counts.get(*action).copied().unwrap_or(0));
    }
    Ok(ApiJson(Page::whole(by_name.into_values().collect())))
}

/// An action's hyperparameters: the stored ones, or the defaults (`stored: false`).
#[utoipa::path(
    get,
    path = "/v1/actions/{action}",
    tag = "actions",
    params(("action" = super::contract::NameSchema, Path, description = "Action name")),
    responses((status = 200, body = ActionDto), (status = 422, body = super::Problem))
)]
#[tracing::instrument(skip(state))]
async fn get_action(
    State(state): State<SharedState>,
    ApiPath(action): ApiPath<String>,
) -> Result<ApiJson<ActionDto>, ApiError> {
    let action = Name::parse("action", &action)?;
    // The catalog holds exactly what selections use.
    let catalog = state.service.catalog();
    let mut dto = match catalog.action(action.as_str()) {
        Some(record) => ActionDto::from(record),
        None => ActionDto::new(
            action.as_str(),
            &Hyperparameters::default(),
            Policy::default(),
            None,
        ),
    };
    dto.models = model_count(&catalog, action.as_str());
    Ok(ApiJson(dto))
}

/// Stores an action's hyperparameters and selection policy; later selections
/// and read endpoints use them.
#[utoipa::path(
    put,
    path = "/v1/actions/{action}",
    tag = "actions",
    params(("action" = super::contract::NameSchema, Path, description = "Action name")),
    request_body = PutAction,
    responses(
        (status = 200, description = "Stored", body = ActionDto),
        (status = 400, description = "Malformed JSON", body = super::Problem),
        (status = 422, description = "Invalid hyperparameters or policy", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state, body))]
async fn put_action(
    State(state): State<SharedState>,
    ApiPath(action): ApiPath<String>,
    ApiJson(body): ApiJson<PutAction>,
) -> Result<ApiJson<ActionDto>, ApiError> {
    let action = Name::parse("action", &action)?;
    let hyper = body.hyperparameters()?;
    let policy = body.policy()?;
    let record = state
        .service
        .put_action(action.as_str(), hyper, policy)
        .await?;
    let mut dto = ActionDto::from(&record);
    dto.models = model_count(&state.service.catalog(), &record.action);
    Ok(ApiJson(dto))
}
