//! The paper's two heuristics (Section IV-B), on exact posterior means.

use super::BetaParams;

/// Why the generalisation heuristic holds or not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeneralisationReason {
    /// Every sibling has P(S=1 | M_o used on it) >= tau.
    AllSiblingsMeetTau,
    /// o has no siblings, so there is no evidence the model carries over
    /// to anything its parent covers.
    NoSiblings,
    /// At least one sibling is below tau (possibly because it was never tried).
    SiblingsBelowTau,
}

impl GeneralisationReason {
    pub fn as_str(self) -> &'static str {
        match self {
            GeneralisationReason::AllSiblingsMeetTau => "all_siblings_meet_tau",
            GeneralisationReason::NoSiblings => "no_siblings",
            GeneralisationReason::SiblingsBelowTau => "siblings_below_tau",
        }
    }
}

/// Outcome of the generalisation heuristic for one model M_o.
#[derive(Debug, Clone, PartialEq)]
pub struct Generalisation {
    pub general: bool,
    pub reason: GeneralisationReason,
    /// Per sibling, in the order given: whether its mean meets tau.
    pub meets: Vec<bool>,
}

/// Generalisation heuristic: M_o can be transferred to o's parent when, for
/// every sibling õ of o, E[P(S=1 | õ, o)] >= tau, where the Beta is that of
/// M_o used on õ. Without siblings it does not hold.
pub fn generalisation(siblings: &[BetaParams], tau: f64) -> Generalisation {
    let meets: Vec<bool> = siblings.iter().map(|b| b.mean() >= tau).collect();
    let (general, reason) = if meets.is_empty() {
        (false, GeneralisationReason::NoSiblings)
    } else if meets.iter().all(|&m| m) {
        (true, GeneralisationReason::AllSiblingsMeetTau)
    } else {
        (false, GeneralisationReason::SiblingsBelowTau)
    };
    Generalisation {
        general,
        reason,
        meets,
    }
}

/// Why a new model is needed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecificationReason {
    /// C_o is empty: no related class has a model.
    EmptyCluster,
    /// Every candidate has E[P(S=0 | õ, o)] >= tau.
    AllUnsuitable,
}

impl SpecificationReason {
    pub fn as_str(self) -> &'static str {
        match self {
            SpecificationReason::EmptyCluster => "empty_cluster",
            SpecificationReason::AllUnsuitable => "all_unsuitable",
        }
    }
}

/// Outcome of the specification heuristic for one object class.
#[derive(Debug, Clone, PartialEq)]
pub struct Specification {
    pub new_model_needed: bool,
    pub reason: Option<SpecificationReason>,
}

/// Specification heuristic: a new model for o is needed when C_o is empty,
/// or when every candidate has E[P(S=0 | õ, o)] >= tau.
pub fn specification(candidates: &[BetaParams], tau: f64) -> Specification {
    let reason = if candidates.is_empty() {
        Some(SpecificationReason::EmptyCluster)
    } else if candidates.iter().all(|b| b.mean_failure() >= tau) {
        Some(SpecificationReason::AllUnsuitable)
    } else {
        None
    };
    Specification {
        new_model_needed: reason.is_some(),
        reason,
    }
}

/// The paper's o* of Table II: among candidates whose exact mean is >= tau,
/// the one with the highest mean (first on ties); `None` is the table's '/'.
pub fn best_generalising(candidates: &[BetaParams], tau: f64) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, b) in candidates.iter().enumerate() {
        let m = b.mean();
        if m >= tau && best.is_none_or(|(_, bm)| m > bm) {
            best = Some((i, m));
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suitability::{Counts, Hyperparameters, PosteriorForm};

    #[test]
    fn seven_of_ten_is_the_fewest_that_generalise() {
        // Paper, footnote to Table II: alpha0 = beta0 = 3, tau = 0.6.
        let h = Hyperparameters::default();
        for k in 0..=10 {
            let b = h.posterior(Counts::new(k, 10 - k));
            let g = generalisation(&[b], h.tau());
            assert_eq!(g.general, k >= 7, "{k} successes: mean {}", b.mean());
            assert_eq!(best_generalising(&[b], h.tau()).is_some(), k >= 7);
        }
    }

    #[test]
    fn paper_example_with_alpha_beta_one_is_the_conjugate_reading() {
        // Section IV-B: alpha0 = beta0 = 1, tau = 0.8: three successes and no
        // failure suffice; with one failure, eight successes are needed. That
        // arithmetic is the conjugate form's (Beta(1,1) prior). 7 successes and
        // 1 failure land exactly on tau (8/10), so "eight" is the paper being
        // conservative; only the unambiguous cases are pinned here.
        let h = Hyperparameters::new(1.0, 1.0, 0.8, 100, PosteriorForm::Conjugate).expect("valid");
        let ok = |s, f| generalisation(&[h.posterior(Counts::new(s, f))], h.tau()).general;
        assert!(!ok(2, 0));
        assert!(ok(3, 0));
        assert!(!ok(6, 1));
        assert!(ok(8, 1));
    }

    #[test]
    fn no_siblings_does_not_generalise() {
        let g = generalisation(&[], 0.6);
        assert!(!g.general);
        assert_eq!(g.reason, GeneralisationReason::NoSiblings);
    }

    #[test]
    fn one_untried_sibling_blocks_generalisation() {
        let h = Hyperparameters::default();
        let tried = h.posterior(Counts::new(10, 0));
        let untried = h.posterior(Counts::default());
        let g = generalisation(&[tried, untried], h.tau());
        assert!(!g.general);
        assert_eq!(g.meets, vec![true, false]);
        assert_eq!(g.reason, GeneralisationReason::SiblingsBelowTau);
    }

    #[test]
    fn specification_reasons() {
        let h = Hyperparameters::default();
        assert_eq!(
            specification(&[], h.tau()).reason,
            Some(SpecificationReason::EmptyCluster)
        );
        let bad = h.posterior(Counts::new(1, 9));
        let good = h.posterior(Counts::new(8, 2));
        let all_bad = specification(&[bad, bad], h.tau());
        assert!(all_bad.new_model_needed);
        assert_eq!(all_bad.reason, Some(SpecificationReason::AllUnsuitable));
        let mixed = specification(&[bad, good], h.tau());
        assert!(!mixed.new_model_needed);
        assert_eq!(mixed.reason, None);
        // Untried candidates (mean 0.5 failure) are not yet unsuitable.
        assert!(!specification(&[h.posterior(Counts::default())], h.tau()).new_model_needed);
    }

    #[test]
    fn best_generalising_picks_the_highest_mean_above_tau() {
        let h = Hyperparameters::default();
        let c = [
            h.posterior(Counts::new(7, 3)),
            h.posterior(Counts::new(9, 1)),
            h.posterior(Counts::new(2, 8)),
        ];
        assert_eq!(best_generalising(&c, h.tau()), Some(1));
        assert_eq!(best_generalising(&c[2..], h.tau()), None);
    }
}
