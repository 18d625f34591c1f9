"""A run's report: report.md (the paper's Tables 2-6 side by side with the paper's numbers),
report.json (the same figures), and the plots of Fig. 7 (learning curve) and Fig. 8 (effective
critiques); report.md also shows the Fig. 6 examples of examples.py found in the run's examples/."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import matplotlib
from lfd_learner.atomic_file import write_atomically

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from lfd_experiment.metrics import PAPER, Results

SET_TITLES = {"critiq": "I_critiq", "test": "I_test"}


def _f(value: float, unit: str = "%") -> str:
    return "n/a" if value is None or math.isnan(value) else f"{value:.2f}{unit}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def markdown(results: Results, run: Mapping[str, object], examples: Sequence[Path] = ()) -> str:
    """report.md: every table with our figure and the paper's side by side."""
    sets = results.sets
    out = [f"# Learning by demonstration with critique: run {run['name']}", ""]
    out += [f"- {key}: {value}" for key, value in run.items() if key != "name"]
    out += ["", "Ours are measured on this simulator, the teacher included; the paper's come from its",
            "own simulator and teacher. Compare each of ours with our teacher before the paper's.", ""]
    out += ["## Targets, on I_test", ""]
    out += [f"- {target}: {'met' if met else 'MISSED'}" for target, met in results.targets().items()]
    out += [""]

    def side_by_side(table: str, columns: tuple[str, ...], unit: str) -> list[list[str]]:
        return [[SET_TITLES[name]] + [f"{_f(getattr(sets[name], table)[c], unit)} "
                                      f"({_f(PAPER[table][name][c], unit)})" for c in columns]
                for name in SET_TITLES]

    out += ["## Table 2: execution percent success (ours (paper))", "",
            _table(["Condition set", "Learner, initial M", "Learner, final M", "Teacher"],
                   side_by_side("success", ("initial", "final", "teacher"), "%")), ""]
    out += ["## Table 3: learner percent improvement in success", "",
            _table(["Condition set", "Impr over self", "Impr over teacher"],
                   side_by_side("improvement", ("over_self", "over_teacher"), "%")), ""]
    out += ["## Table 4: average execution length (s)", "",
            _table(["Condition set", "Learner, initial M", "Learner, final M", "Teacher"],
                   side_by_side("length", ("initial", "final", "teacher"), " s")), "",
            "Over the conditions where the teacher, the initial and the final memory all succeed: "
            + ", ".join(f"{sets[n].length_conditions} of {sets[n].conditions} in {SET_TITLES[n]}"
                        for n in SET_TITLES) + ".", ""]
    out += ["## Table 5: percent reduction in execution length", "",
            _table(["Condition set", "Impr over self", "Impr over teacher"],
                   side_by_side("length_reduction", ("over_self", "over_teacher"), "%")), ""]
    rows = [[rounds, f"{_f(pre)} ({_f(PAPER['pre_post'][i][0]) if i < len(PAPER['pre_post']) else 'n/a'})",
             f"{_f(post)} ({_f(PAPER['pre_post'][i][1]) if i < len(PAPER['pre_post']) else 'n/a'})"]
            for i, (rounds, pre, post) in enumerate(results.pre_post)]
    pre, post = results.pre_post_average
    rows.append(["Average", f"{_f(pre)} ({_f(PAPER['pre_post_average'][0])})",
                 f"{_f(post)} ({_f(PAPER['pre_post_average'][1])})"])
    out += ["## Table 6: pre- and post-critique percent success", "",
            _table(["Round", "Starting M, pre-critique", "Modified M', post-critique"], rows), ""]
    out += ["## Critique rounds (section 6.4)", "",
            f"- rounds critiqued: {results.critiqued_rounds} of {results.rounds} "
            f"(paper: {PAPER['critiqued_rounds']} of {PAPER['rounds']})",
            f"- mean repeats of a critiqued execution: {_f(results.mean_repeats, '')} "
            f"(paper: {PAPER['mean_repeats']})", ""]
    curve = ", ".join(f"{rounds}: {_f(rate)}" for rounds, rate in results.test_curve)
    out += ["## Learning curve on I_test (Fig. 7)", "",
            f"- after rounds: {curve}; teacher {_f(results.teacher_test)}",
            "", "![learning curve](learning_curve.png)", "",
            "![effective critiques](effective_critiques.png)", ""]
    out += ["## Executions before and after critique (Fig. 6)", "",
            "The critiqued rounds whose last execution improved most on the first; red: flagged "
            "bad by the automated critic.", ""]
    out += [f"![{png.stem}](examples/{png.name})" for png in examples] or ["No critiqued round improved."]
    return "\n".join(out + [""])


def _round_order(png: Path) -> tuple[int, bool]:
    """round_<n>_before.png, round_<n>_after.png: by round, before first."""
    _, number, when = png.stem.split("_")
    return int(number), when == "after"


def plot_learning_curve(results: Results, path: Path) -> None:
    """Fig. 7: success on I_test against critique rounds, the teacher's for comparison."""
    figure, axes = plt.subplots(figsize=(6, 4))
    rounds, rates = zip(*results.test_curve, strict=True)
    axes.plot(rounds, rates, "o-", label="learner")
    axes.axhline(results.teacher_test, linestyle="--", color="gray", label="teacher")
    axes.set(xlabel="critiquing rounds", ylabel="success on I_test (%)",
             title="Learner performance on the test set")
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_effective_critiques(results: Results, path: Path) -> None:
    """Fig. 8: critiqued rounds that ended in an interception, and all critiqued rounds."""
    figure, axes = plt.subplots(figsize=(6, 4))
    rounds, effective, critiqued = zip(*results.effective_curve, strict=True)
    axes.plot(rounds, effective, "-", label="effective critiques")
    axes.plot(rounds, critiqued, "--", color="gray", label="critiqued rounds")
    axes.set(xlabel="round", ylabel="count", title="Effective critiques")
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def write_report(directory: Path, results: Results, run: Mapping[str, object]) -> None:
    """report.md, report.json and the two plots in directory."""
    examples = sorted((directory / "examples").glob("*.png"), key=_round_order)
    write_atomically(directory / "report.md", markdown(results, run, examples))
    write_atomically(directory / "report.json",
                     json.dumps({"run": dict(run), "results": results.to_dict(), "paper": PAPER},
                                indent=2, default=str))
    plot_learning_curve(results, directory / "learning_curve.png")
    plot_effective_critiques(results, directory / "effective_critiques.png")


def side_by_side(reports: Sequence[Mapping]) -> str:
    """Runs' report.json documents in columns: what each ran, and its Tables 2, 3 and 5 on
    both sets, with the paper's in the last column."""
    def row(title: str, value: Callable[[Mapping], object]) -> list[str]:
        return [title] + [str(value(r)) for r in reports]

    def figure(name: str, table: str, column: str, unit: str) -> list[str]:
        return [f"{SET_TITLES[name]}: {table.replace('_', ' ')} {column.replace('_', ' ')}"] + [
            _f(r["results"]["sets"][name][table][column], unit) for r in reports] + [
            _f(PAPER[table][name][column], unit)]

    rows = [row("method", lambda r: r["run"]["method"]) + ["paper"],
            row("teacher", lambda r: r["run"]["teacher"]) + ["a person"],
            row("seed", lambda r: r["run"]["seed"]) + [""],
            row("mode", lambda r: r["run"]["mode"]) + [""]]
    for name in SET_TITLES:
        rows += [figure(name, "success", column, " %") for column in ("initial", "final", "teacher")]
        rows += [figure(name, "improvement", column, " %") for column in ("over_self", "over_teacher")]
        rows += [figure(name, "length_reduction", column, " %") for column in ("over_self", "over_teacher")]
    rows += [row("rounds critiqued", lambda r: r["results"]["critiqued_rounds"]) + ["36"],
             row("repeats per critiqued round", lambda r: f"{r['results']['mean_repeats']:.2f}") + ["2.61"],
             row("memory size", lambda r: r["run"]["memory_size"]) + [""],
             row("run", lambda r: r["run"]["name"]) + ["HRI 2007"]]
    return _table([""] + [f"run {i + 1}" for i in range(len(reports))] + ["the paper's"], rows) + "\n"
