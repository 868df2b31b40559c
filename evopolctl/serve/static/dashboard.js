// evopolctl serve: the pages' plots (plotly.js, served from the plotly package) and their polling.
"use strict";

// The tool bar stands on the right, beside the plot: above it, it hid the title.
const LAYOUT = {margin: {l: 60, r: 40, t: 40, b: 50}, height: 320, hovermode: "closest", modebar: {orientation: "v"}};

function layout(title, x, y, extra) {
  return Object.assign({}, LAYOUT, {title: {text: title}, xaxis: {title: {text: x}}, yaxis: {title: {text: y}}}, extra || {});
}

async function getJson(url) {
  const res = await fetch(url, {credentials: "same-origin"});
  if (!res.ok) { throw new Error(url + ": " + res.status); }
  return res.json();
}

// After a slow answer, a poll waits this many times as long as the answer took: a page the
// server takes long to make (a sort of 10 000 runs) costs it a fifth of its time at most.
const SLOW_ANSWER_WAIT = 4;

// Polls now, then again after each answer (never two requests at once: a poll in flight is
// waited for, never joined by another), `ms` after it or SLOW_ANSWER_WAIT times as long as it
// took, whichever is longer.
function every(ms, step) {
  const tick = async () => {
    const began = performance.now();
    let wait = ms;
    try { wait = (await step()) || ms; } catch (e) { console.warn(e.message); }
    setTimeout(tick, Math.max(wait, SLOW_ANSWER_WAIT * (performance.now() - began)));
  };
  tick();
}

// The runs page: its table's rows are re-rendered by the server and swapped in, checks kept.
function pollRows(ms) {
  const table = document.getElementById("runs");
  const picked = new Set();
  table.addEventListener("change", (e) => {
    if (e.target.classList.contains("pick")) { e.target.checked ? picked.add(e.target.value) : picked.delete(e.target.value); }
  });
  document.getElementById("compare").addEventListener("click", () => {
    if (picked.size) { window.location = "/compare?runs=" + Array.from(picked).join(","); }
  });
  every(ms, async () => {
    const q = new URLSearchParams(table.dataset.query);
    q.set("fragment", "rows");
    const res = await fetch("/?" + q.toString(), {credentials: "same-origin"});
    if (!res.ok) { return; }
    document.getElementById("rows").innerHTML = await res.text();
    table.querySelectorAll(".pick").forEach((box) => { box.checked = picked.has(box.value); });
  });
}

// The run page: curves per rollout grow as the run learns; one rollout's policy and traces.
function runPage(runId, figureLabel, ms) {
  const base = "/api/runs/" + runId;
  const curves = [["plot-reward", "reward", "reward"], ["plot-headline", figureLabel, "headline"],
                  ["plot-knots", "knots (resolution)", "resolution"]];
  curves.forEach(([div, title]) => {
    Plotly.newPlot(div, [{x: [], y: [], mode: "lines", name: title}],  // lines: a marker per rollout redraws slowly
                   layout(title + " per rollout", "rollout", title), {responsive: true});
    document.getElementById(div).on("plotly_click", (e) => choose(e.points[0].x));
  });
  const input = document.getElementById("rollout");
  input.addEventListener("change", () => choose(Number(input.value)));
  let after = -1, shown = null;

  async function choose(index) {
    input.value = index;
    shown = index;
    const policy = await getJson(base + "/rollouts/" + index + "/policy");
    const lines = [];
    policy.curves.forEach((c) => {
      lines.push({x: c.x, y: c.y, mode: "lines", name: c.name});
      lines.push({x: c.knots_x, y: c.knots_y, mode: "markers", name: c.name + " knots"});
    });
    Plotly.react("plot-policy", lines, layout("policy of rollout " + index, policy.x_label, policy.y_label));
    const plots = await getJson(base + "/rollouts/" + index + "/traces");
    const holder = document.getElementById("traces");
    holder.replaceChildren();
    plots.forEach((p, i) => {
      const div = document.createElement("div");
      div.className = "plot wide rollout-trace";
      div.id = "trace-" + i;
      holder.appendChild(div);
      const extra = p.equal_axes ? {yaxis: {title: {text: p.y_label}, scaleanchor: "x"}} : {};
      Plotly.newPlot(div, p.lines.map((l) => ({x: l.x, y: l.y, mode: "lines", name: l.name, connectgaps: false})),
                     layout(p.title + " (rollout " + index + ")", p.x_label, p.y_label || "", extra));
    });
  }

  async function poll() {
    const doc = await getJson(base + "/rollouts?after=" + after);
    if (doc.index.length) {
      const data = {reward: doc.reward, headline: doc.headline, resolution: doc.resolution};
      curves.forEach(([div, , key]) => Plotly.extendTraces(div, {x: [doc.index], y: [data[key]]}, [0]));
      after = doc.index[doc.index.length - 1];
    }
    document.getElementById("n_rollouts").textContent = doc.n_rollouts;
    const status = document.getElementById("status");
    status.textContent = doc.status;
    status.className = "status " + doc.status;
    if (shown === null && doc.n_rollouts > 0) {  // the first rollouts: draw one, while the curves go on
      choose(Math.min(Number(input.value), doc.n_rollouts - 1)).catch((e) => console.warn(e.message));
    }
    return doc.live || doc.status === "pending" ? ms : 5 * ms;  // a finished run changes no more
  }
  every(ms, poll);
}

// The compare page: every run's curves overlaid.
function comparePage(curves) {
  [["plot-compare-reward", "reward"], ["plot-compare-headline", "headline"]].forEach(([div, key]) => {
    const title = key === "reward" ? "reward" : curves.length ? curves[0].figure : key;
    Plotly.newPlot(div, curves.map((c) => ({x: c.index, y: c[key], mode: "lines", name: "run " + c.run_id})),
                   layout(title + " per rollout", "rollout", title), {responsive: true});
  });
}

// The study page: the outcome against each swept setting, and parallel coordinates over both.
function studyPage(doc) {
  const outcome = doc.dimensions.find((d) => !doc.swept.includes(d));
  const variants = Array.from(new Set(doc.rows.map((r) => r.variant)));
  const swept = doc.swept[0];
  Plotly.newPlot("plot-savings", variants.map((v) => {
    const rows = doc.rows.filter((r) => r.variant === v);
    return {x: rows.map((r) => r[swept]), y: rows.map((r) => r[outcome]), mode: "lines+markers", name: v};
  }), layout((outcome || "") + " against " + swept, swept, outcome || ""), {responsive: true});
  const numeric = doc.dimensions.filter((d) => doc.rows.some((r) => typeof r[d] === "number"));
  Plotly.newPlot("plot-parallel", [{
    type: "parcoords",
    line: {color: doc.rows.map((r) => variants.indexOf(r.variant)), colorscale: "Viridis"},
    dimensions: numeric.map((d) => ({label: d, values: doc.rows.map((r) => (typeof r[d] === "number" ? r[d] : NaN))})),
  }], Object.assign({}, LAYOUT, {height: 420, title: {text: "swept settings and outcomes (colour: variant " +
                                                                 variants.join(", ") + ")"}}), {responsive: true});
}
