//! How Algorithm 1 answered a selection, as the audit log stores it and
//! every layer above reads it.

/// How a selection was answered (paper Algorithm 1).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    /// The object class has its own model, returned directly.
    OwnModel,
    /// The argmax of the recursive posterior over C_o.
    Generalised,
    /// No candidate: C_o is empty or every candidate was excluded.
    None,
}

impl Decision {
    pub fn as_str(self) -> &'static str {
        match self {
            Decision::OwnModel => "own_model",
            Decision::Generalised => "generalised",
            Decision::None => "none",
        }
    }

    /// The decision a stored `as_str` names.
    pub fn parse(text: &str) -> Option<Decision> {
        [Decision::OwnModel, Decision::Generalised, Decision::None]
            .into_iter()
            .find(|d| d.as_str() == text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stored_text_parses_back_and_serialises_the_same() {
        for d in [Decision::OwnModel, Decision::Generalised, Decision::None] {
            assert_eq!(Decision::parse(d.as_str()), Some(d));
            assert_eq!(
                serde_json::to_string(&d).unwrap_or_default(),
                format!("\"{}\"", d.as_str())
            );
        }
        assert_eq!(Decision::parse("Generalised"), None);
    }
}
