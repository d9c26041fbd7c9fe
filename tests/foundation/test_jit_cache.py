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
