//! Bearer tokens with roles. With no tokens configured every request is
//! allowed, and the server refuses to listen anywhere but loopback.

use axum::extract::{Request, State};
use axum::http::Method;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};
use thiserror::Error;
use utoipa::Modify;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};

use super::{ApiError, SharedState};

/// What a token may do; each role includes the ones before it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// GET requests.
    Read,
    /// Read, plus selections and outcomes.
    Robot,
    /// Everything.
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Read => "read",
            Role::Robot => "robot",
            Role::Admin => "admin",
        }
    }
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum TokenSpecError {
    #[error("token entry {index} ('{entry}') is not of the form role:secret")]
    Malformed { index: usize, entry: String },
    #[error("token entry {index} has unknown role '{role}': use read, robot or admin")]
    UnknownRole { index: usize, role: String },
    #[error("token entry {index} has an empty secret")]
    EmptySecret { index: usize },
}

/// The configured tokens, kept as SHA-256 digests so comparisons take the
/// same time whatever the secret.
#[derive(Debug, Clone, Default)]
pub struct Auth {
    tokens: Vec<([u8; 32], Role)>,
}

impl Auth {
    /// No tokens: every request is allowed.
    pub fn disabled() -> Auth {
        Auth::default()
    }

    /// Parses `role:secret` entries separated by commas or newlines; blank
    /// lines and lines starting with `#` are skipped.
    pub fn parse(spec: &str) -> Result<Auth, TokenSpecError> {
        let mut tokens = Vec::new();
        let entries = spec
            .split([',', '\n'])
            .map(str::trim)
            .filter(|e| !e.is_empty() && !e.starts_with('#'));
        for (i, entry) in entries.enumerate() {
            let index = i + 1;
            let (role, secret) =
                entry
                    .split_once(':')
                    .ok_or_else(|| TokenSpecError::Malformed {
                        index,
                        entry: entry.chars().take(20).collect(),
                    })?;
            let role = match role.trim() {
                "read" => Role::Read,
                "robot" => Role::Robot,
                "admin" => Role::Admin,
                other => {
                    return Err(TokenSpecError::UnknownRole {
                        index,
                        role: other.to_string(),
                    });
                }
            };
            let secret = secret.trim();
            if secret.is_empty() {
                return Err(TokenSpecError::EmptySecret { index });
            }
            tokens.push((digest(secret), role));
        }
        Ok(Auth { tokens })
    }

    pub fn is_enabled(&self) -> bool {
        !self.tokens.is_empty()
    }

    /// The role of a presented secret, if it is a configured token.
    pub fn role_of(&self, secret: &str) -> Option<Role> {
        let d = digest(secret);
        self.tokens.iter().find(|(t, _)| *t == d).map(|(_, r)| *r)
    }
}

fn digest(secret: &str) -> [u8; 32] {
    Sha256::digest(secret.as_bytes()).into()
}

/// The role a request needs, or `None` for the unauthenticated probes.
pub fn required_role(method: &Method, path: &str) -> Option<Role> {
    if path == "/healthz" || path == "/readyz" {
        return None;
    }
    if (method == Method::GET || method == Method::HEAD) && super::web::is_public(path) {
        return None;
    }
    if method == Method::GET || method == Method::HEAD {
        return Some(Role::Read);
    }
    // A robot told by the specification heuristic to learn a model may
    // register it; the handler keeps replacing a model for admins.
    if method == Method::POST
        && (path == "/v1/selections" || path == "/v1/outcomes" || path == "/v1/models")
    {
        return Some(Role::Robot);
    }
    Some(Role::Admin)
}

/// The secret of an `Authorization: Bearer <secret>` value. The scheme name
/// is case-insensitive (RFC 9110 section 11.1), the secret is not.
pub(super) fn bearer_secret(value: &str) -> Option<&str> {
    let (scheme, secret) = value.trim_start().split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then_some(secret.trim())
}

/// Middleware: 401 without a valid token, 403 when its role is too low.
pub async fn require_role(State(state): State<SharedState>, req: Request, next: Next) -> Response {
    if !state.auth.is_enabled() {
        return next.run(req).await;
    }
    let Some(needed) = required_role(req.method(), req.uri().path()) else {
        return next.run(req).await;
    };
    let presented = req
        .headers()
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer_secret);
    let Some(secret) = presented else {
        return ApiError::Unauthorized("send 'Authorization: Bearer <token>'".into())
            .into_response();
    };
    match state.auth.role_of(secret) {
        None => ApiError::Unauthorized("unknown token".into()).into_response(),
        Some(role) if role < needed => ApiError::Forbidden(format!(
            "this needs the '{}' role; the token has '{}'",
            needed.as_str(),
            role.as_str()
        ))
        .into_response(),
        Some(role) => {
            let mut req = req;
            req.extensions_mut().insert(role);
            next.run(req).await
        }
    }
}

/// Adds the bearer scheme to the OpenAPI document.
#[derive(Debug)]
pub struct SecurityAddon;

impl Modify for SecurityAddon {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
        openapi.security = Some(vec![utoipa::openapi::security::SecurityRequirement::new(
            "bearer",
            Vec::<String>::new(),
        )]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_tokens_and_roles() {
        let a = Auth::parse("read:r1, robot:r2\nadmin:a3\n# comment\n").expect("valid");
        assert_eq!(a.role_of("r1"), Some(Role::Read));
        assert_eq!(a.role_of("r2"), Some(Role::Robot));
        assert_eq!(a.role_of("a3"), Some(Role::Admin));
        assert_eq!(a.role_of("nope"), None);
        assert!(a.is_enabled());
        assert!(!Auth::parse("").expect("empty is fine").is_enabled());
    }

    #[test]
    fn rejects_bad_token_specs() {
        assert!(matches!(
            Auth::parse("nocolon"),
            Err(TokenSpecError::Malformed { .. })
        ));
        assert!(matches!(
            Auth::parse("boss:x"),
            Err(TokenSpecError::UnknownRole { .. })
        ));
        assert!(matches!(
            Auth::parse("read:"),
            Err(TokenSpecError::EmptySecret { .. })
        ));
    }

    #[test]
    fn the_bearer_scheme_is_case_insensitive() {
        for v in ["Bearer s3", "bearer s3", "BEARER s3", "bEaReR  s3 "] {
            assert_eq!(bearer_secret(v), Some("s3"), "{v}");
        }
        assert_eq!(bearer_secret("Basic s3"), None);
        assert_eq!(bearer_secret("Bearers3"), None);
        assert_eq!(bearer_secret("Bearer"), None);
    }

    #[test]
    fn roles_per_route() {
        assert_eq!(required_role(&Method::GET, "/healthz"), None);
        assert_eq!(required_role(&Method::GET, "/v1/models"), Some(Role::Read));
        // The dashboard page holds no data; its /v1 calls carry the token.
        assert_eq!(required_role(&Method::GET, "/"), None);
        assert_eq!(required_role(&Method::GET, "/ui/app.js"), None);
        assert_eq!(required_role(&Method::POST, "/"), Some(Role::Admin));
        assert_eq!(required_role(&Method::GET, "/ui/other"), Some(Role::Read));
        assert_eq!(
            required_role(&Method::POST, "/v1/selections"),
            Some(Role::Robot)
        );
        assert_eq!(
            required_role(&Method::POST, "/v1/outcomes"),
            Some(Role::Robot)
        );
        assert_eq!(
            required_role(&Method::POST, "/v1/models"),
            Some(Role::Robot)
        );
        assert_eq!(
            required_role(&Method::POST, "/v1/models/1/promote"),
            Some(Role::Admin)
        );
        assert_eq!(
            required_role(&Method::DELETE, "/v1/models/1"),
            Some(Role::Admin)
        );
    }
}
