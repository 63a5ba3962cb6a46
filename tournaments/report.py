"""``report.html``: one self-contained page of a tournament that opens offline.

Everything is inside the file: the CSS inline, pictures as base64 PNG, and per track a player
of a recorded race (:mod:`arena.replay_html`: the recorded states and the track's picture, drawn
on a canvas with play, pause, a step slider and speeds). It shows what the tournament showed:
the claims checked against the evaluation, the standings with their intervals, the generalist
versus the specialists and the controls per track, the fitness curves, and per track its
picture, the qualifying order and a race.

The page is built from the tournament's folder alone (``config.json``, ``evaluation.json``,
``standings.json``, ``races/``, ``replays/``, the evolution histories), so it can be rebuilt
at any time with :func:`write_report`. Its pictures are written next to it in ``plots/``.
"""

from __future__ import annotations

import base64
import csv
import html
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import tracks as tracks_lib
from arena.replay import Replay
from arena.replay_html import PLAYER_CSS, PLAYER_SCRIPT, player
from tournaments import config as config_lib
from tournaments.errors import UserError
from tournaments.ratings import (
    HEAD_TO_HEAD_NOTE,
    STANDINGS_COLUMNS,
    head_to_head_cells,
    same_drivers_note,
    standings_cells,
    standings_note,
)
from tournaments.stages.common import (
    CONFIG_FILE,
    EVALUATION_FILE,
    GENERALIST,
    HISTORY,
    REPORT_FILE,
    STAGE_HISTORY_COLUMNS,
    STANDINGS_FILE,
    SUMMARY_FILE,
    drivers_alike,
    fixed_starts_note,
    read_json,
    saved_drivers_note,
)
from tournaments.wording import fixed, plural
from tracks.atomic import write_text_atomic

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { border-bottom: 2px solid #c81e3c; padding-bottom: .2em;
                             margin-top: 2em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f2f2f2; } td.name, th.name { text-align: left; }
tr.best td { font-weight: 600; }
.ok { color: #14864a; font-weight: 600; } .no { color: #c81e3c; font-weight: 600; }
.muted { color: #777; font-size: .85em; }
.track { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start;
         margin-bottom: 1.5em; }
img { max-width: 100%; border: 1px solid #ddd; }
figure { margin: 0; } figcaption { font-size: .8em; color: #555; }
"""


def _esc(value: Any) -> str:
    return html.escape(str(value))


def _b64(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _img(path: Path, alt: str, mime: str = "image/png") -> str:
    return f'<img alt="{_esc(alt)}" src="{_b64(path.read_bytes(), mime)}">'


def _read(path: Path) -> Any:
    """The JSON of one of the tournament's files (None when missing).

    Raises:
        UserError: a damaged file, naming it.
    """
    return read_json(path) if path.is_file() else None


def _stat(s: Mapping[str, Any] | None) -> str:
    if not s:
        return "-"
    return f"{fixed(s['mean'], 2)} &plusmn; {fixed(s['sem'], 2)}"


def _history(path: Path) -> np.ndarray:
    """(generations, columns) of an evolution's ``history.csv`` (:data:`STAGE_HISTORY_COLUMNS`).

    Raises:
        UserError: a missing file, or one without that header and a generation or more.
    """
    damaged = f"{path}: not a history file of {len(STAGE_HISTORY_COLUMNS)} numbers a row"
    if not path.is_file():
        raise UserError(f"{path}: missing, though its run finished; a damaged tournament file")
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    if not rows or tuple(rows[0]) != STAGE_HISTORY_COLUMNS or len(rows) < 2:
        raise UserError(f"{damaged} under the header {','.join(STAGE_HISTORY_COLUMNS)}; a damaged "
                        "tournament file")
    try:
        return np.array([[float(v) for v in r] for r in rows[1:]],
                        dtype=np.float64).reshape(-1, len(STAGE_HISTORY_COLUMNS))
    except ValueError:
        raise UserError(f"{damaged}; a damaged tournament file") from None


def _mark(claim: Mapping[str, Any]) -> str:
    """A claim's verdict: holds, does not hold, or not tested (and why)."""
    if claim["holds"] is None:
        why = claim.get("not_tested")
        return f"<span class='muted'>not tested{f' ({_esc(why)})' if why else ''}</span>"
    if claim["holds"]:
        return "<span class='ok'>holds</span>"
    return "<span class='no'>does not hold</span>"


def _claims(evaluation: Mapping[str, Any] | None) -> str:
    if not evaluation:
        return "<p class='muted'>No evaluation yet.</p>"
    c = evaluation["claims"]
    s = c["specialist_beats_generalist"]
    g = c["generalist_beats_scratch_on_heldout"]
    laps = c["generalist_laps_on_heldout"]
    frac = "-" if s["fraction"] is None else f"{100 * s['fraction']:.0f}%"
    beaten = [t for t, r in evaluation["tracks"].items()
              if "specialist" in r and t not in s["tracks"]]
    where = f"; not on {', '.join(map(_esc, beaten))}" if beaten else ""
    training = list(evaluation["tracks"])
    trained = evaluation.get("generalist_trained_on", training)
    if len(trained) < len(training):
        where += (f"; the generalist trained on {len(trained)} of the {len(training)} "
                  f"({', '.join(map(_esc, trained))}), never on the others")
    items = [
        f"Each specialist beats the generalist on its own track on at least 75% of the tracks: "
        f"{len(s['tracks'])} of {s['of']} ({frac}{where}) &mdash; {_mark(s)}{_noise(s)}",
        "The generalist beats the from-scratch specialists on the held-out tracks"
        + "".join(f"{': ' if k == 0 else ', '}{_esc(t)} {'yes' if v else 'no'}"
                  for k, (t, v) in enumerate(g["tracks"].items()))
        + f" &mdash; {_mark(g)}{_noise(g)}",
        "The generalist drives laps on the held-out tracks, which it never trained on"
        + "".join(f"{': ' if k == 0 else ', '}{_esc(t)} {fixed(v, 2)} laps (a full lap in "
                  f"{100 * laps.get('completed', {}).get(t, 0.0):.0f}% of the starts)"
                  for k, (t, v) in enumerate(laps["laps"].items()))
        + f" &mdash; {_mark(laps)}",
    ]
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _noise(claim: Mapping[str, Any]) -> str:
    """Which of a claim's comparisons lie within two standard errors (none: empty)."""
    close = [(t, claim["margins"][t]) for t in claim.get("within_noise", [])]
    if claim["holds"] is None or not close:
        return ""
    shown = ", ".join(f"{_esc(t)} {fixed(m['difference'], 2, sign=True)} &plusmn; "
                      f"{fixed(m['sem'], 2)}"
                      for t, m in close)
    return (f" <span class='muted'>(within two standard errors on {shown}: as much this "
            "seed's chance as a finding)</span>")


def _evaluation_table(evaluation: Mapping[str, Any] | None) -> str:
    if not evaluation:
        return ""
    rows = ["<tr><th class='name'>track</th><th>generalist</th><th>specialist</th>"
            "<th>from scratch</th></tr>"]
    unchanged = evaluation.get("unchanged_specialists", [])
    for t, r in evaluation["tracks"].items():
        same = " <span class='muted'>the generalist, unchanged*</span>" if t in unchanged else ""
        rows.append(f"<tr><td class='name'>{_esc(t)}</td><td>{_stat(r['generalist'])}</td>"
                    f"<td>{_stat(r.get('specialist'))}{same}</td>"
                    f"<td>{_stat(r.get('scratch'))}</td></tr>")
    def pooled(r: Mapping[str, Any], key: str) -> str:
        if r.get(key) is None:  # no such drivers (no from-scratch controls)
            return "-"
        best = r.get(f"{key}_best")
        tail = f", best {fixed(best['mean'], 2)}" if best else ""
        return f"{_stat(r.get(key))} <span class='muted'>all{tail}</span>"

    for t, r in evaluation["heldout"].items():
        rows.append(f"<tr><td class='name'>{_esc(t)} (held out)</td>"
                    f"<td>{_stat(r['generalist'])}</td><td>{pooled(r, 'specialist')}</td>"
                    f"<td>{pooled(r, 'scratch')}</td></tr>")
    note = (f"<p class='muted'>Mean laps &plusmn; standard error over "
            f"{plural(evaluation['trials'], 'random start')} of "
            f"{plural(evaluation['steps'], 'step')} (the same starts for every driver). "
            "On a training track: that track's specialist and from-scratch specialist; on a "
            "held-out track: every specialist and every from-scratch specialist pooled (the "
            "standard error over their means), and the best single one's mean.</p>")
    if unchanged:
        note += ("<p class='muted'>* The final selection of the specialist of "
                 f"{', '.join(map(_esc, unchanged))} kept the generalist it started from: no "
                 "evolved candidate did better on the selection's starts, so the two drive "
                 "alike and their figures are the same.</p>")
    fixed_tracks = evaluation.get("fixed_start_tracks", [])
    if fixed_tracks:
        note += f"<p class='muted'>Starts: {_esc(fixed_starts_note(fixed_tracks))}.</p>"
    return "<table>" + "".join(rows) + "</table>" + note


def _standings_table(data: Mapping[str, Any] | None,
                     evaluation: Mapping[str, Any] | None) -> str:
    if not data:
        return "<p class='muted'>No standings yet.</p>"
    name = STANDINGS_COLUMNS.index("entrant")
    rows = ["<tr>" + "".join(f"<th class='name'>{h}</th>" if k == name else f"<th>{h}</th>"
                             for k, h in enumerate(STANDINGS_COLUMNS)) + "</tr>"]
    for r in data["entrants"]:
        cells = []
        for k, (value, band) in enumerate(standings_cells(r)):
            text = _esc(value) + (f" <span class='muted'>{band}</span>" if band else "")
            cells.append(f"<td class='name'>{text}</td>" if k == name else f"<td>{text}</td>")
        best = " class='best'" if r["place"] == 1 else ""
        rows.append(f"<tr{best}>" + "".join(cells) + "</tr>")
    return ("<table>" + "".join(rows) + "</table>" + _standings_notes(data, evaluation)
            + _head_to_head_table(data))


def _head_to_head_table(data: Mapping[str, Any]) -> str:
    """Who finished ahead of whom (:func:`tournaments.ratings.head_to_head_cells`), or
    nothing for standings without it."""
    table = head_to_head_cells(data)
    if not table:
        return ""
    rows = ["<tr>" + "".join(f"<th class='name'>{h}</th>" if k == 1 else f"<th>{h}</th>"
                             for k, h in enumerate(table[0])) + "</tr>"]
    for row in table[1:]:
        rows.append("<tr>" + "".join(f"<td class='name'>{_esc(c)}</td>" if k == 1
                                     else f"<td>{_esc(c)}</td>" for k, c in enumerate(row))
                    + "</tr>")
    return (f"<h3>Head to head</h3><table>{''.join(rows)}</table>"
            f"<p class='muted'>{_esc(HEAD_TO_HEAD_NOTE)}.</p>")


def _standings_notes(data: Mapping[str, Any], evaluation: Mapping[str, Any] | None) -> str:
    """The paragraphs under the standings table: what its columns and brackets are, the
    ratings of drivers alike, and the files the saved drivers came from."""
    notes = [standings_note(data)]
    alike = same_drivers_note(data, drivers_alike(evaluation))
    if alike is not None:
        notes.append(f"{alike}.")
    saved = saved_drivers_note(data.get("drivers") or {}, code=str)
    if saved is not None:  # no full stop after a file's path
        notes.append(saved)
    return "".join(f"<p class='muted'>{_esc(n)}</p>" for n in notes)


def _generalist_plot(history: np.ndarray, path: Path) -> Path:
    """Best and mean laps per generation, a dashed line where a track was added."""
    from matplotlib.figure import Figure

    from tournaments.plots import save_figure

    fig = Figure(figsize=(6.4, 3.4))
    ax = fig.subplots()
    ax.plot(history[:, 0], history[:, 2], color="#c81e3c", label="best")
    ax.plot(history[:, 0], history[:, 3], color="#1e6ec8", label="mean")
    span = max(float(history[-1, 0] - history[0, 0]), 1.0)
    last, row = -np.inf, 0  # labels within 4% of the width of each other go a row lower
    for g, now, before in zip(history[1:, 0], history[1:, 1], history[:-1, 1], strict=True):
        if now != before:
            ax.axvline(g, color="#888", linestyle="--", linewidth=0.8)
            row = row + 1 if g - last < 0.04 * span else 0
            last = g
            ax.text(g, 1.0 - 0.07 * (row % 8), f" {int(now)}", va="top", fontsize=7,
                    color="#555", transform=ax.get_xaxis_transform(), zorder=3,
                    bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.3})  # over lines
    ax.set_xlabel("generation")
    ax.set_ylabel("laps (mean over tracks in use)")
    ax.set_title("generalist; dashed: a track added (tracks in use)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return save_figure(fig, path, dpi=100, tight=True)


def _specialists_plot(curves: Mapping[str, np.ndarray], path: Path) -> Path:
    """Best laps per generation on the own track: mean over tracks, and shaded (in the legend)
    the range from the lowest run to the highest."""
    from matplotlib.figure import Figure

    from tournaments.plots import save_figure

    fig = Figure(figsize=(8.0, 3.4))
    ax = fig.subplots()
    for (label, runs), colour in zip(curves.items(), ("#c81e3c", "#1e6ec8"), strict=False):
        gens = np.arange(runs.shape[1])
        ax.plot(gens, runs.mean(axis=0), color=colour, label=f"{label} (mean of {len(runs)})")
        ax.fill_between(gens, runs.min(axis=0), runs.max(axis=0), color=colour, alpha=0.15,
                        label=f"{label}: lowest to\nhighest run")
    ax.set_xlabel("generation")
    ax.set_ylabel("best laps on the own track")
    ax.set_title("specialists from the generalist vs from scratch", fontsize=9)
    ax.grid(alpha=0.3)
    # Beside the axes: inside, four entries would hide the curves.
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    return save_figure(fig, path, dpi=100, tight=True)


def _curves(folder: Path, plots: Path) -> str:
    """Fitness curves: the generalist's run, and the specialists against the controls."""
    parts = []
    gen = _history(folder / GENERALIST / HISTORY)
    path = _generalist_plot(gen, plots / "generalist-fitness.png")
    parts.append(f"<figure>{_img(path, 'generalist fitness')}<figcaption>Generalist: "
                 "fitness is the mean laps over the training tracks in use.</figcaption>"
                 "</figure>")
    curves: dict[str, list[np.ndarray]] = {"specialist": [], "from scratch": []}
    spec_dir = folder / "specialists"
    if spec_dir.is_dir():
        for sub in sorted(spec_dir.iterdir()):
            key = "specialist" if sub.name.startswith("specialist-") else "from scratch"
            curves[key].append(_history(sub / HISTORY)[:, 2])
    data = {}
    for k, v in curves.items():
        if v:
            n = min(len(x) for x in v)
            data[k] = np.stack([x[:n] for x in v])
    if data:
        path = _specialists_plot(data, plots / "specialists-fitness.png")
        parts.append(f"<figure>{_img(path, 'specialist fitness')}<figcaption>Specialists and "
                     "from-scratch controls: best laps per generation on their own track, the "
                     "mean over the runs (one per training track) and, shaded, the range from the "
                     "lowest run to the highest."
                     "</figcaption></figure>")
    return "".join(parts)


def _race_caption(races: Mapping[str, Any], name: str) -> str:
    """The caption of a track's replay: which race it is and how it ended (``Heat 1 on oval,
    grid qualifying: 1 specialist-oval (finished at step 237), 2 generalist (246), 3 ...``)."""
    race = races["races"][races["recorded"]]
    placed: list[str] = []
    for r in sorted(race["results"], key=lambda r: r["rank"]):
        step = r["finish_step"]
        how = "no finish" if step is None else (f"finished at step {step}" if not placed
                                                 else str(step))
        placed.append(f"{r['rank']} {_esc(r['driver'])} ({how})")
    return (f"Heat {int(race['heat']) + 1} on {_esc(name)}, grid {_esc(race['grid_mode'])}: "
            + ", ".join(placed))


def _track_section(folder: Path, name: str, entry: str, plots: Path,
                   report: config_lib.ReportConfig
                   ) -> str:
    track = tracks_lib.load(entry)
    picture = plots / f"track-{name}.png"  # drawn again each time: a tenth of a second
    tracks_lib.render_track(track, picture, scale=1.0)  # one pixel a unit: labels clear
    parts = [f"<figure>{_img(picture, name)}<figcaption>{_esc(name)}</figcaption></figure>"]
    races = _read(folder / "races" / f"{name}.json")
    replay_path = folder / "replays" / f"{name}.npz"
    if report.replays and replay_path.is_file():
        replay = Replay.load(replay_path)
        shown = player(replay, scale=report.replay_scale, every=report.replay_every,
                       fps=report.replay_fps)
        caption = _race_caption(races, name) if races else f"a race on {_esc(name)}"
        parts.append(f"<figure>{shown}<figcaption>{caption}</figcaption></figure>")
    side = ""
    if races:
        q = races["qualifying"]
        laps = {row["driver"]: row for row in q["laps"]}
        rows = ["<tr><th>grid</th><th class='name'>qualifier</th><th>lap (steps)</th></tr>"]
        for pos, driver in enumerate(q["order"], start=1):
            step = laps[driver]["finish_step"]
            rows.append(f"<tr><td>{pos}</td><td class='name'>{_esc(driver)}</td>"
                        f"<td>{step if step is not None else 'no lap'}</td></tr>")
        sched = races["schedule"]
        races_n, meets = sched["races"], sched["fewest_meetings"]
        side = (f"<div><table>{''.join(rows)}</table><p class='muted'>"
                f"{plural(races_n, 'race')}; every pair of entrants meets at least "
                f"{'once' if meets == 1 else f'{meets} times'}.</p></div>")
    return (f"<h3>{_esc(name)}</h3><div class='track'>{''.join(parts)}{side}</div>")


def write_report(folder: str | os.PathLike[str], *,
                 log: Callable[[str], None] | None = None) -> Path:
    """Build ``report.html`` from the tournament in ``folder``; returns its path.

    Raises:
        ValueError: ``folder`` holds no tournament (no ``config.json`` of one: a missing
            folder, or an ``evolve`` run's).
    """
    root = Path(folder)
    config = _read(root / CONFIG_FILE)
    if not isinstance(config, dict) or not {"tracks", "generalist", "races"} <= set(config):
        raise ValueError(f"{root}: not a tournament folder (its config.json is missing or not "
                         "a tournament's)")
    evaluation = _read(root / EVALUATION_FILE)
    standings = _read(root / STANDINGS_FILE)
    summary = _read(root / SUMMARY_FILE)
    plots = root / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    training = list(config.get("tracks", {}).get("training", []))
    heldout = list(config.get("tracks", {}).get("heldout", []))
    raced = list(config.get("races", {}).get("tracks", [])) or training + heldout
    names: dict[str, str] = {}
    for entry in [*training, *heldout, *raced]:
        names.setdefault(entry, tracks_lib.load(entry).name)
    report = config_lib.from_data({"report": config.get("report", {})},
                                  str(root / CONFIG_FILE)).report
    sections = []
    for entry in raced:
        if log is not None:
            log(f"report: {names[entry]}")
        sections.append(_track_section(root, names[entry], entry, plots, report))
    title = f"racearena tournament: {config.get('name', root.name)}"
    facts = _facts(config, summary, names)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_esc(title)}</title>
<style>{_CSS}{PLAYER_CSS}</style></head><body>
<h1>{_esc(title)}</h1>
{facts}
<h2>What it shows</h2>
{_claims(evaluation)}
<h2>Standings</h2>
{_standings_table(standings, evaluation)}
<h2>Generalist versus specialists</h2>
{_evaluation_table(evaluation)}
<h2>Fitness</h2>
{_curves(root, plots)}
<h2>Tracks and races</h2>
{''.join(sections)}
<script>{PLAYER_SCRIPT}</script>
</body></html>
"""
    return write_text_atomic(root / REPORT_FILE, page)


def _track_list(entries: list[str], names: Mapping[str, str]) -> str:
    """Tracks as the tables name them, a track file's path in brackets after its name
    (``classic, generated-7 (/runs/gen7.yaml)``); ``none`` for no tracks."""
    shown = [f"{_esc(names[e])} ({_esc(e)})" if tracks_lib.names_a_file(e) else _esc(names[e])
             for e in entries]
    return ", ".join(shown) or "none"


def _facts(config: Mapping[str, Any], summary: Mapping[str, Any] | None,
           names: Mapping[str, str]) -> str:
    """The page's header: seed, scoring, tracks (``names``: config entry -> track name), the
    evolutions' budgets and the wall time."""
    tr = config.get("tracks", {})
    g, s = config.get("generalist", {}), config.get("specialists", {})
    lines = [
        f"seed {config.get('seed')}, scoring {_esc(config.get('scoring'))}",
        "training tracks: " + _track_list(list(tr.get("training", [])), names),
        "held-out tracks: " + _track_list(list(tr.get("heldout", [])), names),
        f"generalist: {_esc(g.get('algorithm'))}, {_esc(g.get('scheme'))} scheme, population "
        f"{g.get('population')} x {plural(g.get('generations'), 'generation')}, random starts "
        f"{g.get('trials')} per track, trials of {plural(g.get('steps'), 'step')}",
        f"specialists: {_esc(s.get('algorithm'))}, population {s.get('population')} x "
        f"{plural(s.get('generations'), 'generation')}, random starts {s.get('trials')}, "
        f"trials of {plural(s.get('steps'), 'step')}",
    ]
    if summary:
        workers = int(summary["workers"])
        spent = summary["wall_seconds"] - summary["stage_seconds"].get("report", 0.0)
        where = ("one process, its compiled trials on numba's threads" if summary["backend"] ==
                 "serial" else plural(workers, 'worker'))
        lines.append(f"wall time {spent:.0f} s to the standings (this page "
                     f"aside; summary.json has the whole) on the {summary['backend']} backend "
                     f"({where})")
    return "<p class='muted'>" + "<br>".join(lines) + "</p>"


__all__ = ["REPORT_FILE", "write_report"]
