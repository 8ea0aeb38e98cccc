"""The report of one or more runs, from their records: report.md and report.html.

The report is one document, a list of blocks (headings, paragraphs, bullet lists,
tables and figures), written out twice: as Markdown, whose figures link PNG files
in ``figures/``, and as one self-contained HTML page with the same PNGs embedded
(``tuner.report.html``). The tables take the form of Nasir et al.'s Tables III and IV: per
scenario and signal, a row per metric and a column per controller, with the
bound and ✓/✗.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Callable

import numpy as np

from tuner.objectives.metrics import METRICS
from tuner.report import plots
from tuner.report.document import (Block, Bullets, Details, Figure, Heading, Paragraph, Table, flat,
                                   literal, markdown)
from tuner.errors import SpecError
from tuner.model.evaluation import ConstraintResult
from tuner.records.filenames import file_stems
from tuner.report.html import html_page
from tuner.records.folder import write_bytes, write_text
from tuner.records.run_summary import (BaselineEntry, LoopMarginRecord, ScenarioLayout,
                                        SearchRange, SignalLayout)
from tuner.records.runs import Comparison, ControllerRecord, RunRecord, compare_runs

__all__ = ["report_blocks", "write_report", "write_document", "format_value", "percent"]


def format_value(value: float | None) -> str:
    """A number for a table: 4 significant digits, ``∞`` for a settling that never comes;
    never ``-0``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if math.isinf(value):
        return "∞"
    return f"{value + 0.0:.4g}"  # + 0.0: -0.0 as 0


#: A report with more response panels than this (about 190 px each) is long: a summary
#: first, every other section's content in a collapsed ``<details>``.
LONG = 30


def write_report(runs: list[Path], out: Path) -> Path:
    """Write ``report.md``, ``report.html`` and ``figures/*.png`` for runs into ``out``.

    Reads only the runs' records. Returns the path of ``report.html``.
    """
    return write_document(report_blocks(compare_runs(runs)), out, "report")


def write_document(blocks: list[Block], out: Path, stem: str) -> Path:
    """Write ``blocks`` as ``<stem>.md`` and the self-contained ``<stem>.html`` into ``out``,
    each figure drawn once into ``figures/<name>.png``. Returns the path of the HTML page.

    A file that cannot be written is a SpecError naming it."""
    images = {}
    html = out / f"{stem}.html"
    try:
        for block in flat(blocks):
            if isinstance(block, Figure):
                images[block.name] = block.draw()
                write_bytes(out / "figures" / f"{block.name}.png", images[block.name])
        write_text(out / f"{stem}.md", markdown(blocks))
        write_text(html, html_page(blocks, images))
    except OSError as exc:
        raise SpecError(str(exc.filename or out), f"cannot write: {exc.strerror}") from None
    return html


def report_blocks(comparison: Comparison) -> list[Block]:
    """The whole report: verdict, per-scenario plots and tables, constraints, the loops'
    margins and frequency responses, convergence, fuzzy sets and rules, parameters, and
    how the runs went.

    A long report (more than `LONG` response panels) opens with a summary, the verdict
    as a table and one figure per scenario of the signals with a bound, and keeps every
    other section's content in a collapsed ``<details>``, with one table per scenario.
    """
    controllers = comparison.controllers
    long = sum(len(plots.drawn_signals(comparison, sc)) for sc in comparison.scenarios) > LONG
    names = " + ".join(dict.fromkeys(r.name for r in comparison.runs))
    title = f"{names}: {' vs '.join(c.label for c in controllers)}"
    blocks: list[Block] = [Heading(1, literal(title))]
    for run in dict.fromkeys(r.description.strip() for r in comparison.runs if r.description):
        blocks.append(Paragraph(literal(run)))
    for note in dict.fromkeys(r.summary.plant_note for r in comparison.runs):
        if note:
            # the plant's own prose, with the document's marks (``*proposed*``)
            blocks.append(Paragraph(f"**Plant parameters.** {note}"))
    unscored = [(literal(b.label), "not designed, so not scored (why: see Classical "
                 "baselines)") for run in comparison.runs for b in _baselines(run)
                if not b.scored]
    blocks.append(Heading(2, "Verdict"))
    if long:
        blocks += [Table(("Controller", "Verdict", "Constraints met", "Loss"),
                         tuple((label, why, "", "") for label, why in unscored)
                         + tuple(_verdict_row(c) for c in controllers)),
                   Heading(2, "Specified signals"),
                   Paragraph("Per scenario, the signals that carry a bound; every signal, "
                             "with its table, is under the scenario's own section.")]
        blocks += [Figure(f"summary_{stem}", f"Scenario {literal(sc.name)}: "
                          + _RESPONSES_CAPTION,
                          functools.partial(plots.png, plots.responses, comparison, index, True))
                   for index, (sc, stem) in enumerate(zip(comparison.scenarios,
                                                          _scenario_stems(comparison)))]
    else:
        blocks.append(Bullets(tuple(f"**{label}**: {why}." for label, why in unscored)
                              + tuple(_verdict(c) for c in controllers)))
    for run in comparison.runs:
        if run.summary.check:
            blocks += [Heading(2, f"Feasibility check{_of(comparison, run, ' of ')} (any "
                                  "controller, same actuator limits)"),
                       Bullets(tuple(map(literal, run.summary.check)))]
    blocks += _baselines_blocks(comparison)
    for index, (sc, stem) in enumerate(zip(comparison.scenarios, _scenario_stems(comparison))):
        blocks += [Heading(2, f"Scenario `{literal(sc.name)}` ({sc.duration:g} s)"),
                   Figure(f"responses_{stem}", _RESPONSES_CAPTION,
                          functools.partial(plots.png, plots.responses, comparison, index))]
        blocks += _scenario_tables(sc, controllers, long)
    blocks += _constraints_table(comparison)
    blocks += _margins_blocks(comparison)
    for run in comparison.runs:
        if run.summary.search is not None and run.summary.search.stability.lines:
            blocks += [Heading(2, "Linear stability of the tuned controller"
                                  + _of(comparison, run)),
                       Paragraph("The sampled closed loop linearised at rest, on the nominal "
                                 "plant and each parameter variation of the spec: stable when "
                                 "every mode decays or holds by design (a loop's integrator, a "
                                 "state no loop measures), marginal when a mode holds for no "
                                 "such reason, unstable when one grows."),
                       Bullets(tuple(map(literal, run.summary.search.stability.lines)))]
    if any(run.history for run in comparison.runs):
        blocks += [Heading(2, "Convergence"),
                   Figure("convergence", "Best candidate against simulations, per run, in "
                          "the colour of its tuned controller. Above, before its first "
                          "feasible point: the constraint violation (log scale), × along the "
                          "top while the best candidate still falls. Below, once every "
                          "constraint is met: the loss (the cost). Dotted lines: the stages.",
                          functools.partial(plots.png, plots.convergence, comparison))]
    for run in comparison.runs:
        lqr = run.summary.search.lqr if run.summary.search is not None else None
        ratios = {name: r for name, r in (lqr or {}).items() if "ratio" in r}
        if ratios:
            blocks += [Heading(2, "Quadratic cost against the LQR bound" + _of(comparison, run)),
                       Paragraph("The tuned controller's quadratic cost (the spec's "
                                 "`baselines.lqr` weights) over each regulation scenario, "
                                 "divided by x0ᵀ P x0 of the LQR optimum on the linearisation: "
                                 "a lower bound for any linear controller."),
                       # a controller that fell has no finite cost (null in the records)
                       Bullets(tuple(f"{literal(name)}: cost {format_value(r['cost'])}, "
                                     f"LQR bound "
                                     f"{format_value(r['lqr_bound'])}, ratio "
                                     f"{format_value(r['ratio'])}"
                                     for name, r in ratios.items()))]
    blocks += _robust_blocks(comparison)
    blocks += _fuzzy_blocks(comparison)
    blocks += _gains_table(controllers)
    blocks += [Heading(2, "Run")]
    for run in comparison.runs:
        blocks.append(Bullets(_run_items(run)))
        if run.torn_history:
            blocks.append(Paragraph(f"The last line of `{literal(str(run.path))}/history.jsonl` "
                                    "was torn (a write cut short); the convergence leaves it "
                                    "out."))
    blocks.append(Paragraph(
        "Metric definitions: see README.md, section Metrics. ✓ = meets the spec, ✗ = does "
        "not. A controller that falls has no meaningful response metrics in that scenario."))
    return _collapsed(blocks, ("Verdict", "Specified signals")) if long else blocks


_RESPONSES_CAPTION = ("Responses and inputs. Black dashed: reference; green band: settling "
                      "band (green dotted: the settling-time bound, when it falls within the "
                      "scenario); red dotted: overshoot limit and input limits; grey dotted: "
                      "10 % and 90 % of the move, dots: where each controller reaches them "
                      "(rise time); purple: the envelope's sides and the region it allows; "
                      "×: a fall.")


def _scenario_stems(comparison: Comparison) -> list[str]:
    return file_stems(sc.name for sc in comparison.scenarios)


def _of(comparison: Comparison, run: RunRecord, joint: str = " ") -> str:
    """What tells ``run`` apart in a heading of a comparison: nothing for one run, else
    its spec's name, or its folder's name when the runs share a spec (``joint`` before,
    in parentheses when it is a space)."""
    if len(comparison.runs) == 1:
        return ""
    shared = sum(r.name == run.name for r in comparison.runs) > 1
    name = literal(run.path.name if shared else run.name)
    return f" ({name})" if joint == " " else f"{joint}{name}"


def _collapsed(blocks: list[Block], open_sections: tuple[str, ...]) -> list[Block]:
    """``blocks`` with the content of every section (level-2 heading) but
    ``open_sections`` in a collapsed Details, its summary counting what it holds."""
    out: list[Block] = []
    body: list[Block] = []

    def close() -> None:
        if body:
            figures = sum(isinstance(b, Figure) for b in body)
            tables = sum(isinstance(b, Table) for b in body)
            what = [f"{n} {word}{'s' if n > 1 else ''}" for n, word in
                    ((figures, "figure"), (tables, "table")) if n]
            out.append(Details("Show" + (f" ({', '.join(what)})" if what else ""),
                               tuple(body)))
            body.clear()

    keep = True
    for block in blocks:
        if isinstance(block, Heading) and block.level <= 2:
            close()
            keep = block.level == 1 or block.text in open_sections
        if keep or (isinstance(block, Heading) and block.level <= 2):
            out.append(block)
        else:
            body.append(block)
    close()
    return out


def _run_items(run: RunRecord) -> tuple[str, ...]:
    """A run's id, optimiser and seed, simulations, first feasible point and wall time."""
    items = []
    if run.summary.run_id:
        items.append(f"Run id: `{literal(run.summary.run_id)}`")
    s = run.summary.search
    if s is not None:
        first = s.first_feasible
        items += [f"Optimiser: {literal(s.optimiser)}, seed {s.seed}",
                  f"Simulations: {s.nfev}",
                  "First feasible: " + ("none" if first is None else
                                        f"after {first.simulations} simulations, "
                                        f"{first.wall_time_s:g} s"),
                  f"Wall time: {s.wall_time_s:g} s"]
    return tuple(items)


def _verdict_row(c: ControllerRecord) -> tuple[str, str, str, str]:
    """A controller's row of the verdict table: label, verdict, constraints met, loss."""
    e = c.summary.evaluation
    return (literal(c.label), _state(c), f"{e.met}/{len(e.constraints)}",
            format_value(e.loss))


def _state(c: ControllerRecord) -> str:
    e = c.summary.evaluation
    met, total = e.met, len(e.constraints)
    fell = [f"{literal(name)} at {t:.2f} s" for name, t in e.failed_at.items()
            if t is not None]
    return "meets every constraint" if e.feasible else (
        f"fails: falls ({', '.join(fell)})" if fell else
        f"fails {total - met} of {total} constraints")


def _verdict(c: ControllerRecord) -> str:
    e = c.summary.evaluation
    return (f"**{literal(c.label)}**: {_state(c)} ({e.met}/{len(e.constraints)} constraints "
            f"met, loss {e.loss:.4g}).")


def _baselines_blocks(comparison: Comparison) -> list[Block]:
    """Per run with ``baselines.report``: how each classical baseline was designed."""
    out: list[Block] = []
    for run in comparison.runs:
        entries = _baselines(run)
        if not entries:
            continue
        items = []
        for b in entries:
            label = literal(b.label)
            if b.scored:
                found = "; ".join(b.lines + tuple(f"linear stability, {line}"
                                                  for line in b.stability))
                items.append(f"**{label}**: `{literal(b.gains_file or '')}`, from "
                             f"`{literal(b.command)}`: {literal(found)}")
            else:
                items.append(f"**{label}**: not designed, so not scored: "
                             f"{literal(b.reason or '')}")
        out += [Heading(2, "Classical baselines" + _of(comparison, run)),
                Paragraph("Designed by `tuner baseline` from the spec's values at rest, each "
                          "loop with the others closed, and scored like `tuner evaluate` "
                          "(the same scenarios, metrics and bounds); their columns come "
                          "before the spec's baseline and the tuned controller. The loss is "
                          "the cost when every constraint is met, above 1e7 when not "
                          "(see README, Loss)."),
                Bullets(tuple(items))]
    return out


def _baselines(run: RunRecord) -> tuple[BaselineEntry, ...]:
    """The classical baselines a tuning run designed (none for an evaluation)."""
    return run.summary.search.baselines if run.summary.search is not None else ()


def _scenario_tables(sc: ScenarioLayout, controllers: tuple[ControllerRecord, ...],
                     one: bool) -> list[Block]:
    """A scenario's metrics: per signal, a row per metric and a column per controller,
    with the bound and ✓/✗; a table per signal, or ``one`` table for the scenario."""
    out: list[Block] = []
    rows: list[tuple[str, ...]] = []
    for channel in sc.signals:
        signal = channel.signal
        metrics = [m for m, info in METRICS.items() if (info.reported or m in channel.bounds)
                   and (info.kind == "input") == (channel.kind == "input")
                   and any((sc.name, signal, m) in c.metrics for c in controllers)]
        if not metrics:
            continue
        for m in metrics:
            bound = channel.bounds.get(m)
            cells = [_cell(c, sc.name, signal, m, bound) for c in controllers]
            name = f"{literal(signal)}: {METRICS[m].label}" if one else METRICS[m].label
            rows.append((name, f"≤ {bound:g}" if bound is not None else "", *cells))
        if not one:
            out += [Heading(3, literal(signal)), _metrics_table(controllers, rows)]
            rows = []
    return out + ([_metrics_table(controllers, rows)] if rows else [])


def _metrics_table(controllers: tuple[ControllerRecord, ...],
                   rows: list[tuple[str, ...]]) -> Table:
    return Table(("Specification", "Bound", *(literal(c.label) for c in controllers)),
                 tuple(rows))


def _cell(c: ControllerRecord, scenario: str, signal: str, metric: str,
          bound: float | None, margin: bool = False) -> str:
    if c.failed_at(scenario) is not None:
        return "fell" if bound is None or not margin else "fell ✗"
    value = c.metrics.get((scenario, signal, metric), math.nan)
    text = format_value(value)
    if bound is not None:
        met = math.isfinite(value) and value <= bound
        text += " ✓" if met else " ✗"
        if margin and math.isfinite(value):
            text += f" ({bound - value + 0.0:+.3g})"  # + 0.0: -0.0 as 0
    return text


def _worst_at(c: ControllerRecord, scenario: str, ch: SignalLayout) -> str:
    """`` at <t> s``: where a standing controller's response comes nearest to leaving its
    envelope, or leaves it furthest (the envelope metric's sample); else nothing."""
    trace = c.traces[scenario]
    if ch.envelope is None or c.failed_at(scenario) is not None:
        return ""
    window = trace["t"] >= ch.window_start - 1e-9
    t = trace["t"][window]
    excess = ch.envelope.excess(t - ch.window_start, trace[ch.signal][window][None, :])[0]
    return f" at {t[np.argmax(excess)]:.3g} s" if np.isfinite(excess).any() else ""


def _constraints_table(comparison: Comparison) -> list[Block]:
    rows = tuple((literal(f"{sc.name}.{ch.signal}.{metric}"), f"≤ {bound:g}",
                  *(_cell(c, sc.name, ch.signal, metric, bound, margin=True)
                    + (_worst_at(c, sc.name, ch) if METRICS[metric].envelope else "")
                    for c in comparison.controllers))
                 for sc in comparison.scenarios for ch in sc.signals
                 for metric, bound in ch.bounds.items())
    rows += _frequency_rows(comparison)
    if not rows:
        return []
    return [Heading(2, "Constraints"),
            Paragraph("Each constraint's value, whether it is met, and its margin (bound "
                      "minus value, in the metric's unit; negative: violated)"
                      + ("; for an envelope, the time of its largest excess."
                         if any(ch.envelope for sc in comparison.scenarios for ch in sc.signals)
                         else ".")),
            Table(("Constraint", "Bound", *(literal(c.label) for c in comparison.controllers)),
                  rows)]


#: The margins table's rows: label, and the cell of a loop's recorded margins.
_MARGIN_ROWS: tuple[tuple[str, Callable[[LoopMarginRecord], str]], ...] = (
    ("Gain margin (dB)", lambda m: _crossing(m.gain_margin_db, m.phase_crossover)),
    ("at the phase crossover (rad/s)", lambda m: _crossing(m.phase_crossover,
                                                           m.phase_crossover, "none")),
    ("Phase margin (°)", lambda m: _crossing(m.phase_margin_deg, m.gain_crossover)),
    ("at the gain crossover (rad/s)", lambda m: _crossing(m.gain_crossover, m.gain_crossover,
                                                          "none")),
    ("Disk margin α", lambda m: format_value(m.disk_margin)),
    ("Ms = max |S|", lambda m: format_value(m.peak_sensitivity)),
    ("Mt = max |T|", lambda m: format_value(m.peak_complementary)),
    ("Bandwidth, reference to measurement (rad/s)",
     lambda m: "none below π/dt" if math.isnan(m.bandwidth) else format_value(m.bandwidth)),
    ("Poles of L outside the unit circle", lambda m: str(m.open_loop_unstable)),
)


def _crossing(value: float, crossover: float, none: str = "∞") -> str:
    """A margin or crossover frequency; ``none`` when the loop never crosses (nan)."""
    return none if math.isnan(crossover) else format_value(value)


def _margins_blocks(comparison: Comparison) -> list[Block]:
    """The loops' margins side by side, a column per controller, and per loop its Bode
    and Nyquist figures."""
    controllers = comparison.controllers
    recorded = [c.summary.frequency for c in controllers]
    if all(f is None for f in recorded):
        return []
    loops = list(dict.fromkeys([loop for c in controllers for loop in c.summary.loops]
                               + [m.loop for f in recorded if f is not None for m in f.loops]))
    rows = []
    for loop in loops:
        for label, cell in _MARGIN_ROWS:
            cells = []
            for c, f in zip(controllers, recorded):
                found = [m for m in f.loops if m.loop == loop] if f is not None else []
                if found:
                    cells.append(cell(found[0]))
                elif f is not None and f.reason is not None and loop in c.summary.loops:
                    cells.append(literal(f.reason))
                else:
                    cells.append("not recorded" if f is None and loop in c.summary.loops
                                 else "")
            rows.append((literal(loop), label, *cells))
    out: list[Block] = [
        Heading(2, "Margins"),
        Paragraph("Each PID loop of each controller on the plant linearised at the spec's "
                  "`stability.state`, broken at the loop's output with the other loops "
                  "closed (L = C G): the gain and phase margins at their crossovers, the "
                  "balanced disk margin, the peaks of the sensitivity S = 1/(1 + L) and of "
                  "T = L/(1 + L), and the -3 dB bandwidth of the closed loop from the loop's "
                  "reference to its measurement. An unstable closed loop has no margins; a "
                  "fuzzy loop has no transfer function."),
        Table(("Loop", "Quantity", *(literal(c.label) for c in controllers)), tuple(rows))]
    names = plots.frequency_loops(comparison)
    for loop, stem in zip(names, file_stems(names)):
        out += [Figure(f"bode_{stem}", f"Loop {literal(loop)}: Bode magnitude and phase of L "
                       "(bars: the gain margin at the phase crossover, the phase margin at "
                       "the gain crossover), |S| and |T|, and the closed loop from the "
                       "reference (dot: its -3 dB bandwidth), a colour per controller.",
                       functools.partial(plots.png, plots.bode, comparison, loop)),
                Figure(f"nyquist_{stem}", f"Loop {literal(loop)}: Nyquist curve of L with the "
                       "unit circle and -1; dotted, the circle of radius 1/Ms around -1 each "
                       "controller's curve touches.",
                       functools.partial(plots.png, plots.nyquist, comparison, loop))]
    return out


def _frequency_rows(comparison: Comparison) -> tuple[tuple[str, ...], ...]:
    """The ``frequency:`` constraints' rows (scenario ``frequency`` in the records: the loop
    as the signal, ``<quantity>.min`` or ``.max`` as the metric), from each controller's
    recorded constraints; ``undefined`` where its closed loop is unstable."""
    found: dict[tuple[str, str], dict[str, ConstraintResult]] = {}
    for c in comparison.controllers:
        for k in c.summary.evaluation.constraints:
            if k.scenario == "frequency":
                found.setdefault((k.signal, k.metric), {})[c.label] = k
    rows = []
    for (loop, metric), by_label in found.items():
        bound = next(iter(by_label.values())).bound
        side = "≥" if metric.endswith(".min") else "≤"
        cells = []
        for c in comparison.controllers:
            k = by_label.get(c.label)
            if k is None:
                cells.append("")
            elif math.isnan(k.value):
                cells.append("undefined ✗")
            else:
                text = format_value(k.value) + (" ✓" if k.passed else " ✗")
                cells.append(text + (f" ({k.margin + 0.0:+.3g})" if math.isfinite(k.margin)
                                     else ""))
        rows.append((literal(f"frequency.{loop}.{metric}"), f"{side} {bound:g}", *cells))
    return tuple(rows)


def _robust_blocks(comparison: Comparison) -> list[Block]:
    """Per run that ``tuner robust RUN`` checked: its fractions and figures (``robust.json``,
    ``figures/robust_*.png``)."""
    out: list[Block] = []
    several = len(comparison.runs) > 1
    for index, run in enumerate(comparison.runs):
        record = run.robust
        if record is None:
            continue
        checked = record["controllers"]
        met = {c["label"]: {f"{k['scenario']}.{k['signal']}.{k['metric']}": k["fraction_met"]
                            for k in c["constraints"]} for c in checked}
        names = list(met[checked[-1]["label"]])
        uncertain = ", ".join(f"`{literal(n)}`" for n in record["parameters"])
        out += [Heading(2, f"Robustness on {record['samples']} sampled plants"
                           + _of(comparison, run)),
                Paragraph(f"From `tuner robust`: each controller on plants drawn from the "
                          f"spec's uncertainty ({uncertain}; seed {record['seed']}). A sample "
                          "on which the plant falls meets no constraint; the worst cases are "
                          "in `robust.md`."),
                Table(("Controller", "Samples meeting every constraint",
                       "Samples where it falls"),
                      tuple((literal(c["label"]), percent(c["fraction_feasible"]),
                             percent(c["fraction_fell"])) for c in checked)),
                Table(("Constraint met on", *(literal(c["label"]) for c in checked)),
                      tuple((literal(name), *(percent(met[c["label"]][name])
                                     if name in met[c["label"]] else "" for c in checked))
                            for name in names))]
        for name, caption in (("robust_metrics", "Constraint values over the sampled plants "
                               "(dashed: the bound; falls left out)."),
                              ("robust_parameters", "Worst relative margin of each sample "
                               "against each uncertain parameter (x: falls).")):
            png = run.path / "figures" / f"{name}.png"
            if png.is_file():
                out.append(Figure(f"{name}_{index}" if several else name, caption,
                                  png.read_bytes))
    return out


def percent(fraction: float) -> str:
    """A fraction as a percentage with one decimal: ``57.0 %``."""
    return f"{100 * fraction:.1f} %"


def _fuzzy_blocks(comparison: Comparison) -> list[Block]:
    out: list[Block] = []
    loops = list(comparison.fuzzy_versions())
    for loop, stem in zip(loops, file_stems(loops)):
        out += [Heading(2, f"Fuzzy loop `{literal(loop)}`"),
                Figure(f"sets_{stem}", f"Membership functions of {literal(loop)}'s e, de and "
                       "output on their normalised universes [-1, 1], solid in each "
                       "controller's colour; dashed: where the search started (grey, or in "
                       "the colour of the controller whose sets are the same).",
                       functools.partial(plots.png, plots.memberships, comparison, loop)),
                Figure(f"rules_{stem}", f"Rule tables of {literal(loop)}: the output set fired "
                       "for each set of e (columns) and de (rows); blank: no rule.",
                       functools.partial(plots.png, plots.rules, comparison, loop))]
    return out


def _gains_table(controllers: tuple[ControllerRecord, ...]) -> list[Block]:
    ranges: dict[str, SearchRange] = {}
    for c in controllers:  # the last (tuned) controller's search ranges win
        ranges.update(c.summary.search_ranges)
    gains = [c.summary.evaluation.gains for c in controllers]
    names = [n for n in dict.fromkeys(n for g in gains for n in g) if ".rule." not in n]
    rows = []
    for name in names:
        p = ranges.get(name)
        span = f"[{p.low:g}, {p.high:g}]" + (" log" if p.log else "") if p else "fixed"
        cells = [format_value(g[name]) if name in g else "" for g in gains]
        rows.append((literal(name), span, *cells))
    out: list[Block] = [Heading(2, "Parameters"),
                        Table(("Parameter", "Search range",
                               *(literal(c.label) for c in controllers)),
                              tuple(rows))]
    if any(".rule." in n for g in gains for n in g):
        out.append(Paragraph("Rule consequents are shown as the rule tables above."))
    return out
