"""The documentation site: `mkdocs build --strict` (offline) fails on a broken link, a missing
page or an API reference that no longer resolves; the generated pages hold what they promise."""

import os
import re
import subprocess
import sys

import pytest

from evosafe.config import FIELDS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_the_site_builds_strictly_with_the_api_reference_and_every_option(tmp_path):
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)], cwd=ROOT,
                       env={**os.environ, "NO_MKDOCS_2_WARNING": "1"}, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    # every page is reachable from the navigation (MkDocs lists those that are not)
    assert "not included in the" not in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]
    api = (site / "api" / "index.html").read_text()
    for name in ("make_env", "train", "load_policy", "evaluate", "sweep", "tune", "plot", "config.TrainConfig",
                 "config.make_config", "trainer.Trainer", "algos.ppo.PPO", "algos.cpo.cpo_dual",
                 "evolution.step.EvolutionStep", "callbacks.Callback", "evolution.callback.EvolutionCallback"):
        assert f'id="evosafe.{name}"' in api, name
    text = re.sub(r"<[^>]+>", "", api)
    # the docstrings' Sphinx roles read as code, not as ":func:" text; no dataclass field() calls
    assert not re.search(r":(func|class|meth|mod|data|attr|exc|obj):", text), re.findall(r".{40}:func:.{40}", text)
    assert "field(" not in text and "metadata=" not in text
    options = (site / "options" / "index.html").read_text()
    missing = [k for k in FIELDS if f"<code>{k}</code>" not in options]
    assert not missing, f"options page lacks {missing}"
    assert "runs/&lt;algo&gt;/&lt;env&gt;/seed-&lt;seed&gt;" in options  # escaped, so a reader sees <algo>
    for page in ("getting-started", "sm-ppo", "baselines", "studies", "results", "reliability", "benchmarks",
                 "design", "your-own-task", "tasks", "constraints"):
        assert (site / page / "index.html").exists(), page


def test_the_committed_options_page_is_the_generated_one():
    """docs/options.md holds the generated table (so it reads on a code host); regenerate it with
    `python mkdocs_hooks.py` after changing an option."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("mkdocs_hooks", os.path.join(ROOT, "mkdocs_hooks.py"))
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    with open(os.path.join(ROOT, "docs", "options.md"), encoding="utf-8") as fh:
        page = fh.read()
    assert hooks.with_table(page) == page, "docs/options.md is stale: run python mkdocs_hooks.py"
    for name in FIELDS:
        assert f"| `{name}` |" in page, name
    assert "TurtleBot3Nav-v0: `32`" in page  # num_envs' preset beside its default
