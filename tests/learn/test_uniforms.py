"""The learners' random numbers: one seeded Mersenne Twister, and no ``numpy.random``."""

from __future__ import annotations

import random
import subprocess
import sys

from robotd.learn import SPQL, DynaQ
from robotd.learn.explore import Uniforms


def test_uniforms_are_the_seeded_mersenne_twister_sequence() -> None:
    expected = random.Random(7)
    uniform = Uniforms(7)
    assert [uniform() for _ in range(2000)] == [expected.random() for _ in range(2000)]


def test_index_is_uniform_over_its_range_and_stays_inside_it() -> None:
    uniform = Uniforms(1)
    counts = [0] * 5
    for _ in range(20000):
        counts[uniform.index(5)] += 1
    assert all(3600 < count < 4400 for count in counts)  # 4000 each, ~4 sigma either side


def test_unseeded_uniforms_differ() -> None:
    a, b = Uniforms(None), Uniforms(None)
    assert [a() for _ in range(4)] != [b() for _ in range(4)]


def test_learners_never_load_numpy_random() -> None:
    # numpy 2 loads numpy.random lazily, and with it OpenSSL (6.5 MB resident, measured): a
    # learner that explores must not be what loads it (numpy 1.x imports it with numpy).
    code = ("import sys\n"
            "import numpy\n"
            "loaded = 'numpy.random' in sys.modules\n"
            "from robotd.learn import SPQL, DynaQ\n"
            "for agent in (SPQL(n_actions=4, seed=0), DynaQ(n_actions=4, seed=0),\n"
            "              SPQL(n_actions=4, seed=0, exploration='softmax')):\n"
            "    for s in range(50):\n"
            "        agent.update(s, agent.act(s), float(s == 49), s + 1, s == 49)\n"
            "print(loaded, 'numpy.random' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[1] == out[0]


def test_seeded_learners_act_alike() -> None:
    a, b = SPQL(n_actions=5, seed=3), SPQL(n_actions=5, seed=3)
    assert [a.act(s % 7) for s in range(200)] == [b.act(s % 7) for s in range(200)]
    c, d = DynaQ(n_actions=5, seed=3), DynaQ(n_actions=5, seed=4)
    assert [c.act(s % 7) for s in range(200)] != [d.act(s % 7) for s in range(200)]
