//! Selection policies: the paper's Algorithm 1, or Thompson sampling.
//!
//! Eq. 1 multiplies P_t cumulatively, so the candidate that leads early
//! keeps being chosen and the other's evidence never grows (issue 12). Under
//! Thompson sampling every selection draws one θ from each eligible
//! candidate's Beta posterior and chooses the argmax of θ · s(o, õ)^w, so a
//! candidate is tried about as often as it could plausibly be the best.
//!
//! Thompson leaves P_t untouched: [`thompson`] does not even take the
//! state. Updating P_t "for display" would cost the |B| draws per candidate
//! that Thompson exists to avoid, and the numbers shown would describe a
//! decision nobody made. The outcome counts keep accumulating under either
//! policy, so switching back to `paper` resumes Eq. 1 from the stored P_t
//! with all the evidence gathered meanwhile.

use std::fmt;
use std::str::FromStr;

use rand::Rng;
use rand_distr::Distribution;
use serde::{Deserialize, Serialize};

use super::recursive::argmax_random_tie;
use super::{Candidate, Hyperparameters, Selection, SuitabilityError, SuitabilityState, select};

/// How a selection chooses among the members of C_o.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(try_from = "PolicySpec", into = "PolicySpec")]
pub enum Policy {
    /// Algorithm 1 exactly: argmax of the recursive P_{t+1} (Eq. 1).
    #[default]
    Paper,
    /// Thompson sampling: argmax of θ · s^w, one θ drawn per candidate from
    /// its Beta posterior. Hold it only through [`Policy::thompson`], which
    /// checks the weight.
    Thompson { similarity_weight: f64 },
}

impl Policy {
    /// The largest accepted similarity weight. s ≤ 1, so s^10 already
    /// shrinks a similarity of 0.7 to 0.03: larger weights only mean "trust
    /// the ontology over any evidence", which is the lock-in Thompson is
    /// there to avoid.
    pub const MAX_SIMILARITY_WEIGHT: f64 = 10.0;

    /// The weight `thompson` gets when none is given (README, "Policies",
    /// has the evaluation). A weight is never washed out by evidence: in the
    /// long run Thompson settles on the argmax of p · s^w, not of p. With
    /// w = 1 a worse model wins for good as soon as the similarity ratio
    /// exceeds the success ratio; w = 0.5 needs the square of it, and still
    /// lets a right ontology halve the regret of w = 0.
    pub const DEFAULT_SIMILARITY_WEIGHT: f64 = 0.5;

    /// Thompson sampling with similarity weight `w`, which must be finite
    /// and in [0, [`Policy::MAX_SIMILARITY_WEIGHT`]].
    pub fn thompson(w: f64) -> Result<Policy, SuitabilityError> {
        if (0.0..=Self::MAX_SIMILARITY_WEIGHT).contains(&w) {
            // -0.0 passes the range check; store +0.0 so it prints as 0.
            Ok(Policy::Thompson {
                similarity_weight: w + 0.0,
            })
        } else {
            Err(SuitabilityError::PriorOutOfRange {
                name: "similarity_weight",
                min: 0.0,
                max: Self::MAX_SIMILARITY_WEIGHT,
                value: w,
            })
        }
    }

    /// The policy from its two fields, as the JSON form and the store hold
    /// them: `paper` takes no weight (one given is refused rather than
    /// silently dropped), `thompson` without one gets
    /// [`Policy::DEFAULT_SIMILARITY_WEIGHT`].
    pub fn from_parts(
        kind: PolicyKind,
        similarity_weight: Option<f64>,
    ) -> Result<Policy, SuitabilityError> {
        match (kind, similarity_weight) {
            (PolicyKind::Paper, None) => Ok(Policy::Paper),
            (PolicyKind::Paper, Some(_)) => Err(SuitabilityError::WeightWithoutThompson),
            (PolicyKind::Thompson, w) => {
                Policy::thompson(w.unwrap_or(Self::DEFAULT_SIMILARITY_WEIGHT))
            }
        }
    }

    pub fn kind(&self) -> PolicyKind {
        match self {
            Policy::Paper => PolicyKind::Paper,
            Policy::Thompson { .. } => PolicyKind::Thompson,
        }
    }

    /// The similarity weight of `thompson`; `None` for `paper`.
    pub fn similarity_weight(&self) -> Option<f64> {
        match *self {
            Policy::Paper => None,
            Policy::Thompson { similarity_weight } => Some(similarity_weight),
        }
    }

    /// One selection under this policy. `paper` is [`select`], unchanged;
    /// `thompson` is [`thompson`] and leaves P_t as it was.
    pub fn select<R: Rng + ?Sized>(
        &self,
        state: &SuitabilityState,
        candidates: &[Candidate<'_>],
        hyper: &Hyperparameters,
        rng: &mut R,
    ) -> Result<PolicySelection, SuitabilityError> {
        match *self {
            Policy::Paper => select(state, candidates, hyper, rng).map(PolicySelection::Paper),
            Policy::Thompson { similarity_weight } => {
                thompson(candidates, similarity_weight, rng).map(PolicySelection::Thompson)
            }
        }
    }
}

impl fmt::Display for Policy {
    /// The form [`Policy::from_str`] reads: `paper` or `thompson:w=0.5`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Policy::Paper => f.write_str("paper"),
            Policy::Thompson { similarity_weight } => write!(f, "thompson:w={similarity_weight}"),
        }
    }
}

impl FromStr for Policy {
    type Err = SuitabilityError;

    /// `paper`, `thompson` (default weight) or `thompson:w=W`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let (kind, rest) = s.split_once(':').map_or((s, None), |(k, r)| (k, Some(r)));
        match (kind.parse::<PolicyKind>()?, rest) {
            (PolicyKind::Paper, None) => Ok(Policy::Paper),
            (PolicyKind::Thompson, None) => Policy::thompson(Self::DEFAULT_SIMILARITY_WEIGHT),
            (PolicyKind::Thompson, Some(arg)) => {
                let w = arg
                    .trim()
                    .strip_prefix("w=")
                    .and_then(|v| v.trim().parse::<f64>().ok())
                    .ok_or_else(|| SuitabilityError::UnknownPolicy(s.to_string()))?;
                Policy::thompson(w)
            }
            (PolicyKind::Paper, Some(_)) => Err(SuitabilityError::UnknownPolicy(s.to_string())),
        }
    }
}

/// The policy's name alone, as stored and as the `policy` field spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    Paper,
    Thompson,
}

impl PolicyKind {
    pub fn as_str(self) -> &'static str {
        match self {
            PolicyKind::Paper => "paper",
            PolicyKind::Thompson => "thompson",
        }
    }
}

impl FromStr for PolicyKind {
    type Err = SuitabilityError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(PolicyKind::Paper),
            "thompson" => Ok(PolicyKind::Thompson),
            other => Err(SuitabilityError::UnknownPolicy(other.to_string())),
        }
    }
}

/// The wire form `{"policy": "thompson", "similarity_weight": 0.5}`, so the
/// two sit beside the other hyperparameters. A weight given with `paper` is
/// rejected rather than silently dropped. Other keys are left to the
/// containing document (`#[serde(flatten)]` hands them all to this struct,
/// so denying them here would reject the hyperparameters beside it).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct PolicySpec {
    policy: PolicyKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    similarity_weight: Option<f64>,
}

impl TryFrom<PolicySpec> for Policy {
    type Error = SuitabilityError;

    fn try_from(spec: PolicySpec) -> Result<Self, Self::Error> {
        Policy::from_parts(spec.policy, spec.similarity_weight)
    }
}

impl From<Policy> for PolicySpec {
    fn from(p: Policy) -> Self {
        PolicySpec {
            policy: p.kind(),
            similarity_weight: p.similarity_weight(),
        }
    }
}

/// What Thompson sampling computed for one candidate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThompsonScored {
    /// The θ drawn from the candidate's Beta posterior; `None` for an
    /// excluded candidate, which gets no draw.
    pub theta: Option<f64>,
    /// θ · s^w, the value the argmax compares; `None` when excluded.
    pub score: Option<f64>,
}

/// Result of [`thompson`].
#[derive(Debug, Clone, PartialEq)]
pub struct ThompsonSelection {
    /// Index into the candidates of the chosen one.
    pub chosen: usize,
    /// Per candidate, in the order given.
    pub scored: Vec<ThompsonScored>,
}

/// One Thompson-sampling selection over C_o: a θ from each eligible
/// candidate's Beta posterior, then the argmax of θ · s^w (`w` =
/// `similarity_weight`; 0 ignores the ontology, 1 weighs by similarity as
/// Eq. 1 does). Exact ties are broken uniformly at random with `rng`, as
/// in [`select`]. P_t is neither read nor changed.
///
/// The argmax compares ln θ + w · ln s, so a product θ · s^w that underflows
/// to 0 still ranks by its logarithm; `w` is clamped into the accepted
/// range, so the result is finite for any input.
pub fn thompson<R: Rng + ?Sized>(
    candidates: &[Candidate<'_>],
    similarity_weight: f64,
    rng: &mut R,
) -> Result<ThompsonSelection, SuitabilityError> {
    if !candidates.iter().any(|c| c.eligible) {
        return Err(SuitabilityError::AllExcluded);
    }
    let w = if similarity_weight.is_nan() {
        Policy::DEFAULT_SIMILARITY_WEIGHT
    } else {
        similarity_weight.clamp(0.0, Policy::MAX_SIMILARITY_WEIGHT)
    };
    let mut scored = Vec::with_capacity(candidates.len());
    for c in candidates {
        scored.push(if c.eligible {
            let theta = draw(c, rng);
            // powf(0, 0) is 1: with w = 0 a zero similarity does not matter.
            ThompsonScored {
                theta: Some(theta),
                score: Some(theta * similarity(c).powf(w)),
            }
        } else {
            ThompsonScored {
                theta: None,
                score: None,
            }
        });
    }
    // The keys are recomputed from the draws rather than kept in a second
    // vector: the selection path allocates only what it returns.
    // Exact logarithms, not Eq. 1's floored ones: a floor would lift a zero
    // θ or s above a small but positive rival. ln 0 = -inf ranks last, and
    // candidates that are all -inf tie, as their scores (all 0) do.
    let key = |c: &Candidate<'_>, theta: f64| {
        let weighted = if w == 0.0 {
            0.0
        } else {
            w * similarity(c).ln()
        };
        theta.ln() + weighted
    };
    let chosen = argmax_random_tie(
        candidates
            .iter()
            .zip(&scored)
            .enumerate()
            .filter_map(|(i, (c, x))| x.theta.map(|theta| (i, key(c, theta)))),
        rng,
    );
    Ok(ThompsonSelection { chosen, scored })
}

/// s(o, õ) within [0, 1]; it is in (0, 1] from any taxonomy, and a NaN
/// counts as no similarity.
fn similarity(c: &Candidate<'_>) -> f64 {
    if c.similarity.is_nan() {
        0.0
    } else {
        c.similarity.clamp(0.0, 1.0)
    }
}

/// One θ from the candidate's Beta, within [0, 1].
fn draw<R: Rng + ?Sized>(c: &Candidate<'_>, rng: &mut R) -> f64 {
    match rand_distr::Beta::new(c.beta.alpha(), c.beta.beta()) {
        Ok(dist) => {
            let x: f64 = dist.sample(rng);
            if x.is_nan() {
                c.beta.mean()
            } else {
                x.clamp(0.0, 1.0)
            }
        }
        // Unreachable for validated parameters; the mean is the draw's
        // expectation, the honest fallback.
        Err(_) => c.beta.mean(),
    }
}

/// What one selection computed, under whichever policy made it.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicySelection {
    Paper(Selection),
    Thompson(ThompsonSelection),
}

impl PolicySelection {
    /// Index into the candidates of the chosen one.
    pub fn chosen(&self) -> usize {
        match self {
            PolicySelection::Paper(s) => s.chosen,
            PolicySelection::Thompson(s) => s.chosen,
        }
    }

    /// The P_t to store: P_{t+1} under `paper`, `None` (keep the stored
    /// one) under `thompson`.
    pub fn next_state(&self) -> Option<&SuitabilityState> {
        match self {
            PolicySelection::Paper(s) => Some(&s.next),
            PolicySelection::Thompson(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suitability::BetaParams;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn cand(key: &str, similarity: f64, a: f64, b: f64) -> Candidate<'_> {
        Candidate {
            key,
            similarity,
            beta: BetaParams::new(a, b).expect("valid"),
            eligible: true,
        }
    }

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    #[test]
    fn names_parse_and_print_back() {
        assert_eq!("paper".parse::<Policy>(), Ok(Policy::Paper));
        let t = "thompson".parse::<Policy>().expect("parses");
        assert_eq!(
            t.similarity_weight(),
            Some(Policy::DEFAULT_SIMILARITY_WEIGHT)
        );
        let half = "thompson:w=0.5".parse::<Policy>().expect("parses");
        assert_eq!(
            half,
            Policy::Thompson {
                similarity_weight: 0.5
            }
        );
        assert_eq!(half.to_string(), "thompson:w=0.5");
        assert_eq!(half.to_string().parse::<Policy>(), Ok(half));
        assert_eq!(
            "thompson:w=-0"
                .parse::<Policy>()
                .expect("parses")
                .to_string(),
            "thompson:w=0"
        );
        for bad in [
            "bandit",
            "Paper",
            "paper:w=1",
            "thompson:w=",
            "thompson:x=1",
            "thompson:w=11",
            "thompson:w=-0.1",
            "thompson:w=NaN",
            "thompson:w=inf",
        ] {
            assert!(bad.parse::<Policy>().is_err(), "{bad}");
        }
        let e = "thompson:w=11".parse::<Policy>().expect_err("too large");
        assert!(e.to_string().contains("similarity_weight"), "{e}");
        let e = "bandit".parse::<Policy>().expect_err("unknown");
        assert!(e.to_string().contains("'bandit'"), "{e}");
    }

    #[test]
    fn serde_form_sits_beside_the_hyperparameters_and_is_validated() {
        let p: Policy = serde_json::from_str(r#"{"policy":"paper"}"#).expect("valid");
        assert_eq!(p, Policy::Paper);
        let t: Policy =
            serde_json::from_str(r#"{"policy":"thompson","similarity_weight":0}"#).expect("valid");
        assert_eq!(t.similarity_weight(), Some(0.0));
        let d: Policy = serde_json::from_str(r#"{"policy":"thompson"}"#).expect("valid");
        assert_eq!(
            d.similarity_weight(),
            Some(Policy::DEFAULT_SIMILARITY_WEIGHT)
        );
        assert_eq!(
            serde_json::to_value(Policy::thompson(2.5).expect("valid")).expect("serialises"),
            serde_json::json!({"policy": "thompson", "similarity_weight": 2.5})
        );
        assert_eq!(
            serde_json::to_value(Policy::Paper).expect("serialises"),
            serde_json::json!({"policy": "paper"})
        );
        for bad in [
            r#"{"policy":"thompson","similarity_weight":10.5}"#,
            r#"{"policy":"thompson","similarity_weight":-1}"#,
            r#"{"policy":"paper","similarity_weight":1}"#,
            r#"{"policy":"ucb"}"#,
            r#"{"similarity_weight":1}"#,
        ] {
            assert!(serde_json::from_str::<Policy>(bad).is_err(), "{bad}");
        }
        // Flattened beside other settings, as the action DTO will hold it.
        #[derive(Deserialize)]
        struct Action {
            tau: f64,
            #[serde(flatten)]
            policy: Policy,
        }
        let a: Action =
            serde_json::from_str(r#"{"tau":0.6,"policy":"thompson","similarity_weight":2}"#)
                .expect("valid");
        assert_eq!((a.tau, a.policy.similarity_weight()), (0.6, Some(2.0)));
        let bad = r#"{"tau":0.6,"policy":"thompson","similarity_weight":20}"#;
        let e = serde_json::from_str::<Action>(bad)
            .err()
            .expect("out of range");
        assert!(e.to_string().contains("similarity_weight"), "{e}");
    }

    #[test]
    fn thompson_reports_its_draws_and_chooses_the_largest_score() {
        let c = [cand("A", 0.9, 2.0, 8.0), cand("B", 0.5, 8.0, 2.0)];
        for seed in 0..50 {
            let s = thompson(&c, 1.0, &mut rng(seed)).expect("selects");
            assert_eq!(s.scored.len(), 2);
            let scores: Vec<f64> = s
                .scored
                .iter()
                .map(|x| x.score.expect("eligible"))
                .collect();
            for (x, cand) in s.scored.iter().zip(&c) {
                let theta = x.theta.expect("eligible");
                assert!((0.0..=1.0).contains(&theta));
                assert!((x.score.expect("eligible") - theta * cand.similarity).abs() < 1e-15);
            }
            assert!(scores[s.chosen] >= scores[1 - s.chosen], "{s:?}");
        }
    }

    #[test]
    fn thompson_is_seeded_and_leaves_p_t_alone() {
        let c = [cand("A", 0.8, 3.0, 2.0), cand("B", 0.8, 2.0, 3.0)];
        let a = thompson(&c, 1.0, &mut rng(42)).expect("selects");
        assert_eq!(a, thompson(&c, 1.0, &mut rng(42)).expect("selects"));
        let state = SuitabilityState {
            t: 3,
            log_p: vec![("A".into(), 0.9f64.ln()), ("B".into(), 0.1f64.ln())],
        };
        let h = Hyperparameters::default();
        let p = Policy::thompson(1.0).expect("valid");
        let s = p.select(&state, &c, &h, &mut rng(42)).expect("selects");
        assert_eq!(s, PolicySelection::Thompson(a));
        assert_eq!(s.next_state(), None);
        let paper = Policy::Paper
            .select(&state, &c, &h, &mut rng(42))
            .expect("selects");
        assert_eq!(
            paper,
            PolicySelection::Paper(select(&state, &c, &h, &mut rng(42)).expect("selects"))
        );
        assert_eq!(paper.next_state().map(|n| n.t), Some(4));
    }

    #[test]
    fn thompson_chooses_in_proportion_to_the_chance_of_being_best() {
        // Beta(1, 1) against a point mass near 0.25: the uniform draw wins
        // with probability about 0.75. 4000 trials: sd ~ 27.
        let c = [cand("A", 1.0, 1.0, 1.0), cand("B", 1.0, 25_000.0, 75_000.0)];
        let mut r = rng(3);
        let wins = (0..4000)
            .filter(|_| thompson(&c, 1.0, &mut r).expect("selects").chosen == 0)
            .count();
        assert!((2880..=3120).contains(&wins), "{wins}");
    }

    #[test]
    fn the_weight_sets_how_much_similarity_counts() {
        // Equal, sharp posteriors: with w = 0 the choice is a coin flip,
        // with w = 1 the more similar candidate wins every time.
        let c = [cand("A", 0.9, 5e5, 5e5), cand("B", 0.5, 5e5, 5e5)];
        let mut r = rng(5);
        let (mut zero, mut one) = (0, 0);
        for _ in 0..2000 {
            zero += usize::from(thompson(&c, 0.0, &mut r).expect("selects").chosen == 0);
            one += usize::from(thompson(&c, 1.0, &mut r).expect("selects").chosen == 0);
        }
        assert_eq!(one, 2000);
        // Binomial(2000, 0.5): sd ~ 22; 900..1100 is beyond 4 sd.
        assert!((900..=1100).contains(&zero), "{zero}");
    }

    #[test]
    fn exact_ties_are_broken_uniformly_and_excluded_are_never_chosen() {
        // At the accepted extreme Beta(10^9 + 10^6, 0.01) most draws round to
        // exactly 1.0, so the two eligible candidates tie exactly.
        let big = Hyperparameters::MAX_PRIOR + 1e9;
        let mut c = [
            cand("A", 0.5, big, Hyperparameters::MIN_PRIOR),
            cand("B", 0.5, big, Hyperparameters::MIN_PRIOR),
            cand("C", 1.0, 50.0, 1.0),
        ];
        c[2].eligible = false;
        let mut r = rng(9);
        let (mut ties, mut first) = (0u32, 0u32);
        for _ in 0..2000 {
            let s = thompson(&c, 1.0, &mut r).expect("selects");
            assert_eq!(
                s.scored[2],
                ThompsonScored {
                    theta: None,
                    score: None
                }
            );
            assert_ne!(s.chosen, 2);
            if s.scored[0].theta == s.scored[1].theta {
                ties += 1;
                first += u32::from(s.chosen == 0);
            }
        }
        assert!(ties >= 1000, "only {ties} exact ties");
        // Binomial(ties, 0.5) within 4 sd.
        let (n, k) = (f64::from(ties), f64::from(first));
        assert!(
            (k - n / 2.0).abs() <= 4.0 * (n / 4.0).sqrt(),
            "{first} of {ties}"
        );
        let odd = [cand("A", f64::NAN, 2.0, 2.0), cand("B", 7.0, 2.0, 2.0)];
        for w in [f64::NAN, -1.0, 0.0, 1.0, 1e9] {
            let s = thompson(&odd, w, &mut r).expect("selects");
            assert!(
                s.scored.iter().all(|x| x.score.is_some_and(f64::is_finite)),
                "{s:?}"
            );
        }
        for x in &mut c {
            x.eligible = false;
        }
        assert_eq!(
            thompson(&c, 1.0, &mut r),
            Err(SuitabilityError::AllExcluded)
        );
    }
}
