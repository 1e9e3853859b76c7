"""The stale-cache guard of contact_laws._jit: Numba tracks only the file of a cached function,
so an edited law inlined into the fused step would run its old machine code.  The guard removes
the packages' cache files whenever a kernel module's source changes, and only then."""
import pathlib

from contact_laws._jit import _PACKAGES, _STAMP, _drop_stale_cache


def _tree(root: pathlib.Path) -> list[pathlib.Path]:
    caches = []
    for pkg in _PACKAGES:
        (root / pkg / "__pycache__").mkdir(parents=True)
        (root / pkg / "kernels.py").write_text("from ._jit import njit\n")
        (root / pkg / "cli.py").write_text("print('no kernels here')\n")
        caches.append(root / pkg / "__pycache__")
    return caches


def _cached(caches, name):
    for c in caches:
        (c / f"{name}.nbi").write_bytes(b"i")
        (c / f"{name}.nbc").write_bytes(b"c")


def _left(caches):
    return sorted(p.name for c in caches for p in c.iterdir() if p.suffix in (".nbi", ".nbc"))


def test_cache_dropped_when_a_kernel_module_changes_and_only_then(tmp_path):
    caches = _tree(tmp_path)
    _cached(caches, "old")
    _drop_stale_cache(str(tmp_path))                      # no stamp yet: unknown provenance
    assert _left(caches) == []
    assert (caches[0] / _STAMP).read_text().strip()
    _cached(caches, "fresh")
    _drop_stale_cache(str(tmp_path))                      # nothing changed
    assert len(_left(caches)) == 4
    (tmp_path / "rover_sim" / "cli.py").write_text("print('edited')\n")
    _drop_stale_cache(str(tmp_path))                      # not a kernel module
    assert len(_left(caches)) == 4
    (tmp_path / "contact_laws" / "kernels.py").write_text("from ._jit import njit  # edited\n")
    _drop_stale_cache(str(tmp_path))                      # a law changed: every cache goes
    assert _left(caches) == []
