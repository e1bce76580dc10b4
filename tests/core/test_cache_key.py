"""The numba cache folder is keyed on every source file, so edits never run stale code."""

import os

import rtctl


def _tree(tmp_path):
    for pkg in ("rtctl", "hal", "firmware_sim"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "m.py").write_text("x = 1\n")
    return tmp_path


def test_key_changes_with_any_source_file(tmp_path):
    root = _tree(tmp_path)
    k0 = rtctl.source_key(root)
    assert rtctl.source_key(root) == k0  # stable
    f = root / "hal" / "m.py"  # a callee's file, not the cached caller's
    f.write_text("x = 2\n")
    os.utime(f, ns=(1, 1))
    k1 = rtctl.source_key(root)
    assert k1 != k0
    (root / "firmware_sim" / "new.py").write_text("")
    assert rtctl.source_key(root) != k1


def test_numba_uses_the_keyed_folder():
    import numba

    assert os.environ["NUMBA_CACHE_DIR"].endswith(f"rtctl-{rtctl.source_key()}")
    assert numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
