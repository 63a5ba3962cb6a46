"""report.html: self-contained (inline CSS, base64 pictures, replay players with their data
inline), complete."""

from __future__ import annotations

import base64
import io
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from PIL import Image

from arena.replay import Replay
from arena.replay_html import PLAYER_SCRIPT
from tournaments import config as C
from tournaments.pipeline import run_tournament
from tournaments.report import write_report

TINY = """
name: report-test
tracks: {training: [oval], heldout: [classic]}
generalist: {population: 4, generations: 2, trials: 1, steps: 40, finalists: 1,
             selection_trials: 1}
specialists: {population: 4, generations: 1, trials: 1, steps: 40, finalists: 1,
              selection_trials: 1}
evaluation: {trials: 2, steps: 40}
races: {laps: 1, steps_per_lap: 40, qualifying_steps: 40, heat_size: 3}
standings: {bootstrap: 5}
report: {replay_every: 8, replay_scale: 0.3}
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "t"
    run_tournament(C.parse(TINY, "t.yaml"), out, progress=False)
    return out


class _Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.sources: list[str] = []
        self.links: list[str] = []
        self.errors: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "img":
            self.sources.append(a.get("src") or "")
            return
        if tag in ("meta", "br", "input"):
            return
        if tag in ("link", "iframe") or "href" in a or (tag == "script" and "src" in a):
            self.links.append(tag)
        self.stack.append(tag)

    def handle_endtag(self, tag: str) -> None:
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(tag)
        else:
            self.stack.pop()


def test_the_report_is_one_self_contained_file(folder: Path):
    page = (folder / "report.html").read_text(encoding="utf-8")
    tags = _Tags()
    tags.feed(page)
    assert tags.errors == [] and tags.stack == []
    assert tags.links == []  # nothing fetched from elsewhere: no links, scripts, stylesheets
    assert "<style>" in page and "http://" not in page and "https://" not in page
    kinds = []
    for src in tags.sources:
        m = re.fullmatch(r"data:image/(png);base64,([A-Za-z0-9+/=]+)", src)
        assert m, src[:60]
        picture = Image.open(io.BytesIO(base64.b64decode(m[2])))
        kinds.append((m[1], getattr(picture, "n_frames", 1)))
    assert ("png", 1) in kinds
    # One replay player per raced track, its data inline, and the players' script once.
    players = re.findall(r'<script type="application/json">(.*?)</script>', page, re.S)
    assert len(players) == 2 and page.count('<div class="racearena-replay">') == 2
    for text, track in zip(players, ("oval", "classic"), strict=True):
        data = json.loads(text)
        replay = Replay.load(folder / "replays" / f"{track}.npz")
        assert data["track"] == track and data["drivers"] == replay.drivers
        assert data["steps"][-1] == replay.steps and data["steps"][1] == 8
        assert data["picture"].startswith("data:image/png;base64,")
    assert page.count(PLAYER_SCRIPT) == 1


def test_the_report_shows_standings_evaluation_and_tracks(folder: Path):
    page = (folder / "report.html").read_text(encoding="utf-8")
    standings = json.loads((folder / "standings.json").read_text())
    for row in standings["entrants"]:
        assert f">{row['name']}</td>" in page
    for heading in ("What it shows", "Standings", "Generalist versus specialists", "Fitness",
                    "Tracks and races"):
        assert f"<h2>{heading}</h2>" in page
    assert "<h3>oval</h3>" in page and "<h3>classic</h3>" in page
    assert "classic (held out)" in page
    held = json.loads((folder / "evaluation.json").read_text())["heldout"]["classic"]
    assert f"all, best {held['specialist_best']['mean']:.2f}</span>" in page
    assert "generalist fitness" in page and "specialist fitness" in page
    assert "<th>sigma</th>" in page and "<th>finish rate (%)</th>" in page
    assert "ordered by the ordinal, mu - 3 sigma" in page
    assert "training tracks: oval<br>held-out tracks: classic<br>" in page
    meets = json.loads((folder / "races" / "oval.json").read_text())["schedule"]
    assert f"every pair of entrants meets at least {meets['fewest_meetings']} times." in page
    first, second = (row["name"] for row in standings["entrants"][:2])
    pair = standings["head_to_head"][first][second]
    assert "<h3>Head to head</h3>" in page
    assert (f"<td class='name'>{first}</td><td>-</td><td>{pair['ahead']}/{pair['met']}</td>"
            in page)


def test_a_replay_says_which_race_it_is_and_how_it_ended(folder: Path):
    """The caption of a track's replay gives its heat, its grid and the finishing order of
    the race recorded (``races/<track>.json``), not just the track."""
    page = (folder / "report.html").read_text(encoding="utf-8")
    races = json.loads((folder / "races" / "oval.json").read_text())
    race = races["races"][races["recorded"]]
    order = sorted(race["results"], key=lambda r: r["rank"])
    first = order[0]
    how = ("no finish" if first["finish_step"] is None
           else f"finished at step {first['finish_step']}")
    assert (f"<figcaption>Heat {race['heat'] + 1} on oval, grid {race['grid_mode']}: "
            f"1 {first['driver']} ({how}), ") in page
    caption = page.split(f"Heat {race['heat'] + 1} on oval")[1].split("</figcaption>")[0]
    assert [part.split(" ")[1] for part in caption.split(": ", 1)[1].split(", ")] == [
        r["driver"] for r in order]


def test_the_report_says_once_for_one_meeting(folder: Path, tmp_path: Path):
    import shutil

    copy = tmp_path / "t"
    shutil.copytree(folder, copy)
    path = copy / "races" / "oval.json"
    races = json.loads(path.read_text())
    races["schedule"].update(races=1, fewest_meetings=1)
    path.write_text(json.dumps(races))
    page = write_report(copy).read_text(encoding="utf-8")
    assert "1 race; every pair of entrants meets at least once." in page
    assert "1 times" not in page and "1 races" not in page


def test_the_report_names_tracks_whose_starts_are_all_the_pole(folder: Path, tmp_path: Path):
    import shutil

    page = (folder / "report.html").read_text(encoding="utf-8")
    assert "no randomize ranges" not in page
    copy = tmp_path / "t"
    shutil.copytree(folder, copy)
    path = copy / "evaluation.json"
    evaluation = json.loads(path.read_text())
    for names, line in ((["oval"], "Starts: oval gives no randomize ranges: every start there "
                                   "is the pole, so its trials repeat one start."),
                        (["oval", "classic"], "Starts: oval, classic give no randomize ranges: "
                                              "every start there is the pole, so their trials "
                                              "repeat one start.")):
        evaluation["fixed_start_tracks"] = names
        path.write_text(json.dumps(evaluation))
        assert line in write_report(copy).read_text(encoding="utf-8")


def test_the_report_can_be_rebuilt_and_copes_with_missing_stages(folder: Path, tmp_path: Path):
    before = write_report(folder).read_bytes()
    assert write_report(folder).read_bytes() == before
    picture = next((folder / "plots").glob("track-*.png"))
    whole = picture.read_bytes()
    picture.write_bytes(whole[:3000])  # a damaged picture is drawn again, not embedded
    assert write_report(folder).read_bytes() == before and picture.read_bytes() == whole
    partial = tmp_path / "partial"
    run_tournament(C.parse(TINY, "t.yaml"), partial, progress=False, stop_after="evaluation")
    page = write_report(partial).read_text(encoding="utf-8")
    assert "No standings yet." in page and "Generalist versus specialists" in page


def test_a_folder_that_holds_no_tournament_is_refused_and_left_as_it_was(tmp_path: Path):
    missing = tmp_path / "nothere"
    with pytest.raises(ValueError, match="nothere: not a tournament folder"):
        write_report(missing)
    assert not missing.exists()
    run = tmp_path / "run"  # an evolve run's folder: its config.json is a RunConfig
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"kind": "sensor", "generations": 3}))
    with pytest.raises(ValueError, match="run: not a tournament folder"):
        write_report(run)
    assert sorted(p.name for p in run.iterdir()) == ["config.json"]


def test_claims_without_controls_or_held_out_tracks_are_not_tested(tmp_path: Path):
    out = tmp_path / "t"
    text = TINY.replace("selection_trials: 1}\nevaluation", "selection_trials: 1,\n"
                        "              scratch: false}\nevaluation")
    run_tournament(C.parse(text, "t.yaml"), out, progress=False)
    claims = json.loads((out / "evaluation.json").read_text())["claims"]
    beats = claims["generalist_beats_scratch_on_heldout"]
    assert beats == {"tracks": {}, "margins": {}, "within_noise": [], "holds": None,
                     "not_tested": "no from-scratch controls"}
    assert claims["generalist_laps_on_heldout"]["holds"] in (True, False)
    assert json.loads((out / "summary.json").read_text())["claims"] == claims
    page = (out / "report.html").read_text(encoding="utf-8")
    assert ("The generalist beats the from-scratch specialists on the held-out tracks &mdash; "
            "<span class='muted'>not tested (no from-scratch controls)</span>") in page
    # the held-out row's from-scratch cell is empty, not "- all"
    assert "- <span class='muted'>all" not in page and "classic (held out)" in page


def test_claims_without_held_out_tracks_are_not_tested():
    from tournaments.stages.evaluation import claims

    s = {"mean": 1.0, "sem": 0.1, "completed": 1.0}
    result = claims({"oval": {"generalist": s, "specialist": {**s, "mean": 2.0}}}, {})
    assert result["specialist_beats_generalist"]["holds"] is True
    for key in ("generalist_beats_scratch_on_heldout", "generalist_laps_on_heldout"):
        assert result[key]["holds"] is None
        assert result[key]["not_tested"] == "no held-out tracks"
    page = _claims_html({"claims": result, "tracks": {"oval": {}}})
    assert page.count("not tested (no held-out tracks)") == 2 and "does not hold" not in page


def test_the_first_claim_names_the_tracks_where_it_fails():
    from tournaments.stages.evaluation import claims

    s = {"mean": 1.0, "sem": 0.1, "completed": 1.0}
    better, worse = {**s, "mean": 2.0}, {**s, "mean": 0.5}
    training = {"oval": {"generalist": s, "specialist": better},
                "classic": {"generalist": s, "specialist": worse},
                "twisty": {"generalist": s, "specialist": worse}}
    page = _claims_html({"claims": claims(training, {}), "tracks": training})
    assert "1 of 3 (33%; not on classic, twisty) &mdash; <span class='no'>does not hold" in page


def test_claims_give_their_margins_and_name_those_within_the_noise():
    from tournaments.stages.evaluation import claims

    def s(mean: float, sem: float) -> dict[str, float]:
        return {"mean": mean, "sem": sem, "completed": 1.0}

    training = {"oval": {"generalist": s(1.0, 0.03), "specialist": s(1.5, 0.04)},  # 0.5 +- 0.05
                "twisty": {"generalist": s(1.0, 0.3), "specialist": s(1.5, 0.4)}}  # 0.5 +- 0.5
    heldout = {"slalom": {"generalist": s(0.44, 0.133), "scratch": s(0.43, 0.198)}}
    result = claims(training, heldout)
    first = result["specialist_beats_generalist"]
    assert first["holds"] is True and first["within_noise"] == ["twisty"]
    assert first["margins"]["oval"] == {"difference": 0.5, "sem": pytest.approx(0.05)}
    second = result["generalist_beats_scratch_on_heldout"]
    assert second["holds"] is True and second["within_noise"] == ["slalom"]
    assert second["margins"]["slalom"]["difference"] == pytest.approx(0.01)
    assert second["margins"]["slalom"]["sem"] == pytest.approx(0.2385, abs=1e-4)
    page = _claims_html({"claims": result, "tracks": training,
                         "generalist_trained_on": ["oval"]})
    assert ("2 of 2 (100%; the generalist trained on 1 of the 2 (oval), never on the others) "
            "&mdash; <span class='ok'>holds</span> <span class='muted'>(within two standard "
            "errors on twisty +0.50 &plusmn; 0.50: as much this seed's chance as a finding)"
            "</span>") in page
    assert "slalom +0.01 &plusmn; 0.24" in page


def test_identical_drivers_ratings_measure_the_noise():
    from tournaments.ratings import same_drivers_note

    data = {"entrants": [{"name": "specialist-chicane", "mu": 29.0},
                         {"name": "scripted", "mu": 25.0},
                         {"name": "generalist", "mu": 20.3},
                         {"name": "specialist-twisty", "mu": 22.41}]}
    note = same_drivers_note(data, ["generalist", "specialist-chicane", "specialist-twisty"])
    assert note is not None and note.startswith(
        "Drivers alike: specialist-chicane and specialist-twisty drive as the generalist (the "
        "final selection kept it): their ratings, mu 20.30 to 29.00, differ by the races' "
        "chance alone")
    assert same_drivers_note(data, ["generalist"]) is None
    assert same_drivers_note(data, ["generalist", "specialist-oval"]) is None  # not racing


def _claims_html(evaluation: dict[str, object]) -> str:
    from tournaments.report import _claims

    return _claims(evaluation)


def test_the_header_names_tracks_as_the_tables_do_with_their_files():
    from tournaments.report import _facts

    config = {"tracks": {"training": ["oval", "/runs/gen7.yaml"], "heldout": []},
              "generalist": {"population": 4, "generations": 1, "trials": 1, "steps": 40}}
    names = {"oval": "oval", "/runs/gen7.yaml": "generated-7"}
    page = _facts(config, None, names)
    assert "training tracks: oval, generated-7 (/runs/gen7.yaml)<br>" in page
    assert "held-out tracks: none<br>" in page
    assert "population 4 x 1 generation, random starts 1 per track, trials of 40 steps" in page


def test_a_negative_zero_reads_as_zero():
    from tournaments.report import _evaluation_table

    s = {"mean": -0.001, "sem": 0.1, "completed": 0.0}
    page = _evaluation_table({"tracks": {"oval": {"generalist": s}}, "heldout": {},
                              "trials": 2, "steps": 40})
    assert "<td>0.00 &plusmn; 0.10</td>" in page and "-0.00" not in page
    assert "over 2 random starts of 40 steps" in page


def test_the_standings_notes_keep_names_as_spelled_and_name_the_saved_drivers(tmp_path: Path):
    """standings.md and the report give the same notes: drivers alike and saved drivers."""
    from tournaments.report import _standings_notes
    from tournaments.stages.common import BUILT_IN, Log, TrackSet
    from tournaments.stages.races import standings_stage

    ts = TrackSet(entries=("oval",), names=("oval",), training=("oval",), heldout=(),
                  raced=("oval",), checkpoints={"oval": 10}, start_slots={"oval": 4})
    names = ["generalist", "specialist-oval", "best", "scripted"]
    results = [{"driver": n, "rank": k + 1, "progress": 10.0 - k, "finish_step": None,
                "wall_hits": 0, "car_hits": 0} for k, n in enumerate(names)]
    sources = {"generalist": "drivers/generalist.json",
               "specialist-oval": "drivers/specialist-oval.json",
               "best": "/runs/e1/best.json", "scripted": BUILT_IN}
    evaluation = {"unchanged_specialists": ["oval"]}
    (tmp_path / "evaluation.json").write_text(json.dumps(evaluation))
    config = C.parse("tracks: {training: [oval], heldout: []}\nstandings: {bootstrap: 0}",
                     "t.yaml")
    data = standings_stage(config, ts, tmp_path, Log(False), names,
                           [{"track": "oval", "races": [{"results": results}]}], sources)
    text = (tmp_path / "standings.md").read_text()
    alike = "Drivers alike: specialist-oval drives as the generalist (the final selection"
    assert alike in text and "Specialist-oval" not in text
    assert "\nSaved drivers: `best`: /runs/e1/best.json\n\n## Head to head\n" in text
    assert text.splitlines()[2].startswith("1 race on 1 track; rating: ")
    page = _standings_notes(json.loads((tmp_path / "standings.json").read_text()), evaluation)
    assert alike in page and "Specialist-oval" not in page
    assert "<p class='muted'>Saved drivers: best: /runs/e1/best.json</p>" in page
    assert "<p class='muted'>1 race on 1 track; rating: " in page
    assert [r["name"] for r in data["entrants"]] == names  # in the order they finished
