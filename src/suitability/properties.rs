//! Property tests over the whole accepted range of hyperparameters and
//! counts: every computation finishes (all its loops are bounded, and these
//! tests complete) with finite values.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::quantile::exact_path_converges;
use super::{
    Candidate, Counts, Hyperparameters, Policy, PosteriorForm, SuitabilityState, select, thompson,
};

const MAX_COUNT: u64 = 1_000_000_000;

/// A prior parameter, log-uniform over the accepted range with both ends
/// drawn often: the ends are where the numerics break.
fn prior(min: f64) -> impl Strategy<Value = f64> {
    let (lo, hi) = (min.ln(), Hyperparameters::MAX_PRIOR.ln());
    prop_oneof![
        1 => Just(min),
        1 => Just(Hyperparameters::MAX_PRIOR),
        4 => (lo..=hi).prop_map(f64::exp),
    ]
    .prop_map(move |v: f64| v.clamp(min, Hyperparameters::MAX_PRIOR))
}

fn hyper() -> impl Strategy<Value = Hyperparameters> {
    let samples = prop_oneof![
        Just(1u64),
        Just(u64::from(Hyperparameters::MAX_SAMPLES)),
        1..=u64::from(Hyperparameters::MAX_SAMPLES),
    ];
    hyper_with(samples)
}

/// Hyperparameters with |B| drawn from `samples`.
fn hyper_with(samples: impl Strategy<Value = u64>) -> impl Strategy<Value = Hyperparameters> {
    let paper_min = 1.0 + Hyperparameters::MIN_PRIOR;
    let conjugate = (
        prior(Hyperparameters::MIN_PRIOR),
        prior(Hyperparameters::MIN_PRIOR),
    )
        .prop_map(|(a, b)| (a, b, PosteriorForm::Conjugate));
    let paper =
        (prior(paper_min), prior(paper_min)).prop_map(|(a, b)| (a, b, PosteriorForm::Paper));
    (prop_oneof![conjugate, paper], 0.0..=1.0f64, samples).prop_map(|((a, b, form), tau, s)| {
        Hyperparameters::new(a, b, tau, s, form).expect("the strategy stays in range")
    })
}

fn count() -> impl Strategy<Value = u64> {
    prop_oneof![
        Just(0u64),
        Just(MAX_COUNT),
        0..=20u64,
        (0.0..=(MAX_COUNT as f64).ln()).prop_map(|e: f64| (e.exp() as u64).min(MAX_COUNT)),
    ]
}

fn counts() -> impl Strategy<Value = Counts> {
    (count(), count()).prop_map(|(s, f)| Counts::new(s, f))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn posterior_mean_and_interval_are_finite(h in hyper(), c in counts()) {
        let b = h.posterior(c);
        prop_assert!(b.alpha().is_finite() && b.alpha() > 0.0, "{b:?}");
        prop_assert!(b.beta().is_finite() && b.beta() > 0.0, "{b:?}");
        let (m, f) = (b.mean(), b.mean_failure());
        prop_assert!((0.0..=1.0).contains(&m) && (0.0..=1.0).contains(&f), "{b:?}");
        let [lo, hi] = b.interval(0.9);
        prop_assert!(lo.is_finite() && hi.is_finite(), "{b:?}: {lo} {hi}");
        prop_assert!(0.0 <= lo && lo <= hi && hi <= 1.0, "{b:?}: {lo} {hi}");
        // The exact path, not the approximation, serves every parameter it
        // is meant for.
        prop_assert!(exact_path_converges(b.alpha(), b.beta(), 0.05), "{b:?}");
    }
}

/// |B| for the selection property: mostly small, since a debug build draws
/// a few hundred thousand Beta samples a second, but the maximum too. The
/// draws are independent, so |B| only changes how long the bounded loop
/// runs; [`the_largest_sample_count_finishes_at_the_corners`] runs the
/// maximum at the extreme parameters.
fn some_samples() -> impl Strategy<Value = u64> {
    prop_oneof![
        31 => 1..=1_000u64,
        1 => Just(u64::from(Hyperparameters::MAX_SAMPLES)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn sample_means_and_selection_are_finite(
        h in hyper_with(some_samples()),
        cs in proptest::collection::vec(counts(), 1..=3),
        sims in proptest::collection::vec(0.0..=1.0f64, 3),
        seed in any::<u64>(),
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let keys = ["A", "B", "C"];
        let candidates: Vec<Candidate<'_>> = cs
            .iter()
            .zip(keys)
            .zip(&sims)
            .map(|((c, key), &similarity)| Candidate {
                key,
                similarity,
                beta: h.posterior(*c),
                eligible: true,
            })
            .collect();
        for c in &candidates {
            let x = c.beta.sample_mean(&mut rng, h.samples());
            prop_assert!(x.is_finite() && (0.0..=1.0).contains(&x), "{:?}: {x}", c.beta);
        }
        let mut state = SuitabilityState::default();
        for _ in 0..2 {
            let s = select(&state, &candidates, &h, &mut rng).expect("one is eligible");
            prop_assert!(s.chosen < candidates.len());
            for sc in &s.scored {
                prop_assert!(sc.p_success.is_finite() && sc.prior.is_finite()
                    && sc.posterior.is_finite(), "{sc:?}");
            }
            let total: f64 = s.scored.iter().map(|x| x.posterior).sum();
            prop_assert!((total - 1.0).abs() < 1e-9, "{total}");
            prop_assert!(s.next.log_p.iter().all(|(_, lp)| lp.is_finite()));
            state = s.next;
        }
    }
}

/// A similarity weight over the accepted range, both ends drawn often.
fn weight() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(0.0),
        1 => Just(Policy::MAX_SIMILARITY_WEIGHT),
        4 => 0.0..=Policy::MAX_SIMILARITY_WEIGHT,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn thompson_is_finite_and_chooses_an_eligible_argmax(
        h in hyper_with(Just(1u64)),
        cs in proptest::collection::vec(counts(), 1..=4),
        sims in proptest::collection::vec(prop_oneof![Just(0.0), Just(1.0), 0.0..=1.0f64], 4),
        eligible in proptest::collection::vec(any::<bool>(), 4),
        w in weight(),
        seed in any::<u64>(),
    ) {
        prop_assert!(Policy::thompson(w).is_ok());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let keys = ["A", "B", "C", "D"];
        let mut candidates: Vec<Candidate<'_>> = cs
            .iter()
            .zip(keys)
            .zip(&sims)
            .zip(&eligible)
            .map(|(((c, key), &similarity), &eligible)| Candidate {
                key,
                similarity,
                beta: h.posterior(*c),
                eligible,
            })
            .collect();
        candidates[0].eligible |= !candidates.iter().any(|c| c.eligible);
        let s = thompson(&candidates, w, &mut rng).expect("one is eligible");
        prop_assert!(s.chosen < candidates.len() && candidates[s.chosen].eligible);
        prop_assert_eq!(s.scored.len(), candidates.len());
        for (sc, c) in s.scored.iter().zip(&candidates) {
            prop_assert_eq!(sc.theta.is_some(), c.eligible);
            if let (Some(theta), Some(score)) = (sc.theta, sc.score) {
                prop_assert!((0.0..=1.0).contains(&theta), "{:?}: {theta}", c.beta);
                prop_assert!((0.0..=1.0).contains(&score), "{:?}: {score}", c.beta);
            }
        }
        let best = s.scored.iter().filter_map(|x| x.score).fold(f64::NEG_INFINITY, f64::max);
        let chosen = s.scored[s.chosen].score.unwrap_or(f64::NAN);
        // The argmax compares floored logarithms, so it may pick among
        // scores that underflow alike; above the floor it is the largest.
        prop_assert!(chosen == best || best < 1e-300, "{chosen} < {best}");
    }
}

#[test]
fn the_largest_sample_count_finishes_at_the_corners() {
    let min = Hyperparameters::MIN_PRIOR;
    let max = Hyperparameters::MAX_PRIOR + MAX_COUNT as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (a, b) in [(min, min), (min, max), (max, min), (max, max)] {
        let beta = super::BetaParams::new(a, b).expect("valid");
        let x = beta.sample_mean(&mut rng, Hyperparameters::MAX_SAMPLES);
        assert!(
            x.is_finite() && (0.0..=1.0).contains(&x),
            "Beta({a}, {b}): {x}"
        );
        // 10^5 draws: the mean is well within 0.01 of the exact one.
        assert!((x - beta.mean()).abs() < 0.01, "Beta({a}, {b}): {x}");
    }
}
