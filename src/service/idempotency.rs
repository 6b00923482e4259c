//! `Idempotency-Key`: a retried selection or outcome report is stored once
//! and answers the first response; the same key with another request is
//! refused.
//!
//! The key is claimed inside the store's transaction together with the
//! selection or outcome it stands for ([`crate::store::IdempotencyClaim`]),
//! so two identical requests racing each other (even in one batch, or on
//! two replicas) store one. Selection and outcome keys share one namespace:
//! a key names one request, so a key used on one endpoint is refused on the
//! other. This module decides what a used key means for a request.

use serde_json::Value;
use sha2::{Digest, Sha256};

use super::ServiceError;
use crate::store::{IdempotencyClaim, IdempotencyRecord, KeyUse};

/// The endpoint a keyed request was sent to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Selection,
    Outcome,
}

impl Endpoint {
    fn of(used: KeyUse) -> Endpoint {
        match used {
            KeyUse::Selection(_) => Endpoint::Selection,
            KeyUse::Outcome(_) => Endpoint::Outcome,
        }
    }

    fn request(self) -> &'static str {
        match self {
            Endpoint::Selection => "a selection (POST /v1/selections)",
            Endpoint::Outcome => "an outcome report (POST /v1/outcomes)",
        }
    }

    fn noun(self) -> &'static str {
        match self {
            Endpoint::Selection => "selection",
            Endpoint::Outcome => "report",
        }
    }
}

/// The longest key accepted.
pub const MAX_KEY_LEN: usize = 255;

/// A checked key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdempotencyKey(String);

impl IdempotencyKey {
    /// `raw` is the header value if it is visible ASCII, `None` otherwise.
    pub fn parse(raw: Option<&str>) -> Result<IdempotencyKey, ServiceError> {
        let key = raw.ok_or_else(|| {
            ServiceError::Malformed("'Idempotency-Key' must be visible ASCII".into())
        })?;
        if key.is_empty() || key.len() > MAX_KEY_LEN {
            return Err(ServiceError::Malformed(format!(
                "'Idempotency-Key' must be 1 to {MAX_KEY_LEN} characters long"
            )));
        }
        Ok(IdempotencyKey(key.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The claim on this key by a request whose canonical form is `request`.
    pub fn claim(self, request: &Value) -> IdempotencyClaim {
        IdempotencyClaim {
            key: self.0,
            request_hash: request_hash(request),
        }
    }
}

/// The answer for a request to `endpoint` whose key was used before: the
/// first response when it is the same request, otherwise a 422.
pub fn replay(
    claim: &IdempotencyClaim,
    used: IdempotencyRecord,
    endpoint: Endpoint,
) -> Result<String, ServiceError> {
    let used_for = Endpoint::of(used.used_for);
    if used_for != endpoint {
        Err(ServiceError::Invalid(format!(
            "Idempotency-Key '{}' was already used for {}; selection and outcome keys share \
             one namespace, so send this {} with a new key",
            claim.key,
            used_for.request(),
            endpoint.noun()
        )))
    } else if used.request_hash == claim.request_hash {
        Ok(used.response)
    } else {
        Err(ServiceError::Invalid(format!(
            "Idempotency-Key '{}' was already used with a different request body",
            claim.key
        )))
    }
}

/// SHA-256 (hex) of the canonical request: absent optional fields and
/// explicit nulls are the same request.
pub fn request_hash(request: &Value) -> String {
    let mut text = String::new();
    canonical(request, &mut text);
    hex::encode(Sha256::digest(text.as_bytes()))
}

/// JSON with object keys sorted at every level, so that requests that
/// differ only in key order or whitespace hash the same.
fn canonical(value: &Value, out: &mut String) {
    match value {
        Value::Object(map) => {
            let mut entries: Vec<(&String, &Value)> = map.iter().collect();
            entries.sort_unstable_by(|a, b| a.0.cmp(b.0));
            out.push('{');
            for (i, (k, v)) in entries.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String(k.clone()).to_string());
                out.push(':');
                canonical(v, out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, v) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                canonical(v, out);
            }
            out.push(']');
        }
        scalar => out.push_str(&scalar.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn canon(v: &Value) -> String {
        let mut s = String::new();
        canonical(v, &mut s);
        s
    }

    #[test]
    fn canonical_json_ignores_key_order_and_keeps_values() {
        let a = serde_json::json!({"b": [1, {"y": null, "x": "é\"q"}], "a": 1.5});
        let b = serde_json::json!({"a": 1.5, "b": [1, {"x": "é\"q", "y": null}]});
        assert_eq!(canon(&a), canon(&b));
        assert_eq!(canon(&a), r#"{"a":1.5,"b":[1,{"x":"é\"q","y":null}]}"#);
        assert_ne!(
            canon(&serde_json::json!([1, 2])),
            canon(&serde_json::json!([2, 1]))
        );
    }

    #[test]
    fn a_used_key_replays_the_same_request_and_refuses_another() {
        let body = serde_json::json!({"selection_id": 1, "success": true});
        let claim = IdempotencyKey::parse(Some("k")).map(|k| k.claim(&body));
        let Ok(claim) = claim else {
            panic!("a one-character key is valid");
        };
        let used = IdempotencyRecord {
            key: "k".into(),
            request_hash: claim.request_hash.clone(),
            used_for: KeyUse::Outcome(7),
            response: "{\"outcome_id\":7}".into(),
            created_at: "2026-01-01T00:00:00.000Z".into(),
        };
        assert_eq!(
            replay(&claim, used.clone(), Endpoint::Outcome)
                .ok()
                .as_deref(),
            Some("{\"outcome_id\":7}")
        );
        let other = IdempotencyRecord {
            request_hash: request_hash(&serde_json::json!({"success": false})),
            ..used.clone()
        };
        assert!(matches!(
            replay(&claim, other, Endpoint::Outcome),
            Err(ServiceError::Invalid(_))
        ));
        // One namespace: the same key on the other endpoint is refused, and
        // the answer says what the key was used for.
        match replay(&claim, used, Endpoint::Selection) {
            Err(ServiceError::Invalid(m)) => {
                assert!(m.contains("an outcome report (POST /v1/outcomes)"), "{m}");
            }
            other => panic!("{other:?}"),
        }
        assert!(IdempotencyKey::parse(Some("")).is_err());
        assert!(IdempotencyKey::parse(None).is_err());
        assert!(IdempotencyKey::parse(Some(&"x".repeat(MAX_KEY_LEN + 1))).is_err());
    }
}
