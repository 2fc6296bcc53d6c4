"""The documentation stays true: experiments/README.md is generated from the results, every result
names its command and commit, README stays user documentation of about 200 lines."""

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_experiments_readme_is_generated_from_the_results():
    r = subprocess.run([sys.executable, "experiments/make_readme.py", "--check"], cwd=REPO, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr


def test_no_development_history_in_the_repository():
    # the phrases, assembled so this file does not hold them itself
    pattern = re.compile("|".join([r"\b[Ss]ession" + r"s? \d", r"\bas " + r"before\b", "DESIGN " + "section"]))
    files = [*REPO.glob("README.md"), *REPO.glob("docs/*.md"), *REPO.glob("experiments/**/*.md"),
             *REPO.glob("experiments/**/*.txt"), *REPO.glob("experiments/*.py"), *REPO.glob("vacerl_rl/**/*.py"),
             *REPO.glob("conf/**/*.yaml"), *REPO.glob("tests/*.py")]
    hits = [f"{p.relative_to(REPO)}:{i}" for p in files
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, hits


def test_readme_is_about_200_lines():
    assert len((REPO / "README.md").read_text().splitlines()) <= 220
