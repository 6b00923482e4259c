//! The recursive suitability distribution (paper Eq. 1) and model selection
//! (Algorithm 1):
//!
//! P_{t+1}(õ | o) = η · s(o, õ) · P(S | õ, o) · P_t(õ | o), with P_0 uniform,
//! and o* = argmax P_{t+1}.
//!
//! Values are kept as natural logarithms and renormalised at every step, so
//! no product of many small factors ever underflows.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::{BetaParams, Hyperparameters, SuitabilityError};

/// The stored P_t over one object's candidates, keyed by candidate class IRI.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SuitabilityState {
    /// Number of updates applied so far.
    pub t: u64,
    /// ln P_t per candidate; P_t sums to 1 over the entries.
    pub log_p: Vec<(String, f64)>,
}

impl SuitabilityState {
    fn log_p_of(&self, key: &str) -> Option<f64> {
        self.log_p.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
    }

    /// P_t over the current candidates `keys`, carried over exactly as
    /// [`select`] does before updating (new candidates enter with 1/|C_o|,
    /// then renormalised), so read-only views show the prior the next
    /// selection will start from.
    pub fn carried_over(&self, keys: &[&str]) -> Vec<f64> {
        self.carried_log(keys.iter().copied())
            .into_iter()
            .map(f64::exp)
            .collect()
    }

    /// The state with its candidate keys renamed by `map` (keys it returns
    /// `None` for stay), or `None` when no key changes. Candidates that end
    /// up under one key became one class: their probabilities are added
    /// (ln-sum-exp), so P_t still sums to 1 and t is kept.
    pub fn renamed<'a>(&self, map: impl Fn(&str) -> Option<&'a str>) -> Option<SuitabilityState> {
        if !self.log_p.iter().any(|(k, _)| map(k).is_some()) {
            return None;
        }
        let mut log_p: Vec<(String, f64)> = Vec::with_capacity(self.log_p.len());
        for (key, value) in &self.log_p {
            let key = map(key).unwrap_or(key);
            match log_p.iter_mut().find(|(k, _)| k == key) {
                Some((_, v)) => *v = log_sum_exp([*v, *value].into_iter()),
                None => log_p.push((key.to_string(), *value)),
            }
        }
        Some(SuitabilityState { t: self.t, log_p })
    }

    /// The state without candidate `key`, renormalised over the others, t
    /// kept; `None` when it has no such candidate. The next selection then
    /// treats `key` as a member that joins C_o, as it treats any new one.
    pub fn without(&self, key: &str) -> Option<SuitabilityState> {
        if !self.log_p.iter().any(|(k, _)| k == key) {
            return None;
        }
        let mut log_p: Vec<(String, f64)> = self
            .log_p
            .iter()
            .filter(|(k, _)| k != key)
            .cloned()
            .collect();
        let z = log_sum_exp(log_p.iter().map(|(_, v)| *v));
        if z.is_finite() {
            for (_, v) in &mut log_p {
                *v -= z;
            }
        }
        Some(SuitabilityState { t: self.t, log_p })
    }

    /// ln of [`SuitabilityState::carried_over`].
    pub(super) fn carried_log<'a>(&self, keys: impl ExactSizeIterator<Item = &'a str>) -> Vec<f64> {
        let uniform = -(keys.len() as f64).ln();
        let mut log_p: Vec<f64> = keys.map(|k| self.log_p_of(k).unwrap_or(uniform)).collect();
        let z = log_sum_exp(log_p.iter().copied());
        for p in &mut log_p {
            *p -= z;
        }
        log_p
    }
}

/// One member of C_o as the selection sees it.
#[derive(Debug, Clone, Copy)]
pub struct Candidate<'a> {
    /// Stable key of the candidate class (its IRI), used to carry P_t over.
    pub key: &'a str,
    /// s(o, õ), in (0, 1].
    pub similarity: f64,
    /// Beta posterior of P(S=1 | õ, o).
    pub beta: BetaParams,
    /// False when the caller excludes this model for this selection: its
    /// P_t is carried to P_{t+1} unchanged and it cannot be chosen.
    pub eligible: bool,
}

/// What one selection computed for one candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scored {
    /// The |B|-sample estimate of P(S=1) used in this update (the exact mean
    /// for an excluded candidate, which is not updated).
    pub p_success: f64,
    /// P_t, after carrying the stored state over to the current C_o.
    pub prior: f64,
    /// P_{t+1}.
    pub posterior: f64,
}

/// Result of [`select`].
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Index into the candidates of o*.
    pub chosen: usize,
    /// Per candidate, in the order given.
    pub scored: Vec<Scored>,
    /// The state to store: P_{t+1} and t + 1.
    pub next: SuitabilityState,
}

/// Probabilities this small are treated as this small: a zero similarity or
/// sample would otherwise make ln -inf and poison the renormalisation.
pub(super) const LOG_FLOOR: f64 = -700.0;

pub(super) fn ln_floor(x: f64) -> f64 {
    if x > 0.0 {
        x.ln().max(LOG_FLOOR)
    } else {
        LOG_FLOOR
    }
}

fn log_sum_exp(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let max = values.clone().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + values.map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// The index with the largest value; exact ties are broken uniformly at
/// random (paper: "one of the models is chosen at random"). Reservoir
/// sampling over the tied entries keeps this allocation-free.
pub(super) fn argmax_random_tie<R: Rng + ?Sized>(
    values: impl Iterator<Item = (usize, f64)>,
    rng: &mut R,
) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    let mut tied = 0u32;
    for (i, v) in values {
        if v > best.1 || tied == 0 {
            best = (i, v);
            tied = 1;
        } else if v == best.1 {
            tied += 1;
            if rng.random_range(0..tied) == 0 {
                best.0 = i;
            }
        }
    }
    best.0
}

/// One step of Algorithm 1 for an object without its own model.
///
/// The stored state is first carried over to the current candidates: a
/// candidate already in it keeps its P_t, a new one enters with 1/|C_o|,
/// one no longer in C_o is dropped, and the result is renormalised. Then
/// Eq. 1 is applied to the eligible candidates (renormalised so that their
/// total mass is unchanged, which is η when none is excluded), and the
/// argmax is chosen, exact ties broken uniformly at random.
pub fn select<R: Rng + ?Sized>(
    state: &SuitabilityState,
    candidates: &[Candidate<'_>],
    hyper: &Hyperparameters,
    rng: &mut R,
) -> Result<Selection, SuitabilityError> {
    if !candidates.iter().any(|c| c.eligible) {
        return Err(SuitabilityError::AllExcluded);
    }
    let n = candidates.len();
    let prior = state.carried_log(candidates.iter().map(|c| c.key));

    let mut p_success = Vec::with_capacity(n);
    let mut score = Vec::with_capacity(n);
    for (c, &lp) in candidates.iter().zip(&prior) {
        if c.eligible {
            let ps = c.beta.sample_mean(rng, hyper.samples());
            p_success.push(ps);
            score.push(ln_floor(c.similarity) + ln_floor(ps) + lp);
        } else {
            p_success.push(c.beta.mean());
            score.push(lp);
        }
    }
    let eligible = || {
        candidates
            .iter()
            .zip(0..n)
            .filter(|(c, _)| c.eligible)
            .map(|(_, i)| i)
    };
    let mass = log_sum_exp(eligible().map(|i| prior[i]));
    let z = log_sum_exp(eligible().map(|i| score[i]));
    let mut posterior = prior.clone();
    for i in eligible() {
        posterior[i] = score[i] - z + mass;
    }

    let chosen = argmax_random_tie(eligible().map(|i| (i, posterior[i])), rng);

    let scored = (0..n)
        .map(|i| Scored {
            p_success: p_success[i],
            prior: prior[i].exp(),
            posterior: posterior[i].exp(),
        })
        .collect();
    let next = SuitabilityState {
        t: state.t.saturating_add(1),
        log_p: candidates
            .iter()
            .zip(&posterior)
            .map(|(c, &lp)| (c.key.to_string(), lp))
            .collect(),
    };
    Ok(Selection {
        chosen,
        scored,
        next,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suitability::Counts;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn beta(a: f64, b: f64) -> BetaParams {
        BetaParams::new(a, b).expect("valid")
    }

    fn cand(key: &str, similarity: f64, b: BetaParams) -> Candidate<'_> {
        Candidate {
            key,
            similarity,
            beta: b,
            eligible: true,
        }
    }

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    #[test]
    fn renaming_keys_merges_candidates_that_become_one() {
        let (a, b, c) = (0.5f64, 0.3f64, 0.2f64);
        let state = SuitabilityState {
            t: 7,
            log_p: vec![
                ("old#A".into(), a.ln()),
                ("old#B".into(), b.ln()),
                ("new#C".into(), c.ln()),
            ],
        };
        assert_eq!(state.renamed(|_| None), None);
        let map = |k: &str| match k {
            "old#A" => Some("new#A"),
            "old#B" => Some("new#A"),
            _ => None,
        };
        let renamed = state.renamed(map).expect("keys change");
        assert_eq!(renamed.t, 7);
        assert_eq!(renamed.log_p.len(), 2);
        assert_eq!(renamed.log_p[0].0, "new#A");
        assert!((renamed.log_p[0].1.exp() - (a + b)).abs() < 1e-12);
        assert_eq!(renamed.log_p[1].0, "new#C");
        assert!((renamed.log_p[1].1.exp() - c).abs() < 1e-12);
    }

    #[test]
    fn a_candidate_dropped_rejoins_as_a_new_member() {
        let (a, b, c) = (0.6f64, 0.3f64, 0.1f64);
        let state = SuitabilityState {
            t: 4,
            log_p: vec![
                ("A".into(), a.ln()),
                ("B".into(), b.ln()),
                ("C".into(), c.ln()),
            ],
        };
        assert_eq!(state.without("D"), None);
        let next = state.without("A").expect("A is a candidate");
        assert_eq!(next.t, 4);
        let keys: Vec<&str> = next.log_p.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, ["B", "C"]);
        let sum: f64 = next.log_p.iter().map(|(_, v)| v.exp()).sum();
        assert!((sum - 1.0).abs() < 1e-12, "renormalised: {sum}");
        assert!((next.log_p[0].1.exp() - 0.75).abs() < 1e-12);
        // Carried over to C_o = {A, B, C}, A enters with 1/3 as any new
        // member does, then everything is renormalised.
        let p = next.carried_over(&["A", "B", "C"]);
        let z = 1.0 / 3.0 + 1.0;
        assert!((p[0] - (1.0 / 3.0) / z).abs() < 1e-12, "{p:?}");
        assert!((p[1] - 0.75 / z).abs() < 1e-12, "{p:?}");
        // The last candidate gone leaves an empty state, not NaN.
        let lone = SuitabilityState {
            t: 2,
            log_p: vec![("A".into(), 0.0)],
        };
        assert_eq!(
            lone.without("A"),
            Some(SuitabilityState {
                t: 2,
                log_p: Vec::new()
            })
        );
    }

    #[test]
    fn single_candidate_has_posterior_one() {
        let h = Hyperparameters::default();
        let c = [cand("A", 0.8, beta(2.0, 2.0))];
        let s = select(&SuitabilityState::default(), &c, &h, &mut rng(1)).expect("selects");
        assert_eq!(s.chosen, 0);
        assert!((s.scored[0].posterior - 1.0).abs() < 1e-12);
        assert!((s.scored[0].prior - 1.0).abs() < 1e-12);
        assert_eq!(s.next.t, 1);
    }

    #[test]
    fn one_step_matches_eq_1_by_hand() {
        let h = Hyperparameters::default();
        let c = [
            cand("A", 0.8, beta(9.0, 5.0)),
            cand("B", 0.5, beta(2.0, 6.0)),
        ];
        let s = select(&SuitabilityState::default(), &c, &h, &mut rng(3)).expect("selects");
        let (pa, pb) = (s.scored[0].p_success, s.scored[1].p_success);
        let (wa, wb) = (0.8 * pa * 0.5, 0.5 * pb * 0.5);
        assert!((s.scored[0].posterior - wa / (wa + wb)).abs() < 1e-12);
        assert!((s.scored[1].posterior - wb / (wa + wb)).abs() < 1e-12);
        assert_eq!(s.scored[0].prior, 0.5);
        assert_eq!(s.chosen, 0);
        // The sampled estimate is not the exact mean, but close to it.
        assert_ne!(pa, 9.0 / 14.0);
        assert!((pa - 9.0 / 14.0).abs() < 0.06);
    }

    #[test]
    fn recursion_carries_p_t_and_advances_t() {
        let h = Hyperparameters::default();
        let c = [
            cand("A", 0.8, beta(2.0, 2.0)),
            cand("B", 0.8, beta(2.0, 2.0)),
        ];
        let mut r = rng(5);
        let s1 = select(&SuitabilityState::default(), &c, &h, &mut r).expect("selects");
        let s2 = select(&s1.next, &c, &h, &mut r).expect("selects");
        assert_eq!(s2.next.t, 2);
        for i in 0..2 {
            assert!((s2.scored[i].prior - s1.scored[i].posterior).abs() < 1e-12);
        }
        let total: f64 = s2.scored.iter().map(|x| x.posterior).sum();
        assert!((total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn seeded_selection_is_reproducible() {
        let h = Hyperparameters::default();
        let c = [
            cand("A", 0.8, beta(3.0, 2.0)),
            cand("B", 0.8, beta(2.0, 3.0)),
        ];
        let a = select(&SuitabilityState::default(), &c, &h, &mut rng(42)).expect("selects");
        let b = select(&SuitabilityState::default(), &c, &h, &mut rng(42)).expect("selects");
        assert_eq!(a, b);
    }

    #[test]
    fn exact_ties_are_broken_uniformly_at_random() {
        let mut counts = [0usize; 3];
        let mut r = rng(9);
        for _ in 0..3000 {
            let values = [(0, 0.4), (1, 0.4), (2, 0.2)];
            counts[argmax_random_tie(values.into_iter(), &mut r)] += 1;
        }
        assert_eq!(counts[2], 0);
        // Binomial(3000, 0.5): sd ~ 27; 1390..1610 is beyond 4 sd.
        assert!((1390..=1610).contains(&counts[0]), "{counts:?}");
        let mut r = rng(1);
        assert_eq!(
            argmax_random_tie([(0, 0.1), (1, 0.7), (2, 0.2)].into_iter(), &mut r),
            1
        );
        let three = [(0, 0.5), (1, 0.5), (2, 0.5)];
        let mut seen = [false; 3];
        for _ in 0..200 {
            seen[argmax_random_tie(three.into_iter(), &mut r)] = true;
        }
        assert_eq!(seen, [true; 3]);
    }

    #[test]
    fn long_lifetimes_never_underflow() {
        let h = Hyperparameters::default();
        let strong = Hyperparameters::default().posterior(Counts::new(1000, 0));
        let weak = Hyperparameters::default().posterior(Counts::new(0, 1000));
        let c = [cand("A", 0.9, strong), cand("B", 0.1, weak)];
        let mut state = SuitabilityState::default();
        let mut r = rng(11);
        for _ in 0..3_000 {
            state = select(&state, &c, &h, &mut r).expect("selects").next;
        }
        assert_eq!(state.t, 3_000);
        for (_, lp) in &state.log_p {
            assert!(lp.is_finite(), "{lp}");
        }
        let s = select(&state, &c, &h, &mut r).expect("selects");
        assert_eq!(s.chosen, 0);
        assert!((s.scored[0].posterior - 1.0).abs() < 1e-12);
        assert!(s.scored[1].posterior >= 0.0);
    }

    #[test]
    fn joining_and_leaving_candidates_keep_the_others_history() {
        let h = Hyperparameters::default();
        // Stored: A = 0.75, B = 0.25. C joins, B leaves.
        let state = SuitabilityState {
            t: 4,
            log_p: vec![("A".into(), 0.75f64.ln()), ("B".into(), 0.25f64.ln())],
        };
        let c = [
            cand("A", 0.8, beta(2.0, 2.0)),
            cand("C", 0.8, beta(2.0, 2.0)),
        ];
        let s = select(&state, &c, &h, &mut rng(2)).expect("selects");
        // C enters with 1/|C_o| = 0.5 before renormalising: A 0.75, C 0.5.
        assert!((s.scored[0].prior - 0.6).abs() < 1e-12);
        assert!((s.scored[1].prior - 0.4).abs() < 1e-12);
        assert_eq!(s.next.t, 5);
        let keys: Vec<&str> = s.next.log_p.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, vec!["A", "C"]);
    }

    #[test]
    fn carried_over_is_the_prior_select_starts_from() {
        let h = Hyperparameters::default();
        let state = SuitabilityState {
            t: 4,
            log_p: vec![("A".into(), 0.75f64.ln()), ("B".into(), 0.25f64.ln())],
        };
        let c = [
            cand("A", 0.8, beta(2.0, 2.0)),
            cand("C", 0.8, beta(2.0, 2.0)),
        ];
        let s = select(&state, &c, &h, &mut rng(2)).expect("selects");
        let carried = state.carried_over(&["A", "C"]);
        for (p, sc) in carried.iter().zip(&s.scored) {
            assert!((p - sc.prior).abs() < 1e-12);
        }
        assert!(SuitabilityState::default().carried_over(&[]).is_empty());
    }

    #[test]
    fn excluded_candidates_keep_their_mass_and_are_never_chosen() {
        let h = Hyperparameters::default();
        let mut c = [
            cand("A", 0.9, beta(20.0, 2.0)),
            cand("B", 0.5, beta(2.0, 2.0)),
            cand("C", 0.5, beta(2.0, 2.0)),
        ];
        c[0].eligible = false;
        let s = select(&SuitabilityState::default(), &c, &h, &mut rng(4)).expect("selects");
        assert_ne!(s.chosen, 0);
        assert!((s.scored[0].posterior - 1.0 / 3.0).abs() < 1e-12);
        let rest = s.scored[1].posterior + s.scored[2].posterior;
        assert!((rest - 2.0 / 3.0).abs() < 1e-12);
        for x in &mut c {
            x.eligible = false;
        }
        assert_eq!(
            select(&SuitabilityState::default(), &c, &h, &mut rng(4)),
            Err(SuitabilityError::AllExcluded)
        );
    }

    #[test]
    fn experience_overrides_similarity_over_time() {
        // A is more similar but fails; B less similar but succeeds. After
        // enough evidence the recursion prefers B.
        let h = Hyperparameters::default();
        let a = h.posterior(Counts::new(0, 8));
        let b = h.posterior(Counts::new(8, 0));
        let c = [cand("A", 0.8, a), cand("B", 0.6, b)];
        let mut state = SuitabilityState::default();
        let mut r = rng(8);
        let mut last = 0;
        for _ in 0..5 {
            let s = select(&state, &c, &h, &mut r).expect("selects");
            last = s.chosen;
            state = s.next;
        }
        assert_eq!(last, 1);
    }
}
