"""The pipeline's side-by-side runner: all commands run, at most N at once; a failure stops the rest."""
from __future__ import annotations

import subprocess
import sys
import time

from vs_lightning.side_by_side import run_side_by_side


def _py(code: str) -> str:
    return f'"{sys.executable}" -c "{code}"'


def test_runs_every_command_at_most_jobs_at_once_and_logs_each(tmp_path):
    # each command records when it ran; three of them, two at a time
    cmds = [_py(f"import time,pathlib; t=time.time(); time.sleep(0.6); "
                f"pathlib.Path(r'{tmp_path}/{k}.t').write_text(f'{{t}} {{time.time()}}'); print('hello {k}')")
            for k in range(3)]
    assert run_side_by_side(cmds, jobs=2, logs=tmp_path / "logs", poll_s=0.05) == 0
    spans = sorted(tuple(map(float, (tmp_path / f"{k}.t").read_text().split())) for k in range(3))
    overlap = lambda a, b: a[0] < b[1] and b[0] < a[1]  # noqa: E731
    assert overlap(spans[0], spans[1])  # two side by side
    assert not (overlap(spans[0], spans[2]) and overlap(spans[1], spans[2]))  # never three
    assert (tmp_path / "logs" / "2.log").read_text().strip() == "hello 1"


def test_first_failure_stops_the_others_and_returns_its_status(tmp_path, capsys):
    t0 = time.time()
    cmds = [_py("import time; time.sleep(60)"), _py("import sys; print('broken input'); sys.exit(3)"), _py("print(1)")]
    assert run_side_by_side(cmds, jobs=2, logs=tmp_path, poll_s=0.05) == 3
    assert time.time() - t0 < 30  # the sleeper was stopped, the third never started
    err = capsys.readouterr().err
    assert "command 2 failed (exit 3)" in err and "broken input" in err
    assert not (tmp_path / "3.log").exists()


def test_cli_refuses_zero_jobs():
    p = subprocess.run([sys.executable, "-m", "vs_lightning.side_by_side", "--jobs", "0", "true"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.strip() == "error: --jobs 0: expected at least 1"
