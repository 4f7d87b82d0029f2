"""The README's and the docs' code blocks run as printed, so the docs cannot drift from the API."""

import re

import numpy as np
import pytest

from pkpaper.paths import DOCS, ROOT

PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def python_blocks(path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def run_blocks(path) -> dict:
    """Every python block of `path`, in order, in one namespace (a later block may use an earlier one's names)."""
    namespace: dict = {}
    for k, block in enumerate(python_blocks(path)):
        exec(compile(block, f"{path.relative_to(ROOT)}: block {k + 1}", "exec"), namespace)
    return namespace


@pytest.fixture(scope="module")
def readme() -> dict:
    return run_blocks(ROOT / "README.md")


def test_quick_start_trains_pk_sac_on_pendulum(readme):
    evals = readme["log"][readme["log"]["kind"] == "eval"]
    assert list(evals["step"]) == [0, 1000, 2000]
    assert np.isfinite(evals["return"]).all()
    # ψ moved away from its initial guess: gradients reached m and l through the DARE
    assert evals["psi_mass"].iloc[-1] != 0.5 and evals["psi_length"].iloc[-1] != 0.6


def test_stable_baselines3_block_trains_pk_sac_with_the_recipe(readme):
    model = readme["model"]
    assert model.num_timesteps == 2000
    assert model.exploration_calibration["fraction"] > 0      # calibrated before training
    psi = model.actor.controller.model.psi()
    assert psi["mass"] != 0.5 and psi["length"] != 0.6
    # the user's controller is a template: the policy trains its own copy (the quick start's SAC trained it too)
    assert readme["controller"].model.psi() != psi


def test_dlqr_block_gives_a_gradient(readme):
    assert readme["A"].grad is not None and np.isfinite(readme["A"].grad.numpy()).all()


@pytest.mark.parametrize("page", [p for p in PAGES if p.name != "README.md" and python_blocks(p)], ids=lambda p: p.name)
def test_docs_blocks_run(page):
    run_blocks(page)


def test_docs_pages_exist_and_are_linked():
    text = (ROOT / "README.md").read_text()
    for name in ("results", "recipe", "environments", "model_knowledge", "performance", "cluster"):
        assert (DOCS / f"{name}.md").exists(), name
        assert f"docs/{name}.md" in text, name
    assert len(text.splitlines()) <= 200
