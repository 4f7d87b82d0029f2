"""The README's snippets run as printed, so the README cannot drift from the API."""

import re

import numpy as np
import pytest

from pkpaper.paths import ROOT


def readme_block(section: str) -> str:
    text = (ROOT / "README.md").read_text()
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", body, flags=re.S)
    assert len(blocks) == 1, f"expected one python block in README section {section!r}"
    return blocks[0]


def run_block(section: str, namespace: dict) -> dict:
    exec(compile(readme_block(section), f"README.md: {section}", "exec"), namespace)
    return namespace


@pytest.fixture(scope="module")
def own_system() -> dict:
    """The namespace left by the "Use it on your own system" block (its Pendulum-v1 controller)."""
    return run_block("Use it on your own system", {})


def test_own_system_snippet_trains_pk_sac_on_pendulum(own_system):
    log = own_system["log"]
    evals = log[log["kind"] == "eval"]
    assert list(evals["step"]) == [0, 1000, 2000]
    assert np.isfinite(evals["return"]).all()
    # ψ moved away from its initial guess: gradients reached m and l through the DARE
    assert evals["psi_mass"].iloc[-1] != 0.5 and evals["psi_length"].iloc[-1] != 0.6


def test_stable_baselines3_snippet_trains_sb3_sac_with_the_pk_policy(own_system, capsys):
    before = own_system["controller"].model.psi()
    namespace = run_block("Use it with Stable-Baselines3", dict(own_system))
    model = namespace["model"]
    assert model.num_timesteps == 2000
    psi = model.policy.actor.controller.model.psi()
    assert psi["mass"] != before["mass"] and psi["length"] != before["length"]
    # the user's controller is a template: the policy trains its own copy
    assert own_system["controller"].model.psi() == before
    assert "mass" in capsys.readouterr().out
