"""numba's cache is keyed by the whole source (ssap_env.jit): a change in any file compiles everything again."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba.core.config

import ssap_env.jit as jit


def test_digest_follows_every_source_file(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("X = 1\n")
    (pkg / "sub" / "b.py").write_text("Y = 2\n")
    (pkg / "data.json").write_text("{}")
    first = jit.source_digest([pkg])
    (pkg / "data.json").write_text('{"a": 1}')  # not source: the same digest
    assert jit.source_digest([pkg]) == first
    (pkg / "sub" / "b.py").write_text("Y = 3\n")  # a constant another file's kernel may have frozen
    changed = jit.source_digest([pkg])
    assert changed != first
    (pkg / "sub" / "b.py").rename(pkg / "sub" / "c.py")
    assert jit.source_digest([pkg]) not in (first, changed)


def test_numba_caches_under_the_digest_of_this_source():
    assert numba.core.config.CACHE_DIR == jit.CACHE_DIR
    assert Path(jit.CACHE_DIR).name == f"ssap-{jit.source_digest()}"


def test_under_numba_cache_dir_and_only_the_recent_digests_kept(tmp_path):
    for k in range(6):
        old = tmp_path / f"ssap-old{k}"
        old.mkdir()
        os.utime(old, (1e9 + k, 1e9 + k))
    (tmp_path / "other").mkdir()  # not ours: left alone
    code = "import ssap_env.jit as j, numba.core.config as c; print(c.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}).stdout.strip()
    assert Path(out) == tmp_path / f"ssap-{jit.source_digest()}"
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["other", Path(out).name, "ssap-old5", "ssap-old4", "ssap-old3"])
