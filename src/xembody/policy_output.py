"""What a policy answers: the one type that :meth:`xembody.deploy.policy.Policy.predict`, the
evaluation's reference policies (:mod:`xembody.eval.oracles`, :mod:`xembody.eval.agents`) and
anything else the deploy runtime drives return. It needs numpy only, so a policy that is not a
checkpoint does not load PyTorch, the models or the checkpoint code to say what it predicts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PolicyOutput:
    """One ``predict`` call's answer for B inputs and S samples of a K-step chunk, numpy
    arrays on the CPU.

    Attributes:
        actions: float [B, S, K, 7] normalized unified actions (each in [-1, 1]).
        raw_actions: float [B, S, K, 7] the same in the dataset's unified raw units.
        distance: float [B] predicted steps to the goal.
        embedding: float [B, D] the goal-conditioned embedding.
        waypoints: float [B, S, K, 2] metres in the robot frame (navigation datasets), else
            None.
    """

    actions: np.ndarray
    raw_actions: np.ndarray
    distance: np.ndarray
    embedding: np.ndarray
    waypoints: np.ndarray | None = None
