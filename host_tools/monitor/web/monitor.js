// cutbox-monitor's page: one server-sent event stream (/events), drawn at most
// once per animation frame. Nothing is fetched from anywhere but this server.
// window.cutboxMonitor exposes what the page received and drew (tests read it).
"use strict";
(function () {
  const token = new URLSearchParams(location.search).get("token") || "";
  const WINDOW_S = 20;
  const $ = (id) => document.getElementById(id);
  const M = (window.cutboxMonitor = {
    updates: 0, draws: 0, states: [], points: {}, latency: [], errors: 0, connected: false,
    lastStatus: null, firstUpdateAt: null,
  });

  const plots = {};
  // Forces and errors are signed: a y range symmetric about 0 shows the sign at a glance.
  // The bound is rounded up to 1, 2 or 5 x 10^k so that it carries a tick label.
  const symmetric = (u, min, max) => {
    const m = Math.max(Math.abs(min || 0), Math.abs(max || 0), 0.01);
    const p = Math.pow(10, Math.floor(Math.log10(m)));
    const nice = [1, 2, 5, 10].map((k) => k * p).find((x) => x >= m);
    return [-nice, nice];
  };
  const series = {};
  function makePlot(id, names, labels) {
    const el = $(id);
    const data = [[]].concat(names.map(() => []));
    names.forEach((n) => { M.points[n] = 0; series[n] = { plot: id, index: names.indexOf(n) + 1 }; });
    const colors = ["#1f77b4", "#d62728", "#2ca02c"];
    const u = new uPlot({
      width: Math.max(300, el.clientWidth - 10), height: 140, legend: { show: names.length > 1 },
      scales: { x: { time: true }, y: { range: symmetric } },
      axes: [{ size: 30 }, { size: 56, space: 20 }],
      series: [{ label: "t" }].concat(names.map((n, i) => ({ label: labels[i], stroke: colors[i], width: 1.5,
        spanGaps: false }))),
    }, data, el);
    plots[id] = { u, data, names, dirty: false };
  }
  makePlot("plot-fm", ["fm_x", "fm_y", "fm_z"], ["x", "y", "z"]);
  makePlot("plot-flat", ["f_lat"], ["f_lat"]);
  makePlot("plot-dtot", ["d_tot_mm"], ["d_tot"]);
  makePlot("plot-yaw", ["yaw_err_deg"], ["yaw error"]);

  function addPoints(points) {
    for (const [t, vals] of points) {
      for (const id in plots) {
        const p = plots[id];
        const have = p.names.some((n) => n in vals);
        if (!have) continue;
        p.data[0].push(t);
        p.names.forEach((n, i) => {
          p.data[i + 1].push(n in vals ? vals[n] : null);
          if (n in vals) M.points[n] += 1;
        });
        p.dirty = true;
      }
    }
    for (const id in plots) {
      const p = plots[id];
      if (!p.dirty || p.data[0].length === 0) continue;
      const tEnd = p.data[0][p.data[0].length - 1];
      let cut = 0;
      while (cut < p.data[0].length && p.data[0][cut] < tEnd - WINDOW_S) cut++;
      if (cut > 0) p.data.forEach((a) => a.splice(0, cut));
    }
  }

  const text = (id, v) => { const el = $(id); if (el.textContent !== String(v)) el.textContent = v; };
  const yn = (b) => (b ? "yes" : "no");

  function render(s) {
    const box = $("state-box");
    const state = s.seen ? s.state : "no BOX_STATUS yet";
    box.className = "state " + (s.seen ? s.state : "unknown");
    text("state", state);
    document.body.dataset.state = s.seen ? s.state : "";
    if (s.seen && M.states[M.states.length - 1] !== s.state + "/" + s.mode) M.states.push(s.state + "/" + s.mode);
    if (!s.seen) return;
    text("mode", s.mode); text("phase", s.phase); text("cycle", s.cycle);
    text("fault", s.fault === "NONE" ? "none" : s.fault + " (" + s.subcode + ")");
    text("fault-words", s.fault === "NONE" ? "" : s.fault_words);
    text("event", s.event);
    for (const n of ["master", "slave"]) {
      const d = s.nodes[n]; const row = $("node-" + n);
      const cell = (cls, v, bad) => { const c = row.querySelector("." + cls); c.textContent = v; c.classList.toggle("bad", !!bad); };
      cell("present", d.absent ? "ABSENT" : "yes", d.absent);
      cell("enabled", yn(d.enabled));
      cell("age", d.age_ms == null ? "-" : d.age_ms.toFixed(1) + " ms (" + d.age_cycles + " cyc)");
      cell("echo", d.echo_fresh ? "fresh" : "stale", !d.echo_fresh);
      cell("limited", yn(d.limited), d.limited);
    }
    text("missed", s.missed_deadlines);
    text("wake", s.wake_latency_max_us == null ? "-" : s.wake_latency_max_us + " us");
    text("e2e", s.e2e_bad_total);
    text("auth", s.auth_bad ? s.auth_bad.master + " / " + s.auth_bad.slave + " / " + s.auth_bad.console : "-");
    text("rx", s.rx_dropped + " / " + s.rx_unknown + " / " + s.tx_failed);
    text("chain", s.chain_closed ? "closed" : "OPEN");
    text("busload", Object.entries(s.bus_load).map(([k, v]) => k + " " + (v == null ? "-" : (100 * v).toFixed(1) + " %")).join(", "));
    $("trace-note").hidden = !!s.trace_on;
  }

  function addEvents(evs) {
    const ol = $("events");
    for (const e of evs) {
      const li = document.createElement("li");
      li.className = e.kind;
      li.dataset.kind = e.kind;
      li.textContent = "cycle " + e.cycle + ": " + e.text;
      ol.insertBefore(li, ol.firstChild);
    }
    while (ol.children.length > 100) ol.removeChild(ol.lastChild);
  }

  let pending = null;
  function draw() {
    const msg = pending; pending = null;
    if (!msg) return;
    render(msg.status);
    for (const id in plots) {
      const p = plots[id];
      if (p.dirty) { p.u.setData(p.data); p.dirty = false; }
    }
    M.draws += 1;
    const newest = msg.status.newest_t;
    if (newest != null) {
      const lat = Date.now() / 1000 - newest;
      if (lat > -1 && lat < 60) {  // a live or followed bus (a log played back has its own clock)
        M.latency.push(lat);
        if (M.latency.length > 2000) M.latency.shift();
      }
    }
    const el = (performance.now() - M.firstUpdateAt) / 1000;
    const rate = el > 0 ? (M.updates / el).toFixed(1) : "-";
    const lat = M.latency.length ? (1000 * M.latency[M.latency.length - 1]).toFixed(0) + " ms" : "-";
    text("perf", "updates " + M.updates + " (" + rate + "/s), frame to screen " + lat);
  }

  function connect() {
    const es = new EventSource("/events?token=" + encodeURIComponent(token));
    es.addEventListener("open", () => { M.connected = true; text("link", "live"); });
    es.addEventListener("error", () => { M.connected = false; M.errors += 1; text("link", "reconnecting"); });
    es.addEventListener("status", (ev) => {
      const msg = JSON.parse(ev.data);
      if (M.firstUpdateAt === null) M.firstUpdateAt = performance.now();
      M.updates += 1;
      document.body.dataset.updates = M.updates;
      M.lastStatus = msg.status;
      addEvents(msg.events);
      addPoints(msg.points);
      if (pending === null) requestAnimationFrame(draw);
      pending = msg;
    });
  }

  fetch("/api/config?token=" + encodeURIComponent(token)).then((r) => r.json()).then((cfg) => {
    if (!cfg.requests) return;
    $("requests").hidden = false;
    for (const b of document.querySelectorAll("#requests button")) {
      b.addEventListener("click", () => {
        const body = { action: b.dataset.action };
        if (b.dataset.mode) body.mode = b.dataset.mode;
        text("request-result", "sending " + body.action + (body.mode ? " " + body.mode : "") + " ...");
        fetch("/api/request", { method: "POST", headers: { "Content-Type": "application/json", "X-Cutbox-Token": token },
          body: JSON.stringify(body) }).then((r) => r.json().then((d) => {
          text("request-result", body.action + ": " + (r.ok ? "sent, box " + (d.status ? d.status.state : "?") : "failed: " + (d.error || d.stderr || r.status)));
        }));
      });
    }
  }).catch(() => {});
  connect();
})();
