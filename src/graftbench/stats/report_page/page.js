// graftbench report page (stats/html_report.py inlines this file). Sorts and filters the results
// table, and fills in what only the last run knows -- the timeline, each cell's cache keys, commit,
// timings and peak memory -- from window.GRAFTBENCH_LAST_RUN (last_run.js beside the page, written
// by the engine after every run). Without that file the page keeps saying where to get it.
(function () {
  "use strict";
  const page = JSON.parse(document.getElementById("page-data").textContent);
  const run = window.GRAFTBENCH_LAST_RUN || null;
  const STAGE_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173"];
  const SVG = "http://www.w3.org/2000/svg";

  // ---- the results table: sort by a column, filter by the cell axes ------------------------------
  function setUpTable() {
    const table = document.getElementById("results-table");
    if (!table) return;
    const tbody = table.tBodies[0];
    const rows = Array.from(tbody.rows);
    const heads = Array.from(table.tHead.rows[0].cells);
    heads.forEach(function (th, col) {
      const button = th.querySelector("button");
      if (!button) return;
      button.addEventListener("click", function () {
        const dir = th.getAttribute("aria-sort") === "ascending" ? "descending" : "ascending";
        heads.forEach(function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", dir);
        const numeric = th.dataset.type === "number";
        const sign = dir === "ascending" ? 1 : -1;
        const sorted = rows.slice().sort(function (a, b) {
          const x = a.cells[col].dataset.value, y = b.cells[col].dataset.value;
          const c = numeric ? parseFloat(x) - parseFloat(y) : x.localeCompare(y);
          return c * sign || rows.indexOf(a) - rows.indexOf(b);
        });
        sorted.forEach(function (r) { tbody.appendChild(r); });
      });
    });
    const selects = Array.from(document.querySelectorAll("#results-filters select"));
    function apply() {
      let shown = 0;
      rows.forEach(function (r) {
        const ok = selects.every(function (s) { return !s.value || r.dataset[s.dataset.axis] === s.value; });
        r.hidden = !ok;
        if (ok) shown += 1;
      });
      document.getElementById("results-count").textContent = shown + " of " + rows.length + " runs shown";
    }
    selects.forEach(function (s) { s.addEventListener("change", apply); });
    apply();
  }

  // ---- volatile facts of each cell, from last_run.js ---------------------------------------------
  function seconds(v) { return v === null || v === undefined ? "?" : Number(v).toFixed(1) + " s"; }
  function mb(v) { return v === null || v === undefined ? "?" : Math.round(Number(v)) + " MB"; }

  function fact(node, name) {
    const c = node.computed || {};
    switch (name) {
      case "key": return node.key || "none (" + node.outcome + ")";
      case "commit":
        if (!node.commit) return "unknown";
        return node.commit.slice(0, 12) + (node.describe ? " (" + node.describe + ")" : "") + (node.dirty ? ", uncommitted changes" : "");
      case "freeze_digest": return node.freeze_digest || "unknown";
      case "outcome": return node.outcome + (node.error ? ": " + node.error : "");
      case "cost":
        if (!node.computed) return "no manifest";
        return seconds(c.wall_s) + " / " + seconds(c.cpu_s) + ", " + mb(c.peak_rss_mb) +
          (c.peak_gpu_mb !== null && c.peak_gpu_mb !== undefined ? " (GPU " + mb(c.peak_gpu_mb) + ")" : "") +
          (node.outcome === "computed" ? "" : "; computed " + (c.started || "earlier"));
      case "where": return node.computed ? (c.device || "?") + ", " + (c.host || "?") : "no manifest";
      default: return String(node[name]);
    }
  }

  function fillCells(byNode) {
    document.querySelectorAll("td[data-node]").forEach(function (td) {
      const node = byNode[td.dataset.node];
      td.textContent = node ? fact(node, td.dataset.fact) : "not in the last run";
      td.classList.add(node ? "filled" : "absent");
    });
    page.cells.forEach(function (cell) {
      const span = document.getElementById(cell.anchor + "-match");
      if (!span) return;
      const node = byNode[cell.evaluate];
      if (!node) {
        span.textContent = "(the last run did not consider this cell)";
      } else if (node.outputs && node.outputs["run.json"] === cell.run_json_sha256) {
        span.textContent = "(the same as the last run's " + cell.evaluate.split("[")[0] + " artifact)";
        span.className = "match ok";
      } else {
        span.textContent = "(differs from the last run's artifact: this page is older than " + page.last_run + ")";
        span.className = "match bad";
      }
    });
  }

  // ---- the timeline: one bar per node on its worker, coloured by stage, the critical path outlined
  function el(name, attrs, text) {
    const e = document.createElementNS(SVG, name);
    Object.keys(attrs).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function drawTimeline(body) {
    const nodes = run.nodes, lanes = run.timeline.lanes, span = Math.max(run.timeline.span_s, 1e-3);
    const colour = {};
    run.run.stages.forEach(function (s, i) { colour[s] = STAGE_COLOURS[i % STAGE_COLOURS.length]; });
    const left = 90, width = Math.max(600, Math.min(1100, body.clientWidth || 1000)), laneH = 22, top = 8;
    const plotW = width - left - 12, height = top + lanes.length * laneH + 26;
    const svg = el("svg", { width: width, height: height, viewBox: "0 0 " + width + " " + height, role: "img",
      "aria-label": "timeline of the last run", id: "timeline-svg" });
    lanes.forEach(function (lane, i) {
      svg.appendChild(el("text", { x: 4, y: top + i * laneH + 15, class: "lane-label" }, lane));
      svg.appendChild(el("line", { x1: left, x2: left + plotW, y1: top + (i + 1) * laneH, y2: top + (i + 1) * laneH, stroke: "#eee" }));
    });
    const step = niceStep(span / 6);
    for (let t = 0; t <= span + 1e-9; t += step) {
      const x = left + (t / span) * plotW;
      svg.appendChild(el("line", { x1: x, x2: x, y1: top, y2: top + lanes.length * laneH, stroke: "#f0f0f0" }));
      svg.appendChild(el("text", { x: x, y: height - 8, class: "tick", "text-anchor": "middle" }, Math.round(t) + " s"));
    }
    nodes.forEach(function (n) {
      const i = lanes.indexOf(n.lane);
      if (i < 0) return;
      const x = left + (n.start_s / span) * plotW;
      const reused = n.outcome !== "computed";
      const w = reused ? 3 : Math.max(2, ((n.end_s - n.start_s) / span) * plotW);
      const rect = el("rect", { x: x, y: top + i * laneH + 3, width: w, height: laneH - 6,
        fill: n.outcome === "failed" ? "#c62828" : colour[n.stage] || "#999", "fill-opacity": reused ? 0.45 : 0.9,
        stroke: n.critical ? "#000" : "none", "stroke-width": n.critical ? 1.6 : 0,
        class: "bar" + (n.critical ? " critical" : ""), "data-node": n.node, "data-outcome": n.outcome });
      const cost = n.computed ? seconds(n.computed.wall_s) : "no manifest";
      rect.appendChild(el("title", {}, n.node + ": " + n.outcome + ", " + cost + (n.critical ? ", on the critical path" : "")));
      svg.appendChild(rect);
    });
    body.appendChild(svg);
    const legend = document.createElement("p");
    legend.className = "stage-legend";
    run.run.stages.filter(function (s) { return nodes.some(function (n) { return n.stage === s; }); }).forEach(function (s) {
      const span = document.createElement("span");
      const i = document.createElement("i");
      i.style.background = colour[s];
      span.appendChild(i);
      span.appendChild(document.createTextNode(s));
      legend.appendChild(span);
    });
    body.appendChild(legend);
  }

  function niceStep(raw) {
    const mag = Math.pow(10, Math.floor(Math.log10(Math.max(raw, 1e-3))));
    return [1, 2, 5, 10].map(function (m) { return m * mag; }).find(function (s) { return s >= raw; });
  }

  function describeRun(body) {
    const count = {};
    run.nodes.forEach(function (n) { count[n.outcome] = (count[n.outcome] || 0) + 1; });
    const workers = run.timeline.lanes.filter(function (l) { return l !== "reused"; }).length;
    const parts = Object.keys(count).sort().map(function (k) { return count[k] + " " + k; });
    const p = document.createElement("p");
    p.id = "timeline-summary";
    p.textContent = "Run of profile " + run.run.profile + " from " + run.run.started + " to " + run.run.ended +
      " (" + seconds(run.run.wall_s) + "): " + run.nodes.length + " nodes, " + parts.join(", ") + ", on " +
      workers + " worker" + (workers === 1 ? "" : "s") + ". Bars: computed in this run, from start to end on " +
      "their worker; thin marks on the reused lane: nodes taken from the store (or skipped, failed) when their " +
      "inputs had settled. Outlined: the critical path.";
    body.appendChild(p);
    const path = document.createElement("p");
    path.id = "critical-path";
    path.textContent = "Critical path (" + run.timeline.critical_path.length + " nodes, ending at " +
      seconds(run.timeline.span_s) + "): " + run.timeline.critical_path.join(" \u2192 ");
    body.appendChild(path);
    const failed = run.nodes.filter(function (n) { return n.outcome === "failed"; });
    if (failed.length) {
      const f = document.createElement("p");
      f.className = "caution";
      f.textContent = "Failed in this run: " + failed.map(function (n) { return n.node + " (" + n.error + ")"; }).join("; ");
      body.appendChild(f);
    }
    if (run.run.profile !== page.profile) {
      const w = document.createElement("p");
      w.className = "caution";
      w.textContent = page.last_run + " describes profile " + run.run.profile + ", not " + page.profile + ".";
      body.appendChild(w);
    }
  }

  function fillRun() {
    if (!run) return;  // the page's own text already says where the file comes from
    const byNode = {};
    run.nodes.forEach(function (n) { byNode[n.node] = n; });
    fillCells(byNode);
    const body = document.getElementById("timeline-body");
    body.textContent = "";
    describeRun(body);
    drawTimeline(body);
  }

  setUpTable();
  fillRun();
  document.body.dataset.ready = "true";
})();
