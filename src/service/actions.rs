//! Setting an action's hyperparameters.

use std::sync::Arc;

use super::{Service, ServiceError};
use crate::catalog::Catalog;
use crate::store::ActionRecord;
use crate::suitability::{Hyperparameters, Policy};

impl Service {
    /// Stores an action's hyperparameters and policy; later selections and
    /// reads use them.
    pub async fn put_action(
        &self,
        action: &str,
        hyper: Hyperparameters,
        policy: Policy,
    ) -> Result<ActionRecord, ServiceError> {
        let record = self
            .change(async |tx, current| -> Result<_, ServiceError> {
                let record = tx.put_action(action, &hyper, policy).await?;
                let models = tx.active_models().await?;
                let actions = tx.actions().await?;
                let registered = tx.model_lineages().await?;
                let next = Catalog::new(Arc::clone(&current.ontology), models, actions, registered);
                Ok((record, next))
            })
            .await?;
        tracing::info!(action = %record.action, policy = %record.policy, "action settings stored");
        Ok(record)
    }
}

/// Most names a "did you mean" lists.
pub const MAX_SUGGESTIONS: usize = 3;

/// Fails with [`ServiceError::UnknownAction`] unless `action` is in use:
/// a request about an action nothing defines is almost always a typo, and
/// answering it (or storing it) would hide that.
pub fn require_action(catalog: &Catalog, action: &str) -> Result<(), ServiceError> {
    if catalog.action_in_use(action) {
        return Ok(());
    }
    Err(ServiceError::UnknownAction {
        action: action.to_string(),
        suggestions: suggest_names(action, catalog.actions_in_use(), MAX_SUGGESTIONS),
    })
}

/// Fails with [`ServiceError::UnknownMode`] unless `mode` is known for
/// `action` (which is in use): `default` always is, any other mode once a
/// model of the action was registered in it, active or retired. A mode is
/// a key of the learning state like the action, so a typo would otherwise
/// answer "no model here, learn one" and store experience nobody reads.
pub fn require_mode(catalog: &Catalog, action: &str, mode: &str) -> Result<(), ServiceError> {
    if catalog.mode_known(action, mode) {
        return Ok(());
    }
    Err(ServiceError::UnknownMode {
        action: action.to_string(),
        mode: mode.to_string(),
        suggestions: suggest_names(mode, catalog.modes_of(action), MAX_SUGGESTIONS),
    })
}

/// [`require_mode`] for a read without an action: `mode` must be known
/// for some action in use.
pub fn require_mode_anywhere(catalog: &Catalog, mode: &str) -> Result<(), ServiceError> {
    if catalog.mode_known_anywhere(mode) {
        return Ok(());
    }
    Err(ServiceError::UnknownMode {
        action: String::new(),
        mode: mode.to_string(),
        suggestions: suggest_names(mode, catalog.all_modes(), MAX_SUGGESTIONS),
    })
}

/// Up to `max` of `names` that `wanted` probably meant: the same name in
/// another case, names it is a case-insensitive prefix of (or that are a
/// prefix of it), then names within a few edits, closest first, ties by
/// name. Action names are few, so a scan is cheap.
pub fn suggest_names<'a>(
    wanted: &str,
    names: impl IntoIterator<Item = &'a str>,
    max: usize,
) -> Vec<String> {
    let w = wanted.to_lowercase();
    // Two edits catch a swapped pair ("graps"); a name of three letters or
    // fewer gets one, so that short names do not all match each other.
    let len = w.chars().count();
    let allowed = if len <= 3 { 1 } else { (len / 3).clamp(2, 3) };
    let mut ranked: Vec<(usize, usize, &str)> = names
        .into_iter()
        .filter(|n| *n != wanted)
        .filter_map(|n| {
            let l = n.to_lowercase();
            if l == w {
                return Some((0, 0, n));
            }
            if !w.is_empty() && (l.starts_with(&w) || w.starts_with(&l)) {
                return Some((1, l.len().abs_diff(w.len()), n));
            }
            let d = edit_distance(&w, &l);
            (d <= allowed).then_some((2, d, n))
        })
        .collect();
    ranked.sort_unstable();
    ranked.dedup_by(|a, b| a.2 == b.2);
    ranked
        .into_iter()
        .take(max)
        .map(|(_, _, n)| n.to_string())
        .collect()
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_insertions_deletions_and_substitutions() {
        assert_eq!(edit_distance("graps", "grasp"), 2);
        assert_eq!(edit_distance("gras", "grasp"), 1);
        assert_eq!(edit_distance("", "pour"), 4);
        assert_eq!(edit_distance("stow", "stow"), 0);
        assert_eq!(edit_distance("wipe", "swipe"), 1);
    }

    #[test]
    fn suggestions_rank_case_then_prefix_then_edits() {
        let names = ["grasp", "grasp-side", "stow", "pour", "Grasp"];
        assert_eq!(
            suggest_names("graps", names, 3),
            vec!["Grasp".to_string(), "grasp".to_string()]
        );
        assert_eq!(
            suggest_names("GRASP", names, 3),
            vec!["Grasp", "grasp", "grasp-side"]
        );
        assert_eq!(
            suggest_names("gra", names, 3),
            vec!["Grasp", "grasp", "grasp-side"]
        );
        assert_eq!(suggest_names("stwo", names, 3), vec!["stow"]);
        assert!(suggest_names("launch", names, 3).is_empty());
        assert_eq!(suggest_names("grasp-sid", names, 1), vec!["grasp-side"]);
        // The name itself is not a suggestion for itself.
        assert!(!suggest_names("pour", names, 3).contains(&"pour".to_string()));
    }
}
