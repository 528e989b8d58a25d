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


# with frame truth: (key, header, type, digits) of the per-query diagnostics (eval/diagnostics.py)
DIAGNOSTIC_COLUMNS = (
    ("cause", "cause (frame truth)", "str", 0),
    ("presence_auc", "presence AUC", "num", 3),
    ("window_precision", "window precision %", "num", 1),
    ("window_recall", "window recall %", "num", 1),
)


def _extra_cell(r: dict[str, Any], key: str, kind: str, digits: int) -> str:
    """A diagnostic's cell; n/a (sorted first, as -1) where the query has none or it is undefined."""
    v = r.get(key)
    if kind == "str":
        text = "n/a" if v is None else str(v)
        cls = "cat-good" if v == "good" else "cat-bad" if v is not None else "muted"
        return f'<td class="l {cls}" data-v="{escape(text)}">{escape(text)}</td>'
    if v is None or v != v:  # NaN: no frame of a class, an empty window
        return '<td data-v="-1" class="muted">n/a</td>'
    return f'<td data-v="{float(v)!r}">{float(v):.{digits}f}</td>'


def query_table(rows: list[dict[str, Any]], panel_ids: set[int], extra: tuple = ()) -> str:
    """The sortable per-query table; `extra`: DIAGNOSTIC_COLUMNS (with frame truth) or none."""
    columns = [*QUERY_COLUMNS, *((k, h, t) for k, h, t, _ in extra)]
    head = "".join(
        f'<th data-key="{k}" data-type="{t}"{" class=l" if t == "str" else ""}>{escape(h)}</th>'
        for k, h, t in columns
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
            *(_extra_cell(r, k, t, d) for k, _, t, d in extra),
        ]
        body.append(f"<tr>{''.join(cells)}</tr>")
    return (f'<table id="queries" class="sortable"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table>")


def category_table(counts: dict[str, int], n: int, what: str = "failure category") -> str:
    body = "".join(f"<tr><td class=l>{escape(k)}</td><td>{v}</td><td>{100.0 * v / n:.1f}</td></tr>"
                   for k, v in counts.items())
    return (f"<table><thead><tr><th class=l>{escape(what)}</th><th>queries</th><th>%</th></tr></thead>"
            f"<tbody>{body}</tbody></table>")


def _pct(v: float, digits: int = 1) -> str:
    return "n/a" if v != v else f"{100.0 * v:.{digits}f}"


def _num(v: float, digits: int = 3) -> str:
    return "n/a" if v != v else f"{v:.{digits}f}"


def diagnostics_section(summary: dict[str, Any], source: str, n_queries: int) -> str:
    """eval.diagnostics.summarize_diagnoses -> the presence AUC and window table, the per-GT-frame box
    table by object size and the cause table."""
    from eval.diagnostics import CAUSES, SIZE_BINS, SIZE_LABELS

    n, pres, w = summary["queries"], summary["presence"], summary["window"]
    intro = (f"<p>Frame truth {escape(source)}: {n} of {n_queries} queries (those with a per-query "
             "record). Presence AUC: the ROC AUC of the per-frame score, GT response-track frames against "
             "the searched frames where the target is absent (earlier occurrences left out); the mean over "
             f"queries is the primary number ({pres['queries']} queries have both kinds of frame), pooled "
             "ranks every query's frames together. Window precision: share of the predicted window's frames "
             "on the GT track; recall: share of the searched GT frames in the window; means over the queries "
             "with a non-empty window, pooled = sums over every query.</p>")
    head = "<tr><th class=l>diagnostic</th><th>mean over queries</th><th>pooled</th></tr>"
    body = (f"<tr><td class=l>presence AUC</td><td>{_num(pres['auc'])}</td>"
            f"<td>{_num(pres['auc_pooled'])}</td></tr>"
            f"<tr><td class=l>window precision %</td><td>{_pct(w['precision'])}</td>"
            f"<td>{_pct(w['precision_pooled'])}</td></tr>"
            f"<tr><td class=l>window recall %</td><td>{_pct(w['recall'])}</td>"
            f"<td>{_pct(w['recall_pooled'])}</td></tr>"
            f"<tr><td class=l>empty windows (queries)</td><td>{w['empty_windows']}</td><td></td></tr>")
    table = f'<table id="diag-summary"><thead>{head}</thead><tbody>{body}</tbody></table>'
    bhead = ("<tr><th class=l>GT box size</th><th>GT frames</th><th>centre in box %</th>"
             "<th>IoU &ge; 0.5 %</th><th>IoU &ge; 0.5 | centre in %</th><th>area ratio q1</th>"
             "<th>median</th><th>q3</th></tr>")
    brows = []
    for part in ("all", *SIZE_BINS):
        f = summary["frames"][part]
        label = "all" if part == "all" else SIZE_LABELS[part]
        brows.append(f"<tr><td class=l>{escape(label)}</td><td>{f['frames']}</td>"
                     f"<td>{_pct(f['centre_in_box'])}</td><td>{_pct(f['iou50'])}</td>"
                     f"<td>{_pct(f['iou50_given_centre'])}</td><td>{_num(f['area_ratio_q1'], 2)}</td>"
                     f"<td>{_num(f['area_ratio_median'], 2)}</td><td>{_num(f['area_ratio_q3'], 2)}</td></tr>")
    boxes = ("<h3>Per-frame boxes on the searched GT frames, by GT box area</h3>"
             "<p>The per-frame box of the record (before the window is chosen) on every searched GT frame; "
             "area ratio = predicted / GT area, over the frames with a box.</p>"
             f'<table id="diag-boxes"><thead>{bhead}</thead><tbody>{"".join(brows)}</tbody></table>')
    causes = ("<h3>Causes</h3><p>First rule that applies: missed (empty window); fired only where absent; "
              "earlier occurrence (on the target, never on the GT track); ran into absent frames (on the GT "
              "track, with more than 2 consecutive absent frames or over 25 % of its frames absent); loose "
              "box (fewer than half of the overlap frames with IoU &ge; 0.5); good.</p>"
              + category_table({c: summary["causes"][c] for c in CAUSES}, max(1, n), "cause")
              .replace("<table>", '<table id="diag-causes">', 1))
    return intro + table + boxes + causes + in_view_section(summary)


def in_view_section(summary: dict[str, Any]) -> str:
    """The figures with the frame truth's in-view frames (absent, but part of the target in view) set
    aside, when it marks any; else nothing."""
    from eval.diagnostics import CAUSES

    iv = summary.get("in_view")
    if iv is None or not iv["frames_left_out"] and not iv["window_in_view"]:
        return ""
    cells = (("presence AUC, in-view frames left out", _num(iv["auc"])),
             ("in-view frames left out of the AUC", str(iv["frames_left_out"])),
             ("window frames on another occurrence %", _pct(iv["window_other"])),
             ("window frames absent but in view %", _pct(iv["window_in_view"])),
             ("window frames absent %", _pct(iv["window_absent"])))
    rows = "".join(f"<tr><td class=l>{k}</td><td>{v}</td></tr>" for k, v in cells)
    return ("<h3>Absent frames with the target in view</h3><p>The frame truth marks frames its source calls "
            "absent although part of the target is in view (a motorbike half out of the picture). Above they "
            "count as absent; here they are set aside: left out of the presence AUC's negatives, counted "
            "apart in the window, and as showing the target in the causes.</p>"
            f'<table id="diag-in-view"><tbody>{rows}</tbody></table>'
            + category_table({c: iv["causes"][c] for c in CAUSES}, max(1, iv["queries"]), "cause")
            .replace("<table>", '<table id="diag-in-view-causes">', 1))


def panel(r: dict[str, Any], images: dict[str, str], note: str) -> str:
    i = r["query_index"]
    title = (f"#{i} {escape(str(r['clip_uid']))} ann {r['annotation_index']} q{escape(r['qset_id'])}"
             f"{' - ' + escape(r['object_title']) if r.get('object_title') else ''}")
    facts = (f"<b>{escape(r['category'])}</b>: tIoU {r['tiou']:.3f}, stIoU {r['stiou']:.3f}, "
             f"recovered {r['recovered_frames']}/{r['gt_frames']} GT frames, score {r['score']:.4f}, "
             f"rank {r['rank']}")
    if "cause" in r:  # with frame truth
        facts += (f"; frame truth: <b>{escape(r['cause'])}</b>, presence AUC {_num(r['presence_auc'])}, "
                  f"window precision {_num(r['window_precision'], 1)} %, "
                  f"recall {_num(r['window_recall'], 1)} %")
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
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="generator" content="eagle report"><title>{escape(title)}</title>'
            f"<style>{CSS}</style></head><body><h1>{escape(title)}</h1>{body}"
            f"<script>{JS}</script></body></html>\n")
