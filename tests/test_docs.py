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


def _readme_section(title: str) -> str:
    text = (REPO / "README.md").read_text()
    return text[text.index(f"## {title}"):].split("\n## ", 1)[0]


def test_the_readme_script_runs_as_written(tmp_path):
    """The custom-script section of README runs as it stands, with no torchrl warning about nested envs."""
    block = _readme_section("The transforms in your own TorchRL script").split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "script.py").write_text(block)
    r = subprocess.run([sys.executable, "-W", "always", "script.py"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "goal (root)\n  #" in r.stdout and "Nested TransformedEnvs" not in r.stderr


def test_the_readme_names_the_run_directory_as_it_is():
    from vacerl_rl.config import TrainConfig
    from vacerl_rl.loop import METRIC_FIELDS, ROUND_FIELDS

    text = " ".join((REPO / "README.md").read_text().split())
    for name, fields in (("metrics.csv", METRIC_FIELDS), ("rounds.csv", ROUND_FIELDS)):
        listed = re.search(rf"`{re.escape(name)}` \(([^)]*)\)", text).group(1)
        assert [f.strip() for f in listed.split(",")] == fields, name
    assert "`checkpoint.pt` once a run is interrupted or `checkpoint.every` is set" in text
    example = re.search(r'summary: \{.*?"seed": (\d+)', text)
    assert example and int(example.group(1)) == TrainConfig().seed  # the example output is the default seed's


def test_every_config_field_is_documented():
    """Every field of every schema ``vacerl-train`` composes has a line under ``Attributes:`` in its
    class's docstring (or a base class's)."""
    import dataclasses
    import inspect

    from vacerl_rl.causal import CausalDiscoveryConfig
    from vacerl_rl.collectors import CollectorConfig
    from vacerl_rl.config import ALGOS, CheckpointConfig, EvalConfig, LoggerConfig, TaskConfig, TrainConfig
    from vacerl_rl.exploration import EXPLORATIONS, ScheduleConfig

    def documented(cls) -> set:
        names = set()
        for c in cls.__mro__:
            doc = inspect.getdoc(c) or ""
            if "Attributes:" in doc:
                section = doc.split("Attributes:", 1)[1]
                names |= set(re.findall(r"^\s*([A-Za-z_][A-Za-z_0-9]*):", section, re.M))
        return names

    schemas = [TrainConfig, TaskConfig, LoggerConfig, EvalConfig, CheckpointConfig, ScheduleConfig,
               CausalDiscoveryConfig, CollectorConfig, *ALGOS.values(), *(m.config_class for m in EXPLORATIONS.values())]
    missing = {cls.__name__: [f.name for f in dataclasses.fields(cls) if f.name not in documented(cls)]
               for cls in schemas}
    assert not any(missing.values()), missing
