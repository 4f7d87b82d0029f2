"""The README's "Use it on your own system" snippet runs as printed, so the README cannot drift from the API."""

import re

import numpy as np

from pkpaper.plotting import ROOT


def readme_block(section: str) -> str:
    text = (ROOT / "README.md").read_text()
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", body, flags=re.S)
    assert len(blocks) == 1, f"expected one python block in README section {section!r}"
    return blocks[0]


def test_own_system_snippet_trains_pk_sac_on_pendulum(capsys):
    namespace: dict = {}
    exec(compile(readme_block("Use it on your own system"), "README.md", "exec"), namespace)
    log = namespace["log"]
    evals = log[log["kind"] == "eval"]
    assert list(evals["step"]) == [0, 1000, 2000]
    assert np.isfinite(evals["return"]).all()
    # ψ moved away from its initial guess: gradients reached m and l through the DARE
    assert evals["psi_mass"].iloc[-1] != 0.5 and evals["psi_length"].iloc[-1] != 0.6
    assert "psi_mass" in capsys.readouterr().out
