"""`suitgraph evaluate --from-log` checked from outside, on a log the real
service wrote and exported (issue 20).

The Open Bandit Pipeline (obp 0.5.7, its latest release) does not install
here: it requires Python < 3.11 and torch. Vowpal Wabbit's evaluation mode
scores deterministic policies only, and the targets here are stochastic. So
this is the documented formula check the issue allows: from the exported
JSON lines alone (the logged action, propensity and reward), the estimators
are recomputed with obp's definitions

    InverseProbabilityWeighting:             mean(r · w)
    SelfNormalizedInverseProbabilityWeighting: mean(r · w) / mean(w)
    DoublyRobust:   mean(Σ_a π(a) q̂(a) + w · (r − q̂(A)))

with w = π(A) / pscore, and their 95% normal intervals; and the target's
probabilities π, which suitgraph computes by quadrature, are checked against
a Monte Carlo of the policy itself written here (random.betavariate and the
argmax of ln θ + w · ln s).
"""

import json
import math
import random
import subprocess

from conftest import _binary


def make_log(client, rounds):
    for cls in ("Fruit", "Food"):
        client.register_model("grasp", cls, name=cls)
    client.set_action("grasp", policy="thompson", similarity_weight=0.5)
    rng = random.Random(20)
    for k in range(rounds):
        sel = client.select("grasp", "Orange", seed=k)
        p = 0.8 if sel.model.object_class.name == "Food" else 0.5
        client.report(sel, rng.random() < p)


def monte_carlo(candidates, w, draws, rng):
    """The frequency of each candidate under thompson:w=w."""
    wins = [0] * len(candidates)
    for _ in range(draws):
        best, key = None, -math.inf
        for i, c in enumerate(candidates):
            if c["excluded"]:
                continue
            theta = rng.betavariate(c["alpha"], c["beta"])
            k = math.log(theta) + (w * math.log(c["similarity"]) if w else 0.0) if theta > 0 else -math.inf
            if best is None or k > key:
                best, key = i, k
        wins[best] += 1
    return [x / draws for x in wins]


def normal(terms):
    n = len(terms)
    mean = sum(terms) / n
    sd = math.sqrt(sum((t - mean) ** 2 for t in terms) / (n - 1))
    return mean, mean - 1.959963984540054 * sd / math.sqrt(n), mean + 1.959963984540054 * sd / math.sqrt(n)


def test_off_policy_estimates_match_the_formulas_on_the_exported_log(server, client):
    rounds = 60
    make_log(client, rounds)
    export = client.export_history(format="jsonl")
    lines = [json.loads(x) for x in export.splitlines() if x.strip()]
    assert len(lines) == rounds
    out = subprocess.run(
        [str(_binary()), "evaluate", "--from-log", "--url", server.base_url,
         "--policies", "thompson:w=0,thompson:w=2", "--json", "--rounds", "--quiet"],
        capture_output=True, text=True, timeout=600, check=True,
    )
    report = json.loads(out.stdout)
    assert report["rounds"] == rounds
    rng = random.Random(7)
    for t, (target, w) in enumerate([("thompson:w=0", 0.0), ("thompson:w=2", 2.0)]):
        estimates = report["targets"][t]
        assert estimates["policy"] == target
        details = {d["selection_id"]: d for d in report["details"][t]}
        ipw, weights, dr = [], [], []
        for line in lines:
            d = details[line["selection_id"]]
            cands = line["candidates"]
            chosen = next(i for i, c in enumerate(cands) if c["chosen"])
            assert d["chosen"] == chosen
            assert d["logged_propensity"] == line["propensity"]
            pi = d["target"]
            assert abs(sum(pi) - 1.0) < 1e-6, pi
            # The quadrature against the policy's own frequencies, on a
            # sample of the rounds (4.5 standard errors, 3000 draws).
            if line["selection_id"] % 10 == 0:
                freq = monte_carlo(cands, w, 3000, rng)
                for p, f in zip(pi, freq):
                    assert abs(p - f) <= 4.5 * math.sqrt(max(p * (1 - p), 1e-4) / 3000), (pi, freq)
            q = [c["alpha"] / (c["alpha"] + c["beta"]) for c in cands]
            assert d["model"] == q
            r = 1.0 if line["success"] else 0.0
            iw = pi[chosen] / line["propensity"]
            weights.append(iw)
            ipw.append(r * iw)
            dr.append(sum(p * v for p, v in zip(pi, q)) + iw * (r - q[chosen]))
        for name, terms in (("ipw", ipw), ("dr", dr)):
            mean, low, high = normal(terms)
            got = estimates[name]
            assert abs(got["estimate"] - mean) < 1e-9, (name, got, mean)
            assert abs(got["low"] - low) < 1e-9 and abs(got["high"] - high) < 1e-9, (name, got)
        snipw = sum(ipw) / sum(weights)
        assert abs(estimates["snipw"]["estimate"] - snipw) < 1e-9
        ess = sum(weights) ** 2 / sum(x * x for x in weights)
        assert abs(estimates["effective_sample_size"] - ess) < 1e-6
