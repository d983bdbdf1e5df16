"""The learners' Generator is made at the first draw, with the same sequence as at once."""

from __future__ import annotations

import subprocess
import sys

from robotd.learn import SPQL
from robotd.learn.explore import Uniforms


def test_uniforms_made_late_draw_what_a_generator_made_at_once_draws() -> None:
    import numpy as np

    expected = np.random.default_rng(7).random(2000).tolist()
    uniform = Uniforms(7)
    assert [uniform() for _ in range(2000)] == expected


def test_a_learner_loads_numpy_random_only_when_it_draws() -> None:
    code = ("import sys\n"
            "from robotd.learn import SPQL\n"
            "agent = SPQL(n_actions=4, seed=0)\n"
            "agent.update(0, 1, 0.0, 1, False)\n"
            "print('numpy.random' in sys.modules)\n"
            "agent.act(1)\n"
            "print('numpy.random' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    # robotd.learn needs no numpy until a learner draws (numpy 1.x loads numpy.random with
    # numpy itself, numpy 2 lazily: either way, not before).
    assert out == ["False", "True"]


def test_seeded_learners_act_alike() -> None:
    a, b = SPQL(n_actions=5, seed=3), SPQL(n_actions=5, seed=3)
    assert [a.act(s % 7) for s in range(200)] == [b.act(s % 7) for s in range(200)]
