// The desk's page: samples from the WebSocket plotted with Plotly (served from the installed
// plotly wheel), commands through the same REST API a script uses.
"use strict";
const WINDOW_POINTS = 1000;  // 10 s at 100 samples/s: the scrolling window
const desk = { token: null, role: "read-only", frames: 0, lastTip: [NaN, NaN], pending: [],
               state: null, gains: null };
window.desk = desk;

const $ = (id) => document.getElementById(id);
const layout = (title, xtitle, ytitle) => ({
  title: { text: title, font: { size: 13 } }, margin: { l: 55, r: 10, t: 30, b: 40 },
  xaxis: { title: xtitle }, yaxis: { title: ytitle }, legend: { orientation: "h", y: -0.25 },
});
const line = (name) => ({ x: [], y: [], mode: "lines", name });

function makePlots() {
  for (const axis of ["x", "y"]) {
    Plotly.newPlot(`plot-${axis}`, [line(`p (tip) ${axis}`), line(`p_pzt (tube) ${axis}`),
                                    line(`p* ${axis}`)],
                   layout(`${axis} axis`, "t (s)", `${axis} (µm)`), { responsive: true });
  }
  Plotly.newPlot("plot-xy", [line("tip path"),
                             { x: [], y: [], mode: "markers", name: "p*", marker: { size: 9 } }],
                 { ...layout("x-y path of the tip", "x (µm)", "y (µm)"),
                   yaxis: { title: "y (µm)", scaleanchor: "x" } }, { responsive: true });
  Plotly.newPlot("plot-v", [line("voltage x"), line("voltage y")],
                 layout("tube voltages", "t (s)", "V"), { responsive: true });
  Plotly.newPlot("plot-e", [line("error x (p* - p)"), line("error y (p* - p)")],
                 layout("error", "t (s)", "µm"), { responsive: true });
}

function show(text, ok) {
  const box = $("message");
  box.textContent = text;
  box.className = ok ? "ok" : "error";
}

async function api(path, body) {
  const headers = { "Content-Type": "application/json" };
  if (desk.token) headers["X-Desk-Token"] = desk.token;
  const response = await fetch(`/api/${path}`, { method: "POST", headers,
                                                  body: JSON.stringify(body || {}) });
  const data = await response.json();
  if (!response.ok) {
    show(`refused (${response.status}): ${data.error}`, false);
    return { refused: true, status: response.status, ...data };
  }
  show(`${path}: done`, true);
  if (data.state) updateState(data.state);
  return data;
}

function number(id) { return Number($(id).value); }

function wire() {
  $("start").onclick = () => api("start");
  $("stop").onclick = () => api("stop");
  $("reset").onclick = () => api("reset");
  $("apply-law").onclick = () => api("law", { law: $("law").value });
  $("apply-gains").onclick = async () => {
    $("confirm-gains").hidden = true;
    const result = await api("gains", { Kt: number("kt"), bt: number("bt") });
    if (result.refused && result.unstable) $("confirm-gains").hidden = false;
  };
  $("confirm-gains").onclick = async () => {
    $("confirm-gains").hidden = true;
    await api("gains", { Kt: number("kt"), bt: number("bt"), confirm: true });
  };
  $("apply-setpoint").onclick = () => api("setpoint", { x_um: number("sp-x"),
                                                         y_um: number("sp-y") });
  $("apply-scan").onclick = () => api("scan", {
    pattern: $("pattern").value, amplitude_um: number("scan-a"), duration_s: number("scan-t"),
    frequency_x_hz: number("scan-fx"), frequency_y_hz: number("scan-fy"), repeat: true });
  $("record-start").onclick = () => api("record", { action: "start" });
  $("record-stop").onclick = async () => {
    const result = await api("record", { action: "stop" });
    if (result.record) {
      const link = document.createElement("a");
      link.href = `/api/records/${result.record.name}`;
      link.textContent = `${result.record.name} (${result.record.rows} rows)`;
      link.download = result.record.name;
      $("records").append(link, document.createElement("br"));
    }
  };
  $("take-control").onclick = () => desk.socket.send(JSON.stringify({ type: "take_control" }));
}

function setRole(role, token) {
  desk.role = role;
  desk.token = token || null;
  $("role").textContent = role === "control" ? "(controlling)" : "(read-only)";
  $("role").className = role;
  for (const element of document.querySelectorAll("#controls button, #controls input, " +
                                                  "#controls select")) {
    element.disabled = role !== "control";
  }
  $("take-control").hidden = role === "control";
  $("take-control").disabled = false;
}

function updateState(s) {
  desk.state = s;
  const law = $("law");
  if (law.options.length === 0) {
    for (const name of s.laws) law.add(new Option(name, name));
  }
  if (desk.gains === null) {  // fill the inputs once; later the user's entries stay
    $("kt").value = s.gains.Kt; $("bt").value = s.gains.bt; law.value = s.law;
  }
  desk.gains = s.gains;
  $("gains-now").textContent = `Kt = ${s.gains.Kt} N/m, bt = ${s.gains.bt} N s/m`;
  const flag = (on) => `<span class="${on ? "flag-on" : ""}">${on}</span>`;
  const rows = [
    ["running", flag(s.running)], ["law", s.law], ["faulted", flag(s.faulted)],
    ["faults", s.faults.join(", ") || "none"], ["saturated", flag(s.saturated)],
    ["overruns", s.overruns], ["slips", s.slips], ["t (s)", s.time_s.toFixed(3)],
    ["p* (µm)", `${s.setpoint_um.x_um.toFixed(3)}, ${s.setpoint_um.y_um.toFixed(3)}`],
    ["tip (µm)", `${s.tip_um.x_um.toFixed(3)}, ${s.tip_um.y_um.toFixed(3)}`],
    ["scan", s.scan ? s.scan.pattern : "none"], ["recording", flag(s.recording)],
  ];
  $("state").innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td id="state-${k.split(" ")[0]}">${v}</td></tr>`).join("");
}

function render() {
  desk.scheduled = false;
  const batch = desk.pending;
  desk.pending = [];
  if (batch.length === 0) return;
  const t = [], px = [], py = [], ax = [], ay = [], tx = [], ty = [], vx = [], vy = [];
  for (const s of batch) {
    for (let k = 0; k < s.t_s.length; k++) {
      t.push(s.t_s[k]);
      px.push(s.tip_um[k][0]); py.push(s.tip_um[k][1]);
      ax.push(s.actuator_um[k][0]); ay.push(s.actuator_um[k][1]);
      tx.push(s.target_um[k][0]); ty.push(s.target_um[k][1]);
      vx.push(s.voltage_V[k][0]); vy.push(s.voltage_V[k][1]);
    }
  }
  if (t.length === 0) return;
  const n = WINDOW_POINTS;
  Plotly.extendTraces("plot-x", { x: [t, t, t], y: [px, ax, tx] }, [0, 1, 2], n);
  Plotly.extendTraces("plot-y", { x: [t, t, t], y: [py, ay, ty] }, [0, 1, 2], n);
  Plotly.extendTraces("plot-xy", { x: [px], y: [py] }, [0], n);
  Plotly.restyle("plot-xy", { x: [[tx[tx.length - 1]]], y: [[ty[ty.length - 1]]] }, [1]);
  Plotly.extendTraces("plot-v", { x: [t, t], y: [vx, vy] }, [0, 1], n);
  Plotly.extendTraces("plot-e", { x: [t, t], y: [tx.map((v, k) => v - px[k]),
                                                  ty.map((v, k) => v - py[k])] }, [0, 1], n);
  desk.lastTip = [px[px.length - 1], py[py.length - 1]];
}

// What the plot shows as the last tip position (x, y), µm: read back from the plot's data.
desk.plottedTip = () => {
  const x = $("plot-x").data[0].y, y = $("plot-y").data[0].y;
  return [x.length ? x[x.length - 1] : NaN, y.length ? y[y.length - 1] : NaN];
};

function connect() {
  const socket = new WebSocket(`ws://${location.host}/ws`);
  desk.socket = socket;
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    if (message.type === "hello") {
      setRole(message.role, message.token);
    } else if (message.type === "frame") {
      desk.frames += 1;
      socket.send(JSON.stringify({ type: "ack", seq: message.seq }));
      desk.pending.push(message.samples);
      updateState(message.state);
      if (!desk.scheduled) { desk.scheduled = true; requestAnimationFrame(render); }
    }
  };
  socket.onclose = () => { $("role").textContent = "(disconnected)"; setTimeout(connect, 1000); };
}

makePlots();
wire();
setRole("read-only", null);
connect();
