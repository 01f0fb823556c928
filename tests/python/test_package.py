"""The suite tests the module it is asked to: <build>/python's, or an installed package's."""
import pathlib

import leverfit
from conftest import BUILD, INSTALLED, ROOT


def test_the_module_under_test_is_the_one_asked_for():
    where = pathlib.Path(leverfit.__file__).resolve()
    if INSTALLED:
        # From the environment's site-packages, never from the source or build tree.
        assert ROOT not in where.parents and BUILD not in where.parents, where
        assert "site-packages" in where.parts or "dist-packages" in where.parts, where
    else:
        assert where.parent == BUILD / "python", where
