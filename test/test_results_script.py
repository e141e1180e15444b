"""tools/results.py: each generator's file names its date, commit, machine and commands, a failed
command is written as a failure (and the run's status says so), unknown names are refused."""
import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results():
    spec = importlib.util.spec_from_file_location("results_script", REPO / "tools" / "results.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module                  # dataclasses look their module up while the class is made
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def test_a_generated_file_states_date_commit_machine_and_the_commands(results, tmp_path):
    gen = results.Generator("demo", "A demo figure", "results",
                            [[sys.executable, "-c", "import sys; print('figure', sys.argv[1])", "{tmp}/x"]],
                            note="What the figure is.")
    assert results.run(gen, tmp_path)
    text = (tmp_path / "demo.md").read_text()
    assert text.startswith("# A demo figure\n")
    assert "- date: " in text and " UTC (" in text
    import subprocess

    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parent).stdout.strip()
    assert f"- commit: {head}" in text
    assert "- machine: " in text and "CPUs" in text and "- load average (1/5/15 min) before: " in text
    assert "What the figure is." in text
    assert "figure TMP/x" in text                      # the scratch directory is not kept in the file
    assert "```sh\npython -c " in text


def test_a_failed_command_is_written_as_a_failure_with_its_stderr(results, tmp_path):
    gen = results.Generator("broken", "Broken", "results",
                            [[sys.executable, "-c", "import sys; sys.exit('no figure: bad input')"]])
    assert not results.run(gen, tmp_path)
    text = (tmp_path / "broken.md").read_text()
    assert "exited with status 1" in text and "no figure: bad input" in text


def test_unknown_generator_names_are_refused_with_status_2(results, tmp_path, capsys):
    assert results.main(["--only", "no_such_figure", "--out", str(tmp_path)]) == 2
    assert "unknown generator no_such_figure" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_every_generator_has_a_unique_name_and_a_make_target(results):
    names = [g.name for g in results.GENERATORS]
    assert len(names) == len(set(names))
    makefile = (REPO / "Makefile").read_text()
    for group in {g.group for g in results.GENERATORS}:
        assert f"python tools/results.py --group {group}" in makefile, group


def test_the_index_links_only_files_that_exist(results, tmp_path):
    (tmp_path / "modes_linear.md").write_text("# x\n")
    (tmp_path / "other_figures.md").write_text("# Figures from another script\n")
    results.write_index(tmp_path)
    index = (tmp_path / "README.md").read_text()
    assert "[modes_linear.md](modes_linear.md)" in index
    assert "sim_excite.md (not generated here)" in index
    assert "| [other_figures.md](other_figures.md) | Figures from another script |" in index
