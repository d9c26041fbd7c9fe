"""``longline.base.jit``: the cache directory is named after the compiled sources; their list is
remembered beside the caches and taken only for the very files it was found in."""

from __future__ import annotations

import longline.base.jit as j


def test_remembered_sources_are_the_parsed_ones_and_follow_an_edit(tmp_path):
    files = j._package_files()
    fresh = j._compiled_sources(files)
    assert j._ROOT / "longline" / "base" / "vec.py" in fresh  # imported by compiled code
    assert j._remembered_sources(str(tmp_path), files) == fresh  # found and written
    assert (tmp_path / "compiled-sources.txt").read_text().count("\n") == len(fresh) + 1
    assert j._remembered_sources(str(tmp_path), files) == fresh  # read back
    assert j._source_hash(str(tmp_path)) == j._source_hash()  # the same name as a fresh parse
    # an edit anywhere (here: a CLI file that imports a module no compiled code imported) is a
    # new digest: the list is found again, never taken from the file
    cli = j._ROOT / "longline" / "cli" / "app.py"
    edited = dict(files)
    edited[cli] = files[cli] + b"\nfrom longline.base import vec  # njit\n"
    again = j._remembered_sources(str(tmp_path), edited)
    assert cli in again and cli not in fresh
    assert j._remembered_sources(str(tmp_path), files) == fresh


def test_a_corrupt_or_unwritable_list_only_costs_the_parse(tmp_path):
    files = j._package_files()
    (tmp_path / "compiled-sources.txt").write_text("not a digest\nno/such/file.py\n")
    assert j._remembered_sources(str(tmp_path), files) == j._compiled_sources(files)
    ro = tmp_path / "ro"
    ro.write_text("")  # a file where the directory should be: nothing can be written there
    assert j._remembered_sources(str(ro), files) == j._compiled_sources(files)


def test_a_copy_of_the_tree_elsewhere_loads_what_this_one_compiled(tmp_path):
    """``ProjectCacheLocator``: two copies of the same tree at different paths share one cache, so a
    fresh clone compiles nothing its twin has compiled (numba's own locator keys on the absolute
    path). numba says what it did with ``NUMBA_DEBUG_CACHE``."""
    import os
    import shutil
    import subprocess
    import sys

    if not j._NUMBA_LOCATORS:
        import pytest

        pytest.skip("this numba has no NUMBA_CACHE_LOCATOR_CLASSES: its own locators are used")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), NUMBA_DEBUG_CACHE="1")
    env.pop("NUMBA_DISABLE_JIT", None)
    code = "from longline.base import vec; print(vec.cross((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)))"
    out = []
    for name in ("a", "b"):
        root = tmp_path / name / "tree"
        for pkg in j._PACKAGES:
            shutil.copytree(j._ROOT / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__"))
        r = subprocess.run([sys.executable, "-c", code], cwd=root, env=dict(env, PYTHONPATH=str(root)),
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0 and "(0.0, 0.0, 1.0)" in r.stdout, r.stderr[-2000:]
        out.append(r.stdout)
    assert "data saved" in out[0]
    assert "data loaded" in out[1] and "data saved" not in out[1], out[1][-2000:]
