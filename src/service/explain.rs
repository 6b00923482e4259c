//! One sentence a person can read for every selection and heuristic
//! answer, built from the numbers the answer carries (relation, LCS,
//! similarity, successes out of trials, mean against τ, P_t).
//!
//! Classes are named by their `rdfs:label`, else their local name: an IRI
//! in a sentence is noise to an operator.

use crate::ontology::{ClassId, Relation, Taxonomy};
use crate::suitability::{Counts, GeneralisationReason, SpecificationReason};

use super::answer::{Assessed, Decision, ScoredCandidate, SiblingCheck};

/// What a class is called in a sentence.
pub fn class_name(t: &Taxonomy, c: ClassId) -> &str {
    t.label(c).unwrap_or_else(|| t.name(c))
}

/// The sentence with its first letter in upper case (labels are often all
/// lower case).
fn sentence(text: String) -> String {
    let mut chars = text.chars();
    match chars.next() {
        Some(first) if first.is_lowercase() => first.to_uppercase().chain(chars).collect(),
        _ => text,
    }
}

fn meets(value: f64, tau: f64) -> &'static str {
    if value >= tau { "≥" } else { "<" }
}

fn trials(c: Counts) -> String {
    format!("{} of {} successes", c.successes, c.successes + c.failures)
}

/// "apple's model: sibling of orange under fruit, Wu-Palmer 0.80, 7 of 10
/// successes": how a model class is related to o and what it did on o.
fn pair(
    t: &Taxonomy,
    o: ClassId,
    model_class: ClassId,
    relation: Relation,
    similarity: f64,
    c: Counts,
) -> String {
    format!(
        "{}'s model: {} of {} under {}, Wu-Palmer {similarity:.2}, {}",
        class_name(t, model_class),
        relation.as_str(),
        class_name(t, o),
        class_name(t, t.lcs(o, model_class)),
        trials(c),
    )
}

/// The sentence of a selection of a model for `o`.
pub fn selection(
    t: &Taxonomy,
    o: ClassId,
    decision: Decision,
    candidates: &[ScoredCandidate],
    reason: Option<SpecificationReason>,
    tau: f64,
) -> String {
    let object = class_name(t, o);
    let text = match decision {
        Decision::OwnModel => format!("{object} has its own model: execute it"),
        Decision::None => {
            if candidates.is_empty() {
                format!(
                    "no class related to {object} has a model for this action and mode: learn a model for {object}"
                )
            } else if candidates.len() == 1 {
                format!("the only candidate for {object} was excluded: learn a model for {object}")
            } else {
                format!(
                    "all {} candidates for {object} were excluded: learn a model for {object}",
                    candidates.len()
                )
            }
        }
        Decision::Generalised => {
            let Some(chosen) = candidates.iter().find(|c| c.chosen) else {
                return format!("A model was chosen for {object}");
            };
            let a = &chosen.assessed;
            let mean = a.beta.mean();
            let eligible = candidates.iter().filter(|c| !c.excluded).count();
            // Under `thompson` the choice was the largest θ · s^w, and P_t
            // did not move: saying "P_t a → a, the highest" would be false.
            let why = match (chosen.theta, chosen.score) {
                (Some(theta), Some(score)) => {
                    format!("Thompson draw θ {theta:.2}, score θ·s^w {score:.2}")
                }
                _ => format!("P_t {:.2} → {:.2}", chosen.prior, chosen.posterior),
            };
            let mut text = format!(
                "{}, mean {mean:.2} {} τ {tau}; {why}, the highest of {eligible} candidate{}: execute it",
                pair(
                    t,
                    o,
                    a.member.class,
                    a.member.relation,
                    a.member.similarity,
                    a.counts
                ),
                meets(mean, tau),
                if eligible == 1 { "" } else { "s" },
            );
            if reason == Some(SpecificationReason::AllUnsuitable) {
                text.push_str(&format!(
                    ", and learn a model for {object}: every candidate's failure mean is ≥ τ {tau}"
                ));
            }
            text
        }
    };
    sentence(text)
}

/// The sentence of the generalisation heuristic for the model of `o`.
pub fn generalisation(
    t: &Taxonomy,
    o: ClassId,
    parents: &[ClassId],
    reason: GeneralisationReason,
    siblings: &[SiblingCheck],
    tau: f64,
) -> String {
    let object = class_name(t, o);
    let parents = match parents {
        [] => "its parent".to_string(),
        ps => ps
            .iter()
            .map(|&p| class_name(t, p))
            .collect::<Vec<_>>()
            .join(" and "),
    };
    // The sibling that decides: the one with the lowest mean.
    let lowest = siblings
        .iter()
        .min_by(|a, b| a.beta.mean().total_cmp(&b.beta.mean()));
    let detail = |s: &SiblingCheck| {
        let mean = s.beta.mean();
        format!(
            "the lowest is {}: {}, mean {mean:.2} {} τ {tau}",
            class_name(t, s.class),
            trials(s.counts),
            meets(mean, tau)
        )
    };
    let n = siblings.len();
    let text = match (reason, lowest) {
        (GeneralisationReason::NoSiblings, _) | (_, None) => format!(
            "{object}'s model cannot be transferred to {parents}: {object} has no siblings, so nothing shows that it carries over"
        ),
        (GeneralisationReason::AllSiblingsMeetTau, Some(s)) => format!(
            "{object}'s model generalises to {parents}: all {n} siblings meet τ {tau}; {}",
            detail(s)
        ),
        (GeneralisationReason::SiblingsBelowTau, Some(s)) => format!(
            "{object}'s model does not generalise to {parents}: {} of {n} siblings are below τ {tau}; {}",
            siblings.iter().filter(|s| !s.meets).count(),
            detail(s)
        ),
    };
    sentence(text)
}

/// The sentence of the specification heuristic for `o`.
pub fn specification(
    t: &Taxonomy,
    o: ClassId,
    own_model: bool,
    reason: Option<SpecificationReason>,
    candidates: &[Assessed],
    tau: f64,
) -> String {
    let object = class_name(t, o);
    // The candidate that decides: the one least likely to fail.
    let best = candidates
        .iter()
        .min_by(|a, b| a.beta.mean_failure().total_cmp(&b.beta.mean_failure()));
    let detail = |a: &Assessed| {
        let pf = a.beta.mean_failure();
        format!(
            "{}, failure mean {pf:.2} {} τ {tau}",
            pair(
                t,
                o,
                a.member.class,
                a.member.relation,
                a.member.similarity,
                a.counts
            ),
            meets(pf, tau)
        )
    };
    let text = match (own_model, reason, best) {
        (true, _, _) => format!("{object} has its own model: no new model is needed"),
        (false, Some(SpecificationReason::EmptyCluster), _) | (false, _, None) => format!(
            "no class related to {object} has a model for this action and mode: learn a model for {object}"
        ),
        (false, Some(SpecificationReason::AllUnsuitable), Some(a)) => format!(
            "every candidate fails on {object} too often; the best is {}: learn a model for {object}",
            detail(a)
        ),
        (false, None, Some(a)) => format!(
            "{}: it may still work, so no new model is needed yet",
            detail(a)
        ),
    };
    sentence(text)
}

/// The sentence of an object's standing in `/v1/suitability`: which model
/// a selection would rely on, or why none yet.
pub fn standing(
    t: &Taxonomy,
    o: ClassId,
    own_model: bool,
    best: Option<ClassId>,
    reason: Option<SpecificationReason>,
    candidates: &[Assessed],
    tau: f64,
) -> String {
    let object = class_name(t, o);
    let described = |a: &Assessed| {
        let mean = a.beta.mean();
        format!(
            "{}, mean {mean:.2} {} τ {tau}",
            pair(
                t,
                o,
                a.member.class,
                a.member.relation,
                a.member.similarity,
                a.counts
            ),
            meets(mean, tau)
        )
    };
    if own_model {
        return sentence(format!("{object} has its own model"));
    }
    if let Some(a) = best.and_then(|b| candidates.iter().find(|a| a.member.class == b)) {
        return sentence(format!("{}: the best candidate that meets τ", described(a)));
    }
    if reason.is_some() {
        return specification(t, o, false, reason, candidates, tau);
    }
    let leading = candidates
        .iter()
        .max_by(|a, b| a.beta.mean().total_cmp(&b.beta.mean()));
    match leading {
        Some(a) => sentence(format!(
            "no candidate meets τ {tau} yet and not every one fails; the best so far is {}",
            described(a)
        )),
        None => specification(
            t,
            o,
            false,
            Some(SpecificationReason::EmptyCluster),
            candidates,
            tau,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ontology::{ClusterMember, Format, Limits, load};
    use crate::suitability::Hyperparameters;

    fn household() -> Taxonomy {
        let bytes = include_bytes!("../../ontologies/household.owl");
        load(bytes, Format::RdfXml, &Limits::default())
            .map(|l| l.taxonomy)
            .unwrap_or_else(|e| panic!("household loads: {e}"))
    }

    fn id(t: &Taxonomy, name: &str) -> ClassId {
        t.lookup(name).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    fn counts(successes: u64, failures: u64) -> Counts {
        Counts {
            successes,
            failures,
        }
    }

    fn scored(t: &Taxonomy, o: ClassId, m: &str, c: Counts, chosen: bool) -> ScoredCandidate {
        let assessed = assessed(t, o, m, c);
        ScoredCandidate {
            p_success: assessed.beta.mean(),
            assessed,
            prior: 0.5,
            posterior: 0.62,
            theta: None,
            score: None,
            chosen,
            excluded: false,
        }
    }

    fn assessed(t: &Taxonomy, o: ClassId, m: &str, c: Counts) -> Assessed {
        let class = id(t, m);
        Assessed {
            member: ClusterMember {
                class,
                relation: t.relation(o, class).unwrap_or(Relation::Sibling),
                similarity: t.similarity(o, class),
            },
            model_id: 1,
            counts: c,
            beta: Hyperparameters::default().posterior(c),
        }
    }

    #[test]
    fn a_generalised_selection_names_relation_lcs_similarity_counts_mean_and_p_t() {
        let t = household();
        let orange = id(&t, "Orange");
        let cands = [
            scored(&t, orange, "Apple", counts(7, 3), true),
            scored(&t, orange, "Fruit", counts(0, 2), false),
        ];
        let s = selection(&t, orange, Decision::Generalised, &cands, None, 0.6);
        let similarity = t.similarity(orange, id(&t, "Apple"));
        assert_eq!(
            s,
            format!(
                "Apple's model: sibling of orange under fruit, Wu-Palmer {similarity:.2}, 7 of 10 successes, mean 0.64 ≥ τ 0.6; P_t 0.50 → 0.62, the highest of 2 candidates: execute it"
            )
        );
        assert!(!s.contains("https://"), "{s}");

        // After failures the chosen model is still executed, and one is learned.
        let cands = [scored(&t, orange, "Apple", counts(0, 1), true)];
        let s = selection(
            &t,
            orange,
            Decision::Generalised,
            &cands,
            Some(SpecificationReason::AllUnsuitable),
            0.6,
        );
        assert!(s.contains("0 of 1 successes, mean 0.40 < τ 0.6"), "{s}");
        assert!(s.contains("the highest of 1 candidate:"), "{s}");
        assert!(
            s.ends_with("learn a model for orange: every candidate's failure mean is ≥ τ 0.6"),
            "{s}"
        );
    }

    #[test]
    fn own_model_and_empty_selections_say_what_to_do() {
        let t = household();
        let apple = id(&t, "Apple");
        assert_eq!(
            selection(&t, apple, Decision::OwnModel, &[], None, 0.6),
            "Apple has its own model: execute it"
        );
        let s = selection(
            &t,
            apple,
            Decision::None,
            &[],
            Some(SpecificationReason::EmptyCluster),
            0.6,
        );
        assert!(
            s.starts_with("No class related to apple has a model"),
            "{s}"
        );
        assert!(s.ends_with("learn a model for apple"), "{s}");
        let mut excluded = scored(&t, apple, "Orange", counts(1, 0), false);
        excluded.excluded = true;
        let s = selection(&t, apple, Decision::None, &[excluded], None, 0.6);
        assert!(
            s.starts_with("The only candidate for apple was excluded"),
            "{s}"
        );
    }

    #[test]
    fn generalisation_names_the_deciding_sibling() {
        let t = household();
        let apple = id(&t, "Apple");
        let fruit = id(&t, "Fruit");
        let hyper = Hyperparameters::default();
        let sib = |name: &str, c: Counts| {
            let beta = hyper.posterior(c);
            SiblingCheck {
                class: id(&t, name),
                counts: c,
                beta,
                meets: beta.mean() >= 0.6,
            }
        };
        let below = [sib("Orange", counts(7, 3)), sib("Banana", counts(1, 2))];
        let s = generalisation(
            &t,
            apple,
            &[fruit],
            GeneralisationReason::SiblingsBelowTau,
            &below,
            0.6,
        );
        assert_eq!(
            s,
            "Apple's model does not generalise to fruit: 1 of 2 siblings are below τ 0.6; the lowest is banana: 1 of 3 successes, mean 0.43 < τ 0.6"
        );
        let all = [sib("Orange", counts(7, 3)), sib("Banana", counts(1, 0))];
        let s = generalisation(
            &t,
            apple,
            &[fruit],
            GeneralisationReason::AllSiblingsMeetTau,
            &all,
            0.6,
        );
        assert!(
            s.starts_with("Apple's model generalises to fruit: all 2 siblings meet τ 0.6"),
            "{s}"
        );
        assert!(
            s.ends_with("banana: 1 of 1 successes, mean 0.60 ≥ τ 0.6"),
            "{s}"
        );
        let s = generalisation(
            &t,
            apple,
            &[fruit],
            GeneralisationReason::NoSiblings,
            &[],
            0.6,
        );
        assert!(s.contains("no siblings"), "{s}");
    }

    #[test]
    fn specification_and_standing_follow_the_verdict() {
        let t = household();
        let orange = id(&t, "Orange");
        let failing = [assessed(&t, orange, "Apple", counts(1, 6))];
        let s = specification(
            &t,
            orange,
            false,
            Some(SpecificationReason::AllUnsuitable),
            &failing,
            0.6,
        );
        assert!(s.starts_with("Every candidate fails on orange too often; the best is apple's model: sibling of orange under fruit"), "{s}");
        assert!(
            s.contains("1 of 7 successes, failure mean 0.73 ≥ τ 0.6"),
            "{s}"
        );
        let open = [assessed(&t, orange, "Apple", counts(1, 1))];
        let s = specification(&t, orange, false, None, &open, 0.6);
        assert!(
            s.contains("failure mean 0.50 < τ 0.6: it may still work"),
            "{s}"
        );
        assert_eq!(
            specification(&t, orange, true, None, &[], 0.6),
            "Orange has its own model: no new model is needed"
        );

        let good = [assessed(&t, orange, "Apple", counts(7, 3))];
        let s = standing(&t, orange, false, Some(id(&t, "Apple")), None, &good, 0.6);
        assert!(
            s.ends_with("mean 0.64 ≥ τ 0.6: the best candidate that meets τ"),
            "{s}"
        );
        let s = standing(&t, orange, false, None, None, &open, 0.6);
        assert!(s.starts_with("No candidate meets τ 0.6 yet"), "{s}");
        let s = standing(&t, orange, false, None, None, &[], 0.6);
        assert!(s.starts_with("No class related to orange"), "{s}");
    }
}
