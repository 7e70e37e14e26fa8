"""Atomic saves under SIGKILL: the map path holds nothing or one complete saved version.

A child process saves a 2000 x 2000 map to one path again and again (compressed and not),
each version recognisable by its ``n_scans``; it is killed with SIGKILL at random moments.
After every kill the file at the path must load and equal the version it claims. A kill may
leave a temporary file ``.NAME.RANDOM*.tmp`` beside it (nothing runs after SIGKILL); the
loader never looks at it, it never takes the target's name, and no later writer removes it
(no writer can tell a dead writer's temporary file from a live one's in another PID
namespace: each cleans only its own).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from imac import IMacMap

SIZE = 2000

CHILD = f"""
import sys
import numpy as np
from imac.config import MapConfig
from imac.geometry import GridWindow
from imac.mapfile import save_map
from imac.state import CellState

path, first = sys.argv[1], int(sys.argv[2])
w = GridWindow(-7, 3, {SIZE}, {SIZE}, 0.05)
st = CellState.empty(w, "float32")
rng = np.random.default_rng(0)
base = (1.0 + rng.random(({SIZE}, {SIZE}))).astype(np.float32)
st.observations[:] = 3
st.last_state[:] = 1
v = first
while True:
    st.alpha_entry[:] = base + np.float32(v % 1000)
    st.beta_exit[:] = np.float32(1 + v % 7)
    save_map(path, st, MapConfig(), v, compress=bool(v % 2))
    if v == first:
        print("ready", flush=True)  # one complete save of this writer first, then kills
    v += 1
"""


_BASE: list[np.ndarray] = []


def expected_alpha(v: int) -> np.ndarray:
    if not _BASE:
        rng = np.random.default_rng(0)
        _BASE.append((1.0 + rng.random((SIZE, SIZE))).astype(np.float32))
    return _BASE[0] + np.float32(v % 1000)


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_sigkill_never_leaves_a_partial_map(tmp_path: Path) -> None:
    target = tmp_path / "map.npz"
    rnd = random.Random(12345)
    seen: set[int] = set()
    t_end = time.monotonic() + 60.0  # a bound for a loaded machine; idle, 10 kills take ~20 s
    kills = 0
    env = dict(os.environ, PYTHONHASHSEED="0")
    while kills < 10 and time.monotonic() < t_end:
        first = kills * 1000 + 3  # n_scans >= the 3 observations per cell (a valid map)
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(target), str(first)],
                                 stdout=subprocess.PIPE, env=env)
        try:
            assert child.stdout is not None
            assert child.stdout.readline().strip() == b"ready"
            time.sleep(rnd.uniform(0.0, 0.3) + (0.3 if kills % 3 == 2 else 0.0))
        finally:
            child.send_signal(signal.SIGKILL)
            child.wait(timeout=10)
        kills += 1
        assert target.is_file() or (not target.exists() and not seen), "map vanished"
        if target.exists():
            m = IMacMap.load(target)  # a complete, valid map ...
            v = m.n_scans
            # ... and exactly the version it claims
            assert m.shape == (SIZE, SIZE) and m.origin_cell == (-7, 3)
            np.testing.assert_array_equal(m.state.alpha_entry, expected_alpha(v))
            assert np.all(m.state.beta_exit == np.float32(1 + v % 7))
            seen.add(v)
        # temp files keep their own names; the target is never one of them
        for p in tmp_path.iterdir():
            assert p == target or (p.name.startswith(".map.npz.") and p.suffix == ".tmp"), p
    assert kills >= 4  # 10 when idle; a loaded machine starts writers slowly
    assert seen, "no save completed before the kills; the test proved nothing"
    leftovers = [p for p in tmp_path.iterdir() if p != target]
    # at most one temporary file per killed writer, and a new write leaves them alone
    assert len(leftovers) <= kills, leftovers
    print(f"{kills} kills, {len(seen)} distinct versions seen, {len(leftovers)} temp file(s)")
    IMacMap.load(target).save(target)
    assert sorted(p for p in tmp_path.iterdir() if p != target) == sorted(leftovers)
