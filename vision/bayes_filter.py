"""Biased naive Bayes filter over the labels an object accumulates in the detection camera.

Paper section 4.4 (Eq. 7, Table 3). Every time the (delayed) classifier labels an object in a
frame of camera 1, the object's belief is updated with the likelihood of that label under each
class. The update is done in log-odds of "weed", so it is a sum and never underflows:

    log_odds = log(P(weed) / P(crop)) + sum_k log(P(l_k | weed) / P(l_k | crop))

With Table 3 (the default, :data:`TABLE3`) a weed label multiplies the odds of weed by
0.8 / 0.1 = 8, a crop label by 0.2 / 0.9 = 2/9. The belief is finalised when the object has left
the detection camera and every label computed on a frame that saw it has been delivered; only
then does the tracker decide weed (treat) or crop (forget).

>>> f = BayesFilter()
>>> b = f.new_belief()
>>> f.update(b, "weed"); f.update(b, "crop")
>>> round(b.p_weed, 4)  # 8 * 2/9 = 16/9 -> 16/25
0.64
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

logger = logging.getLogger(__name__)

WEED = "weed"
CROP = "crop"
LABELS = (WEED, CROP)


@dataclass(frozen=True)
class LabelLikelihood:
    """The probability model P(label | class) of the classifier (paper Table 3).

    Parameters
    ----------
    p_weed_label_given_weed : float
        P(label = weed | C = weed), in (0, 1). Defaults to 0.8 (Table 3).
    p_weed_label_given_crop : float
        P(label = weed | C = crop), in (0, 1). Defaults to 0.1 (Table 3).

    The crop-label probabilities are the complements (0.2 and 0.9 in Table 3).
    """

    p_weed_label_given_weed: float = 0.8
    p_weed_label_given_crop: float = 0.1

    def __post_init__(self) -> None:
        for name in ("p_weed_label_given_weed", "p_weed_label_given_crop"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} = {value!r}: expected a probability strictly in (0, 1)")

    def p(self, label: str, cls: str) -> float:
        """P(label | cls) for label, cls in {"weed", "crop"}."""
        _check_label(label, "label")
        _check_label(cls, "cls")
        p_weed = self.p_weed_label_given_weed if cls == WEED else self.p_weed_label_given_crop
        return p_weed if label == WEED else 1.0 - p_weed

    def log_likelihood_ratio(self, label: str) -> float:
        """log(P(label | weed) / P(label | crop)): the log-odds step of one label."""
        return math.log(self.p(label, WEED) / self.p(label, CROP))


TABLE3 = LabelLikelihood(0.8, 0.1)
"""The biased model of the paper: weed labels are strong evidence, crop labels fairly strong."""


def _check_label(label: str, what: str) -> None:
    if label not in LABELS:
        raise ValueError(f"{what} = {label!r}: expected one of {LABELS}")


@dataclass
class ClassBelief:
    """The accumulated belief of one object. Created by :meth:`BayesFilter.new_belief`."""

    log_odds_weed: float
    n_weed_labels: int = 0
    n_crop_labels: int = 0
    finalised: bool = False
    decision: str | None = None
    frame_ids: set[int] = field(default_factory=set)

    @property
    def p_weed(self) -> float:
        """Posterior probability of weed given the labels so far."""
        lo = self.log_odds_weed
        if lo >= 0:
            return 1.0 / (1.0 + math.exp(-lo))
        e = math.exp(lo)
        return e / (1.0 + e)

    @property
    def n_labels(self) -> int:
        return self.n_weed_labels + self.n_crop_labels


class BayesFilter:
    """Incremental naive Bayes classification of tracked objects (paper section 4.4).

    Parameters
    ----------
    likelihood : LabelLikelihood
        P(label | class). Defaults to :data:`TABLE3`.
    prior_weed : float
        Prior P(C = weed) of a new object, in (0, 1). Defaults to 0.5.
    weed_threshold : float
        An object is finalised as weed when its posterior P(weed) is at least this, in (0, 1).
        Defaults to 0.5. Raise it to protect crops further.
    """

    def __init__(
        self,
        likelihood: LabelLikelihood = TABLE3,
        prior_weed: float = 0.5,
        weed_threshold: float = 0.5,
    ) -> None:
        if not isinstance(likelihood, LabelLikelihood):
            raise ValueError(f"likelihood = {likelihood!r}: expected a LabelLikelihood")
        if not 0.0 < prior_weed < 1.0:
            raise ValueError(f"prior_weed = {prior_weed!r}: expected a probability in (0, 1)")
        if not 0.0 < weed_threshold < 1.0:
            raise ValueError(f"weed_threshold = {weed_threshold!r}: expected a value in (0, 1)")
        self.likelihood = likelihood
        self.prior_weed = prior_weed
        self.weed_threshold = weed_threshold
        self._step = {lab: likelihood.log_likelihood_ratio(lab) for lab in LABELS}

    def new_belief(self) -> ClassBelief:
        """A belief at the prior, with no label yet."""
        return ClassBelief(log_odds_weed=math.log(self.prior_weed / (1.0 - self.prior_weed)))

    def update(self, belief: ClassBelief, label: str, frame_id: int | None = None) -> None:
        """Add one label. A second label from the same ``frame_id`` is ignored (a duplicate
        detection merged into the object must not count twice). Labels after finalisation are
        ignored and logged."""
        _check_label(label, "label")
        if belief.finalised:
            logger.debug("label %s after finalisation ignored", label)
            return
        if frame_id is not None:
            if frame_id in belief.frame_ids:
                return
            belief.frame_ids.add(frame_id)
        belief.log_odds_weed += self._step[label]
        if label == WEED:
            belief.n_weed_labels += 1
        else:
            belief.n_crop_labels += 1

    def posterior(self, n_weed_labels: int, n_crop_labels: int) -> float:
        """P(weed | labels) for a label count (the order does not matter in naive Bayes). Starts
        from :meth:`new_belief`, the one place the prior's log-odds is computed."""
        lo = (
            self.new_belief().log_odds_weed
            + n_weed_labels * self._step[WEED]
            + n_crop_labels * self._step[CROP]
        )
        return ClassBelief(lo).p_weed

    def finalise(self, belief: ClassBelief) -> str:
        """Decide ``"weed"`` or ``"crop"`` once; later calls return the same decision. An object
        that never got a label stays at the prior and is decided by the threshold like any other."""
        if not belief.finalised:
            belief.finalised = True
            belief.decision = WEED if belief.p_weed >= self.weed_threshold else CROP
        assert belief.decision is not None
        return belief.decision
