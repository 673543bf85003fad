"""The CLI runs Arrow on the system allocator unless the user chose one.

pyarrow's default pool (mimalloc in its wheels) kept the pages that Parquet
reads freed, so `rsdata validate` and `rsdata clips` grew with the episode's
length (docs/benchmarks.md, Scale). The pool is picked when pyarrow is
imported, so each case runs in a fresh interpreter. Oracle: pyarrow's own report of
the pool it uses (``default_memory_pool().backend_name``), against the backend names
Arrow documents for ``ARROW_DEFAULT_MEMORY_POOL`` (``system``, ``jemalloc``,
``mimalloc``); the control case shows that without rsdata's CLI pyarrow reports its
own build default, so the expected ``system`` comes from the CLI's setting and not
from this environment.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = """
import rsdata.cli.app as cli
def report():
    import pyarrow as pa
    print(pa.default_memory_pool().backend_name)
cli.app = report
cli.main()
"""


PLAIN = """
import pyarrow as pa
print(pa.default_memory_pool().backend_name)
"""


def backend(env_value: str | None, probe: str = PROBE) -> str:
    env = {k: v for k, v in os.environ.items() if k != "ARROW_DEFAULT_MEMORY_POOL"}
    if env_value is not None:
        env["ARROW_DEFAULT_MEMORY_POOL"] = env_value
    done = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_the_cli_picks_the_system_allocator_by_default() -> None:
    assert backend(None) == "system"


def test_without_the_cli_pyarrow_keeps_its_own_default() -> None:
    import pyarrow as pa

    built = []
    for name, pool in (("mimalloc", pa.mimalloc_memory_pool), ("jemalloc", pa.jemalloc_memory_pool)):
        try:
            pool()
            built.append(name)
        except NotImplementedError:
            pass
    if not built:
        pytest.skip("this pyarrow build has only the system allocator: the control cannot tell it apart")
    assert backend(None, PLAIN) in built  # the Python API leaves a host program's allocator alone


@pytest.mark.parametrize("chosen", ["jemalloc", "mimalloc"])
def test_an_allocator_the_user_chose_is_kept(chosen: str) -> None:
    import pyarrow as pa

    available = {"jemalloc": pa.jemalloc_memory_pool, "mimalloc": pa.mimalloc_memory_pool}[chosen]
    try:
        available()
    except NotImplementedError:
        pytest.skip(f"this pyarrow build has no {chosen}")
    assert backend(chosen) == chosen
