"""One page a run (``report.html``), and one a study: self-contained, so it opens offline and
travels as one file (every picture and the video inlined as ``data:`` URIs, no script or style
from elsewhere).

A run's page: the verdict and its reason, the timeline of the phases, the wrench plot with the
phases and the depth, the fine insert's steps (state, action, alpha, visual error) with the
camera frame of each and its fitted features, the tree, the film of the cell (``--video``), the
command that runs it again and the versions it ran on. A study's page: its tables and charts,
and every failed trial with the one line that replays it.
"""

from __future__ import annotations

import base64
import html
import json
import shlex
from pathlib import Path

from matplotlib.colors import to_hex

from skills.apps.metrics import PHASES
from skills.apps.plots import PHASE_COLOURS, read_log
from skills.apps.runner import view_name
from skills.files import write_atomic

STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 68em; color: #222;
       padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: .2em; } h2 { font-size: 1.15em; margin-top: 1.8em; }
.verdict { font-size: 1.3em; font-weight: 600; padding: .5em .8em; border-radius: 6px; }
.ok { background: #e3f4e1; } .bad { background: #fbe3e1; } .warn { background: #fff1cf; }
table { border-collapse: collapse; margin: .5em 0; } td, th { padding: .25em .6em;
        border-bottom: 1px solid #ddd; text-align: left; vertical-align: top; }
th { background: #f4f4f4; } code, pre { background: #f4f4f4; padding: .15em .35em; }
pre { padding: .6em; overflow-x: auto; } img, video { max-width: 100%; }
.steps img { width: 240px; } .timeline { display: flex; height: 28px; border-radius: 4px;
             overflow: hidden; margin: .4em 0; } .timeline div { height: 100%; }
.legend span { display: inline-block; margin-right: 1em; } .swatch { display: inline-block;
        width: .9em; height: .9em; margin-right: .3em; vertical-align: middle; }
"""

# What the page's own script does: nothing a reader needs, only a record of the video's
# length once it has loaded (the browser test reads it; the page works without scripts).
SCRIPT = """
document.querySelectorAll("video").forEach(function (v) {
  v.addEventListener("loadedmetadata", function () {
    document.body.setAttribute("data-video-duration", String(v.duration));
  });
});
"""


class Markup(str):
    """Text that is already HTML (a picture, a code span): put in a table as it is."""


def _colour(phase: str) -> str:
    return to_hex(PHASE_COLOURS.get(phase, (0.8, 0.8, 0.8, 1.0)))


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _image(path: Path, alt: str) -> str:
    if not Path(path).exists():
        return f"<p>({html.escape(Path(path).name)} was not written)</p>"
    return f'<img src="{_data_uri(path, "image/png")}" alt="{html.escape(alt)}">'


def _table(rows: list[dict], columns: list[str] | None = None) -> str:
    if not rows:
        return "<p>none</p>"
    columns = columns or list(rows[0])
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{_cell(r.get(c, ''))}</td>" for c in columns) + "</tr>" for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _cell(value) -> str:
    if isinstance(value, Markup):
        return value
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return html.escape(", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value))
    return html.escape(str(value))


def _page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>"
        f"<body>{body}<script>{SCRIPT}</script></body></html>\n"
    )


def _timeline(record: dict | None) -> str:
    """The phases as one bar, each stretch its colour, and the seconds of each."""
    if not record or not record.get("timeline"):
        return "<p>no timeline in the log</p>"
    spans = record["timeline"]
    total = max(spans[-1][3] - record["start"], 1e-9)
    bar = "".join(
        f'<div title="{html.escape(node)}: {html.escape(phase)} {t1 - t0:.2f} s" '
        f'style="width:{100 * (t1 - t0) / total:.3f}%;background:{_colour(phase)}">'
        "</div>"
        for node, phase, t0, t1 in spans
    )
    seconds = record.get("phases", {})
    legend = "".join(
        f'<span><span class="swatch" style="background:{_colour(p)}"></span>'
        f"{html.escape(p)} {seconds[p]:.2f} s</span>"
        for p in PHASES
        if p in seconds
    )
    return f'<div class="timeline">{bar}</div><div class="legend">{legend}</div>'


def _steps(log: list[dict], views: Path) -> str:
    rows = []
    for record in (r["step"] for r in log if "step" in r):
        picture = views / view_name(record["node"], record)
        s_x, s_y, _ = record["visual_error_mm"]
        rows.append(
            {
                "node": record["node"],
                "attempt": record.get("attempt", 1),
                "step": record["step"],
                "t [s]": record["t"],
                "state": str(tuple(record["state"])),
                "action": record["action"],
                "alpha": record["alpha"],
                "visual error x, y [mm]": f"{s_x:+.2f}, {s_y:+.2f}",
                "depth [mm]": record["depth_mm"],
                "camera frame, fitted features": (
                    Markup(
                        f'<img src="{_data_uri(picture, "image/jpeg")}" '
                        f'alt="step {record["step"]}">'
                    )
                    if picture.exists()
                    else "no fit"
                ),
            }
        )
    if not rows:
        return "<p>no fine-insert steps in this run</p>"
    return f'<div class="steps">{_table(rows)}</div>'


def run_report(run_dir: Path, summary: dict, command: list[str]) -> Path:
    """Write ``report.html`` into a run folder from its log, pictures and ``summary``; return
    its path. ``command`` is the command line that runs it again."""
    run_dir = Path(run_dir)
    logs = sorted(run_dir.glob("log*.jsonl"))  # an assembly's: a log a slot
    log = [record for path in logs for record in read_log(path)]
    header = _header(logs[0]) if logs else {}
    timeline = next((r for r in log if "timeline" in r), None)
    result = next((r for r in log if "result" in r), {})
    seated = summary.get("seated_truth", summary.get("success"))
    verdict = "SEATED" if seated else "NOT SEATED"
    css = "ok" if seated and summary.get("success") else "bad"
    if summary.get("over_force_limit"):
        verdict += ", OVER THE FORCE LIMIT"
        css = "warn"
    if "parts" in summary:  # an assembly: a verdict a part
        return _assembly_report(run_dir, summary, command, log, timeline, result, header)
    facts = [
        ("the robot says", "seated" if summary.get("success") else "not seated"),
        ("reason", result.get("message", summary.get("message", ""))),
        ("stopped by", summary.get("fault") or "nothing"),
        ("inserted depth", f"{summary.get('inserted_depth_mm', float('nan')):.2f} mm"),
        ("steps, presses", f"{summary.get('steps', '-')}, {summary.get('presses', '-')}"),
        ("peak contact force", f"{summary.get('max_contact_force_n', float('nan')):.1f} N"),
        ("cycle time", f"{summary.get('cycle_s', float('nan')):.2f} s of robot time"),
        ("policy", summary.get("policy", "")),
    ]
    video = run_dir / "run.webm"
    film = (
        f'<h2>The cell</h2><video controls muted preload="metadata" '
        f'src="{_data_uri(video, "video/webm")}"></video>'
        if video.exists()
        else ""
    )
    versions = summary.get("versions") or header.get("versions", {})
    body = (
        f"<h1>Run {html.escape(run_dir.name)}</h1>"
        f'<p class="verdict {css}">{verdict}</p>'
        + _table([{"": k, " ": v} for k, v in facts])
        + _sections(run_dir, log, timeline, command, versions, "Force, moments and depth", film)
    )
    path = run_dir / "report.html"
    write_atomic(path, _page(f"run {run_dir.name}", body))
    return path


def _sections(run_dir, log, timeline, command, versions, wrench: str, film: str = "") -> str:
    """What every run's page shows below its verdict: the timeline, the wrench plots, the
    steps, the tree, the film, the command and the versions."""
    return (
        "<h2>Where the time went</h2>"
        + _timeline(timeline)
        + f"<h2>{wrench}</h2>"
        + "".join(_image(p, p.stem) for p in sorted(run_dir.glob("wrench*.png")))
        + "<h2>The fine insert's steps</h2>"
        + _steps(log, run_dir / "steps")
        + "<h2>The tree</h2>"
        + _image(run_dir / "tree.png", "the tree, each node's last status")
        + film
        + "<h2>Run it again</h2>"
        + f"<pre>{html.escape(shlex.join(command))}</pre>"
        + "<h2>Versions</h2>"
        + _table([{"": k, " ": v} for k, v in versions.items()])
    )


def _assembly_report(run_dir, summary, command, log, timeline, result, header) -> Path:
    parts = summary["parts"]
    done = summary.get("success")
    body = (
        f"<h1>Assembly run {html.escape(run_dir.name)}</h1>"
        f'<p class="verdict {"ok" if done else "bad"}">'
        f"{'ASSEMBLED' if done else 'NOT ASSEMBLED'}: {summary.get('seated')} of {len(parts)} "
        f"parts seated</p><p>{html.escape(result.get('message', summary.get('message', '')))}</p>"
        + _table(parts)
        + _sections(
            run_dir,
            log,
            timeline,
            command,
            summary.get("versions") or {},
            "Force, moments and depth, a part each",
        )  # fmt: skip
    )
    path = run_dir / "report.html"
    write_atomic(path, _page(f"assembly run {run_dir.name}", body))
    return path


def _header(log_path: Path) -> dict:
    try:
        with open(log_path) as f:
            return json.loads(f.readline()).get("header", {})
    except (OSError, ValueError):
        return {}


STUDY_COLUMNS = (
    "name", "board", "success", "trials", "success_ci95", "mean_steps", "cycle_s_mean",
    "cycle_s_p95", "seated_truth", "disagree", "max_force_n", "over_force_limit",
    "over_20n_s_mean", "over_20n_1s", "path_m_mean", "jerk_mean",
)  # fmt: skip


def study_report(
    path: Path,
    title: str,
    rows: list[dict],
    chart: Path,
    failed: list[tuple[dict, str]],
    command: list[str],
) -> Path:
    """Write a study's page: its table, its chart, each phase's mean time, every failed trial
    with the line that replays it (``failed``: (the trial's row, that line)), and the study's
    own command line."""
    columns = [c for c in STUDY_COLUMNS if any(c in r for r in rows)]
    phases = [
        {"row": r["name"], "board": r.get("board", "-"), **r.get("phase_s_mean", {})} for r in rows
    ]
    listed = [
        {
            "row": t["row"],
            "board": t["board"],
            "trial": t["trial"],
            "steps": t["steps"],
            "cycle s": t["cycle_s"],
            "why": t["reason"],
            "replay": Markup(f"<code>{html.escape(line)}</code>"),
        }
        for t, line in failed
    ]
    body = (
        f"<h1>{html.escape(title)}</h1>"
        + _table(rows, columns)
        + "<h2>Chart</h2>"
        + _image(chart, "success by row")
        + "<h2>Mean robot time of each phase [s]</h2>"
        + _table(phases)
        + f"<h2>Failed trials ({len(listed)})</h2>"
        + (_table(listed) if listed else "<p>none: every trial seated</p>")
        + "<h2>Run it again</h2>"
        + f"<pre>{html.escape(shlex.join(command))}</pre>"
    )
    write_atomic(Path(path), _page(title, body))
    return Path(path)
