"""The prior of the naive Bayes filter through every way in: a new belief, the incremental
updates, ``posterior()`` and ``finalise()`` of an object that never got a label. An asymmetric
prior (0.5 hides an inverted one) makes an inverted or swapped prior formula visible."""

from __future__ import annotations

import pytest

from vision.bayes_filter import BayesFilter


@pytest.mark.parametrize("prior", [0.2, 0.7])
def test_new_belief_starts_at_the_prior(prior: float) -> None:
    f = BayesFilter(prior_weed=prior)
    b = f.new_belief()
    assert b.p_weed == pytest.approx(prior)
    assert b.n_labels == 0 and not b.finalised
    assert f.posterior(0, 0) == pytest.approx(prior)


@pytest.mark.parametrize("prior", [0.2, 0.7])
def test_updates_and_posterior_agree_from_the_prior(prior: float) -> None:
    # prior odds times 8 per weed label, 2/9 per crop label (Table 3)
    f = BayesFilter(prior_weed=prior)
    b = f.new_belief()
    for lab in ("weed", "crop", "weed"):
        f.update(b, lab)
    odds = prior / (1 - prior) * 8.0 * (2 / 9) * 8.0
    assert b.p_weed == pytest.approx(odds / (1 + odds))
    assert f.posterior(2, 1) == pytest.approx(b.p_weed)


def test_an_unlabelled_object_is_decided_by_the_prior() -> None:
    assert BayesFilter(prior_weed=0.7).finalise(BayesFilter(prior_weed=0.7).new_belief()) == "weed"
    f = BayesFilter(prior_weed=0.3)
    assert f.finalise(f.new_belief()) == "crop"
    # at the threshold exactly: weed (p >= threshold)
    g = BayesFilter(prior_weed=0.6, weed_threshold=0.6)
    assert g.finalise(g.new_belief()) == "weed"
