"""NASA-TLX and SUS: the instruments' scoring, paper answers, and the questions asked on a real
terminal."""

import io
import json
import os
import pty
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats

from pipeline._errors import BatchError
from pipeline._questionnaires import (
    QUESTIONNAIRE_COLUMNS,
    SUS_COLUMNS,
    TLX,
    read_answers,
    sus_score,
    tlx_raw,
)
from tests.test_cli import run


def _answers(sus: list[int], tlx: list[int]) -> dict:
    return dict(zip(SUS_COLUMNS, sus, strict=True)) | {
        c: v for (c, _), v in zip(TLX, tlx, strict=True)
    }


def test_the_scores_are_the_instruments():
    """SUS (Brooke 1996): neutral everywhere is 50, the best answers 100, the worst 0; raw TLX is
    the mean."""
    assert sus_score(_answers([3] * 10, [0] * 6)) == 50.0
    assert sus_score(_answers([5, 1] * 5, [0] * 6)) == 100.0
    assert sus_score(_answers([1, 5] * 5, [0] * 6)) == 0.0
    # Brooke's worked form
    assert sus_score(_answers([4, 2, 4, 1, 4, 2, 5, 2, 4, 3], [0] * 6)) == 77.5
    assert tlx_raw(_answers([3] * 10, [20, 40, 60, 80, 100, 0])) == 50.0


def _csv(path, rows):
    path.write_text(
        ",".join(QUESTIONNAIRE_COLUMNS) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows)
    )
    return path


def test_paper_answers_are_read_and_a_bad_one_is_one_line(tmp_path):
    good = ["P01", "spiral", 20, 10, 30, 25, 40, 5, *([4, 2] * 5)]
    rows = read_answers(_csv(tmp_path / "a.csv", [good]))
    assert rows[0]["tlx_raw"] == pytest.approx(130 / 6) and rows[0]["sus_score"] == 75.0
    assert rows[0]["source"] == "file:a.csv"
    bad = good[:4] + [33] + good[5:]  # TLX answers come in steps of 5
    with pytest.raises(
        BatchError, match=r"b.csv:3: tlx_temporal: '33' is not an answer on this scale"
    ):
        read_answers(_csv(tmp_path / "b.csv", [good, bad]))
    (tmp_path / "c.csv").write_text("participant,interface,tlx_mental\nP01,spiral,5\n")
    with pytest.raises(BatchError, match=r"c.csv:1: missing columns tlx_physical"):
        read_answers(tmp_path / "c.csv")


def test_a_person_answers_on_a_terminal_one_question_at_a_time():
    """Under a pseudo-terminal, as at the lab's laptop: a wrong answer is asked again, then
    accepted."""
    # The child waits, once it has printed the row, until the row is read: output still in the
    # terminal when the child exits can be lost, under load, before the reader sees it.
    script = (
        "import json, sys; from pipeline._questionnaires import ask; print(json.dumps(ask('P03', "
        "'direct', sys.stdin, sys.stderr)), flush=True); sys.stdin.readline()"
    )
    answers = [
        "55",
        "150",
        "30",
        "10",
        "40",
        "25",
        "70",
        "60",
        "x",
        "4",
        "2",
        "4",
        "1",
        "4",
        "2",
        "5",
        "2",
        "4",
        "3",
    ]
    pid, fd = pty.fork()
    if pid == 0:  # the child: the questionnaire on the terminal
        os.execv(sys.executable, [sys.executable, "-c", script])
    out = b""
    for answer in answers:
        while b": " not in out.rsplit(b"\n", 1)[-1]:  # wait for the prompt before typing
            out += os.read(fd, 4096)
        os.write(fd, answer.encode() + b"\n")
        out += os.read(fd, 4096)
    while not any(
        line.startswith(b"{") and line.endswith(b"\n") for line in out.splitlines(keepends=True)
    ):
        out += os.read(fd, 4096)  # until the row's line is whole
    os.write(fd, b"\n")  # read: the child may go
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    text = out.decode(errors="replace")
    row = json.loads(next(line for line in text.splitlines() if line.startswith("{")))
    assert text.count("not an answer on this scale") == 3  # 150 (TLX), then 60 and x (SUS)
    assert [row[c] for c, _ in TLX] == [55, 30, 10, 40, 25, 70]
    assert (
        row["sus_score"] == 77.5
        and row["tlx_raw"] == pytest.approx(230 / 6)
        and row["source"] == "terminal"
    )
    assert "[16/16]" in text


@pytest.mark.slow  # a demo and three counterbalanced model studies: about 25 s
def test_a_study_stores_paper_answers_and_the_report_tests_them(tmp_path, database):
    assert run("demo", "--out", tmp_path / "demo").returncode == 0
    rows = [
        [
            f"P0{p}",
            name,
            *([40, 20, 30, 50, 45, 10] if name == "direct" else [20, 10, 15, 25, 20, 5]),
            *([3, 3] * 5 if name == "direct" else [4 + (p % 2), 2] * 5),
        ]
        for p in (1, 2, 3)
        for name in ("spiral", "direct")
    ]
    answers = _csv(tmp_path / "answers.csv", rows)
    for p in (1, 2, 3):
        done = run(
            "study",
            tmp_path / "demo" / "selection.json",
            "--operator",
            f"model:{p}",
            "--target",
            "modulated:3",
            "--trials",
            "1",
            "--interface",
            "counterbalanced",
            "--participant",
            f"P0{p}",
            "--questionnaires",
            answers,
            "--out",
            tmp_path / "study" / f"P0{p}",
        )
        assert done.returncode == 0, done.stderr
    stored = pq.read_table(tmp_path / "study" / "P02" / "questionnaires.parquet").to_pylist()
    assert [(r["interface"], r["sus_score"]) for r in stored] == [
        ("direct", 50.0),
        ("spiral", 75.0),
    ]
    done = run(
        "study",
        "report",
        *(tmp_path / "study" / f"P0{p}" for p in (1, 2, 3)),
        "--out",
        tmp_path / "r",
        "--json",
    )
    assert done.returncode == 0, done.stderr
    forms = json.loads(done.stdout)["questionnaires"]
    tlx_direct, tlx_spiral = [195 / 6] * 3, [95 / 6] * 3
    assert forms["tlx_raw"]["direct"]["mean"] == pytest.approx(np.mean(tlx_direct))
    # every participant's difference the same
    assert forms["tlx_raw"]["direct_vs_spiral"]["t_test"] is None
    sus = {r[1]: r for r in rows if r[0] == "P01"}
    assert forms["sus_score"]["spiral"]["n"] == 3 and sus["direct"][1] == "direct"
    spiral_sus = [
        sus_score(dict(zip(QUESTIONNAIRE_COLUMNS, r, strict=True)))
        for r in rows
        if r[1] == "spiral"
    ]
    direct_sus = [50.0] * 3
    expected = stats.ttest_rel(direct_sus, spiral_sus)
    assert forms["sus_score"]["direct_vs_spiral"]["t_test"]["p"] == pytest.approx(
        expected.pvalue, rel=1e-12
    )
    assert "raw NASA-TLX" in (tmp_path / "r" / "report.html").read_text()
    assert tlx_spiral[0] < tlx_direct[0]


@pytest.mark.slow  # real time on the virtual pad (about 20 s): run alone (make test-slow)
def test_a_planned_person_on_the_virtual_pad_practises_plays_and_answers(
    tmp_path, database, monkeypatch
):
    """A person's whole planned session, in process as the CLI runs it: SDL's virtual game
    controller presses execute, a practice trial comes first in each block, and the questionnaires
    are answered on a pseudo-terminal after each block, in the plan's order."""
    pytest.importorskip("pygame", reason="pygame (SDL) is in the dev extra")
    import pipeline._study as study
    from playback import DrivenGamepad, RecordingPad, VirtualGamepad

    assert run("demo", "--out", tmp_path / "demo").returncode == 0
    selection = tmp_path / "demo" / "selection.json"
    assert (
        run(
            "study",
            "plan",
            selection,
            "--participants",
            "2",
            "--trials",
            "2",
            "--practice",
            "1",
            "--out",
            tmp_path / "plan.json",
        ).returncode
        == 0
    )
    virtual = VirtualGamepad()

    def person(t):  # a slight push on one stick, execute every 2.5 s
        return [0.2, 0.0, 0.0, 0.0], (t % 2.5) < 0.05

    monkeypatch.setattr(
        study,
        "open_device",
        lambda source, record=None: RecordingPad(DrivenGamepad(virtual, person), record),
    )
    master, slave = pty.openpty()
    block = ["50", "20", "35", "30", "40", "15", *["4", "2"] * 5]  # one block's sixteen answers
    # 105 is off the scale: asked again
    os.write(master, ("\n".join(block + ["105"] + block) + "\n").encode())
    with open(slave, encoding="utf-8", closefd=False) as terminal:
        monkeypatch.setattr(sys, "stdin", terminal)
        try:
            done = run(
                "study",
                selection,
                "--plan",
                tmp_path / "plan.json",
                "--participant",
                "P02",
                "--operator",
                "gamepad",
                "--out",
                tmp_path / "P02",
            )
        finally:
            virtual.detach()
    os.close(master)
    os.close(slave)
    assert done.returncode == 0, done.stderr
    # BA for P02
    assert done.stderr.index("P02: direct interface") < done.stderr.index("P02: spiral interface")
    assert done.stderr.count("[16/16]") == 2 and "not an answer on this scale" in done.stderr
    for interface in ("direct", "spiral"):
        rows = pq.read_table(tmp_path / "P02" / interface / "trials.parquet").to_pylist()
        assert [(r["trial"], r["practice"]) for r in rows] == [(1, True), (2, False), (3, False)]
        assert all(r["status"] == "ok" for r in rows)
    forms = pq.read_table(tmp_path / "P02" / "questionnaires.parquet").to_pylist()
    assert [(f["interface"], f["sus_score"], f["source"]) for f in forms] == [
        ("direct", 75.0, "terminal"),
        ("spiral", 75.0, "terminal"),
    ]
    assert forms[0]["tlx_raw"] == pytest.approx(190 / 6)
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))
    again = run(
        "study",
        selection,
        "--plan",
        tmp_path / "plan.json",
        "--participant",
        "P02",
        "--operator",
        "gamepad",
        "--out",
        tmp_path / "P02",
    )  # resumed, finished: nothing asked again
    assert again.returncode == 0, again.stderr
    assert "[1/16]" not in again.stderr and "questionnaires:" not in again.stderr
