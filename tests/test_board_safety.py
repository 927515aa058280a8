"""A board that cannot run script: crafted policy ids and file names stay text, links stay
relative and percent-encoded, plots do not parse mathtext, a failure leaves the previous
board intact; and fuzzed result files are refused with one line or accepted."""

from __future__ import annotations

import copy
import json
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uav_attitude_env.evaluation import leaderboard as lb
from uav_attitude_env.evaluation import scoring as sc

ROOT = Path(__file__).resolve().parents[1]
CRAFTED = [
    "javascript:alert(1)",
    "<script>alert(1)</script>",
    "a' onmouseover='alert(1)",
    r"$\frac{1}{$ \badcommand",
    "$x$",
    "../../../etc/passwd",
    "data:text/html,<b>x</b>",
    "%0a%3Cscript%3E",
    "rtl\u202eevil",
]


class Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.scripts = 0

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        self.scripts += tag == "script"


def _crafted_board(tmp_path: Path, plots: bool = True) -> tuple[Path, list[str]]:
    base = json.loads((ROOT / "results" / "v1" / "pd.json").read_text())
    keep = ("paper2022", "sweep-disturbance-x2")  # two entries keep the plots quick
    base["entries"] = {k: v for k, v in base["entries"].items() if k in keep}
    files = []
    for i, pid in enumerate(CRAFTED):
        r = copy.deepcopy(base)
        r["policy"]["policy_id"] = pid
        d = tmp_path / f"in{i}"
        d.mkdir()
        # the file name carries the crafted string too (minus the path separator)
        f = d / (pid.replace("/", "_") + ".json")
        f.write_text(json.dumps(r))
        files.append(f)
    return tmp_path / "board", [str(f) for f in files]


def test_crafted_ids_stay_text_and_links_stay_relative(tmp_path):
    out, files = _crafted_board(tmp_path)
    lb.write_leaderboard(files, out)
    page = (out / "index.html").read_text()
    p = Tags()
    p.feed(page)
    assert p.scripts == 1  # only the page's own sorting script
    assert "<script>alert" not in page and "onmouseover='alert" not in page
    for tag, a in p.tags:
        assert not any(k.startswith("on") for k in a), (tag, a)
        for k in ("href", "src"):
            if k in a:
                u = a[k]
                assert urlsplit(u).scheme == "" and not u.startswith(("/", "\\")), u
                if not u.startswith("#"):
                    # a relative path that resolves to a file the board links to
                    assert (out / unquote(u)).resolve().is_file(), u
    # every crafted id appears escaped in the overall table, and its config is its own
    cfgs = {a["href"] for t, a in p.tags if t == "a" and a["href"].startswith("configs/")}
    assert len(cfgs) == len(CRAFTED) + 3
    names = {json.loads((out / unquote(c)).read_text())["policy_id"] for c in cfgs}
    assert set(CRAFTED) <= names
    for png in ("bars_itae.png", "pareto_itae.png"):
        assert (out / png).stat().st_size > 1000
    assert "javascript:" not in "".join(a.get("href", "") for _, a in p.tags)


def test_href_refuses_absolute_paths_and_encodes_schemes():
    assert lb.href("javascript:alert(1)") == "javascript%3Aalert%281%29"
    assert lb.href("/etc/passwd") == "" and lb.href("a\nb") == ""
    assert lb.href("../results/v1/pd.json") == "../results/v1/pd.json"


def test_a_failure_leaves_the_previous_board_intact(tmp_path, monkeypatch):
    files = [str(ROOT / "results" / "v1" / "pd.json")]
    out = tmp_path / "board"
    lb.write_leaderboard(files, out, plots=False)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def boom(*a, **k):
        raise RuntimeError("plotting failed")

    from uav_attitude_env.evaluation import plots

    monkeypatch.setattr(plots, "draw_plots", boom)
    with pytest.raises(RuntimeError, match="plotting failed"):
        lb.write_leaderboard(files + [str(ROOT / "results" / "v1" / "rfc-a.json")], out)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before  # nothing replaced, no temporary folder left


# ---------------------------------------------------------------------- fuzzing
_BASE = json.loads((ROOT / "results" / "v1" / "rfc-a.json").read_text())
_json = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20)
    | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
    max_leaves=6)


def _paths(obj, prefix=(), depth=0):
    yield prefix
    if depth >= 6:
        return
    if isinstance(obj, dict):
        for k in list(obj)[:6]:
            yield from _paths(obj[k], prefix + (k,), depth + 1)
    elif isinstance(obj, list):
        for i in range(min(3, len(obj))):
            yield from _paths(obj[i], prefix + (i,), depth + 1)


_ALL_PATHS = [p for p in _paths(_BASE) if p]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.sampled_from(_ALL_PATHS), _json | st.just("__delete__")),
                      min_size=1, max_size=3))
def test_fuzzed_result_files_are_refused_with_a_reason_or_accepted(tmp_path_factory, edits):
    r = copy.deepcopy(_BASE)
    for path, value in edits:
        node = r
        try:
            for k in path[:-1]:
                node = node[k]
            if value == "__delete__":
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    f = tmp_path_factory.mktemp("fuzz") / "r.json"
    f.write_text(json.dumps(r))
    try:
        results, apart = lb.load_board([f])
    except sc.ResultFileError as e:
        assert "\n" not in str(e) and str(f) in str(e)
        return
    for _, why in apart:
        assert why and "\n" not in why
    lb.views(results)  # what is accepted renders


def test_overview_slots_and_crafted_tables(tmp_path):
    board = tmp_path / "v1"
    (board / "tables").mkdir(parents=True)
    (board / "tables" / "overall.json").write_text(json.dumps({
        "heading": "<script>x</script>", "caption": "c", "headers": ["policy", "rank"],
        "rows": [[["javascript:alert(1)", None], ["1", 1]], "junk", [["x"], 3]]}))
    bad = tmp_path / "v3"
    (bad / "tables").mkdir(parents=True)
    (bad / "tables" / "overall.json").write_text("{not json")
    page = lb.write_overview([("v1", board), ("<b>v2</b>", None), ("v3", bad)],
                             tmp_path).read_text()
    p = Tags()
    p.feed(page)
    assert p.scripts == 1 and "<script>x" not in page and "<b>v2" not in page
    assert page.count("No results for this suite yet") == 2
    assert "javascript:alert(1)" in page  # as text in a cell, never as a link
    assert not any("javascript" in a.get("href", "") for _, a in p.tags)
