"""Configuration: --set parsing, TOML files, validation, unknown names."""

import pytest

from sim.config import SolverConfig, resolve
from sim.errors import UserError


def test_sets_and_toml(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("d = 0.02\ncourant = 0.1\n")
    cfg = resolve(SolverConfig, f, ["courant=0.3", "collision=false", "ppe_maxiter=50"])
    assert cfg.d == 0.02 and cfg.courant == 0.3 and cfg.collision is False and cfg.ppe_maxiter == 50


@pytest.mark.parametrize("item, msg", [
    ("foo=1", "Unknown parameter 'foo'"),
    ("d=-0.01", "must be > 0"),
    ("d=abc", "must be a number"),
    ("ppe_maxiter=1.5", "whole number"),
    ("ppe_source=magic", "must be one of"),
    ("courant=2", "must be <= 1"),
    ("d", "NAME=VALUE"),
    ("t_end=nan", "finite"),
])
def test_bad_values_are_one_sentence(item, msg):
    with pytest.raises(UserError, match=msg) as exc:
        resolve(SolverConfig, None, [item])
    assert "\n" not in str(exc.value)


def test_bad_toml(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("d = = 1\n")
    with pytest.raises(UserError, match="not valid TOML"):
        resolve(SolverConfig, f, [])
    with pytest.raises(UserError, match="does not exist"):
        resolve(SolverConfig, tmp_path / "missing.toml", [])
