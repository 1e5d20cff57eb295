"""The plan cache under writers that die or race: a writer SIGKILLed at spread moments of its
loop leaves valid JSON holding every entry written before (never a half-written file), and two
processes filling the same cache lose none of each other's entries."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

from test_plan_cache import STATIC, STATIC_KEY
from uavrl.experiments import plan_cache

PREFIX = STATIC_KEY.rsplit("/", 1)[0]
WRITER = """
import json, sys
from uavrl.experiments.plan_cache import save_cache
path, tag, n, entry = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), json.loads(sys.argv[4])
for i in range(n):
    save_cache(path, {{f"{prefix}/{{tag * 100000 + i}}": entry}})
print("done", flush=True)
""".replace("{prefix}", PREFIX)


def _writer(path, tag: int, n: int) -> subprocess.Popen:
    argv = [sys.executable, "-c", WRITER.replace("{{", "{").replace("}}", "}"), str(path), str(tag), str(n)]
    return subprocess.Popen(
        [*argv, json.dumps(STATIC)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_two_writers_lose_nothing(tmp_path):
    path = tmp_path / "references.json"
    procs = [_writer(path, t, 30) for t in (1, 2)]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0 and "done" in out, err
    assert set(plan_cache.read_cache(path)) == {
        f"{PREFIX}/{t * 100000 + i}" for t in (1, 2) for i in range(30)
    }


def test_a_writer_killed_at_any_moment_keeps_what_was_there(tmp_path):
    path = tmp_path / "references.json"
    plan_cache.save_cache(path, {STATIC_KEY: STATIC})
    for k, delay in enumerate((0.3, 0.6, 0.9, 1.3)):
        p = _writer(path, 10 + k, 10_000)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        data = json.loads(path.read_text())  # never truncated
        assert data[STATIC_KEY] == STATIC
        assert plan_cache.read_cache(path) == data  # every entry it holds is sound
