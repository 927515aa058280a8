"""The leaderboard's HTML: the static board page and the overview of several boards.

No external resources; every string is escaped and every link is a percent-encoded
relative path (:func:`href`). The tables are :class:`~uav_attitude_env.evaluation.tables.View`
objects, the same rows the Markdown shows.
"""

from __future__ import annotations

import html
import os
from pathlib import Path

from uav_attitude_env.evaluation.tables import View, is_number, views

__all__ = ["html_page", "write_overview", "href", "view_html", "html_link", "relative_link",
           "CSS", "JS"]

CSS = """
body{font-family:system-ui,sans-serif;margin:0 auto;padding:0 12px;max-width:1200px;
line-height:1.45;color:#1b1b1b}
header p{color:#444}
.wrap{overflow-x:auto;max-width:100%;margin:0 0 1.5em}
table{border-collapse:collapse;font-size:13px;white-space:nowrap}
caption{caption-side:top;text-align:left;font-size:12px;color:#555;padding:4px 0}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}
th:first-child,td:first-child{text-align:left}
th{background:#f1f3f5;cursor:pointer;user-select:none}
th[aria-sort=ascending]::after{content:" \\25B2"}
th[aria-sort=descending]::after{content:" \\25BC"}
tr.ref td:first-child::after{content:" (reference)";color:#777;font-size:11px}
td a{font-size:11px;margin-left:6px}
img{max-width:100%;height:auto}
code{background:#f4f4f4;padding:0 3px}
""".strip()

# Sort a table by the clicked column: numbers by data-v (empty cells last), text by text.
JS = """
document.querySelectorAll('table.sortable').forEach(function(t){
  t.querySelectorAll('th').forEach(function(th,i){
    th.tabIndex=0;
    function go(){
      var asc=th.getAttribute('aria-sort')!=='ascending';
      t.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});
      th.setAttribute('aria-sort',asc?'ascending':'descending');
      var body=t.tBodies[0],rows=Array.prototype.slice.call(body.rows);
      rows.sort(function(a,b){
        var x=a.cells[i],y=b.cells[i],u=x.getAttribute('data-v'),w=y.getAttribute('data-v');
        if(u!==null||w!==null){
          if(u===null||u==='')return 1; if(w===null||w==='')return -1;
          return asc?u-w:w-u;}
        var c=x.textContent.localeCompare(y.textContent);return asc?c:-c;});
      rows.forEach(function(r){body.appendChild(r);});}
    th.addEventListener('click',go);
    th.addEventListener('keydown',function(e){if(e.key==='Enter')go();});
  });
});
""".strip()


def relative_link(target: str | Path, out: Path) -> str:
    return Path(os.path.relpath(Path(target).resolve(), out.resolve())).as_posix()


def view_html(v: View, links: dict[str, str], refs: set[str]) -> str:
    e = html.escape
    head = "".join(f"<th scope='col'>{e(h)}</th>" for h in v.headers)
    body = []
    for row in v.rows:
        pid = row[0][0]
        cells = [f"<td>{e(pid)}{links.get(pid, '')}</td>"]
        for text, val in row[1:]:
            dv = "" if val is None else repr(val)
            cells.append(f"<td data-v='{dv}'>{e(text)}</td>")
        cls = " class='ref'" if pid in refs else ""
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    return (f"<h2 id='{e(v.key)}'>{e(v.heading)}</h2>\n<div class='wrap'><table "
            f"class='sortable' id='table-{e(v.key)}'><caption>{e(v.caption)}</caption>"
            f"<thead><tr>{head}</tr></thead><tbody>\n" + "\n".join(body)
            + "\n</tbody></table></div>")


def href(path: str) -> str:
    """A link target that cannot leave the page's folder tree or run script: a relative
    POSIX path, percent-encoded (``:`` too, so ``javascript:…`` is only a file name), or
    ``""`` when the path is absolute."""
    from urllib.parse import quote

    p = str(path)
    if not p or p.startswith(("/", "\\")) or any(ord(ch) < 0x20 for ch in p):
        return ""
    return quote(p, safe="/-_.~")


def html_link(text: str, target: str) -> str:
    h = href(target)
    return f"<a href='{html.escape(h)}'>{html.escape(text)}</a>" if h else ""


def html_page(results: list[dict], out: Path, title: str, intro: str, metric: str,
              images: list[tuple[str, str]], configs: dict[str, str], date: str,
              apart: list[tuple[dict, str]] | None = None) -> str:
    """The static leaderboard page: a sortable ``<table>`` per view, each policy linked to
    its result JSON and its config, the plots with alt text, the result files set apart
    with their reason; no external resources, every string escaped, every link a
    percent-encoded relative path (:func:`href`)."""
    e = html.escape
    s = results[0]["suite"]
    links = {}
    for r in results:
        pid = r["policy"]["policy_id"]
        links[pid] = html_link("result", relative_link(r["_path"], out)) + html_link("config", configs[pid])
    refs = {r["policy"]["policy_id"] for r in results if r.get("_reference")}
    vs = views(results, metric)
    main = [v for v in vs if not v.key.startswith("raw-")]
    raw = [v for v in vs if v.key.startswith("raw-")]
    nav = " · ".join(f"<a href='#{e(href(v.key))}'>{e(v.heading)}</a>" for v in main)
    if raw:
        nav += "; raw metrics with CIs: " + " · ".join(
            f"<a href='#{e(href(v.key))}'>{e(v.key[4:])}</a>" for v in raw)
    imgs = "\n".join(f"<figure><img src='{e(href(f))}' alt='{e(alt)}'></figure>"
                     for f, alt in images if href(f))
    set_apart = ""
    if apart:
        items = "".join(f"<li><code>{e(r['policy']['policy_id'])}</code> "
                        f"({e(Path(r['_path']).name)}): {e(why)}</li>" for r, why in apart)
        set_apart = (f"\n<h2 id='set-apart'>Set apart ({len(apart)})</h2>\n<p>Result files "
                     "not produced under the suite, not ranked:</p><ul>" + items + "</ul>")
    return (
        "<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{e(title)}</title><style>{CSS}</style></head><body>\n"
        f"<header><h1>{e(title)}</h1><p>Suite <code>{e(s['name'])}</code>, hash "
        f"<code>{e(s['hash'][:16])}</code>, split <code>{e(s['split'])}</code>; "
        f"generated {e(date)}. {len(results)} policies.</p><p>{e(intro)}</p>"
        f"<p>Tables: {nav}. Click a column header to sort.</p></header>\n"
        + "\n".join(view_html(v, links, refs) for v in vs)
        + (f"\n<h2 id='plots'>Plots</h2>\n{imgs}" if imgs else "")
        + set_apart
        + f"\n<script>{JS}</script>\n</body></html>\n")


def write_overview(boards: list[tuple[str, str | Path | None]], out: str | Path,
                   title: str = "uav-attitude-env leaderboards") -> Path:
    """A page with the suites' overall tables side by side (``out/index.html``).

    Args:
        boards: ``(label, board folder)`` per suite, in page order; the folder is one
            :func:`write_leaderboard` wrote (its ``tables/overall.json`` is read), or None / a
            folder without a board for a suite whose results are not in yet (an empty
            slot that says so).
        out: folder of the page; links to each board are relative to it.
    """
    import json

    from uav_attitude_env.io import atomic_path

    e = html.escape
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = []
    for label, folder in boards:
        data = None
        table = Path(folder) / "tables" / "overall.json" if folder is not None else None
        if table is not None and table.is_file():
            try:
                data = json.loads(table.read_text())
            except ValueError:
                data = None
        if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
            cols.append(f"<section><h2>{e(label)}</h2><p class='slot'>No results for this "
                        "suite yet: its board appears here once it is built.</p></section>")
            continue
        view = View("overview-" + "".join(ch if ch.isalnum() else "-" for ch in label),
                    str(data.get("heading", label)), str(data.get("caption", "")),
                    [str(h) for h in data.get("headers", [])],
                    [[(str(c[0]), c[1] if is_number(c[1]) else None)
                      if isinstance(c, list) and len(c) == 2 else (str(c), None) for c in row]
                     for row in data["rows"] if isinstance(row, list) and row])
        link = html_link("full board", relative_link(Path(folder) / "index.html", out))
        cols.append(f"<section><h2>{e(label)}</h2><p>{link}</p>"
                    + view_html(view, {}, set()).split("\n", 1)[1] + "</section>")
    page = ("<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{e(title)}</title><style>{CSS}\n.side{{display:grid;"
            "grid-template-columns:repeat(auto-fit,minmax(min(100%,520px),1fr));gap:16px}"
            "\n.slot{color:#777;font-style:italic}</style></head><body>\n"
            f"<header><h1>{e(title)}</h1><p>Each suite's overall table (ranked by core "
            "scenarios solved, then success anywhere, then the normalised cost); click a "
            "column header to sort.</p></header>\n<div class='side'>" + "\n".join(cols)
            + f"</div>\n<script>{JS}</script>\n</body></html>\n")
    with atomic_path(out / "index.html") as tmp:
        tmp.write_text(page)
    return out / "index.html"
