"""The report page: one self-contained index.html (inline CSS and JS, images by relative path).

The per-query table sorts by clicking a header (numbers numerically, via each cell's data-v); the page
also sorts on load when its address ends in #sort=<column key>[:desc], so a sorted view can be linked.
"""

from __future__ import annotations

from html import escape
from typing import Any

CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;max-width:1400px;color:#222}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
th,td{border:1px solid #ddd;padding:3px 7px;text-align:right}
th{background:#f3f3f3;cursor:pointer;user-select:none}td.l,th.l{text-align:left}
th[data-order=asc]::after{content:" \\25B2"}th[data-order=desc]::after{content:" \\25BC"}
.panel{border:1px solid #ccc;border-radius:4px;margin:1em 0;padding:.6em}
.panel img{max-width:100%;vertical-align:top;margin:2px}.crop{max-height:160px}
.cat-good{color:#176f2c}.cat-bad{color:#a31515}.muted{color:#777}
"""

JS = """
function sortTable(table, key, dir) {
  const ths = Array.from(table.tHead.rows[0].cells);
  const col = ths.findIndex(th => th.dataset.key === key);
  if (col < 0) return;
  const th = ths[col];
  const asc = dir ? dir === 'asc' : th.dataset.order !== 'asc';
  const num = th.dataset.type === 'num';
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  const val = r => {
    const c = r.cells[col];
    const v = c.dataset.v !== undefined ? c.dataset.v : c.textContent;
    return num ? parseFloat(v) : v;
  };
  rows.sort((a, b) => { const x = val(a), y = val(b);
    const c = num ? (x - y) : String(x).localeCompare(String(y));
    return asc ? c : -c; });
  rows.forEach(r => body.appendChild(r));
  ths.forEach(h => { delete h.dataset.order; });
  th.dataset.order = asc ? 'asc' : 'desc';
}
document.querySelectorAll('table.sortable').forEach(t => {
  Array.from(t.tHead.rows[0].cells).forEach(
    th => th.addEventListener('click', () => sortTable(t, th.dataset.key)));
});
const m = /#sort=([A-Za-z0-9_]+)(?::(asc|desc))?/.exec(location.hash);
if (m) { sortTable(document.getElementById('queries'), m[1], m[2] || 'asc'); }
"""


def _fmt(v: Any, digits: int = 4) -> str:
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return escape(str(v))


def metric_table(metrics: dict[str, Any], keys: tuple[str, ...], labels: dict[str, str],
                 ci: dict[str, list[float]] | None) -> str:
    head = "<tr><th class=l>metric</th><th class=l>meaning</th><th>value</th>"
    head += "<th>95% CI</th></tr>" if ci else "</tr>"
    body = []
    for k in keys:
        v = metrics[k]
        cells = f"<td class=l>{escape(k)}</td><td class=l>{escape(labels.get(k, k))}</td><td>{_fmt(v)}</td>"
        if ci:
            c = ci.get(k)
            cells += f"<td>[{c[0]:.4f}, {c[1]:.4f}]</td>" if c else "<td></td>"
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead>{head}</thead><tbody>{''.join(body)}</tbody></table>"


# (key, header, type, left-aligned)
QUERY_COLUMNS = (
    ("query_index", "#", "num"),
    ("clip", "clip / ann / qset", "str"),
    ("category", "category", "str"),
    ("tiou", "tIoU", "num"),
    ("stiou", "stIoU", "num"),
    ("recovery", "recovery %", "num"),
    ("success", "success", "num"),
    ("score", "score", "num"),
    ("rank", "rank", "num"),
    ("pred", "predicted frames", "str"),
    ("gt", "GT frames", "str"),
)


def query_table(rows: list[dict[str, Any]], panel_ids: set[int]) -> str:
    head = "".join(
        f'<th data-key="{k}" data-type="{t}"{" class=l" if t == "str" else ""}>{escape(h)}</th>'
        for k, h, t in QUERY_COLUMNS
    )
    body = []
    for r in rows:
        i = r["query_index"]
        name = f"{r['clip_uid']} / {r['annotation_index']} / {r['qset_id']}"
        link = f'<a href="#q{i}">{escape(name)}</a>' if i in panel_ids else escape(name)
        rec = 100.0 * r["recovered_frames"] / r["gt_frames"] if r["gt_frames"] else 0.0
        pred = "empty" if r["pred_end"] < r["pred_start"] else f"{r['pred_start']}-{r['pred_end']}"
        cat_cls = "cat-good" if r["category"] == "good" else "cat-bad"
        cells = [
            f'<td data-v="{i}">{i}</td>',
            f'<td class=l data-v="{escape(name)}">{link}</td>',
            f'<td class="l {cat_cls}">{escape(r["category"])}</td>',
            f'<td data-v="{r["tiou"]!r}">{r["tiou"]:.3f}</td>',
            f'<td data-v="{r["stiou"]!r}">{r["stiou"]:.3f}</td>',
            f'<td data-v="{rec!r}">{rec:.1f}</td>',
            f'<td data-v="{r["success"]}">{"yes" if r["success"] else "no"}</td>',
            f'<td data-v="{r["score"]!r}">{r["score"]:.4f}</td>',
            f'<td data-v="{r["rank"]}">{r["rank"]}</td>',
            f"<td class=l>{pred}</td>",
            f"<td class=l>{r['gt_start']}-{r['gt_end']}</td>",
        ]
        body.append(f"<tr>{''.join(cells)}</tr>")
    return (f'<table id="queries" class="sortable"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table>")


def category_table(counts: dict[str, int], n: int) -> str:
    body = "".join(f"<tr><td class=l>{escape(k)}</td><td>{v}</td><td>{100.0 * v / n:.1f}</td></tr>"
                   for k, v in counts.items())
    return ("<table><thead><tr><th class=l>failure category</th><th>queries</th><th>%</th></tr></thead>"
            f"<tbody>{body}</tbody></table>")


def panel(r: dict[str, Any], images: dict[str, str], note: str) -> str:
    i = r["query_index"]
    title = (f"#{i} {escape(str(r['clip_uid']))} ann {r['annotation_index']} q{escape(r['qset_id'])}"
             f"{' - ' + escape(r['object_title']) if r.get('object_title') else ''}")
    facts = (f"<b>{escape(r['category'])}</b>: tIoU {r['tiou']:.3f}, stIoU {r['stiou']:.3f}, "
             f"recovered {r['recovered_frames']}/{r['gt_frames']} GT frames, score {r['score']:.4f}, "
             f"rank {r['rank']}")
    imgs = []
    for key, alt, cls in (("crop", "visual crop", "crop"), ("curve", "score curve", ""),
                          ("strip", "frames with GT (green) and predicted (red) boxes", "")):
        if key in images:
            imgs.append(f'<img src="{escape(images[key])}" alt="{alt}" class="{cls}">')
    extra = f'<p class="muted">{escape(note)}</p>' if note else ""
    return f'<div class="panel" id="q{i}"><h3>{title}</h3><p>{facts}</p>{"".join(imgs)}{extra}</div>'


def _query_link(i: int, panel_ids: set[int]) -> str:
    return f'<a href="#q{i}">#{i}</a>' if i in panel_ids else f"#{i}"


def compare_section(cmp: dict[str, Any], panel_ids: set[int]) -> str:
    head = ("<tr><th class=l>metric</th><th>other (A)</th><th>this (B)</th><th>B - A</th>"
            "<th>95% CI of B - A</th><th>better / worse / tied</th><th>sign p</th><th>Wilcoxon p</th></tr>")
    body = []
    for k, m in cmp["metrics"].items():
        st = m["sign_test"]
        ci = f"[{m['ci95'][0]:+.4f}, {m['ci95'][1]:+.4f}]" if m["ci95"] else ""
        body.append(f"<tr><td class=l>{escape(k)}</td><td>{m['a']:.4f}</td><td>{m['b']:.4f}</td>"
                    f"<td>{m['diff']:+.4f}</td><td>{ci}</td>"
                    f"<td>{st['better']} / {st['worse']} / {st['tied']}</td><td>{st['p']:.3g}</td>"
                    f"<td>{m['wilcoxon_p']:.3g}</td></tr>")
    lists = []
    for title, rows in (("improved most", cmp["improved"]), ("worsened most", cmp["worsened"])):
        items = "".join(
            f'<li>{_query_link(r["query_index"], panel_ids)} {escape(str(r["clip_uid"]))} '
            f'ann {r["annotation_index"]} q{escape(r["qset_id"])}: stIoU {r["stiou_a"]:.3f} &rarr; '
            f'{r["stiou_b"]:.3f}, tIoU {r["tiou_a"]:.3f} &rarr; {r["tiou_b"]:.3f}</li>'
            for r in rows) or "<li>none</li>"
        lists.append(f"<h3>{title}</h3><ul>{items}</ul>")
    return (f"<p>A = {escape(cmp['a'])}, B = {escape(cmp['b'])}; {cmp['num_queries']} queries, "
            f"{cmp['bootstrap']['n']} paired bootstrap resamples. p-values: two-sided exact sign test and "
            "Wilcoxon signed-rank over queries, on the per-query quantity behind each metric.</p>"
            f"<table><thead>{head}</thead><tbody>{''.join(body)}</tbody></table>{''.join(lists)}")


def page(title: str, sections: list[tuple[str, str]]) -> str:
    """sections: (heading, HTML body) -> the whole document."""
    body = "".join(f"<h2>{escape(h)}</h2>{b}" for h, b in sections)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>'
            f"<style>{CSS}</style></head><body><h1>{escape(title)}</h1>{body}"
            f"<script>{JS}</script></body></html>\n")
