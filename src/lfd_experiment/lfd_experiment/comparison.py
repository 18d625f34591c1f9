"""A study's figures over seeds: every configuration's (a method with a teacher profile, run on
the same seeds, so on the same condition sets and round orders), the paired differences between
them (paired.py) and the oracle's headroom above the teacher; written as compare.json,
compare.md and two plots (`experiment compare`), or as sweep.json and sweep.md for one
configuration (`experiment sweep`).

Figure keys, as a script reads them (compare.json: configurations["paper/default"].figures[key],
each {mean, sd, n, values by seed}):
    success.<set>.<initial|final|teacher>         percent, set critiq (I_critiq) or test (I_test)
    improvement.<set>.<over_self|over_teacher>    percent (Table 3)
    length.<set>.<initial|final|teacher>          s (Table 4)
    length_reduction.<set>.<over_self|over_teacher>  percent (Table 5)
    critiqued_rounds, mean_repeats, memory_size   rounds critiqued, repeats per critiqued round,
                                                  datapoints in the final memory
Differences ("A - B" of two figures, or "oracle.success.test - success.test.teacher") are
{mean, sd, n, low, high, within_noise}: the 95 % paired t interval over seeds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from lfd_learner.atomic_file import write_atomically

from lfd_experiment.paired import Difference, Spread, paired_difference, spread
from lfd_experiment.run import RunResult

SETS = {"critiq": "I_critiq", "test": "I_test"}
COLUMNS = {"success": ("initial", "final", "teacher"), "improvement": ("over_self", "over_teacher"),
           "length": ("initial", "final", "teacher"), "length_reduction": ("over_self", "over_teacher")}
BASELINE = "paper"  # every other method is compared with this one, on the same teacher and seeds
INTERVAL = "95 % Student t interval of the paired difference over seeds"


def figures_of(result: RunResult) -> dict[str, float]:
    """One run's figures by key (module docstring)."""
    r = result.results
    figures = {f"{table}.{name}.{column}": float(getattr(r.sets[name], table)[column])
               for name in SETS for table, columns in COLUMNS.items() for column in columns}
    figures["critiqued_rounds"] = float(r.critiqued_rounds)
    figures["mean_repeats"] = float(r.mean_repeats)
    figures["memory_size"] = float(result.memory_size)
    return figures


def _difference_keys() -> list[tuple[str, str]]:
    return [(f"success.{name}.final", f"success.{name}.{other}") for name in SETS
            for other in ("initial", "teacher")]


@dataclass(frozen=True)
class ConfigurationFigures:
    key: str  # method/teacher
    method: str
    teacher: str
    values: dict[str, dict[int, float]]  # figure -> seed -> value
    curves: dict[int, list[tuple[int, float]]]  # seed -> test curve
    teacher_test: dict[int, float]

    @classmethod
    def of(cls, key: str, runs: Mapping[int, RunResult]) -> ConfigurationFigures:
        method, teacher = key.split("/")
        per_seed = {seed: figures_of(result) for seed, result in sorted(runs.items())}
        names = next(iter(per_seed.values())).keys() if per_seed else []
        values = {name: {seed: figures[name] for seed, figures in per_seed.items()} for name in names}
        return cls(key, method, teacher, values,
                   {seed: list(result.results.test_curve) for seed, result in sorted(runs.items())},
                   {seed: result.results.teacher_test for seed, result in sorted(runs.items())})

    def spread(self, name: str) -> Spread:
        return spread(self.values.get(name, {}))

    def differences(self, oracle: Mapping[str, Mapping[int, float]]) -> dict[str, Difference]:
        out = {f"{a} - {b}": paired_difference(self.values[a], self.values[b])
               for a, b in _difference_keys() if a in self.values}
        for name, by_seed in oracle.items():
            teacher = f"success.{name}.teacher"
            if teacher in self.values:
                out[f"oracle.success.{name} - {teacher}"] = paired_difference(by_seed, self.values[teacher])
        return out

    def curve(self) -> tuple[list[int], list[Spread]]:
        """The I_test curve over seeds: rounds, and the spread at each checkpoint."""
        curves = list(self.curves.values())
        if not curves:
            return [], []
        rounds = [r for r, _ in curves[0]]
        same = [c for c in curves if [r for r, _ in c] == rounds]
        return rounds, [spread({i: c[k][1] for i, c in enumerate(same)}) for k in range(len(rounds))]


def _difference_dict(d: Difference) -> dict:
    return {**asdict(d), "within_noise": d.within_noise}


def _spread_dict(s: Spread, values: Mapping[int, float]) -> dict:
    return {**asdict(s), "values": {str(seed): value for seed, value in values.items()}}


def comparison_dict(configurations: Sequence[ConfigurationFigures], oracle: Mapping[str, Mapping[int, float]],
                    info: Mapping[str, object]) -> dict:
    """compare.json."""
    oracle = {name: dict(sorted(by_seed.items())) for name, by_seed in oracle.items()}
    by_key = {c.key: c for c in configurations}
    out: dict = {**info, "interval": INTERVAL, "configurations": {}}
    for c in configurations:
        rounds, curve = c.curve()
        entry = {
            "method": c.method, "teacher": c.teacher,
            "seeds": sorted(next(iter(c.values.values()), {})),
            "figures": {name: _spread_dict(c.spread(name), c.values[name]) for name in c.values},
            "test_curve": {"rounds": rounds, "mean": [s.mean for s in curve], "sd": [s.sd for s in curve]},
            "differences": {k: _difference_dict(d) for k, d in c.differences(oracle).items()},
        }
        baseline = by_key.get(f"{BASELINE}/{c.teacher}")
        if baseline is not None and c.method != BASELINE:
            entry[f"versus_{BASELINE}"] = {
                name: _difference_dict(paired_difference(c.values[name], baseline.values[name]))
                for name in (f"success.{s}.{col}" for s in SETS for col in ("initial", "final"))}
        out["configurations"][c.key] = entry
    out["oracle"] = {"figures": {f"success.{name}": _spread_dict(spread(by_seed), by_seed)
                                 for name, by_seed in oracle.items()}}
    return out


def _pm(s: Mapping[str, float], unit: str = "") -> str:
    if s["n"] == 0 or not math.isfinite(s["mean"]):
        return "n/a"
    sd = f" ± {s['sd']:.1f}" if math.isfinite(s["sd"]) else ""
    return f"{s['mean']:.1f}{sd}{unit}"


def _interval(d: Mapping[str, float]) -> str:
    if not math.isfinite(d["low"]):
        return f"{d['mean']:+.1f} (n = {d['n']}: no interval)" if d["n"] else "n/a"
    noise = ", within noise" if d["within_noise"] else ""
    return f"{d['mean']:+.1f} [{d['low']:+.1f}, {d['high']:+.1f}]{noise}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *["| " + " | ".join(row) + " |" for row in rows]]


def markdown(document: Mapping, about: Mapping[str, Mapping[str, str]], failures: Mapping[str, str]) -> str:
    """compare.md: the tables of compare.json, for people."""
    configurations = document["configurations"]
    out = [f"# Critique study {document['name']}", "",
           f"`{document['command']}`: seeds {', '.join(map(str, document['seeds']))}; "
           f"{document['runs']} runs and the oracle on {document['where']} in "
           f"{document['wall_time_s']:.0f} s (their own times add up to "
           f"{document['runs_time_s']:.0f} s).", "",
           "Mean ± sd over seeds (sample sd); in brackets the " + INTERVAL + ". Success is percent "
           "of the set's conditions intercepted; I_test is never critiqued.", ""]
    if failures:
        out += ["## Runs that failed", "", *[f"- {key}: {reason}" for key, reason in failures.items()], ""]
    out += ["## Success (percent)", ""]
    rows = []
    for key, c in configurations.items():
        f = c["figures"]
        rows.append([key, *[_pm(f[f"success.{s}.{col}"]) for s in SETS for col in COLUMNS["success"]]])
    out += _table(["configuration", *[f"{SETS[s]} {col}" for s in SETS for col in COLUMNS["success"]]], rows)
    out += ["", "## Paired differences over seeds (percentage points)", ""]
    rows = [[key, *[_interval(c["differences"][f"{a} - {b}"]) for a, b in _difference_keys()]]
            for key, c in configurations.items()]
    out += _table(["configuration", *[f"{SETS[a.split('.')[1]]} final - {b.split('.')[2]}"
                                      for a, b in _difference_keys()]], rows)
    versus = [[key, *[_interval(c[f"versus_{BASELINE}"][f"success.{s}.{col}"])
                      for s in SETS for col in ("initial", "final")]]
              for key, c in configurations.items() if f"versus_{BASELINE}" in c]
    if versus:
        out += ["", f"Each method minus `{BASELINE}` with the same teacher, on the same seeds:", ""]
        out += _table(["configuration", *[f"{SETS[s]} {col}" for s in SETS for col in ("initial", "final")]],
                      versus)
    out += ["", "## Headroom: the oracle beside the teacher (I_test)", "",
            "The oracle knows the ball's true position and velocity (lfd_sim/oracle.py); it is neither "
            "a teacher nor a learner, only a measure of how much success the conditions allow.", ""]
    oracle = document["oracle"]["figures"].get("success.test")
    rows = []
    for key, c in configurations.items():
        headroom = c["differences"].get("oracle.success.test - success.test.teacher")
        if oracle is not None and headroom is not None:
            rows.append([key, _pm(c["figures"]["success.test.teacher"]), _pm(oracle), _interval(headroom)])
    out += _table(["configuration", "teacher", "oracle", "oracle - teacher"], rows)
    out += ["", "## Improvement, lengths, critique", ""]
    rows = [[key, _pm(c["figures"]["improvement.test.over_self"], " %"),
             _pm(c["figures"]["improvement.test.over_teacher"], " %"),
             _pm(c["figures"]["length_reduction.test.over_self"], " %"),
             _pm(c["figures"]["length_reduction.critiq.over_self"], " %"),
             _pm(c["figures"]["critiqued_rounds"]), _pm(c["figures"]["mean_repeats"]),
             _pm(c["figures"]["memory_size"])] for key, c in configurations.items()]
    out += _table(["configuration", "I_test impr. over self", "I_test impr. over teacher",
                   "I_test length reduction", "I_critiq length reduction", "critiqued rounds",
                   "repeats per critiqued round", "memory (datapoints)"], rows)
    out += ["", "![learning curves](learning_curves.png)", "", "![success](success.png)", "",
            "## The configurations", ""]
    for kind, entries in about.items():
        out += [f"- {kind} `{name}`: {text}" for name, text in entries.items()]
    return "\n".join(out + [""])


def plot_learning_curves(configurations: Sequence[ConfigurationFigures], oracle: Mapping[int, float] | None,
                         path: Path) -> None:
    """Fig. 7 over seeds: I_test success against critique rounds, mean ± sd per configuration,
    its teacher as a dashed line."""
    figure, axes = plt.subplots(figsize=(7, 4.5))
    for i, c in enumerate(configurations):
        rounds, curve = c.curve()
        if not rounds:
            continue
        color = f"C{i % 10}"
        mean = [s.mean for s in curve]
        sd = [s.sd if math.isfinite(s.sd) else 0.0 for s in curve]
        axes.plot(rounds, mean, "o-", color=color, label=c.key)
        axes.fill_between(rounds, [m - s for m, s in zip(mean, sd, strict=True)],
                          [m + s for m, s in zip(mean, sd, strict=True)], color=color, alpha=0.15)
        axes.axhline(spread(c.teacher_test).mean, color=color, linestyle="--", linewidth=1)
    if oracle:
        axes.axhline(spread(oracle).mean, color="black", linestyle=":", label="oracle (headroom)")
    axes.set(xlabel="critiquing rounds", ylabel="success on I_test (%)",
             title="Learner on I_test, mean ± sd over seeds (dashed: its teacher)")
    axes.legend(fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_success(configurations: Sequence[ConfigurationFigures], oracle: Mapping[str, Mapping[int, float]],
                 path: Path) -> None:
    """Initial, final and teacher success per configuration, mean and sd over seeds, per set."""
    figure, all_axes = plt.subplots(1, len(SETS), figsize=(5 + 1.2 * len(configurations), 4.5), sharey=True)
    width = 0.27
    for axes, name in zip(all_axes, SETS, strict=True):
        for k, column in enumerate(COLUMNS["success"]):
            spreads = [c.spread(f"success.{name}.{column}") for c in configurations]
            axes.bar([i + (k - 1) * width for i in range(len(configurations))], [s.mean for s in spreads],
                     width, yerr=[s.sd if math.isfinite(s.sd) else 0.0 for s in spreads], capsize=3,
                     label=column)
        if oracle.get(name):
            axes.axhline(spread(oracle[name]).mean, color="black", linestyle=":", label="oracle")
        axes.set_xticks(range(len(configurations)), [c.key for c in configurations], rotation=20,
                        fontsize="small")
        axes.set(title=SETS[name], ylabel="success (%)")
    handles, labels = all_axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncols=4, fontsize="small")
    figure.tight_layout(rect=(0, 0.07, 1, 1))
    figure.savefig(path, dpi=100)
    plt.close(figure)


def write_comparison(directory: Path, configurations: Sequence[ConfigurationFigures],
                     oracle: Mapping[str, Mapping[int, float]], info: Mapping[str, object],
                     about: Mapping[str, Mapping[str, str]], failures: Mapping[str, str]) -> dict:
    """compare.json, compare.md and the plots in directory; the JSON document."""
    document = comparison_dict(configurations, oracle, {**info, "failures": dict(failures)})
    write_atomically(directory / "compare.json", json.dumps(document, indent=2))
    write_atomically(directory / "compare.md", markdown(document, about, failures))
    plot_learning_curves(configurations, oracle.get("test"), directory / "learning_curves.png")
    plot_success(configurations, oracle, directory / "success.png")
    return document


def sweep_markdown(document: Mapping, seeds: Sequence[int]) -> str:
    """sweep.md: one configuration's figures over seeds."""
    lines = [f"# Sweep over seeds {', '.join(map(str, seeds))} (headless)", "",
             "| figure | mean | sd | n |", "|---|---|---|---|"]
    lines += [f"| {key} | {f['mean']:.2f} | {f['sd']:.2f} | {f['n']} |"
              for key, f in document["figures"].items()]
    lines += ["", "Targets on I_test, met in how many seeds:", ""]
    lines += [f"- {target}: {count} of {len(seeds)}" for target, count in document["targets_met"].items()]
    return "\n".join(lines) + "\n"
