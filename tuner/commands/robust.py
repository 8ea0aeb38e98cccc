"""``tuner robust``: controllers simulated on plants sampled from the spec's uncertainty.

For each controller (the spec's baseline and compared controllers, then the
tuned one) it reports the fraction of samples meeting each constraint (a sample
on which the plant falls meets none), the worst sample of each constraint with
its parameter values, and plots of the distributions. It writes the report as
``robust.md`` and a self-contained ``robust.html`` (its figures in
``figures/robust_metrics.png`` and ``figures/robust_parameters.png``), and
``robust.json`` and ``robust_samples.csv``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tuner.problem.references import reference_controllers
from tuner.errors import SpecError
from tuner.model.uncertainty import EVALUATION
from tuner.objectives.specs import Assessment
from tuner.problem.build import build
from tuner.analysis.frequency import plants_of
from tuner.problem.problem import FrequencyConstraints, Problem
from tuner.records.folder import new_run_dir, png_bytes, write_csv, write_json
from tuner.records.summary import load_run
from tuner.report.document import Block, Bullets, Figure, Heading, Paragraph, Table, literal
from tuner.report.pages import format_value, percent, write_document
from tuner.spec import Spec, load, read_gains_file

__all__ = ["RobustResult", "robustness", "run_robust", "controllers_of"]


@dataclass(frozen=True)
class RobustResult:
    """One controller on N sampled plants.

    Attributes
    ----------
    label
        The controller's name.
    assessment
        Its scores, one row per sample (bounds as written).
    frequency
        Its frequency constraints (``frequency:``), if the spec has any: each side's
        bound, as `FrequencyConstraints.sides`.
    frequency_values
        ``(N, B)`` each side's value on each sample (NaN: undefined, the closed loop
        unstable there).
    """

    label: str
    assessment: Assessment
    frequency: FrequencyConstraints | None = None
    frequency_values: np.ndarray | None = None

    @property
    def feasible(self) -> np.ndarray:
        """``(N,)`` True where the sample met every constraint, frequency ones included."""
        ok = self.assessment.feasible.copy()
        if self.frequency is not None and self.frequency_values is not None:
            for i, (_, side, limit) in enumerate(self.frequency.sides()):
                v = self.frequency_values[:, i]
                ok &= (v >= limit) if side == "min" else (v <= limit)
        return ok

    def frequency_rows(self) -> list[tuple[str, str, float, float, int]]:
        """Per side: its name, its bound (``≥ 45``), the fraction of samples meeting it,
        its worst value over the samples (NaN: undefined on some sample) and the worst
        sample (the first undefined one, if any)."""
        if self.frequency is None or self.frequency_values is None:
            return []
        out = []
        for i, (bound, side, limit) in enumerate(self.frequency.sides()):
            v = self.frequency_values[:, i]
            met = v >= limit if side == "min" else v <= limit
            undefined = np.isnan(v)
            worst = int(np.argmax(undefined)) if undefined.any() else int(
                np.argmin(v) if side == "min" else np.argmax(v))
            out.append((f"frequency.{bound.loop}.{bound.quantity}.{side}",
                        f"{'≥' if side == 'min' else '≤'} {limit:g}", float(met.mean()),
                        float(v[worst]), worst))
        return out

    @property
    def met(self) -> np.ndarray:
        """``(N, C)`` True where the sample stayed up and met the constraint."""
        return self.assessment.passed & ~self.assessment.fell[:, None]


    def worst(self) -> np.ndarray:
        """``(C,)`` index of each constraint's worst sample (smallest relative margin)."""
        return np.argmin(self.assessment.relative_margins(), axis=0)


def robustness(problem: Problem, values: dict[str, float], label: str,
               samples: dict[str, np.ndarray]) -> RobustResult:
    """Simulate one controller on every sampled plant (``(N,)`` values per parameter)."""
    missing = [name for name in samples if not hasattr(problem.plant, name)]
    if missing:
        raise SpecError("uncertainty.parameters", f"controller {label!r}: its plant has no "
                        f"parameter {', '.join(missing)}")
    batch = {name: np.array([v]) for name, v in values.items()}
    assessment = problem.assess_variants(batch, samples)
    terms = [t for t in problem.objective.screens if isinstance(t, FrequencyConstraints)]
    if not terms:
        return RobustResult(label, assessment)
    count = len(next(iter(samples.values())))
    plants = plants_of(problem, [dataclasses.replace(
        problem.plant, **{n: float(v[i]) for n, v in samples.items()}) for i in range(count)])
    return RobustResult(label, assessment, terms[0],
                        terms[0].on_plants(problem, batch, plants)[:, 0])


def run_robust(spec: Spec, problem: Problem,
               controllers: list[tuple[Problem, dict[str, float], str]],
               samples: int, out: Path | None) -> tuple[list[RobustResult], Path]:
    """Evaluate ``controllers`` on ``samples`` plants drawn from ``problem``'s spec and
    write the records into ``out`` (default ``results/<name>-robust-<time>``)."""
    if spec.uncertainty is None:
        raise SpecError("uncertainty", "the spec has no uncertainty section: nothing to sample")
    if samples < 1:
        raise SpecError("--samples", "expected a positive number of samples")
    drawn = spec.uncertainty.sample(samples, spec.seed, EVALUATION)
    results = [robustness(p, v, label, drawn) for p, v, label in controllers]
    out = out if out is not None else new_run_dir(Path("results"), f"{spec.name}-robust")
    write_document(_blocks(spec, results, drawn), out, "robust")
    write_json(out / "robust.json", _summary(spec, results, drawn))
    write_csv(out / "robust_samples.csv", *_sample_table(results, drawn))
    return results, out


# --- records ----------------------------------------------------------------------------

def _constraint_name(c: Any) -> str:
    return f"{c.scenario}.{c.signal}.{c.metric}"


def _summary(spec: Spec, results: list[RobustResult],
             drawn: dict[str, np.ndarray]) -> dict[str, Any]:
    out = {"spec": spec.name, "seed": spec.seed, "samples": len(next(iter(drawn.values()))),
           "parameters": {n: vars(d) for n, d in spec.uncertainty.parameters.items()},
           "controllers": []}
    for r in results:
        a = r.assessment
        worst = r.worst()
        out["controllers"].append({
            "label": r.label, "fraction_feasible": float(r.feasible.mean()),
            "fraction_fell": float(a.fell.mean()),
            "worst_sample": int(np.argmax(a.loss)),
            "constraints": [
                {"scenario": c.scenario, "signal": c.signal, "metric": c.metric,
                 "bound": c.bound, "fraction_met": float(r.met[:, i].mean()),
                 "worst": {"sample": int(worst[i]), "value": float(a.values[worst[i], i]),
                           "fell": bool(a.fell[worst[i]]),
                           "parameters": {n: float(v[worst[i]]) for n, v in drawn.items()}}}
                for i, c in enumerate(a.constraints)],
            "frequency": [{"constraint": name, "bound": bound, "fraction_met": met,
                           "worst": {"sample": w, "value": value,
                                     "parameters": {n: float(v[w]) for n, v in drawn.items()}}}
                          for name, bound, met, value, w in r.frequency_rows()]})
    return out


def _sample_table(results: list[RobustResult],
                  drawn: dict[str, np.ndarray]) -> tuple[list[str], list[list[Any]]]:
    header = ["sample", *drawn]
    for r in results:
        tag = r.label.replace(" ", "_")
        header += [f"{tag}:feasible", f"{tag}:fell", f"{tag}:loss"]
        header += [f"{tag}:{_constraint_name(c)}" for c in r.assessment.constraints]
    rows = []
    for n in range(len(next(iter(drawn.values())))):
        row: list[Any] = [n, *(float(v[n]) for v in drawn.values())]
        for r in results:
            a = r.assessment
            row += [bool(a.feasible[n]), bool(a.fell[n]), float(a.loss[n])]
            row += [float(v) for v in a.values[n]]
        rows.append(row)
    return header, rows


def _blocks(spec: Spec, results: list[RobustResult],
            drawn: dict[str, np.ndarray]) -> list[Block]:
    """The robustness report: the uncertain parameters, the fractions meeting every
    constraint, the two figures, then each controller's constraints and worst cases."""
    n = len(next(iter(drawn.values())))
    uncertain = []
    for name, d in spec.uncertainty.parameters.items():
        text = (f"uniform on [{d.a:.4g}, {d.b:.4g}]" if d.kind == "uniform"
                else f"{d.kind}, mean {d.a:.4g}, std {d.b:.4g}")
        uncertain.append(f"`{literal(name)}`: {text} (sampled {drawn[name].min():.4g} to "
                         f"{drawn[name].max():.4g})")
    blocks: list[Block] = [
        Heading(1, f"{literal(spec.name)}: robustness on {n} sampled plants"),
        Paragraph(f"Drawn with seed {spec.seed}. Uncertain parameters:"),
        Bullets(tuple(uncertain)),
        Heading(2, "Every constraint met"),
        Table(("Controller", "Samples meeting every constraint", "Samples where it falls"),
              tuple((literal(r.label), percent(r.feasible.mean()),
                     percent(r.assessment.fell.mean())) for r in results)),
        Figure("robust_metrics", "Constraint values over the samples, one histogram per "
               "constraint (dashed: its bound; falls left out).",
               lambda: png_bytes(_metric_figure(results))),
        Figure("robust_parameters", "Worst relative margin of each sample against each "
               "uncertain parameter (x: falls).",
               lambda: png_bytes(_parameter_figure(results, drawn)))]
    for r in results:
        a = r.assessment
        worst = r.worst()
        rows = []
        for i, c in enumerate(a.constraints):
            w = worst[i]
            value = "fell" if a.fell[w] else format_value(float(a.values[w, i]))
            rows.append((literal(_constraint_name(c)), f"≤ {c.bound:g}",
                         percent(r.met[:, i].mean()), value, str(w),
                         *(f"{v[w]:.4g}" for v in drawn.values())))
        rows += [(literal(name), bound, percent(met), "undefined: closed loop unstable"
                  if np.isnan(value) else format_value(value), str(w),
                  *(f"{v[w]:.4g}" for v in drawn.values()))
                 for name, bound, met, value, w in r.frequency_rows()]
        blocks += [Heading(2, f"{literal(r.label)}: each constraint"),
                   Table(("Constraint", "Bound", "Met", "Worst value", "Worst sample",
                          *map(literal, drawn)), tuple(rows))]
    blocks.append(Paragraph("A sample on which the plant falls meets no constraint. Every "
                            "sample's values are in `robust_samples.csv`. The frequency "
                            "constraints (`frequency.*`) are on each sample's linearisation, "
                            "whether or not its plant falls; a margin is undefined where the "
                            "closed loop is unstable."))
    return blocks


# --- figures ----------------------------------------------------------------------------

def _metric_figure(results: list[RobustResult]) -> Any:
    """One histogram per constraint of its values over the samples, bound dashed."""
    from matplotlib.figure import Figure

    constraints = list(dict.fromkeys(c for r in results for c in r.assessment.constraints))
    cols = min(4, len(constraints))
    rows = -(-len(constraints) // cols)
    fig = Figure(figsize=(3.2 * cols, 2.4 * rows), layout="constrained")
    for i, c in enumerate(constraints):
        ax = fig.add_subplot(rows, cols, i + 1)
        for r in results:
            a = r.assessment
            if c in a.constraints:  # a compared spec may constrain other things
                v = a.values[~a.fell, a.constraints.index(c)]
                ax.hist(v[np.isfinite(v)], bins=20, alpha=0.6, label=r.label)
        ax.axvline(c.bound, color="k", linestyle="--", linewidth=1)
        ax.set_title(_constraint_name(c), fontsize=8)
        ax.tick_params(labelsize=7)
    fig.axes[0].legend(fontsize=7)
    fig.suptitle("Constraint values over the sampled plants (dashed: bound; falls left out)",
                 fontsize=9)
    return fig


def _parameter_figure(results: list[RobustResult], drawn: dict[str, np.ndarray]) -> Any:
    """Worst relative margin over the constraints against each uncertain parameter."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0 * len(drawn), 3.0), layout="constrained")
    for j, (name, v) in enumerate(drawn.items()):
        ax = fig.add_subplot(1, len(drawn), j + 1)
        for r in results:
            margin = r.assessment.relative_margins().min(axis=1)
            fell = r.assessment.fell
            line = ax.scatter(v[~fell], np.maximum(margin[~fell], -1.0), s=10, label=r.label)
            ax.scatter(v[fell], np.full(fell.sum(), -1.0), s=20, marker="x",
                       color=line.get_facecolor()[0])
        ax.axhline(0.0, color="k", linestyle="--", linewidth=1)
        ax.set_xlabel(name)
        ax.set_ylabel("worst relative margin (≥ 0: all met)")
    fig.axes[0].legend(fontsize=7)
    fig.suptitle("Worst constraint margin per sample, clipped at -1 (x: falls)", fontsize=9)
    return fig


def controllers_of(target: Path, gains: Path | None) -> tuple[
        Spec, Problem, list[tuple[Problem, dict[str, float], str]], Path | None]:
    """What ``tuner robust TARGET`` checks: the spec, its problem, its controllers, where
    to write.

    ``target`` is a run directory (its spec and tuned gains; records go into it)
    or a spec file with a ``gains`` file. The spec's baseline and compared
    controllers come first.
    """
    if target.is_dir():
        if gains is not None:
            raise SpecError("--gains", "a run directory holds its own gains; give a spec "
                            "file to check another gains file")
        spec, problem, values = load_run(target)
        label, out = "tuned", target
    else:
        if gains is None:
            raise SpecError("--gains", "required with a spec file (or give a run directory)")
        spec = load(target)
        problem = build(spec)
        values = {**problem.values, **read_gains_file(gains, tuple(problem.values))}
        label, out = gains.stem, None
    return spec, problem, reference_controllers(spec, problem) + [(problem, values, label)], out
