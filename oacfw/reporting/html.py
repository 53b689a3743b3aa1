"""The leaderboard's self-contained HTML page: the summary first (success rates and scores,
:mod:`oacfw.reporting.summary`), each metric group as a section that expands, a sortable
table of every column, every run with a link to
its web replay (``replay.html`` in its directory, :mod:`oacfw.reporting.replay`), and the
embedded figures.

Sorting is inline JavaScript (no network, no dependency): click a column header, or open
the page with ``?sort=<scenario>/<metric>&dir=asc|desc``.  Figures are embedded as PNG
data URIs and linked to their SVG files.
"""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Sequence
from pathlib import Path

from oacfw.reporting.leaderboard import ARROW, Leaderboard, _notes
from oacfw.reporting.replay_data import REPLAY_FILE
from oacfw.reporting.summary import groups as metric_groups
from oacfw.reporting.summary import summary_cell


_CSS = """
body{font:14px/1.4 system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;margin:1em 0}
th,td{border:1px solid #ccc;padding:3px 6px;white-space:nowrap}
td.num{text-align:right;font-variant-numeric:tabular-nums}
th.sortable{cursor:pointer;background:#f4f4f4}
th.sortable:hover{background:#e4e4ff}
th[aria-sort=ascending]::after{content:" ▲"}
th[aria-sort=descending]::after{content:" ▼"}
td.bad{color:#b00;font-style:italic}
td.best{font-weight:bold;background:#eaffea}
.wrap{overflow-x:auto;max-width:100%}
#lb tbody td:first-child,#lb thead tr:first-child th:first-child{
  position:sticky;left:0;background:#fff;z-index:2}
th.scen{text-align:left}
th.scen span{display:inline-block;position:sticky;left:var(--lead,0px);padding:0 .4em}
.extra{display:none}
body.all .extra{display:table-cell}
#runs td a{font-weight:bold}
#summary td.num{min-width:9em}
details.group{margin:.3em 0}
details.group>summary{cursor:pointer;font-weight:bold;font-size:1.1em}
details.group table{margin:.3em 0 .8em}
.gwrap{overflow-x:auto;max-width:100%}
.figs img{max-width:100%;border:1px solid #ddd;margin:.5em 0}
small{color:#666}
"""

_JS = r"""
(function(){
  var table = document.getElementById('lb');
  var tbody = table.tBodies[0];
  function lead(){  // scenario labels stick just right of the sticky controller column
    table.style.setProperty('--lead', table.rows[0].cells[0].offsetWidth + 'px');
  }
  lead();
  window.addEventListener('resize', lead);
  function key(td){
    var v = td.getAttribute('data-v');
    return (v === null || v === '') ? null : parseFloat(v);
  }
  function sortBy(th, dir){
    var idx = parseInt(th.getAttribute('data-col'), 10);
    var rows = Array.prototype.slice.call(tbody.rows);
    rows.sort(function(a, b){
      var x = key(a.cells[idx]), y = key(b.cells[idx]);
      if (x === null && y === null) return a.cells[0].textContent < b.cells[0].textContent ? -1 : 1;
      if (x === null) return 1;
      if (y === null) return -1;
      if (th.getAttribute('data-text') === '1') {
        var s = a.cells[idx].textContent.localeCompare(b.cells[idx].textContent);
        return dir === 'asc' ? s : -s;
      }
      return dir === 'asc' ? x - y : y - x;
    });
    rows.forEach(function(r){ tbody.appendChild(r); });
    var ths = table.querySelectorAll('th.sortable');
    for (var i = 0; i < ths.length; i++) ths[i].removeAttribute('aria-sort');
    th.setAttribute('aria-sort', dir === 'asc' ? 'ascending' : 'descending');
    document.body.setAttribute('data-sorted', th.getAttribute('data-id') + ':' + dir);
  }
  function onClick(ev){
    var th = ev.currentTarget;
    var cur = th.getAttribute('aria-sort');
    var dir;
    if (cur === 'ascending') dir = 'desc';
    else if (cur === 'descending') dir = 'asc';
    else dir = th.getAttribute('data-best') === 'higher' ? 'desc' : 'asc';
    sortBy(th, dir);
  }
  var ths = table.querySelectorAll('th.sortable');
  for (var i = 0; i < ths.length; i++) ths[i].addEventListener('click', onClick);
  var box = document.getElementById('all');
  function showAll(on){
    document.body.className = on ? 'all' : '';
    var groups = table.querySelectorAll('th[data-all]');
    for (var g = 0; g < groups.length; g++)
      groups[g].colSpan = parseInt(groups[g].getAttribute(on ? 'data-all' : 'data-head'), 10);
    lead();
  }
  box.addEventListener('change', function(){ showAll(box.checked); });
  var params = new URLSearchParams(window.location.search);
  if (params.get('all') === '1') { box.checked = true; showAll(true); }
  var want = params.get('sort');
  if (want) {
    for (var j = 0; j < ths.length; j++) {
      if (ths[j].getAttribute('data-id') === want) {
        var d = params.get('dir');
        if (d === 'asc' || d === 'desc') sortBy(ths[j], d); else ths[j].click();
      }
    }
  }
  document.body.setAttribute('data-ready', '1');
})();
"""


def _best(lb: Leaderboard, s: str, m: str) -> set[tuple[str, str]]:
    """Rows holding the best value of a column (ties included)."""
    info = lb.info[m]
    vals = {row: c.value for row in lb.rows if (c := lb.cell(row, s, m)).value is not None}
    if len(vals) < 2:
        return set()
    best = max(vals.values()) if info.direction == "higher" else min(vals.values())
    return {r for r, v in vals.items() if v == best}


def _runs_table(lb: Leaderboard, base: Path | None) -> str:
    """Every run: controller, scenario, seed, status and a link to its replay (or the
    command that writes one)."""
    e = html.escape
    rows = []
    for r in sorted(lb.runs, key=lambda r: (r.result.controller.name,
                                            r.result.scenario_id or r.result.scenario.name,
                                            r.result.seed, str(r.path))):
        res = r.result
        page = r.path / REPLAY_FILE
        href = os.path.relpath(page, base) if base is not None else str(page)
        if page.is_file():
            link = f'<a class="replay" href="{e(Path(href).as_posix())}">replay</a>'
        elif (r.path / (res.trace_file or "trace.npz")).is_file():
            link = f"<small>oacfw-view {e(str(r.path))}</small>"
        else:
            link = "<small>no trace</small>"
        status = res.status + (f" ({res.error.type})" if res.error else "")
        rows.append(f"<tr><td>{e(lb.row_label((res.controller.name, res.plant.name)))}</td>"
                    f"<td>{e(res.scenario_id or res.scenario.name)}</td><td>{res.seed}</td>"
                    f"<td>{e(status)}</td><td>{link}</td></tr>")
    return ('<h2 id="runs-h">Runs</h2><table id="runs"><thead><tr><th>controller</th>'
            '<th>scenario</th><th>seed</th><th>status</th><th>3-D replay</th></tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')


def _summary(lb: Leaderboard) -> str:
    """Controllers x scenarios: successes/runs with the Wilson interval, the score."""
    e = html.escape
    head = "".join(f"<th>{e(s)}</th>" for s in lb.scenarios)
    body = []
    for row in lb.rows:
        tds = []
        for s in lb.scenarios:
            c = summary_cell(lb, row, s)
            score = "" if c.score is None else f' data-score="{c.score!r}"'
            tds.append(f'<td class="num" data-runs="{c.runs}" data-successes="{c.successes}"'
                       f'{score}>{e(c.text)}</td>')
        body.append(f"<tr><td>{e(lb.row_label(row))}</td>{''.join(tds)}</tr>")
    return (f'<h2>Summary</h2><table id="summary"><thead><tr><th>controller</th>{head}</tr>'
            f'</thead><tbody>{"".join(body)}</tbody></table><p><small>successes/runs '
            "[Wilson 95 % interval]; score: mean ± 95 % t interval when the runs have it; "
            "success = completed without a collision or self-collision step (or the score "
            "plugin's success); failed and invalid runs are counted.</small></p>")


def _groups(lb: Leaderboard) -> str:
    """Each metric group as a section that expands: a table per scenario."""
    e = html.escape
    out = []
    for group, keys in metric_groups(lb).items():
        tables = []
        for s in lb.scenarios:
            head = "".join(f'<th title="{e(lb.info[m].description)}">{e(m)}<br><small>'
                           f'[{e(lb.info[m].unit)}] {ARROW[lb.info[m].direction]}</small></th>'
                           for m in keys)
            rows = []
            for row in lb.rows:
                st = lb.status(row, s)
                cells = "".join(f'<td class="num">{e(lb.cell(row, s, m).text)}</td>'
                                for m in keys)
                rows.append(f"<tr><td>{e(lb.row_label(row))}</td><td>{e(st)}</td>{cells}</tr>")
            tables.append(f"<h4>{e(s)}</h4><div class=\"gwrap\"><table><thead><tr>"
                          f"<th>controller</th><th>status</th>{head}</tr></thead><tbody>"
                          f"{''.join(rows)}</tbody></table></div>")
        out.append(f'<details class="group" data-group="{e(group)}"><summary>{e(group)} '
                   f'<small>({len(keys)} metrics)</small></summary>{"".join(tables)}</details>')
    return '<h2>Metrics by group</h2>' + "".join(out)


def to_html(lb: Leaderboard, figures: Sequence[Path] = (), title: str = "oacfw leaderboard",
            base: Path | None = None, sections: Sequence[str] = ()) -> str:
    """A self-contained page: inline CSS and JS, PNG figures embedded as data URIs.

    The table sorts by a click on a column header (best first, then toggling); the URL
    parameters ``?sort=<scenario>/<metric>&dir=asc|desc`` sort on load (``?all=1`` shows
    every metric, not only the headline ones).  Each embedded figure links to its SVG
    (relative to ``base``, the page's directory).  ``sections`` are HTML fragments shown
    below the table (the statistics of :mod:`oacfw.reporting.stats`); the runs follow,
    each linked to its replay page when one was written (``oacfw-view``, ``view=true``).
    """
    e = html.escape
    head = set(lb.headline())
    metrics = lb.ordered_metrics()
    cols: list[tuple[str, str]] = []  # (scenario, metric | "")
    for s in lb.scenarios:
        cols.append((s, ""))
        cols += [(s, m) for m in metrics]
    # header rows
    top = ['<th rowspan="2" class="sortable" data-col="0" data-id="controller" '
           'data-text="1">controller</th>']
    sub = []
    ci = 1
    for s in lb.scenarios:
        n_head = 1 + len([m for m in lb.metrics if m in head])
        n_all = 1 + len(lb.metrics)
        # the label sits at the left of its span and stays in view while the table
        # scrolls sideways (sticky, past the sticky controller column)
        top.append(f'<th class="scen" colspan="{n_head}" data-head="{n_head}" '
                   f'data-all="{n_all}"><span>{e(s)}</span></th>')
        for m in ["", *metrics]:
            if not m:
                sub.append(f'<th class="sortable" data-col="{ci}" data-id="{e(s)}/status" '
                           f'data-text="1">status</th>')
            else:
                i = lb.info[m]
                extra = "" if m in head else " extra"
                sub.append(
                    f'<th class="sortable{extra}" data-col="{ci}" data-id="{e(s)}/{e(m)}" '
                    f'data-best="{i.direction}" title="{e(i.description)} ({e(i.metric)}, '
                    f'{i.aggregation} over runs)">{e(m)}<br><small>[{e(i.unit)}] '
                    f'{ARROW[i.direction]}</small></th>')
            ci += 1
    body = []
    best = {(s, m): _best(lb, s, m) for s in lb.scenarios for m in lb.metrics}
    for row in lb.rows:
        tds = [f'<td data-v="{e(lb.row_label(row))}">{e(lb.row_label(row))}</td>']
        for s, m in cols:
            if not m:
                st = lb.status(row, s)
                cls = "bad" if any(w in st for w in ("failed", "invalid", "missing")) else ""
                tds.append(f'<td class="{cls}" data-v="{e(st)}">{e(st)}</td>')
                continue
            c = lb.cell(row, s, m)
            cls = ["num"] + ([] if m in head else ["extra"])
            if c.value is None and lb.n_runs(row, s) and not lb.groups[(*row, s)].usable:
                cls.append("bad")
            if row in best[(s, m)]:
                cls.append("best")
            v = "" if c.value is None else repr(c.value)
            tds.append(f'<td class="{" ".join(cls)}" data-v="{v}">{e(c.text)}</td>')
        body.append("<tr>" + "".join(tds) + "</tr>")
    figs = []
    for f in figures:
        data = base64.b64encode(Path(f).read_bytes()).decode()
        svg = Path(f).with_suffix(".svg")
        href = os.path.relpath(svg, base) if base is not None else svg.name
        link = f' (<a href="{e(Path(href).as_posix())}">SVG</a>)' if svg.exists() else ""
        figs.append(f'<figure><img alt="{e(Path(f).stem)}" src="data:image/png;base64,{data}">'
                    f'<figcaption>{e(Path(f).stem)}{link}</figcaption></figure>')
    notes = "".join(f"<p><small>{e(n)}</small></p>" for n in _notes(lb))
    # the sub header cells must be in the same order as the data cells: controller first
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{e(title)}</title>
<link rel="icon" href="data:,">
<style>{_CSS}</style></head>
<body>
<h1>{e(title)}</h1>
{_summary(lb)}
{_groups(lb)}
<h2>All columns (sortable)</h2>
<p><label><input type="checkbox" id="all"> show all metrics</label>
 <small>click a column header to sort (best first)</small></p>
<div class="wrap"><table id="lb"><thead><tr>{"".join(top)}</tr><tr>{"".join(sub)}</tr></thead>
<tbody>{"".join(body)}</tbody></table></div>
{notes}
{"".join(sections)}
{_runs_table(lb, base)}
<div class="figs">{"".join(figs)}</div>
<script>{_JS}</script>
</body></html>
"""
