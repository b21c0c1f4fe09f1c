"""The dashboard's HTML pieces (pure functions of the state, so tests can read them)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from html import escape

from web.episode import Episode
from web.model import Connection
from web.palette import COLORS, rgba
from web.records import Experiment

_STATUS_COLORS = {"running": "#2f9e44", "paused": "#e8590c", "finished": "#868e96"}

_TABLE_STYLE = (
    "width:100%;border-collapse:collapse;font-size:12px;line-height:1.35;"
    "font-variant-numeric:tabular-nums"
)
_CELL = "padding:2px 4px;border-bottom:1px solid rgba(128,128,128,0.18);text-align:left"
_HEAD = _CELL + ";font-weight:600;color:#868e96;font-size:11px"


def swatch(color: str, size: int = 10) -> str:
    return (
        f'<span style="display:inline-block;width:{size}px;height:{size}px;border-radius:2px;'
        f'background:{color};vertical-align:middle"></span>'
    )


def header(server_url: str, token: bool, connection: Connection, now: float) -> str:
    """Which server the page watches (always shown), whether with a token, and the link."""
    if connection.state == "live":
        dot, text = "#2f9e44", "live"
    elif connection.state == "connecting":
        dot, text = "#868e96", "connecting…"
    else:
        retry = ""
        if connection.retry_in is not None:
            left = connection.since + connection.retry_in - now
            retry = f", retrying in {left:.0f} s" if left >= 1 else ", retrying"
        dot, text = "#e03131", f"reconnecting ({escape(connection.detail)}{retry})"
    lock = " · with token" if token else ""
    return (
        '<div style="font-size:12px;line-height:1.5">'
        f'<div>Server <code data-testid="server-url">{escape(server_url)}</code>{lock}</div>'
        f'<div data-testid="connection">{swatch(dot, 8)} {text}</div></div>'
    )


def _progress(e: Experiment) -> str:
    total = "∞" if e.max_iterations is None else str(e.max_iterations)
    return f"{e.iteration}/{total}"


def experiments_table(
    experiments: Sequence[Experiment],
    colors: Mapping[int, str],
    focus: int | None,
    now: float,
) -> str:
    """Every experiment: task, method, status, iteration (of max), answers of the current
    iteration, agents at work; compared ones with their curve's colour, the focus in bold."""
    if not experiments:
        return (
            '<div style="font-size:12px;color:#868e96">No experiments on this server yet: '
            "create one below, or run <code>ephe-agent run --task cartpole --method "
            "ephe-ab-mean</code>.</div>"
        )
    rows = []
    for e in reversed(experiments):
        color = colors.get(e.id)
        mark = swatch(color) if color else swatch("transparent")
        status = e.status
        status_html = (
            f'<span style="color:{_STATUS_COLORS.get(status, "#868e96")};font-weight:600">'
            f"{escape(status)}</span>"
        )
        if e.archived:
            status_html += ' <span style="color:#868e96" data-testid="archived">archived</span>'
        agents = e.agents_at_work(now)
        agents_html = (
            f'<span title="{escape(", ".join(agents))}">{len(agents)}</span>' if agents else "–"
        )
        answered = f"{e.answered}/{e.n_per_iteration}" if status != "finished" else ""
        weight = "font-weight:700;" if e.id == focus else ""
        rows.append(
            f'<tr data-experiment="{e.id}" style="{weight}">'
            f'<td style="{_CELL}">{mark}</td>'
            f'<td style="{_CELL}">#{e.id}</td>'
            f'<td style="{_CELL}">{escape(e.task)}</td>'
            f'<td style="{_CELL}">{escape(e.method)}</td>'
            f'<td style="{_CELL}">{status_html}</td>'
            f'<td style="{_CELL};text-align:right" data-testid="iteration">{_progress(e)}</td>'
            f'<td style="{_CELL};text-align:right;color:#868e96">{answered}</td>'
            f'<td style="{_CELL};text-align:right">{agents_html}</td></tr>'
        )
    head = "".join(
        f'<th style="{_HEAD}{";text-align:right" if k >= 5 else ""}">{h}</th>'
        for k, h in enumerate(("", "", "task", "method", "status", "iter.", "N", "agents"))
    )
    return (
        f'<div style="max-height:260px;overflow-y:auto"><table style="{_TABLE_STYLE}" '
        f'data-testid="experiments"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table></div>"
    )


def legend(entries: Sequence[tuple[str, int]], what: str) -> str:
    """Curve label and slot, with the key to what the marks mean."""
    if not entries:
        return (
            '<div style="font-size:12px;color:#868e96">Tick experiments under '
            "<b>Compare</b> to plot them.</div>"
        )
    items = "".join(
        f'<span style="margin-right:10px;white-space:nowrap">{swatch(COLORS[slot])} '
        f"{escape(label)}</span>"
        for label, slot in entries
    )
    return (
        f'<div style="font-size:12px;line-height:1.6">{items}</div>'
        f'<div style="font-size:11px;color:#868e96">{what}</div>'
    )


def _number(value: float) -> str:
    if not math.isfinite(value):
        return "–"
    if value != 0 and (abs(value) >= 1e4 or abs(value) < 1e-3):
        return f"{value:.3e}"
    return f"{value:.4g}"


def parameters_table(e: Experiment, chosen: str | None, limit: int = 400) -> str:
    """η and σ of every parameter now, with σ/σ₀ as a bar: how far the search has narrowed."""
    rows = []
    for k, name in enumerate(e.param_names[:limit]):
        eta, sigma = e.eta[k], e.sigma[k]
        ratio = sigma / e.sigma0[k] if e.sigma0[k] > 0 else 0.0
        width = max(0.0, min(1.0, ratio)) * 100
        over = ratio > 1.0
        bar = (
            '<div style="background:rgba(128,128,128,0.15);height:8px;border-radius:2px;'
            f'width:100%"><div style="width:{width:.1f}%;height:8px;border-radius:2px;'
            f'background:{"#e8590c" if over else "#4e79a7"}"></div></div>'
        )
        weight = "font-weight:700;" if name == chosen else ""
        rows.append(
            f'<tr style="{weight}" data-param="{escape(name)}">'
            f'<td style="{_CELL}"><code>{escape(name)}</code></td>'
            f'<td style="{_CELL};text-align:right">{_number(eta)}</td>'
            f'<td style="{_CELL};text-align:right">{_number(sigma)}</td>'
            f'<td style="{_CELL};width:30%" title="σ/σ₀ = {ratio:.3g}">{bar}</td></tr>'
        )
    more = len(e.param_names) - limit
    tail = f'<div style="font-size:11px;color:#868e96">… and {more} more</div>' if more > 0 else ""
    head = (
        f'<tr><th style="{_HEAD}">parameter</th><th style="{_HEAD};text-align:right">η</th>'
        f'<th style="{_HEAD};text-align:right">σ</th><th style="{_HEAD}">σ / σ₀</th></tr>'
    )
    return (
        f'<div style="font-size:12px;margin-bottom:4px">#{e.id} {escape(e.method)} after '
        f"{e.iteration} update{'s' * (e.iteration != 1)}</div>"
        f'<div style="max-height:300px;overflow-y:auto"><table style="{_TABLE_STYLE}" '
        f'data-testid="parameters"><thead>{head}</thead><tbody>{"".join(rows)}</tbody>'
        f"</table></div>{tail}"
    )


_READOUT_FIELDS: tuple[tuple[str, str, float, str], ...] = (
    # field, symbol, scale, unit
    ("phi", "φ", 180 / math.pi, "°"),
    ("phi_dot", "dφ/dt", 180 / math.pi, "°/s"),
    ("x", "x", 1.0, "m"),
    ("vartheta", "ϑ", 180 / math.pi, "°"),
    ("px", "p<sub>x</sub>", 1.0, "m"),
    ("py", "p<sub>y</sub>", 1.0, "m"),
    ("psi", "ψ", 180 / math.pi, "°"),
    ("u", "u", 1.0, ""),
    ("c_x", "c<sub>x</sub>", 1.0, ""),
    ("D", "D", 1.0, "dm"),
)


def readout(episode: Episode | None, index: int, live: str | None = None) -> str:
    """The posed instant's state (the fields the trajectory has), and what is shown."""
    if episode is None:
        return '<div style="font-size:12px;color:#868e96">No episode to show yet.</div>'
    if live is not None:
        title = f'<span style="color:#e03131;font-weight:700">● live</span> {escape(live)}'
    else:
        parts = []
        if episode.iteration is not None:
            parts.append(f"iteration {episode.iteration}")
        if episode.index is not None:
            parts.append(f"episode {episode.index}")
        if episode.ret is not None:
            parts.append(f"R = {episode.ret:.4g}")
        title = escape(", ".join(parts))
    cells = []
    if live is None and episode.length:
        cells.append(f"t = {episode.t[index]:.2f} s")
    for name, symbol, scale, unit in _READOUT_FIELDS:
        if episode.has(name):
            cells.append(f"{symbol} = {episode.column(name)[index] * scale:.3g} {unit}".rstrip())
    if episode.has("bumper") and episode.column("bumper")[index] > 0.5:
        cells.append('<b style="color:#e8590c">bumper on the floor</b>')
    return (
        f'<div style="font-size:12px;line-height:1.5"><div>{title}</div>'
        f'<div style="color:#495057">{" · ".join(cells)}</div></div>'
    )


def band_color(slot: int, alpha: float) -> str:
    return rgba(COLORS[slot], alpha)
