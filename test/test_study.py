"""The critique study (`experiment compare` and `sweep`, lfd_experiment.methods, pool and
comparison), run as a user runs it on short versions of the protocol: the same figures serially,
in the process pool and on a Dask cluster; a method's overrides in the run's parameters; a
failing configuration keeps the others; bad input is refused before any run starts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import CONFIG, REPO
from lfd_experiment.headless import HeadlessGraph
from lfd_learner.parameter_file import node_parameters

from lfd_experiment import cli

CONDITIONS = "4"
SEEDS = ["1", "2"]


def compare(runs: Path, name: str, *arguments: str) -> tuple[int, dict]:
    code = cli.main(["compare", "--seeds", *SEEDS, "--conditions", CONDITIONS, "--runs", str(runs),
                     "--name", name, "--parameters", str(CONFIG / "lfd.yaml"),
                     "--initial-conditions", str(CONFIG / "initial_conditions.csv"), *arguments])
    document = json.loads((runs / name / "compare.json").read_text()) if (runs / name).exists() else {}
    return code, document


def figures(document: dict) -> str:
    """What must be the same bit for bit, as text (a NaN equals itself there)."""
    return json.dumps({"configurations": document["configurations"], "oracle": document["oracle"]})


def files(config: Path, tmp_path: Path, methods: dict, teachers: dict | None = None) -> list[str]:
    (tmp_path / "methods.yaml").write_text(yaml.safe_dump(methods))
    (tmp_path / "teachers.yaml").write_text(yaml.safe_dump(teachers or yaml.safe_load(
        (config / "teachers.yaml").read_text())))
    return ["--methods-file", str(tmp_path / "methods.yaml"),
            "--teachers-file", str(tmp_path / "teachers.yaml")]


@pytest.fixture(scope="module")
def pooled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    runs = tmp_path_factory.mktemp("pooled")
    code, document = compare(runs, "pool", "--methods", "paper", "--jobs", "2")
    assert code == 0
    return runs / "pool", document


def test_the_pool_gives_the_serial_figures_bit_for_bit(pooled: tuple[Path, dict], tmp_path: Path) -> None:
    pool, document = pooled
    code, serial = compare(tmp_path, "serial", "--methods", "paper", "--jobs", "1")
    assert code == 0
    assert figures(serial) == figures(document)
    assert set(document["configurations"]) == {"paper/default", "paper/pursuit"}
    for key in document["configurations"]:
        for seed in SEEDS:
            run = Path(key) / f"seed-{seed}"
            memory = (pool / run / "memory.npz").read_bytes()
            assert memory == (tmp_path / "serial" / run / "memory.npz").read_bytes()
    assert (document["where"], serial["where"]) == ("2 processes", "1 process")


def test_the_comparison_holds_every_figure_keyed_for_scripts(pooled: tuple[Path, dict]) -> None:
    pool, document = pooled
    paper = document["configurations"]["paper/default"]
    runs = {seed: json.loads((pool / "paper/default" / f"seed-{seed}" / "report.json").read_text())
            for seed in SEEDS}
    finals = [runs[seed]["results"]["sets"]["test"]["success"]["final"] for seed in SEEDS]
    figure = paper["figures"]["success.test.final"]
    assert figure["values"] == dict(zip(SEEDS, finals, strict=True))
    assert figure["mean"] == pytest.approx(sum(finals) / 2) and figure["n"] == 2
    for key in ("success.critiq.initial", "improvement.test.over_teacher", "length.test.final",
                "length_reduction.critiq.over_self", "critiqued_rounds", "mean_repeats", "memory_size"):
        assert key in paper["figures"]
    assert paper["figures"]["memory_size"]["values"]["1"] == runs["1"]["run"]["memory_size"] > 0
    difference = paper["differences"]["success.test.final - success.test.initial"]
    assert set(difference) == {"mean", "sd", "n", "low", "high", "within_noise"}
    headroom = paper["differences"]["oracle.success.test - success.test.teacher"]
    oracle = document["oracle"]["figures"]["success.test"]["values"]
    teacher = paper["figures"]["success.test.teacher"]["values"]
    assert headroom["mean"] == pytest.approx(sum(oracle[s] - teacher[s] for s in SEEDS) / 2)
    assert (pool / "oracle" / "seed-1" / "oracle.json").is_file()
    for name in ("compare.md", "learning_curves.png", "success.png"):
        assert (pool / name).is_file()
    assert "within noise" in (pool / "compare.md").read_text() or "[" in (pool / "compare.md").read_text()


def test_a_methods_overrides_reach_the_learner_critic_and_teacher(tmp_path: Path) -> None:
    methods = {"tuned": {"about": "a test method", "overrides": {
        "learner": {"kappa": 0.2}, "critic": {"max_episodes": 400}, "auto_critic": {"max_repeats": 2},
        "teacher": {"d_slow": 1}}}}
    teachers = {"mine": {"about": "a test profile", "rules": {"k_phi": 2.5}}}
    code = cli.main(["run", "--mode", "headless", "--method", "tuned", "--teacher", "mine",
                     "--conditions", "2",
                     "--runs", str(tmp_path), "--name", "run", "--parameters", str(CONFIG / "lfd.yaml"),
                     "--initial-conditions", str(CONFIG / "initial_conditions.csv"),
                     *files(CONFIG, tmp_path, methods, teachers)])
    assert code == 0
    saved = tmp_path / "run" / "parameters.yaml"
    assert node_parameters(saved, "learner")["kappa"] == 0.2
    assert node_parameters(saved, "critic")["max_episodes"] == 400
    assert node_parameters(saved, "auto_critic")["max_repeats"] == 2
    teacher = node_parameters(saved, "teacher")
    assert (teacher["d_slow"], teacher["k_phi"], teacher["k_phi_dot"]) == (1.0, 2.5, 1.0)
    assert isinstance(teacher["d_slow"], float)  # as the node declares it
    graph = HeadlessGraph(saved)
    assert graph.learner.settings.kappa == 0.2 and graph.teacher.policy.rules.k_phi == 2.5
    run = json.loads((tmp_path / "run" / "report.json").read_text())["run"]
    assert (run["method"], run["teacher"]) == ("tuned", "mine")
    assert "method tuned, teacher mine" in saved.read_text().splitlines()[0]


def test_a_failing_configuration_keeps_the_others(tmp_path: Path) -> None:
    methods = {"paper": {"about": "the paper", "overrides": {}},
               # nothing demonstrated: the robot stands still, and its critique cannot be applied
               "no_demonstrations": {"about": "fails", "overrides": {"learner": {"record_phases": []}}}}
    code, document = compare(tmp_path, "failing", "--teachers", "default", "--jobs", "2",
                             *files(CONFIG, tmp_path, methods))
    assert code == 1
    assert set(document["failures"]) == {f"no_demonstrations/default/seed-{s}" for s in SEEDS}
    assert all("RangeError" in reason for reason in document["failures"].values())
    assert list(document["configurations"]) == ["paper/default"]
    assert document["configurations"]["paper/default"]["figures"]["success.test.final"]["n"] == 2
    report = (tmp_path / "failing" / "compare.md").read_text()
    assert "no_demonstrations/default/seed-1: RangeError" in report


BAD = {
    "unknown method": (["--methods", "nope"], "unknown method 'nope'"),
    "unknown teacher": (["--teachers", "nope"], "unknown teacher 'nope'"),
    "no such parameter": (["--methods", "typo"], "sets learner.kapa, a parameter"),
    "the world": (["--methods", "world"], "sets section 'simulator'"),
    "a parameter's type": (["--methods", "typed"], "learner.lookup is 3, of type int; the parameter's"),
    "a bad value": (["--methods", "bogus"], "configuration bogus/default: unknown lookup 'bogus'"),
    "twice": (["--methods", "paper", "paper"], "method 'paper' is given twice"),
    "no jobs": (["--methods", "paper", "--jobs", "0"], "--jobs must be at least 1, got 0"),
    "no scheduler": (["--methods", "paper", "--scheduler", "tcp://127.0.0.1:9"],
                     "cannot reach the Dask scheduler at tcp://127.0.0.1:9"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_refused_in_one_line_before_any_run(case: str, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    methods = {"paper": {"about": "", "overrides": {}},
               "typo": {"about": "", "overrides": {"learner": {"kapa": 0.2}}},
               "world": {"about": "", "overrides": {"simulator": {"alpha": 0.9}}},
               "typed": {"about": "", "overrides": {"learner": {"lookup": 3}}},
               "bogus": {"about": "", "overrides": {"learner": {"lookup": "bogus"}}}}
    arguments, message = BAD[case]
    code, _ = compare(tmp_path / "runs", "bad", "--teachers", "default", *arguments,
                      *files(CONFIG, tmp_path, methods))
    error = capsys.readouterr().err.strip()
    assert code == 2
    assert error.startswith("experiment: ") and message in error and "\n" not in error, error
    assert not (tmp_path / "runs").exists()


def test_the_dask_path_gives_the_pools_figures(pooled: tuple[Path, dict], tmp_path: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        code, document = compare(tmp_path, "dask", "--methods", "paper",
                                 "--scheduler", cluster.scheduler_address)
    assert code == 0
    assert figures(document) == figures(pooled[1])
    assert document["where"].startswith("Dask scheduler tcp://127.0.0.1:")


def test_without_a_scheduler_nothing_of_dask_is_imported(tmp_path: Path) -> None:
    script = (f"import sys; from lfd_experiment import cli; code = cli.main(['sweep', '--seeds', '1', "
              f"'--conditions', '2', '--jobs', '2', '--runs', {str(tmp_path)!r}]); "
              "print(code, sorted({m.split('.')[0] for m in sys.modules} & {'dask', 'distributed'}))")
    result = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True,
                            timeout=300)
    assert result.stdout.splitlines()[-1] == "0 []", result.stdout + result.stderr
