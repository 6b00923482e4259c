use utoipa_axum::router::OpenApiRouter;

use super::SharedState;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
}
